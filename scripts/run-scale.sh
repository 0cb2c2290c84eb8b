#!/usr/bin/env bash
# The lab at scale on this machine: a NATS server, one rig server with a simulated rig
# (sea-gateway --sim) publishing on it, and two edge servers (sea-server --edge) serving the
# page and viewers from the bus, their operators' commands sent to the rig server over NATS.
# Prints the three URLs and the operator token (shared by all three servers).
#
#   scripts/run-scale.sh                      # NATS 4222, rig server 8080, edges 8081 and 8082
#   NATS_PORT=4333 PORT=9000 scripts/run-scale.sh
#   EDGE_PORTS="8081 8082 8083" scripts/run-scale.sh
#   PROFILE=dev scripts/run-scale.sh          # debug build (faster to build)
#   SEA_OPERATOR_TOKEN=... scripts/run-scale.sh
#
# Needs nats-server (Debian: apt-get install nats-server). Ctrl-C stops them all. Runs are
# recorded under runs/ by the rig server (an edge records nothing; its log is under runs/<edge>/).
set -euo pipefail
cd "$(dirname "$0")/.."

NATS_PORT="${NATS_PORT:-4222}"
PORT="${PORT:-8080}"
EDGE_PORTS="${EDGE_PORTS:-8081 8082}"
EXPERIMENT="${EXPERIMENT:-fig4}"
PROFILE="${PROFILE:-release}"
LAB="${LAB:-lab}"
WEB_DIR="${WEB_DIR:-web/dist}"
RUNS_DIR="${RUNS_DIR:-runs}"
NATS_SERVER="${NATS_SERVER:-$(command -v nats-server || true)}"
[[ -n "$NATS_SERVER" ]] || { echo "nats-server not found (apt-get install nats-server, or NATS_SERVER=...)" >&2; exit 2; }
for p in "$NATS_PORT" "$PORT" $EDGE_PORTS; do
  [[ "$p" =~ ^[0-9]{1,5}$ ]] || { echo "not a port: $p" >&2; exit 2; }
done

# shellcheck source=scripts/lab-common.sh
source scripts/lab-common.sh
sea_tokens
sea_build

pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT INT TERM

# Waits (bounded, 30 s) until 127.0.0.1:$1 answers while process $2 lives.
wait_port() {
  for _ in $(seq 1 300); do
    if (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; then return 0; fi
    kill -0 "$2" 2>/dev/null || { echo "$3 exited before answering on 127.0.0.1:$1 (port taken? see above)" >&2; exit 1; }
    sleep 0.1
  done
  echo "$3 did not answer on 127.0.0.1:$1 within 30 s" >&2
  exit 1
}

NATS_URL="nats://127.0.0.1:$NATS_PORT"
"$NATS_SERVER" -a 127.0.0.1 -p "$NATS_PORT" &
pids+=($!)
wait_port "$NATS_PORT" "${pids[-1]}" nats-server

RIG_URL="http://127.0.0.1:$PORT"
"$BIN/sea-server" --addr "127.0.0.1:$PORT" --web-dir "$WEB_DIR" --runs-dir "$RUNS_DIR" \
  --nats "$NATS_URL" --nats-lab "$LAB" --public-url "$RIG_URL" &
pids+=($!)
wait_port "$PORT" "${pids[-1]}" "the rig server"

"$BIN/sea-gateway" --sim --experiment "$EXPERIMENT" --server "ws://127.0.0.1:$PORT/ws/gateway" &
pids+=($!)

EDGE_LINES=""
i=0
for p in $EDGE_PORTS; do
  i=$((i + 1))
  "$BIN/sea-server" --addr "127.0.0.1:$p" --web-dir "$WEB_DIR" --runs-dir "$RUNS_DIR/edge-$i" \
    --nats "$NATS_URL" --nats-lab "$LAB" --edge --edge-name "edge-$i" &
  pids+=($!)
  wait_port "$p" "${pids[-1]}" "edge-$i"
  EDGE_LINES+="    edge-$i:          http://127.0.0.1:$p/   (GET /api/rigs, /api/bus)"$'\n'
done

cat <<MSG

  sea-lab at scale is running (lab $LAB on NATS $NATS_URL)
    rig server:      $RIG_URL/   (sim rig, experiment $EXPERIMENT; runs downloaded here)
$EDGE_LINES    operator token:  $SEA_OPERATOR_TOKEN
  The rig is listed on the edges within a few seconds (its presence): open an edge's page at
  #tab=rig (the Rig tab watches it; the operator token there drives it through that edge).
  Ctrl-C stops them all.

MSG
wait -n "${pids[@]}"
