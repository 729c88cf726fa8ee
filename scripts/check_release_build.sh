#!/usr/bin/env bash
# The release binary holds no fault-injection code: builds `sgnav` as users do
# (`cargo build --release`, no features) and checks that neither hook's marker label is
# in it. The same check against the debug build with `--features fault-injection`, which
# the tests use, must find them, so a check that could not see the hooks fails too.
set -euo pipefail
cd "$(dirname "$0")/.."

markers=(__sgnav_fault_injection_panic__ __sgnav_fault_injection_stall__)

cargo build --locked --release --bin sgnav
for m in "${markers[@]}"; do
  if grep -q -a -F "$m" target/release/sgnav; then
    echo "release build check: target/release/sgnav contains the fault-injection marker $m" >&2
    exit 1
  fi
done

cargo build --locked --features fault-injection --bin sgnav
for m in "${markers[@]}"; do
  if ! grep -q -a -F "$m" target/debug/sgnav; then
    echo "release build check: the test build (--features fault-injection) lacks $m, so this check proves nothing" >&2
    exit 1
  fi
done
echo "release build check: target/release/sgnav has no fault-injection code (${#markers[@]} markers absent; present in the test build)"
