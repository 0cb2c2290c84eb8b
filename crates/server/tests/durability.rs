//! Issue 9 leftovers: the Content-Security-Policy on the page and its assets, and a single run
//! bigger than the disk budget stopped and marked. 127.0.0.1 only, bounded in time.

mod common;

use common::{block_on, http_get, server, Ui};
use sea_gateway::CommandWait;

/// The header `name` of an HTTP response (lower-cased name), if present.
fn header<'a>(resp: &'a str, name: &str) -> Option<&'a str> {
    resp.split("\r\n\r\n").next()?.lines().find_map(|l| {
        let (k, v) = l.split_once(':')?;
        k.eq_ignore_ascii_case(name).then(|| v.trim())
    })
}

#[test]
fn the_page_and_its_assets_carry_the_csp() {
    let web = std::env::temp_dir().join(format!("sea-csp-web-{}", std::process::id()));
    std::fs::create_dir_all(web.join("pkg")).unwrap();
    std::fs::write(
        web.join("index.html"),
        "<!doctype html><script type=module src=app.js></script>",
    )
    .unwrap();
    std::fs::write(web.join("app.js"), "export {};").unwrap();
    std::fs::write(web.join("pkg/x.wasm"), [0u8, 97, 115, 109]).unwrap();
    let srv = server(|c| c.web_dir = web.clone());
    block_on(async {
        for path in [
            "/",
            "/index.html",
            "/app.js",
            "/pkg/x.wasm",
            "/api/health",
            "/nope",
        ] {
            let r = http_get(&srv, path).await;
            assert_eq!(
                header(&r, "content-security-policy"),
                Some(sea_server::guard::CSP),
                "{path}: {r:.400}"
            );
            for (h, v) in [
                ("x-content-type-options", "nosniff"),
                ("x-frame-options", "DENY"),
                ("referrer-policy", "no-referrer"),
            ] {
                assert_eq!(header(&r, h), Some(v), "{path}: {h}");
            }
        }
    });
    let _ = std::fs::remove_dir_all(web);
}

/// A run whose CSV would exceed the runs directory's budget is stopped when it reaches it
/// (`end_reason: disk_budget`), the operator is told why, the CSV stays within the budget and
/// holds every sample the run counted.
#[test]
fn a_run_bigger_than_the_budget_is_stopped_and_marked() {
    let _g = common::serial();
    const BUDGET: u64 = 200_000; // ~770 rows of a 6000-sample run
    let srv = server(|c| c.runs_budget_bytes = BUDGET);
    let e = common::short_fig4();
    let _gw = common::gateway(&srv, &e, CommandWait::Lockstep);
    let (id, ended, told) = block_on(async {
        let mut op = Ui::connect(&srv.ui_url(), Some(&srv.operator_token), "op").await;
        let id = common::start(&mut op, &e).await;
        let mut told = None;
        let ended = loop {
            let m = op
                .until(
                    |m| {
                        m["type"] == "run_ended"
                            || (m["type"] == "log" && m["cmd"] == "recording_stopped")
                    },
                    60,
                )
                .await;
            if m["type"] == "log" {
                told = Some(m["detail"].as_str().unwrap_or("").to_string());
            } else {
                break m;
            }
        };
        (id, ended, told)
    });
    assert_eq!(ended["run_id"], id.as_str());
    assert_eq!(ended["reason"], "disk_budget", "{ended}");
    let told = told.expect("the operator is told why the run stopped");
    assert!(told.contains("budget"), "{told}");
    let dir = &srv.state.rig().runs_dir().expect("the rig's directory");
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join(format!("{id}.json"))).unwrap()).unwrap();
    assert_eq!(meta["end_reason"], "disk_budget");
    let samples = meta["samples"].as_u64().unwrap();
    let csv = std::fs::read_to_string(dir.join(format!("{id}.csv"))).unwrap();
    let csv_bytes = csv.len() as u64;
    let json_bytes = std::fs::metadata(dir.join(format!("{id}.json")))
        .unwrap()
        .len();
    eprintln!("budget {BUDGET} B: run stopped at {samples} samples, CSV {csv_bytes} B + JSON {json_bytes} B");
    assert!(samples > 100 && samples < 6000, "{samples} samples");
    assert_eq!(csv.lines().count() as u64, samples + 1, "header + samples");
    assert!(
        csv_bytes + json_bytes <= BUDGET,
        "{csv_bytes} + {json_bytes} > {BUDGET}"
    );
    // The runs list shows the reason.
    let list = block_on(http_get(&srv, "/api/runs"));
    assert!(list.contains("disk_budget"), "{list:.400}");
    // No run is left going.
    assert!(srv.state.rig().status().run.is_none());
}
