//! `sea map` end to end: the same bytes on any thread count, shards that merge into exactly the
//! unsharded file, merge refusing what is not one whole map, Monte Carlo by seed, Ctrl-C.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn sea(args: &[&str], env: &[(&str, &str)]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_sea"))
        .args(args)
        .envs(env.iter().copied())
        .env_remove("RAYON_NUM_THREADS")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sea-map-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// fig4 cut to `seconds` (the step at 5 s and some friction), as a file.
fn short_fig4(d: &Path, seconds: f64) -> String {
    let (code, src, _) = sea(&["show", "fig4"], &[]);
    assert_eq!(code, 0);
    let mut v: serde_json::Value = serde_json::from_str(&src).unwrap();
    v["duration_s"] = seconds.into();
    v["windows"] = serde_json::json!([{"name": "friction", "t0_s": 5.5, "t1_s": seconds}]);
    v.as_object_mut().unwrap().remove("$schema");
    let p = d.join("fig4-short.json");
    std::fs::write(&p, v.to_string()).unwrap();
    p.to_str().unwrap().to_string()
}

/// `sea map --file FILE --axis m2=0.5:2:3 --axis K_AXIS`.
fn grid_args<'a>(file: &'a str, k_axis: &'a str) -> Vec<&'a str> {
    vec![
        "map",
        "--file",
        file,
        "--axis",
        "m2=0.5:2:3",
        "--axis",
        k_axis,
    ]
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn threads_and_shards_give_the_same_bytes() {
    let d = dir("shards");
    let file = short_fig4(&d, 6.0);
    let grid = grid_args(&file, "k=0.6:1.4:3");
    let run = |extra: &[&str], env: &[(&str, &str)]| {
        let mut a: Vec<&str> = grid.to_vec();
        a.extend_from_slice(extra);
        let (code, out, err) = sea(&a, env);
        assert_eq!(code, 0, "{err}");
        out
    };
    let one = d.join("one.json");
    let two = d.join("two.json");
    let env3 = d.join("env3.json");
    let csv = d.join("one.csv");
    let svg = d.join("one.svg");
    let summary = run(
        &[
            "--threads",
            "1",
            "--out",
            s(&one),
            "--csv",
            s(&csv),
            "--plot",
            s(&svg),
        ],
        &[],
    );
    run(&["--threads", "2", "--out", s(&two)], &[]);
    run(&["--out", s(&env3)], &[("RAYON_NUM_THREADS", "3")]);
    let bytes = std::fs::read(&one).unwrap();
    assert_eq!(bytes, std::fs::read(&two).unwrap(), "1 vs 2 threads");
    assert_eq!(bytes, std::fs::read(&env3).unwrap(), "RAYON_NUM_THREADS=3");
    assert!(
        summary.contains("prc") && summary.contains("dfc"),
        "{summary}"
    );
    // 3 x 3 points x 2 laws, every cell in the CSV.
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap().lines().count(),
        1 + 18
    );
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(svg_text.starts_with("<svg") && svg_text.contains("PRC") && svg_text.contains("DFC"));
    assert!(svg_text.matches("<rect x=").count() >= 18);
    // Every cell has the linear stability of its mismatched sampled loop.
    let text = String::from_utf8_lossy(&bytes);
    let cells: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("{\"index\""))
        .collect();
    assert_eq!(cells.len(), 18);
    for c in cells {
        let v: serde_json::Value = serde_json::from_str(c.trim_end_matches(',')).unwrap();
        let r = v["spectral_radius"].as_f64().unwrap();
        assert_eq!(v["linear_stable"].as_bool(), Some(r < 1.0), "{c}");
    }
    assert!(
        summary.contains("lin.uns") && summary.contains("big.err"),
        "{summary}"
    );
    // `sea map plot` of the written file draws the same SVG and CSV.
    let (re_svg, re_csv) = (d.join("re.svg"), d.join("re.csv"));
    let (code, _, err) = sea(
        &[
            "map",
            "plot",
            s(&one),
            "--plot",
            s(&re_svg),
            "--csv",
            s(&re_csv),
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read_to_string(&re_svg).unwrap(), svg_text);
    assert_eq!(
        std::fs::read(&re_csv).unwrap(),
        std::fs::read(&csv).unwrap()
    );

    // Four shards (sizes 4 or 5), merged in any order: byte for byte the unsharded file.
    let parts: Vec<PathBuf> = (0..4).map(|i| d.join(format!("part{i}.json"))).collect();
    for (i, p) in parts.iter().enumerate() {
        let shard = format!("{i}/4");
        run(&["--shard", &shard, "--out", s(p)], &[]);
    }
    let merged = d.join("merged.json");
    let (code, _, err) = sea(
        &[
            "map",
            "merge",
            s(&parts[2]),
            s(&parts[0]),
            s(&parts[3]),
            s(&parts[1]),
            "--out",
            s(&merged),
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(bytes, std::fs::read(&merged).unwrap(), "merged shards");
    // The shard index can come from the environment (Kubernetes Indexed Job).
    let from_env = d.join("env-part.json");
    run(
        &[
            "--shard-env",
            "JOB_COMPLETION_INDEX/4",
            "--out",
            s(&from_env),
        ],
        &[("JOB_COMPLETION_INDEX", "2")],
    );
    assert_eq!(
        std::fs::read(&from_env).unwrap(),
        std::fs::read(&parts[2]).unwrap()
    );

    // Merge refuses a missing shard, a duplicate, a whole map and a different map.
    let refuse = |files: &[&Path], why: &str| {
        let mut a = vec!["map", "merge"];
        a.extend(files.iter().map(|p| s(p)));
        a.extend(["--out", s(&merged)]);
        let (code, _, err) = sea(&a, &[]);
        assert_eq!(code, 2, "{why}: {err}");
        assert!(err.contains(why), "{why}: {err}");
    };
    refuse(&[&parts[0], &parts[1], &parts[2]], "missing");
    refuse(&[&parts[0], &parts[1], &parts[1], &parts[3]], "given twice");
    refuse(&[&one], "not a shard");
    // A shard plots, its missing cells grey and the title saying so; the merge has none grey.
    let (shard_svg, merged_svg) = (d.join("shard.svg"), d.join("merged.svg"));
    let (code, _, err) = sea(&["map", "plot", s(&parts[0]), "--plot", s(&shard_svg)], &[]);
    assert!(code == 0 && err.contains("not a whole map"), "{err}");
    let shard_text = std::fs::read_to_string(&shard_svg).unwrap();
    let grey = "<title>not computed</title>";
    let in_shard = sea_core::map::shard_range(18, 0, 4).unwrap().len();
    assert_eq!(
        shard_text.matches(grey).count(),
        18 - in_shard,
        "{shard_text}"
    );
    assert!(shard_text.contains(&format!("PARTIAL: {} of 18 cells", 18 - in_shard)));
    let (code, _, err) = sea(&["map", "plot", s(&merged), "--plot", s(&merged_svg)], &[]);
    assert_eq!(code, 0, "{err}");
    let merged_text = std::fs::read_to_string(&merged_svg).unwrap();
    assert_eq!(merged_text.matches(grey).count(), 0);
    assert_eq!(
        merged_text, svg_text,
        "the merged map draws as the unsharded one"
    );
    let other = d.join("other.json");
    let mut a = grid_args(&file, "k=0.6:1.5:3");
    a.extend(["--shard", "1/4", "--out", s(&other)]);
    assert_eq!(sea(&a, &[]).0, 0);
    refuse(
        &[&parts[0], &other, &parts[2], &parts[3]],
        "a different map",
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn monte_carlo_is_reproducible_by_seed() {
    let d = dir("mc");
    let file = short_fig4(&d, 6.0);
    let mc = |seed: &str, out: &Path| {
        let (code, stdout, err) = sea(
            &[
                "map",
                "--file",
                &file,
                "--monte-carlo",
                "6",
                "--seed",
                seed,
                "--dist",
                "m2=uniform:0.8:1.2",
                "--dist",
                "friction=lognormal:1:0.3",
                "--metric",
                "friction.rms_error",
                "--out",
                s(out),
                "--threads",
                "2",
            ],
            &[],
        );
        assert_eq!(code, 0, "{err}");
        stdout
    };
    let (a, b, c) = (d.join("a.json"), d.join("b.json"), d.join("c.json"));
    let printed = mc("7", &a);
    mc("7", &b);
    mc("8", &c);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&c).unwrap());
    assert!(
        printed.contains("p5") && printed.contains("p95"),
        "{printed}"
    );
    let text = std::fs::read_to_string(&a).unwrap();
    assert!(text.contains("\"cells_done\": 12"), "6 draws x 2 laws");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bad_map_arguments_are_one_line_errors() {
    for (args, needle) in [
        (vec!["map", "fig4"], "--axis"),
        (
            vec!["map", "fig4", "--axis", "mass=1:2:3"],
            "unknown factor",
        ),
        (vec!["map", "fig4", "--axis", "m2=1:2"], "FROM:TO:N"),
        (
            vec!["map", "fig4", "--axis", "m2=0:2:3"],
            "must be positive",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:3", "--axis", "m2=1:2:3"],
            "at most once",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:3", "--law", "pid"],
            "--law",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:3", "--metric", "nope"],
            "--metric",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:3", "--shard", "4/4"],
            "--shard",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:3", "--threads", "0"],
            "--threads",
        ),
        (vec!["map", "fig4", "--monte-carlo", "5"], "--dist"),
        (
            vec![
                "map",
                "fig4",
                "--monte-carlo",
                "5",
                "--dist",
                "k=normal:-1:0.1",
            ],
            "normal mean",
        ),
        (vec!["map", "merge"], "shard files"),
        (
            vec![
                "map",
                "fig4",
                "--axis",
                "m1=1:2:2",
                "--axis",
                "m2=1:2:2",
                "--axis",
                "k=1:2:2",
                "--axis",
                "load=1:2:2",
            ],
            "1..=3",
        ),
        (
            vec![
                "map",
                "fig4",
                "--axis",
                "m2=1:2:2",
                "--metric",
                "rms_error,u_noise",
            ],
            "a grid map shows one metric",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:2", "--slice", "m2=1"],
            "--slice belongs to --plot",
        ),
        (
            vec!["map", "fig4", "--axis", "m2=1:2:2", "--plot", "m.png"],
            "only .svg",
        ),
        (
            vec![
                "map",
                "fig4",
                "--axis",
                "m2=1:2:2",
                "--axis",
                "k=1:2:2",
                "--axis",
                "load=0.5:1.5:13",
                "--plot",
                "m.svg",
            ],
            "--slice load=VALUE",
        ),
    ] {
        let (code, _, err) = sea(&args, &[]);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}

/// Ctrl-C (SIGINT) after the map started: the workers finish their cell, the file is written and
/// says it is partial, the exit code is not 0, and merge refuses it.
#[cfg(unix)]
#[test]
fn ctrl_c_leaves_a_partial_result_that_says_so() {
    let d = dir("sigint");
    let file = short_fig4(&d, 25.0);
    let out = d.join("partial.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_sea"))
        .args([
            "map",
            "--file",
            &file,
            "--axis",
            "m2=0.5:2:40",
            "--axis",
            "k=0.6:1.4:40",
        ])
        .args(["--threads", "1", "--out", s(&out)])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for the line the map prints once its handler is installed (a condition, not a time).
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    err.read_line(&mut line).unwrap();
    assert!(line.starts_with("map: 3200 cells"), "{line}");
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(2), "{rest}");
    assert!(rest.contains("interrupted"), "{rest}");
    let text = std::fs::read_to_string(&out).unwrap();
    let state = text.lines().nth(2).unwrap();
    assert!(state.contains("\"complete\": false"), "{state}");
    assert!(!state.contains("\"cells_done\": 3200"), "{state}");
    std::fs::remove_dir_all(&d).ok();
}

/// A small well-formedness check: every tag closed in order, attributes quoted, entities known.
fn assert_well_formed_xml(text: &str) {
    let mut stack: Vec<String> = vec![];
    let mut rest = text;
    while let Some(open) = rest.find('<') {
        let between = &rest[..open];
        assert!(!between.contains('>'), "stray '>' in text: {between:?}");
        for (k, _) in between.match_indices('&') {
            let tail = &between[k..];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;", "&#"]
                    .iter()
                    .any(|e| tail.starts_with(e)),
                "bad entity: {tail:.20}"
            );
        }
        let close = rest[open..].find('>').expect("unclosed tag") + open;
        let tag = &rest[open + 1..close];
        assert!(!tag.contains('<'), "'<' inside a tag: {tag:?}");
        assert_eq!(
            tag.matches('"').count() % 2,
            0,
            "unbalanced quotes: {tag:?}"
        );
        if let Some(name) = tag.strip_prefix('/') {
            assert_eq!(
                stack.pop().as_deref(),
                Some(name.trim()),
                "mismatched </{name}>"
            );
        } else if !tag.starts_with('?') && !tag.starts_with('!') && !tag.ends_with('/') {
            let name = tag.split_whitespace().next().expect("tag name");
            stack.push(name.to_string());
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "unclosed: {stack:?}");
    assert!(text.trim_start().starts_with("<svg") || text.trim_start().starts_with("<?xml"));
}

/// `sea map ARGS --plot` on 1 and 2 threads (`--out out` on both): the same well-formed SVG
/// both times; returns it and the printed summary.
fn plot_on_1_and_2_threads(args: &[&str], d: &Path, out: &Path) -> (String, String) {
    let mut svgs = vec![];
    let mut printed = String::new();
    for threads in ["1", "2"] {
        let svg = d.join(format!("threads-{threads}.svg"));
        let mut a = args.to_vec();
        a.extend(["--threads", threads, "--plot", s(&svg), "--out", s(out)]);
        let (code, stdout, err) = sea(&a, &[]);
        assert_eq!(code, 0, "{err}");
        svgs.push(std::fs::read_to_string(&svg).unwrap());
        printed = stdout;
    }
    assert_eq!(svgs[0], svgs[1], "1 vs 2 threads");
    assert_well_formed_xml(&svgs[0]);
    (svgs.swap_remove(0), printed)
}

#[test]
fn three_axis_maps_plot_one_panel_per_slice_and_law_on_one_colour_bar() {
    let d = dir("plot3");
    let file = short_fig4(&d, 6.0);
    let grid = [
        "map",
        "--file",
        &file,
        "--axis",
        "m2=0.5:2:2",
        "--axis",
        "k=0.8:1.2:2",
        "--axis",
        "load=0.5:1.5:3",
    ];
    let map_json = d.join("g.json");
    let (svg, _) = plot_on_1_and_2_threads(&grid, &d, &map_json);
    // 3 slices x 2 laws panels, each titled with its slice value; every cell drawn once; one
    // colour bar; no cell missing.
    assert_eq!(svg.matches("class=\"panel\"").count(), 6, "{svg}");
    for v in ["0.5", "1", "1.5"] {
        for law in ["PRC", "DFC"] {
            assert!(
                svg.contains(&format!(">{law}, load = {v}</text>")),
                "{law} {v}"
            );
        }
    }
    assert_eq!(svg.matches("<title>prc m2=").count(), 12);
    assert_eq!(svg.matches("<title>dfc m2=").count(), 12);
    assert_eq!(svg.matches("class=\"colourbar\"").count(), 1);
    assert!(!svg.contains("<title>not computed</title>"));
    // `sea map plot` of the file: the same figure.
    let replot = |extra: &[&str], out: &Path| {
        let mut a = vec!["map", "plot", s(&map_json), "--plot", s(out)];
        a.extend_from_slice(extra);
        sea(&a, &[])
    };
    let re = d.join("re.svg");
    assert_eq!(replot(&[], &re).0, 0);
    assert_eq!(std::fs::read_to_string(&re).unwrap(), svg);
    // One slice, by value or index: two panels; slicing the first axis leaves k x load.
    for (slice, title, cells) in [
        ("load=1", "PRC, load = 1<", 8),
        ("load=#2", "DFC, load = 1.5<", 8),
        ("m2=2", "PRC, m2 = 2<", 12),
    ] {
        let out = d.join("slice.svg");
        let (code, _, err) = replot(&["--slice", slice], &out);
        assert_eq!(code, 0, "{slice}: {err}");
        let t = std::fs::read_to_string(&out).unwrap();
        assert_well_formed_xml(&t);
        assert_eq!(t.matches("class=\"panel\"").count(), 2, "{slice}");
        assert!(t.contains(title), "{slice}");
        assert_eq!(
            t.matches("<title>").count(),
            cells,
            "{slice}: its cells, both laws"
        );
    }
    // A value not on the axis: a one-line error naming the axis' values, nothing written;
    // `sea map` refuses it before running a cell.
    let bad = d.join("bad.svg");
    let (code, _, err) = replot(&["--slice", "load=1.2"], &bad);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("not a value of the axis; it has 0.5, 1, 1.5"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(!bad.exists());
    let mut a = grid.to_vec();
    a.extend(["--plot", s(&bad), "--slice", "friction=1"]);
    let (code, _, err) = sea(&a, &[]);
    assert!(
        code == 2 && err.contains("not an axis of this map"),
        "{err}"
    );
    assert!(!err.contains("cells on"), "refused before computing: {err}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn monte_carlo_plot_marks_the_printed_percentiles_and_counts_diverged_runs() {
    let d = dir("plotmc");
    let file = short_fig4(&d, 6.0);
    // A soft spring: some runs diverge.
    let mc = [
        "map",
        "--file",
        &file,
        "--monte-carlo",
        "10",
        "--seed",
        "2",
        "--dist",
        "k=uniform:0.05:0.6",
        "--metric",
        "rms_error,u_noise",
    ];
    let json = d.join("mc.json");
    let (svg, printed) = plot_on_1_and_2_threads(&mc, &d, &json);
    // A row of panels per metric; the printed summary has a table per metric, its rows: law
    // runs stable oscill big.err lin.uns diverged p5 p25 median p75 p95.
    assert!(svg.contains("\nrms_error: histogram") && svg.contains("\nu_noise: histogram"));
    let mut rows = 0;
    let mut marked = 0;
    let mut diverged = 0;
    for line in printed.lines() {
        let row: Vec<&str> = line.split_whitespace().collect();
        if !matches!(row.first(), Some(&"prc") | Some(&"dfc")) {
            continue;
        }
        rows += 1;
        let n: Vec<usize> = row[1..7].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(
            n[1..].iter().sum::<usize>(),
            n[0],
            "the verdicts cover every run: {line}"
        );
        let counts = format!(
            "{}: {} runs: {} stable, {} oscillate, {} large error, {} linearised loop unstable, {} diverged (left out of both panels)",
            row[0].to_uppercase(),
            n[0],
            n[1],
            n[2],
            n[3],
            n[4],
            n[5]
        );
        assert!(svg.contains(&counts), "{counts}\n{printed}");
        let marks = format!("p5 = {}, median = {}, p95 = {}", row[7], row[9], row[11]);
        assert!(svg.contains(&marks), "{marks}\n{printed}");
        marked += usize::from(row[7] != "-");
        diverged += n[5];
    }
    assert_eq!(rows, 4, "2 metrics x 2 laws: {printed}");
    assert!(marked >= 2, "some law has bounded runs: {printed}");
    assert!(diverged >= 1, "some run diverged: {printed}");
    // `sea map plot` of the file draws the same figure; a Monte Carlo study has no slices.
    let re = d.join("re.svg");
    let (code, _, err) = sea(
        &[
            "map",
            "plot",
            s(&json),
            "--plot",
            s(&re),
            "--metric",
            "rms_error,u_noise",
        ],
        &[],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read_to_string(&re).unwrap(), svg);
    let (code, _, err) = sea(
        &["map", "plot", s(&json), "--plot", s(&re), "--slice", "k=1"],
        &[],
    );
    assert!(code == 2 && err.contains("no axes"), "{err}");
    std::fs::remove_dir_all(&d).ok();
}
