//! The time integration of the viscous term (`time.viscous_step`), measured
//! on the viscous Taylor–Green vortex: the mode amplitude after a fixed
//! interval T at Δt, Δt/2, Δt/4. Everything but the time step is the same in
//! these runs, so their differences are the temporal error alone.
//!
//! Re is low (10) and the lattices coarse (16 and 32 per L), so that the
//! mode's viscous rate λ = 2νk² times the stability-limited Δt is large
//! (λΔt = 0.063 and 0.016) and the temporal error stands well above the PPE
//! tolerance. Explicit Euler on du/dt = −λu has the relative amplitude error
//! λ²ΔtT/2, so halving Δt changes A(T)/A(0) by λ²ΔtT e^{−λT}/4; the explicit
//! midpoint rule has λ³Δt²T/6.
mod common;

use common::mode_amplitude;
use isph_driver::{config::Case, Simulation};

/// Mode amplitude A(T)/A(0) after `steps` steps of `dt`, `n` particles per L.
fn amplitude(viscous_step: &str, n: usize, dt: f64, steps: usize) -> f64 {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let mut c = Case::from_ron(text, "case").unwrap();
    for o in [
        format!("resolution={n}"),
        "reynolds=10".into(),
        "initial_jitter=0.0".into(),
        // the shifting's per-step floor is a Δt-dependent term of its own
        "shifting.enabled=false".into(),
        "analysis=None".into(),
        "ppe.rtol=1e-10".into(),
        "time.projection=StepEnd".into(),
        format!("time.viscous_step={viscous_step}"),
        format!("time.fixed_dt=Some({dt:e})"),
    ] {
        c = c.with_override(&o).unwrap();
    }
    c.validate("case").unwrap();
    let mut sim = Simulation::new(c).unwrap();
    let a0 = mode_amplitude(&sim);
    for _ in 0..steps {
        sim.step(dt).unwrap();
    }
    mode_amplitude(&sim) / a0
}

/// Differences A(Δt/2ˡ) − A(Δt/2ˡ⁺¹) over the same interval, l < levels − 1.
fn differences(viscous_step: &str, n: usize, dt: f64, steps: usize, levels: u32) -> Vec<f64> {
    let a: Vec<f64> = (0..levels)
        .map(|l| amplitude(viscous_step, n, dt / f64::from(1 << l), steps << l))
        .collect();
    let d: Vec<f64> = a.windows(2).map(|w| w[0] - w[1]).collect();
    println!("{viscous_step}, {n} per L, Δt {dt:e}: A(T)/A(0) = {a:.8?}, differences {d:?}");
    d
}

#[test]
fn midpoint_viscous_step_removes_the_first_order_viscous_error() {
    let (nu, k) = (0.1, 2.0 * std::f64::consts::PI);
    let lambda = 2.0 * nu * k * k;
    // Δt at the viscous limit 0.125 h²/ν (h = 1.3 Δx), T = 24 steps of it
    let (dt, steps) = (8e-3, 24);
    let t = steps as f64 * dt;
    let predicted = lambda * lambda * dt * t / 4.0 * (-lambda * t).exp();
    let euler = differences("Euler", 16, dt, steps, 3);
    let mid = differences("Midpoint", 16, dt, steps, 3);
    let order = (euler[0] / euler[1]).log2();
    println!(
        "Euler: first difference {:.4e}, predicted {predicted:.4e}, observed order {order:.3}",
        -euler[0]
    );
    // explicit Euler: first order, its error the ODE's within the lattice's
    // Laplacian error on the mode at 16 per L (measured +6.9 %, order 1.002)
    assert!((order - 1.0).abs() < 0.1, "Euler order {order}");
    assert!(
        (-euler[0] / predicted - 1.0).abs() < 0.15,
        "Euler {euler:?}"
    );
    // the midpoint rule leaves a remainder far below Euler's (measured 0.052)
    let r16 = mid[0] / euler[0];
    assert!(r16.abs() < 0.1, "Midpoint/Euler at 16 per L: {r16}");
    // and that remainder is not the viscous term's: at the same λΔt/(kh)²
    // (Δt/4 at twice the resolution) it falls like the approximate
    // projection's O(Δt (kh)²), to 0.17 of its ratio (Euler's ratio is fixed)
    let euler32 = differences("Euler", 32, dt / 4.0, 4 * steps, 2);
    let mid32 = differences("Midpoint", 32, dt / 4.0, 4 * steps, 2);
    let r32 = mid32[0] / euler32[0];
    println!("Midpoint/Euler difference ratio: {r16:.4} at 16 per L, {r32:.4} at 32");
    assert!(r32.abs() < 0.35 * r16.abs(), "{r32} against {r16}");
}
