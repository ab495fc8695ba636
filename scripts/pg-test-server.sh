#!/usr/bin/env bash
# A throwaway PostgreSQL server for the tests, from Debian's packages.
#   scripts/pg-test-server.sh start DIR [PORT]   # prints the server's URL
#   scripts/pg-test-server.sh stop DIR
# `start` installs the `postgresql` package if no server binaries are found,
# creates a cluster in DIR (trust authentication, listening on 127.0.0.1
# only) and starts it on PORT (default 54329). The tests read the URL from
# CAMPAIGN_TEST_POSTGRES_URL:
#   export CAMPAIGN_TEST_POSTGRES_URL=$(scripts/pg-test-server.sh start /tmp/pg)
set -euo pipefail
cmd=${1:?usage: pg-test-server.sh start|stop DIR [PORT]}
dir=${2:?usage: pg-test-server.sh start|stop DIR [PORT]}
port=${3:-54329}

bindir() { ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1; }

# initdb and postgres refuse to run as root: use the `postgres` account then.
as_owner() {
  if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}

case "$cmd" in
start)
  if [ -z "$(bindir)" ]; then
    echo "installing Debian's postgresql package" >&2
    sudo=
    [ "$(id -u)" = 0 ] || sudo="sudo"
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get update -qq >&2
    $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >&2
  fi
  bin=$(bindir)
  mkdir -p "$dir"
  if [ "$(id -u)" = 0 ]; then
    chown postgres "$dir"
    as_owner test -x "$dir" || {
      echo "the postgres account cannot reach $dir: make its parent folders searchable (chmod o+x) or pick a folder under /tmp" >&2
      exit 1
    }
  fi
  if [ ! -f "$dir/PG_VERSION" ]; then
    as_owner "$bin/initdb" -D "$dir" -U postgres -A trust --no-sync > "$dir.initdb.log" 2>&1 ||
      { cat "$dir.initdb.log" >&2; exit 1; }
  fi
  as_owner "$bin/pg_ctl" -D "$dir" -l "$dir/server.log" -w \
    -o "-p $port -k $dir -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=200" start >&2
  echo "postgres://postgres@127.0.0.1:$port/postgres"
  ;;
stop)
  as_owner "$(bindir)/pg_ctl" -D "$dir" -m fast stop >&2
  ;;
*)
  echo "usage: pg-test-server.sh start|stop DIR [PORT]" >&2
  exit 2
  ;;
esac
