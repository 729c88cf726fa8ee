#!/usr/bin/env bash
# Starts a throwaway PostgreSQL (Debian's package, installed if missing) for the storage
# tests: initdb in a temp directory, on a free loopback port, as the non-root `postgres`
# user when run as root. Meant to be sourced: it exports SGNAV_TEST_POSTGRES_URL and
# SGNAV_TEST_POSTGRES_DIR; `sgnav_postgres_stop` stops it and removes the directory.
set -euo pipefail

if ! ls -d /usr/lib/postgresql/*/bin >/dev/null 2>&1; then
  apt-get update
  DEBIAN_FRONTEND=noninteractive apt-get install -y postgresql
fi
PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -1)
SGNAV_TEST_POSTGRES_DIR=$(mktemp -d /tmp/sgnav-pg.XXXXXX)
PGPORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
as_pg() {
  if [ "$(id -u)" = 0 ]; then
    chown -R postgres "$SGNAV_TEST_POSTGRES_DIR"
    su postgres -s /bin/sh -c "$*"
  else
    sh -c "$*"
  fi
}
as_pg "'$PGBIN/initdb' -D '$SGNAV_TEST_POSTGRES_DIR/data' -A trust -U sgnav >/dev/null"
as_pg "'$PGBIN/pg_ctl' -D '$SGNAV_TEST_POSTGRES_DIR/data' -l '$SGNAV_TEST_POSTGRES_DIR/log' -w \
  -o \"-p $PGPORT -k $SGNAV_TEST_POSTGRES_DIR -c listen_addresses=127.0.0.1\" start >/dev/null"
export SGNAV_TEST_POSTGRES_DIR
export SGNAV_TEST_POSTGRES_URL="postgres://sgnav@127.0.0.1:$PGPORT/postgres"
echo "postgres: $SGNAV_TEST_POSTGRES_URL (data in $SGNAV_TEST_POSTGRES_DIR)"

sgnav_postgres_stop() {
  as_pg "'$PGBIN/pg_ctl' -D '$SGNAV_TEST_POSTGRES_DIR/data' -m immediate stop >/dev/null" || true
  rm -rf "$SGNAV_TEST_POSTGRES_DIR"
}
