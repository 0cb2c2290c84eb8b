#!/usr/bin/env bash
# Build and start the remote lab on this machine: sea-server on 127.0.0.1 and a simulated
# gateway (sea-gateway --sim) connected to it. Prints the page URL and the operator token.
#
#   scripts/run-lab.sh                  # port 8080, experiment fig4's plant, release build
#   PORT=9000 EXPERIMENT=fig6-1hz scripts/run-lab.sh
#   SEA_OPERATOR_TOKEN=... scripts/run-lab.sh   # fixed token (else a random one)
#   RIG=emulated scripts/run-lab.sh     # the emulated device behind a pty (docs/device-protocol.md):
#                                       # page -> server -> gateway -> serial -> device
#   RIG=qemu scripts/run-lab.sh         # the firmware in QEMU (scripts/qemu-rig.sh, docs/device.md):
#                                       # page -> server -> gateway -> serial:PTY -> UART -> firmware
#   RIGS=3 scripts/run-lab.sh           # a pool of three simulated rigs, sim-1 .. sim-3, on one
#                                       # server (docs/server.md, "The pool"); RIG=sim only
#   CLASS=1 RIGS=3 scripts/run-lab.sh   # ... with the class service (queue, sessions, bookings,
#                                       # health checks; store runs/lab.sqlite): users need signed
#                                       # tokens (sea-server token issue), docs/server.md
#
# Ctrl-C stops them all. Runs are recorded under runs/ (gitignored). See docs/server.md.
set -euo pipefail
cd "$(dirname "$0")/.."

PORT="${PORT:-8080}"
EXPERIMENT="${EXPERIMENT:-fig4}"
PROFILE="${PROFILE:-release}"
RIG="${RIG:-sim}"
RIGS="${RIGS:-1}"
CLASS_ARGS=()
[[ "${CLASS:-0}" == 1 ]] && CLASS_ARGS=(--class)
if ! [[ "$RIGS" =~ ^[1-9][0-9]?$ ]]; then
  echo "RIGS=1..99, got $RIGS" >&2; exit 2
fi
if [[ "$RIGS" != 1 && "$RIG" != sim ]]; then
  echo "RIGS=$RIGS needs RIG=sim (one serial rig per server here)" >&2; exit 2
fi
case "$RIG" in
  sim) RIG_ARGS=(--sim) ;;
  emulated) RIG_ARGS=(--rig emulated --lockstep) ;;
  qemu) RIG_ARGS=() ;; # set once the firmware's pty is known (below)
  *) echo "RIG=sim|emulated|qemu, got $RIG" >&2; exit 2 ;;
esac
WEB_DIR="${WEB_DIR:-web/dist}"
RUNS_DIR="${RUNS_DIR:-runs}"

# shellcheck source=scripts/lab-common.sh
source scripts/lab-common.sh
sea_tokens
sea_build

if [[ ${#CLASS_ARGS[@]} -gt 0 ]]; then
  # The class's users are named by signed tokens: a secret kept with the runs (made once).
  mkdir -p "$RUNS_DIR"
  SECRET_FILE="$RUNS_DIR/token-secret"
  [[ -f "$SECRET_FILE" ]] || "$BIN/sea-server" token secret "$SECRET_FILE" >&2
  CLASS_ARGS+=(--token-secret-file "$SECRET_FILE")
fi

pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT INT TERM

"$BIN/sea-server" --addr "127.0.0.1:$PORT" --web-dir "$WEB_DIR" --runs-dir "$RUNS_DIR" "${CLASS_ARGS[@]}" &
pids+=($!)

# Wait (bounded, 30 s) for the server to answer; the gateway starts only once it does.
up=0
for _ in $(seq 1 300); do
  if (exec 3<>"/dev/tcp/127.0.0.1/$PORT") 2>/dev/null; then up=1; break; fi
  kill -0 "${pids[0]}" 2>/dev/null || break
  sleep 0.1
done
if [[ $up != 1 ]]; then
  if kill -0 "${pids[0]}" 2>/dev/null; then
    echo "sea-server did not answer on 127.0.0.1:$PORT within 30 s: not starting the gateway" >&2
  else
    wait "${pids[0]}" && rc=0 || rc=$?
    echo "sea-server exited (status $rc) before answering on 127.0.0.1:$PORT (port taken? see its output above): not starting the gateway" >&2
  fi
  exit 1
fi

if [[ "$RIG" == qemu ]]; then
  # The firmware in QEMU; its UART's pty is the serial port (its first line of output).
  QEMU_RIG_LOG="${QEMU_RIG_LOG:-${TMPDIR:-/tmp}/sea-qemu-rig.log}"
  export QEMU_RIG_LOG
  rig_out="$(mktemp)"
  # Host-clocked: each sample waits for the gateway's Tick, so the slow link QEMU makes of the
  # UART (docs/device.md) paces the run instead of overflowing.
  bash scripts/qemu-rig.sh --host-clocked >"$rig_out" &
  pids+=($!)
  for _ in $(seq 1 1200); do
    [[ -s "$rig_out" ]] && break
    kill -0 "${pids[-1]}" 2>/dev/null || { echo "the QEMU rig did not start" >&2; exit 1; }
    sleep 0.1
  done
  PTY="$(head -n 1 "$rig_out")"
  rm -f "$rig_out"
  [[ -n "$PTY" ]] || { echo "the QEMU rig printed no pty" >&2; exit 1; }
  echo "firmware in QEMU on $PTY (its log: $QEMU_RIG_LOG)" >&2
  # QEMU moves each UART byte with a system call: a sample takes longer than a hardware link's
  # timeout allows, and runs go at about a third of real time (docs/device.md).
  RIG_ARGS=(--rig "serial:$PTY,timeout_ms=1000" --lockstep)
fi

if [[ "$RIGS" == 1 ]]; then
  "$BIN/sea-gateway" "${RIG_ARGS[@]}" --experiment "$EXPERIMENT" --server "ws://127.0.0.1:$PORT/ws/gateway" &
  pids+=($!)
  RIG_LIST="one rig"
else
  for i in $(seq 1 "$RIGS"); do
    "$BIN/sea-gateway" "${RIG_ARGS[@]}" --name "sim-$i" --experiment "$EXPERIMENT" \
      --server "ws://127.0.0.1:$PORT/ws/gateway" &
    pids+=($!)
  done
  RIG_LIST="$RIGS rigs: sim-1 .. sim-$RIGS (GET /api/rigs; the page: ?rig=sim-N)"
fi

cat <<MSG

  sea-lab is running
    page:            http://127.0.0.1:$PORT/
    operator token:  $SEA_OPERATOR_TOKEN
    gateway:         sea-gateway ${RIG_ARGS[*]} --experiment $EXPERIMENT ($RIG_LIST)
    REST:            http://127.0.0.1:$PORT/api/rigs  /api/status?rig=ID  /api/runs?rig=ID
  Ctrl-C stops them all.

MSG
if [[ ${#CLASS_ARGS[@]} -gt 0 ]]; then
  cat <<MSG
  class service on (store $RUNS_DIR/lab.sqlite); a user's token:
    $BIN/sea-server token issue --secret-file $SECRET_FILE --role operator --name alice
  then POST /api/queue {"kind":"sim"} with it (Authorization: Bearer TOKEN), or use it on the page

MSG
fi
wait -n "${pids[@]}"
