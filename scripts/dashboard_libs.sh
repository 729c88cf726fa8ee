#!/usr/bin/env bash
# Bundles the dashboard's third-party libraries (cytoscape.js + fcose, uPlot) from npm,
# at the versions pinned in src/api/dashboard/package-lock.json, into
# src/api/dashboard/dist/ for build.rs to embed. Skips the work when the bundle is newer
# than the lock file and the entry files. Without npm it says so and exits 0: the binary
# then builds with the dashboard's fallback drawing (see README, "Dashboard").
set -euo pipefail
cd "$(dirname "$0")/../src/api/dashboard"

if [ -f dist/libs.js ] && [ -f dist/libs.css ] && [ -d node_modules/cytoscape ] &&
  [ dist/libs.js -nt package-lock.json ] && [ dist/libs.js -nt libs-entry/entry.js ] &&
  [ dist/libs.css -nt libs-entry/entry.css ]; then
  exit 0
fi
if ! command -v npm >/dev/null 2>&1; then
  echo "npm not found: the dashboard is built without its graph and chart libraries (fallback drawing)" >&2
  exit 0
fi
npm ci --no-audit --no-fund
npm run build
