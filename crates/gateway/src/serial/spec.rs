//! Where a device is: `serial:PATH[,baud=N][,telemetry=..][,timeout_ms=N]`, and what the kind
//! of link (USB CDC, UART, pseudo-terminal) implies for its measurement timeout.

use anyhow::{bail, Context};
use sea_device_protocol::TelemetryEncoding;
use std::time::Duration;

/// Default baud rate (ignored by USB CDC and pseudo-terminals).
pub const DEFAULT_BAUD: u32 = 1_000_000;
/// Events the reader thread queues before it drops (and counts) the newest.
pub const EVENT_QUEUE: usize = 8192;
/// How long the handshake waits for the device's hello.
pub const HELLO_TIMEOUT: Duration = Duration::from_secs(2);

/// What carries the bytes, which sets the default measurement timeout
/// ([`LinkKind::default_meas_timeout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// USB CDC (no `baud=` given): 1 ms bus frames, round trips of 1-2 ms.
    UsbCdc,
    /// A UART (a `baud=` given), usually behind a USB-UART adapter with its own latency timer
    /// (FTDI: 16 ms by default).
    Uart,
    /// A pseudo-terminal (`/dev/pts/N`, or a link to one): a software device on this machine,
    /// whose latency is the machine's scheduler's (a bare echo measured p99 7 ms under load).
    Pty,
}

impl LinkKind {
    /// How long a tick waits for a fresh measurement by default on this kind of link: well
    /// above its round trip, so that a trip means a stalled stream, not a slow one.
    pub fn default_meas_timeout(self) -> Duration {
        match self {
            LinkKind::UsbCdc => Duration::from_millis(20),
            LinkKind::Uart => Duration::from_millis(50),
            LinkKind::Pty => Duration::from_millis(250),
        }
    }
}

/// Longest measurement timeout `timeout_ms=` accepts, ms.
pub const MAX_MEAS_TIMEOUT_MS: u64 = 60_000;

/// `serial:/dev/ttyACM0[,baud=N][,telemetry=full|compact][,timeout_ms=N]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialSpec {
    /// Device path (a stable one such as `/dev/serial/by-id/...` survives replugging).
    pub path: String,
    /// Baud rate (UART only).
    pub baud: u32,
    /// Telemetry of controller-on-device runs (if the device offers compact telemetry):
    /// `telemetry=`, else compact when a `baud` under [`COMPACT_BELOW_BAUD`] is given (a UART
    /// that cannot carry the full samples at 2 kHz), else full.
    pub telemetry: TelemetryEncoding,
    /// What carries the bytes (a `baud=` makes it a UART, a pseudo-terminal path a pty).
    pub kind: LinkKind,
    /// `timeout_ms=`: how long a tick waits for a fresh measurement (default: the link kind's,
    /// [`LinkKind::default_meas_timeout`]).
    pub meas_timeout: Option<Duration>,
}

/// A UART slower than this (given with `baud=`) gets compact telemetry unless `telemetry=full`:
/// full samples at 2 kHz need 168 kB/s, 1.68 Mbaud at 10 bits per byte.
pub const COMPACT_BELOW_BAUD: u32 = 2_000_000;

impl SerialSpec {
    /// Parses `serial:PATH[,baud=N][,telemetry=..][,timeout_ms=N]` (the `serial:` prefix is
    /// optional).
    pub fn parse(s: &str) -> anyhow::Result<Self> {
        let s = s.strip_prefix("serial:").unwrap_or(s);
        let mut parts = s.split(',');
        let path = parts.next().unwrap_or_default().to_string();
        if path.is_empty() {
            bail!("serial rig needs a device path: serial:/dev/ttyACM0[,baud=N]");
        }
        let mut baud = DEFAULT_BAUD;
        let (mut baud_given, mut telemetry, mut meas_timeout) = (false, None, None);
        for p in parts {
            match p.split_once('=') {
                Some(("baud", v)) => {
                    baud = v.parse().with_context(|| format!("baud={v:?}"))?;
                    if baud == 0 {
                        bail!("baud must be positive");
                    }
                    baud_given = true;
                }
                Some(("telemetry", "full")) => telemetry = Some(TelemetryEncoding::Full),
                Some(("telemetry", "compact")) => telemetry = Some(TelemetryEncoding::Compact),
                Some(("timeout_ms", v)) => meas_timeout = Some(parse_timeout_ms(v)?),
                _ => bail!(
                    "unknown serial option {p:?} \
                     (known: baud=N, telemetry=full|compact, timeout_ms=N)"
                ),
            }
        }
        let telemetry = telemetry.unwrap_or(if baud_given && baud < COMPACT_BELOW_BAUD {
            TelemetryEncoding::Compact
        } else {
            TelemetryEncoding::Full
        });
        let kind = if baud_given {
            LinkKind::Uart
        } else if is_pty(&path) {
            LinkKind::Pty
        } else {
            LinkKind::UsbCdc
        };
        Ok(Self {
            path,
            baud,
            telemetry,
            kind,
            meas_timeout,
        })
    }

    /// The measurement timeout of this link: `timeout_ms=`, else the link kind's default.
    pub fn meas_timeout(&self) -> Duration {
        self.meas_timeout
            .unwrap_or_else(|| self.kind.default_meas_timeout())
    }
}

/// `timeout_ms=`'s value: 1..=[`MAX_MEAS_TIMEOUT_MS`].
pub fn parse_timeout_ms(v: &str) -> anyhow::Result<Duration> {
    let ms: u64 = v.parse().with_context(|| format!("timeout_ms={v:?}"))?;
    if !(1..=MAX_MEAS_TIMEOUT_MS).contains(&ms) {
        bail!("timeout_ms must be 1..={MAX_MEAS_TIMEOUT_MS}, got {ms}");
    }
    Ok(Duration::from_millis(ms))
}

/// A pseudo-terminal's slave (`/dev/pts/N`), directly or through a link.
fn is_pty(path: &str) -> bool {
    let real = std::fs::canonicalize(path).unwrap_or_else(|_| path.into());
    real.starts_with("/dev/pts")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        assert_eq!(
            SerialSpec::parse("serial:/dev/ttyACM0").unwrap(),
            SerialSpec {
                path: "/dev/ttyACM0".into(),
                baud: DEFAULT_BAUD,
                telemetry: TelemetryEncoding::Full,
                kind: LinkKind::UsbCdc,
                meas_timeout: None,
            }
        );
        // The measurement timeout: a property of the link, by kind unless given.
        let timeout = |s: &str| SerialSpec::parse(s).unwrap().meas_timeout();
        assert_eq!(timeout("serial:/dev/ttyACM0"), Duration::from_millis(20));
        assert_eq!(timeout("serial:/x,baud=115200"), Duration::from_millis(50));
        assert_eq!(timeout("serial:/x,timeout_ms=7"), Duration::from_millis(7));
        assert_eq!(
            SerialSpec::parse("serial:/dev/pts/3").unwrap().kind,
            LinkKind::Pty
        );
        assert_eq!(timeout("serial:/dev/pts/3"), Duration::from_millis(250));
        let t = |s: &str| SerialSpec::parse(s).unwrap().telemetry;
        assert_eq!(t("serial:/x,baud=1000000"), TelemetryEncoding::Compact);
        assert_eq!(
            t("serial:/x,baud=1000000,telemetry=full"),
            TelemetryEncoding::Full
        );
        assert_eq!(t("serial:/x,baud=3000000"), TelemetryEncoding::Full);
        assert_eq!(t("serial:/x,telemetry=compact"), TelemetryEncoding::Compact);
        assert_eq!(
            SerialSpec::parse("serial:/dev/ttyUSB1,baud=115200")
                .unwrap()
                .baud,
            115_200
        );
        for bad in [
            "serial:",
            "serial:/dev/x,baud=0",
            "serial:/dev/x,parity=odd",
            "serial:/x,baud=q",
            "serial:/x,telemetry=tiny",
            "serial:/x,timeout_ms=0",
            "serial:/x,timeout_ms=60001",
            "serial:/x,timeout_ms=-1",
        ] {
            assert!(SerialSpec::parse(bad).is_err(), "{bad}");
        }
    }
}
