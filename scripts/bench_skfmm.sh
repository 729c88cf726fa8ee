#!/usr/bin/env bash
# `sgnav bench --compare-skfmm`: the planner's fast marching against scikit-fmm (the solver
# the authors' planner calls) on the same grids. Installs pinned numpy and scikit-fmm from
# PyPI into .cache/skfmm-venv once (scikit-fmm ships only a source archive there, so pip
# builds it; a C++ compiler is needed), then runs the comparison.
# Usage: bash scripts/bench_skfmm.sh [SGNAV_BINARY] [extra bench flags...]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.cache/skfmm-venv
pins=(numpy==2.4.6 scikit-fmm==2025.6.23)
if ! "$venv/bin/python" -c 'import numpy, skfmm' >/dev/null 2>&1; then
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --disable-pip-version-check --quiet "${pins[@]}"
fi
bin=${1:-}
if [ -z "$bin" ]; then
  cargo build --release --locked --bin sgnav
  bin=target/release/sgnav
else
  shift
fi
exec "$bin" bench --compare-skfmm --skfmm-python "$venv/bin/python" "$@"
