#!/usr/bin/env bash
# The QEMU firmware as a rig: firmware/qemu on mps2-an500 (Cortex-M7) speaking the device
# protocol on its CMSDK UART0, which QEMU puts behind a pseudo-terminal, with the control tick on
# the CMSDK timer's interrupt at 1/Ts and fig4's truth plant standing in for the motor
# (docs/device.md). Prints the pty's path on the first line of stdout, then runs until killed.
#
#   scripts/qemu-rig.sh                  # build, start, print the pty path
#   sea-gateway --rig serial:PTY ...     # then point a gateway at it (or RIG=qemu scripts/run-lab.sh)
#
# Options: --host-clocked (the device samples on the host's Tick frames, capability host-clocked;
# default: its own timer), --no-build. Environment: QEMU_RIG_LOG=FILE (the firmware's semihosting
# lines: readiness, faults with the watchdog's time on the firmware's clock; default a temporary
# file, named on stderr),
# QEMU_RIG_LINK=PATH (also make PATH a symlink to the pty).
#
# QEMU runs with -icount shift=0 (one instruction = 1 ns of virtual time; the timer and the
# watchdog run on that clock, which follows the host's clock while the guest sleeps in wfi).
set -euo pipefail
cd "$(dirname "$0")/.."
build=1
args=sea,arg=uart
for a in "$@"; do
  case "$a" in
    --host-clocked) args="$args,arg=host-clocked" ;;
    --no-build) build=0 ;;
    *) echo "usage: $0 [--host-clocked] [--no-build]" >&2; exit 2 ;;
  esac
done
if [[ $build == 1 ]]; then
  (cd firmware/qemu && SEA_BUILD_ID="sea-qemu@$(git rev-parse --short HEAD 2>/dev/null || echo unknown)" \
    cargo build --quiet --release) >&2
fi
elf=firmware/qemu/target/thumbv7em-none-eabihf/release/sea-firmware-qemu
# QEMU prints the pty's name and the semihosting lines on its stdout.
log="${QEMU_RIG_LOG:-$(mktemp -t sea-qemu-rig.XXXXXX)}"
[[ -n ${QEMU_RIG_LOG:-} ]] || echo "qemu-rig: firmware output in $log" >&2
err=$(mktemp)
qemu-system-arm -machine mps2-an500 -cpu cortex-m7 -nographic -monitor none -serial pty \
  -icount shift=0 -semihosting-config "enable=on,target=native,arg=$args" -kernel "$elf" \
  >"$log" 2>"$err" &
qpid=$!
trap 'kill $qpid 2>/dev/null || true; rm -f "$err"' EXIT INT TERM
pty=
for _ in $(seq 1 100); do
  pty=$(sed -n 's/^char device redirected to \(\/dev\/pts\/[0-9]*\).*/\1/p' "$log" "$err" | head -n 1)
  [[ -n $pty ]] && break
  kill -0 $qpid 2>/dev/null || { cat "$err" >&2; exit 1; }
  sleep 0.05
done
[[ -n $pty ]] || { echo "qemu printed no pty" >&2; exit 1; }
if [[ -n ${QEMU_RIG_LINK:-} ]]; then ln -sf "$pty" "$QEMU_RIG_LINK"; fi
echo "$pty"
wait $qpid
