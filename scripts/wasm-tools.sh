#!/usr/bin/env bash
# Installs the wasm32 target and wasm-bindgen-cli at exactly the version crates/wasm pins, if
# missing. Used by setup.sh and build-web.sh; idempotent, a second or so when all is present.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  echo "[wasm-tools] rustup target add wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi
wb=$(sed -n 's/^wasm-bindgen = { *version = "=\([0-9.]*\)".*/\1/p; s/^wasm-bindgen = "=\([0-9.]*\)".*/\1/p' crates/wasm/Cargo.toml | head -n1)
if [ -z "$wb" ]; then echo "wasm-tools: cannot read the pinned wasm-bindgen version from crates/wasm/Cargo.toml" >&2; exit 1; fi
have=$(wasm-bindgen --version 2>/dev/null | awk '{print $2}' || true)
if [ "$have" != "$wb" ]; then
  echo "[wasm-tools] cargo install wasm-bindgen-cli $wb (takes ~5 min once)"
  # No --locked: its lockfile pins a crate version the registry no longer serves.
  cargo install wasm-bindgen-cli --version "$wb"
fi
