#!/usr/bin/env bash
# Python client tests (clients/python): installs the pinned test dependencies that are
# missing, re-installs the client from the working tree, builds the server binary (debug
# profile, shared with `cargo test`) and runs pytest against it. Safe to run repeatedly.
set -euo pipefail
cd "$(dirname "$0")/.."

PINS=(
  numpy==2.4.6
  grpcio==1.86.0
  grpcio-tools==1.86.0
  protobuf==7.37.0
  requests==2.34.2
  pytest==9.2.0
  pycocotools==2.0.11
)
bash scripts/install_pins.sh "${PINS[@]}"

# The working tree's client, every run (dependencies are the pins above).
python3 -m pip install --disable-pip-version-check --quiet --no-deps --force-reinstall ./clients/python

cargo build --locked --features fault-injection --bin sgnav

log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
SGNAV_BIN=target/debug/sgnav python3 -m pytest clients/python/tests -q -p no:cacheprovider 2>&1 \
  | tee "$log" || status=$?
echo "python client tests: $(tail -n 1 "$log")"
exit "$status"
