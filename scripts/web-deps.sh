#!/usr/bin/env bash
# The page's npm packages (web/package.json, every dependency and devDependency) from the lockfile,
# if any is missing or web/package-lock.json is newer than the last install. The one npm check:
# setup.sh and build-web.sh both call it. Idempotent; downloads nothing when all is present.
#
# A web/node_modules that is a symlink (a second checkout borrowing this one's packages) is never
# reinstalled through: `npm ci` empties the directory it points to, i.e. the other checkout's.
set -euo pipefail
cd "$(dirname "$0")/../web"
pkgs=$(node -e 'const p = require("./package.json"); console.log(Object.keys({ ...p.dependencies, ...p.devDependencies }).join(" "))')
missing=()
for p in $pkgs; do [ -d "node_modules/$p" ] || missing+=("$p"); done
stale=0
if [ ! -f node_modules/.package-lock.json ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then stale=1; fi
if [ ${#missing[@]} -eq 0 ] && [ "$stale" = 0 ]; then
  echo "[web-deps] node_modules up to date"
  exit 0
fi
why="${missing[*]:+missing: ${missing[*]}}"; [ "$stale" = 1 ] && why="${why:+$why; }package-lock.json newer than the install"
if [ -L node_modules ]; then
  echo "[web-deps] web/node_modules is a symlink to $(readlink -f node_modules) ($why)." >&2
  echo "[web-deps] npm ci here would empty that checkout's packages: run npm ci there, or replace the link (rm web/node_modules)." >&2
  [ ${#missing[@]} -eq 0 ] && { echo "[web-deps] every package is present: going on with the linked ones" >&2; exit 0; }
  exit 1
fi
echo "[web-deps] npm ci ($why)"
npm ci --no-audit --no-fund --loglevel=error
