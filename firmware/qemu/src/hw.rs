//! The mps2-an500 peripherals the UART rig uses, by register (no PAC): the CMSDK APB UART0 (the
//! host link, QEMU's first `-serial`), the CMSDK APB timer 0 (the control tick at 1/Ts) and the
//! NVIC lines of both. Addresses and interrupt numbers: QEMU's `hw/arm/mps2.c` and ARM's AN500
//! application note (UART0 0x4000_4000, RX IRQ 0; timer 0 0x4000_0000, IRQ 8; 25 MHz APB clock).

use cortex_m::interrupt::InterruptNumber;
use cortex_m::peripheral::NVIC;

const UART0: usize = 0x4000_4000;
const TIMER0: usize = 0x4000_0000;
/// The APB clock of the timers and UARTs.
pub const PCLK_HZ: u32 = 25_000_000;

// CMSDK APB UART registers.
const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;

// CMSDK APB timer registers.
const T_CTRL: usize = 0x00;
const T_VALUE: usize = 0x04;
const T_RELOAD: usize = 0x08;
const T_INTCLEAR: usize = 0x0C;
const T_CTRL_EN: u32 = 1 << 0;
const T_CTRL_INT_EN: u32 = 1 << 3;

fn write(addr: usize, v: u32) {
    // SAFETY: a device register of the emulated board, always mapped.
    unsafe { core::ptr::write_volatile(addr as *mut u32, v) }
}

fn read(addr: usize) -> u32 {
    // SAFETY: as above.
    unsafe { core::ptr::read_volatile(addr as *const u32) }
}

/// The two interrupt lines the rig uses.
#[derive(Debug, Clone, Copy)]
pub enum Irq {
    /// UART0 receive.
    Uart0Rx = 0,
    /// Timer 0.
    Timer0 = 8,
}

// SAFETY: the numbers are the board's interrupt lines.
unsafe impl InterruptNumber for Irq {
    fn number(self) -> u16 {
        self as u16
    }
}

/// UART0: transmitter and receiver on, receive interrupt on (the baud divisor only has to be
/// valid: QEMU does not model the line rate).
pub fn uart_init() {
    write(UART0 + BAUDDIV, 16);
    write(UART0 + CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN);
}

/// True if the transmitter can take a byte.
pub fn uart_tx_ready() -> bool {
    read(UART0 + STATE) & STATE_TX_FULL == 0
}

/// Sends one byte (the caller checked [`uart_tx_ready`]).
pub fn uart_write(b: u8) {
    write(UART0 + DATA, b as u32);
}

/// The received byte, if one is waiting (clears the receive interrupt).
pub fn uart_read() -> Option<u8> {
    if read(UART0 + STATE) & STATE_RX_FULL == 0 {
        return None;
    }
    let b = read(UART0 + DATA) as u8;
    write(UART0 + INTCLEAR, INT_RX);
    Some(b)
}

/// Timer 0 interrupts every `period_us` µs (reloads by itself).
pub fn timer_init(period_us: u32) {
    let reload = period_us * (PCLK_HZ / 1_000_000) - 1;
    write(TIMER0 + T_CTRL, 0);
    write(TIMER0 + T_RELOAD, reload);
    write(TIMER0 + T_VALUE, reload);
    write(TIMER0 + T_INTCLEAR, 1);
    write(TIMER0 + T_CTRL, T_CTRL_EN | T_CTRL_INT_EN);
}

/// Acknowledges timer 0's interrupt.
pub fn timer_ack() {
    write(TIMER0 + T_INTCLEAR, 1);
}

/// Enables both lines, the control tick above the link (a lower number is more urgent).
pub fn irq_enable(nvic: &mut NVIC) {
    // SAFETY: the handlers exist (`DefaultHandler` dispatches) and the shared state they touch
    // is behind critical sections.
    unsafe {
        nvic.set_priority(Irq::Timer0, 0x00);
        nvic.set_priority(Irq::Uart0Rx, 0x40);
        NVIC::unmask(Irq::Timer0);
        NVIC::unmask(Irq::Uart0Rx);
    }
}
