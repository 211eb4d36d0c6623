//! `isph` — command-line front end.
//!
//! ```text
//! isph run CASE.ron [--set path=value]... [--out DIR]
//! isph check CASE.ron [--set path=value]...
//! ```
//! Exit codes: 0 success, 2 bad input, 3 physics divergence, 1 other errors.

use clap::{Parser, Subcommand};
use isph_driver::{config::Case, run, RunOptions, Status};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "isph",
    version,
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
        /// Output directory (default runs/<case name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Disable the progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a case without running it; print the resolved configuration.
    Check {
        case: PathBuf,
        #[arg(long = "set", value_name = "PATH=VALUE")]
        set: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Check { case, set } => match Case::load(&case, &set) {
            Ok(c) => {
                let text = ron::ser::to_string_pretty(&c, ron::ser::PrettyConfig::default())
                    .unwrap_or_default();
                println!("{text}");
                let size = [
                    c.domain.hi[0] - c.domain.lo[0],
                    c.domain.hi[1] - c.domain.lo[1],
                ];
                let n = (size[0] / c.dx()).round() * (size[1] / c.dx()).round();
                println!("// particles (upper bound, before walls): {n}");
                println!(
                    "// dx = {:e}, h = {:e}, nu = {:e}",
                    c.dx(),
                    c.dx() * c.kernel.h_over_dx,
                    c.nu()
                );
                println!("// time-step limit min(CFL, viscous) = {:e}", c.dt_limit());
                println!("// estimated memory: {:.1} MiB", n * 2.0e3 / 1048576.0);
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
            quiet,
        } => {
            let c = match Case::load(&case, &set) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let out = out.unwrap_or_else(|| PathBuf::from("runs").join(&c.name));
            match run(
                c,
                &RunOptions {
                    out: out.clone(),
                    progress: !quiet,
                },
            ) {
                Ok(s) => {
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
                Err(e @ isph_driver::run::RunError::Setup(_)) => {
                    eprintln!("error: {}: {e}", case.display());
                    ExitCode::from(2)
                }
                Err(e @ isph_driver::run::RunError::Output { .. }) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(1)
                }
            }
        }
    }
}
