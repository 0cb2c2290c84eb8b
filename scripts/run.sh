#!/usr/bin/env bash
# Installs what is missing, builds everything and starts the lab with a simulated rig:
# the server on 127.0.0.1 serving the page, and the simulated gateway driving it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/build-web.sh
exec bash scripts/run-lab.sh "$@"
