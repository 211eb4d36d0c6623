//! The run loop: time stepping to `t_end`, progress, CSV series, VTKHDF
//! snapshots, checkpoints and `summary.json` (the files listed in
//! `docs/cli-and-outputs.md#what-a-run-writes`). Only the driver does I/O.
//!
//! Restart contract: a checkpoint holds the particles, clock, driving-force
//! controller, analysis state, the CSV series so far and the PPE statistics.
//! At every checkpoint the PPE preconditioner cache is dropped (in the
//! original run as in a resumed one), so `N steps + resume + N steps` is
//! bit-identical to `2N` steps straight through.
//!
//! Code layout: `runner.rs` (the [`Runner`]: building or resuming a run,
//! the loop, snapshots, checkpoints, the summary), `steady.rs` (steady-state
//! detection), `status.rs` (a run directory read without running it).

mod runner;
mod status;
mod steady;

pub use runner::{start_from_run, ExistingRun, Runner};
pub use status::{progress, RunProgress};
pub use steady::SteadyDetector;

use crate::analysis::Table;
use crate::config::Case;
use crate::sim::{PhaseTimes, SimError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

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
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failed_step: Option<u64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub particle_ids: Vec<u64>,
    pub steps: u64,
    pub time: f64,
    /// Wall seconds of this process.
    pub wall_seconds: f64,
    /// Wall seconds of the whole run: for a resumed run, the earlier
    /// processes up to the checkpoint it resumed from plus this one (runs
    /// checkpointed before this field existed count from that checkpoint);
    /// otherwise equal to `wall_seconds`.
    pub wall_seconds_total: f64,
    pub particles: usize,
    pub images: usize,
    pub reynolds: f64,
    pub resolution: usize,
    pub metrics: crate::analysis::Metrics,
    pub ppe: PpeSummary,
    pub phase_seconds: PhaseTimes,
    pub threads: usize,
    pub resumed_from_step: Option<u64>,
    /// The run this one started from (`initial_from`), absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub started_from: Option<StartedFrom>,
    /// What ended the run: `t_end`, `steady`, `max_steps`, `stop_after` or `failure`.
    pub stopped_by: &'static str,
    pub version: &'static str,
    /// Where the binary was built from.
    pub build: Build,
    /// FNV-1a digest of the resolved configuration (`case.resolved.ron`)
    /// as 16 hex digits: equal stamps mean the same inputs.
    pub input_stamp: String,
    /// [`Particles::digest`](isph_core::Particles::digest) of the final
    /// state (fluid and buffers) with the time's bit pattern folded in, as
    /// 16 hex digits: equal digests mean bit-identical runs.
    pub state_digest: String,
}

/// The provenance of a binary, fixed at build time (see `build.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Build {
    /// The git commit of the workspace, or `unknown` outside a checkout.
    pub commit: &'static str,
    /// `clean` when the sources that go into the binary (`crates/`,
    /// `Cargo.toml`, `Cargo.lock`) were those of `commit`, `modified`
    /// otherwise, `unknown` outside a checkout.
    pub tree: &'static str,
    /// The cargo profile (`release`, `debug`).
    pub profile: &'static str,
}

impl Build {
    /// This binary's provenance.
    pub const fn this() -> Self {
        Build {
            commit: env!("ISPH_BUILD_COMMIT"),
            tree: env!("ISPH_BUILD_TREE"),
            profile: env!("ISPH_BUILD_PROFILE"),
        }
    }
}

impl std::fmt::Display for Build {
    /// `<commit> (<tree>, <profile>)`, as `isph --version` prints it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {})", self.commit, self.tree, self.profile)
    }
}

/// The input stamp of a resolved configuration text (`Summary::input_stamp`).
pub fn input_stamp(config_text: &str) -> String {
    format!("{:016x}", isph_core::Fnv1a::of(config_text.as_bytes()))
}

/// Where a run with `initial_from` started: the other run's checkpoint, its
/// time, and the wall seconds that run had spent to reach it, its own
/// sources included (so that the cost of a grid-sequenced result can be
/// stated whole; `cargo xtask validate` adds it to the run's wall time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartedFrom {
    pub checkpoint: String,
    pub time: f64,
    pub source_wall_seconds: f64,
    /// What the start did, for the user (interpolation counts, a forcing
    /// not taken over); not written to `summary.json`.
    #[serde(skip)]
    pub notes: Vec<String>,
}

/// PPE statistics over the run.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PpeSummary {
    pub iterations_mean: f64,
    pub iterations_max: usize,
    pub residual_max: f64,
    #[serde(default)]
    pub iterations_total: u64,
    /// Steps whose PPE solve succeeded at the second attempt, with a rebuilt preconditioner.
    #[serde(default)]
    pub preconditioner_rebuilds: u64,
    /// Steps whose PPE solve needed the Jacobi-PCG fallback.
    #[serde(default)]
    pub jacobi_fallbacks: u64,
}

/// Options of a run.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub out: PathBuf,
    /// Stop after this many completed steps, leaving a checkpoint to resume
    /// from and no summary (chunked runs on batch systems, restart tests).
    pub stop_after_steps: Option<u64>,
    /// What to do when `out` already holds a run (default: refuse).
    pub existing: ExistingRun,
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
    /// Snapshot or checkpoint I/O failed.
    #[error(transparent)]
    Io(#[from] isph_io::IoError),
    /// Serialisation of an output failed.
    #[error("cannot serialise {what}: {msg}")]
    Serialise { what: &'static str, msg: String },
    /// The output directory already holds a run (`found`: its
    /// `summary.json` or newest checkpoint), and the run was not asked to
    /// replace it ([`ExistingRun::Overwrite`]).
    #[error("{dir} already holds a run ({found})")]
    Occupied { dir: PathBuf, found: String },
    /// An output failed while the run was going (a full disk, an I/O
    /// error): the run stopped after step `step`.
    #[error("output failed after step {step}: {source}; {}", kept_text(.kept))]
    Stopped {
        step: u64,
        source: Box<RunError>,
        kept: Option<KeptCheckpoint>,
    },
    /// Nothing to resume from.
    #[error("cannot resume from {dir}: {msg}")]
    Resume { dir: PathBuf, msg: String },
    /// A run directory cannot be read ([`progress`], `isph status`).
    #[error("cannot read the run in {dir}: {msg}")]
    Read { dir: PathBuf, msg: String },
}

/// The newest checkpoint that reads cleanly after an output failed.
#[derive(Debug, Clone, PartialEq)]
pub struct KeptCheckpoint {
    pub path: PathBuf,
    pub step: u64,
    pub time: f64,
}

fn kept_text(kept: &Option<KeptCheckpoint>) -> String {
    match kept {
        Some(k) => format!(
            "the newest checkpoint, {} (step {}, t = {}), is intact",
            k.path.display(),
            k.step,
            k.time
        ),
        None => "no checkpoint had been written: nothing to resume".into(),
    }
}

fn out_err(path: &Path) -> impl FnOnce(std::io::Error) -> RunError + '_ {
    move |source| RunError::Output {
        path: path.to_path_buf(),
        source,
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    isph_io::atomic_write_bytes(path, bytes).map_err(RunError::from)
}

fn write_table(dir: &Path, t: &Table) -> Result<(), RunError> {
    let mut s = t.header.join(",");
    s.push('\n');
    for r in &t.rows {
        let line: Vec<String> = r.iter().map(|v| format!("{v:.10e}")).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    write_atomic(&dir.join(&t.file), s.as_bytes())
}

/// Set by [`request_stop`] (the `isph` binary calls it on SIGINT, SIGTERM or
/// SIGHUP): every running loop stops after its current step as if
/// `stop_after` had been reached, writing a checkpoint and `series.csv`.
static STOP_REQUESTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Ask the run loops of this process to stop after the current step with a
/// checkpoint (graceful interruption: a batch system's SIGTERM before its
/// time limit, or Ctrl-C). Returns whether a stop had already been requested.
pub fn request_stop() -> bool {
    STOP_REQUESTED.swap(true, std::sync::atomic::Ordering::SeqCst)
}

/// Whether [`request_stop`] was called.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(std::sync::atomic::Ordering::SeqCst)
}

/// Run a validated case to completion (or failure), writing outputs to `opts.out`.
///
/// The scene is built before the output directory is created, so bad input
/// never leaves a directory behind.
/// Returns `None` when stopped early by `opts.stop_after_steps`.
pub fn run(case: Case, opts: &RunOptions) -> Result<Option<Summary>, RunError> {
    run_observed(case, opts, &mut Quiet)
}

/// [`run`] reporting each step and the run's notices to `observer`.
pub fn run_observed(
    case: Case,
    opts: &RunOptions,
    observer: &mut dyn RunObserver,
) -> Result<Option<Summary>, RunError> {
    Runner::create(case, &opts.out, opts.existing)?.run(observer, opts.stop_after_steps)
}

/// Continue the run in `dir` from its newest readable checkpoint.
pub fn resume(dir: &Path, opts: &RunOptions) -> Result<Option<Summary>, RunError> {
    resume_with(dir, &[], opts)
}

/// [`resume`] with configuration overrides (see [`Runner::resume_with`]).
pub fn resume_with(
    dir: &Path,
    overrides: &[String],
    opts: &RunOptions,
) -> Result<Option<Summary>, RunError> {
    resume_observed(dir, overrides, opts, &mut Quiet)
}

/// [`resume_with`] reporting to `observer`.
pub fn resume_observed(
    dir: &Path,
    overrides: &[String],
    opts: &RunOptions,
    observer: &mut dyn RunObserver,
) -> Result<Option<Summary>, RunError> {
    Runner::resume_with(dir, overrides)?.run(observer, opts.stop_after_steps)
}

/// Where a run stands after a step, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    pub step: u64,
    pub t: f64,
    pub t_end: f64,
    pub dt: f64,
    pub ppe_iterations: usize,
}

/// Watches a run loop: the library reports through it and never prints.
pub trait RunObserver {
    /// After every committed step.
    fn step(&mut self, _report: &StepReport) {}
    /// Something the user should know (e.g. what `initial_from` did).
    fn notice(&mut self, _message: &str) {}
    /// The loop ended (finished, stopped or failed).
    fn finish(&mut self) {}
}

/// The observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Quiet;

impl RunObserver for Quiet {}

#[cfg(test)]
mod tests {
    use super::SteadyDetector;
    use crate::config::SteadyConfig;

    #[test]
    fn json_context_names_the_field_a_parse_error_points_at() {
        let s = r#"{"a":1,"obs":{"lift":[1.0,null],"t":"x\\\"{"},"b":null}"#;
        let col = |pat: &str| s.find(pat).unwrap() + 1;
        // the first null sits in obs.lift; a quoted brace does not nest
        assert_eq!(super::runner::json_context(s, col("null")), "at obs.lift");
        assert_eq!(
            super::runner::json_context(s, s.rfind("null").unwrap() + 1),
            "at b"
        );
        assert_eq!(super::runner::json_context(s, 1), "at the top level");
        // a column past the end (serde reports the end of input) is clamped
        assert_eq!(
            super::runner::json_context(s, s.len() + 5),
            "at the top level"
        );
        let e = serde_json::from_str::<std::collections::BTreeMap<String, f64>>(
            r#"{"x":1.0,"y":null}"#,
        )
        .unwrap_err();
        assert_eq!(
            super::runner::json_context(r#"{"x":1.0,"y":null}"#, e.column()),
            "at y"
        );
    }

    #[test]
    fn steady_detector_waits_for_a_full_quiet_window() {
        let cfg = SteadyConfig {
            window: 1.0,
            tol: 1e-3,
            min_time: 0.0,
        };
        let mut d = SteadyDetector::default();
        // E = 1 − e^{−t}: relative change over the last unit of time is
        // (e^{−(t−1)} − e^{−t}) / (1 − e^{−t}) ≈ 1.718 e^{−t}, below 1e-3 for t > 7.45
        let mut hit = None;
        for k in 0..2000 {
            let t = k as f64 * 0.005;
            if d.observe(&cfg, t, 1.0 - (-t).exp()) {
                hit = Some(t);
                break;
            }
        }
        let t = hit.expect("steady state not detected");
        // samples every window/200 = 0.005, so detection lands within a step of 7.45
        assert!((t - 7.45).abs() < 0.02, "{t}");
        assert!(d.rel_change.unwrap() <= 1e-3);
        // an oscillation of 1 % never passes a 0.1 % tolerance
        let mut d = SteadyDetector::default();
        assert!(!(0..4000).any(|k| {
            let t = k as f64 * 0.005;
            d.observe(&cfg, t, 1.0 + 0.01 * (6.0 * t).sin())
        }));
        assert!(d.rel_change.unwrap() > 0.015);
    }
}
