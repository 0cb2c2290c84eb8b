#!/usr/bin/env bash
# wasm-vs-native per-sample benchmark of the browser lab, and the page's real-time check.
# Not a test. Run after scripts/build-web.sh: bash web/bench/bench.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo run -q --release -p sea-wasm --example bench
(cd web && node bench/bench.js)
