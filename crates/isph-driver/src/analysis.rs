//! Comparison of a run with its reference solution (the `metrics` of
//! `summary.json`) and the CSV profiles behind it.

use crate::config::{Analysis, Case, Driving};
use crate::sim::Simulation;
use glam::DVec2;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// Metrics are named numbers.
pub type Metrics = BTreeMap<String, f64>;

/// A CSV table produced by the analysis (file name, header, rows).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Table {
    pub file: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

/// Running analysis state (checkpointed with the simulation).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Analyser {
    kind: Analysis,
    ke: Vec<(f64, f64)>,
    channel: Vec<(f64, f64, f64)>,
    sampled: Vec<f64>,
    pub metrics: Metrics,
    pub tables: Vec<Table>,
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

impl Analyser {
    pub fn new(case: &Case) -> Self {
        Self {
            kind: case.analysis.clone(),
            ke: vec![],
            channel: vec![],
            sampled: vec![],
            metrics: Metrics::new(),
            tables: vec![],
        }
    }

    /// Times at which the run must land exactly (analysis samples).
    pub fn stop_times(&self) -> Vec<f64> {
        match &self.kind {
            Analysis::Poiseuille { times } => times.clone(),
            _ => vec![],
        }
    }

    /// Observe the state after a step (or the initial state).
    pub fn observe(&mut self, sim: &Simulation) {
        match &self.kind {
            Analysis::TaylorGreen => self.ke.push((sim.t, sim.kinetic_energy())),
            Analysis::ChannelFlowRate => {
                let f = sim.driving.map(|d| d.acceleration().x).unwrap_or(0.0);
                self.channel.push((sim.t, f, sim.flow_rate()));
            }
            Analysis::Poiseuille { times } => {
                let due: Vec<f64> = times
                    .iter()
                    .cloned()
                    .filter(|t| (sim.t - t).abs() <= 1e-9 * t.max(1.0) && !self.sampled.contains(t))
                    .collect();
                for t in due {
                    self.sampled.push(t);
                    self.poiseuille_sample(sim, &format!("t{t}"));
                }
            }
            Analysis::None => {}
        }
    }

    fn poiseuille_sample(&mut self, sim: &Simulation, label: &str) {
        let case = &sim.case;
        let (Some(hgt), Some(y0)) = (
            case.channel_height(),
            case.walls.first().map(|w| w.point[1]),
        ) else {
            return;
        };
        let f = sim.driving.map(|d| d.acceleration().x).unwrap_or(0.0);
        let umax = f * hgt * hgt / (8.0 * sim.nu);
        let ps = &sim.particles;
        let mut rows: Vec<Vec<f64>> = (0..ps.len())
            .map(|a| {
                let y = ps.pos[a].y - y0;
                vec![y, ps.vel[a].x, poiseuille_series(y, sim.t, f, sim.nu, hgt)]
            })
            .collect();
        rows.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let n = rows.len() as f64;
        let l2 = (rows.iter().map(|r| (r[1] - r[2]).powi(2)).sum::<f64>() / n).sqrt() / umax;
        let linf = rows.iter().map(|r| (r[1] - r[2]).abs()).fold(0.0, f64::max) / umax;
        let vmax = ps.vel.iter().map(|v| v.y.abs()).fold(0.0, f64::max) / umax;
        self.metrics.insert(format!("l2_error_{label}"), l2);
        self.metrics.insert(format!("linf_error_{label}"), linf);
        self.metrics.insert(format!("max_abs_v_{label}"), vmax);
        let worst = self
            .metrics
            .get("max_l2_error")
            .copied()
            .unwrap_or(0.0)
            .max(l2);
        self.metrics.insert("max_l2_error".into(), worst);
        self.tables.push(Table {
            file: format!("profile_{label}.csv"),
            header: vec!["y".into(), "u".into(), "u_exact".into()],
            rows,
        });
    }

    /// Final metrics at the end of the run.
    pub fn finish(&mut self, sim: &Simulation) {
        match self.kind.clone() {
            Analysis::TaylorGreen => {
                let b_exact = -8.0 * PI * PI * sim.nu / (sim.case.length * sim.case.length);
                // least-squares fit of ln E = c + 2 b t over all samples
                let pts: Vec<(f64, f64)> = self
                    .ke
                    .iter()
                    .filter(|(_, e)| *e > 0.0)
                    .map(|(t, e)| (*t, e.ln()))
                    .collect();
                let n = pts.len() as f64;
                if n >= 2.0 {
                    let (st, se) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
                    let (mt, me) = (st / n, se / n);
                    let num: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - me)).sum();
                    let den: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
                    let b = 0.5 * num / den;
                    self.metrics.insert("decay_rate".into(), b);
                    self.metrics.insert("decay_rate_exact".into(), b_exact);
                    self.metrics
                        .insert("decay_rate_error".into(), ((b - b_exact) / b_exact).abs());
                }
                let (u, l) = (sim.case.velocity, sim.case.length);
                let g = (b_exact * sim.t).exp();
                let ps = &sim.particles;
                let (mut e2, mut r2) = (0.0, 0.0);
                for a in 0..ps.len() {
                    let (x, y) = (2.0 * PI * ps.pos[a].x / l, 2.0 * PI * ps.pos[a].y / l);
                    let ex = DVec2::new(-u * x.cos() * y.sin(), u * x.sin() * y.cos()) * g;
                    e2 += (ps.vel[a] - ex).length_squared();
                    r2 += ex.length_squared();
                }
                self.metrics
                    .insert("l2_velocity_error".into(), (e2 / r2).sqrt());
                self.metrics
                    .insert("max_speed_ratio".into(), sim.max_speed() / (u * g));
                self.tables.push(Table {
                    file: "energy.csv".into(),
                    header: vec![
                        "t".into(),
                        "kinetic_energy".into(),
                        "kinetic_energy_exact".into(),
                    ],
                    rows: self
                        .ke
                        .iter()
                        .map(|(t, e)| vec![*t, *e, self.ke[0].1 * (2.0 * b_exact * t).exp()])
                        .collect(),
                });
            }
            Analysis::Poiseuille { .. } => self.poiseuille_sample(sim, "steady"),
            Analysis::ChannelFlowRate => {
                let Driving::Relaxed(r) = sim.case.driving else {
                    return;
                };
                let Some(hgt) = sim.case.channel_height() else {
                    return;
                };
                let m0 = r.flow_rate * sim.case.velocity * sim.case.length;
                let f_an = 12.0 * sim.nu * m0 / hgt.powi(3);
                let tail: Vec<&(f64, f64, f64)> =
                    self.channel.iter().filter(|c| c.0 >= 0.9 * sim.t).collect();
                let k = tail.len().max(1) as f64;
                let f_mean = tail.iter().map(|c| c.1).sum::<f64>() / k;
                let m_mean = tail.iter().map(|c| c.2).sum::<f64>() / k;
                let f_end = sim.driving.map(|d| d.acceleration().x).unwrap_or(0.0);
                let m_end = sim.flow_rate();
                self.metrics.insert("flow_rate".into(), m_end);
                self.metrics.insert("flow_rate_target".into(), m0);
                self.metrics
                    .insert("flow_rate_error".into(), ((m_end - m0) / m0).abs());
                self.metrics.insert(
                    "flow_rate_error_tail_mean".into(),
                    ((m_mean - m0) / m0).abs(),
                );
                self.metrics.insert("force".into(), f_end);
                self.metrics.insert("force_analytic".into(), f_an);
                self.metrics
                    .insert("force_error".into(), ((f_end - f_an) / f_an).abs());
                self.metrics.insert(
                    "force_error_tail_mean".into(),
                    ((f_mean - f_an) / f_an).abs(),
                );
                self.tables.push(Table {
                    file: "driving.csv".into(),
                    header: vec!["t".into(), "force".into(), "flow_rate".into()],
                    rows: self.channel.iter().map(|c| vec![c.0, c.1, c.2]).collect(),
                });
            }
            Analysis::None => {}
        }
    }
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
