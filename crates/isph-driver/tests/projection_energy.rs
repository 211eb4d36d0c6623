//! The projection's energy error on the inviscid Taylor–Green vortex (a
//! steady Euler solution, so every change of its kinetic energy is error).
//!
//! `ProjectionAt::StepStart` removes, every step, the divergent velocity
//! `Δt ∇p/ρ` that the move created, with its energy: the predicted loss is
//! `Δt² Σ m |∇p/ρ|² / 2` a step, `ΔE/E = Δt² U² k² / 2` for the mode
//! (`|∇p|² = U⁴k²/4` and `E = M U²/4` on average). `StepEnd` does no work
//! to second order. See `config::ProjectionAt` and docs/numerics.md.
use isph_driver::{config::Case, Simulation};

use std::f64::consts::PI;

/// Least-squares amplitude of the mode `(−cos kx sin ky, sin kx cos ky)`.
fn mode_amplitude(sim: &Simulation) -> f64 {
    let ps = &sim.particles;
    let k = 2.0 * PI / sim.case.length;
    let (mut num, mut den) = (0.0, 0.0);
    for a in 0..ps.len() {
        let (x, y) = (k * ps.pos[a].x, k * ps.pos[a].y);
        let phi = glam::DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos());
        num += ps.m[a] * ps.vel[a].dot(phi);
        den += ps.m[a] * phi.length_squared();
    }
    num / den
}

/// (Δt of the steps, relative change of the kinetic energy and of the mode
/// amplitude over `steps` steps)
fn energy_change(projection: &str, n: usize, steps: usize) -> (f64, f64, f64) {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let mut c = Case::from_ron(text, "case").unwrap();
    for o in [
        &format!("resolution={n}"),
        "reynolds=1e8",
        "initial_jitter=0.0",
        &format!("time.projection={projection}"),
    ] {
        c = c.with_override(o).unwrap();
    }
    c.validate("case").unwrap();
    let mut sim = Simulation::new(c).unwrap();
    let (e0, a0) = (sim.kinetic_energy(), mode_amplitude(&sim));
    let mut dt_sum = 0.0;
    for _ in 0..steps {
        let dt = sim.next_dt();
        dt_sum += dt;
        sim.step(dt).unwrap();
    }
    (
        dt_sum / steps as f64,
        sim.kinetic_energy() / e0 - 1.0,
        mode_amplitude(&sim) / a0 - 1.0,
    )
}

#[test]
fn step_start_projection_loses_the_predicted_energy_and_step_end_does_not() {
    let (n, steps) = (64, 16);
    let (dt, e_start, a_start) = energy_change("StepStart", n, steps);
    let (_, e_end, a_end) = energy_change("StepEnd", n, steps);
    let k = 2.0 * PI;
    let predicted = -(steps as f64) * dt * dt * k * k / 2.0;
    println!(
        "{n}², {steps} steps of {dt:.4e}: ΔE/E StepStart {e_start:.4e}, StepEnd {e_end:.4e}, \
         predicted {predicted:.4e}; ΔA/A {a_start:.4e}, {a_end:.4e}, predicted {:.4e}",
        predicted / 2.0
    );
    // the prediction takes the exact mode; the lattice's particle-scale
    // exchange moves E and A by a few per cent of it (measured 1 % and 6.5 %)
    assert!(
        (e_start / predicted - 1.0).abs() < 0.1,
        "StepStart ΔE/E {e_start:e}"
    );
    assert!(
        (a_start / (0.5 * predicted) - 1.0).abs() < 0.15,
        "StepStart ΔA/A {a_start:e}"
    );
    // no first-order work of the pressure: what is left, O(Δt (kh)²) from the
    // approximate projection (L ≠ D·G), measured 0.10× the StepStart loss
    assert!(
        e_end.abs() < 0.2 * predicted.abs(),
        "StepEnd ΔE/E {e_end:e}"
    );
    assert!(
        a_end.abs() < 0.2 * 0.5 * predicted.abs(),
        "StepEnd ΔA/A {a_end:e}"
    );
}
