//! Semihosting output without `core::fmt`: text, decimal, hex and one sample line. Each call
//! writes its bytes straight to the host's stdout (no buffer, no formatting machinery).

use cortex_m_semihosting::hio;
use sea_device::Record;

/// Writes raw bytes (a host that is gone is not the firmware's problem: ignored).
fn bytes(b: &[u8]) {
    if let Ok(mut s) = hio::hstdout() {
        let _ = s.write_all(b);
    }
}

/// Writes text.
pub fn text(s: &str) {
    bytes(s.as_bytes());
}

/// Ends a line.
pub fn nl() {
    bytes(b"\n");
}

/// `v` in decimal.
pub fn dec(mut v: u64) {
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    bytes(&buf[i..]);
}

fn hex(v: u64, digits: usize) {
    let mut buf = [0u8; 16];
    for (i, b) in buf[..digits].iter_mut().enumerate() {
        let nib = (v >> (4 * (digits - 1 - i))) & 0xf;
        *b = b"0123456789abcdef"[nib as usize];
    }
    bytes(&buf[..digits]);
}

/// `v` as 16 lowercase hex digits.
pub fn hex64(v: u64) {
    hex(v, 16);
}

/// An error code as `0x` and 4 hex digits.
pub fn code(c: u16) {
    text("0x");
    hex(c as u64, 4);
}

/// `sample SEQ q2 BITS u BITS tau_mis_hat BITS` (f64 as their IEEE bits).
pub fn sample(r: &Record) {
    text("sample ");
    dec(r.seq as u64);
    text(" q2 ");
    hex64(r.q2.to_bits());
    text(" u ");
    hex64(r.u.to_bits());
    text(" tau_mis_hat ");
    hex64(r.tau_mis_hat.to_bits());
    nl();
}
