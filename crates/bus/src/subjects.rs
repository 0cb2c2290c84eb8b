//! The subject scheme: `sea.<lab>.<rig>.<kind>`.
//!
//! - `<lab>`: the lab's name, 1..32 characters of `[A-Za-z0-9_-]` (a deployment's prefix: one
//!   NATS cluster may carry several labs, each with its own permissions on `sea.<lab>.>`);
//! - `<rig>`: the rig's id (its gateway's `RigInfo.name`) with every byte outside
//!   `[A-Za-z0-9_-]` written `%HH` (so `sim.1` is `sim%2E1`): a NATS token may not hold `.`,
//!   `*`, `>` or white space, and the escape keeps distinct ids distinct;
//! - `<kind>`: [`Kind`].
//!
//! A subscriber to every rig of a lab uses `sea.<lab>.*.<kind>` ([`Subjects::every_rig`]).

use crate::BusError;

/// What a message on a rig's subject carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// A telemetry batch (`ServerToUi::Telemetry` JSON, as the page gets it).
    Sample,
    /// A drive-state change (`{"state": .., "fault": ..}`).
    Drive,
    /// A run started or ended (`ServerToUi::RunStarted` / `RunEnded` JSON).
    Run,
    /// An audit-log line (`ServerToUi::Log` JSON).
    Log,
    /// The rig's periodic status (`ServerToUi::Status` JSON).
    Status,
    /// The rig's presence, every [`crate::remote::PRESENCE_EVERY`] while its server holds it
    /// ([`crate::remote::Presence`] JSON): an edge's directory of rigs.
    Presence,
    /// A frame of the rig's server for one browser on an edge (a `ServerToUi` JSON; the
    /// [`crate::remote::TO_HEADER`] header names the edge and its connection).
    Direct,
    /// An operator's request from an edge to the rig's server (NATS request/reply,
    /// [`crate::remote::Request`] JSON, answered with a [`crate::remote::Reply`]).
    Cmd,
}

impl Kind {
    /// Every kind.
    pub const ALL: [Kind; 8] = [
        Kind::Sample,
        Kind::Drive,
        Kind::Run,
        Kind::Log,
        Kind::Status,
        Kind::Presence,
        Kind::Direct,
        Kind::Cmd,
    ];

    /// The subject's last token.
    pub fn token(self) -> &'static str {
        match self {
            Kind::Sample => "sample",
            Kind::Drive => "drive",
            Kind::Run => "run",
            Kind::Log => "log",
            Kind::Status => "status",
            Kind::Presence => "presence",
            Kind::Direct => "direct",
            Kind::Cmd => "cmd",
        }
    }

    /// The kind of a subject's last token.
    pub fn from_token(t: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.token() == t)
    }
}

/// Longest lab name, characters.
pub const MAX_LAB: usize = 32;
/// Longest rig id, characters (as `RigInfo.name`).
pub const MAX_RIG: usize = 64;

fn plain(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_' || b == b'-'
}

/// The subjects of one lab.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subjects {
    lab: String,
}

impl Subjects {
    /// The scheme for lab `lab` (1..=[`MAX_LAB`] characters of `[A-Za-z0-9_-]`).
    pub fn new(lab: &str) -> Result<Self, BusError> {
        if lab.is_empty() || lab.len() > MAX_LAB || !lab.bytes().all(plain) {
            return Err(BusError::Name(format!(
                "lab name {lab:?}: 1..{MAX_LAB} characters of A-Z a-z 0-9 _ -"
            )));
        }
        Ok(Self { lab: lab.into() })
    }

    /// The lab's name.
    pub fn lab(&self) -> &str {
        &self.lab
    }

    /// The subject of `kind` messages of rig `rig` (1..=[`MAX_RIG`] characters, no control
    /// characters).
    pub fn rig(&self, rig: &str, kind: Kind) -> Result<String, BusError> {
        Ok(format!(
            "sea.{}.{}.{}",
            self.lab,
            encode_rig(rig)?,
            kind.token()
        ))
    }

    /// The wildcard subject of `kind` messages of every rig of the lab.
    pub fn every_rig(&self, kind: Kind) -> String {
        format!("sea.{}.*.{}", self.lab, kind.token())
    }

    /// The wildcard subject of everything of the lab (`sea.<lab>.>`).
    pub fn everything(&self) -> String {
        format!("sea.{}.>", self.lab)
    }

    /// The rig and kind of one of this lab's subjects.
    pub fn parse(&self, subject: &str) -> Option<(String, Kind)> {
        let mut t = subject.split('.');
        if t.next()? != "sea" || t.next()? != self.lab {
            return None;
        }
        let rig = decode_rig(t.next()?)?;
        let kind = Kind::from_token(t.next()?)?;
        t.next().is_none().then_some((rig, kind))
    }
}

/// A rig id as a subject token (`%HH` for every byte outside `[A-Za-z0-9_-]`).
pub fn encode_rig(rig: &str) -> Result<String, BusError> {
    if rig.is_empty() || rig.chars().count() > MAX_RIG || rig.chars().any(char::is_control) {
        return Err(BusError::Name(format!(
            "rig id {rig:?}: 1..{MAX_RIG} characters, no control characters"
        )));
    }
    let mut s = String::with_capacity(rig.len());
    for b in rig.bytes() {
        if plain(b) {
            s.push(b as char);
        } else {
            s.push_str(&format!("%{b:02X}"));
        }
    }
    Ok(s)
}

/// The rig id of a subject token ([`encode_rig`]'s inverse; `None` if it is not one's output).
pub fn decode_rig(token: &str) -> Option<String> {
    let b = token.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            let v = u8::from_str_radix(hex, 16).ok()?;
            if plain(v) || hex.bytes().any(|c| c.is_ascii_lowercase()) {
                return None; // not canonical: two tokens would name one rig
            }
            out.push(v);
            i += 3;
        } else if plain(b[i]) {
            out.push(b[i]);
            i += 1;
        } else {
            return None;
        }
    }
    let s = String::from_utf8(out).ok()?;
    (!s.is_empty()).then_some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scheme_round_trips_every_kind_and_escaped_ids() {
        let s = Subjects::new("lab-1").unwrap();
        for rig in ["sim-1", "sim.1", "a%b", "bench 3", "Ü-rig", "x*y>z"] {
            for k in Kind::ALL {
                let subj = s.rig(rig, k).unwrap();
                assert_eq!(subj.split('.').count(), 4, "{subj}");
                assert!(!subj.contains(['*', '>', ' ']), "{subj}");
                assert_eq!(s.parse(&subj), Some((rig.to_string(), k)), "{subj}");
            }
        }
        assert_eq!(
            s.rig("sim.1", Kind::Sample).unwrap(),
            "sea.lab-1.sim%2E1.sample"
        );
        assert_eq!(s.every_rig(Kind::Drive), "sea.lab-1.*.drive");
    }

    #[test]
    fn bad_names_and_foreign_subjects_are_refused() {
        assert!(Subjects::new("").is_err());
        assert!(Subjects::new("a.b").is_err());
        assert!(Subjects::new(&"x".repeat(33)).is_err());
        let s = Subjects::new("lab").unwrap();
        assert!(s.rig("", Kind::Log).is_err());
        assert!(s.rig("a\nb", Kind::Log).is_err());
        assert!(s.rig(&"r".repeat(65), Kind::Log).is_err());
        for subj in [
            "sea.other.sim.sample",
            "sea.lab.sim.unknown",
            "sea.lab.sim.sample.extra",
            "sea.lab.sim%2e1.sample", // lower-case escape: not canonical
            "sea.lab.sim%41.sample",  // an escaped plain byte: not canonical
            "sea.lab.sim%2.sample",
            "nats.lab.sim.sample",
        ] {
            assert_eq!(s.parse(subj), None, "{subj}");
        }
    }
}
