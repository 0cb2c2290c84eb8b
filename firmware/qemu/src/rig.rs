//! The firmware as a rig (semihosting argument `uart`): the device protocol
//! (`sea_device::Firmware`, the same code as the gateway's emulated device) on UART0, the control
//! tick on timer 0's interrupt at 1/Ts, fig4's truth plant standing in for the motor.
//!
//! ```text
//! UART0 RX irq --byte--> RX ring --main loop--> Firmware::receive --frames--> TX ring
//! timer 0 irq (1/Ts, top priority) ------------> Firmware::timer_tick ------> TX ring
//! main loop: TX ring --> UART0 DATA while the transmitter has room; else wfi
//! ```
//!
//! QEMU writes each UART byte to the pty with its own system call, in the vCPU's thread: about
//! 50 kB/s on the 2-core test machine, where full telemetry at 2 kHz needs 168 kB/s. Under
//! `-icount` those calls take no virtual time, so the firmware's clock (and its 2 kHz timer)
//! simply runs slower than the host's, about 0.3x, and nothing is lost. A partial telemetry
//! batch leaves as soon as the UART is idle, so the host sees a sample every ~2 ms, not a batch
//! of eight every ~15 ms.
//!
//! With `host-clocked` the device samples on the host's `Tick` frames instead (capability
//! `HOST_CLOCKED`), and its timer only runs its watchdog. Events the tests check (faults, with the
//! watchdog's time on the firmware's own clock and the enable pin read back) are printed over
//! semihosting on lines starting with `#`.

use crate::{case, fail, out, power_enable, power_enabled};
use alloc::boxed::Box;
use core::cell::RefCell;
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::interrupt::{free, Mutex};
use cortex_m::peripheral::SYST;
use heapless::Deque;
use sea_device::sim::SimWorld;
use sea_device::{Board, BoardError, Counts, Device, DeviceConfig, Firmware, FirmwareConfig};

/// The device's heartbeat watchdog on its own clock: a real board's 10 ms would trip on a loaded
/// test machine's scheduling of QEMU and the gateway; 100 ms does not. A host-clocked device
/// waits for a host that also waits for the server's command of each sample (`--lockstep`):
/// 500 ms, as the gateway's emulated device. The hello says which.
const WATCHDOG_S: f64 = 0.1;
const WATCHDOG_HOST_CLOCKED_S: f64 = 0.5;
/// Records between two drains (the ring is drained in every tick).
const RING: usize = 32;
/// Bytes queued for the UART: 24 full telemetry frames.
const TX_BYTES: usize = 16 * 1024;
const RX_BYTES: usize = 1024;

/// Timer interrupts so far: the firmware's clock.
static TIMER_TICKS: AtomicU32 = AtomicU32::new(0);
/// SysTick ticks the simulated world's sample took in the current timer interrupt (not the
/// firmware's cost: a real board's motor moves by itself).
static WORLD_SYST: AtomicU32 = AtomicU32::new(0);
/// The firmware's own cost of the timer interrupts during controller-on-device runs: SysTick ticks
/// summed, the largest, and how many.
static TICK_COST: Mutex<RefCell<(u64, u32, u64)>> = Mutex::new(RefCell::new((0, 0, 0)));
static TS_US: AtomicU32 = AtomicU32::new(500);

/// fig4's truth plant, its enable wired to the power pin, its clock the control timer.
struct QemuRigBoard {
    world: SimWorld,
}

impl Board for QemuRigBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        self.world.read_encoders()
    }
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        self.world.write_torque(torque_nm)
    }
    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        power_enable(on);
        self.world.set_power(on)
    }
    fn now_us(&mut self) -> u64 {
        TIMER_TICKS.load(Ordering::Relaxed) as u64 * TS_US.load(Ordering::Relaxed) as u64
    }
    fn advance_world(&mut self, run_sample: Option<u64>) {
        let t0 = SYST::get_current();
        self.world.advance_world(run_sample);
        let dt = t0.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF;
        WORLD_SYST.fetch_add(dt, Ordering::Relaxed);
    }
    fn home(&mut self) {
        self.world.home()
    }
}

type Fw = Firmware<QemuRigBoard, RING>;

/// On the heap, built once at start: a static `Option<Fw>` would be initialised data (its `None`
/// is not all zeros), 23 KB of flash for nothing; a `None` box is a null pointer, in `.bss`.
static FW: Mutex<RefCell<Option<Box<Fw>>>> = Mutex::new(RefCell::new(None));
static TX: Mutex<RefCell<Deque<u8, TX_BYTES>>> = Mutex::new(RefCell::new(Deque::new()));
static RX: Mutex<RefCell<Deque<u8, RX_BYTES>>> = Mutex::new(RefCell::new(Deque::new()));

/// The firmware's version: this crate's.
fn version() -> [u16; 3] {
    let p = |s: &str| s.parse().unwrap_or(0);
    [
        p(env!("CARGO_PKG_VERSION_MAJOR")),
        p(env!("CARGO_PKG_VERSION_MINOR")),
        p(env!("CARGO_PKG_VERSION_PATCH")),
    ]
}

/// `sea-qemu` and the build id (`SEA_BUILD_ID` at build time, e.g. the git commit).
fn device_id() -> &'static str {
    match option_env!("SEA_BUILD_ID") {
        Some(id) => id,
        None => "sea-qemu",
    }
}

/// Timer 0: one control period.
pub fn on_timer() {
    crate::hw::timer_ack();
    TIMER_TICKS.fetch_add(1, Ordering::Relaxed);
    free(|cs| {
        if let Some(fw) = FW.borrow(cs).borrow_mut().as_mut() {
            WORLD_SYST.store(0, Ordering::Relaxed);
            let t0 = SYST::get_current();
            fw.timer_tick(&mut *TX.borrow(cs).borrow_mut());
            let dt = t0.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF;
            if fw.device().state() == sea_device::State::OnDevice {
                let own = dt.saturating_sub(WORLD_SYST.load(Ordering::Relaxed));
                let mut c = TICK_COST.borrow(cs).borrow_mut();
                *c = (c.0 + own as u64, c.1.max(own), c.2 + 1);
            }
        }
    });
}

/// UART0 receive: the byte into the RX ring (a full ring drops it; the host's next frame
/// resynchronises, and the decoder counts the broken one).
pub fn on_uart_rx() {
    while let Some(b) = crate::hw::uart_read() {
        free(|cs| {
            let _ = RX.borrow(cs).borrow_mut().push_back(b);
        });
    }
}

/// Runs the rig; never returns.
pub fn run(host_clocked: bool, nvic: &mut cortex_m::peripheral::NVIC) -> ! {
    let c = case::fig4();
    let world = match SimWorld::new(&c.plant, &c.disturbances, c.controller.ts_s) {
        Ok(w) => w,
        Err(e) => fail(sea_device::DeviceError::from(e).code()),
    };
    let cfg = DeviceConfig {
        heartbeat_timeout_s: if host_clocked {
            WATCHDOG_HOST_CLOCKED_S
        } else {
            WATCHDOG_S
        },
        ..case::device_config(&c)
    };
    let dev = match Device::new(QemuRigBoard { world }, cfg) {
        Ok(d) => d,
        Err(e) => fail(e.code()),
    };
    let ts_us = dev.ts_us() as u32;
    TS_US.store(ts_us, Ordering::Relaxed);
    let mut fc = FirmwareConfig::new(device_id(), version());
    fc.host_clocked = host_clocked;
    fc.emulated = true;
    let fw = Box::new(Firmware::new(dev, fc));
    free(|cs| FW.borrow(cs).replace(Some(fw)));
    crate::hw::uart_init();
    crate::hw::timer_init(ts_us);
    crate::hw::irq_enable(nvic);
    out::text("# uart rig ready: ");
    out::text(device_id());
    out::text(if host_clocked {
        ", host-clocked"
    } else {
        ", own clock"
    });
    out::nl();
    // The firmware (with its black box) is built on the stack before it is boxed: what that took.
    out::text("# stack high-water mark after start-up (bytes): ");
    out::dec(crate::stack_high_water() as u64);
    out::nl();

    // SysTick against instructions (`-icount shift=0`), for the tick cost printed after a run.
    let cal = crate::calibrate(1_000_000);
    let mut faults_seen = 0;
    let mut runs_seen = 0;
    let mut blackbox_sending = false;
    loop {
        let mut chunk = [0u8; 64];
        let n = free(|cs| {
            let mut rx = RX.borrow(cs).borrow_mut();
            let mut n = 0;
            while n < chunk.len() {
                match rx.pop_front() {
                    Some(b) => {
                        chunk[n] = b;
                        n += 1;
                    }
                    None => break,
                }
            }
            n
        });
        let counters = free(|cs| {
            let mut fw = FW.borrow(cs).borrow_mut();
            let fw = fw.as_mut()?;
            let mut tx = TX.borrow(cs).borrow_mut();
            if n > 0 {
                fw.receive(&chunk[..n], &mut *tx);
            } else if tx.is_empty() {
                // The UART is idle: the partial batch goes now (a busy UART lets batches grow
                // to 8 samples; a host-clocked device answers each burst of ticks at once).
                fw.flush(&mut *tx);
            }
            Some((fw.counters(), fw.blackbox_pending(), fw.blackbox_len()))
        });
        if let Some((c, pending, records)) = counters {
            // A new fault froze the black box. Its chunks go out as the UART drains, from the
            // timer interrupt too; a UART nobody reads (the host gone) drains at once, so the
            // whole of it can have left before this loop looks: then it says so now.
            if c.faults != faults_seen {
                blackbox_sending = true;
            }
            if blackbox_sending && !pending {
                // Its last chunk is in the TX ring: `# black box sent: N records`.
                out::text("# black box sent: ");
                out::dec(records as u64);
                out::text(" records");
                out::nl();
                blackbox_sending = false;
            }
            if c.runs != runs_seen {
                runs_seen = c.runs;
                report_tick_cost(cal);
            }
            if c.faults != faults_seen {
                faults_seen = c.faults;
                report_fault(&c);
            }
        }
        let mut sent = 0;
        while crate::hw::uart_tx_ready() {
            match free(|cs| TX.borrow(cs).borrow_mut().pop_front()) {
                Some(b) => {
                    crate::hw::uart_write(b);
                    sent += 1;
                }
                None => break,
            }
        }
        let idle = n == 0 && sent == 0 && free(|cs| TX.borrow(cs).borrow().is_empty());
        if idle {
            cortex_m::asm::wfi();
        }
    }
}

/// `# rig tick in runs: ...`: the firmware's own SysTick cost per timer interrupt during runs
/// (`Firmware::timer_tick` less the simulated world's sample) and the calibration that turns it
/// into instructions.
fn report_tick_cost(cal: u32) {
    let (sum, max, n) = free(|cs| *TICK_COST.borrow(cs).borrow());
    out::text("# rig tick in runs (Firmware::timer_tick less the world's sample) systick ticks: mean x1000 ");
    out::dec(sum * 1000 / n.max(1));
    out::text(" max ");
    out::dec(max as u64);
    out::text(" over ");
    out::dec(n);
    out::text(" ticks; systick ticks for 2 x 1000000 instructions: ");
    out::dec(cal as u64);
    out::nl();
}

/// `# fault N at tick T: S us after the last host frame (firmware clock), power stage off`.
fn report_fault(c: &sea_device::firmware::Counters) {
    let Some((at_us, tick)) = c.fault_at else {
        return;
    };
    out::text("# fault ");
    out::dec(c.faults);
    out::text(if c.watchdog_trips > 0 {
        " watchdog"
    } else {
        " other"
    });
    out::text(" at tick ");
    out::dec(tick);
    out::text(": ");
    out::dec(at_us.saturating_sub(c.last_frame_us));
    out::text(" us after the last host frame, power stage ");
    out::text(if power_enabled() { "ON" } else { "off" });
    out::nl();
}
