#!/usr/bin/env bash
# Fetches the AI2-THOR room layouts the simulator uses: the `procthor` wheel from PyPI
# (Apache-2.0; only its metadata JSON is needed, so no dependencies are installed).
# Idempotent: does nothing when the file is already there.
set -euo pipefail
cd "$(dirname "$0")/.."
dest=.cache/procthor
target="$dest/ai2thor-object-metadata.json"
if [ -s "$target" ]; then
  exit 0
fi
mkdir -p "$dest/wheel"
python3 -m pip download --quiet --no-deps --disable-pip-version-check \
  "procthor==0.0.1.dev2" -d "$dest/wheel"
wheel=$(ls "$dest"/wheel/procthor-*.whl | head -n 1)
python3 - "$wheel" "$target" <<'PY'
import sys, zipfile
wheel, target = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    with z.open("procthor/databases/ai2thor-object-metadata.json") as src, open(target + ".tmp", "wb") as dst:
        dst.write(src.read())
import os
os.replace(target + ".tmp", target)
PY
echo "scenes: $target"
