#!/usr/bin/env bash
# Installs whatever is missing for building and testing sea-lab, from the package registries only
# (Debian, crates.io, npm, PyPI). Idempotent: with everything present it takes a few seconds.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }

# Debian: headless Chromium and its driver for the wasm and end-to-end tests, Firefox ESR for the
# cross-browser end-to-end test.
missing=()
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
command -v chromedriver >/dev/null 2>&1 || missing+=(chromium-driver)
command -v firefox-esr >/dev/null 2>&1 || missing+=(firefox-esr)
if [ ${#missing[@]} -gt 0 ]; then
  say "apt-get install ${missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# Rust: the wasm target and wasm-bindgen-cli pinned to the crate's wasm-bindgen version.
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  say "rustup target add wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi
wb=$(sed -n 's/^wasm-bindgen = { *version = "=\([0-9.]*\)".*/\1/p; s/^wasm-bindgen = "=\([0-9.]*\)".*/\1/p' crates/wasm/Cargo.toml | head -n1)
if [ -z "$wb" ]; then echo "setup: cannot read the pinned wasm-bindgen version from crates/wasm/Cargo.toml" >&2; exit 1; fi
have=$(wasm-bindgen --version 2>/dev/null | awk '{print $2}' || true)
if [ "$have" != "$wb" ]; then
  say "cargo install wasm-bindgen-cli $wb (takes ~5 min once)"
  # No --locked: its lockfile pins a crate version the registry no longer serves.
  cargo install wasm-bindgen-cli --version "$wb"
fi

# npm packages of the page (uPlot, playwright-core, binaryen's wasm-opt), from the lockfile.
if [ -f web/package-lock.json ]; then
  if [ ! -d web/node_modules ] || [ web/package-lock.json -nt web/node_modules/.package-lock.json ]; then
    say "npm ci (web/)"
    (cd web && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi

# Python, test-only: the independent cross-check of gains and a trajectory.
if ! python3 -c "import control, scipy, jsonschema" >/dev/null 2>&1; then
  say "pip install control scipy jsonschema (test-only cross-check)"
  python3 -m pip install -q control scipy jsonschema
fi
say "tools ready"
