//! Helpers shared by the Taylor–Green integration tests.
use isph_driver::Simulation;

use std::f64::consts::PI;

/// Least-squares amplitude of the mode `(−cos kx sin ky, sin kx cos ky)`.
pub fn mode_amplitude(sim: &Simulation) -> f64 {
    let ps = &sim.particles();
    let k = 2.0 * PI / sim.case().length;
    let (mut num, mut den) = (0.0, 0.0);
    for a in 0..ps.len() {
        let (x, y) = (k * ps.pos[a].x, k * ps.pos[a].y);
        let phi = glam::DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos());
        num += ps.m[a] * ps.vel[a].dot(phi);
        den += ps.m[a] * phi.length_squared();
    }
    num / den
}
