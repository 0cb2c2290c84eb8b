#!/usr/bin/env bash
# Browser lab tests: build (scripts/build-web.sh), the wasm tests in headless Chromium
# (wasm-bindgen-test-runner via .cargo/config.toml, chromedriver from PATH) against goldens
# computed natively (crates/wasm/examples/wasm_goldens.rs), the native unit tests of sea-wasm,
# then the page's end-to-end tests (playwright-core + system Chromium, puppeteer-core + Firefox
# ESR, node --test), including Rig mode against sea-server + sea-gateway --sim on 127.0.0.1
# port 0. The release binaries (sea, sea-server, sea-gateway) are built in one cargo command,
# the one scripts/test.sh uses, so that the features of their dependencies are resolved once.
# Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
status=0

echo "== build"
bash scripts/build-web.sh

TARGET_DIR=$(cargo metadata --format-version 1 --no-deps | node -e 'let s="";process.stdin.on("data",d=>s+=d).on("end",()=>console.log(JSON.parse(s).target_directory))')
GOLDEN="$TARGET_DIR/wasm-golden"
echo
echo "== native goldens for the wasm tests (cargo run -p sea-wasm --example wasm_goldens)"
cargo run --quiet -p sea-wasm --example wasm_goldens -- "$GOLDEN"

echo
echo "== wasm tests (cargo test -p sea-wasm --target wasm32-unknown-unknown, headless Chromium)"
command -v chromedriver >/dev/null || { echo "chromedriver not on PATH (apt-get install chromium-driver)"; exit 1; }
if ! SEA_WASM_GOLDEN_DIR="$GOLDEN" cargo test -p sea-wasm --target wasm32-unknown-unknown; then status=1; fi

echo
echo "== native unit tests of sea-wasm"
if ! cargo test --quiet -p sea-wasm; then status=1; fi

echo
echo "== sea, sea-server and sea-gateway for the e2e tests (cargo build --release)"
if ! cargo build --release -p sea-cli -p sea-server -p sea-gateway --bins; then
  echo "the release binaries did not build: the e2e tests that run them will fail"; status=1
fi

echo
echo "== the page's source is prettier-formatted (web/.prettierrc.json; fix: cd web && npm run format)"
(cd web && npx --no-install prettier --check src e2e bench) || status=1

echo
echo "== end-to-end (web/e2e, node --test)"
(cd web && node --test --test-reporter=spec e2e/) || status=1

echo
if [ "$status" -eq 0 ]; then echo "test-web: all passed"; else echo "test-web: FAILED"; fi
exit "$status"
