//! # sea-device-protocol
//!
//! Must never: allocate, or act on a frame it has not checked (version byte, CRC-32C and COBS
//! framing first; a bad frame is counted and dropped).
//!
//! The byte-stream protocol between the gateway and a rig's microcontroller (USB CDC serial,
//! UART, or a pseudo-terminal for the emulated device); `docs/device-protocol.md` is its prose
//! version. `no_std`, and nothing here allocates.
//!
//! A frame on the wire is
//!
//! ```text
//! COBS( version:u8 | postcard(message) | CRC-32C(version | message), little endian ) 0x00
//! ```
//!
//! COBS makes `0x00` the frame delimiter, so a receiver that lost bytes (a replugged cable, line
//! noise) resynchronises at the next zero; the CRC rejects corrupted frames; the version byte is
//! the first byte of every frame, so a frame of another version is recognised and dropped
//! before its body is interpreted. These three rules never change between versions.
//!
//! ```
//! use sea_device_protocol::{Decoder, Encoder, HostToDevice, Command};
//! let mut enc = Encoder::new();
//! let bytes = enc.encode(&HostToDevice::Command(Command::Arm)).unwrap().to_vec();
//! let mut dec = Decoder::new();
//! let mut frames = 0;
//! for &b in &bytes {
//!     // A message may borrow the decoder's buffer: use it before the next byte.
//!     if let Some(r) = dec.push_msg::<HostToDevice>(b) {
//!         assert_eq!(r, Ok(HostToDevice::Command(Command::Arm)));
//!         frames += 1;
//!     }
//! }
//! assert_eq!(frames, 1);
//! ```

#![no_std]
#![forbid(unsafe_code)]

mod batch;
mod msg;
#[cfg(feature = "settings")]
pub mod settings;

pub use batch::Batch;
pub use msg::{
    caps, BlackBoxChunk, BlackBoxRecord, Command, CompactSample, DeviceHello, DeviceState,
    DeviceToHost, FaultCode, HostToDevice, Meas, RunMode, Settings, TelemetryEncoding,
    TelemetrySample, BLACKBOX_BATCH, TELEMETRY_BATCH,
};

use serde::{Deserialize, Serialize};

/// The protocol version: the first byte of every frame, and `protocol` in both hellos.
/// Version 2: telemetry samples carry the references `q1_ref`, `q2_ref`, `flat`.
pub const VERSION: u8 = 2;
/// Largest frame before encoding (version, message, CRC), bytes.
pub const MAX_PAYLOAD: usize = 4096;
/// Largest encoded frame without its delimiter, bytes (COBS adds one byte per 254).
pub const MAX_ENCODED: usize = cobs::max_encoding_length(MAX_PAYLOAD);
/// Largest settings JSON, bytes.
pub const MAX_SETTINGS_JSON: usize = 3072;
/// Bytes of version and CRC around a message.
pub const OVERHEAD: usize = 1 + 4;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Why a frame was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Not valid COBS (a zero inside, or a code byte pointing past the end).
    Cobs,
    /// Shorter than version + CRC.
    TooShort,
    /// The CRC does not match (flipped bits, truncated or merged frames).
    Crc,
    /// Longer than [`MAX_ENCODED`] before its delimiter.
    Oversized,
    /// A valid frame of another protocol version (carried).
    Version(u8),
    /// The CRC matched but the message does not decode (unknown variant, trailing bytes).
    Malformed,
    /// The message does not fit the output buffer (encoder only).
    TooLarge,
}

/// What the decoder has seen (cumulative).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeStats {
    /// Bytes fed.
    pub bytes: u64,
    /// Frames decoded.
    pub frames: u64,
    /// Frames dropped as invalid COBS.
    pub cobs: u64,
    /// Frames dropped as too short.
    pub too_short: u64,
    /// Frames dropped for a CRC mismatch.
    pub crc: u64,
    /// Frames dropped as oversized.
    pub oversized: u64,
    /// Frames dropped for another protocol version.
    pub version: u64,
    /// Frames dropped because the message did not decode.
    pub malformed: u64,
}

impl DecodeStats {
    /// Every dropped frame.
    pub fn errors(&self) -> u64 {
        self.cobs + self.too_short + self.crc + self.oversized + self.version + self.malformed
    }

    fn count(&mut self, e: FrameError) {
        match e {
            FrameError::Cobs => self.cobs += 1,
            FrameError::TooShort => self.too_short += 1,
            FrameError::Crc => self.crc += 1,
            FrameError::Oversized => self.oversized += 1,
            FrameError::Version(_) => self.version += 1,
            FrameError::Malformed | FrameError::TooLarge => self.malformed += 1,
        }
    }
}

/// Builds a frame of any `version` around an already serialised `body` into `out`, delimiter included. [`Encoder`] uses it with
/// [`VERSION`]; tests and tools use it to make frames of other versions.
pub fn frame_into(
    version: u8,
    body: &[u8],
    scratch: &mut [u8],
    out: &mut [u8],
) -> Result<usize, FrameError> {
    let n = body.len() + OVERHEAD;
    if n > MAX_PAYLOAD || n > scratch.len() {
        return Err(FrameError::TooLarge);
    }
    scratch[0] = version;
    scratch[1..1 + body.len()].copy_from_slice(body);
    let crc = CRC.checksum(&scratch[..1 + body.len()]);
    scratch[1 + body.len()..n].copy_from_slice(&crc.to_le_bytes());
    let m = cobs::try_encode(&scratch[..n], out).map_err(|_| FrameError::TooLarge)?;
    if m >= out.len() {
        return Err(FrameError::TooLarge);
    }
    out[m] = 0;
    Ok(m + 1)
}

/// Encodes messages into frames (owns its buffers: no allocation, ~8 KiB).
pub struct Encoder {
    body: [u8; MAX_PAYLOAD],
    scratch: [u8; MAX_PAYLOAD],
    out: [u8; MAX_ENCODED + 1],
}

impl Default for Encoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Encoder {
    /// A new encoder.
    pub const fn new() -> Self {
        Self {
            body: [0; MAX_PAYLOAD],
            scratch: [0; MAX_PAYLOAD],
            out: [0; MAX_ENCODED + 1],
        }
    }

    /// The frame of `msg`, delimiter included.
    pub fn encode<T: Serialize>(&mut self, msg: &T) -> Result<&[u8], FrameError> {
        let body = postcard::to_slice(msg, &mut self.body[..MAX_PAYLOAD - OVERHEAD])
            .map_err(|_| FrameError::TooLarge)?;
        let n = body.len();
        let m = frame_into(VERSION, &self.body[..n], &mut self.scratch, &mut self.out)?;
        Ok(&self.out[..m])
    }
}

/// Reassembles frames from a byte stream, one byte at a time, in a fixed buffer.
pub struct Decoder {
    buf: [u8; MAX_ENCODED],
    len: usize,
    overflow: bool,
    stats: DecodeStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// A decoder waiting for the start of a frame.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflow: false,
            stats: DecodeStats {
                bytes: 0,
                frames: 0,
                cobs: 0,
                too_short: 0,
                crc: 0,
                oversized: 0,
                version: 0,
                malformed: 0,
            },
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// Forgets a partial frame (after a reconnection).
    pub fn clear(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Feeds one byte. At a delimiter, returns the message body of the frame that ended (version
    /// and CRC checked and removed), or why it was dropped (counted in [`Decoder::stats`]).
    /// Empty frames (two delimiters in a row) are ignored: a sender may prefix a zero to flush a
    /// receiver's partial frame.
    pub fn push(&mut self, byte: u8) -> Option<Result<&[u8], FrameError>> {
        match self.push_range(byte)? {
            Ok(range) => {
                self.stats.frames += 1;
                Some(Ok(&self.buf[range]))
            }
            Err(e) => Some(Err(e)),
        }
    }

    /// [`Decoder::push`], then decodes the body as `T` (a body that does not decode is counted
    /// as malformed).
    pub fn push_msg<'s, T: Deserialize<'s>>(
        &'s mut self,
        byte: u8,
    ) -> Option<Result<T, FrameError>> {
        let range = match self.push_range(byte)? {
            Ok(r) => r,
            Err(e) => return Some(Err(e)),
        };
        let Self { buf, stats, .. } = self;
        let buf: &'s [u8; MAX_ENCODED] = buf;
        match postcard::from_bytes::<T>(&buf[range]) {
            Ok(m) => {
                stats.frames += 1;
                Some(Ok(m))
            }
            Err(_) => {
                stats.count(FrameError::Malformed);
                Some(Err(FrameError::Malformed))
            }
        }
    }

    /// The byte bookkeeping; at a delimiter, the checked body's range in `buf` (errors counted).
    fn push_range(&mut self, byte: u8) -> Option<Result<core::ops::Range<usize>, FrameError>> {
        self.stats.bytes += 1;
        if byte != 0 {
            if self.len == self.buf.len() {
                self.overflow = true;
            } else if !self.overflow {
                self.buf[self.len] = byte;
                self.len += 1;
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.clear();
        if overflow {
            self.stats.count(FrameError::Oversized);
            return Some(Err(FrameError::Oversized));
        }
        if len == 0 {
            return None;
        }
        let r = check(&mut self.buf[..len]);
        if let Err(e) = r {
            self.stats.count(e);
        }
        Some(r)
    }
}

/// COBS-decodes `frame` in place and checks length, CRC and version; the body's range.
fn check(frame: &mut [u8]) -> Result<core::ops::Range<usize>, FrameError> {
    let n = cobs::decode_in_place(frame).map_err(|_| FrameError::Cobs)?;
    if n < OVERHEAD {
        return Err(FrameError::TooShort);
    }
    let crc = u32::from_le_bytes([frame[n - 4], frame[n - 3], frame[n - 2], frame[n - 1]]);
    if CRC.checksum(&frame[..n - 4]) != crc {
        return Err(FrameError::Crc);
    }
    if frame[0] != VERSION {
        return Err(FrameError::Version(frame[0]));
    }
    Ok(1..n - 4)
}

/// Decodes one message body (what [`Decoder::push`] returned).
pub fn decode<'a, T: Deserialize<'a>>(body: &'a [u8]) -> Result<T, FrameError> {
    postcard::from_bytes(body).map_err(|_| FrameError::Malformed)
}
