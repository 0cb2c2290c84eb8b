#!/usr/bin/env bash
# Builds the device firmware (firmware/qemu, thumbv7em-none-eabihf, Cortex-M7 FPU), runs it in
# qemu-system-arm (mps2-an500) on the golden case fig4 and compares its output with the same
# device run natively (`cargo run -p sea-device --example qemu_native`): every line but the
# firmware's `#` measurement lines must match, i.e. the same samples and the same digest of all
# records bit for bit. Then the panic path: a panic with the power stage on must switch it off.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${TMPDIR:-/tmp}/sea-firmware.$$
mkdir -p "$out"
trap 'rm -rf "$out"' EXIT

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
