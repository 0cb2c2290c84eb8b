#!/usr/bin/env bash
# Installs what is missing, then runs every test: Rust unit/integration/doc tests, lint and doc
# checks, the architecture boundary checks, the Python cross-check, the wasm tests in headless
# Chromium and the browser end-to-end tests. Exits non-zero on the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

step() { printf '\n\033[1m== %s (%s UTC)\033[0m\n' "$*" "$(date -u +%T)"; }
export CARGO_TERM_COLOR=never

step "format"
cargo fmt --all --check

step "clippy (warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "docs (warnings are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

step "boundaries: sea-core stays pure"
deps=$(cargo tree -p sea-core -e normal --prefix none | awk '{print $1}' | sort -u)
for banned in tokio serde_json axum wasm-bindgen web-sys; do
  if grep -qx "$banned" <<<"$deps"; then echo "sea-core must not depend on $banned" >&2; exit 1; fi
done
if grep -rnE 'std::(time|thread|fs|net|io)|println!|eprintln!' crates/core/src; then
  echo "sea-core must not do IO, use a clock or threads" >&2; exit 1
fi
echo "ok"

step "sea-core without std: thumbv7em, wasm32, host (build), core tests without the std feature"
for target in thumbv7em-none-eabihf wasm32-unknown-unknown ""; do
  cargo build --quiet -p sea-core --no-default-features ${target:+--target "$target"}
done
cargo test --quiet -p sea-core --no-default-features
cargo build --quiet -p sea-device --no-default-features --target thumbv7em-none-eabihf
cargo build --quiet -p sea-device-protocol --features settings --target thumbv7em-none-eabihf

step "device firmware in QEMU (Cortex-M7, mps2-an500) against the native run, bit for bit"
bash scripts/test-firmware.sh

step "Rust tests (native)"
cargo test --workspace --exclude sea-wasm

step "cross-check against python-control / scipy"
# The release binaries of every later step (scripts/test-web.sh builds the same set: one feature
# resolution of their dependencies, compiled once).
cargo build --quiet --release -p sea-cli -p sea-server -p sea-gateway --bins
python3 scripts/crosscheck.py target/release/sea
python3 scripts/crosscheck_design.py target/release/sea

step "MCAP recordings read by Python's mcap reader, every sample equal to the CSV"
python3 scripts/check_mcap.py target/release/sea fig4

step "identification cross-check against scipy least_squares"
python3 scripts/crosscheck_ident.py target/release/sea

if [ -f scripts/test-web.sh ]; then
  step "wasm tests in headless Chromium, browser end-to-end tests"
  bash scripts/test-web.sh
fi
step "all tests passed"
