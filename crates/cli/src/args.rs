//! A small, strict argument parser: `--key=value`, `--key value` and bare flags; anything unknown
//! is an error.

use anyhow::{anyhow, bail, Result};
use std::collections::BTreeMap;

/// Parsed command line of one subcommand.
pub struct Args {
    pub positional: Vec<String>,
    opts: BTreeMap<String, String>,
    flags: Vec<String>,
    /// Values of options that may be given more than once, in order.
    repeated: Vec<(String, String)>,
}

impl Args {
    /// Parses `raw` given the option names that take a value and the bare flags.
    pub fn parse(raw: &[String], valued: &[&str], flags: &[&str]) -> Result<Self> {
        Self::parse_repeated(raw, valued, &[], flags)
    }

    /// [`Args::parse`] where the options in `repeated` may be given many times ([`Args::all`]).
    pub fn parse_repeated(
        raw: &[String],
        valued: &[&str],
        repeated: &[&str],
        flags: &[&str],
    ) -> Result<Self> {
        let mut a = Args {
            positional: vec![],
            opts: BTreeMap::new(),
            flags: vec![],
            repeated: vec![],
        };
        let mut it = raw.iter().peekable();
        while let Some(arg) = it.next() {
            if let Some(body) = arg.strip_prefix("--") {
                let (key, inline) = match body.split_once('=') {
                    Some((k, v)) => (k.to_string(), Some(v.to_string())),
                    None => (body.to_string(), None),
                };
                if repeated.contains(&key.as_str()) || valued.contains(&key.as_str()) {
                    let v = match inline {
                        Some(v) => v,
                        None => it
                            .next()
                            .cloned()
                            .ok_or_else(|| anyhow!("--{key} needs a value"))?,
                    };
                    if repeated.contains(&key.as_str()) {
                        a.repeated.push((key, v));
                    } else if a.opts.insert(key.clone(), v).is_some() {
                        bail!("--{key} given twice");
                    }
                } else if flags.contains(&key.as_str()) && inline.is_none() {
                    a.flags.push(key);
                } else {
                    bail!("unknown option --{key}");
                }
            } else {
                a.positional.push(arg.clone());
            }
        }
        Ok(a)
    }
    pub fn get(&self, k: &str) -> Option<&str> {
        self.opts.get(k).map(|s| s.as_str())
    }
    /// Every value of the repeatable option `k`, in command-line order.
    pub fn all(&self, k: &str) -> Vec<&str> {
        self.repeated
            .iter()
            .filter(|(key, _)| key == k)
            .map(|(_, v)| v.as_str())
            .collect()
    }
    pub fn flag(&self, k: &str) -> bool {
        self.flags.iter().any(|f| f == k)
    }
    pub fn f64(&self, k: &str) -> Result<Option<f64>> {
        match self.get(k) {
            None => Ok(None),
            Some(s) => {
                let v: f64 = s
                    .trim()
                    .parse()
                    .map_err(|_| anyhow!("--{k}: not a number: {s:?}"))?;
                if !v.is_finite() {
                    bail!("--{k}: must be finite, got {s}");
                }
                Ok(Some(v))
            }
        }
    }
}

/// Parses a pole list like `-100,-100,-75+20j,-75-20j`.
pub fn poles(s: &str) -> Result<Vec<sea_core::gains::Pole>> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            let parse = |t: &str| -> Result<f64> {
                let v: f64 = t
                    .parse()
                    .map_err(|_| anyhow!("--poles: not a number: {p:?}"))?;
                if !v.is_finite() {
                    bail!("--poles: must be finite, got {p}");
                }
                Ok(v)
            };
            if let Some(body) = p.strip_suffix('j') {
                // split at the last sign that is not the leading one or an exponent's
                let bytes = body.as_bytes();
                let idx = (1..bytes.len())
                    .rev()
                    .find(|&i| {
                        (bytes[i] == b'+' || bytes[i] == b'-')
                            && bytes[i - 1] != b'e'
                            && bytes[i - 1] != b'E'
                    })
                    .ok_or_else(|| anyhow!("--poles: bad complex pole {p:?} (write -75+20j)"))?;
                Ok(sea_core::gains::Pole {
                    re: parse(&body[..idx])?,
                    im: parse(&body[idx..])?,
                })
            } else {
                Ok(sea_core::gains::Pole::real(parse(p)?))
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_options_flags_and_poles() {
        let raw: Vec<String> = [
            "fig4",
            "--poles=-1,-2,-3+4j,-3-4j",
            "--json",
            "--out",
            "x.csv",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let a = Args::parse(&raw, &["poles", "out"], &["json"]).unwrap();
        assert_eq!(a.positional, vec!["fig4"]);
        assert!(a.flag("json"));
        assert_eq!(a.get("out"), Some("x.csv"));
        let p = poles(a.get("poles").unwrap()).unwrap();
        assert_eq!(p[2], sea_core::gains::Pole { re: -3.0, im: 4.0 });
        assert_eq!(p[3], sea_core::gains::Pole { re: -3.0, im: -4.0 });
        assert!(Args::parse(&["--bogus".to_string()], &[], &[]).is_err());
        assert!(poles("-1,abc").is_err());
        assert!(poles("nan").is_err());
    }
}
