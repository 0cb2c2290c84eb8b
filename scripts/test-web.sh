#!/usr/bin/env bash
# Browser lab tests: build (scripts/build-web.sh), the wasm tests in headless Chromium
# (wasm-bindgen-test-runner via .cargo/config.toml, chromedriver from PATH), then the page's
# end-to-end tests (playwright-core + system Chromium, node --test), including Rig mode against
# sea-server + sea-gateway --sim on 127.0.0.1 port 0 (built here with cargo --release). Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
status=0

echo "== build"
bash scripts/build-web.sh

echo
echo "== wasm tests (cargo test -p sea-wasm --target wasm32-unknown-unknown, headless Chromium)"
command -v chromedriver >/dev/null || { echo "chromedriver not on PATH (apt-get install chromium-driver)"; exit 1; }
if ! cargo test -p sea-wasm --target wasm32-unknown-unknown 2>&1 | tee /tmp/sea-wasm-test.$$.log; then status=1; fi
echo "-- wasm summary:"; grep -E '^test result|^test .* \.\.\. ' /tmp/sea-wasm-test.$$.log || true
rm -f /tmp/sea-wasm-test.$$.log

echo
echo "== native unit tests of sea-wasm"
if ! cargo test -q -p sea-wasm 2>&1 | grep -E 'test result|FAILED|panicked' ; then status=1; fi

echo
echo "== sea-server and sea-gateway for the Rig e2e test (cargo build --release)"
if ! cargo build --release -p sea-server -p sea-gateway --bin sea-server --bin sea-gateway; then
  echo "sea-server / sea-gateway did not build: the Rig e2e test (web/e2e/rig.test.js) will fail"; status=1
fi

echo
echo "== end-to-end (web/e2e, node --test)"
(cd web && node --test --test-reporter=spec e2e/) || status=1

echo
if [ "$status" -eq 0 ]; then echo "test-web: all passed"; else echo "test-web: FAILED"; fi
exit "$status"
