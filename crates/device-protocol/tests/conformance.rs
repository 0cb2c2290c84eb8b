//! The frames docs/device-protocol.md shows as hex ("One frame of each message"): each decodes
//! to the message the table names, and encoding that message gives those very bytes. So the
//! document a firmware author in C works from cannot drift from the Rust types.
//!
//! `SEA_PRINT_FRAMES=1 cargo test -p sea-device-protocol --test conformance -- --nocapture`
//! prints the table rows (after a deliberate change of the protocol).

use sea_device_protocol::*;

const DOC: &str = include_str!("../../../docs/device-protocol.md");

fn sample() -> TelemetrySample {
    TelemetrySample {
        k: 7,
        flags: 0b11,
        fault: 0,
        q1: 1303,
        q2: -652,
        u: 0.0125,
        u_ref: 0.01,
        dq1_est: 2.5,
        dq2_est: -1.25,
        tau_m_hat: 0.000_5,
        tau_mis_hat: -0.000_25,
        q1_ref: 1.0,
        q2_ref: 0.5,
        flat: 0.5,
    }
}

fn host_messages() -> Vec<(&'static str, HostToDevice<'static>)> {
    vec![
        ("Hello", HostToDevice::Hello { protocol: VERSION }),
        (
            "Settings",
            HostToDevice::Settings(Settings {
                mode: RunMode::ControllerOnDevice,
                samples: 24_000,
                json: br#"{"a":1}"#,
                telemetry: TelemetryEncoding::Compact,
            }),
        ),
        ("Command", HostToDevice::Command(Command::Enable)),
        ("Heartbeat", HostToDevice::Heartbeat { host_us: 1_000_000 }),
        ("Tick", HostToDevice::Tick { seq: 300 }),
        (
            "Torque",
            HostToDevice::Torque {
                seq: 300,
                torque_nm: -0.05,
                enable: true,
            },
        ),
        ("SimRun", HostToDevice::SimRun { seq0: Some(2) }),
    ]
}

fn device_messages() -> Vec<(&'static str, DeviceToHost<'static>)> {
    let mut b = Batch::new();
    let _ = b.push(sample());
    let mut c = Batch::new();
    let _ = c.push(CompactSample::from(&sample()));
    vec![
        (
            "Hello",
            DeviceToHost::Hello(DeviceHello {
                protocol: VERSION,
                device_id: "rig-1",
                firmware: [1, 2, 3],
                capabilities: caps::CONTROLLER_ON_DEVICE
                    | caps::HOST_IN_THE_LOOP
                    | caps::COMPACT_TELEMETRY,
                ts_ns: 500_000,
                motor_counts_per_rev: 8192,
                link_counts_per_rev: 4096,
                torque_limit_nm: 0.2,
                watchdog_ms: 10,
            }),
        ),
        (
            "State",
            DeviceToHost::State {
                state: DeviceState::Running,
                tick: 1000,
            },
        ),
        (
            "Refused",
            DeviceToHost::Refused {
                code: FaultCode::BadSettings,
                detail: 0x107,
            },
        ),
        (
            "Meas",
            DeviceToHost::Meas(Meas {
                seq: 300,
                q1: 1303,
                q2: -652,
                applied_bits: 0.0125f64.to_bits(),
            }),
        ),
        ("Telemetry", DeviceToHost::Telemetry(b)),
        (
            "RunEnd",
            DeviceToHost::RunEnd {
                samples: 24_000,
                dropped: 0,
                fault: Some(FaultCode::Watchdog),
            },
        ),
        (
            "Fault",
            DeviceToHost::Fault {
                code: FaultCode::PositionLimit,
                tick: 1234,
            },
        ),
        (
            "Heartbeat",
            DeviceToHost::Heartbeat {
                host_us: 1_000_000,
                rx_errors: 3,
            },
        ),
        ("TelemetryCompact", DeviceToHost::TelemetryCompact(c)),
        ("BlackBox", DeviceToHost::BlackBox(blackbox_chunk())),
    ]
}

/// The last chunk of a black box of 40 records (two chunks), with one record: the fault's.
fn blackbox_chunk() -> BlackBoxChunk {
    let mut batch = Batch::new();
    let _ = batch.push(BlackBoxRecord {
        tick: 1234,
        flags: 0x23,
        fault: 1,
        q1: 1303,
        q2: -652,
        u: 0.0,
        u_ref: 0.01,
        d_matched: 5e-4,
        d_mismatched: -2.5e-4,
    });
    BlackBoxChunk {
        code: FaultCode::Watchdog,
        fault_tick: 1234,
        records: 33,
        index: 1,
        chunks: 2,
        batch,
    }
}

fn hex(b: &[u8]) -> String {
    b.iter()
        .map(|x| format!("{x:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn unhex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).expect("hex byte"))
        .collect()
}

/// `(direction, name, bytes)` of every row between the doc's frame markers:
/// `` | `H->D` | `Name` | `aa bb ...` | ``.
fn doc_rows() -> Vec<(String, String, Vec<u8>)> {
    let start = DOC.find("<!-- frames -->").expect("the doc's frame table");
    let end = DOC.find("<!-- /frames -->").expect("the table's end");
    DOC[start..end]
        .lines()
        .filter(|l| l.starts_with("| `"))
        .map(|l| {
            let cells: Vec<&str> = l.split('|').map(|c| c.trim().trim_matches('`')).collect();
            (cells[1].to_string(), cells[2].to_string(), unhex(cells[3]))
        })
        .collect()
}

#[test]
fn the_documented_frames_decode_to_their_messages() {
    let mut enc = Encoder::new();
    if std::env::var_os("SEA_PRINT_FRAMES").is_some() {
        for (n, m) in host_messages() {
            println!("| `H->D` | `{n}` | `{}` |", hex(enc.encode(&m).unwrap()));
        }
        for (n, m) in device_messages() {
            println!("| `D->H` | `{n}` | `{}` |", hex(enc.encode(&m).unwrap()));
        }
    }
    let rows = doc_rows();
    assert_eq!(
        rows.len(),
        host_messages().len() + device_messages().len(),
        "one row per message"
    );
    for (dir, name, bytes) in rows {
        // Byte by byte through the decoder, as a firmware receives them.
        let mut dec = Decoder::new();
        let mut decoded = 0;
        for &b in &bytes {
            match dir.as_str() {
                "H->D" => {
                    if let Some(r) = dec.push_msg::<HostToDevice>(b) {
                        let want = host_messages()
                            .into_iter()
                            .find(|(n, _)| *n == name)
                            .unwrap_or_else(|| panic!("no message {name}"))
                            .1;
                        assert_eq!(r, Ok(want), "{dir} {name}");
                        assert_eq!(enc.encode(&want).unwrap(), &bytes[..], "{name}");
                        decoded += 1;
                    }
                }
                "D->H" => {
                    if let Some(r) = dec.push_msg::<DeviceToHost>(b) {
                        let want = device_messages()
                            .into_iter()
                            .find(|(n, _)| *n == name)
                            .unwrap_or_else(|| panic!("no message {name}"))
                            .1;
                        assert_eq!(r, Ok(want), "{dir} {name}");
                        assert_eq!(enc.encode(&want).unwrap(), &bytes[..], "{name}");
                        decoded += 1;
                    }
                }
                other => panic!("direction {other:?}"),
            }
        }
        assert_eq!(decoded, 1, "{dir} {name}: one frame");
        assert_eq!(dec.stats().errors(), 0, "{dir} {name}");
    }
}

/// The CRC the doc specifies: CRC-32C, the standard check value.
#[test]
fn the_crc_is_crc32c() {
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);
    assert_eq!(crc.checksum(b"123456789"), 0xE306_9283);
}
