//! Per-user signed tokens: an admin issues each booking its own credential with a role, the
//! holder's name, a not-before and an expiry, signed with HMAC-SHA256 under the server's secret
//! (`sea-server token issue`). The server verifies the signature and the times, shows the name
//! from the token (not the one the client declares), and refuses revoked ones (`sea-server token
//! revoke`, a line in `<runs>/revoked.txt` that the server re-reads every second, dropping the
//! connections that use it). The static tokens keep working for a single bench.
//!
//! Format: `sea1.<base64url(claims JSON)>.<base64url(HMAC-SHA256(secret, "sea1." + claims))>`.

use base64::engine::general_purpose::URL_SAFE_NO_PAD as B64;
use base64::Engine;
use hmac::{Hmac, Mac};
use sea_protocol::ui::Role;
use serde::{Deserialize, Serialize};
use sha2::Sha256;

/// Prefix of a signed token.
pub const PREFIX: &str = "sea1.";
/// Smallest secret accepted, bytes.
pub const MIN_SECRET: usize = 16;
/// Longest validity of a signed token (`exp - nbf`), s: 90 days. `sea-server token issue`
/// refuses a longer `--valid-for`, and the server refuses a token that claims one.
pub const MAX_VALIDITY_S: u64 = 90 * 86_400;

/// What a signed token says.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Claims {
    /// `operator` or `viewer`.
    pub role: Role,
    /// The holder's name, shown to everyone.
    pub name: String,
    /// Not valid before, s since the Unix epoch.
    pub nbf: u64,
    /// Not valid from, s since the Unix epoch.
    pub exp: u64,
    /// Token id, for revocation.
    pub jti: String,
    /// The holder's group (the class service's policies; absent: `default`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// `admin`: the holder may use the class service's admin routes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scope: Option<String>,
}

/// Why a signed token was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum TokenError {
    /// Not of the format, or the signature does not match.
    Invalid,
    /// Before `nbf`.
    NotYet,
    /// At or after `exp`.
    Expired,
    /// Its `jti` is revoked.
    Revoked,
}

impl std::fmt::Display for TokenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TokenError::Invalid => "invalid signed token",
            TokenError::NotYet => "signed token not valid yet",
            TokenError::Expired => "signed token expired",
            TokenError::Revoked => "signed token revoked",
        })
    }
}

fn mac(secret: &[u8]) -> Hmac<Sha256> {
    <Hmac<Sha256> as Mac>::new_from_slice(secret).expect("HMAC takes any key length")
}

/// Signs `claims` with `secret`.
pub fn issue(secret: &[u8], claims: &Claims) -> String {
    let body = B64.encode(serde_json::to_vec(claims).expect("claims serialise"));
    let signed = format!("{PREFIX}{body}");
    let mut m = mac(secret);
    m.update(signed.as_bytes());
    format!("{signed}.{}", B64.encode(m.finalize().into_bytes()))
}

/// Verifies `token` at time `now_s` (s since the Unix epoch): signature (constant time), times,
/// and `revoked`.
pub fn verify(
    secret: &[u8],
    token: &str,
    now_s: u64,
    revoked: impl Fn(&str) -> bool,
) -> Result<Claims, TokenError> {
    let (signed, sig) = token.rsplit_once('.').ok_or(TokenError::Invalid)?;
    let body = signed.strip_prefix(PREFIX).ok_or(TokenError::Invalid)?;
    let sig = B64.decode(sig).map_err(|_| TokenError::Invalid)?;
    let mut m = mac(secret);
    m.update(signed.as_bytes());
    m.verify_slice(&sig).map_err(|_| TokenError::Invalid)?;
    let claims: Claims = B64
        .decode(body)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or(TokenError::Invalid)?;
    if claims.exp.saturating_sub(claims.nbf) > MAX_VALIDITY_S {
        return Err(TokenError::Invalid);
    }
    if now_s < claims.nbf {
        return Err(TokenError::NotYet);
    }
    if now_s >= claims.exp {
        return Err(TokenError::Expired);
    }
    if revoked(&claims.jti) {
        return Err(TokenError::Revoked);
    }
    Ok(claims)
}

/// A validity like `90s`, `30m`, `2h`, `7d` (or bare seconds), positive and at most
/// [`MAX_VALIDITY_S`].
pub fn parse_validity(s: &str) -> Result<u64, String> {
    let (num, mult) = match s.chars().last() {
        Some('s') => (&s[..s.len() - 1], 1),
        Some('m') => (&s[..s.len() - 1], 60),
        Some('h') => (&s[..s.len() - 1], 3600),
        Some('d') => (&s[..s.len() - 1], 86_400),
        _ => (s, 1),
    };
    let n = num
        .parse::<u64>()
        .ok()
        .and_then(|n| n.checked_mul(mult))
        .filter(|&n| n > 0)
        .ok_or_else(|| format!("{s:?}: a duration like 90s, 30m, 2h, 7d"))?;
    if n > MAX_VALIDITY_S {
        return Err(format!("{s:?}: at most {} days", MAX_VALIDITY_S / 86_400));
    }
    Ok(n)
}

/// 128 random bits from the OS, as hex (token ids, generated secrets and static tokens).
pub fn random_hex() -> String {
    let mut b = [0u8; 16];
    if getrandom::fill(&mut b).is_err() {
        // No OS randomness: fall back to the hasher keys (still unpredictable from outside).
        return crate::config::generate_token();
    }
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// The revocation list: one `jti` per line in a file, re-read when it changes.
#[derive(Debug, Default)]
pub struct Revoked {
    ids: std::collections::HashSet<String>,
    stamp: Option<(std::time::SystemTime, u64)>,
}

impl Revoked {
    /// Re-reads `path` if its modification time or size changed; true if the list changed.
    pub fn reload(&mut self, path: &std::path::Path) -> bool {
        let stamp = std::fs::metadata(path)
            .ok()
            .and_then(|m| Some((m.modified().ok()?, m.len())));
        if stamp == self.stamp {
            return false;
        }
        self.stamp = stamp;
        let ids: std::collections::HashSet<String> = std::fs::read_to_string(path)
            .unwrap_or_default()
            .lines()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty() && !l.starts_with('#'))
            .collect();
        let changed = ids != self.ids;
        self.ids = ids;
        changed
    }

    /// The revoked ids.
    pub fn snapshot(&self) -> std::collections::HashSet<String> {
        self.ids.clone()
    }

    /// True if `jti` is revoked.
    pub fn contains(&self, jti: &str) -> bool {
        self.ids.contains(jti)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn issue_verify_and_every_refusal() {
        let secret = b"0123456789abcdef0123";
        let c = Claims {
            role: Role::Operator,
            name: "alice".into(),
            nbf: 1000,
            exp: 2000,
            jti: "j1".into(),
            group: None,
            scope: None,
        };
        let t = issue(secret, &c);
        assert!(t.starts_with(PREFIX));
        assert_eq!(verify(secret, &t, 1500, |_| false), Ok(c.clone()));
        assert_eq!(verify(secret, &t, 999, |_| false), Err(TokenError::NotYet));
        assert_eq!(
            verify(secret, &t, 2000, |_| false),
            Err(TokenError::Expired)
        );
        assert_eq!(
            verify(secret, &t, 1500, |j| j == "j1"),
            Err(TokenError::Revoked)
        );
        assert_eq!(
            verify(b"another secret!!", &t, 1500, |_| false),
            Err(TokenError::Invalid)
        );
        // A changed claim (viewer -> operator, a later expiry) breaks the signature.
        let forged = Claims {
            exp: 9_999_999,
            ..c.clone()
        };
        let body = B64.encode(serde_json::to_vec(&forged).unwrap());
        let sig = t.rsplit_once('.').unwrap().1;
        let f = format!("{PREFIX}{body}.{sig}");
        assert_eq!(
            verify(secret, &f, 1500, |_| false),
            Err(TokenError::Invalid)
        );
        // The optional claims: a token with them verifies with them, one without reads `None`.
        let admin = Claims {
            group: Some("lab-a".into()),
            scope: Some("admin".into()),
            ..c.clone()
        };
        let ta = issue(secret, &admin);
        assert_eq!(verify(secret, &ta, 1500, |_| false), Ok(admin));
        assert!(
            !String::from_utf8(B64.decode(t.split('.').nth(1).unwrap()).unwrap())
                .unwrap()
                .contains("group")
        );
        for bad in ["", "sea1.", "sea1.x.y", "nope", &t[..t.len() - 2]] {
            assert_eq!(
                verify(secret, bad, 1500, |_| false),
                Err(TokenError::Invalid),
                "{bad}"
            );
        }
        // A token claiming more than the longest validity is refused, however it was signed.
        let long = Claims {
            exp: 1000 + MAX_VALIDITY_S + 1,
            ..c.clone()
        };
        assert_eq!(
            verify(secret, &issue(secret, &long), 1500, |_| false),
            Err(TokenError::Invalid)
        );
        for (v, want) in [
            ("2h", Ok(7200)),
            ("90d", Ok(MAX_VALIDITY_S)),
            ("91d", Err(())),
            ("99999999999d", Err(())),
            ("0s", Err(())),
            ("x", Err(())),
        ] {
            assert_eq!(parse_validity(v).map_err(|_| ()), want, "{v}");
        }
        assert_eq!(random_hex().len(), 32);
        assert_ne!(random_hex(), random_hex());
    }
}
