//! Where a run spread over several processes stands, read from its
//! directory without running it (`isph status DIR`).

use super::runner::newest_run_state;
use super::*;
use std::path::{Path, PathBuf};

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
