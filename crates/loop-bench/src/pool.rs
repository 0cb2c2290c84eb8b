//! `loop-bench pool`: one server with four sim rigs, each running the bench's controller with
//! its own viewers, against the same server with one rig.

use crate::clients::{viewers, Received};
use crate::phase::{baseline, measure, measure_many, print};
use crate::rig::{bench_experiment, config, report_rig, sim_gateway, start_run, Server};
use crate::Args;
use std::sync::atomic::Ordering::Relaxed;
use std::sync::Arc;
use std::time::Duration;

/// The pool's rigs, by name.
pub const RIGS: [&str; 4] = ["sim-1", "sim-2", "sim-3", "sim-4"];

/// Runs `loop-bench pool` and prints its table.
pub fn run(a: &Args) -> anyhow::Result<()> {
    let secs = a.secs;
    let n = a.viewers;
    eprintln!(
        "loop-bench pool: {secs} s per phase; 1 rig then {} rigs on one server, {n} viewers each",
        RIGS.len()
    );
    let rt = crate::client_runtime()?;
    let mut phases = vec![baseline(secs)];
    let server = Server::spawn(config("pool"))?;
    let srv = &server.srv;
    let exp = bench_experiment(3.0 * secs + 60.0)?;
    let rx = Arc::new(Received::default());
    let mut gws = Vec::new();
    let mut readers = Vec::new();
    let gw = sim_gateway(srv, RIGS[0], a.transport)?;
    rt.block_on(start_run(
        &server.ui_url(RIGS[0]),
        &srv.operator_token,
        &exp,
    ))?;
    readers.extend(rt.block_on(viewers(&[server.ui_url(RIGS[0])], n, &rx))?);
    gws.push(gw);
    std::thread::sleep(Duration::from_secs(1));
    let one = measure(
        &format!("1 rig ({}), {n} viewers", RIGS[0]),
        gws[0].stats(),
        secs,
    );
    phases.push(one.clone());
    for rig in &RIGS[1..] {
        let gw = sim_gateway(srv, rig, a.transport)?;
        rt.block_on(start_run(&server.ui_url(rig), &srv.operator_token, &exp))?;
        readers.extend(rt.block_on(viewers(&[server.ui_url(rig)], n, &rx))?);
        gws.push(gw);
    }
    std::thread::sleep(Duration::from_secs(1));
    let b0 = rx.batches.load(Relaxed);
    let rigs: Vec<(String, &sea_gateway::Stats)> = RIGS
        .iter()
        .zip(&gws)
        .map(|(r, g)| {
            (
                format!("{} rigs, {n} viewers each: {r}", RIGS.len()),
                &**g.stats(),
            )
        })
        .collect();
    phases.extend(measure_many(&rigs, secs, || {}));
    let batches = rx.batches.load(Relaxed) - b0;
    print(&phases, Some(&one));
    println!();
    println!(
        "(server CPU per sample: the server's threads over every rig's samples.) {} of {} viewers open at the end; {:.1} telemetry batches/s per viewer in the {}-rig phase (a rig makes {}/s: {} samples each at 2 kHz)",
        rx.open.load(Relaxed),
        readers.len(),
        batches as f64 / secs / readers.len().max(1) as f64,
        RIGS.len(),
        2000 / sea_protocol::BATCH_LEN,
        sea_protocol::BATCH_LEN
    );
    println!(
        "(the {} sim gateways run in this process: each pacing thread spins the last {} us of each 500 us tick, so on few cores the late wake-ups column is the gateways' contention, which a lab's one gateway per rig does not have)",
        RIGS.len(),
        sea_gateway::pacing::SPIN.as_micros()
    );
    for r in RIGS {
        report_rig(srv, r, true);
    }
    for r in readers {
        r.abort();
    }
    for g in gws {
        g.shutdown();
    }
    server.stop();
    Ok(())
}
