//! The [`Runner`]: a run built from a case or resumed from a checkpoint,
//! its loop, snapshots, checkpoints and summary.

use super::steady::SteadyDetector;
use super::*;
use crate::analysis::Analyser;
use crate::config::{Case, SNAPSHOT_FIELDS};
use crate::sim::{PhaseTimes, PpeRecovery, SimError, Simulation};
use isph_io::{Checkpoint, FieldSelection, SeriesIndex, SnapshotMeta};
use isph_open::DrivingForce;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// State of the run loop beyond the simulation itself (checkpointed as JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct LoopState {
    pub(super) driving: Option<DrivingForce>,
    pub(super) analyser: Analyser,
    pub(super) series: String,
    /// Rows of `bodies.csv` (scenes with bodies), at the series' cadence.
    #[serde(default)]
    pub(super) bodies: String,
    pub(super) ppe: PpeSummary,
    pub(super) times: PhaseTimes,
    pub(super) snapshots: SeriesIndex,
    pub(super) next_snapshot_time: f64,
    #[serde(default)]
    pub(super) steady: SteadyDetector,
    /// Open-boundary transfer totals (cases with `open`).
    #[serde(default)]
    pub(super) open_totals: isph_open::TransferTotals,
    /// Wall seconds of the run's processes up to the checkpoint this state
    /// was saved with.
    #[serde(default)]
    pub(super) wall_before: f64,
    /// `initial_from`: the run this one started from.
    #[serde(default)]
    pub(super) started_from: Option<StartedFrom>,
}

const SERIES_HEADER: &str =
    "step,t,dt,kinetic_energy,max_speed,flow_rate,force_x,ppe_iterations,ppe_residual\n";

/// `bodies.csv`: per body and series row its pose, velocity, the force and
/// torque of the surface-traction integral (about the body-frame origin)
/// with its pressure part, the pair-sum force, and the force coefficients `2F/(ρU²L)` along x and
/// y on the case's U and L (`cd`, `cl`: the cases put the stream along +x,
/// or tow the body along −x).
const BODIES_HEADER: &str =
    "step,t,body,x,y,angle,u,v,omega,fx,fy,torque,fx_pressure,fy_pressure,fx_pairs,fy_pairs,cd,cl\n";

/// The `bodies.csv` rows of the simulation's current state.
fn body_rows(sim: &Simulation, out: &mut String) {
    let Some(sb) = sim.bodies() else { return };
    let case = sim.case();
    let q = 0.5 * case.density * case.velocity * case.velocity * case.length;
    let (surface, pairs) = (sim.body_forces(), sim.body_forces_pairs());
    for (i, b) in sb.bodies().iter().enumerate() {
        let st = b.state();
        let f = surface.get(i).copied().unwrap_or_default();
        let fp = pairs.get(i).map(|f| f.total()).unwrap_or_default();
        let ft = f.total();
        out.push_str(&format!(
            "{},{:.10e},{},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e},{:.10e}\n",
            sim.steps(),
            sim.time(),
            i,
            st.centre.x,
            st.centre.y,
            st.angle,
            st.velocity.x,
            st.velocity.y,
            st.omega,
            ft.x,
            ft.y,
            f.torque,
            f.pressure.x,
            f.pressure.y,
            fp.x,
            fp.y,
            ft.x / q,
            ft.y / q,
        ));
    }
}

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
    /// Automatic snapshots every this many steps ([`Case::auto_snapshot_every`]).
    auto_snapshot_every: Option<u64>,
    /// When this process last wrote a checkpoint (or took the run over),
    /// and the step of that checkpoint.
    last_checkpoint: (Instant, Option<u64>),
}

/// What [`Runner::create`] does with an output directory that already holds
/// a run (a `summary.json` or a checkpoint).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExistingRun {
    /// Refuse to start ([`RunError::Occupied`]).
    #[default]
    Refuse,
    /// Remove the earlier run's files once the new case has been built
    /// (other files in the directory are kept).
    Overwrite,
}

/// What in `dir` shows that it holds a run: `summary.json`, or the newest
/// checkpoint's name (None: no run there).
fn run_in(dir: &Path) -> Option<String> {
    if dir.join("summary.json").exists() {
        return Some("summary.json".into());
    }
    let list = isph_io::list_checkpoints(dir).ok()?;
    let (_, newest) = list.into_iter().next()?;
    Some(newest.file_name()?.to_string_lossy().into_owned())
}

/// Whether `name` is a file an `isph` run writes into its directory.
fn is_run_file(name: &str) -> bool {
    let temp = name.starts_with(isph_io::TEMP_PREFIX) && name.ends_with(isph_io::TEMP_SUFFIX);
    temp || isph_io::parse_checkpoint_file_name(name).is_some()
        || name.ends_with(".vtkhdf")
        || name.ends_with(".vtkhdf.series")
        || name.ends_with(".csv")
        || [
            "summary.json",
            "case.resolved.ron",
            "controller_state.rejected.json",
        ]
        .contains(&name)
}

/// Remove the files of the earlier run in `dir` (see [`is_run_file`]).
fn remove_run_files(dir: &Path) -> Result<(), RunError> {
    let entries = std::fs::read_dir(dir).map_err(out_err(dir))?;
    for e in entries {
        let e = e.map_err(out_err(dir))?;
        let name = e.file_name().to_string_lossy().into_owned();
        if is_run_file(&name) && e.file_type().map_err(out_err(dir))?.is_file() {
            std::fs::remove_file(e.path()).map_err(out_err(&e.path()))?;
        }
    }
    Ok(())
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
    /// Build the scene, then create the output directory (bad input leaves
    /// none); a directory that already holds a run is refused.
    pub fn new(case: Case, out: &Path) -> Result<Self, RunError> {
        Self::create(case, out, ExistingRun::Refuse)
    }

    /// [`Runner::new`], with `existing` saying what to do with an earlier
    /// run in `out`: refuse before anything is built, or remove its files
    /// after the scene has been built (so a bad case leaves it untouched).
    pub fn create(mut case: Case, out: &Path, existing: ExistingRun) -> Result<Self, RunError> {
        let earlier = run_in(out);
        if let (Some(found), ExistingRun::Refuse) = (&earlier, existing) {
            return Err(RunError::Occupied {
                dir: out.to_path_buf(),
                found: found.clone(),
            });
        }
        let mut sim = Simulation::new(case.clone()).map_err(RunError::Setup)?;
        let mut started_from = None;
        if let Some(from) = case.initial_from.clone() {
            let sf = start_from_run(&mut sim, &case, Path::new(&from))?;
            case.initial_from = Some(sf.checkpoint.clone());
            sim.record_initial_from(case.initial_from.clone());
            started_from = Some(sf);
        }
        if earlier.is_some() {
            remove_run_files(out)?;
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
        let case_auto = case.auto_snapshot_every();
        let mut r = Runner {
            st: LoopState {
                driving: sim.driving().copied(),
                analyser,
                series: SERIES_HEADER.to_string(),
                bodies: if sim.bodies().is_some() {
                    BODIES_HEADER.to_string()
                } else {
                    String::new()
                },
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
            auto_snapshot_every: case_auto,
            last_checkpoint: (Instant::now(), None),
        };
        if r.case.output.snapshot_interval.is_some()
            || r.case.output.snapshot_every_steps.is_some()
            || r.auto_snapshot_every.is_some()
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
            auto_snapshot_every: case.auto_snapshot_every(),
            case,
            started: Instant::now(),
            last_checkpoint: (Instant::now(), Some(ck.step)),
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
        let names = &self.case.output.snapshot_fields;
        let zone = if names.is_empty() || names.iter().any(|f| f == "zone") {
            self.sim.body_zones().map_err(RunError::Setup)?
        } else {
            None
        };
        let outlines = self.sim.body_outlines();
        isph_io::write_snapshot_with(
            &self.out.join(name),
            &self.sim.all_particles(),
            &meta,
            &self.fields,
            self.case.output.compression,
            &isph_io::SnapshotExtras {
                zone: zone.as_deref(),
                outlines: &outlines,
            },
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
        self.write_bodies()?;
        self.sim.reset_solver_cache();
        self.last_checkpoint = (Instant::now(), Some(self.sim.steps()));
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
        let stops = self.stop_times();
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
            self.record_step(&s, next_stop);
            let step = self.sim.steps();
            if let Err(e) = self.write_step_outputs(step) {
                observer.finish();
                return Err(self.stopped_by(e));
            }
            if (stop_after == Some(step) || stop_requested())
                && self.sim.time() < case.t_end * (1.0 - 1e-12)
            {
                if self.last_checkpoint.1 != Some(step) {
                    if let Err(e) = self.checkpoint() {
                        observer.finish();
                        return Err(self.stopped_by(e));
                    }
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
        match self.finish(failure, wall) {
            Ok(s) => Ok(Some(s)),
            Err(e) => Err(self.stopped_by(e)),
        }
    }

    /// The error of an output that failed while the run was going (a full
    /// disk, an I/O error): the run stops there, and the error names the
    /// newest checkpoint that still reads cleanly.
    fn stopped_by(&self, e: RunError) -> RunError {
        let kept = isph_io::latest_checkpoint_loaded(&self.out).map(|(path, ck)| KeptCheckpoint {
            path,
            step: ck.step,
            time: ck.time,
        });
        RunError::Stopped {
            step: self.sim.steps(),
            source: Box::new(e),
            kept,
        }
    }

    /// The instants the loop lands on exactly: analysis sample times,
    /// snapshot times and `t_end`, in order.
    fn stop_times(&self) -> Vec<f64> {
        let case = &self.case;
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
        stops
    }

    /// Book a committed step: PPE statistics, the clock landed on
    /// `next_stop` when within round-off, the analyses, the steady-state
    /// detector and the series row.
    fn record_step(&mut self, s: &crate::sim::StepStats, next_stop: f64) {
        let case = &self.case;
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
            body_rows(&self.sim, &mut st.bodies);
        }
    }

    /// `bodies.csv`, in scenes with bodies.
    fn write_bodies(&self) -> Result<(), RunError> {
        if !self.st.bodies.is_empty() {
            write_atomic(&self.out.join("bodies.csv"), self.st.bodies.as_bytes())?;
        }
        Ok(())
    }

    /// Snapshots and checkpoints due after step `step`.
    fn write_step_outputs(&mut self, step: u64) -> Result<(), RunError> {
        let out = &self.case.output;
        let by_time = out.snapshot_interval.is_some()
            && self.sim.time() >= self.st.next_snapshot_time * (1.0 - 1e-12);
        let by_step = out
            .snapshot_every_steps
            .is_some_and(|k| step.is_multiple_of(k));
        let by_auto = self
            .auto_snapshot_every
            .is_some_and(|k| step.is_multiple_of(k));
        let by_ckpt = out
            .checkpoint_every_steps
            .is_some_and(|k| step.is_multiple_of(k));
        // wall-clock checkpoints wait for a step whose successor rebuilds
        // the PPE preconditioner anyway: the cache dropped at a checkpoint
        // then changes nothing, and the run stays bit-identical
        let by_wall = out.checkpoint_wall_minutes.is_some_and(|m| {
            self.last_checkpoint.0.elapsed().as_secs_f64() >= 60.0 * m
                && self.sim.solver_cache_spent()
        });
        if by_time || by_step || by_auto {
            self.snapshot()?;
        }
        if by_ckpt || by_wall {
            self.checkpoint()?;
        }
        Ok(())
    }

    /// The end of a run: the analyses finished (also after a failure, up
    /// to the last good state), a diagnostic snapshot after a failure, the
    /// final checkpoint, the tables, `series.csv` and `summary.json`.
    fn finish(&mut self, failure: Option<SimError>, wall: Instant) -> Result<Summary, RunError> {
        let case = self.case.clone();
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
        if failure.is_none() && self.last_checkpoint.1 != Some(self.sim.steps()) {
            self.checkpoint()?;
        }
        for t in &self.st.analyser.tables {
            write_table(&self.out, t)?;
        }
        write_atomic(&self.out.join("series.csv"), self.st.series.as_bytes())?;
        self.write_bodies()?;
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
            build: super::Build::this(),
            input_stamp: super::input_stamp(&self.config_text),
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
        Ok(summary)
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

/// The newest checkpoint of the run in `dir` that reads cleanly, with its
/// configuration and run-loop state parsed (shared by resume and
/// [`progress`]; `err` makes each caller's error).
pub(super) fn newest_run_state(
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

/// The object keys enclosing byte column `col` of one-line JSON `s` (the
/// last key opened at each nesting level before `col`), e.g.
/// `at observer.lift.samples`: names the field a parse error points at.
pub(super) fn json_context(s: &str, col: usize) -> String {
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
