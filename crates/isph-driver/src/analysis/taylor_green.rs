//! Taylor–Green vortex: decay rate of the kinetic energy and of the
//! analytic mode's amplitude against `−8π²ν/L²`, velocity error at the end.

use super::signal::log_slope;
use super::view::SimView;
use super::{Metrics, Table};
use glam::DVec2;
use std::f64::consts::PI;

/// Running state: the energy and mode amplitude of every step.
#[derive(Debug, Clone, Default)]
pub(super) struct TaylorGreen {
    /// (t, kinetic energy), every step.
    pub(super) ke: Vec<(f64, f64)>,
    /// (t, amplitude of the analytic mode in the particle velocities, least
    /// squares), every step.
    pub(super) tg_mode: Vec<(f64, f64)>,
}

/// Amplitude `A` of the Taylor–Green mode `φ = (−cos kx sin ky, sin kx cos ky)`,
/// `k = 2π/L`, in the particle velocities: the mass-weighted least-squares
/// fit `A = Σ m u·φ / Σ m |φ|²` (the exact solution has `A = U e^{−2νk²t}`).
fn taylor_green_mode_amplitude(pos: &[DVec2], vel: &[DVec2], m: &[f64], length: f64) -> f64 {
    let k = 2.0 * PI / length;
    let (mut num, mut den) = (0.0, 0.0);
    for ((r, u), m) in pos.iter().zip(vel).zip(m) {
        let (x, y) = (k * r.x, k * r.y);
        let phi = DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos());
        num += m * u.dot(phi);
        den += m * phi.length_squared();
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

impl TaylorGreen {
    pub(super) fn observe(&mut self, sim: &SimView) {
        let (t, ps, length) = (sim.t(), sim.particles(), sim.case().length);
        self.ke.push((t, sim.kinetic_energy()));
        let a = taylor_green_mode_amplitude(&ps.pos, &ps.vel, &ps.m, length);
        self.tg_mode.push((t, a));
    }

    /// Decay rates (energy and mode), L2 velocity error and speed ratio at
    /// the end, and `energy.csv`.
    pub(super) fn finish(&self, sim: &SimView, m: &mut Metrics, tables: &mut Vec<Table>) {
        let (case, nu, t_end, ps) = (sim.case(), sim.nu(), sim.t(), sim.particles());
        let b_exact = -8.0 * PI * PI * nu / (case.length * case.length);
        // least-squares fit of ln E = c + 2 b t over all samples
        if let Some(s) = log_slope(&self.ke) {
            let b = 0.5 * s;
            m.insert("decay_rate".into(), b);
            m.insert("decay_rate_exact".into(), b_exact);
            m.insert("decay_rate_error".into(), ((b - b_exact) / b_exact).abs());
        }
        // the same for the mode amplitude, ln A = c + b t: blind to the
        // particle-scale velocity noise that E also counts
        if let Some(b) = log_slope(&self.tg_mode) {
            m.insert("mode_decay_rate".into(), b);
            m.insert(
                "mode_decay_rate_error".into(),
                ((b - b_exact) / b_exact).abs(),
            );
        }
        let (u, l) = (case.velocity, case.length);
        let g = (b_exact * t_end).exp();
        let (mut e2, mut r2) = (0.0, 0.0);
        for a in 0..ps.len() {
            let (x, y) = (2.0 * PI * ps.pos[a].x / l, 2.0 * PI * ps.pos[a].y / l);
            let ex = DVec2::new(-u * x.cos() * y.sin(), u * x.sin() * y.cos()) * g;
            e2 += (ps.vel[a] - ex).length_squared();
            r2 += ex.length_squared();
        }
        m.insert("l2_velocity_error".into(), (e2 / r2).sqrt());
        m.insert("max_speed_ratio".into(), sim.max_speed() / (u * g));
        tables.push(self.energy_table(u, b_exact));
    }

    /// `energy.csv`: E and the mode amplitude against their exact decay.
    fn energy_table(&self, u: f64, b_exact: f64) -> Table {
        // the mode columns only when every step has one (a run resumed
        // from a checkpoint written before they existed has not)
        let mode = (self.tg_mode.len() == self.ke.len()).then_some(&self.tg_mode);
        let mut header = vec![
            "t".into(),
            "kinetic_energy".into(),
            "kinetic_energy_exact".into(),
        ];
        if mode.is_some() {
            header.extend(["mode_amplitude".into(), "mode_amplitude_exact".into()]);
        }
        let rows = self
            .ke
            .iter()
            .enumerate()
            .map(|(k, (t, e))| {
                let mut row = vec![*t, *e, self.ke[0].1 * (2.0 * b_exact * t).exp()];
                if let Some(m) = mode {
                    row.extend([m[k].1, u * (b_exact * t).exp()]);
                }
                row
            })
            .collect();
        Table {
            file: "energy.csv".into(),
            header,
            rows,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taylor_green_mode_amplitude_ignores_particle_scale_noise() {
        // 32² lattice, u = 0.7 φ + 0.05 (−1)^(i+j) (1, 1): the checkerboard is
        // discretely orthogonal to φ, so the fit returns 0.7 to rounding
        let (n, l) = (32usize, 2.0);
        let dx = l / n as f64;
        let k = 2.0 * PI / l;
        let (mut pos, mut vel) = (vec![], vec![]);
        for j in 0..n {
            for i in 0..n {
                let r = DVec2::new((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx);
                let phi = DVec2::new(
                    -(k * r.x).cos() * (k * r.y).sin(),
                    (k * r.x).sin() * (k * r.y).cos(),
                );
                let s = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
                pos.push(r);
                vel.push(0.7 * phi + 0.05 * s * DVec2::ONE);
            }
        }
        let m = vec![dx * dx; n * n];
        let a = taylor_green_mode_amplitude(&pos, &vel, &m, l);
        // rounding of 1024 products of O(1) terms
        assert!((a - 0.7).abs() < 1e-12, "A = {a}");
        // the noise carries energy: the kinetic-energy reading is biased, this is not
        let e: f64 = vel
            .iter()
            .zip(&m)
            .map(|(u, m)| 0.5 * m * u.length_squared())
            .sum();
        let e_mode = 0.5 * 0.7f64.powi(2) * 0.5 * l * l;
        assert!(e / e_mode - 1.0 > 0.01, "E/E_mode = {}", e / e_mode);
    }
}
