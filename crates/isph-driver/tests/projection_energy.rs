//! The projection's energy error on the inviscid Taylor–Green vortex (a
//! steady Euler solution, so every change of its kinetic energy is error).
//!
//! `ProjectionAt::StepStart` removes, every step, the divergent velocity
//! `Δt ∇p/ρ` that the move created, with its energy: the predicted loss is
//! `Δt² Σ m |∇p/ρ|² / 2` a step, `ΔE/E = Δt² U² k² / 2` for the mode
//! (`|∇p|² = U⁴k²/4` and `E = M U²/4` on average). `StepEnd` does no work
//! to second order. See `config::ProjectionAt` and
//! docs/time-stepping.md#where-the-projection-is-imposed-timeprojection.
mod common;

use common::mode_amplitude;
use isph_driver::{config::Case, Simulation};

use std::f64::consts::PI;

/// (Δt of the steps, relative change of the kinetic energy and of the mode
/// amplitude over `steps` steps)
fn energy_change(projection: &str, n: usize, steps: usize) -> (f64, f64, f64) {
    energy_change_with(projection, n, steps, &[])
}

/// [`energy_change`] with further overrides of the case.
fn energy_change_with(projection: &str, n: usize, steps: usize, extra: &[&str]) -> (f64, f64, f64) {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let mut c = Case::from_ron(text, "case").unwrap();
    let base = [
        format!("resolution={n}"),
        "reynolds=1e8".into(),
        "initial_jitter=0.0".into(),
        format!("time.projection={projection}"),
    ];
    for o in base.iter().map(String::as_str).chain(extra.iter().copied()) {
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

/// The same with walls: the vortex rows between y = L/4 and 3L/4, where the
/// mode's normal velocity vanishes, bounded by no-slip image walls (periodic
/// in x). The images and their pressures take part in the end-of-step
/// projection at the predicted positions. The no-slip images under an
/// inviscid slip flow dissipate energy of their own, independent of Δt, so
/// the test compares the same time interval at two time steps: only a
/// first-order error changes when Δt halves.
#[test]
fn step_end_projection_with_walls_does_no_first_order_work() {
    let walls = [
        "domain=(lo: (0.0, 0.25), hi: (1.0, 0.75), periodic: (true, false))",
        "walls=[(point: (0.0, 0.25), normal: (0.0, 1.0)), (point: (0.0, 0.75), normal: (0.0, -1.0))]",
        "analysis=None",
    ];
    let run = |projection: &str, cfl: &str, steps: usize| {
        let mut o = walls.to_vec();
        o.push(cfl);
        energy_change_with(projection, 64, steps, &o)
    };
    let (dt, s2, _) = run("StepStart", "time.cfl=0.2", 16);
    let (_, s1, _) = run("StepStart", "time.cfl=0.1", 32);
    let (_, e2, _) = run("StepEnd", "time.cfl=0.2", 16);
    let (_, e1, _) = run("StepEnd", "time.cfl=0.1", 32);
    let k = 2.0 * PI;
    // the first-order loss of the 16 steps of Δt; half of it at Δt/2
    let predicted = -16.0 * dt * dt * k * k / 2.0;
    println!(
        "walls, 64 per L, 16 steps of {dt:.4e} and 32 of half: ΔE/E StepStart {s2:.4e} / {s1:.4e}, \
         StepEnd {e2:.4e} / {e1:.4e}; first-order loss predicted {predicted:.4e} / {:.4e}",
        0.5 * predicted
    );
    // StepStart: halving Δt recovers half the predicted first-order loss
    // (measured 0.84 of it: the prediction takes the exact mode everywhere,
    // the wall layers carry less of it)
    let d_start = s2 - s1;
    assert!(
        (d_start / (0.5 * predicted) - 1.0).abs() < 0.3,
        "StepStart ΔE/E {s2:e} at Δt, {s1:e} at Δt/2"
    );
    // StepEnd: no first-order part; the change with Δt is measured at
    // 0.07 of StepStart's (second-order remainder)
    assert!(
        (e2 - e1).abs() < 0.15 * d_start.abs(),
        "StepEnd ΔE/E {e2:e} at Δt, {e1:e} at Δt/2"
    );
}
