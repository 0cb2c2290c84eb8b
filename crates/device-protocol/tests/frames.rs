//! Round trips, line noise and a seeded fuzz of the frame decoder.
//!
//! The fuzz runs `SEA_FUZZ_CASES` cases (default 100 000, the test command's figure); a longer
//! run: `SEA_FUZZ_CASES=10000000 cargo test --release -p sea-device-protocol --test frames fuzz`.

use sea_device_protocol::*;

/// xorshift64*: a seeded generator, so every failure replays.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn f64(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

fn sample(rng: &mut Rng, k: u64) -> TelemetrySample {
    TelemetrySample {
        k,
        flags: 0b11,
        fault: 0,
        q1: rng.next() as i32 as i64 >> 12,
        q2: rng.next() as i32 as i64 >> 12,
        u: rng.f64() * 0.2,
        u_ref: rng.f64() * 0.2,
        dq1_est: rng.f64() * 100.0,
        dq2_est: rng.f64() * 100.0,
        tau_m_hat: rng.f64() * 0.01,
        tau_mis_hat: rng.f64() * 0.01,
        q1_ref: rng.f64() * 3.0,
        q2_ref: rng.f64() * 3.0,
        flat: rng.f64() * 3.0,
    }
}

fn compact(b: &Batch<TelemetrySample, TELEMETRY_BATCH>) -> Batch<CompactSample, TELEMETRY_BATCH> {
    let mut c = Batch::new();
    for s in b.as_slice() {
        c.push(CompactSample::from(s)).unwrap();
    }
    c
}

fn device_msgs(rng: &mut Rng) -> Vec<DeviceToHost<'static>> {
    let mut batch = Batch::new();
    for k in 0..(1 + rng.below(TELEMETRY_BATCH)) {
        batch.push(sample(rng, 1000 + k as u64)).unwrap();
    }
    vec![
        DeviceToHost::Hello(DeviceHello {
            protocol: VERSION,
            device_id: "emu-0001",
            firmware: [0, 1, 0],
            capabilities: caps::CONTROLLER_ON_DEVICE | caps::HOST_IN_THE_LOOP,
            ts_ns: 500_000,
            motor_counts_per_rev: 8192,
            link_counts_per_rev: 4096,
            torque_limit_nm: 0.2,
            watchdog_ms: 10,
        }),
        DeviceToHost::State {
            state: DeviceState::Armed,
            tick: rng.next(),
        },
        DeviceToHost::Refused {
            code: FaultCode::BadSettings,
            detail: 3,
        },
        DeviceToHost::Meas(Meas {
            seq: rng.next(),
            q1: -5,
            q2: 7,
            applied_bits: 0.125f64.to_bits(),
        }),
        DeviceToHost::Telemetry(batch),
        DeviceToHost::TelemetryCompact(compact(&batch)),
        DeviceToHost::RunEnd {
            samples: 6000,
            dropped: 0,
            fault: Some(FaultCode::Watchdog),
        },
        DeviceToHost::Fault {
            code: FaultCode::VelocityLimit,
            tick: 12,
        },
        DeviceToHost::Heartbeat {
            host_us: rng.next(),
            rx_errors: 2,
        },
    ]
}

fn host_msgs(rng: &mut Rng) -> Vec<HostToDevice<'static>> {
    vec![
        HostToDevice::Hello { protocol: VERSION },
        HostToDevice::Settings(Settings {
            mode: RunMode::ControllerOnDevice,
            samples: 6000,
            json: br#"{"nominal":{}}"#,
            telemetry: TelemetryEncoding::Compact,
        }),
        HostToDevice::Command(Command::Enable),
        HostToDevice::Heartbeat {
            host_us: rng.next(),
        },
        HostToDevice::Tick { seq: rng.next() },
        HostToDevice::SimRun { seq0: Some(7) },
        HostToDevice::Torque {
            seq: rng.next(),
            torque_nm: rng.f64(),
            enable: true,
        },
    ]
}

fn feed_all(dec: &mut Decoder, bytes: &[u8]) -> Vec<Result<Vec<u8>, FrameError>> {
    let mut out = Vec::new();
    for &b in bytes {
        if let Some(r) = dec.push(b) {
            out.push(r.map(|s| s.to_vec()));
        }
    }
    out
}

#[test]
fn every_message_round_trips() {
    let mut rng = Rng(1);
    let mut enc = Encoder::new();
    let mut dec = Decoder::new();
    for m in device_msgs(&mut rng) {
        let f = enc.encode(&m).unwrap().to_vec();
        assert_eq!(
            f.iter().filter(|&&b| b == 0).count(),
            1,
            "one delimiter, at the end"
        );
        assert_eq!(*f.last().unwrap(), 0);
        let mut n = 0;
        for &b in &f {
            if let Some(r) = dec.push_msg::<DeviceToHost>(b) {
                assert_eq!(r.unwrap(), m);
                n += 1;
            }
        }
        assert_eq!(n, 1);
    }
    for m in host_msgs(&mut rng) {
        let f = enc.encode(&m).unwrap().to_vec();
        let mut n = 0;
        for &b in &f {
            if let Some(r) = dec.push_msg::<HostToDevice>(b) {
                assert_eq!(r.unwrap(), m);
                n += 1;
            }
        }
        assert_eq!(n, 1);
    }
    assert_eq!(dec.stats().errors(), 0);
}

#[test]
fn frame_sizes_are_what_the_doc_says() {
    // docs/device-protocol.md quotes these (bytes on the wire, delimiter included).
    let mut rng = Rng(7);
    let mut enc = Encoder::new();
    let mut full = Batch::<TelemetrySample, TELEMETRY_BATCH>::new();
    for k in 0..TELEMETRY_BATCH as u64 {
        full.push(sample(&mut rng, 1_000_000 + k)).unwrap();
    }
    let tel = enc.encode(&DeviceToHost::Telemetry(full)).unwrap().len();
    let tel_compact = enc
        .encode(&DeviceToHost::TelemetryCompact(compact(&full)))
        .unwrap()
        .len();
    let meas = enc
        .encode(&DeviceToHost::Meas(Meas {
            seq: 1_000_000,
            q1: -1_000_000,
            q2: 1_000_000,
            applied_bits: 0.1f64.to_bits(),
        }))
        .unwrap()
        .len();
    let tick = enc
        .encode(&HostToDevice::Tick { seq: 1_000_000 })
        .unwrap()
        .len();
    let torque = enc
        .encode(&HostToDevice::Torque {
            seq: 1_000_000,
            torque_nm: 0.1,
            enable: true,
        })
        .unwrap()
        .len();
    println!("telemetry batch of {TELEMETRY_BATCH}: {tel} B, compact {tel_compact} B; meas {meas} B; tick {tick} B; torque {torque} B");
    assert!(tel <= 8 * 100 + 16, "{tel}");
    // Compact telemetry at 2 kHz must fit a 1 Mbaud UART (100 kB/s: 50 B per sample).
    assert!(tel_compact <= 8 * 50, "{tel_compact}");
    assert!(
        meas <= 40 && tick <= 16 && torque <= 24,
        "{meas} {tick} {torque}"
    );
}

#[test]
fn line_noise_is_counted_and_dropped_and_the_stream_recovers() {
    let mut rng = Rng(3);
    let mut enc = Encoder::new();
    let good = enc
        .encode(&HostToDevice::Command(Command::Arm))
        .unwrap()
        .to_vec();
    let mut dec = Decoder::new();

    // Random bytes without a delimiter, then a delimiter: one dropped frame (whatever its kind).
    let noise: Vec<u8> = (0..300).map(|_| (rng.next() as u8).max(1)).collect();
    let mut s = noise.clone();
    s.push(0);
    s.extend_from_slice(&good);
    let r = feed_all(&mut dec, &s);
    assert_eq!(r.len(), 2);
    assert!(r[0].is_err());
    assert!(r[1].is_ok(), "the good frame after the noise decodes");

    // A truncated frame (the tail lost, then the next frame's bytes follow): CRC or COBS error.
    let mut s = good[..good.len() - 3].to_vec();
    s.extend_from_slice(&good);
    let before = dec.stats().errors();
    let r = feed_all(&mut dec, &s);
    assert_eq!(r.len(), 1, "truncated + good merge into one frame");
    assert!(r[0].is_err());
    assert_eq!(dec.stats().errors(), before + 1);
    let r = feed_all(&mut dec, &good);
    assert!(r[0].is_ok());

    // Every single flipped bit of a frame's body is caught.
    for i in 0..good.len() - 1 {
        for bit in 0..8 {
            let mut f = good.clone();
            f[i] ^= 1 << bit;
            let mut d = Decoder::new();
            let mut s = f;
            s.push(0);
            for r in feed_all(&mut d, &s) {
                assert!(r.is_err(), "bit {bit} of byte {i} flipped was accepted");
            }
        }
    }

    // Oversized: more than MAX_ENCODED bytes before a delimiter.
    let big: Vec<u8> = (0..MAX_ENCODED + 10).map(|i| (i % 255 + 1) as u8).collect();
    let mut s = big;
    s.push(0);
    s.extend_from_slice(&good);
    let over = dec.stats().oversized;
    let r = feed_all(&mut dec, &s);
    assert_eq!(r[0], Err(FrameError::Oversized));
    assert!(r[1].is_ok());
    assert_eq!(dec.stats().oversized, over + 1);

    // An encoder refuses a message that would be oversized.
    let json = vec![b' '; MAX_PAYLOAD];
    let big = HostToDevice::Settings(Settings {
        mode: RunMode::ControllerOnDevice,
        samples: 1,
        json: &json,
        telemetry: TelemetryEncoding::Full,
    });
    assert_eq!(enc.encode(&big).err(), Some(FrameError::TooLarge));

    // A frame of a future version, with a valid CRC: recognised, counted, dropped.
    let mut body = [0u8; 64];
    let body = postcard::to_slice(&HostToDevice::Command(Command::Arm), &mut body).unwrap();
    let (mut scratch, mut out) = ([0u8; 128], [0u8; 160]);
    let n = frame_into(VERSION + 1, body, &mut scratch, &mut out).unwrap();
    let v = dec.stats().version;
    let r = feed_all(&mut dec, &out[..n]);
    assert_eq!(r, vec![Err(FrameError::Version(VERSION + 1))]);
    assert_eq!(dec.stats().version, v + 1);

    // A valid frame whose body is not a message: malformed.
    let n = frame_into(VERSION, &[0xff, 0xff, 0x7f], &mut scratch, &mut out).unwrap();
    let m = dec.stats().malformed;
    for &b in &out[..n] {
        if let Some(r) = dec.push_msg::<HostToDevice>(b) {
            assert_eq!(r, Err(FrameError::Malformed));
        }
    }
    assert_eq!(dec.stats().malformed, m + 1);

    // Too short to hold version and CRC.
    let r = feed_all(&mut dec, &[0x02, 0x07, 0]);
    assert_eq!(r, vec![Err(FrameError::TooShort)]);
}

#[test]
fn batches_longer_than_their_capacity_are_refused() {
    // A hand-made body: Telemetry variant (index 4), length TELEMETRY_BATCH + 1.
    let mut rng = Rng(5);
    let mut big = Vec::new();
    for k in 0..=TELEMETRY_BATCH as u64 {
        big.push(sample(&mut rng, k));
    }
    let mut buf = [0u8; 2048];
    let body = postcard::to_slice(&(4u8, &big[..]), &mut buf).unwrap();
    assert_eq!(decode::<DeviceToHost>(body), Err(FrameError::Malformed));
    let mut buf = [0u8; 2048];
    let body = postcard::to_slice(&(4u8, &big[..TELEMETRY_BATCH]), &mut buf).unwrap();
    assert!(matches!(
        decode::<DeviceToHost>(body),
        Ok(DeviceToHost::Telemetry(b)) if b.len() == TELEMETRY_BATCH
    ));
}

/// Mutates a stream of valid frames; the decoder must never panic, every frame it accepts must
/// re-encode to itself, and a valid frame after a delimiter always decodes (resynchronisation).
#[test]
fn fuzz_frame_decoder() {
    let cases: u64 = std::env::var("SEA_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let mut rng = Rng(0x5EA_1AB);
    let mut enc = Encoder::new();
    let mut dec = Decoder::new();
    let (mut accepted, mut dropped) = (0u64, 0u64);
    for case in 0..cases {
        let msgs = device_msgs(&mut rng);
        let m = msgs[rng.below(msgs.len())];
        let mut f = enc.encode(&m).unwrap().to_vec();
        match rng.below(8) {
            0 => {
                // Pure noise.
                let n = rng.below(200);
                f = (0..n).map(|_| rng.next() as u8).collect();
            }
            1 => {
                let i = rng.below(f.len());
                f[i] ^= 1 << rng.below(8);
            }
            2 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(f.len());
                    f[i] = rng.next() as u8;
                }
            }
            3 => f.truncate(rng.below(f.len())),
            4 => {
                let i = rng.below(f.len());
                f.insert(i, rng.next() as u8);
            }
            5 => {
                let i = rng.below(f.len());
                f.remove(i);
            }
            6 => {
                // A body that is valid postcard framing but random content.
                let n = rng.below(120);
                let body: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                let (mut s, mut o) = ([0u8; 256], [0u8; 300]);
                let k = frame_into(VERSION, &body, &mut s, &mut o).unwrap();
                f = o[..k].to_vec();
            }
            _ => {} // unmodified
        }
        for &b in &f {
            if let Some(r) = dec.push_msg::<DeviceToHost>(b) {
                match r {
                    Ok(got) => {
                        accepted += 1;
                        // Whatever decodes re-encodes and decodes to the same message.
                        let again = enc.encode(&got).unwrap().to_vec();
                        let mut d2 = Decoder::new();
                        let mut back = 0;
                        for &b in &again {
                            if let Some(r) = d2.push_msg::<DeviceToHost>(b) {
                                assert_eq!(r.unwrap(), got, "case {case}");
                                back += 1;
                            }
                        }
                        assert_eq!(back, 1, "case {case}");
                    }
                    Err(_) => dropped += 1,
                }
            }
        }
        // Resynchronise: a delimiter, then a valid frame always decodes to itself.
        match dec.push(0) {
            Some(Ok(_)) => accepted += 1,
            Some(Err(_)) => dropped += 1,
            None => {}
        }
        let g = enc.encode(&m).unwrap().to_vec();
        let mut got = 0;
        for &b in &g {
            if let Some(r) = dec.push_msg::<DeviceToHost>(b) {
                let r = r.expect("a valid frame after a delimiter decodes");
                assert_eq!(r, m, "case {case}");
                got += 1;
            }
        }
        assert_eq!(got, 1, "case {case}");
    }
    let s = dec.stats();
    println!("{cases} cases: {accepted} mutated frames accepted, {dropped} dropped, stats {s:?}");
    assert!(dropped > cases / 4, "the mutations were caught");
    assert_eq!(s.errors(), dropped);
}

/// Compact samples: counts and numbering exact, every value the nearest f32 (what the doc says
/// is lost), and back to a full sample as exactly those f32 values.
#[test]
fn compact_samples_round_values_to_f32_and_keep_counts_exact() {
    let mut rng = Rng(11);
    for k in 0..1000 {
        let s = sample(&mut rng, k);
        let back = TelemetrySample::from(&CompactSample::from(&s));
        assert_eq!(
            (back.k, back.flags, back.fault, back.q1, back.q2),
            (s.k, s.flags, s.fault, s.q1, s.q2)
        );
        for (a, b) in [
            (back.u, s.u),
            (back.u_ref, s.u_ref),
            (back.dq1_est, s.dq1_est),
            (back.dq2_est, s.dq2_est),
            (back.tau_m_hat, s.tau_m_hat),
            (back.tau_mis_hat, s.tau_mis_hat),
            (back.q1_ref, s.q1_ref),
            (back.q2_ref, s.q2_ref),
            (back.flat, s.flat),
        ] {
            assert_eq!(a, b as f32 as f64);
            assert!((a - b).abs() <= b.abs() * f64::powi(2.0, -24), "{a} vs {b}");
        }
    }
}
