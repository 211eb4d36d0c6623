//! The run loop: time stepping to `t_end`, progress, CSV series and
//! `summary.json` (DESIGN §7). Only the driver does I/O.

use crate::analysis::{Analyser, Table};
use crate::config::Case;
use crate::sim::{PhaseTimes, SimError, Simulation};
use serde::Serialize;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Outcome recorded in `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ok,
    Diverged,
    Error,
}

/// Contents of `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub case: String,
    pub status: Status,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub particle_ids: Vec<u64>,
    pub steps: u64,
    pub time: f64,
    pub wall_seconds: f64,
    pub particles: usize,
    pub images: usize,
    pub reynolds: f64,
    pub resolution: usize,
    pub metrics: crate::analysis::Metrics,
    pub ppe: PpeSummary,
    pub phase_seconds: PhaseTimes,
    pub threads: usize,
    pub version: &'static str,
}

/// PPE statistics over the run.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PpeSummary {
    pub iterations_mean: f64,
    pub iterations_max: usize,
    pub residual_max: f64,
}

/// Options of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub out: PathBuf,
    /// Show a progress bar (only on a terminal).
    pub progress: bool,
}

fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

fn write_table(dir: &Path, t: &Table) -> std::io::Result<()> {
    let mut s = t.header.join(",");
    s.push('\n');
    for r in &t.rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v:.10e}")).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    write_atomic(&dir.join(&t.file), s.as_bytes())
}

/// Why a run could not produce its outputs (physics failures are not errors:
/// they end in a `diverged` summary).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The scene cannot be built (bad input discovered while building it).
    #[error("{0}")]
    Setup(SimError),
    /// An output file or directory cannot be written.
    #[error("cannot write {path}: {source}")]
    Output {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Serialisation of an output failed.
    #[error("cannot serialise {what}: {msg}")]
    Serialise { what: &'static str, msg: String },
}

fn out_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Output {
        path: path.to_path_buf(),
        source,
    }
}

/// Run a validated case to completion (or failure), writing outputs to `opts.out`.
///
/// The scene is built before the output directory is created, so bad input
/// never leaves a directory behind.
pub fn run(case: Case, opts: &RunOptions) -> Result<Summary, RunError> {
    let wall = Instant::now();
    let mut sim = Simulation::new(case.clone()).map_err(RunError::Setup)?;
    std::fs::create_dir_all(&opts.out).map_err(out_err(&opts.out))?;
    let mut an = Analyser::new(&case);
    an.observe(&sim);
    let mut stops = an.stop_times();
    stops.push(case.t_end);
    stops.sort_by(f64::total_cmp);

    let mut series = String::from(
        "step,t,dt,kinetic_energy,max_speed,flow_rate,force_x,ppe_iterations,ppe_residual\n",
    );
    let bar = if opts.progress && std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {percent:>3}% ETA {eta:>5} {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };

    let (mut it_sum, mut it_max, mut res_max) = (0usize, 0usize, 0.0f64);
    let mut failure: Option<SimError> = None;
    let max_steps = case.time.max_steps.unwrap_or(u64::MAX);
    while sim.t < case.t_end * (1.0 - 1e-12) && sim.step < max_steps {
        let next_stop = stops
            .iter()
            .cloned()
            .find(|s| *s > sim.t * (1.0 + 1e-12) + 1e-300)
            .unwrap_or(case.t_end);
        let mut dt = sim.next_dt();
        let remaining = next_stop - sim.t;
        if dt >= remaining * (1.0 - 1e-9) {
            dt = remaining;
        } else if dt > 0.5 * remaining {
            dt = 0.5 * remaining; // avoid a sliver step before the stop
        }
        match sim.step(dt) {
            Ok(s) => {
                it_sum += s.ppe_iterations;
                it_max = it_max.max(s.ppe_iterations);
                res_max = res_max.max(s.ppe_residual);
                if (sim.t - next_stop).abs() <= 1e-12 * next_stop.max(1.0) {
                    sim.t = next_stop; // land exactly on sample times
                }
                an.observe(&sim);
                if sim.step % case.output.series_every == 0 || sim.t >= case.t_end * (1.0 - 1e-12) {
                    series.push_str(&format!(
                        "{},{:.10e},{:.6e},{:.10e},{:.6e},{:.10e},{:.10e},{},{:.3e}\n",
                        sim.step,
                        sim.t,
                        s.dt,
                        s.kinetic_energy,
                        s.max_speed,
                        s.flow_rate,
                        s.force.x,
                        s.ppe_iterations,
                        s.ppe_residual
                    ));
                }
                if let Some(b) = &bar {
                    b.set_position((1000.0 * sim.t / case.t_end) as u64);
                    b.set_message(format!(
                        "step {} t {:.4e} dt {:.2e} ppe {} it",
                        sim.step, sim.t, s.dt, s.ppe_iterations
                    ));
                }
            }
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let (status, reason, ids) = match &failure {
        None => {
            an.finish(&sim);
            (Status::Ok, None, vec![])
        }
        Some(e) => (
            if e.is_divergence() {
                Status::Diverged
            } else {
                Status::Error
            },
            Some(e.to_string()),
            e.particle_ids(),
        ),
    };
    for t in &an.tables {
        write_table(&opts.out, t).map_err(out_err(&opts.out.join(&t.file)))?;
    }
    let path = opts.out.join("series.csv");
    write_atomic(&path, series.as_bytes()).map_err(out_err(&path))?;
    let steps = sim.step.max(1) as f64;
    let summary = Summary {
        case: case.name.clone(),
        status,
        reason,
        particle_ids: ids,
        steps: sim.step,
        time: sim.t,
        wall_seconds: wall.elapsed().as_secs_f64(),
        particles: sim.particles.len(),
        images: sim.last.n_images,
        reynolds: case.reynolds,
        resolution: case.resolution,
        metrics: an.metrics.clone(),
        ppe: PpeSummary {
            iterations_mean: it_sum as f64 / steps,
            iterations_max: it_max,
            residual_max: res_max,
        },
        phase_seconds: sim.times,
        threads: rayon::current_num_threads(),
        version: env!("CARGO_PKG_VERSION"),
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| RunError::Serialise {
        what: "summary.json",
        msg: e.to_string(),
    })?;
    let path = opts.out.join("summary.json");
    write_atomic(&path, json.as_bytes()).map_err(out_err(&path))?;
    let resolved =
        ron::ser::to_string_pretty(&case, ron::ser::PrettyConfig::default()).map_err(|e| {
            RunError::Serialise {
                what: "case.resolved.ron",
                msg: e.to_string(),
            }
        })?;
    let path = opts.out.join("case.resolved.ron");
    write_atomic(&path, resolved.as_bytes()).map_err(out_err(&path))?;
    Ok(summary)
}
