//! NATS credentials, from a file or the environment, never from a command line: a process's
//! arguments are visible to every user of the machine (`ps`), its environment and its files
//! only to its owner.
//!
//! A credentials file holds one of:
//! - `user=NAME` and `password=SECRET` lines (`#` starts a comment);
//! - an NKey user seed (one line starting `SU`), as `nk -gen user` writes it;
//! - a NATS `.creds` file (a user JWT and its seed, as `nsc` writes it).
//!
//! The environment: `SEA_NATS_USER` with `SEA_NATS_PASSWORD`, or `SEA_NATS_NKEY` (a seed).

use crate::BusError;
use std::path::Path;

/// How the publisher or a subscriber authenticates to NATS.
#[derive(Clone, PartialEq, Eq, Default)]
pub enum Auth {
    /// No credentials (a NATS server that needs none: tests, a laptop).
    #[default]
    None,
    /// User and password.
    UserPassword {
        /// User.
        user: String,
        /// Password.
        password: String,
    },
    /// An NKey user seed.
    NKey(String),
    /// A `.creds` file's text (JWT and seed).
    Creds(String),
}

impl std::fmt::Debug for Auth {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Auth::None => f.write_str("Auth::None"),
            Auth::UserPassword { user, .. } => write!(f, "Auth::UserPassword({user}, ***)"),
            Auth::NKey(_) => f.write_str("Auth::NKey(***)"),
            Auth::Creds(_) => f.write_str("Auth::Creds(***)"),
        }
    }
}

impl Auth {
    /// Reads a credentials file (see the module's formats).
    pub fn from_file(path: &Path) -> Result<Self, BusError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| BusError::Credentials(format!("{}: {e}", path.display())))?;
        Self::parse(&text).map_err(|e| BusError::Credentials(format!("{}: {e}", path.display())))
    }

    /// Parses a credentials file's text.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text.contains("-----BEGIN NATS USER JWT-----") {
            return Ok(Auth::Creds(text.to_string()));
        }
        let lines: Vec<&str> = text
            .lines()
            .map(|l| l.split('#').next().unwrap_or("").trim())
            .filter(|l| !l.is_empty())
            .collect();
        if let [seed] = lines.as_slice() {
            if seed.starts_with("SU") && !seed.contains('=') {
                return Ok(Auth::NKey(seed.to_string()));
            }
        }
        let (mut user, mut password) = (None, None);
        for l in &lines {
            match l.split_once('=') {
                Some(("user", v)) => user = Some(v.trim().to_string()),
                Some(("password", v)) => password = Some(v.trim().to_string()),
                _ => return Err(
                    "expected `user=` and `password=` lines, an NKey seed (SU...) or a .creds file"
                        .into(),
                ),
            }
        }
        match (user, password) {
            (Some(user), Some(password)) if !user.is_empty() && !password.is_empty() => {
                Ok(Auth::UserPassword { user, password })
            }
            _ => Err("both `user=` and `password=` are needed, neither empty".into()),
        }
    }

    /// From the environment (`SEA_NATS_USER` + `SEA_NATS_PASSWORD`, or `SEA_NATS_NKEY`), if set.
    pub fn from_env() -> Result<Option<Self>, BusError> {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        match (var("SEA_NATS_USER"), var("SEA_NATS_PASSWORD"), var("SEA_NATS_NKEY")) {
            (None, None, None) => Ok(None),
            (Some(user), Some(password), None) => Ok(Some(Auth::UserPassword { user, password })),
            (None, None, Some(seed)) if seed.starts_with("SU") => Ok(Some(Auth::NKey(seed))),
            _ => Err(BusError::Credentials(
                "set SEA_NATS_USER and SEA_NATS_PASSWORD together, or SEA_NATS_NKEY (an SU... seed) alone"
                    .into(),
            )),
        }
    }

    /// The connect options with these credentials (for a client of its own: an edge's, the
    /// rig server's remote operators').
    pub fn options(&self) -> Result<async_nats::ConnectOptions, BusError> {
        let o = async_nats::ConnectOptions::new();
        Ok(match self {
            Auth::None => o,
            Auth::UserPassword { user, password } => {
                o.user_and_password(user.clone(), password.clone())
            }
            Auth::NKey(seed) => o.nkey(seed.clone()),
            Auth::Creds(text) => o
                .credentials(text)
                .map_err(|e| BusError::Credentials(e.to_string()))?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_of_each_form_parse_and_bad_ones_say_why() {
        assert_eq!(
            Auth::parse("# lab bus\nuser=rig-server\npassword=s3cret\n").unwrap(),
            Auth::UserPassword {
                user: "rig-server".into(),
                password: "s3cret".into()
            }
        );
        assert_eq!(
            Auth::parse("SUAEXAMPLESEED\n").unwrap(),
            Auth::NKey("SUAEXAMPLESEED".into())
        );
        assert!(matches!(
            Auth::parse("-----BEGIN NATS USER JWT-----\nx\n------END NATS USER JWT------\n"),
            Ok(Auth::Creds(_))
        ));
        assert!(Auth::parse("user=a\n").unwrap_err().contains("both"));
        assert!(Auth::parse("token=x\n").unwrap_err().contains("expected"));
        assert!(Auth::parse("").is_err());
    }

    #[test]
    fn debug_hides_secrets() {
        let a = Auth::UserPassword {
            user: "u".into(),
            password: "hunter2".into(),
        };
        assert!(!format!("{a:?}").contains("hunter2"));
        assert!(!format!("{:?}", Auth::NKey("SUSECRET".into())).contains("SUSECRET"));
    }
}
