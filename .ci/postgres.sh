#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the server tests: initdb into DIR, listen on 127.0.0.1:PORT
# and a socket in DIR, trust authentication, role `krok` allowed to create databases.
#   bash .ci/postgres.sh start DIR PORT   # prints the URL for KROK_TEST_POSTGRES
#   bash .ci/postgres.sh stop DIR
# Installs Debian's postgresql when no initdb is found. Works as root (the cluster runs as
# the `postgres` user, initdb refuses root) and as a normal user (runs as that user).
set -euo pipefail
cmd=${1:?start|stop}
dir=${2:?cluster directory}

bindir() {
    local d
    d=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n1 || true)
    if [ -z "$d" ] || [ ! -x "$d/initdb" ]; then
        local sudo=""
        [ "$(id -u)" -ne 0 ] && sudo=sudo
        $sudo apt-get update -qq >&2
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq postgresql >/dev/null
        d=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n1)
    fi
    echo "$d"
}

# Run as the cluster's owner: `postgres` when we are root, else ourselves.
as_owner() {
    if [ "$(id -u)" -eq 0 ]; then
        runuser -u postgres -- "$@"
    else
        "$@"
    fi
}

case "$cmd" in
start)
    port=${3:?port}
    bin=$(bindir)
    mkdir -p "$dir"
    [ "$(id -u)" -eq 0 ] && chown postgres "$dir"
    as_owner "$bin/initdb" -D "$dir/data" -U postgres --auth=trust -E UTF8 >"$dir/initdb.log" 2>&1
    # Each test server has its own database and a few connections; tests run in parallel.
    as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w \
        -o "-c listen_addresses=127.0.0.1 -c port=$port -c unix_socket_directories=$dir -c max_connections=400 -c fsync=on" start >&2
    as_owner "$bin/psql" -h 127.0.0.1 -p "$port" -U postgres -d postgres -qAt \
        -c "CREATE ROLE krok LOGIN CREATEDB" >&2
    echo "postgres://krok@127.0.0.1:$port/postgres"
    ;;
stop)
    bin=$(bindir)
    if [ -d "$dir/data" ]; then
        as_owner "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >&2 || true
    fi
    rm -rf "$dir"
    ;;
*)
    echo "usage: $0 start DIR PORT | stop DIR" >&2
    exit 2
    ;;
esac
