//! `madrc`: the command line. Thin: parses arguments, calls the `madrc` library, prints, and maps
//! errors to exit codes (0 success, 1 the simulation diverged, 2 bad input).

use anyhow::Context;
use clap::{Parser, Subcommand};
use madrc::io::output::{self, Staged};
use madrc::scenario::{Model, Scenario};
use std::io::{self, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "madrc",
    version,
    about = "Modified ADRC for electro-hydraulic actuators and uncertain n-th order plants"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scenario (default: the paper's built-in scenario) and write its outputs.
    Simulate {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "madrc-out")]
        out: PathBuf,
        /// Write every K-th sample to trajectory.csv (and the last); the metrics use every
        /// sample. A run whose CSV would not fit the free space is refused, naming this flag.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        record_every: u64,
        /// Open loop: play this plan (CSV `t [s]`, `u [V]`, as `madrc experiment` writes it, at
        /// the scenario's Ts) on the scenario's plant instead of its controller, for as long as
        /// the plan lasts; trajectory.csv is then a record for `madrc identify`.
        #[arg(long)]
        play: Option<PathBuf>,
    },
    /// Poles, stable ranges, the paper's polynomial, Lemma 1, Theorem 1, robust stability and
    /// stability maps of a scenario (default: the paper scenario).
    ///
    /// The analysis is of the linearised loop: b constant at its nominal value (the valve-flow b
    /// at rest), no dead-zone, no limits. b keeps its sign: b < 0 with b_sign = -1 is reported as
    /// the mirror of b > 0. Eigenvalues come from balanced loop matrices (as MATLAB's `eig`),
    /// each with an error estimate (the change under perturbations of the size of the solver's
    /// backward error): a pole printed with `~` is multiple or clustered (estimated error above
    /// 1e-6 of its size), and a verdict whose poles' errors reach across the stability boundary is
    /// marked NOT TRUSTED. Eq. (56) is shown as printed and corrected,
    /// u ~ -(1/b) p/(s + p) (g - A(s) y*) with p = c0 beta b. M(s) and G(s) are plotted for the
    /// real observer (A_m - L C) beside eq. (24)-(25)'s formula, and the report says when they
    /// differ. Exit 1 when the sampled-data loop is unstable.
    Analyze {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Print the report as JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Output directory for analysis.json and the plots.
        #[arg(long, default_value = "madrc-out")]
        out: PathBuf,
    },
    /// Robust stability proven over the whole `[uncertainty]` box (default: the built-in
    /// paper-uncertain scenario): `certified` (every pole of the sampled loop inside a proven
    /// radius below 1 for every plant of the box), `counterexample` (a plant of the box with
    /// radius >= 1, exit 1) or `undecided` (the budget ran out). Interval arithmetic under
    /// outward rounding, branch and bound over sub-boxes; writes certificate.json (re-checked by
    /// `--check` and by tools/check_certificate.py) and certify.json. See docs/CERTIFY.md.
    Certify {
        /// Scenario TOML file with an [uncertainty] box; without it, the paper's box.
        scenario: Option<PathBuf>,
        /// Print the report as JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Output directory for certificate.json and certify.json.
        #[arg(long, default_value = "madrc-out")]
        out: PathBuf,
        /// Re-verify a certificate file instead (no search): exit 0 valid, 1 invalid.
        #[arg(long, value_name = "CERT.json")]
        check: Option<PathBuf>,
        /// Sub-boxes examined at most before the verdict is undecided.
        #[arg(long, default_value_t = 200_000)]
        max_boxes: usize,
        /// Bisection steps of the robust stability margin (0: margin from the verdict alone).
        #[arg(long, default_value_t = 5)]
        margin_steps: usize,
        /// Also the certified upper gain margin over the box (b scaled up until the proof fails;
        /// a box of a and b).
        #[arg(long)]
        gain_margin: bool,
        /// Also a certified upper bound on the peak sensitivity Ms over the box (when certified).
        #[arg(long)]
        ms: bool,
    },
    /// Algorithm 1 from parameter bounds, optionally beside a practical robust design.
    Design {
        /// Bounds TOML file (order, h_max, d_max, h_rate_max, d_rate_max, a_max, b_min, b_sign, ...).
        #[arg(long)]
        bounds: PathBuf,
        /// Also search a practical design: best RMS tracking on the nominal plant subject to
        /// sampled-data robust stability over the box.
        #[arg(long)]
        practical: bool,
        /// Scenario giving the nominal plant, reference, Ts and (optionally) the box for --practical.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Write the designed `[controller]` section to this file.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The modified ADRC beside LADRC (b0 = b and b0 off by 0.25, 0.5, 2, 4) and PID, and a sweep
    /// of the true b from 10 to 1000.
    ///
    /// With --tune, every family (modified ADRC, LADRC with feed-forward, PID with a filtered
    /// derivative) is first tuned on the same objective: the worst rms error over the vertices of
    /// the scenario's `[uncertainty]` box and the nominal plant, with its sensor, limits and Ts,
    /// subject to sampled-data stability over the box (vertices and a 3-point grid per axis);
    /// Nelder-Mead (argmin) in log-gains, seeded restarts. Then each tuned design's b sweep, Monte
    /// Carlo and Pareto front of error against sensor-induced command.
    Compare {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Print the table as JSON.
        #[arg(long)]
        json: bool,
        /// Output directory.
        #[arg(long, default_value = "madrc-out")]
        out: PathBuf,
        /// Tune every family alike before comparing.
        #[arg(long)]
        tune: bool,
        #[command(flatten)]
        tuning: compare::TuneArgs,
    },
    /// Monte Carlo over the scenario's `[uncertainty]` section, in parallel.
    Montecarlo {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Number of runs (1 ..= 1e8, and no more than half the free memory at about 1 kB a run).
        #[arg(long, allow_hyphen_values = true)]
        runs: usize,
        /// Seed of the sampler (run i uses stream i).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Worker threads (default: all cores; more than the core count is capped at it). Results
        /// do not depend on it.
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory.
        #[arg(long, default_value = "madrc-out")]
        out: PathBuf,
    },
    /// Sweep one or two parameters on a grid and plot a metric.
    Sweep {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// NAME=LO:HI:N[:log], once or twice (N in 1 ..= 1000; each grid point is validated as a
        /// scenario file). NAME: k0, gamma, w0, b, a0 .. a(n-1) (a plant given by `a`),
        /// dead_zone (half-width [V]), noise_std [m], or eha.FIELD for a plant given by
        /// [plant.eha], FIELD one of bulk_modulus, volume, leakage, mass, spring, damper, area,
        /// supply_pressure, valve_gain; fmu.NAME, a Real parameter of a plant FMU; or
        /// valve_cylinder.FIELD, any field of [plant.valve_cylinder] (SI, as there).
        #[arg(long = "param", required = true)]
        params: Vec<String>,
        /// Metric to report: rms_error, max_abs_error, rms_error_second_half,
        /// max_abs_error_second_half, iae, itae, max_abs_u, total_variation_u.
        #[arg(long, default_value = "rms_error")]
        metric: String,
        /// Worker threads (default: all cores; more than the core count is capped at it).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory.
        #[arg(long, default_value = "madrc-out")]
        out: PathBuf,
    },
    /// The scenario's controller (or with --plant its plant) as an FMI 2.0 (or --fmi 3: 3.0) co-simulation FMU for
    /// Simulink, OpenModelica, Dymola or any FMI master (linux64).
    ///
    /// Controller (any family): inputs y, y_ref [m]; outputs u [V] (and the modified ADRC's z,
    /// z_hat [V], omega_hat); the design (ts, limits, the family's gains) as parameters,
    /// tunable before initialisation. It samples at t_start + k Ts; at an instant, u read after
    /// the inputs are set is u(k) of them (direct feedthrough); doStep of any length commits
    /// the samples it crosses. Plant: input u [V]; outputs y [m] and the state (the
    /// valve-cylinder's v, p1, p2, x_v); doStep of any length integrates with u held, as
    /// `madrc simulate`. The FMU's binary is `libmadrc_fmu.so`, built beside `madrc` by
    /// `cargo build --release`.
    Fmu {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Export the plant instead of the controller.
        #[arg(long)]
        plant: bool,
        /// FMI version: 2 (2.0) or 3 (3.0), co-simulation either way.
        #[arg(long, default_value = "2")]
        fmi: String,
        /// The FMU file to write.
        #[arg(long, required_unless_present = "ssp", conflicts_with = "ssp")]
        out: Option<PathBuf>,
        /// Instead of one FMU, the whole loop as an SSP 1.0 file: a reference FMU, the
        /// controller FMU and the plant FMU (the scenario's `[plant.fmu]` when it has one),
        /// connected, with the reference also as a table (resources/reference.csv).
        #[arg(long, conflicts_with = "plant")]
        ssp: Option<PathBuf>,
    },
    /// The scenario's controller (modified ADRC, LADRC or PID) as standalone C99 for firmware: PREFIX.h and PREFIX.c in
    /// --out (no heap, no stdio, no recursion; every coefficient a hexadecimal literal of the value
    /// madrc runs). Compiled without fused multiply-add (ISO C, `-std=c99`), its u is madrc's bit
    /// for bit. docs/EMBEDDED.md.
    Codegen {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Output directory (created if needed).
        #[arg(long)]
        out: PathBuf,
        /// Arithmetic: f64 (double) or f32 (float, for single-precision FPUs).
        #[arg(long, default_value = "f64")]
        precision: String,
        /// Name of the files, the state type and the functions.
        #[arg(long, default_value = "madrc_ctrl")]
        prefix: String,
    },
    /// Fits eq. (1)'s a_i and b to a recorded experiment: DATA.csv with columns t [s], u [V],
    /// y [m] (the headers madrc writes; a trajectory.csv works), evenly sampled. An output-error
    /// fit of the continuous-time model, started from least squares on filtered signals: each
    /// parameter with its 95 % interval, the fit, residual checks, and [plant] and [uncertainty]
    /// sections for a scenario. docs/IDENTIFY.md.
    Identify {
        /// The record: CSV, a header row, a row per sample.
        data: PathBuf,
        /// Plant order n (1 ..= 8).
        #[arg(long)]
        order: usize,
        /// The fit as JSON instead of text.
        #[arg(long)]
        json: bool,
        /// Also write identified.toml, fit.json, fit.csv and fit.svg/png into this directory.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Name of the time column [s].
        #[arg(long, default_value = "t [s]")]
        t_column: String,
        /// Name of the command column [V].
        #[arg(long, default_value = "u [V]")]
        u_column: String,
        /// Name of the position column [m].
        #[arg(long, default_value = "y [m]")]
        y_column: String,
        /// The [uncertainty] box: each 95 % interval widened this many times about its estimate.
        #[arg(long, default_value_t = 3.0)]
        widen: f64,
        /// Fit the valve's dead-zone too (its breakpoints [V], slopes 1): needs a command of
        /// more than two levels (a chirp, not a PRBS).
        #[arg(long)]
        dead_zone: bool,
        /// Also write scenario.toml into --out: this scenario with its [plant] and
        /// [uncertainty] replaced by the identified ones, ready for certify, compare --tune and
        /// montecarlo.
        #[arg(long, requires = "out")]
        into: Option<PathBuf>,
    },
    /// A command sequence to play on the machine (or a plant FMU) for `madrc identify`: a
    /// logarithmic chirp or a PRBS of +-AMPLITUDE V at the scenario's Ts, exciting 0.1 gamma to
    /// 2 w0 of the scenario's design (or --band), written as CSV (t [s], u [V]) to --out.
    Experiment {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// chirp or prbs.
        #[arg(long, default_value = "chirp")]
        kind: String,
        /// Amplitude [V].
        #[arg(long)]
        amplitude: f64,
        /// Length [s]; default ten periods of the band's low edge (10 s to 600 s).
        #[arg(long)]
        duration: Option<f64>,
        /// The band LO,HI [rad/s] instead of the design's.
        #[arg(long, value_delimiter = ',')]
        band: Option<Vec<f64>>,
        /// The CSV file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// A local tuning page: move a gain, see the loop (y and y*, e, u, the poles, the stable
    /// range of b, the metrics), download the scenario that reproduces the view.
    ///
    /// Serves http://127.0.0.1:PORT/ on loopback only (port 0 picks a free port and prints it);
    /// requests through another host name or from another page are refused. A request runs at
    /// most 2e6 samples and 2e7 samples x substeps, and is stopped when its client leaves or at
    /// --time-limit.
    Tune {
        /// Scenario TOML file; without it, the built-in paper scenario.
        scenario: Option<PathBuf>,
        /// Port to listen on (0: a free one).
        #[arg(long, default_value_t = 8765)]
        port: u16,
        /// Wall-clock limit of one request's simulation or analysis [s] (0.01 to 86400).
        #[arg(long, default_value_t = web::WORK_TIME)]
        time_limit: f64,
    },
    /// Work with scenario files.
    Scenario {
        #[command(subcommand)]
        action: ScenarioAction,
    },
}

#[derive(Subcommand)]
enum ScenarioAction {
    /// The eq. (1) reduction of a scenario's `[plant.valve_cylinder]` at its operating point: the
    /// parameters, the assumptions it makes and whether the plant meets them, then the scenario on
    /// the reduced plant as TOML (`[plant.eha]` and `[plant.dead_zone]` in place of the
    /// valve-cylinder) that `madrc simulate` accepts.
    Reduce {
        /// Scenario TOML file with a `[plant.valve_cylinder]` section.
        scenario: PathBuf,
        /// Print the reduction as JSON (parameters and assumptions) instead.
        #[arg(long)]
        json: bool,
    },
    /// Print a built-in scenario as TOML that `madrc simulate` accepts unchanged.
    Show {
        /// `paper` (the built-in paper scenario) or `paper-uncertain` (the same with a_i +-20 % and
        /// b in [50, 200] as an `[uncertainty]` section).
        #[arg(default_value = "paper")]
        name: String,
        /// Print instead the constants of the scenario's eq. (1) right-hand side with b(Y, v) as
        /// JSON (`a` [1/s^3, 1/s^2, 1/s], `pl` [Pa/m, Pa s/m, Pa s^2/m] so that P_L = pl . Y, `ps` [Pa],
        /// `k` [m/(s^3 V sqrt(Pa))]): what other programs read rather than copy.
        #[arg(long)]
        rhs: bool,
    },
}

/// `madrc scenario show --rhs`: the built plant's [`madrc::model::plant::ValveFlowRhs`] as JSON.
fn show_rhs(s: &Scenario) -> Result<(), Failure> {
    let m = s.build().map_err(|e| Failure::Input(e.into()))?;
    let rhs = madrc::model::plant::Plant::valve_flow_rhs(&m.plant).ok_or_else(|| {
        Failure::Input(anyhow::anyhow!(
            "the scenario's plant is not the valve-flow EHA of eq. (1) (order 3, no disturbance)"
        ))
    })?;
    let js = serde_json::to_string_pretty(&rhs).map_err(|e| Failure::Run(e.into()))?;
    print(&(js + "\n")).map_err(|e| Failure::Run(e.into()))
}

mod analyze;
mod certify;
mod compare;
mod design;
mod fmu;
mod identify;
mod montecarlo;
mod web;

/// Failures, by exit code.
pub(crate) enum Failure {
    /// Bad input: exit 2.
    Input(anyhow::Error),
    /// Diverged or failed run: exit 1.
    Run(anyhow::Error),
}

/// Set by the first SIGINT/SIGTERM while a command that can stop cleanly runs (Monte Carlo).
pub(crate) static STOP: AtomicBool = AtomicBool::new(false);
/// The running command polls [`STOP`] and writes what finished.
pub(crate) static GRACEFUL: AtomicBool = AtomicBool::new(false);

/// SIGINT/SIGTERM: a graceful command gets one request to stop; otherwise (or at the second
/// signal) every staged temporary file is removed and the process exits with 130, leaving earlier
/// output as it was.
fn install_signal_handler() {
    let _ = ctrlc::set_handler(|| {
        if GRACEFUL.load(Ordering::SeqCst) && !STOP.swap(true, Ordering::SeqCst) {
            return;
        }
        madrc::io::output::remove_staged_files();
        eprintln!("interrupted: nothing written, earlier output kept");
        std::process::exit(130);
    });
}

/// A file `--out` (design, fmu) that exists must be a regular file: a device, a folder, a link
/// or a pipe is never replaced (exit 2).
pub(crate) fn check_out_file(out: &Path) -> Result<(), Failure> {
    match std::fs::symlink_metadata(out) {
        Ok(m) if !m.file_type().is_file() => {
            let t = m.file_type();
            let kind = if t.is_dir() {
                "a folder"
            } else if t.is_symlink() {
                "a symbolic link"
            } else {
                "a device, pipe or socket"
            };
            Err(Failure::Input(anyhow::anyhow!(
                "--out `{}`: exists and is {kind}; allowed a new file or a regular file to replace",
                out.display()
            )))
        }
        _ => Ok(()),
    }
}

/// An unusable `--out` is bad input (exit 2), found before anything is computed.
fn check_out(out: &Path) -> Result<(), Failure> {
    madrc::io::output::check_dir(out).map_err(|e| {
        let cause = match &e {
            madrc::io::output::OutputError::Io { cause, .. } => cause.to_string(),
            other => other.to_string(),
        };
        Failure::Input(anyhow::anyhow!(
            "--out `{}`: cannot hold the outputs ({cause}): allowed a directory that exists or can be created, writable",
            out.display()
        ))
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    install_signal_handler();
    madrc::solve::fmu_plant::watchdog::at_forced_exit(madrc::io::output::remove_staged_files);
    let out_dir = match &cli.command {
        Command::Simulate { out, .. }
        | Command::Analyze { out, .. }
        | Command::Certify {
            out, check: None, ..
        }
        | Command::Compare { out, .. }
        | Command::Montecarlo { out, .. }
        | Command::Sweep { out, .. }
        | Command::Codegen { out, .. } => Some(out.clone()),
        Command::Identify { out: Some(d), .. } => Some(d.clone()),
        Command::Design { out: Some(f), .. }
        | Command::Experiment { out: f, .. }
        | Command::Fmu { out: Some(f), .. }
        | Command::Fmu { ssp: Some(f), .. } => {
            if f.is_dir() {
                eprintln!(
                    "error: --out `{}`: is a directory: allowed a file path",
                    f.display()
                );
                return ExitCode::from(2);
            }
            Some(
                f.parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .unwrap_or(Path::new("."))
                    .to_path_buf(),
            )
        }
        _ => None,
    };
    if let Some(out) = out_dir {
        if let Err(Failure::Input(e)) = check_out(&out) {
            eprintln!("error: {e:#}");
            return ExitCode::from(2);
        }
    }
    let result = match cli.command {
        Command::Simulate {
            scenario,
            out,
            record_every,
            play,
        } => simulate(scenario.as_deref(), &out, record_every, play.as_deref()),
        Command::Analyze {
            scenario,
            json,
            out,
        } => analyze::run(scenario.as_deref(), json, &out),
        Command::Certify {
            check: Some(cert),
            json,
            ..
        } => certify::check(&cert, json),
        Command::Certify {
            scenario,
            json,
            out,
            check: None,
            max_boxes,
            margin_steps,
            gain_margin,
            ms,
        } => certify::run(
            scenario.as_deref(),
            json,
            &out,
            &certify::Budget {
                max_boxes,
                margin_steps,
                gain_margin,
                ms,
            },
        ),
        Command::Design {
            bounds,
            practical,
            scenario,
            json,
            out,
        } => design::run(
            &bounds,
            practical,
            scenario.as_deref(),
            json,
            out.as_deref(),
        ),
        Command::Compare {
            scenario,
            json,
            out,
            tune,
            tuning,
        } => {
            if tune {
                compare::run_tuned(scenario.as_deref(), json, &out, &tuning)
            } else {
                compare::run(scenario.as_deref(), json, &out)
            }
        }
        Command::Montecarlo {
            scenario,
            runs,
            seed,
            jobs,
            out,
        } => montecarlo::run(scenario.as_deref(), runs, seed, jobs, &out),
        Command::Sweep {
            scenario,
            params,
            metric,
            jobs,
            out,
        } => montecarlo::sweep(scenario.as_deref(), &params, &metric, jobs, &out),
        Command::Fmu {
            scenario,
            ssp: Some(ssp),
            fmi,
            ..
        } => fmu::run_ssp(scenario.as_deref(), &fmi, &ssp),
        Command::Fmu {
            scenario,
            plant,
            fmi,
            out: Some(out),
            ..
        } => fmu::run(scenario.as_deref(), plant, &fmi, &out),
        Command::Fmu { .. } => unreachable!("clap requires --out or --ssp"),
        Command::Codegen {
            scenario,
            out,
            precision,
            prefix,
        } => codegen(scenario.as_deref(), &out, &precision, &prefix),
        Command::Identify {
            data,
            order,
            json,
            out,
            t_column,
            u_column,
            y_column,
            widen,
            into,
            dead_zone,
        } => identify::run(
            &data,
            order,
            json,
            out.as_deref(),
            &madrc::study::identify::Columns {
                t: &t_column,
                u: &u_column,
                y: &y_column,
            },
            widen,
            into.as_deref(),
            dead_zone,
        ),
        Command::Experiment {
            scenario,
            kind,
            amplitude,
            duration,
            band,
            out,
        } => identify::experiment(
            scenario.as_deref(),
            &kind,
            amplitude,
            duration,
            band.as_deref(),
            &out,
        ),
        Command::Tune {
            scenario,
            port,
            time_limit,
        } => web::run(scenario.as_deref(), port, time_limit),
        Command::Scenario {
            action: ScenarioAction::Reduce { scenario, json },
        } => reduce(&scenario, json),
        Command::Scenario {
            action: ScenarioAction::Show { name, rhs },
        } => match name.as_str() {
            "paper" | "paper-uncertain" => {
                let s = if name == "paper" {
                    Scenario::paper()
                } else {
                    Scenario::paper_uncertain()
                };
                if rhs {
                    show_rhs(&s)
                } else {
                    print(&s.to_toml()).map_err(|e| Failure::Run(e.into()))
                }
            }
            other => Err(Failure::Input(anyhow::anyhow!(
                "scenario `{other}`: allowed `paper` or `paper-uncertain`"
            ))),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            // A closed stdout (e.g. `| head`) is not an error.
            if let Some(io) = e.downcast_ref::<io::Error>() {
                if io.kind() == io::ErrorKind::BrokenPipe {
                    return ExitCode::SUCCESS;
                }
            }
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

pub(crate) fn print(s: &str) -> io::Result<()> {
    let mut out = io::stdout().lock();
    out.write_all(s.as_bytes())?;
    out.flush()
}

/// `madrc scenario reduce`.
fn reduce(path: &Path, json: bool) -> Result<(), Failure> {
    let (name, s, m) = load(Some(path))?;
    let (Some(r), Some(reduced)) = (m.reduction(), s.reduced()) else {
        return Err(Failure::Input(anyhow::anyhow!(
            "{name}: plant: no [plant.valve_cylinder] section: allowed a scenario whose plant is a valve-cylinder"
        )));
    };
    let text = if json {
        serde_json::to_string_pretty(&r).map_err(|e| Failure::Run(e.into()))? + "\n"
    } else {
        format!(
            "{name}: reference amplitude {} m\n{}\n# The scenario on the reduced plant:\n{}",
            madrc::base::text::sig(m.reference_amplitude(), 4),
            r.report(),
            reduced.to_toml()
        )
    };
    print(&text).map_err(|e| Failure::Run(e.into()))
}

/// `madrc codegen`: PREFIX.h and PREFIX.c in `out`, written all-or-nothing.
fn codegen(path: Option<&Path>, out: &Path, precision: &str, prefix: &str) -> Result<(), Failure> {
    use madrc::io::codegen::{check_prefix, generate, Real};
    let real = match precision {
        "f64" => Real::F64,
        "f32" => Real::F32,
        other => {
            return Err(Failure::Input(anyhow::anyhow!(
                "--precision `{other}`: allowed f64 or f32"
            )))
        }
    };
    check_prefix(prefix).map_err(|e| Failure::Input(anyhow::anyhow!(e)))?;
    let (name, _, model) = load(path)?;
    let code = generate(&model, real, prefix, &name)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{name}: {e}")))?;
    let mut st = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    st.write(&format!("{prefix}.h"), code.header.as_bytes())
        .map_err(|e| Failure::Run(e.into()))?;
    st.write(&format!("{prefix}.c"), code.source.as_bytes())
        .map_err(|e| Failure::Run(e.into()))?;
    st.commit().map_err(|e| Failure::Run(e.into()))?;
    print(&format!(
        "{name}: the {} as C99 ({}) in {}/{prefix}.h and {prefix}.c\n",
        model.family().label(),
        if real == Real::F64 { "double" } else { "float" },
        out.display()
    ))
    .map_err(|e| Failure::Run(e.into()))
}

pub(crate) fn load(path: Option<&Path>) -> Result<(String, Scenario, Model), Failure> {
    match path {
        None => {
            let s = Scenario::paper();
            let m = s
                .build()
                .context("the built-in scenario")
                .map_err(Failure::Input)?;
            Ok(("built-in paper scenario".into(), s, m))
        }
        Some(p) => {
            let (s, m) = Scenario::load(p).map_err(|e| Failure::Input(e.into()))?;
            Ok((p.display().to_string(), s, m))
        }
    }
}

/// Runs up to this many samples are held in memory, their rows written by a thread of their own
/// beside the simulation (which never waits for it, so `wall_time_s` is the simulation's) and
/// after it; longer runs keep every k-th sample for the figure and the simulation waits when
/// the writer is 8 chunks behind (memory stays bounded).
const BUFFERED_SAMPLES: u64 = 1_000_000;

/// Bytes of a trajectory.csv row, as measured (208 on the paper scenario), rounded up; each plant
/// column adds at most 25.
const CSV_ROW_BYTES: u64 = 220;

/// Free bytes on the file system that holds `path` (or its nearest existing ancestor).
fn free_bytes(path: &Path) -> Option<u64> {
    let mut p = path.to_path_buf();
    while !p.exists() {
        p = match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => q.to_path_buf(),
            _ => PathBuf::from("."),
        };
    }
    let c = std::ffi::CString::new(std::os::unix::ffi::OsStrExt::as_bytes(p.as_os_str())).ok()?;
    // SAFETY: statvfs with a NUL-terminated path and a zeroed struct it fills.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: as above.
    let rc = unsafe { libc::statvfs(c.as_ptr(), &mut st) };
    (rc == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

fn simulate(
    path: Option<&Path>,
    out: &Path,
    record_every: u64,
    play: Option<&Path>,
) -> Result<(), Failure> {
    let (name, _scenario, mut model) = load(path)?;
    // Open loop: the plan's commands at the scenario's Ts, for as long as the plan lasts.
    let played = match play {
        None => None,
        Some(plan) => {
            let pname = plan.display().to_string();
            let bad = |m: String| Failure::Input(anyhow::anyhow!(m));
            let text = std::fs::read_to_string(plan)
                .map_err(|e| bad(format!("--play {pname}: cannot read: {e}")))?;
            let (ts, u) = madrc::study::identify::read_plan(&text, &pname).map_err(bad)?;
            let want = model.settings.ts;
            if (ts - want).abs() > 1e-6 * want {
                return Err(bad(format!(
                    "--play {pname}: steps by {} s: allowed the scenario's simulation.ts = {} s (write the plan with madrc experiment on this scenario)",
                    madrc::base::text::sig(ts, 6),
                    madrc::base::text::sig(want, 6)
                )));
            }
            model.settings.duration = u.len() as f64 * want;
            Some(
                madrc::control::played::Played::new(u, want)
                    .map_err(|e| bad(format!("--play {pname}: {e}")))?,
            )
        }
    };
    let all_steps = model.settings.steps();
    let steps = all_steps.div_ceil(record_every);
    let columns = output::plant_columns(&model);
    let row_bytes = CSV_ROW_BYTES + 25 * columns.len() as u64;
    let estimate = (steps + 1).saturating_mul(row_bytes);
    if let Some(free) = free_bytes(out) {
        if estimate > free / 10 * 9 {
            let gb = |b: u64| madrc::base::text::sig(b as f64 / 1e9, 3);
            let k = (all_steps + 1).saturating_mul(row_bytes) / (free / 2).max(1) + 1;
            return Err(Failure::Input(anyhow::anyhow!(
                "{name}: simulation.duration = {} s at simulation.ts = {} s is {all_steps} samples: trajectory.csv would take about {} GB, and {} has {} GB free; allowed a run that fits, or --record-every {k} or more",
                madrc::base::text::sig(model.settings.duration, 6),
                madrc::base::text::sig(model.settings.ts, 6),
                gb(estimate),
                out.display(),
                gb(free)
            )));
        }
    }
    let stream = steps > BUFFERED_SAMPLES;
    let keep_every = if stream {
        steps.div_ceil(BUFFERED_SAMPLES / 5)
    } else {
        1
    };
    let mut staged = Staged::new(out).map_err(|e| Failure::Run(e.into()))?;
    staged.declare_family(&madrc::io::artifacts::SIMULATE_FAMILY);
    let csv = staged.path("trajectory.csv");
    let writer =
        output::TrajectoryWriter::create_with(&csv, columns).map_err(|e| Failure::Run(e.into()))?;
    // The rows are formatted and written on a thread of their own while the run goes on.
    let mut recorder = output::Recorder::spawn(writer, steps, keep_every, stream)
        .map_err(|e| Failure::Run(e.into()))?;
    let mut k = 0u64;
    // A streamed (long) run shows its progress on a terminal.
    let bar = if stream && io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(all_steps);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} samples  eta {eta}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let start = Instant::now();
    let sink = |s: &madrc::solve::sim::Sample| {
        if k.is_multiple_of(record_every) || k + 1 == all_steps {
            recorder.push(s);
        }
        if stream && k.is_multiple_of(65_536) {
            bar.set_position(k);
        }
        k += 1;
    };
    let outcome = match &played {
        Some(p) => model.simulate(p, &model.settings, sink),
        None => model.run(sink),
    }
    .with_context(|| name.clone());
    let wall = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let output::Recorded {
        mut writer,
        samples,
        written,
    } = recorder.finish().map_err(|e| Failure::Run(e.into()))?;
    let outcome = match outcome {
        Ok(o) => o,
        // A plant FMU that fails during a step: what was simulated until then is kept.
        Err(e) if model.plant_fmu.is_some() => {
            writer.push_all(&samples[written..]);
            let kept = writer
                .finish()
                .and_then(|()| {
                    let js = serde_json::json!({"scenario": name, "error": format!("{e:#}"), "samples": k});
                    staged.write("failure.json", js.to_string().as_bytes())
                })
                .and_then(|()| staged.commit().map(|_| ()));
            return Err(Failure::Run(match kept {
                Ok(()) => e.context(format!(
                    "the {k} samples simulated until then are in {}",
                    out.join("trajectory.csv").display()
                )),
                Err(w) => e.context(format!(
                    "and the samples simulated could not be written: {w}"
                )),
            }));
        }
        Err(e) => return Err(Failure::Run(e)),
    };
    // The rest of the CSV (formatted in parallel chunks) beside the summary and the figures.
    let mut staged = staged;
    let (csv_done, files_done) = rayon::join(
        || {
            writer.push_all(&samples[written..]);
            writer.finish()
        },
        || {
            madrc::io::artifacts::simulate_files(
                &mut staged,
                &name,
                &model,
                &samples,
                &outcome,
                wall,
                play.map(|p| p.display().to_string()).as_deref(),
            )
        },
    );
    csv_done
        .and(files_done)
        .and_then(|()| staged.commit().map(|_| ()))
        .map_err(|e| Failure::Run(e.into()))?;
    let m = &outcome.metrics;
    let rows = [
        ("rms_error [m]", m.rms_error),
        ("max_abs_error [m]", m.max_abs_error),
        ("rms_error_second_half [m]", m.rms_error_second_half),
        ("max_abs_error_second_half [m]", m.max_abs_error_second_half),
        ("iae [m s]", m.iae),
        ("itae [m s^2]", m.itae),
        ("max_abs_u [V]", m.max_abs_u),
        ("total_variation_u [V]", m.total_variation_u),
    ];
    let mut table = format!(
        "{name}: {} samples at Ts = {} s, wall time {} s\n{:<30}{:>12}\n",
        m.steps,
        madrc::base::text::sig(model.settings.ts, 6),
        madrc::base::text::sig(wall, 3),
        "metric",
        "value"
    );
    for (label, v) in rows {
        table += &format!("{label:<30}{:>12}\n", madrc::base::text::sig(v, 6));
    }
    if let (Some(p), Some(pl)) = (play, &played) {
        table += &format!(
            "open loop: the {} commands of {} played on the scenario's plant in place of its controller (the error columns are y against the scenario's reference)\n",
            pl.len(),
            p.display()
        );
    }
    table += &format!("outputs in {}\n", out.display());
    print(&table).map_err(|e| Failure::Run(e.into()))?;
    if let Some(w) = tolerance_warning(&name, &outcome.integrator) {
        eprintln!("{w}");
    }
    Ok(())
}

/// The warning for a run whose estimated global error exceeds its `tolerance`.
fn tolerance_warning(name: &str, st: &madrc::solve::integrate::Stats) -> Option<String> {
    (st.tolerance_met() == Some(false)).then(|| {
        let cap = if st.substeps >= madrc::solve::integrate::MAX_SUBSTEPS {
            ", the most it takes"
        } else {
            ""
        };
        format!(
            "warning: {name}: the accuracy asked, {} m ([simulation] tolerance, or \
             relative_tolerance times the RMS error where that is larger), was not met: the \
             estimated global position error is {} m, with {} substeps an interval at the end{cap}. Where \
             rounding sets the error, more substeps do not lower it. summary.json says \
             tolerance_met = false; a larger tolerance costs less.",
            madrc::base::text::sig(st.tolerance, 3),
            madrc::base::text::sig(st.error_estimate, 3),
            st.substeps,
        )
    })
}
