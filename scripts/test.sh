#!/usr/bin/env bash
# Installs what the tests need (skipping what is already there) and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1; then
  echo "cargo is required (Rust 1.88 or newer)" >&2
  exit 1
fi

# Scenes for the simulator tests (the `procthor` wheel from PyPI).
bash scripts/fetch_scenes.sh

cargo test --locked --all-targets
