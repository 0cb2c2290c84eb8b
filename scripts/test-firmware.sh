#!/usr/bin/env bash
# Builds the device firmware (firmware/qemu, thumbv7em-none-eabihf, Cortex-M7 FPU), runs it in
# qemu-system-arm (mps2-an500) on the golden case fig4 and compares its output with the same
# device run natively (`cargo run -p sea-device --example qemu_native`): every line but the
# firmware's `#` measurement lines must match, i.e. the same samples and the same digest of all
# records bit for bit. Then the panic path: a panic with the power stage on must switch it off.
# Then the same binary as a rig (scripts/qemu-rig.sh: the device protocol on its UART, its
# control tick on the CMSDK timer's interrupt), checked through the gateway's link code over
# QEMU's pty (`cargo run -p sea-gateway --example qemu_chain`): line noise counted, a fig4
# controller-on-device run bit-identical to the offline simulation, a gateway killed mid-run ->
# the firmware's watchdog switches the power stage off (its own report, checked below) and its
# fault black box goes out on the UART.
# SEA_QEMU_CHAIN_SECONDS (default 12) sets the length of the fig4 run. Last, the whole lab
# against the firmware started host-clocked (`cargo test -p sea-server --test qemu_chain`):
# server + gateway + QEMU, a fig4 run recorded bit for bit, a gateway process killed mid-run
# (run ended, recording kept, the firmware's watchdog off on its own clock).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${TMPDIR:-/tmp}/sea-firmware.$$
mkdir -p "$out"
rig=
trap '[[ -n $rig ]] && kill $rig 2>/dev/null; rm -rf "$out"' EXIT

cargo fmt --check --manifest-path firmware/qemu/Cargo.toml
(cd firmware/qemu && cargo build --quiet --release)
elf=firmware/qemu/target/thumbv7em-none-eabihf/release/sea-firmware-qemu
qemu=(qemu-system-arm -machine mps2-an500 -cpu cortex-m7 -nographic -monitor none -serial none
      -icount shift=0 -kernel "$elf")

timeout 300 "${qemu[@]}" -semihosting-config enable=on,target=native >"$out/qemu.txt"
cargo run --quiet -p sea-device --example qemu_native >"$out/native.txt"
grep '^#' "$out/qemu.txt"
if ! diff <(grep -v '^#' "$out/qemu.txt") "$out/native.txt"; then
  echo "firmware in QEMU and the native run differ" >&2
  exit 1
fi
echo "QEMU and native: $(grep -c . "$out/native.txt") lines identical ($(grep '^digest' "$out/native.txt"))"

set +e
timeout 60 "${qemu[@]}" -semihosting-config enable=on,target=native,arg=sea,arg=panic-demo >"$out/panic.txt"
rc=$?
set -e
if [ "$rc" -ne 1 ] || [ "$(tail -n 1 "$out/panic.txt")" != "panic: power stage off" ]; then
  echo "panic path: exit $rc, last line: $(tail -n 1 "$out/panic.txt")" >&2
  exit 1
fi
echo "panic handler: power stage off, exit 1"

cargo build --quiet -p sea-gateway --example qemu_chain
QEMU_RIG_LOG="$out/rig.log" bash scripts/qemu-rig.sh --no-build >"$out/rig.pty" &
rig=$!
for _ in $(seq 1 100); do [[ -s "$out/rig.pty" ]] && break; sleep 0.1; done
pty=$(head -n 1 "$out/rig.pty")
[[ -n $pty ]] || { echo "the QEMU rig printed no pty" >&2; exit 1; }
timeout 170 target/debug/examples/qemu_chain check "$pty" "${SEA_QEMU_CHAIN_SECONDS:-12}"
kill $rig; wait $rig 2>/dev/null || true; rig=
# The firmware's own account of the kill: its watchdog (100 ms, the hello's watchdog_ms) on its
# own clock, at most one sample (500 us) late, and the enable pin read back off.
line=$(grep -m1 '^# fault 1 watchdog' "$out/rig.log" || true)
us=$(sed -n 's/.*: \([0-9]*\) us after the last host frame.*/\1/p' <<<"$line")
if [[ -z $us || $us -lt 100000 || $us -gt 100500 || $line != *"power stage off" ]]; then
  echo "watchdog after the kill: ${line:-no fault reported}" >&2
  cat "$out/rig.log" >&2
  exit 1
fi
echo "firmware watchdog after the kill: $us us of silence on its own clock, power stage off (read back)"
# The fault black box: the firmware froze its last samples (at most 1000) at the watchdog fault
# and put every chunk of them on its UART (docs/device-protocol.md, "Fault black box"). The kill
# comes early in the example's second run, so the box holds that run's samples: at least the
# 200 of the watchdog's 100 ms of silence, at most the ring's 1000.
bb=$(grep -m1 '^# black box sent' "$out/rig.log" || true)
n=$(sed -n 's/^# black box sent: \([0-9]*\) records$/\1/p' <<<"$bb")
if [[ -z $n || $n -lt 200 || $n -gt 1000 ]]; then
  echo "black box after the watchdog fault: ${bb:-not sent}" >&2
  exit 1
fi
echo "firmware black box after the watchdog fault: $n records sent"
# The rig's own timer interrupt in the controller-on-device run (firmware/nucleo-h743zi/README.md).
grep '^# rig tick' "$out/rig.log" | head -n 1

# The lab: server + gateway + the firmware host-clocked.
cargo build --quiet -p sea-gateway --bin sea-gateway
QEMU_RIG_LOG="$out/lab.log" bash scripts/qemu-rig.sh --no-build --host-clocked >"$out/lab.pty" &
rig=$!
for _ in $(seq 1 100); do [[ -s "$out/lab.pty" ]] && break; sleep 0.1; done
pty=$(head -n 1 "$out/lab.pty")
[[ -n $pty ]] || { echo "the QEMU rig printed no pty" >&2; exit 1; }
SEA_QEMU_RIG_PTY="$pty" SEA_GATEWAY_BIN="$PWD/target/debug/sea-gateway" \
  timeout 300 cargo test --quiet -p sea-server --test qemu_chain -- --ignored --nocapture 2>&1 | grep -v '^$'
kill $rig; wait $rig 2>/dev/null || true; rig=
line=$(grep -m1 '^# fault 1 watchdog' "$out/lab.log" || true)
if [[ $line != *": 500500 us after the last host frame, power stage off" ]]; then
  echo "watchdog after the gateway's kill: ${line:-no fault reported}" >&2
  exit 1
fi
echo "firmware watchdog after the gateway process was killed: 500500 us on its own clock (host-clocked: 500 ms), power stage off"

# The real board's firmware (firmware/nucleo-h743zi, embassy-stm32): built for its target, not
# flashed; its flash and RAM use printed.
(cd firmware/nucleo-h743zi && cargo fmt --check && cargo build --quiet --release)
board=firmware/nucleo-h743zi/target/thumbv7em-none-eabihf/release/sea-firmware-nucleo-h743zi
llvm-size -A "$board" | awk '$1==".vector_table"||$1==".text"||$1==".rodata"||$1==".data"{f+=$2} $1==".data"||$1==".bss"{r+=$2}
  END {print "nucleo-h743zi firmware built: flash " f " bytes, static RAM " r " bytes (not flashed: no board here)"}'
