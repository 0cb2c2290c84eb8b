//! # sea-telemetry
//!
//! Must never: be a dependency of sea-core, or define a column of its own: every name and unit
//! comes from `sea_core::telemetry`, the row's one definition.
//!
//! sea-lab's telemetry in the formats robotics tools read: the one telemetry row
//! (`sea_core::telemetry::Row`) as a JSON message with a JSON schema (Foxglove's `jsonschema`
//! encoding), the topics of a run, MCAP recordings ([`McapLog`], zstd-compressed chunks) and a
//! reader that tolerates a file cut by a crash ([`read_messages`]). The server's Foxglove
//! WebSocket endpoint sends the same messages and schemas. See docs/telemetry.md.

use sea_core::telemetry::{Row, COLUMNS, N};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Topic of the telemetry rows (one message per sample).
pub const TOPIC_SAMPLE: &str = "/sea/sample";
/// Topic of the run's settings (the experiment as run, at its start) and its summary (at its end).
pub const TOPIC_RUN: &str = "/sea/run";
/// Topic of the drive state (`disabled`, `ready`, `enabled`, `fault`) on every change.
pub const TOPIC_DRIVE: &str = "/sea/drive";
/// Topic of the audit log (who did what, faults).
pub const TOPIC_LOG: &str = "/sea/log";

/// One topic: name, schema name and JSON schema.
#[derive(Debug, Clone)]
pub struct Topic {
    /// Topic name.
    pub topic: &'static str,
    /// Schema name.
    pub schema_name: &'static str,
    /// The JSON schema (draft 2020-12) of its messages.
    pub schema: Value,
}

/// JSON schema of a [`TOPIC_SAMPLE`] message: one number per column of
/// `sea_core::telemetry::COLUMNS` (description with the unit); absent values are left out.
pub fn sample_schema() -> Value {
    let props: serde_json::Map<String, Value> = COLUMNS
        .iter()
        .map(|c| {
            let unit = if c.unit.is_empty() {
                String::new()
            } else {
                format!(" [{}]", c.unit)
            };
            (
                c.name.to_string(),
                json!({"type": "number", "description": format!("{}{unit}", c.doc)}),
            )
        })
        .collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "sea.Sample",
        "description": "One sample of the sea-lab telemetry row (SI units); absent values (true quantities on a rig, the rig's raw values in simulation) are left out.",
        "type": "object",
        "properties": props,
        "required": ["t"],
    })
}

/// The four topics of a run, with their schemas.
pub fn topics() -> [Topic; 4] {
    [
        Topic {
            topic: TOPIC_SAMPLE,
            schema_name: "sea.Sample",
            schema: sample_schema(),
        },
        Topic {
            topic: TOPIC_RUN,
            schema_name: "sea.Run",
            schema: json!({
                "$schema": "https://json-schema.org/draft/2020-12/schema",
                "title": "sea.Run",
                "description": "A run's settings at its start (`event: start`, `experiment` = the sea-experiment JSON as run) and its summary at its end (`event: end`).",
                "type": "object",
                "properties": {
                    "event": {"type": "string", "enum": ["start", "end"]},
                    "id": {"type": "string"},
                    "experiment": {"type": "object"},
                    "reason": {"type": "string"},
                    "samples": {"type": "integer"}
                },
                "required": ["event"]
            }),
        },
        Topic {
            topic: TOPIC_DRIVE,
            schema_name: "sea.Drive",
            schema: json!({
                "$schema": "https://json-schema.org/draft/2020-12/schema",
                "title": "sea.Drive",
                "description": "The drive state after a change.",
                "type": "object",
                "properties": {
                    "state": {"type": "string", "enum": ["disabled", "ready", "enabled", "fault"]},
                    "fault": {"type": ["string", "null"]}
                },
                "required": ["state"]
            }),
        },
        Topic {
            topic: TOPIC_LOG,
            schema_name: "sea.Log",
            schema: json!({
                "$schema": "https://json-schema.org/draft/2020-12/schema",
                "title": "sea.Log",
                "description": "One audit-log entry.",
                "type": "object",
                "properties": {
                    "t_unix_ms": {"type": "integer"},
                    "who": {"type": "string"},
                    "cmd": {"type": "string"},
                    "detail": {"type": "string"}
                }
            }),
        },
    ]
}

/// Appends `row` as a JSON object to `out`: `{"t":..,"r":..,...}` in column order, absent
/// (NaN) values left out, infinities as `null`, every number in the shortest text that parses
/// back to the same f64.
pub fn write_sample_json(row: &Row, out: &mut Vec<u8>) {
    out.push(b'{');
    let mut first = true;
    for (c, v) in COLUMNS.iter().zip(row.values()) {
        if v.is_nan() {
            continue;
        }
        if !first {
            out.push(b',');
        }
        first = false;
        out.push(b'"');
        out.extend_from_slice(c.name.as_bytes());
        out.extend_from_slice(b"\":");
        if v.is_finite() {
            // serde_json writes f64 with ryu: shortest round-trip text.
            let _ = serde_json::to_writer(&mut *out, &v);
        } else {
            out.extend_from_slice(b"null");
        }
    }
    out.push(b'}');
}

/// The row a [`TOPIC_SAMPLE`] message holds (absent columns NaN); `None` if it is not a JSON
/// object of numbers.
pub fn parse_sample_json(data: &[u8]) -> Option<Row> {
    let v: serde_json::Map<String, Value> = serde_json::from_slice(data).ok()?;
    let mut vals = [f64::NAN; N];
    for (k, x) in v {
        let i = sea_core::telemetry::index(&k)?;
        vals[i] = match x {
            Value::Null => f64::INFINITY,
            x => x.as_f64()?,
        };
    }
    Some(Row::from_values(&vals))
}

/// Parses a CSV of the one telemetry layout (any of sea-lab's CSVs): the header and the rows,
/// an empty cell as NaN (absent). `None` if a cell is not a number or a row is short or long.
pub fn parse_csv(text: &str) -> Option<(Vec<String>, Vec<Vec<f64>>)> {
    let mut lines = text.lines();
    let header: Vec<String> = lines.next()?.split(',').map(String::from).collect();
    let mut rows = Vec::new();
    for l in lines {
        let row = l
            .split(',')
            .map(|v| {
                if v.is_empty() {
                    Some(f64::NAN)
                } else {
                    v.parse().ok()
                }
            })
            .collect::<Option<Vec<f64>>>()?;
        if row.len() != header.len() {
            return None;
        }
        rows.push(row);
    }
    Some((header, rows))
}

/// Uncompressed bytes of messages per MCAP chunk of a recording (the most a crash can lose:
/// the open chunk; ~0.25 s of samples at 2 kHz, see docs/telemetry.md).
pub const CHUNK_BYTES: u64 = 256 << 10;

/// An MCAP file being written: the four [`topics`] registered, zstd-compressed chunks of
/// [`CHUNK_BYTES`]; [`McapLog::finish`] writes the summary (index, statistics).
pub struct McapLog<W: Write + Seek> {
    w: mcap::Writer<W>,
    channels: BTreeMap<&'static str, u16>,
    seq: u32,
    buf: Vec<u8>,
}

/// Errors of the MCAP writer and reader.
pub type McapError = mcap::McapError;

impl<W: Write + Seek> McapLog<W> {
    /// Starts an MCAP file on `w` with chunks of `chunk_bytes` uncompressed bytes.
    pub fn new(w: W, chunk_bytes: u64) -> Result<Self, McapError> {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(chunk_bytes))
            .profile("")
            .library(concat!("sea-telemetry ", env!("CARGO_PKG_VERSION")))
            .create(w)?;
        let mut channels = BTreeMap::new();
        for t in topics() {
            let schema = serde_json::to_vec(&t.schema).expect("a JSON value serialises");
            let sid = w.add_schema(t.schema_name, "jsonschema", &schema)?;
            let cid = w.add_channel(sid, t.topic, "json", &BTreeMap::new())?;
            channels.insert(t.topic, cid);
        }
        Ok(Self {
            w,
            channels,
            seq: 0,
            buf: Vec::with_capacity(1024),
        })
    }

    fn put(&mut self, topic: &'static str, log_time_ns: u64) -> Result<(), McapError> {
        let channel_id = self.channels[topic];
        self.seq = self.seq.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.seq,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.w.write_to_known_channel(&header, &self.buf)
    }

    /// One telemetry row at `log_time_ns` (ns; the wall clock on the server, the run time in
    /// the CLI).
    pub fn sample(&mut self, log_time_ns: u64, row: &Row) -> Result<(), McapError> {
        self.buf.clear();
        write_sample_json(row, &mut self.buf);
        self.put(TOPIC_SAMPLE, log_time_ns)
    }

    /// A JSON message on `topic` (one of [`TOPIC_RUN`], [`TOPIC_DRIVE`], [`TOPIC_LOG`]).
    pub fn json(
        &mut self,
        topic: &'static str,
        log_time_ns: u64,
        msg: &Value,
    ) -> Result<(), McapError> {
        if !self.channels.contains_key(topic) {
            return Err(McapError::UnknownChannel(self.seq, u16::MAX));
        }
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).expect("a JSON value serialises");
        self.put(topic, log_time_ns)
    }

    /// Ends the file (last chunk, summary, footer) and returns the writer.
    pub fn finish(mut self) -> Result<W, McapError> {
        self.w.finish()?;
        Ok(self.w.into_inner())
    }
}

/// One message read back: topic, log time (ns) and JSON payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    /// Topic.
    pub topic: String,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Payload (JSON text).
    pub data: Vec<u8>,
}

/// Every message of an MCAP file in file order, and whether the file was complete. A file cut
/// by a crash (no summary, no end magic, a torn last chunk) yields the messages of every
/// complete chunk and `complete = false`.
pub fn read_messages(bytes: &[u8]) -> Result<(Vec<Message>, bool), McapError> {
    let complete = mcap::read::footer(bytes).is_ok();
    let opts = if complete {
        enumset::EnumSet::empty()
    } else {
        enumset::EnumSet::only(mcap::read::Options::IgnoreEndMagic)
    };
    let mut out = Vec::new();
    for m in mcap::MessageStream::new_with_options(bytes, opts)? {
        match m {
            Ok(m) => out.push(Message {
                topic: m.channel.topic.clone(),
                log_time_ns: m.log_time,
                data: m.data.into_owned(),
            }),
            Err(e) if complete => return Err(e),
            Err(_) => break, // the torn end of a crashed recording
        }
    }
    Ok((out, complete))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_json_round_trips_and_leaves_absent_values_out() {
        let mut row = Row::from_values(&[0.0; N]);
        row.q2_meas = 0.1 + 0.2;
        row.u = -1.234_567_890_123_4e-7;
        row.q1_true = f64::NAN;
        row.seq = f64::INFINITY;
        let mut b = Vec::new();
        write_sample_json(&row, &mut b);
        let text = String::from_utf8(b.clone()).unwrap();
        assert!(
            !text.contains("\"q1_true\"") && text.contains("\"seq\":null"),
            "{text}"
        );
        let back = parse_sample_json(&b).unwrap();
        assert_eq!(back, row, "every present value bit for bit");
    }

    #[test]
    fn mcap_round_trip_and_a_cut_file_reads_to_its_last_chunk() {
        let mut log = McapLog::new(std::io::Cursor::new(Vec::new()), 4096).unwrap();
        log.json(TOPIC_RUN, 0, &json!({"event": "start", "id": "r"}))
            .unwrap();
        let mut rows = Vec::new();
        for k in 0..2000u64 {
            let mut v = [f64::NAN; N];
            for (i, x) in v.iter_mut().enumerate().take(16) {
                *x = (k * 31 + i as u64) as f64 * 1e-3;
            }
            let r = Row::from_values(&v);
            log.sample(k * 500_000, &r).unwrap();
            rows.push(r);
        }
        log.json(TOPIC_DRIVE, 1, &json!({"state": "fault"}))
            .unwrap();
        assert!(log.json("/nope", 1, &json!({})).is_err());
        let bytes = log.finish().unwrap().into_inner();
        let (msgs, complete) = read_messages(&bytes).unwrap();
        assert!(complete);
        assert_eq!(msgs.len(), 2002);
        let got: Vec<Row> = msgs
            .iter()
            .filter(|m| m.topic == TOPIC_SAMPLE)
            .map(|m| parse_sample_json(&m.data).unwrap())
            .collect();
        assert_eq!(got, rows);
        assert_eq!(msgs[1].log_time_ns, 0);
        assert_eq!(msgs[2000].log_time_ns, 1999 * 500_000);
        // a crash: the file cut in the middle (no summary, a torn chunk)
        let cut = &bytes[..bytes.len() / 2];
        let (msgs, complete) = read_messages(cut).unwrap();
        assert!(!complete);
        let n = msgs.iter().filter(|m| m.topic == TOPIC_SAMPLE).count();
        assert!(n > 500 && n < 2000, "{n} samples before the cut");
        for (m, r) in msgs.iter().skip(1).zip(&rows) {
            assert_eq!(parse_sample_json(&m.data).unwrap(), *r);
        }
    }

    #[test]
    fn csv_of_the_one_layout_parses_with_absent_cells() {
        let (h, rows) = parse_csv("t,u,q2_true\n0,1.5,\n0.0005,-2,3\n").unwrap();
        assert_eq!(h, ["t", "u", "q2_true"]);
        assert!(rows[0][2].is_nan() && rows[1][2] == 3.0);
        assert!(parse_csv("t,u\n0,x\n").is_none());
        assert!(parse_csv("t,u\n0\n").is_none());
    }

    #[test]
    fn the_committed_foxglove_layout_names_real_topics_and_columns() {
        let text = include_str!("../../../docs/foxglove-layout.json");
        let layout: Value = serde_json::from_str(text).unwrap();
        let names: Vec<&str> = topics().iter().map(|t| t.topic).collect();
        let mut paths = 0;
        for (_, panel) in layout["configById"].as_object().unwrap() {
            for p in panel["paths"].as_array().into_iter().flatten() {
                let v = p["value"].as_str().unwrap();
                let field = v
                    .strip_prefix("/sea/sample.")
                    .unwrap_or_else(|| panic!("{v}"));
                assert!(sea_core::telemetry::index(field).is_some(), "{v}");
                paths += 1;
            }
            if let Some(t) = panel["topicPath"].as_str() {
                assert!(names.contains(&t), "{t}");
            }
        }
        assert!(paths >= 8);
    }
}
