#!/usr/bin/env bash
# Installs those of the given exact pins (NAME==VERSION, one per argument) that are missing
# or at another version, and nothing else, so that the test scripts that share it can run
# again and again without touching the network.
set -euo pipefail

missing=$(python3 - "$@" <<'PY'
import sys
from importlib.metadata import PackageNotFoundError, version

for pin in sys.argv[1:]:
    name, wanted = pin.split("==")
    try:
        installed = version(name)
    except PackageNotFoundError:
        installed = None
    if installed != wanted:
        print(pin)
PY
)
if [ -n "$missing" ]; then
  # shellcheck disable=SC2086 # one pin per word
  python3 -m pip install --disable-pip-version-check --quiet $missing
fi
