//! Channel driven by a relaxed force to a target flow rate: the flow rate
//! against the target, the force against `12 ν M₀ / H³`, the profile against
//! the parabola of the target.

use super::view::SimView;
use super::{Metrics, Table};
use crate::config::Driving;

/// Running state: (t, driving force, flow rate) every step.
#[derive(Debug, Clone, Default)]
pub(super) struct ChannelFlowRate {
    pub(super) channel: Vec<(f64, f64, f64)>,
}

impl ChannelFlowRate {
    pub(super) fn observe(&mut self, sim: &SimView) {
        let f = sim.driving_x();
        self.channel.push((sim.t(), f, sim.flow_rate()));
    }

    /// Flow rate and force at the end and over the last tenth of the run,
    /// the profile error, and `driving.csv`.
    pub(super) fn finish(&self, sim: &SimView, m: &mut Metrics, tables: &mut Vec<Table>) {
        let (case, nu, t_end, ps) = (sim.case(), sim.nu(), sim.t(), sim.particles());
        let Driving::Relaxed(r) = case.driving else {
            return;
        };
        let Some(hgt) = case.channel_height() else {
            return;
        };
        let m0 = r.flow_rate * case.velocity * case.length;
        let f_an = 12.0 * nu * m0 / hgt.powi(3);
        let tail: Vec<&(f64, f64, f64)> =
            self.channel.iter().filter(|c| c.0 >= 0.9 * t_end).collect();
        let k = tail.len().max(1) as f64;
        let f_mean = tail.iter().map(|c| c.1).sum::<f64>() / k;
        let m_mean = tail.iter().map(|c| c.2).sum::<f64>() / k;
        let f_end = sim.driving_x();
        let m_end = sim.flow_rate();
        m.insert("flow_rate".into(), m_end);
        m.insert("flow_rate_target".into(), m0);
        m.insert("flow_rate_error".into(), ((m_end - m0) / m0).abs());
        m.insert(
            "flow_rate_error_tail_mean".into(),
            ((m_mean - m0) / m0).abs(),
        );
        m.insert("force".into(), f_end);
        m.insert("force_analytic".into(), f_an);
        m.insert("force_error".into(), ((f_end - f_an) / f_an).abs());
        m.insert(
            "force_error_tail_mean".into(),
            ((f_mean - f_an) / f_an).abs(),
        );
        // particle velocities against the parabola of the target flow rate
        let umax = 1.5 * m0 / hgt;
        let y0 = case.walls[0].point[1].min(case.walls[1].point[1]);
        let se: f64 = (0..ps.len())
            .map(|a| {
                let s = (ps.pos[a].y - y0) / hgt;
                (ps.vel[a].x - 4.0 * umax * s * (1.0 - s)).powi(2)
            })
            .sum();
        m.insert(
            "profile_l2".into(),
            (se / ps.len().max(1) as f64).sqrt() / umax,
        );
        tables.push(Table {
            file: "driving.csv".into(),
            header: vec!["t".into(), "force".into(), "flow_rate".into()],
            rows: self.channel.iter().map(|c| vec![c.0, c.1, c.2]).collect(),
        });
    }
}
