//! The command line of `sea` (clap derive): every command, its options and their help. Values
//! with a type (numbers, poles, law and observer names) are parsed here, so a bad one is refused
//! with the option's name before any work starts; specs whose meaning depends on other options
//! (`--axis`, `--dist`, `--slice`, `--metric`, `--shard`) are checked by the command.

use clap::{Args, Parser, Subcommand};
use sea_core::controller::{GainDesign, Law};
use sea_core::frequency::Response;
use sea_core::gains::Pole;
use sea_core::observer::ObserverKind;

/// `sea`: the paper's experiments offline.
#[derive(Parser, Debug)]
#[command(
    name = "sea",
    version,
    about = "sea: the paper's experiments offline (gains, runs to CSV, metrics, comparisons, \
             stability, frequency responses, robustness maps, identification)",
    after_help = "Every bad input gives a one-line error and exit code 2. \
                  `sea COMMAND --help` describes one command."
)]
pub struct Cli {
    /// The command; none prints this help.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The commands of `sea`.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// State-feedback gain K, continuous and sampled closed-loop poles (nominal of FILE or the
    /// paper's).
    Gains(GainsArgs),
    /// List the built-in scenarios.
    Scenarios,
    /// Validate an experiment file.
    Check {
        /// The experiment file.
        #[arg(value_name = "FILE")]
        file: String,
    },
    /// Run a scenario; metrics as text or JSON, every sample to CSV or MCAP.
    Run(RunArgs),
    /// PRC and DFC on the identical disturbance, side by side.
    Compare(CompareArgs),
    /// PRC over the scenario's DOb bandwidth sweep.
    Sweep(SweepArgs),
    /// Largest DOb bandwidth with a stable sampled loop (eigenvalue analysis).
    Stability(StabilityArgs),
    /// Frequency responses of the sampled closed loop (disturbance -> error, reference -> q2, ...).
    Bode(BodeArgs),
    /// DOb root locus: sampled-loop eigenvalues as g sweeps, unit-circle crossings.
    Locus(LocusArgs),
    /// Robustness map over truth-plant scales (grid or Monte Carlo), on every core, in shards.
    Map(Box<MapArgs>),
    /// Design the identification experiment, or fit the nominal model from a run's CSV.
    Identify(IdentifyArgs),
    /// Print a built-in scenario as an experiment file.
    Show {
        /// A built-in scenario (see `sea scenarios`).
        #[arg(value_name = "SCENARIO")]
        scenario: String,
    },
    /// Print the JSON Schema of experiment files.
    Schema,
}

/// The experiment a command runs: a built-in scenario or an experiment file.
#[derive(Args, Debug, Default)]
pub struct Source {
    /// A built-in scenario (see `sea scenarios`).
    #[arg(value_name = "SCENARIO")]
    pub scenario: Option<String>,
    /// An experiment file instead of a built-in scenario.
    #[arg(long, value_name = "FILE", conflicts_with = "scenario")]
    pub file: Option<String>,
}

/// Overrides of the experiment's controller settings.
#[derive(Args, Debug, Default)]
pub struct Overrides {
    /// The DOb implementation.
    #[arg(long, value_name = "paper|digital|encoder")]
    pub observer: Option<ObserverKind>,
    /// The DOb bandwidth g in rad/s.
    #[arg(long, value_name = "G", value_parser = finite, allow_hyphen_values = true)]
    pub dob_bandwidth: Option<f64>,
    /// The closed-loop poles, e.g. -100,-100,-75+20j,-75-20j.
    #[arg(long, value_name = "P1,P2,P3,P4", value_parser = poles, allow_hyphen_values = true)]
    pub poles: Option<Poles>,
}

/// `sea gains`.
#[derive(Args, Debug)]
pub struct GainsArgs {
    /// The closed-loop poles, e.g. -100,-100,-75+20j,-75-20j.
    #[arg(long, value_name = "P1,P2,P3,P4", value_parser = poles, allow_hyphen_values = true)]
    pub poles: Poles,
    /// Place the poles of the continuous model or of its exact discretisation.
    #[arg(long, value_name = "continuous|discrete", default_value = "continuous")]
    pub design: GainDesign,
    /// Use the nominal model of this experiment file (e.g. from `sea identify --write`).
    #[arg(long, value_name = "FILE")]
    pub file: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sea run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub source: Source,
    /// The control law.
    #[arg(long, value_name = "prc|dfc")]
    pub controller: Option<Law>,
    #[command(flatten)]
    pub overrides: Overrides,
    /// Write every sample: CSV, or MCAP when the name ends in .mcap.
    #[arg(long, value_name = "run.csv|run.mcap")]
    pub out: Option<String>,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sea compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub source: Source,
    /// Ignored beside the comparison's own PRC and DFC runs; accepted like `run`'s.
    #[arg(long, value_name = "prc|dfc")]
    pub controller: Option<Law>,
    #[command(flatten)]
    pub overrides: Overrides,
    /// Write both runs' plots as SVG.
    #[arg(long, value_name = "out.svg")]
    pub plot: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sea sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub source: Source,
    /// The control law.
    #[arg(long, value_name = "prc|dfc")]
    pub controller: Option<Law>,
    #[command(flatten)]
    pub overrides: Overrides,
    /// The DOb bandwidths in rad/s (default: the scenario's sweep).
    #[arg(long, value_name = "G1,G2,..", value_delimiter = ',', value_parser = finite,
          allow_hyphen_values = true)]
    pub bandwidths: Vec<f64>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sea stability`.
#[derive(Args, Debug)]
pub struct StabilityArgs {
    /// The closed-loop poles (default: four at -100).
    #[arg(long, value_name = "P1,P2,P3,P4", value_parser = poles, allow_hyphen_values = true)]
    pub poles: Option<Poles>,
    /// The DOb implementation.
    #[arg(long, value_name = "paper|digital|encoder", default_value = "digital")]
    pub observer: ObserverKind,
    /// Velocities from a filtered difference of this bandwidth in rad/s.
    #[arg(long, value_name = "W", value_parser = finite, allow_hyphen_values = true,
          conflicts_with = "exact_velocity")]
    pub velocity_bandwidth: Option<f64>,
    /// Measured (exact) velocities.
    #[arg(long)]
    pub exact_velocity: bool,
    /// Place the poles of the continuous model or of its exact discretisation.
    #[arg(long, value_name = "continuous|discrete", default_value = "continuous")]
    pub design: GainDesign,
    /// The largest DOb bandwidth scanned, rad/s.
    #[arg(long, value_name = "G", default_value = "5000", value_parser = finite,
          allow_hyphen_values = true)]
    pub max: f64,
    /// Use the nominal model of this experiment file.
    #[arg(long, value_name = "FILE")]
    pub file: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sea bode`.
#[derive(Args, Debug)]
pub struct BodeArgs {
    #[command(flatten)]
    pub source: Source,
    #[command(flatten)]
    pub overrides: Overrides,
    /// The laws, each once.
    #[arg(
        long,
        value_name = "prc,dfc",
        value_delimiter = ',',
        default_value = "prc,dfc"
    )]
    pub law: Vec<Law>,
    /// The responses (default: all).
    #[arg(long, value_name = "R1,..", value_delimiter = ',', value_parser = response)]
    pub responses: Vec<Response>,
    /// The lowest frequency, rad/s (default 1).
    #[arg(long, value_name = "W", value_parser = finite, allow_hyphen_values = true)]
    pub from: Option<f64>,
    /// The highest frequency, rad/s (default: Nyquist).
    #[arg(long, value_name = "W", value_parser = finite, allow_hyphen_values = true)]
    pub to: Option<f64>,
    /// The number of frequencies (2..=20000, default 300).
    #[arg(long, value_name = "N")]
    pub points: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// With --json: the sampled loop's matrices too.
    #[arg(long)]
    pub matrices: bool,
    /// Write the plot as SVG.
    #[arg(long, value_name = "bode.svg")]
    pub plot: Option<String>,
}

/// `sea locus`.
#[derive(Args, Debug)]
pub struct LocusArgs {
    #[command(flatten)]
    pub source: Source,
    #[command(flatten)]
    pub overrides: Overrides,
    /// The laws, each once.
    #[arg(
        long,
        value_name = "prc,dfc",
        value_delimiter = ',',
        default_value = "prc,dfc"
    )]
    pub law: Vec<Law>,
    /// The lowest DOb bandwidth, rad/s (default 1).
    #[arg(long, value_name = "G", value_parser = finite, allow_hyphen_values = true)]
    pub from: Option<f64>,
    /// The highest DOb bandwidth, rad/s (default 5000).
    #[arg(long, value_name = "G", value_parser = finite, allow_hyphen_values = true)]
    pub to: Option<f64>,
    /// The number of bandwidths (2..=2000, default 200).
    #[arg(long, value_name = "N")]
    pub points: Option<usize>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the plot as SVG.
    #[arg(long, value_name = "locus.svg")]
    pub plot: Option<String>,
}

/// `sea map`: a grid (`--axis`) or Monte Carlo (`--monte-carlo`) study, or `merge` / `plot`.
#[derive(Args, Debug)]
#[command(
    args_conflicts_with_subcommands = true,
    after_help = "Factors F: m1, m2, k, friction, load, encoder, dob (scales of the truth plant). \
                  The plot: PRC|DFC heat maps, a third axis as one row per value (or one --slice); \
                  Monte Carlo: histogram + ECDF per metric."
)]
pub struct MapArgs {
    /// `merge` shards or `plot` a map file.
    #[command(subcommand)]
    pub action: Option<MapAction>,
    #[command(flatten)]
    pub source: Source,
    /// A grid axis: factor F from FROM to TO in N steps (repeat for up to three axes).
    #[arg(long, value_name = "F=FROM:TO:N", allow_hyphen_values = true)]
    pub axis: Vec<String>,
    /// Monte Carlo: N draws from the --dist distributions instead of a grid.
    #[arg(long, value_name = "N")]
    pub monte_carlo: Option<usize>,
    /// Monte Carlo: the seed of the draws (default 1).
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Monte Carlo: the distribution of factor F (repeat per factor).
    #[arg(
        long,
        value_name = "F=uniform:LO:HI|normal:MEAN:SD|lognormal:MED:SIGMA",
        allow_hyphen_values = true
    )]
    pub dist: Vec<String>,
    /// The laws.
    #[arg(
        long,
        value_name = "prc,dfc",
        value_delimiter = ',',
        default_value = "prc,dfc"
    )]
    pub law: Vec<Law>,
    /// Write the map file.
    #[arg(long, value_name = "map.json")]
    pub out: Option<String>,
    #[command(flatten)]
    pub outputs: MapOutputs,
    /// Worker threads (default: RAYON_NUM_THREADS, else every core).
    #[arg(long, value_name = "N")]
    pub threads: Option<String>,
    /// Compute shard I of N (0-based I).
    #[arg(long, value_name = "I/N", conflicts_with = "shard_env")]
    pub shard: Option<String>,
    /// Compute the shard whose index is in environment variable VAR, of N.
    #[arg(long, value_name = "VAR/N")]
    pub shard_env: Option<String>,
}

/// The figure and CSV of a map (`sea map`, `map merge`, `map plot`).
#[derive(Args, Debug, Default)]
pub struct MapOutputs {
    /// Write the cells as CSV.
    #[arg(long, value_name = "map.csv")]
    pub csv: Option<String>,
    /// Write the figure as SVG.
    #[arg(long, value_name = "map.svg")]
    pub plot: Option<String>,
    /// The metric(s) summarised and drawn: one for a grid, several (comma-separated) for Monte
    /// Carlo (default rms_error).
    #[arg(long, value_name = "M")]
    pub metric: Option<String>,
    /// With --plot: one value of a grid's third axis (F=VALUE or F=#INDEX).
    #[arg(long, value_name = "F=VALUE|F=#I")]
    pub slice: Option<String>,
}

/// `sea map merge` and `sea map plot`.
#[derive(Subcommand, Debug)]
pub enum MapAction {
    /// Shards of one map into the unsharded file (byte for byte).
    Merge {
        /// The shard files.
        #[arg(value_name = "PART.json")]
        parts: Vec<String>,
        /// The merged map file.
        #[arg(long, value_name = "map.json")]
        out: Option<String>,
        #[command(flatten)]
        outputs: MapOutputs,
    },
    /// The figure and CSV of a map file (a shard's missing cells grey).
    Plot {
        /// The map file.
        #[arg(value_name = "MAP.json")]
        map: Option<String>,
        #[command(flatten)]
        outputs: MapOutputs,
    },
}

/// `sea identify RUN.csv` (fit) or `sea identify design`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct IdentifyArgs {
    /// `design`: write the identification experiment instead of fitting.
    #[command(subcommand)]
    pub action: Option<IdentifyAction>,
    /// The run's CSV (from `sea run --out` or a recording): u, q1, q2.
    #[arg(value_name = "RUN.csv")]
    pub run: Option<String>,
    /// The experiment that produced the run (its multisine gives the FRF).
    #[arg(long, value_name = "FILE")]
    pub experiment: Option<String>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Write the FRF against the model as SVG (needs --experiment).
    #[arg(long, value_name = "ident.svg")]
    pub plot: Option<String>,
    /// Write the experiment with the fitted `nominal`.
    #[arg(long, value_name = "FILE")]
    pub write: Option<String>,
    /// The velocity scale of the Coulomb friction's smoothing, rad/s.
    #[arg(long, value_name = "V", value_parser = finite, allow_hyphen_values = true)]
    pub friction_smoothing: Option<f64>,
    /// Do not fit Coulomb friction.
    #[arg(long)]
    pub no_friction: bool,
}

/// `sea identify design`.
#[derive(Subcommand, Debug)]
pub enum IdentifyAction {
    /// Write the identification experiment (multisine under a gentle loop; `sea run --file` runs
    /// it).
    Design(IdentDesignArgs),
}

/// Options of `sea identify design`.
#[derive(Args, Debug)]
pub struct IdentDesignArgs {
    /// Write the experiment here (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<String>,
    /// Take the nominal, truth plant and torque limit of this experiment file.
    #[arg(long, value_name = "FILE")]
    pub from: Option<String>,
    /// The torque limit, N m.
    #[arg(long, value_name = "NM", value_parser = finite, allow_hyphen_values = true)]
    pub torque_limit: Option<f64>,
    /// The link's range, rad.
    #[arg(long, value_name = "RAD", value_parser = finite, allow_hyphen_values = true)]
    pub link_range: Option<f64>,
    /// The multisine's highest frequency, Hz.
    #[arg(long, value_name = "HZ", value_parser = finite, allow_hyphen_values = true)]
    pub f_max: Option<f64>,
    /// The number of multisine periods.
    #[arg(long, value_name = "N")]
    pub periods: Option<u32>,
    /// The seed of the multisine's phases.
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
}

/// A pole list as one option value (clap treats a `Vec` field as a repeated option).
#[derive(Debug, Clone, PartialEq)]
pub struct Poles(pub Vec<Pole>);

/// A finite number.
fn finite(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: {s:?}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be finite, got {s}"))
    }
}

fn response(s: &str) -> Result<Response, String> {
    Response::from_name(s.trim()).ok_or_else(|| {
        let names: Vec<&str> = Response::ALL.iter().map(|r| r.name()).collect();
        format!("unknown response; known: {}", names.join(", "))
    })
}

/// Parses a pole list like `-100,-100,-75+20j,-75-20j`.
pub fn poles(s: &str) -> Result<Poles, String> {
    s.split(',').map(pole).collect::<Result<_, _>>().map(Poles)
}

fn pole(p: &str) -> Result<Pole, String> {
    let p = p.trim();
    let part = |t: &str| finite(t).map_err(|why| format!("{why} in pole {p:?}"));
    let Some(body) = p.strip_suffix('j') else {
        return Ok(Pole::real(part(p)?));
    };
    // Split at the last sign that is neither the leading one nor an exponent's.
    let bytes = body.as_bytes();
    let idx = (1..bytes.len())
        .rev()
        .find(|&i| {
            (bytes[i] == b'+' || bytes[i] == b'-') && bytes[i - 1] != b'e' && bytes[i - 1] != b'E'
        })
        .ok_or_else(|| format!("bad complex pole {p:?} (write -75+20j)"))?;
    Ok(Pole {
        re: part(&body[..idx])?,
        im: part(&body[idx..])?,
    })
}

/// A clap error as the one line `sea` prints: the message (with the lines that continue it),
/// clap's suggestion if any, the usage.
pub fn one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let mut out = String::new();
    let mut usage = None;
    for block in text.split("\n\n").map(str::trim).filter(|b| !b.is_empty()) {
        let lines = block.split('\n').map(str::trim);
        if let Some(u) = block.strip_prefix("Usage: ") {
            usage = Some(u.replace('\n', " "));
        } else if let Some(m) = block.strip_prefix("error: ") {
            out = m.split('\n').map(str::trim).collect::<Vec<_>>().join(" ");
        } else {
            for tip in lines.filter_map(|l| l.strip_prefix("tip: ")) {
                // "to pass '--x' as a value, use '-- --x'": no `sea` command takes such values.
                if !tip.starts_with("to pass") {
                    out += &format!("; {tip}");
                }
            }
        }
    }
    if let Some(u) = usage {
        out += &format!(" (usage: {u}; more with --help)");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(v: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("sea").chain(v.iter().copied()))
    }

    #[test]
    fn the_definition_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }

    #[test]
    fn parses_options_flags_and_poles() {
        let cli = parse(&[
            "run",
            "fig4",
            "--poles=-1,-2,-3+4j,-3-4j",
            "--json",
            "--out",
            "x.csv",
        ])
        .unwrap();
        let Some(Command::Run(r)) = cli.command else {
            panic!("not run");
        };
        assert_eq!(r.source.scenario.as_deref(), Some("fig4"));
        assert!(r.json);
        assert_eq!(r.out.as_deref(), Some("x.csv"));
        let p = r.overrides.poles.unwrap().0;
        assert_eq!(p[2], Pole { re: -3.0, im: 4.0 });
        assert_eq!(p[3], Pole { re: -3.0, im: -4.0 });
        // A value that starts with '-' after a space is the option's value, not an option.
        let cli = parse(&["gains", "--poles", "-1e2,-1E+2,-75+2e1j,-75-2e1j"]).unwrap();
        let Some(Command::Gains(g)) = cli.command else {
            panic!("not gains");
        };
        assert_eq!(g.poles.0[1], Pole::real(-100.0));
        assert_eq!(
            g.poles.0[2],
            Pole {
                re: -75.0,
                im: 20.0
            }
        );
        assert!(parse(&["run", "--bogus"]).is_err());
        assert!(poles("-1,abc").is_err());
        assert!(poles("nan").is_err());
        assert!(poles("-75+20").is_err(), "a complex pole without its j");
        assert!(poles("+j").is_err());
    }

    #[test]
    fn subcommands_and_positionals_share_a_command() {
        let cli = parse(&["map", "fig4", "--axis", "m2=1:2:3", "--axis", "k=1:2:3"]).unwrap();
        let Some(Command::Map(m)) = cli.command else {
            panic!("not map");
        };
        assert!(m.action.is_none());
        assert_eq!(m.source.scenario.as_deref(), Some("fig4"));
        assert_eq!(m.axis, ["m2=1:2:3", "k=1:2:3"]);
        let cli = parse(&["map", "merge", "a.json", "b.json", "--out", "m.json"]).unwrap();
        let Some(Command::Map(m)) = cli.command else {
            panic!("not map");
        };
        assert!(matches!(m.action, Some(MapAction::Merge { parts, .. }) if parts.len() == 2));
        let cli = parse(&["identify", "design", "--link-range", "-1"]).unwrap();
        let Some(Command::Identify(i)) = cli.command else {
            panic!("not identify");
        };
        let Some(IdentifyAction::Design(d)) = i.action else {
            panic!("not identify design");
        };
        assert_eq!(d.link_range, Some(-1.0));
        assert!(parse(&["identify", "run.csv", "--no-friction"]).is_ok());
    }

    #[test]
    fn bad_values_name_their_option_on_one_line() {
        for (args, want) in [
            (
                &["run", "fig4", "--dob-bandwidth", "NaN"][..],
                "--dob-bandwidth",
            ),
            (
                &["run", "fig4", "--controller", "pid"],
                "expected prc or dfc",
            ),
            (&["bode", "fig4", "--law", "prc,pid"], "--law"),
            (&["bode", "fig4", "--responses", "nope"], "known: "),
            (&["bode", "fig4", "--points", "x"], "--points"),
            (&["run", "fig4", "--file", "f.json"], "cannot be used with"),
            (
                &["stability", "--exact-velocity", "--velocity-bandwidth", "9"],
                "cannot be used",
            ),
            (&["run", "--bogus"], "--bogus"),
        ] {
            let e = parse(args).unwrap_err();
            let line = one_line(&e);
            assert!(line.contains(want), "{args:?}: want {want:?} in {line:?}");
            assert!(!line.contains('\n'), "{line:?}");
        }
        let line = one_line(&parse(&["run", "fig4", "--jsn"]).unwrap_err());
        assert_eq!(
            line,
            "unexpected argument '--jsn' found; a similar argument exists: '--json' \
             (usage: sea run --json <SCENARIO>; more with --help)"
        );
    }
}
