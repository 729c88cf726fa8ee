#!/usr/bin/env bash
# The evaluation behind the README's results table: the standard and large suites under the
# clean, default and hard detector profiles, seeds 0, 1 and 2, every policy. Each run writes
# results/<suite>-<profile>/ (summary.md, results.json, and seed_N/ per seed).
# Usage: bash scripts/eval.sh [SGNAV_BINARY]   (default: a release build of this checkout)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/fetch_scenes.sh
bin=${1:-}
if [ -z "$bin" ]; then
  cargo build --release --locked
  bin=target/release/sgnav
fi
seeds=${SEEDS:-0,1,2}
policies=${POLICIES:-fbe,random-frontier,sgnav-no-rp,sgnav,oracle}
for suite in ${SUITES:-standard large}; do
  for profile in ${PROFILES:-clean default hard}; do
    echo "== $suite suite, $profile detector, seeds $seeds"
    "$bin" sim --suite "$suite" --seeds "$seeds" --policies "$policies" \
      --detector-profile "$profile" --quiet --out "results/$suite-$profile"
    cat "results/$suite-$profile/summary.md"
  done
done
