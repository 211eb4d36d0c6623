//! The run loop: time stepping to `t_end`, progress, CSV series, VTKHDF
//! snapshots, checkpoints and `summary.json` (the files listed in
//! `docs/cli-and-outputs.md#what-a-run-writes`). Only the driver does I/O.
//!
//! Restart contract: a checkpoint holds the particles, clock, driving-force
//! controller, analysis state, the CSV series so far and the PPE statistics.
//! At every checkpoint the PPE preconditioner cache is dropped (in the
//! original run as in a resumed one), so `N steps + resume + N steps` is
//! bit-identical to `2N` steps straight through.

use crate::analysis::{Analyser, Table};
use crate::config::{Case, SNAPSHOT_FIELDS};
use crate::sim::{PhaseTimes, PpeRecovery, SimError, Simulation};
use isph_io::{Checkpoint, FieldSelection, SeriesIndex, SnapshotMeta};
use isph_open::DrivingForce;
use serde::{Deserialize, Serialize};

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
    /// [`Particles::digest`](isph_core::Particles::digest) of the final
    /// state (fluid and buffers) with the time's bit pattern folded in, as
    /// 16 hex digits: equal digests mean bit-identical runs.
    pub state_digest: String,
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
    /// Nothing to resume from.
    #[error("cannot resume from {dir}: {msg}")]
    Resume { dir: PathBuf, msg: String },
    /// A run directory cannot be read ([`progress`], `isph status`).
    #[error("cannot read the run in {dir}: {msg}")]
    Read { dir: PathBuf, msg: String },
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

/// State of the run loop beyond the simulation itself (checkpointed as JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct LoopState {
    driving: Option<DrivingForce>,
    analyser: Analyser,
    series: String,
    ppe: PpeSummary,
    times: PhaseTimes,
    snapshots: SeriesIndex,
    next_snapshot_time: f64,
    #[serde(default)]
    steady: SteadyDetector,
    /// Open-boundary transfer totals (cases with `open`).
    #[serde(default)]
    open_totals: isph_open::TransferTotals,
    /// Wall seconds of the run's processes up to the checkpoint this state
    /// was saved with.
    #[serde(default)]
    wall_before: f64,
    /// `initial_from`: the run this one started from.
    #[serde(default)]
    started_from: Option<StartedFrom>,
}

/// Kinetic-energy history for steady-state detection (`time.steady`):
/// samples every `window / 200`, kept over the last window.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SteadyDetector {
    samples: std::collections::VecDeque<(f64, f64)>,
    /// `(max E − min E) / E` over the last full window, once one is available.
    pub rel_change: Option<f64>,
    /// Time at which the criterion was met.
    pub reached: Option<f64>,
}

impl SteadyDetector {
    /// Record `(t, e)`; returns whether the flow is now steady.
    pub fn observe(&mut self, cfg: &crate::config::SteadyConfig, t: f64, e: f64) -> bool {
        if self
            .samples
            .back()
            .is_none_or(|&(t0, _)| t - t0 >= cfg.window / 200.0)
        {
            self.samples.push_back((t, e));
        }
        // keep the newest sample at or before t − window as the window's start
        while self.samples.len() >= 2 && self.samples[1].0 <= t - cfg.window {
            self.samples.pop_front();
        }
        let Some(&(t_first, _)) = self.samples.front() else {
            return false;
        };
        if t_first > t - cfg.window * (1.0 - 1e-9) {
            return false;
        }
        let (lo, hi) = self
            .samples
            .iter()
            .map(|s| s.1)
            .chain([e])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let rel = (hi - lo) / e.abs().max(f64::MIN_POSITIVE);
        self.rel_change = Some(rel);
        if t >= cfg.min_time.max(cfg.window) && rel <= cfg.tol {
            self.reached = Some(t);
            return true;
        }
        false
    }
}

const SERIES_HEADER: &str =
    "step,t,dt,kinetic_energy,max_speed,flow_rate,force_x,ppe_iterations,ppe_residual\n";

/// A run in progress: simulation, analysis and outputs.
pub struct Runner {
    pub sim: Simulation,
    case: Case,
    config_text: String,
    out: PathBuf,
    st: LoopState,
    fields: FieldSelection,
    resumed_from: Option<u64>,
    /// When this process took the run over, and the run's wall seconds before it.
    started: Instant,
    wall_loaded: f64,
}

/// `case.initial_from`: load the other run's checkpoint (the newest readable
/// one of a directory, or the file named), check that it is the same scene,
/// and start `sim` from it ([`Simulation::start_from`]). Returns the
/// checkpoint's absolute path, time and the other run's wall seconds to it. Everything wrong with the other run is a
/// setup error naming `initial_from` (exit code 2, no output directory).
pub fn start_from_run(
    sim: &mut Simulation,
    case: &Case,
    from: &Path,
) -> Result<StartedFrom, RunError> {
    let bad = |msg: String| {
        RunError::Setup(crate::sim::SimError::Setup(format!(
            "initial_from = {}: {msg}",
            from.display()
        )))
    };
    let (path, ck) = if from.is_dir() {
        isph_io::latest_checkpoint_loaded(from)
            .ok_or_else(|| bad("no readable checkpoint_*.h5 in the directory".into()))?
    } else if from.is_file() {
        let ck = isph_io::read_checkpoint(from).map_err(|e| bad(e.to_string()))?;
        (from.to_path_buf(), ck)
    } else {
        return Err(bad("no such directory or file".into()));
    };
    let path = path.canonicalize().unwrap_or(path);
    let other = Case::from_ron(&ck.config, &path.display().to_string())
        .map_err(|e| bad(format!("its configuration: {e}")))?;
    let mismatch = |what: &str| bad(format!("the run it starts from has another {what}"));
    if other.domain != case.domain {
        return Err(mismatch("domain"));
    }
    if other.walls != case.walls {
        return Err(mismatch("set of walls"));
    }
    if other.bodies != case.bodies {
        return Err(mismatch("set of bodies"));
    }
    if other.open.is_some() != case.open.is_some() {
        return Err(mismatch("choice of open ends"));
    }
    if ck.time >= case.t_end {
        return Err(bad(format!(
            "it is at t = {:.6}, not before this case's t_end = {}",
            ck.time, case.t_end
        )));
    }
    let st: LoopState = serde_json::from_str(&ck.controller_state)
        .map_err(|e| bad(format!("its controller state: {e}")))?;
    // the driving-force state (a relaxed controller's current force, or a
    // traction set by ν) belongs to the other run's physics: taken over only
    // when the forcing and the scales that set it are the same
    let same_forcing = other.driving == case.driving
        && other.reynolds == case.reynolds
        && other.velocity == case.velocity
        && other.length == case.length
        && other.density == case.density;
    let driving = if same_forcing {
        st.driving
    } else {
        sim.driving().copied()
    };
    let report = sim
        .start_from(&ck.particles, other.kernel.kind, ck.time, driving)
        .map_err(RunError::Setup)?;
    let mut notes = Vec::new();
    if !same_forcing {
        notes.push(
            "initial_from: another forcing or Reynolds number than the run it starts from: \
             the driving force starts from this case's own setting"
                .to_string(),
        );
    }
    notes.push(format!(
        "starting at t = {:.6} from {} instead of the initial field ({} particles interpolated onto {}; {} by a linear fit, {} by Shepard averages)",
        ck.time,
        path.display(),
        report.source_particles,
        report.targets,
        report.linear_fallbacks,
        report.shepard_fallbacks
    ));
    Ok(StartedFrom {
        checkpoint: path.display().to_string(),
        time: ck.time,
        // a source that started from yet another run carries that cost too
        source_wall_seconds: st.wall_before
            + st.started_from
                .as_ref()
                .map_or(0.0, |s| s.source_wall_seconds),
        notes,
    })
}

impl Runner {
    /// Build the scene, then create the output directory (bad input leaves none).
    pub fn new(mut case: Case, out: &Path) -> Result<Self, RunError> {
        let mut sim = Simulation::new(case.clone()).map_err(RunError::Setup)?;
        let mut started_from = None;
        if let Some(from) = case.initial_from.clone() {
            let sf = start_from_run(&mut sim, &case, Path::new(&from))?;
            case.initial_from = Some(sf.checkpoint.clone());
            sim.record_initial_from(case.initial_from.clone());
            started_from = Some(sf);
        }
        std::fs::create_dir_all(out).map_err(out_err(out))?;
        let config_text = ron::ser::to_string_pretty(&case, ron::ser::PrettyConfig::default())
            .map_err(|e| RunError::Serialise {
                what: "case.resolved.ron",
                msg: e.to_string(),
            })?;
        write_atomic(&out.join("case.resolved.ron"), config_text.as_bytes())?;
        let mut analyser = Analyser::new(&case);
        analyser.observe(&sim);
        let fields = field_selection(&case.output.snapshot_fields);
        let mut r = Runner {
            st: LoopState {
                driving: sim.driving().copied(),
                analyser,
                series: SERIES_HEADER.to_string(),
                ppe: PpeSummary::default(),
                times: PhaseTimes::default(),
                snapshots: SeriesIndex::new(),
                next_snapshot_time: 0.0,
                steady: SteadyDetector::default(),
                open_totals: Default::default(),
                wall_before: 0.0,
                started_from,
            },
            sim,
            case,
            config_text,
            out: out.to_path_buf(),
            fields,
            resumed_from: None,
            started: Instant::now(),
            wall_loaded: 0.0,
        };
        if r.case.output.snapshot_interval.is_some() || r.case.output.snapshot_every_steps.is_some()
        {
            r.snapshot()?;
        }
        Ok(r)
    }

    /// Continue a run from the newest checkpoint in `dir` that opens cleanly.
    pub fn resume(dir: &Path) -> Result<Self, RunError> {
        Self::resume_with(dir, &[])
    }

    /// [`Runner::resume`] with `path=value` overrides applied to the
    /// checkpoint's configuration (a later `t_end`, another outlet
    /// condition, …). The changed configuration is written to
    /// `case.resolved.ron` and carried by the later checkpoints; the run is
    /// then a continuation of the original state under the new case, not
    /// the uninterrupted run of the old one.
    pub fn resume_with(dir: &Path, overrides: &[String]) -> Result<Self, RunError> {
        let rerr = |msg: String| RunError::Resume {
            dir: dir.to_path_buf(),
            msg,
        };
        let (path, ck, mut case, mut st) = newest_run_state(dir, rerr)?;
        for o in overrides {
            case = case.with_override(o).map_err(|e| rerr(e.to_string()))?;
        }
        case.validate(&path.display().to_string())
            .map_err(|e| rerr(e.to_string()))?;
        let config_text = if overrides.is_empty() {
            ck.config
        } else {
            let text = ron::ser::to_string_pretty(&case, ron::ser::PrettyConfig::default())
                .map_err(|e| rerr(format!("configuration: {e}")))?;
            write_atomic(&dir.join("case.resolved.ron"), text.as_bytes())?;
            text
        };
        if !overrides.is_empty() && !st.analyser.reconfigure(&case.analysis) {
            return Err(rerr(
                "the overrides change the kind of analysis, which a resumed run cannot".into(),
            ));
        }
        let mut sim = Simulation::new(case.clone()).map_err(RunError::Setup)?;
        sim.restore(ck.particles, ck.time, ck.step, st.driving);
        sim.restore_counters(st.open_totals, st.times);
        let fields = field_selection(&case.output.snapshot_fields);
        Ok(Runner {
            sim,
            config_text,
            out: dir.to_path_buf(),
            wall_loaded: st.wall_before,
            st,
            fields,
            resumed_from: Some(ck.step),
            case,
            started: Instant::now(),
        })
    }

    fn snapshot_named(&mut self, name: &str, index: bool) -> Result<(), RunError> {
        let meta = SnapshotMeta {
            time: self.sim.time(),
            step: self.sim.steps(),
            case_name: &self.case.name,
            code_version: env!("CARGO_PKG_VERSION"),
            config: &self.config_text,
        };
        isph_io::write_snapshot(
            &self.out.join(name),
            &self.sim.all_particles(),
            &meta,
            &self.fields,
            self.case.output.compression,
        )?;
        if index {
            self.st.snapshots.push(name, self.sim.time());
            self.st
                .snapshots
                .write(&self.out.join(format!("{}.vtkhdf.series", self.case.name)))?;
        }
        Ok(())
    }

    fn snapshot(&mut self) -> Result<(), RunError> {
        let name = isph_io::snapshot_file_name(self.sim.steps());
        self.snapshot_named(&name, true)?;
        if let Some(dt) = self.case.output.snapshot_interval {
            while self.st.next_snapshot_time <= self.sim.time() * (1.0 + 1e-12) {
                self.st.next_snapshot_time += dt;
            }
        }
        Ok(())
    }

    /// Write a checkpoint of the current state and drop the PPE cache.
    pub fn checkpoint(&mut self) -> Result<PathBuf, RunError> {
        self.st.driving = self.sim.driving().copied();
        self.st.times = *self.sim.times();
        self.st.open_totals = self.sim.open_totals();
        self.st.wall_before = self.wall_loaded + self.started.elapsed().as_secs_f64();
        let state = serde_json::to_string(&self.st).map_err(|e| RunError::Serialise {
            what: "controller state",
            msg: e.to_string(),
        })?;
        // JSON writes a non-finite number as null, which does not read back:
        // refuse a checkpoint that could not be resumed, at the time of writing
        if let Err(e) = serde_json::from_str::<LoopState>(&state) {
            // kept for diagnosis beside the run's other output
            let kept = self.out.join("controller_state.rejected.json");
            let where_kept = match std::fs::write(&kept, &state) {
                Ok(()) => format!("written to {}", kept.display()),
                Err(w) => format!("could not be written to {}: {w}", kept.display()),
            };
            return Err(RunError::Serialise {
                what: "controller state",
                msg: format!(
                    "it would not resume ({e}; {}); a non-finite value in the state? ({where_kept})",
                    json_context(&state, e.column()),
                ),
            });
        }
        let ck = Checkpoint {
            particles: self.sim.all_particles().into_owned(),
            time: self.sim.time(),
            step: self.sim.steps(),
            last_dt: self.sim.last().dt,
            controller_state: state,
            extra: Default::default(),
            config: self.config_text.clone(),
            code_version: env!("CARGO_PKG_VERSION").to_string(),
        };
        let path = self
            .out
            .join(isph_io::checkpoint_file_name(self.sim.steps()));
        isph_io::write_checkpoint(&path, &ck)?;
        // the series so far beside it: readable while a long run goes on,
        // and kept if the process is later killed without a chance to stop
        write_atomic(&self.out.join("series.csv"), self.st.series.as_bytes())?;
        self.sim.reset_solver_cache();
        // keep the two newest checkpoints (the list is newest first)
        if let Ok(list) = isph_io::list_checkpoints(&self.out) {
            for (_, p) in list.into_iter().skip(2) {
                let _ = std::fs::remove_file(p);
            }
        }
        Ok(path)
    }

    /// Run to `t_end` (or failure), then write the summary.
    /// Returns `Ok(None)` when stopped by `stop_after` or by [`request_stop`]
    /// (a checkpoint was written).
    pub fn run(
        mut self,
        observer: &mut dyn RunObserver,
        stop_after: Option<u64>,
    ) -> Result<Option<Summary>, RunError> {
        if let Some(sf) = &self.st.started_from {
            if self.sim.steps() == 0 {
                sf.notes.iter().for_each(|n| observer.notice(n));
            }
        }
        let wall = Instant::now();
        let case = self.case.clone();
        let mut stops = self.st.analyser.stop_times();
        stops.push(case.t_end);
        if let Some(dt) = case.output.snapshot_interval {
            let mut t = dt;
            while t < case.t_end {
                stops.push(t);
                t += dt;
            }
        }
        stops.sort_by(f64::total_cmp);
        let mut failure: Option<SimError> = None;
        let max_steps = case.time.max_steps.unwrap_or(u64::MAX);
        if let Some(cfg) = &case.time.steady {
            if self.st.steady.samples.is_empty() {
                self.st
                    .steady
                    .observe(cfg, self.sim.time(), self.sim.last().kinetic_energy);
            }
        }
        while self.sim.time() < case.t_end * (1.0 - 1e-12)
            && self.sim.steps() < max_steps
            && self.st.steady.reached.is_none()
        {
            let t = self.sim.time();
            let next_stop = stops
                .iter()
                .cloned()
                .find(|s| *s > t * (1.0 + 1e-12) + 1e-300)
                .unwrap_or(case.t_end);
            let mut dt = self.sim.next_dt();
            let remaining = next_stop - t;
            if dt >= remaining * (1.0 - 1e-9) {
                dt = remaining;
            } else if dt > 0.5 * remaining {
                dt = 0.5 * remaining; // avoid a sliver step before the stop
            }
            let s = match self.sim.step(dt) {
                Ok(s) => s,
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            };
            let st = &mut self.st;
            st.ppe.iterations_total += s.ppe_iterations as u64;
            st.ppe.iterations_max = st.ppe.iterations_max.max(s.ppe_iterations);
            st.ppe.residual_max = st.ppe.residual_max.max(s.ppe_residual);
            match s.ppe_recovery {
                PpeRecovery::None => {}
                PpeRecovery::Rebuilt => st.ppe.preconditioner_rebuilds += 1,
                PpeRecovery::JacobiFallback => st.ppe.jacobi_fallbacks += 1,
            }
            self.sim.land_on(next_stop); // land exactly on sample times
            st.analyser.observe(&self.sim);
            if let Some(cfg) = &case.time.steady {
                st.steady.observe(cfg, self.sim.time(), s.kinetic_energy);
            }
            let step = self.sim.steps();
            if step.is_multiple_of(case.output.series_every)
                || self.sim.time() >= case.t_end * (1.0 - 1e-12)
                || st.steady.reached.is_some()
            {
                st.series.push_str(&format!(
                    "{},{:.10e},{:.6e},{:.10e},{:.6e},{:.10e},{:.10e},{},{:.3e}\n",
                    step,
                    self.sim.time(),
                    s.dt,
                    s.kinetic_energy,
                    s.max_speed,
                    s.flow_rate,
                    s.force.x,
                    s.ppe_iterations,
                    s.ppe_residual
                ));
            }
            let by_time = case.output.snapshot_interval.is_some()
                && self.sim.time() >= self.st.next_snapshot_time * (1.0 - 1e-12);
            let by_step = case
                .output
                .snapshot_every_steps
                .is_some_and(|k| step.is_multiple_of(k));
            if by_time || by_step {
                self.snapshot()?;
            }
            if case
                .output
                .checkpoint_every_steps
                .is_some_and(|k| step.is_multiple_of(k))
            {
                self.checkpoint()?;
            }
            if (stop_after == Some(step) || stop_requested())
                && self.sim.time() < case.t_end * (1.0 - 1e-12)
            {
                if case
                    .output
                    .checkpoint_every_steps
                    .is_none_or(|k| !step.is_multiple_of(k))
                {
                    self.checkpoint()?;
                }
                observer.finish();
                return Ok(None);
            }
            observer.step(&StepReport {
                step,
                t: self.sim.time(),
                t_end: case.t_end,
                dt: s.dt,
                ppe_iterations: s.ppe_iterations,
            });
        }
        observer.finish();
        let stopped_by = if failure.is_some() {
            "failure"
        } else if self.st.steady.reached.is_some() {
            "steady"
        } else if self.sim.time() >= case.t_end * (1.0 - 1e-12) {
            "t_end"
        } else {
            "max_steps"
        };
        let (status, reason, ids, failed_step) = match &failure {
            None => {
                self.st.analyser.finish(&self.sim);
                if let Some(t) = self.st.steady.reached {
                    self.st.analyser.metrics.insert("steady_time".into(), t);
                }
                if let Some(r) = self.st.steady.rel_change {
                    self.st.analyser.metrics.insert("ke_rel_change".into(), r);
                }
                (Status::Ok, None, vec![], None)
            }
            Some(e) => {
                // diagnostic snapshot of the last good state
                self.snapshot_named("diverged.vtkhdf", false)?;
                // the analysis of the run up to its last good step (forces,
                // profiles): status and reason say that it did not finish,
                // and validation checks pass only on status ok
                self.st.analyser.finish(&self.sim);
                (
                    if e.is_divergence() {
                        Status::Diverged
                    } else {
                        Status::Error
                    },
                    Some(e.to_string()),
                    e.particle_ids(),
                    Some(self.sim.steps() + 1),
                )
            }
        };
        // final checkpoint (unless the loop just wrote one for this step)
        if failure.is_none()
            && case
                .output
                .checkpoint_every_steps
                .is_none_or(|k| !self.sim.steps().is_multiple_of(k))
        {
            self.checkpoint()?;
        }
        for t in &self.st.analyser.tables {
            write_table(&self.out, t)?;
        }
        write_atomic(&self.out.join("series.csv"), self.st.series.as_bytes())?;
        let steps = self.sim.steps().max(1) as f64;
        let mut ppe = self.st.ppe;
        ppe.iterations_mean = ppe.iterations_total as f64 / steps;
        let summary = Summary {
            case: case.name.clone(),
            status,
            reason,
            failed_step,
            particle_ids: ids,
            steps: self.sim.steps(),
            time: self.sim.time(),
            wall_seconds: wall.elapsed().as_secs_f64(),
            wall_seconds_total: self.wall_loaded + wall.elapsed().as_secs_f64(),
            particles: self.sim.particles().len(),
            images: self.sim.last().n_images,
            reynolds: case.reynolds,
            resolution: case.resolution,
            metrics: self.st.analyser.metrics.clone(),
            ppe,
            phase_seconds: *self.sim.times(),
            threads: rayon::current_num_threads(),
            resumed_from_step: self.resumed_from,
            started_from: self.st.started_from.clone(),
            stopped_by,
            version: env!("CARGO_PKG_VERSION"),
            state_digest: format!(
                "{:016x}",
                self.sim.all_particles().digest() ^ self.sim.time().to_bits().rotate_left(17)
            ),
        };
        let json = serde_json::to_string_pretty(&summary).map_err(|e| RunError::Serialise {
            what: "summary.json",
            msg: e.to_string(),
        })?;
        write_atomic(&self.out.join("summary.json"), json.as_bytes())?;
        Ok(Some(summary))
    }
}

fn field_selection(names: &[String]) -> FieldSelection {
    if names.is_empty() {
        return FieldSelection::default();
    }
    let has = |n: &str| names.iter().any(|f| f == n);
    debug_assert!(names.iter().all(|n| SNAPSHOT_FIELDS.contains(&n.as_str())));
    FieldSelection {
        velocity: has("velocity"),
        pressure: has("pressure"),
        mass: has("mass"),
        h: has("h"),
        density: has("density"),
        kind: has("kind"),
        id: has("id"),
    }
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
    Runner::new(case, &opts.out)?.run(observer, opts.stop_after_steps)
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

/// The newest checkpoint of the run in `dir` that reads cleanly, with its
/// configuration and run-loop state parsed (shared by resume and
/// [`progress`]; `err` makes each caller's error).
fn newest_run_state(
    dir: &Path,
    err: impl Fn(String) -> RunError,
) -> Result<(PathBuf, Checkpoint, Case, LoopState), RunError> {
    let (path, ck) = isph_io::latest_checkpoint_loaded(dir)
        .ok_or_else(|| err("no readable checkpoint_*.h5 in the directory".into()))?;
    let case =
        Case::from_ron(&ck.config, &path.display().to_string()).map_err(|e| err(e.to_string()))?;
    let st: LoopState = serde_json::from_str(&ck.controller_state)
        .map_err(|e| err(format!("controller state: {e}")))?;
    Ok((path, ck, case, st))
}

/// Where a run stands, read from its output directory without running it
/// (`isph status DIR`): its newest readable checkpoint, and `summary.json`
/// when the run has ended. For runs spread over several processes (batch
/// slots, sessions) between checkpoints.
#[derive(Debug, Clone)]
pub struct RunProgress {
    /// The newest checkpoint that reads and verifies cleanly.
    pub checkpoint: PathBuf,
    /// Completed steps and the simulation time at that checkpoint.
    pub step: u64,
    pub time: f64,
    /// The time the run started at (0, or the source's time with `initial_from`).
    pub t_start: f64,
    pub t_end: f64,
    /// The last time step taken.
    pub last_dt: f64,
    /// Wall seconds of the run's processes up to the checkpoint, counted
    /// from each process's first step (its setup, and the interpolation of
    /// `initial_from`, are not included); 0 for checkpoints written before
    /// this was recorded, and only the later processes' time for a run
    /// whose early checkpoints predate it (then the cost per step and the
    /// time left are underestimated).
    pub wall_seconds: f64,
    /// With `initial_from`: the wall seconds the source run took to get there.
    pub source_wall_seconds: f64,
    /// Mean AMG-PCG (or other) iterations per step so far.
    pub ppe_iterations_mean: f64,
    /// `status` and `stopped_by` of `summary.json`, when the run has ended.
    pub ended: Option<(String, String)>,
}

impl RunProgress {
    /// Fraction of the simulated span `t_start..t_end` done.
    pub fn fraction(&self) -> f64 {
        let span = self.t_end - self.t_start;
        if span > 0.0 {
            ((self.time - self.t_start) / span).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }

    /// Wall seconds per step over the run's processes (`None` when unknown).
    pub fn seconds_per_step(&self) -> Option<f64> {
        (self.wall_seconds > 0.0 && self.step > 0).then(|| self.wall_seconds / self.step as f64)
    }

    /// Steps left to `t_end` at the last time step (the step adapts, so
    /// this is an estimate).
    pub fn steps_left(&self) -> Option<f64> {
        (self.last_dt > 0.0).then(|| ((self.t_end - self.time) / self.last_dt).max(0.0).ceil())
    }

    /// Wall seconds left at the run's mean cost per step (an estimate).
    pub fn seconds_left(&self) -> Option<f64> {
        Some(self.steps_left()? * self.seconds_per_step()?)
    }
}

/// Read where the run in `dir` stands (see [`RunProgress`]).
pub fn progress(dir: &Path) -> Result<RunProgress, RunError> {
    let rerr = |msg: String| RunError::Read {
        dir: dir.to_path_buf(),
        msg,
    };
    let (path, ck, case, st) = newest_run_state(dir, rerr)?;
    let ended = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .filter(|v| v["steps"].as_u64().is_some_and(|s| s >= ck.step))
        .map(|v| {
            let field = |k: &str| v[k].as_str().unwrap_or("?").to_string();
            (field("status"), field("stopped_by"))
        });
    Ok(RunProgress {
        checkpoint: path,
        step: ck.step,
        time: ck.time,
        t_start: st.started_from.as_ref().map_or(0.0, |s| s.time),
        t_end: case.t_end,
        last_dt: ck.last_dt,
        wall_seconds: st.wall_before,
        source_wall_seconds: st
            .started_from
            .as_ref()
            .map_or(0.0, |s| s.source_wall_seconds),
        // the running mean is formed at the end; the total is kept per step
        ppe_iterations_mean: if ck.step > 0 {
            st.ppe.iterations_total as f64 / ck.step as f64
        } else {
            0.0
        },
        ended,
    })
}

/// The object keys enclosing byte column `col` of one-line JSON `s` (the
/// last key opened at each nesting level before `col`), e.g.
/// `at observer.lift.samples`: names the field a parse error points at.
fn json_context(s: &str, col: usize) -> String {
    let end = col.saturating_sub(1).min(s.len());
    let mut path: Vec<Option<String>> = vec![None];
    let (mut in_str, mut esc, mut start) = (false, false, 0);
    let b = s.as_bytes();
    for i in 0..end {
        let c = b[i];
        if in_str {
            if esc {
                esc = false;
            } else if c == b'\\' {
                esc = true;
            } else if c == b'"' {
                in_str = false;
                // a key is a string followed by ':'
                if b.get(i + 1) == Some(&b':') {
                    if let Some(last) = path.last_mut() {
                        *last = Some(s[start..i].to_string());
                    }
                }
            }
            continue;
        }
        match c {
            b'"' => {
                in_str = true;
                start = i + 1;
            }
            b'{' | b'[' => path.push(None),
            b'}' | b']' if path.len() > 1 => {
                path.pop();
            }
            _ => {}
        }
    }
    let keys: Vec<&str> = path.iter().flatten().map(String::as_str).collect();
    if keys.is_empty() {
        "at the top level".to_string()
    } else {
        format!("at {}", keys.join("."))
    }
}

#[cfg(test)]
mod tests {
    use super::SteadyDetector;
    use crate::config::SteadyConfig;

    #[test]
    fn json_context_names_the_field_a_parse_error_points_at() {
        let s = r#"{"a":1,"obs":{"lift":[1.0,null],"t":"x\\\"{"},"b":null}"#;
        let col = |pat: &str| s.find(pat).unwrap() + 1;
        // the first null sits in obs.lift; a quoted brace does not nest
        assert_eq!(super::json_context(s, col("null")), "at obs.lift");
        assert_eq!(super::json_context(s, s.rfind("null").unwrap() + 1), "at b");
        assert_eq!(super::json_context(s, 1), "at the top level");
        // a column past the end (serde reports the end of input) is clamped
        assert_eq!(super::json_context(s, s.len() + 5), "at the top level");
        let e = serde_json::from_str::<std::collections::BTreeMap<String, f64>>(
            r#"{"x":1.0,"y":null}"#,
        )
        .unwrap_err();
        assert_eq!(
            super::json_context(r#"{"x":1.0,"y":null}"#, e.column()),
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
