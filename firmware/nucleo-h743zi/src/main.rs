//! sea-lab's device firmware on an STM32 Nucleo-H743ZI(2) (Cortex-M7, 480 MHz, double-precision
//! FPU): `sea_device::Firmware` (the device protocol, the same code as the gateway's emulated
//! device and the QEMU rig) on the ST-LINK virtual COM port (USART3), with
//!
//! - the motor encoder on TIM3 (PC6 = A, PC7 = B) and the link encoder on TIM4 (PD12, PD13), x4
//!   quadrature, their 16-bit counters extended to 32 bits at every tick;
//! - the torque on DAC1 channel 1 (PA4): 0 N m at mid-scale, +-`TORQUE_FULL_SCALE_NM` at the rails;
//! - the amplifier enable on PB0 (also the board's green LED LD1), active high;
//! - the control tick on TIM6's interrupt at 1/Ts, top priority; the link in the main loop;
//! - the independent watchdog IWDG1 (50 ms) fed by the tick, so a firmware that stops ticking
//!   drops the stage; the panic handler drives PB0 low before anything else.
//!
//! Untested on hardware (see README.md): it builds, nothing more was run here.

#![no_std]
#![no_main]

extern crate alloc;

use core::cell::RefCell;
use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::interrupt::{free, Mutex};
use embassy_stm32::dac::{DacChannel, Value};
use embassy_stm32::gpio::{Level, Output, Speed};
use embassy_stm32::interrupt;
use embassy_stm32::interrupt::{InterruptExt, Priority};
use embassy_stm32::mode::Blocking;
use embassy_stm32::peripherals::{IWDG1, TIM3, TIM4, TIM6};
use embassy_stm32::time::Hertz;
use embassy_stm32::timer::low_level::{RoundTo, Timer};
use embassy_stm32::timer::qei::{Config as QeiConfig, Qei};
use embassy_stm32::usart::{Config as UartConfig, Uart};
use embassy_stm32::wdg::IndependentWatchdog;
use embedded_alloc::LlffHeap;
use heapless::Deque;
use sea_device::{Board, BoardError, Counts, Device, DeviceConfig, Firmware, FirmwareConfig};

/// The DAC's full scale in N m: the amplifier's analogue command at 0 V and 3.3 V, through the
/// motor's torque constant. Set it for your amplifier before connecting a motor.
const TORQUE_FULL_SCALE_NM: f64 = 0.25;
/// Records between two drains (the ring is drained in every tick).
const RING: usize = 32;
/// Bytes queued for the link.
const TX_BYTES: usize = 16 * 1024;
/// Heap: the run's settings and controller (the golden case peaks at 1.5 KB) and the firmware
/// itself (72 KB, once: 24 KB of protocol state and the fault black box's 48 000 bytes,
/// `sea_device::firmware::BLACKBOX_RECORDS` records).
const HEAP_BYTES: usize = 128 * 1024;

#[global_allocator]
static HEAP: LlffHeap = LlffHeap::empty();
static mut HEAP_MEM: [MaybeUninit<u8>; HEAP_BYTES] = [MaybeUninit::uninit(); HEAP_BYTES];

/// Control ticks so far: the firmware's clock.
static TICKS: AtomicU32 = AtomicU32::new(0);
static TS_US: AtomicU32 = AtomicU32::new(500);

/// The rig's I/O.
struct NucleoBoard {
    motor: Qei<'static, TIM3>,
    link: Qei<'static, TIM4>,
    /// The last 16-bit counters and their 32-bit extensions.
    raw: [u16; 2],
    wide: [i32; 2],
    dac: DacChannel<'static, Blocking>,
    enable: Output<'static>,
}

impl NucleoBoard {
    fn extend(&mut self, i: usize, now: u16) -> i32 {
        // Counts between two ticks stay far below 2^15 (8192 counts/rev at 2 kHz: 2000 rev/s).
        self.wide[i] = self.wide[i].wrapping_add(now.wrapping_sub(self.raw[i]) as i16 as i32);
        self.raw[i] = now;
        self.wide[i]
    }
}

impl Board for NucleoBoard {
    fn read_encoders(&mut self) -> Result<Counts, BoardError> {
        let (m, l) = (self.motor.count(), self.link.count());
        Ok(Counts {
            motor: self.extend(0, m),
            link: self.extend(1, l),
        })
    }
    fn write_torque(&mut self, torque_nm: f64) -> Result<(), BoardError> {
        let x = (torque_nm / TORQUE_FULL_SCALE_NM).clamp(-1.0, 1.0);
        let code = (2048.0 + x * 2047.0) as u16;
        self.dac.set(Value::Bit12Right(code));
        Ok(())
    }
    fn set_power(&mut self, on: bool) -> Result<(), BoardError> {
        if on {
            self.enable.set_high();
        } else {
            self.dac.set(Value::Bit12Right(2048));
            self.enable.set_low();
        }
        Ok(())
    }
    fn now_us(&mut self) -> u64 {
        TICKS.load(Ordering::Relaxed) as u64 * TS_US.load(Ordering::Relaxed) as u64
    }
}

type Fw = Firmware<NucleoBoard, RING>;

/// What the tick interrupt and the link share.
struct Shared {
    fw: alloc::boxed::Box<Fw>,
    tick_timer: Timer<'static, TIM6>,
    watchdog: IndependentWatchdog<'static, IWDG1>,
}

static SHARED: Mutex<RefCell<Option<Shared>>> = Mutex::new(RefCell::new(None));
/// Frames for the link (its own static: an empty ring is all zeros, in `.bss`).
static TX: Mutex<RefCell<Deque<u8, TX_BYTES>>> = Mutex::new(RefCell::new(Deque::new()));

/// The control tick: top priority, once per sample.
#[interrupt]
fn TIM6_DAC() {
    TICKS.fetch_add(1, Ordering::Relaxed);
    free(|cs| {
        if let Some(s) = SHARED.borrow(cs).borrow_mut().as_mut() {
            s.tick_timer.clear_update_interrupt();
            s.watchdog.pet();
            s.fw.timer_tick(&mut *TX.borrow(cs).borrow_mut());
        }
    });
}

#[cortex_m_rt::entry]
fn main() -> ! {
    // SAFETY: once, before any allocation; the region is ours alone.
    unsafe { HEAP.init(core::ptr::addr_of_mut!(HEAP_MEM) as usize, HEAP_BYTES) };
    let p = embassy_stm32::init(Default::default());
    let mut enable = Output::new(p.PB0, Level::Low, Speed::Low);
    enable.set_low();
    let motor = Qei::new(p.TIM3, p.PC6, p.PC7, QeiConfig::default());
    let link = Qei::new(p.TIM4, p.PD12, p.PD13, QeiConfig::default());
    let dac = DacChannel::new_blocking(p.DAC1, p.PA4);
    let raw = [motor.count(), link.count()];
    let board = NucleoBoard {
        motor,
        link,
        raw,
        wide: [raw[0] as i32, raw[1] as i32],
        dac,
        enable,
    };
    let mut uart_cfg = UartConfig::default();
    uart_cfg.baudrate = 1_000_000;
    let Ok(mut uart) = Uart::new_blocking(p.USART3, p.PD9, p.PD8, uart_cfg) else {
        panic!("usart3");
    };
    let Ok(dev) = Device::new(board, DeviceConfig::default()) else {
        panic!("device settings");
    };
    TS_US.store(dev.ts_us() as u32, Ordering::Relaxed);
    let fc = FirmwareConfig::new(
        option_env!("SEA_BUILD_ID").unwrap_or("sea-nucleo-h743zi"),
        [0, 1, 0],
    );
    let fw = alloc::boxed::Box::new(Firmware::new(dev, fc));
    let tick_timer = Timer::new(p.TIM6);
    tick_timer.set_frequency(
        Hertz(1_000_000 / TS_US.load(Ordering::Relaxed)),
        RoundTo::Slower,
    );
    tick_timer.enable_update_interrupt(true);
    let mut watchdog = IndependentWatchdog::new(p.IWDG1, 50_000);
    watchdog.unleash();
    free(|cs| {
        SHARED.borrow(cs).replace(Some(Shared {
            fw,
            tick_timer,
            watchdog,
        }))
    });
    interrupt::TIM6_DAC.set_priority(Priority::P0);
    // SAFETY: the handler exists and the state it shares is behind critical sections.
    unsafe { interrupt::TIM6_DAC.enable() };
    free(|cs| {
        if let Some(s) = SHARED.borrow(cs).borrow_mut().as_mut() {
            s.tick_timer.start();
        }
    });

    let mut chunk = [0u8; 64];
    loop {
        let mut n = 0;
        while n < chunk.len() {
            match embedded_hal_nb::serial::Read::read(&mut uart) {
                Ok(b) => {
                    chunk[n] = b;
                    n += 1;
                }
                Err(_) => break,
            }
        }
        free(|cs| {
            if let Some(s) = SHARED.borrow(cs).borrow_mut().as_mut() {
                let mut tx = TX.borrow(cs).borrow_mut();
                if n > 0 {
                    s.fw.receive(&chunk[..n], &mut *tx);
                } else if tx.is_empty() {
                    // The link is idle: the partial telemetry batch goes now.
                    s.fw.flush(&mut *tx);
                }
            }
        });
        loop {
            let Some(b) = free(|cs| TX.borrow(cs).borrow().front().copied()) else {
                break;
            };
            match embedded_hal_nb::serial::Write::write(&mut uart, b) {
                Ok(()) => {
                    free(|cs| TX.borrow(cs).borrow_mut().pop_front());
                }
                Err(_) => break,
            }
        }
    }
}

/// GPIOB's bit set/reset register (RM0433: GPIOB at 0x5802_0400, BSRR at +0x18).
const GPIOB_BSRR: *mut u32 = 0x5802_0418 as *mut u32;

/// The amplifier enable (PB0) low first, by register, whatever state the drivers are in.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // SAFETY: a write-only register of the MCU; bit 16 resets PB0.
    unsafe { core::ptr::write_volatile(GPIOB_BSRR, 1 << 16) };
    cortex_m::interrupt::disable();
    loop {
        cortex_m::asm::nop();
    }
}
