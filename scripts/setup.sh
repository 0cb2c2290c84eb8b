#!/usr/bin/env bash
# Installs whatever is missing, from the package registries only (Debian, crates.io, npm, PyPI).
# Idempotent: with everything present it takes a few seconds.
#
#   bash scripts/setup.sh --lab   # what building and starting the lab needs (scripts/run.sh):
#                                 # Node and npm, the wasm32 target, wasm-bindgen-cli, the npm packages
#   bash scripts/setup.sh         # all of that and what the tests need (scripts/test.sh): rustfmt,
#                                 # clippy, Chromium and its driver, Firefox ESR, QEMU, the Cortex-M7
#                                 # target, Python's pip, python-control, scipy, jsonschema and mcap
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"

case "${1:-}" in
  --lab) tests=0 ;;
  "") tests=1 ;;
  *) echo "usage: $0 [--lab]" >&2; exit 2 ;;
esac

say() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }
apt_updated=0
apt_install() { # [--no-install-recommends] PACKAGE...
  say "apt-get install $*"
  [ "$apt_updated" = 1 ] || { apt-get update -qq; apt_updated=1; }
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

# Debian. The lab: Node and npm for the page's build (the machine image has them; a bare Debian
# does not). The tests: headless Chromium and its driver (wasm and end-to-end tests), Firefox ESR
# (the cross-browser test), QEMU's Arm system emulator (the firmware on mps2-an500, a Cortex-M7),
# pip (the Python cross-checks), nats-server (the telemetry bus's tests start their own on a free
# loopback port; the package's service, where systemd runs one, is not used).
missing=()
command -v node >/dev/null 2>&1 || missing+=(nodejs)
command -v npm >/dev/null 2>&1 || missing+=(npm)
if [ "$tests" = 1 ]; then
  command -v chromium >/dev/null 2>&1 || missing+=(chromium)
  command -v chromedriver >/dev/null 2>&1 || missing+=(chromium-driver)
  command -v firefox-esr >/dev/null 2>&1 || missing+=(firefox-esr)
  python3 -m pip --version >/dev/null 2>&1 || missing+=(python3-pip)
  command -v nats-server >/dev/null 2>&1 || missing+=(nats-server)
fi
if [ ${#missing[@]} -gt 0 ]; then apt_install "${missing[@]}"; fi
if [ "$tests" = 1 ] && ! command -v qemu-system-arm >/dev/null 2>&1; then
  apt_install --no-install-recommends qemu-system-arm
fi

# Rust. The lab: the wasm target and wasm-bindgen-cli pinned to the crate's wasm-bindgen version.
# The tests: rustfmt and clippy (scripts/test.sh runs both), the Cortex-M7 target (sea-core
# without std, the device firmware).
bash scripts/wasm-tools.sh
if [ "$tests" = 1 ]; then
  for comp in rustfmt clippy; do
    if ! rustup component list --installed 2>/dev/null | grep -q "^$comp"; then
      say "rustup component add $comp"
      rustup component add "$comp"
    fi
  done
  if ! rustup target list --installed | grep -qx thumbv7em-none-eabihf; then
    say "rustup target add thumbv7em-none-eabihf"
    rustup target add thumbv7em-none-eabihf
  fi
fi

# npm packages of the page (uPlot, binaryen's wasm-opt, the test drivers), from the lockfile.
bash scripts/web-deps.sh

if [ "$tests" = 1 ]; then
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
fi
say "tools ready ($([ "$tests" = 1 ] && echo "lab and tests" || echo lab))"
