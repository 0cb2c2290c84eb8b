#!/usr/bin/env bash
# Installs what the lab needs if missing (scripts/setup.sh --lab: no browsers, QEMU or Python:
# those are the tests'), builds the page and starts the lab with a simulated rig: the server on
# 127.0.0.1 serving the page, and the simulated gateway driving it (scripts/run-lab.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --lab
bash scripts/build-web.sh
exec bash scripts/run-lab.sh "$@"
