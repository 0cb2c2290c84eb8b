//! Requests refused for their `Host` or `Origin` ([`crate::guard`]), aggregated: each refusal
//! only bumps a count per source address; the supervisor turns the counts into one
//! `refused_requests` log line per [`REFUSAL_INTERVAL`] (audit log, stderr and the UI clients'
//! log). Bounded in memory and in the log whatever is sent: at most [`MAX_SOURCES`] sources per
//! interval (the rest are summed as "other"), each with the first refused value cut to
//! [`MAX_SAMPLE`] characters. Pure: the caller gives the clock.

use std::collections::BTreeMap;
use std::net::IpAddr;
use std::time::{Duration, Instant};

/// At most one summary line per this.
pub const REFUSAL_INTERVAL: Duration = Duration::from_secs(10);
/// Sources named per summary; refusals from further ones are counted as "other".
pub const MAX_SOURCES: usize = 16;
/// Characters of a source's first refused value kept for the summary.
pub const MAX_SAMPLE: usize = 96;

#[derive(Debug)]
struct Source {
    count: u64,
    sample: String,
}

/// Refusals since the last summary.
#[derive(Debug, Default)]
pub struct Refusals {
    sources: BTreeMap<Option<IpAddr>, Source>,
    other: u64,
    last_summary: Option<Instant>,
    /// Refusals since the server started.
    pub total: u64,
}

impl Refusals {
    /// Counts one refusal from `peer` (`why`: what was refused, e.g. `Origin "http://x"`).
    pub fn record(&mut self, peer: Option<IpAddr>, why: &str) {
        self.total += 1;
        if let Some(s) = self.sources.get_mut(&peer) {
            s.count += 1;
        } else if self.sources.len() < MAX_SOURCES {
            let mut sample: String = why.chars().take(MAX_SAMPLE).collect();
            if sample.len() < why.len() {
                sample.push_str("...");
            }
            self.sources.insert(peer, Source { count: 1, sample });
        } else {
            self.other += 1;
        }
    }

    /// The summary line of the refusals counted since the last one, if there are any and the
    /// last was at least [`REFUSAL_INTERVAL`] before `now`; the counts start again.
    pub fn summary(&mut self, now: Instant) -> Option<String> {
        if self.sources.is_empty()
            || self
                .last_summary
                .is_some_and(|t| now.saturating_duration_since(t) < REFUSAL_INTERVAL)
        {
            return None;
        }
        let n: u64 = self.sources.values().map(|s| s.count).sum::<u64>() + self.other;
        let mut parts: Vec<String> = self
            .sources
            .iter()
            .map(|(ip, s)| {
                let ip = ip.map_or("?".to_string(), |i| i.to_string());
                format!("{ip} x{} ({})", s.count, s.sample)
            })
            .collect();
        if self.other > 0 {
            parts.push(format!("{} from other sources", self.other));
        }
        self.sources.clear();
        self.other = 0;
        self.last_summary = Some(now);
        Some(format!(
            "{n} requests refused (Host/Origin): {}; {} since start",
            parts.join(", "),
            self.total
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_is_one_bounded_line_per_interval() {
        let mut r = Refusals::default();
        let t0 = Instant::now();
        let origin = format!("Origin \"http://evil.example/{}\"", "x".repeat(8192));
        // 1000 refusals from 100 addresses, the first interval.
        for i in 0..1000u32 {
            r.record(Some(IpAddr::from([127, 0, 0, (i % 100) as u8])), &origin);
        }
        let line = r.summary(t0).expect("the first summary is at once");
        assert!(line.starts_with("1000 requests refused"), "{line:.80}");
        assert!(line.contains(&format!("{} from other sources", 1000 - 16 * 10)));
        assert!(line.len() < 4096, "{} bytes", line.len());
        assert_eq!(r.summary(t0), None, "nothing new");
        r.record(None, "Host \"evil\"");
        assert_eq!(
            r.summary(t0 + REFUSAL_INTERVAL / 2),
            None,
            "not within the interval"
        );
        let line = r.summary(t0 + REFUSAL_INTERVAL).unwrap();
        assert!(line.starts_with("1 requests refused (Host/Origin): ? x1 (Host \"evil\")"));
        assert!(line.ends_with("1001 since start"), "{line}");
    }
}
