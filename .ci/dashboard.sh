#!/usr/bin/env bash
# The dashboard's end-to-end test: `krok serve` + Debian's chromium driven by playwright-core
# (pinned in server/dashboard/e2e/package-lock.json; it never downloads a browser).
# Writes docs/dashboard.png, docs/dashboard-sessions.png and docs/dashboard-site.png. Usage: bash .ci/dashboard.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

if [ ! -x /usr/bin/chromium ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm >/dev/null
fi
(cd server/dashboard/e2e && npm ci --no-audit --no-fund)

cargo build -q --locked --workspace --bin krok
KROK_BIN=target/debug/krok node --test server/dashboard/e2e/dashboard.test.mjs
