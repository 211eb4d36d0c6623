//! Output control: time series, snapshots, checkpoints.

use super::validate::Ctx;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// Output control. `series_every` and `sort_every` are required in an
/// `output` block; without one the defaults below apply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// Write a time-series row every k steps, at least 1 (default 10).
    pub series_every: u64,
    /// Re-sort particles along a Morton curve every k steps (default 50; 0:
    /// never).
    pub sort_every: u64,
    /// VTKHDF snapshot every this much simulated time (default None: off).
    #[serde(default)]
    pub snapshot_interval: Option<f64>,
    /// VTKHDF snapshot every k steps (default None: off).
    #[serde(default)]
    pub snapshot_every_steps: Option<u64>,
    /// Point-data arrays written to snapshots (subset of velocity, pressure,
    /// mass, h, density, kind, id, zone; default empty = all). `zone`: the
    /// body segment whose zone each particle belongs to (−1: none), written
    /// when the case has bodies.
    #[serde(default)]
    pub snapshot_fields: Vec<String>,
    /// Deflate level 0–9 for snapshot arrays (default None: uncompressed).
    #[serde(default)]
    pub compression: Option<u8>,
    /// Checkpoint every k steps (default None: only at the end of the run
    /// and by `checkpoint_wall_minutes`).
    #[serde(default)]
    pub checkpoint_every_steps: Option<u64>,
    /// Checkpoint also after this many minutes of wall time since the last
    /// checkpoint of this process (default 10; None: off). The checkpoint
    /// is taken at the first step after that where the PPE preconditioner
    /// is rebuilt anyway, so it leaves the run bit-identical to one without
    /// it (within `ppe.reuse_preconditioner` steps).
    #[serde(default = "default_checkpoint_minutes")]
    pub checkpoint_wall_minutes: Option<f64>,
    /// Automatic snapshots: when neither `snapshot_interval` nor
    /// `snapshot_every_steps` is given and the run is estimated at
    /// [`AUTO_SNAPSHOT_MIN_STEPS`] steps or more, about this many
    /// snapshots spread evenly over its steps, and one at the start
    /// (default 50; None: none). Shorter runs write none.
    #[serde(default = "default_snapshot_frames")]
    pub snapshot_frames: Option<u64>,
}

/// The estimated length of a run, in steps, from which
/// [`OutputConfig::snapshot_frames`] applies.
pub const AUTO_SNAPSHOT_MIN_STEPS: f64 = 1000.0;

fn default_checkpoint_minutes() -> Option<f64> {
    Some(10.0)
}

fn default_snapshot_frames() -> Option<u64> {
    Some(50)
}

/// Names accepted in `output.snapshot_fields`.
pub const SNAPSHOT_FIELDS: [&str; 8] = [
    "velocity", "pressure", "mass", "h", "density", "kind", "id", "zone",
];

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            series_every: 10,
            sort_every: 50,
            snapshot_interval: None,
            snapshot_every_steps: None,
            snapshot_fields: Vec::new(),
            compression: None,
            checkpoint_every_steps: None,
            checkpoint_wall_minutes: default_checkpoint_minutes(),
            snapshot_frames: default_snapshot_frames(),
        }
    }
}

impl OutputConfig {
    /// Positive intervals, known snapshot fields, a deflate level 0..=9.
    pub(super) fn validate(&self, ctx: &Ctx) -> Result<(), ConfigError> {
        if let Some(t) = self.snapshot_interval {
            ctx.positive("output.snapshot_interval", t)?;
        }
        if self.snapshot_every_steps == Some(0) {
            return Err(ctx.bad("output.snapshot_every_steps", "must be at least 1".into()));
        }
        if self.checkpoint_every_steps == Some(0) {
            return Err(ctx.bad("output.checkpoint_every_steps", "must be at least 1".into()));
        }
        if let Some(m) = self.checkpoint_wall_minutes {
            ctx.positive("output.checkpoint_wall_minutes", m)?;
        }
        if self.snapshot_frames == Some(0) {
            return Err(ctx.bad(
                "output.snapshot_frames",
                "must be at least 1 (None turns automatic snapshots off)".into(),
            ));
        }
        if let Some(f) = self
            .snapshot_fields
            .iter()
            .find(|f| !SNAPSHOT_FIELDS.contains(&f.as_str()))
        {
            return Err(ctx.bad(
                "output.snapshot_fields",
                format!(
                    "unknown field `{f}` (accepted: {})",
                    SNAPSHOT_FIELDS.join(", ")
                ),
            ));
        }
        if self.compression.is_some_and(|c| c > 9) {
            return Err(ctx.bad("output.compression", "deflate level must be 0..=9".into()));
        }
        if self.series_every == 0 {
            return Err(ctx.bad("output.series_every", "must be at least 1".into()));
        }
        Ok(())
    }
}
