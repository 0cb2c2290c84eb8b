//! sea-lab's device firmware on an emulated Cortex-M7 (QEMU `mps2-an500`).
//!
//! Runs `sea_device::Device` in controller-on-device mode on the golden case fig4 ([`case`]),
//! with the core's truth plant as its board, and reports over semihosting: the refused bad
//! settings (codes), one sample every [`case::PRINT_EVERY`] and a digest of every record — lines
//! the host run (`cargo run -p sea-device --example qemu_native`) prints identically — and, on
//! lines starting with `#`, what it measured: SysTick ticks per `Device::tick` (instructions under
//! `-icount`), heap use, allocations after start, stack high-water mark.
//!
//! With the semihosting argument `uart` it is a rig instead ([`rig`]): the device protocol on
//! UART0 with the control tick on timer 0's interrupt (scripts/qemu-rig.sh).
//!
//! No `core::fmt`: numbers are printed by hand ([`out`]); the panic handler switches the power
//! stage off (the enable pin is the MPS2 FPGAIO LED0 register) before reporting.

#![no_std]
#![no_main]

extern crate alloc;

mod case;
mod hw;
mod out;
mod rig;

use core::alloc::{GlobalAlloc, Layout};
use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicUsize, Ordering};
use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::debug;
use embedded_alloc::LlffHeap;
use sea_device::sim::SimBoard;
use sea_device::{Board, BoardError, Counts, Device, Digest, Record};

/// The heap: where `start_on_device` builds the controller (its config's `Vec` of poles, the
/// reference) and the board its disturbance list; in the `uart` mode also the protocol firmware
/// itself (72 KB, once: 24 KB of protocol state and the fault black box's 48 000 bytes,
/// `sea_device::firmware::BLACKBOX_RECORDS` records) and each run's settings. Nothing allocates
/// in the control loop.
const HEAP_BYTES: usize = 128 * 1024;
static mut HEAP_MEM: [MaybeUninit<u8>; HEAP_BYTES] = [MaybeUninit::uninit(); HEAP_BYTES];

/// The heap, counting allocations (so the firmware can show that the loop makes none) and the
/// peak of bytes in use.
struct CountingHeap {
    heap: LlffHeap,
    allocs: AtomicUsize,
    peak: AtomicUsize,
}

// SAFETY: forwards to LlffHeap, which is a valid allocator (single core, critical sections).
unsafe impl GlobalAlloc for CountingHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.allocs.fetch_add(1, Ordering::Relaxed);
        let p = unsafe { self.heap.alloc(layout) };
        self.peak.fetch_max(self.heap.used(), Ordering::Relaxed);
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { self.heap.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static HEAP: CountingHeap = CountingHeap {
    heap: LlffHeap::empty(),
    allocs: AtomicUsize::new(0),
    peak: AtomicUsize::new(0),
};

/// The amplifier-enable output. On a real board: the GPIO driving the power stage's enable
/// input. Here: MPS2 FPGAIO LED0 (bit 0 of the LED register at 0x4002_8000), which QEMU emulates
/// and which reads back, so the panic path can prove it switched off.
const POWER_ENABLE: *mut u32 = 0x4002_8000 as *mut u32;

fn power_enable(on: bool) {
    // SAFETY: a device register of the emulated board, always mapped.
    unsafe { core::ptr::write_volatile(POWER_ENABLE, on as u32) }
}

fn power_enabled() -> bool {
    // SAFETY: as above.
    unsafe { core::ptr::read_volatile(POWER_ENABLE) & 1 == 1 }
}

/// The truth plant, with its power stage wired to the enable pin.
struct QemuBoard {
    sim: SimBoard,
}

impl Board for QemuBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        self.sim.read_encoders()
    }
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        self.sim.write_torque(torque_nm)
    }
    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        power_enable(on);
        self.sim.set_power(on)
    }
    fn now_us(&mut self) -> u64 {
        self.sim.now_us()
    }
}

/// Stack painting: the words below the stack pointer at entry get a pattern; the lowest one
/// overwritten at the end is the high-water mark.
const PAINT: u32 = 0x5EA5_5EA5;
const PAINT_BYTES: usize = 96 * 1024;

extern "C" {
    static _stack_start: u32;
}

fn stack_top() -> usize {
    // Only the address of the linker symbol is taken.
    core::ptr::addr_of!(_stack_start) as usize
}

/// Paints `PAINT_BYTES` below the current frame (leaving 256 bytes for this call itself).
#[inline(never)]
fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize - 256;
    let low = stack_top() - PAINT_BYTES;
    let mut p = low;
    while p < sp {
        // SAFETY: RAM below the live stack, which nothing uses yet.
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// Deepest stack use since [`paint_stack`], bytes from the top of the stack (so `main`'s own
/// frame included); `PAINT_BYTES` means "at least that" (the whole window was overwritten).
pub(crate) fn stack_high_water() -> usize {
    let low = stack_top() - PAINT_BYTES;
    let mut p = low;
    // SAFETY: reading RAM in the painted window.
    while p < stack_top() && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    stack_top() - p
}

/// SysTick ticks of a loop of `n` iterations of two instructions (`subs`, `bne`): with
/// `-icount shift=0` one instruction is 1 ns of virtual time, so this calibrates ticks against
/// instructions.
#[inline(never)]
pub(crate) fn calibrate(n: u32) -> u32 {
    let t0 = SYST::get_current();
    // SAFETY: a register-only countdown loop.
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {0}, {0}, #1",
            "bne 2b",
            inout(reg) n => _,
            options(nomem, nostack),
        );
    }
    let t1 = SYST::get_current();
    t0.wrapping_sub(t1) & 0x00FF_FFFF
}

/// True if the semihosting command line (QEMU `-semihosting-config ...,arg=...`) holds `word`.
fn cmdline_has(word: &[u8]) -> bool {
    let mut buf = [0u8; 128];
    // SAFETY: SYS_GET_CMDLINE writes at most `buf.len()` bytes into `buf`.
    let r = unsafe { cortex_m_semihosting::syscall!(GET_CMDLINE, buf.as_mut_ptr(), buf.len() - 1) };
    r == 0 && buf.windows(word.len()).any(|w| w == word)
}

fn fail(code: u16) -> ! {
    power_enable(false);
    out::text("error ");
    out::code(code);
    out::nl();
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    power_enable(false);
    // SAFETY: called once, before any allocation; the region is ours alone.
    unsafe {
        HEAP.heap
            .init(core::ptr::addr_of_mut!(HEAP_MEM) as usize, HEAP_BYTES)
    };
    paint_stack();

    let mut cp = match cortex_m::Peripherals::take() {
        Some(p) => p,
        None => fail(0xF001),
    };
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_counter();

    if cmdline_has(b"uart") {
        rig::run(cmdline_has(b"host-clocked"), &mut cp.NVIC);
    }

    let c = case::fig4();
    let board = match SimBoard::new(&c.plant, &c.disturbances, c.controller.ts_s) {
        Ok(sim) => QemuBoard { sim },
        Err(e) => fail(sea_device::DeviceError::from(e).code()),
    };
    let mut dev: Device<QemuBoard, 32> = match Device::new(board, case::device_config(&c)) {
        Ok(d) => d,
        Err(e) => fail(e.code()),
    };

    let n = sea_core::math::round(case::SECONDS / c.controller.ts_s) as u32;
    out::text("case fig4 samples ");
    out::dec(n as u64);
    out::nl();
    for bad in case::bad_controllers(&c.controller) {
        match dev.start_on_device(&bad, &c.nominal, &c.reference) {
            Err(e) => {
                out::text("refused ");
                out::code(e.code());
                out::text(if power_enabled() {
                    " power on"
                } else {
                    " power off"
                });
                out::nl();
            }
            Ok(()) => fail(0xF002),
        }
    }
    if let Err(e) = dev.start_on_device(&c.controller, &c.nominal, &c.reference) {
        fail(e.code());
    }
    let heap_used = HEAP.heap.used();
    let heap_peak = HEAP.peak.load(Ordering::Relaxed);
    let allocs_at_start = HEAP.allocs.load(Ordering::Relaxed);
    // What start-up (designs, validation) needed; then measure the loop alone.
    let stack_start = stack_high_water();
    paint_stack();

    let mut digest = Digest::new();
    let mut batch = [Record::default(); 16];
    let (mut tick_sum, mut tick_max, mut plant_sum) = (0u64, 0u32, 0u64);
    for _ in 0..n {
        let t0 = SYST::get_current();
        let r = dev.tick();
        let t1 = SYST::get_current();
        dev.board_mut().sim.advance();
        let t2 = SYST::get_current();
        let dt = t0.wrapping_sub(t1) & 0x00FF_FFFF;
        tick_sum += dt as u64;
        tick_max = tick_max.max(dt);
        plant_sum += (t1.wrapping_sub(t2) & 0x00FF_FFFF) as u64;
        if let Err(f) = r {
            fail(0xE000 | f.code() as u16);
        }
        let got = dev.telemetry().drain_into(&mut batch);
        for rec in &batch[..got] {
            digest.add(rec);
            if rec.seq % case::PRINT_EVERY == 0 {
                out::sample(rec);
            }
        }
    }
    let allocs_in_loop = HEAP.allocs.load(Ordering::Relaxed) - allocs_at_start;
    let stack_loop = stack_high_water();
    out::text("digest ");
    out::hex64(digest.value());
    out::text(" records ");
    out::dec(digest.count());
    out::nl();

    let cal_iters = 1_000_000;
    let cal = calibrate(cal_iters);
    out::text("# systick ticks for 2 x 1000000 instructions: ");
    out::dec(cal as u64);
    out::nl();
    out::text("# Device::tick systick ticks: mean x1000 ");
    out::dec(tick_sum * 1000 / n as u64);
    out::text(" max ");
    out::dec(tick_max as u64);
    out::nl();
    out::text("# plant advance (10 RK4 substeps) systick ticks: mean x1000 ");
    out::dec(plant_sum * 1000 / n as u64);
    out::nl();
    out::text("# heap (bytes): in use after start ");
    out::dec(heap_used as u64);
    out::text(", peak ");
    out::dec(heap_peak as u64);
    out::text(", of ");
    out::dec(HEAP_BYTES as u64);
    out::nl();
    out::text("# allocations in the loop: ");
    out::dec(allocs_in_loop as u64);
    out::nl();
    out::text("# Device<QemuBoard, 32> (in main's frame, bytes): ");
    out::dec(core::mem::size_of::<Device<QemuBoard, 32>>() as u64);
    out::nl();
    // The loop's parts alone (after the digest, so the compared output is unaffected): ticks
    // with the world frozen, then the plant alone.
    paint_stack();
    for _ in 0..200 {
        let _ = dev.tick();
    }
    let stack_tick = stack_high_water();
    paint_stack();
    for _ in 0..200 {
        dev.board_mut().sim.advance();
    }
    let stack_plant = stack_high_water();
    out::text("# stack depth of main's frame (bytes): ");
    out::dec((stack_top() - cortex_m::register::msp::read() as usize) as u64);
    out::nl();
    out::text("# stack high-water mark from the top (bytes): start-up ");
    out::dec(stack_start as u64);
    out::text(", control loop ");
    out::dec(stack_loop as u64);
    out::text(" (Device::tick alone ");
    out::dec(stack_tick as u64);
    out::text(", plant advance alone ");
    out::dec(stack_plant as u64);
    out::text(")");
    out::nl();
    if cmdline_has(b"panic-demo") {
        // The panic path, on request: a panic with the power stage on must switch it off.
        power_enable(true);
        let v: Option<u32> = core::hint::black_box(None);
        let _ = v.expect("panic-demo");
    }
    dev.stop().ok();
    if allocs_in_loop != 0 {
        fail(0xF003);
    }
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::wfi();
    }
}

/// The interrupts (no PAC: cortex-m-rt points every line here, `irqn` says which).
#[exception]
unsafe fn DefaultHandler(irqn: i16) {
    match irqn {
        8 => rig::on_timer(),
        0 => rig::on_uart_rx(),
        _ => {}
    }
}

/// Power stage off first, then say so and leave. No formatting of the panic message.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    power_enable(false);
    out::text("panic: power stage ");
    out::text(if power_enabled() { "ON" } else { "off" });
    out::nl();
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
