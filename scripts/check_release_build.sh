#!/usr/bin/env bash
# No fault-injection code without the `fault-injection` feature: builds `sgnav` with the
# features users build with (none) and checks that neither hook's marker label is in it.
# The same check against the build with `--features fault-injection`, which the tests use,
# must find them, so a check that could not see the hooks fails too.
#
# The hooks are gated by the cargo feature alone, not by the profile, so the dev profile
# (whose dependencies the tests share) answers for `cargo build --release` too; building the
# release profile here would cost the test command about 7 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."

markers=(__sgnav_fault_injection_panic__ __sgnav_fault_injection_stall__)

cargo build --locked --bin sgnav
for m in "${markers[@]}"; do
  if grep -q -a -F "$m" target/debug/sgnav; then
    echo "release build check: sgnav built without features contains the fault-injection marker $m" >&2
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
echo "release build check: sgnav built without features has no fault-injection code (${#markers[@]} markers absent; present in the test build)"
