//! `isph` — command-line front end.
//!
//! ```text
//! isph run CASE.ron [--set path=value]... [--out DIR] [--overwrite] [--stop-after N] [--quiet]
//! isph resume DIR [--set path=value]... [--stop-after N] [--quiet]
//! isph status DIR
//! isph check CASE.ron [--set path=value]...
//! ```
//! Exit codes: 0 success, 2 bad input (also an output directory that
//! already holds a run), 3 physics divergence, 1 other errors (also an
//! output that fails during the run, e.g. a full disk).

use clap::{Parser, Subcommand};
use isph_driver::{config::Case, run, run::RunError, RunOptions, Status};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The terminal's view of a run: a progress bar (only on a terminal,
/// unless `--quiet`) and the run's notices on stderr.
struct Terminal {
    bar: Option<indicatif::ProgressBar>,
}

impl Terminal {
    fn new(quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let b = indicatif::ProgressBar::new(1000);
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{bar:30} {percent:>3}% ETA {eta:>5} {msg}",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Terminal { bar }
    }
}

impl run::RunObserver for Terminal {
    fn step(&mut self, r: &run::StepReport) {
        if let Some(b) = &self.bar {
            b.set_position((1000.0 * r.t / r.t_end) as u64);
            b.set_message(format!(
                "step {} t {:.4e} dt {:.2e} ppe {} it",
                r.step, r.t, r.dt, r.ppe_iterations
            ));
        }
    }
    fn notice(&mut self, message: &str) {
        match &self.bar {
            Some(b) => b.println(message),
            None => eprintln!("{message}"),
        }
    }
    fn finish(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

#[derive(Parser)]
#[command(
    name = "isph",
    version = concat!(
        env!("CARGO_PKG_VERSION"),
        " ",
        env!("ISPH_BUILD_COMMIT"),
        " (",
        env!("ISPH_BUILD_TREE"),
        ", ",
        env!("ISPH_BUILD_PROFILE"),
        ")"
    ),
    about = "2-D incompressible SPH (projection ISPH) solver"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a case file.
    Run {
        case: PathBuf,
        /// Override a config field: --set reynolds=400 --set kernel.h_over_dx=1.3
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
        /// Output directory (default `runs/<case name>`).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace the run already in the output directory: its files are
        /// removed once the new case has been checked and built.
        #[arg(long)]
        overwrite: bool,
        /// Disable the progress bar.
        #[arg(long)]
        quiet: bool,
        /// Stop after this many steps, leaving a checkpoint (resume with `isph resume`).
        #[arg(long, value_name = "STEPS")]
        stop_after: Option<u64>,
    },
    /// Continue a run from the newest readable checkpoint in its output directory.
    Resume {
        dir: PathBuf,
        /// Disable the progress bar.
        #[arg(long)]
        quiet: bool,
        /// Stop after this many steps (counted from the start of the run).
        #[arg(long, value_name = "STEPS")]
        stop_after: Option<u64>,
        /// Continue under a changed configuration, e.g. --set t_end=300
        /// (written to case.resolved.ron; no longer the uninterrupted run)
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
    /// Where a run stands: its newest checkpoint (step, time, cost so far,
    /// estimated steps and wall time left) and whether it has ended.
    Status { dir: PathBuf },
    /// Validate a case without running it; print the resolved configuration.
    Check {
        case: PathBuf,
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // SIGINT / SIGTERM / SIGHUP: finish the step, checkpoint, exit 130; a
    // second signal exits at once (the newest checkpoint stays readable:
    // checkpoints are written atomically)
    let _ = ctrlc::set_handler(|| {
        if isph_driver::run::request_stop() {
            std::process::exit(130);
        }
        eprintln!("signal received: stopping after this step with a checkpoint");
    });
    match cli.cmd {
        Cmd::Status { dir } => status(&dir),
        Cmd::Check { case, set } => match Case::load(&case, &set) {
            Ok(c) => {
                let text = ron::ser::to_string_pretty(&c, ron::ser::PrettyConfig::default())
                    .unwrap_or_default();
                println!("{text}");
                let h = c.dx() * c.kernel.h_over_dx;
                let cfl = c.time.cfl * h / c.velocity;
                let visc = c.time.viscous * h * h / c.nu();
                let mut t_start = 0.0;
                match isph_driver::Simulation::new(c.clone()) {
                    Ok(mut sim) => {
                        // the run it would start from: loaded, checked and
                        // interpolated as `isph run` would
                        if let Some(from) = &c.initial_from {
                            match run::start_from_run(&mut sim, &c, Path::new(from)) {
                                Ok(sf) => {
                                    for n in &sf.notes {
                                        eprintln!("{n}");
                                    }
                                    println!(
                                        "// starts at t = {} from {} (which took {:.0} s to get there)",
                                        sf.time, sf.checkpoint, sf.source_wall_seconds
                                    );
                                    t_start = sf.time;
                                }
                                Err(e) => {
                                    eprintln!("error: {}: {e}", case.display());
                                    return ExitCode::from(2);
                                }
                            }
                        }
                        let n = sim.particles().len() as f64;
                        // SoA particle columns ≈ 80 B, neighbour list ≈ 28 B × ~30 pairs,
                        // PPE matrix and AMG ≈ 12 B × ~21 nonzeros × 1.5: ≈ 1.3 kB per particle
                        println!("// fluid particles: {}", sim.particles().len());
                        println!(
                            "// estimated peak memory: {:.1} MiB",
                            n * 1300.0 / 1048576.0
                        );
                    }
                    Err(e) => {
                        eprintln!("error: {}: {e}", case.display());
                        return ExitCode::from(2);
                    }
                }
                println!("// dx = {:e}, h = {h:e}, nu = {:e}", c.dx(), c.nu());
                println!(
                    "// time-step limits: CFL {cfl:e}, viscous {visc:e} -> dt = {:e}",
                    cfl.min(visc)
                );
                if let Some(dt) = c.time.fixed_dt {
                    println!(
                        "// fixed dt = {dt:e} ({:.2} of the limit)",
                        dt / cfl.min(visc)
                    );
                }
                println!(
                    "// estimated steps to t_end: {:.0}",
                    (c.t_end - t_start) / c.time.fixed_dt.unwrap_or(cfl.min(visc))
                );
                match c.auto_snapshot_every() {
                    Some(k) => println!("// automatic snapshots: every {k} steps (output.snapshot_frames)"),
                    None => println!("// automatic snapshots: none (output.snapshot_frames, or the case sets its own cadence, or fewer than 1000 steps)"),
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::Run {
            case,
            set,
            out,
            overwrite,
            quiet,
            stop_after,
        } => {
            let c = match Case::load(&case, &set) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&c.name));
            let opts = RunOptions {
                out: out.clone(),
                stop_after_steps: stop_after,
                existing: if overwrite {
                    run::ExistingRun::Overwrite
                } else {
                    run::ExistingRun::Refuse
                },
            };
            let mut term = Terminal::new(quiet);
            report(run::run_observed(c, &opts, &mut term), &case, &out)
        }
        Cmd::Resume {
            dir,
            quiet,
            stop_after,
            set,
        } => {
            let opts = RunOptions {
                out: dir.clone(),
                stop_after_steps: stop_after,
                ..Default::default()
            };
            let mut term = Terminal::new(quiet);
            report(
                run::resume_observed(&dir, &set, &opts, &mut term),
                &dir,
                &dir,
            )
        }
    }
}

/// `isph status DIR`: print where the run stands (exit 2 when DIR holds no
/// readable checkpoint).
fn status(dir: &Path) -> ExitCode {
    let p = match run::progress(dir) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    println!("run: {}", dir.display());
    println!("newest checkpoint: {}", p.checkpoint.display());
    println!(
        "step {}, t = {:.4} of {} (started at {}): {:.1} % of the span",
        p.step,
        p.time,
        p.t_end,
        p.t_start,
        100.0 * p.fraction()
    );
    match p.seconds_per_step() {
        Some(sps) => println!(
            "wall: {:.0} s over the run's processes to this checkpoint, {sps:.3} s per step",
            p.wall_seconds
        ),
        None => println!("wall: not recorded in this checkpoint"),
    }
    if p.source_wall_seconds > 0.0 {
        println!(
            "      plus {:.0} s of the run it started from (initial_from)",
            p.source_wall_seconds
        );
    }
    if p.ppe_iterations_mean > 0.0 {
        println!("PPE: {:.1} iterations per step", p.ppe_iterations_mean);
    }
    match &p.ended {
        Some((status, by)) => println!("ended: {status} (stopped by {by}); summary.json written"),
        None => {
            match (p.steps_left(), p.seconds_left()) {
                (Some(n), Some(s)) => println!(
                    "left: about {n:.0} steps at the last dt = {:.3e}, about {:.1} h at the mean cost per step",
                    p.last_dt,
                    s / 3600.0
                ),
                (Some(n), None) => println!("left: about {n:.0} steps at the last dt = {:.3e}", p.last_dt),
                _ => println!("left: unknown (no time step recorded)"),
            }
            println!(
                "not ended: continue with `isph resume {}` when no process is running it",
                dir.display()
            );
        }
    }
    ExitCode::SUCCESS
}

/// Print the outcome and map it to the exit code (0 ok, 2 bad input, 3 diverged, 1 other).
fn report(
    result: Result<Option<isph_driver::Summary>, RunError>,
    case: &Path,
    out: &Path,
) -> ExitCode {
    match result {
        Ok(None) if isph_driver::run::stop_requested() => {
            eprintln!(
                "interrupted by a signal; checkpoint written; resume with: isph resume {}",
                out.display()
            );
            ExitCode::from(130)
        }
        Ok(None) => {
            eprintln!("stopped early; resume with: isph resume {}", out.display());
            ExitCode::SUCCESS
        }
        Ok(Some(s)) => {
            let metrics: Vec<String> = s
                .metrics
                .iter()
                .map(|(k, v)| format!("{k}={v:.4e}"))
                .collect();
            eprintln!(
                "{}: {:?} after {} steps, t = {:.4e}, {:.1} s wall, {} particles; {}",
                s.case,
                s.status,
                s.steps,
                s.time,
                s.wall_seconds,
                s.particles,
                metrics.join(" ")
            );
            if let Some(r) = &s.reason {
                eprintln!("reason: {r}");
            }
            eprintln!("output: {}", out.display());
            match s.status {
                Status::Ok => ExitCode::SUCCESS,
                Status::Diverged => ExitCode::from(3),
                Status::Error => ExitCode::from(1),
            }
        }
        Err(e @ RunError::Setup(_)) => {
            eprintln!("error: {}: {e}", case.display());
            ExitCode::from(2)
        }
        Err(e @ (RunError::Output { .. } | RunError::Resume { .. })) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(e @ RunError::Occupied { .. }) => {
            eprintln!("error: {e}");
            eprintln!(
                "continue it with `isph resume {}` (add `--set t_end=…` to take a finished run further), \
                 or add --overwrite to replace it (its files are removed once the new case has been checked)",
                out.display()
            );
            ExitCode::from(2)
        }
        Err(e @ RunError::Stopped { .. }) => {
            eprintln!("error: {e}");
            if let RunError::Stopped { kept: Some(_), .. } = e {
                eprintln!(
                    "free some space, then resume with: isph resume {}",
                    out.display()
                );
            }
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}
