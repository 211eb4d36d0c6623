//! Steady-state detection on the kinetic energy.

use serde::{Deserialize, Serialize};

/// Kinetic-energy history for steady-state detection (`time.steady`):
/// samples every `window / 200`, kept over the last window.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct SteadyDetector {
    pub(super) samples: std::collections::VecDeque<(f64, f64)>,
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
