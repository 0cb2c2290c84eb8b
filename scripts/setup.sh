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
# Node and npm for the page's build and end-to-end tests (the machine image has Node 20; a bare
# Debian does not), pip for the Python cross-check.
command -v node >/dev/null 2>&1 || missing+=(nodejs)
command -v npm >/dev/null 2>&1 || missing+=(npm)
python3 -m pip --version >/dev/null 2>&1 || missing+=(python3-pip)
if [ ${#missing[@]} -gt 0 ]; then
  say "apt-get install ${missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
fi

# Rust: rustfmt and clippy (scripts/test.sh runs both), the wasm target and wasm-bindgen-cli
# pinned to the crate's wasm-bindgen version.
for comp in rustfmt clippy; do
  if ! rustup component list --installed 2>/dev/null | grep -q "^$comp"; then
    say "rustup component add $comp"
    rustup component add "$comp"
  fi
done
bash scripts/wasm-tools.sh

# Debian: QEMU's Arm system emulator for the device firmware test (mps2-an500, a Cortex-M7).
if ! command -v qemu-system-arm >/dev/null 2>&1; then
  say "apt-get install qemu-system-arm"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends qemu-system-arm >/dev/null
fi

# Rust: the Cortex-M7 target (sea-core without std, the device firmware).
if ! rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
  say "rustup target add thumbv7em-none-eabihf"
  rustup target add thumbv7em-none-eabihf
fi

# npm packages of the page (uPlot, playwright-core, binaryen's wasm-opt), from the lockfile.
if [ -f web/package-lock.json ]; then
  # every package the tests load must be there (axe-core: the accessibility check)
  need_npm=0
  for p in uplot playwright-core puppeteer-core binaryen axe-core; do [ -d "web/node_modules/$p" ] || need_npm=1; done
  if [ "$need_npm" = 1 ] || [ web/package-lock.json -nt web/node_modules/.package-lock.json ]; then
    say "npm ci (web/)"
    (cd web && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi

# Python, test-only: the independent cross-check of gains and a trajectory.
if ! python3 -c "import control, scipy, jsonschema" >/dev/null 2>&1; then
  say "pip install control scipy jsonschema (test-only cross-check)"
  python3 -m pip install -q control scipy jsonschema
fi
# Python's MCAP reader, test-only: reads the MCAP files independently of the Rust crate.
if ! python3 -c "import mcap.reader" >/dev/null 2>&1; then
  say "pip install mcap (test-only MCAP cross-check)"
  python3 -m pip install -q mcap
fi
# No test depends on fonts: the page's tests check layout (no horizontal scroll, element boxes)
# with whatever fonts the machine has, never pixels or text widths.
say "tools ready"
