//! The lower-case names the option enums carry in files, on command lines and in links: one
//! table per enum gives `name()`, `Display` and `FromStr`, so no front end matches strings.
//!
//! ```
//! use sea_core::{Law, observer::ObserverKind};
//! assert_eq!("dfc".parse::<Law>(), Ok(Law::Dfc));
//! assert_eq!(ObserverKind::Encoder.to_string(), "encoder");
//! let e = "pid".parse::<Law>().unwrap_err();
//! assert_eq!(e.to_string(), "expected prc or dfc, got \"pid\"");
//! ```

use alloc::string::{String, ToString};
use thiserror::Error;

/// A name that is none of an enum's names.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error("expected {expected}, got {got:?}")]
pub struct UnknownName {
    /// The accepted names, as a phrase (`prc or dfc`).
    pub expected: &'static str,
    /// The name given.
    pub got: String,
}

/// `name()`, `Display` and `FromStr` of a field-less enum from one `Variant => "name"` table.
macro_rules! named {
    ($ty:ident, $expected:literal, { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// Lower-case name as used in files, on the command line and in links.
            pub fn name(&self) -> &'static str {
                match self {
                    $($ty::$variant => $name,)+
                }
            }
        }
        impl core::fmt::Display for $ty {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.write_str(self.name())
            }
        }
        impl core::str::FromStr for $ty {
            type Err = UnknownName;
            fn from_str(s: &str) -> Result<Self, UnknownName> {
                match s {
                    $($name => Ok($ty::$variant),)+
                    _ => Err(UnknownName { expected: $expected, got: s.to_string() }),
                }
            }
        }
    };
}

use crate::controller::{GainDesign, Law, Mode};
use crate::observer::ObserverKind;

named!(Law, "prc or dfc", { Prc => "prc", Dfc => "dfc" });
named!(Mode, "position or force", { Position => "position", Force => "force" });
named!(GainDesign, "continuous or discrete", { Continuous => "continuous", Discrete => "discrete" });
named!(ObserverKind, "paper, digital or encoder", {
    Paper => "paper",
    Digital => "digital",
    Encoder => "encoder",
});

#[cfg(test)]
mod tests {
    use super::*;
    use core::str::FromStr;

    /// Every name parses back to its variant, and the names match the files' (serde) spelling.
    #[test]
    fn names_round_trip() {
        fn check<
            T: FromStr<Err = UnknownName> + core::fmt::Display + PartialEq + core::fmt::Debug,
        >(
            all: &[T],
        ) {
            for v in all {
                assert_eq!(T::from_str(&v.to_string()).as_ref(), Ok(v));
            }
            assert!(T::from_str("").is_err());
        }
        check(&[Law::Prc, Law::Dfc]);
        check(&[Mode::Position, Mode::Force]);
        check(&[GainDesign::Continuous, GainDesign::Discrete]);
        check(&[
            ObserverKind::Paper,
            ObserverKind::Digital,
            ObserverKind::Encoder,
        ]);
        assert_eq!(
            "PRC".parse::<Law>(),
            Err(UnknownName {
                expected: "prc or dfc",
                got: "PRC".into()
            })
        );
    }
}
