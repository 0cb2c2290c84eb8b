//! The QEMU firmware's golden run (firmware/qemu) on the host: same case, same device, same
//! output lines (without the firmware's `#` measurement lines), so that `scripts/test.sh` can
//! compare the two bit for bit with `diff`.
//!
//! `cargo run -p sea-device --example qemu_native`

extern crate alloc;

#[allow(dead_code, missing_docs)]
#[path = "../../../firmware/qemu/src/case.rs"]
mod case;

use sea_device::sim::SimBoard;
use sea_device::{Device, DeviceError, Digest, Record};

fn main() -> Result<(), String> {
    // The firmware's build writes these values from the same file (firmware/qemu/build.rs).
    let e = sea_experiment::builtin("fig4").ok_or("scenarios/fig4.json does not load")?;
    let c = case::Case::of(e).for_firmware();
    let board =
        SimBoard::new(&c.plant, &c.disturbances, c.controller.ts_s).map_err(|e| e.to_string())?;
    let mut dev: Device<SimBoard, 32> =
        Device::new(board, case::device_config(&c)).map_err(|e| format!("{:#06x}", e.code()))?;
    let n = (case::SECONDS / c.controller.ts_s).round() as u32;
    println!("case fig4 samples {n}");
    for bad in case::bad_controllers(&c.controller) {
        let e: DeviceError = dev
            .start_on_device(&bad, &c.nominal, &c.reference)
            .err()
            .ok_or("a bad setting was accepted")?;
        let power = if dev.board().output().1 { "on" } else { "off" };
        println!("refused {:#06x} power {power}", e.code());
    }
    dev.start_on_device(&c.controller, &c.nominal, &c.reference)
        .map_err(|e| format!("{:#06x}", e.code()))?;
    let mut digest = Digest::new();
    let mut batch = [Record::default(); 16];
    for _ in 0..n {
        dev.tick().map_err(|f| format!("fault {}", f.code()))?;
        dev.board_mut().advance();
        let got = dev.telemetry().drain_into(&mut batch);
        for r in &batch[..got] {
            digest.add(r);
            if r.seq % case::PRINT_EVERY == 0 {
                println!(
                    "sample {} q2 {:016x} u {:016x} tau_mis_hat {:016x}",
                    r.seq,
                    r.q2.to_bits(),
                    r.u.to_bits(),
                    r.tau_mis_hat.to_bits()
                );
            }
        }
    }
    println!("digest {:016x} records {}", digest.value(), digest.count());
    Ok(())
}
