#!/usr/bin/env bash
# Entrypoint of the postgres image (docker/Dockerfile, target postgres), run as the postgres user.
# First start (no $PGDATA/PG_VERSION): creates the cluster with superuser $POSTGRES_USER, password
# $POSTGRES_PASSWORD, scram-sha-256 for every connection, listen_addresses 0.0.0.0, and the
# database $POSTGRES_DB. The cluster is built in a sibling folder and renamed into place, so a start
# interrupted half-way initialises again instead of serving a half-made cluster.
# Every start: postgres -D $PGDATA "$@" (the port is $PGPORT; arguments such as
# `-c listen_addresses=127.0.0.1` override the file). SIGTERM and SIGINT both become PostgreSQL's
# fast shutdown (SIGINT): open sessions are ended instead of waited for, so a stop finishes
# within the orchestrator's grace period while clients are still connected.
set -euo pipefail
: "${PGDATA:?set PGDATA to the data directory, a subfolder of the volume}"
user="${POSTGRES_USER:-behact}"
db="${POSTGRES_DB:-behact}"
identifier='^[a-z_][a-z0-9_]*$'
[[ "$user" =~ $identifier ]] || { echo "postgres-entrypoint: POSTGRES_USER '$user' is not a plain SQL name" >&2; exit 2; }
[[ "$db" =~ $identifier ]] || { echo "postgres-entrypoint: POSTGRES_DB '$db' is not a plain SQL name" >&2; exit 2; }

if [ ! -s "$PGDATA/PG_VERSION" ]; then
  [ -n "${POSTGRES_PASSWORD:-}" ] \
    || { echo "postgres-entrypoint: $PGDATA holds no cluster; set POSTGRES_PASSWORD to create one" >&2; exit 2; }
  staging="$PGDATA.initdb"
  rm -rf "$staging"
  initdb -D "$staging" -U "$user" --pwfile=<(printf '%s\n' "$POSTGRES_PASSWORD") --auth=scram-sha-256 \
    -E UTF8 --no-locale >/dev/null
  printf '%s\n' 'local all all scram-sha-256' 'host all all all scram-sha-256' >"$staging/pg_hba.conf"
  printf '%s\n' "listen_addresses = '0.0.0.0'" >>"$staging/postgresql.conf"
  if [ "$db" != postgres ]; then
    # Single-user mode: no server, no socket, no password. A failed statement prints ERROR but
    # still exits 0, hence the grep.
    out=$(printf 'CREATE DATABASE %s OWNER %s\n' "$db" "$user" | postgres --single -D "$staging" postgres 2>&1) \
      || { printf '%s\n' "$out" >&2; exit 1; }
    if grep -q 'ERROR:' <<<"$out"; then printf '%s\n' "$out" >&2; exit 1; fi
  fi
  mv -T "$staging" "$PGDATA"
  echo "postgres-entrypoint: created the cluster in $PGDATA (user $user, database $db)"
fi
# A volume's group ownership (Kubernetes fsGroup) may have widened the folder's mode; postgres
# refuses to start on anything but 0700 or 0750.
chmod 0700 "$PGDATA"

postgres -D "$PGDATA" "$@" &
pid=$!
trap 'kill -INT "$pid" 2>/dev/null || true' TERM INT
# A trapped signal ends `wait` early while postgres is still shutting down: wait until it is gone,
# then collect its own exit status (bash keeps it), which the container exits with.
while kill -0 "$pid" 2>/dev/null; do wait "$pid" || true; done
status=0
wait "$pid" || status=$?
exit "$status"
