//! Start-up Poiseuille flow between two walls: the particle velocities
//! against the series solution at the listed times and at the end.

use super::view::SimView;
use super::{Metrics, Table};
use std::f64::consts::PI;

/// Sample times and the ones already taken.
#[derive(Debug, Clone)]
pub(super) struct Poiseuille {
    pub(super) times: Vec<f64>,
    pub(super) sampled: Vec<f64>,
}

/// Series solution of start-up Poiseuille flow (Morris et al. 1997), `y` from the lower wall.
pub fn poiseuille_series(y: f64, t: f64, f: f64, nu: f64, h: f64) -> f64 {
    let mut u = f / (2.0 * nu) * y * (h - y);
    for n in 0..200 {
        let k = (2 * n + 1) as f64;
        let decay = (-k * k * PI * PI * nu * t / (h * h)).exp();
        if decay < 1e-18 {
            break;
        }
        u -= 4.0 * f * h * h / (nu * PI.powi(3) * k.powi(3)) * (PI * y * k / h).sin() * decay;
    }
    u
}

impl Poiseuille {
    pub(super) fn new(times: &[f64]) -> Self {
        Self {
            times: times.to_vec(),
            sampled: vec![],
        }
    }

    /// A profile at each listed time the run has reached (it lands on them).
    pub(super) fn observe(&mut self, sim: &SimView, m: &mut Metrics, tables: &mut Vec<Table>) {
        let now = sim.t();
        let due: Vec<f64> = self
            .times
            .iter()
            .cloned()
            .filter(|t| (now - t).abs() <= 1e-9 * t.max(1.0) && !self.sampled.contains(t))
            .collect();
        for t in due {
            self.sampled.push(t);
            sample(sim, &format!("t{t}"), m, tables);
        }
    }

    /// The profile at the end (`steady`).
    pub(super) fn finish(&self, sim: &SimView, m: &mut Metrics, tables: &mut Vec<Table>) {
        sample(sim, "steady", m, tables);
    }
}

/// Errors of u against the series solution now, `profile_{label}.csv`;
/// `max_l2_error` keeps the worst sample.
fn sample(sim: &SimView, label: &str, metrics: &mut Metrics, tables: &mut Vec<Table>) {
    let (case, t, nu, ps) = (sim.case(), sim.t(), sim.nu(), sim.particles());
    let (Some(hgt), Some(y0)) = (
        case.channel_height(),
        case.walls.first().map(|w| w.point[1]),
    ) else {
        return;
    };
    let f = sim.driving_x();
    let umax = f * hgt * hgt / (8.0 * nu);
    let mut rows: Vec<Vec<f64>> = (0..ps.len())
        .map(|a| {
            let y = ps.pos[a].y - y0;
            vec![y, ps.vel[a].x, poiseuille_series(y, t, f, nu, hgt)]
        })
        .collect();
    rows.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let n = rows.len() as f64;
    let l2 = (rows.iter().map(|r| (r[1] - r[2]).powi(2)).sum::<f64>() / n).sqrt() / umax;
    let linf = rows.iter().map(|r| (r[1] - r[2]).abs()).fold(0.0, f64::max) / umax;
    let vmax = ps.vel.iter().map(|v| v.y.abs()).fold(0.0, f64::max) / umax;
    metrics.insert(format!("l2_error_{label}"), l2);
    metrics.insert(format!("linf_error_{label}"), linf);
    metrics.insert(format!("max_abs_v_{label}"), vmax);
    let worst = metrics.get("max_l2_error").copied().unwrap_or(0.0).max(l2);
    metrics.insert("max_l2_error".into(), worst);
    tables.push(Table {
        file: format!("profile_{label}.csv"),
        header: vec!["y".into(), "u".into(), "u_exact".into()],
        rows,
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_starts_at_rest_and_reaches_parabola() {
        let (f, nu, h) = (8.0, 1.0, 1.0);
        for i in 1..10 {
            let y = i as f64 / 10.0;
            // 200 terms of an alternating-free series converging like 1/k³·exp: < 1e-6 at t = 0
            assert!(poiseuille_series(y, 0.0, f, nu, h).abs() < 1e-6);
            let steady = f / (2.0 * nu) * y * (h - y);
            assert!((poiseuille_series(y, 10.0, f, nu, h) - steady).abs() < 1e-12);
        }
        // centreline at the first e-folding time of the slowest mode, against direct evaluation
        let t = 1.0 / (PI * PI);
        let u = poiseuille_series(0.5, t, f, nu, h);
        let expect = 1.0
            - 32.0 / PI.powi(3)
                * ((-1.0f64).exp() - (-9.0f64).exp() / 27.0 + (-25.0f64).exp() / 125.0);
        assert!((u - expect).abs() < 1e-4, "{u} vs {expect}");
    }
}
