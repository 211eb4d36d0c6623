//! A scene built in Rust, without a RON file: the Taylor–Green vortex at
//! Re 100 on a 32² periodic lattice, stepped to t = 0.2, the decay rate of
//! its mode amplitude compared with the exact `8π²/Re`.
//!
//! `cargo run --release -p isph-driver --example taylor_green_in_code`

use isph_driver::config::{Case, DomainConfig, Initial, ProjectionAt};
use isph_driver::Simulation;
use isph_kernels::KernelChoice;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let box_ = DomainConfig {
        lo: [0.0, 0.0],
        hi: [1.0, 1.0],
        periodic: (true, true),
    };
    let mut case = Case::new("taylor_green_in_code", box_, 100.0, 32, 0.2);
    case.initial = Initial::TaylorGreen;
    case.kernel.kind = KernelChoice::QuinticSpline;
    case.kernel.h_over_dx = 1.3;
    case.time.projection = ProjectionAt::StepEnd;
    case.ppe.rtol = 1e-6;
    case.validate("taylor_green_in_code")?;

    let mut sim = Simulation::new(case)?;
    let a0 = mode_amplitude(&sim);
    while sim.time() < 0.2 - 1e-12 {
        let dt = sim.next_dt().min(0.2 - sim.time());
        sim.step(dt)?;
    }
    let rate = -(mode_amplitude(&sim) / a0).ln() / sim.time();
    let exact = 8.0 * std::f64::consts::PI.powi(2) / 100.0;
    let err = (rate / exact - 1.0).abs();
    println!(
        "{} particles, {} steps: mode decay rate {rate:.5} (exact {exact:.5}, error {:.2} %)",
        sim.particles().len(),
        sim.steps(),
        100.0 * err
    );
    // measured 1.97 % at 32² over t = 0.2 (0.11 % at 50² to t = 1,
    // docs/results/taylor_green.md): 3 % fails a real regression, not rounding
    assert!(err < 0.03, "decay rate off by {:.2} %", 100.0 * err);
    Ok(())
}

/// Least-squares amplitude `Σ m u·φ / Σ m |φ|²` of the mode
/// `φ = (−cos 2πx sin 2πy, sin 2πx cos 2πy)` in the particle velocities.
fn mode_amplitude(sim: &Simulation) -> f64 {
    let ps = sim.particles();
    let k = 2.0 * std::f64::consts::PI;
    let (mut num, mut den) = (0.0, 0.0);
    for a in 0..ps.len() {
        let (x, y) = (k * ps.pos[a].x, k * ps.pos[a].y);
        let phi = glam::DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos());
        num += ps.m[a] * ps.vel[a].dot(phi);
        den += ps.m[a] * phi.length_squared();
    }
    num / den
}
