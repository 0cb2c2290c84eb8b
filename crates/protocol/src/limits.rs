//! Parsing with size limits, per-message validation, and a token-bucket rate limiter.

use crate::error::{ErrorCode, ProtoError};
use serde::de::DeserializeOwned;
use std::time::{Duration, Instant};

/// Checks the ranges of a parsed message (serde already checked the shape).
pub trait Validate {
    /// `Ok` if every field is within its documented range.
    fn validate(&self) -> Result<(), ProtoError>;
}

/// Parses one frame: size limit, JSON shape (unknown fields refused), then [`Validate`].
pub fn parse<T: DeserializeOwned + Validate>(text: &str, max_len: usize) -> Result<T, ProtoError> {
    if text.len() > max_len {
        return Err(ProtoError::new(
            ErrorCode::TooLarge,
            format!(
                "frame of {} bytes exceeds the limit of {max_len}",
                text.len()
            ),
        ));
    }
    let msg: T = serde_json::from_str(text)
        .map_err(|e| ProtoError::new(ErrorCode::Malformed, e.to_string()))?;
    msg.validate()?;
    Ok(msg)
}

/// `Err(not_finite)` unless `v` is finite.
pub fn finite(what: &str, v: f64) -> Result<f64, ProtoError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ProtoError::new(
            ErrorCode::NotFinite,
            format!("{what}: must be finite, got {v}"),
        ))
    }
}

/// `Err` unless `lo < v <= hi` (`lo_open`) or `lo <= v <= hi`, and finite.
pub fn in_range(what: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<f64, ProtoError> {
    finite(what, v)?;
    let ok = if lo_open { v > lo } else { v >= lo } && v <= hi;
    if ok {
        Ok(v)
    } else {
        let open = if lo_open { "(" } else { "[" };
        Err(ProtoError::new(
            ErrorCode::OutOfRange,
            format!("{what}: must be in {open}{lo}, {hi}], got {v}"),
        ))
    }
}

/// `Err(out_of_range)` unless the string has `1..=max` characters.
pub fn text(what: &str, s: &str, max: usize) -> Result<(), ProtoError> {
    let n = s.chars().count();
    if n == 0 || n > max {
        return Err(ProtoError::new(
            ErrorCode::OutOfRange,
            format!("{what}: must have 1..={max} characters, got {n}"),
        ));
    }
    if s.chars().any(|c| c.is_control() || is_invisible_format(c)) {
        return Err(ProtoError::new(
            ErrorCode::OutOfRange,
            format!("{what}: must not contain control, bidi or invisible characters"),
        ));
    }
    Ok(())
}

/// Bidi overrides and isolates, zero-width and other invisible format characters: they make a
/// name look like another one (or reorder what follows it in a log line).
pub fn is_invisible_format(c: char) -> bool {
    matches!(c,
        '\u{00AD}' | '\u{061C}' | '\u{180E}' | '\u{200B}'..='\u{200F}' | '\u{202A}'..='\u{202E}'
        | '\u{2060}'..='\u{2064}' | '\u{2066}'..='\u{206F}' | '\u{FEFF}' | '\u{FFF9}'..='\u{FFFB}')
}

/// Token bucket: `rate_per_s` sustained, `burst` at once.
#[derive(Debug, Clone)]
pub struct RateLimiter {
    rate_per_s: f64,
    burst: f64,
    tokens: f64,
    last: Instant,
    refused: u64,
}

impl RateLimiter {
    /// A full bucket.
    pub fn new(rate_per_s: f64, burst: f64, now: Instant) -> Self {
        Self {
            rate_per_s,
            burst,
            tokens: burst,
            last: now,
            refused: 0,
        }
    }

    /// Limits for browser connections (50/s, bursts of 100).
    pub fn ui(now: Instant) -> Self {
        Self::new(50.0, 100.0, now)
    }

    /// Limits for the gateway (4000/s, bursts of 2000).
    pub fn gateway(now: Instant) -> Self {
        Self::new(4000.0, 2000.0, now)
    }

    /// Takes one token; `false` (and counts a refusal) if the bucket is empty.
    pub fn allow(&mut self, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = now;
        self.tokens = (self.tokens + dt * self.rate_per_s).min(self.burst);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            self.refused += 1;
            false
        }
    }

    /// Messages refused so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Time until one token is available.
    pub fn wait_hint(&self) -> Duration {
        Duration::from_secs_f64(((1.0 - self.tokens) / self.rate_per_s).max(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_refuses_past_burst_then_refills() {
        let t0 = Instant::now();
        let mut r = RateLimiter::new(10.0, 5.0, t0);
        assert_eq!((0..8).filter(|_| r.allow(t0)).count(), 5);
        assert_eq!(r.refused(), 3);
        assert!(r.allow(t0 + Duration::from_millis(150)));
    }

    #[test]
    fn ranges() {
        assert!(in_range("x", 0.0, 0.0, 1.0, true).is_err());
        assert!(in_range("x", 0.0, 0.0, 1.0, false).is_ok());
        assert_eq!(
            in_range("x", f64::NAN, 0.0, 1.0, false).unwrap_err().code,
            ErrorCode::NotFinite
        );
        assert!(text("n", "", 4).is_err());
        assert!(text("n", "abcde", 4).is_err());
        assert!(text("n", "a\nb", 4).is_err());
    }
}
