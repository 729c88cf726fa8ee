#!/usr/bin/env bash
# API fuzzing (issue 14): checks that the running server keeps the contract openapi.yaml
# writes down, on inputs nobody wrote a test for. schemathesis (pinned below, installed when
# missing) runs every phase against the debug server on a free loopback port: the spec's
# examples, coverage (boundary values and unexpected methods), fuzzing (schema-valid and
# schema-violating requests) and stateful runs that follow the spec's links from
# POST /v1/sessions to the session's frames, graph, map, decisions, events and delete. Any
# 5xx, response outside the spec, accepted invalid input or untyped error fails the run.
# The seed is fixed and printed (override with SGNAV_FUZZ_SEED), and so is the size of the
# run (SGNAV_FUZZ_EXAMPLES examples per operation and phase). The configuration, with the
# reason for every exception, is scripts/schemathesis.toml. Safe to run repeatedly; leaves
# no process behind.
set -euo pipefail
cd "$(dirname "$0")/.."

PINS=(
  schemathesis==4.32.5
)
bash scripts/install_pins.sh "${PINS[@]}"

SEED=${SGNAV_FUZZ_SEED:-1414}
EXAMPLES=${SGNAV_FUZZ_EXAMPLES:-100}
PHASES=examples,coverage,fuzzing,stateful

cargo build --locked --features fault-injection --bin sgnav

work=$(mktemp -d)
server_pid=""
cleanup() {
  if [ -n "$server_pid" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid" 2>/dev/null || true
    # The server drains (shutdown_grace_s, 10 s by default); past that it is killed.
    for _ in $(seq 1 150); do
      kill -0 "$server_pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -KILL "$server_pid" 2>/dev/null || true
    wait "$server_pid" 2>/dev/null || true
  fi
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# Port 0: the server binds a free port and logs it, so no other process can take it between
# a probe and the bind (JSON logs: the address is read from the first line). Embedded
# defaults otherwise.
# With an admin key configured, as a deployment would be: schemathesis sends it on every
# request, and its ignored_auth check confirms a request without it is refused.
target/debug/sgnav keys new --role admin --name api-fuzz >"$work/key.txt"
key=$(grep '^sgk_' "$work/key.txt")
hash=$(sed -n 's/^hash = "\(.*\)"$/\1/p' "$work/key.txt")
: >"$work/server.log"
env -u RUST_LOG SGNAV__SERVER__LISTEN=127.0.0.1:0 SGNAV__LOG__FORMAT=json SGNAV__LOG__FILTER=info \
  SGNAV__AUTH__KEYS="[{name=\"api-fuzz\", role=\"admin\", hash=\"$hash\"}]" \
  SGNAV__STORAGE__URL="sqlite://$work/sgnav.db" \
  target/debug/sgnav serve >"$work/server.log" 2>&1 &
server_pid=$!
url=""
for _ in $(seq 1 300); do
  addr=$(sed -n 's/.*"addr":"\([0-9.]*:[0-9]*\)".*/\1/p' "$work/server.log" | head -n 1)
  if [ -n "$addr" ] && curl -fsS "http://$addr/healthz" >/dev/null 2>&1; then
    url="http://$addr"
    break
  fi
  kill -0 "$server_pid" 2>/dev/null || break
  sleep 0.1
done
if [ -z "$url" ]; then
  echo "api fuzz: the server did not start:" >&2
  cat "$work/server.log" >&2
  exit 1
fi

echo "api fuzz: schemathesis $(python3 -c 'from importlib.metadata import version; print(version("schemathesis"))')" \
  "against $url, seed $SEED (SGNAV_FUZZ_SEED), phases $PHASES," \
  "at most $EXAMPLES examples per operation and phase"
status=0
start=$(date +%s)
schemathesis --config-file scripts/schemathesis.toml run openapi.yaml \
  --url "$url" \
  --header "Authorization: Bearer $key" \
  --phases "$PHASES" \
  --seed "$SEED" \
  --max-examples "$EXAMPLES" \
  --workers 1 \
  --generation-database none \
  --no-color \
  --report ndjson --report-ndjson-path "$work/events.ndjson" \
  || status=$?
elapsed=$(($(date +%s) - start))

# The run's size, from schemathesis's event log: operations × examples per phase.
python3 scripts/api_fuzz_summary.py "$work/events.ndjson" "$SEED" "$elapsed" "$EXAMPLES" || status=$?

if ! kill -0 "$server_pid" 2>/dev/null; then
  echo "api fuzz: the server died during the run:" >&2
  tail -n 50 "$work/server.log" >&2
  status=1
elif grep -q "panicked" "$work/server.log"; then
  echo "api fuzz: the server panicked during the run:" >&2
  grep -n -A5 "panicked" "$work/server.log" | head -n 40 >&2
  status=1
fi
exit "$status"
