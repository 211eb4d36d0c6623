//! `ppe.passes`: the projection is approximate (the PPE's Laplacian is not
//! the divergence of the SPH gradient), so one pass leaves part of the
//! particle-scale divergence of a disordered particle set; each further
//! pass removes more of it. Measured on a jittered Taylor–Green vortex: the
//! SPH divergence of uⁿ⁺¹ at rⁿ⁺¹ after one step, against the passes per
//! step, and the velocity change the correction makes to remove it
//! (docs/projection-and-ppe.md#the-projection-is-approximate and
//! docs/projection-and-ppe.md#more-projections-per-step-ppepasses).
use isph_driver::{config::Case, Simulation};

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// One step of the jittered Taylor–Green vortex at `resolution`² with a
/// fixed step `dt` and `passes` projections.
struct Leftover {
    /// rms divergence ×Δt (the volume strain per step) before the step
    before: f64,
    /// the same after the step
    after: f64,
    /// rms velocity change over the step (the correction's kick: the
    /// physical change is O(Δt) and negligible at these steps)
    kick: f64,
}

fn leftover(resolution: u32, dt: f64, passes: u32) -> Leftover {
    let text = include_str!("../../../cases/taylor_green/case.ron");
    let mut c = Case::from_ron(text, "case").unwrap();
    for o in [
        format!("resolution={resolution}"),
        "initial_jitter=0.15".into(),
        "shifting.enabled=false".into(),
        "ppe.rtol=1e-10".into(),
        "ppe.reuse_preconditioner=1".into(),
        "time.projection=StepStart".into(),
        format!("time.fixed_dt=Some({dt:e})"),
        format!("ppe.passes={passes}"),
    ] {
        c = c.with_override(&o).unwrap();
    }
    c.validate("case").unwrap();
    let mut sim = Simulation::new(c).unwrap();
    let dt = sim.next_dt();
    let before = rms(&sim.velocity_divergence().unwrap()) * dt;
    let v0 = sim.all_particles().vel.clone();
    sim.step(dt).unwrap();
    let after = rms(&sim.velocity_divergence().unwrap()) * dt;
    let dv: Vec<f64> = {
        let ps = sim.all_particles();
        assert_eq!(ps.vel.len(), v0.len(), "a periodic box keeps its particles");
        ps.vel
            .iter()
            .zip(&v0)
            .map(|(v, o)| (*v - *o).length())
            .collect()
    };
    Leftover {
        before,
        after,
        kick: rms(&dv),
    }
}

#[test]
fn further_passes_remove_more_of_the_particle_scale_divergence() {
    // a step short enough that the move adds no divergence of its own
    let dt = 1e-6;
    let l1 = leftover(32, dt, 1);
    let (d0, d1) = (l1.before, l1.after);
    let d2 = leftover(32, dt, 2).after;
    let d4 = leftover(32, dt, 4).after;
    println!(
        "per-step strain rms: before {d0:.4e}; after 1 pass {d1:.4e} ({:.3}), 2 {d2:.4e} ({:.3}), \
         4 {d4:.4e} ({:.3})",
        d1 / d0,
        d2 / d0,
        d4 / d0
    );
    // one pass removes some of it, but not all (the approximate projection)
    assert!(d1 < 0.95 * d0, "one pass: {d1:.3e} against {d0:.3e}");
    assert!(
        d1 > 0.2 * d0,
        "one pass left only {:.3} of the divergence",
        d1 / d0
    );
    // each further pass removes a measurable part of what is left (a pass
    // that did nothing would leave d2 = d1 to rounding)
    assert!(d2 < 0.95 * d1, "two passes: {d2:.3e} against one: {d1:.3e}");
    assert!(
        d4 < 0.95 * d2,
        "four passes: {d4:.3e} against two: {d2:.3e}"
    );
}

#[test]
fn the_correction_kick_is_independent_of_dt_first_order_in_dx_and_grows_with_passes() {
    let short = leftover(32, 1e-6, 1);
    let long = leftover(32, 1e-3, 1);
    let fine = leftover(64, 1e-6, 1);
    let four = leftover(32, 1e-6, 4);
    let order = (short.kick / fine.kick).log2();
    println!(
        "kick rms (U = 1): n 32 dt 1e-6 {:.4e}, dt 1e-3 {:.4e}; n 64 {:.4e} (order {order:.2}); \
         n 32, 4 passes {:.4e}; strain before n 32 / 64: {:.3e} / {:.3e}",
        short.kick, long.kick, fine.kick, four.kick, short.before, fine.before
    );
    // the divergence the correction removes is the SPH divergence of a smooth
    // field on disordered particles, a geometric error: the velocity change
    // that removes a part of it does not depend on Δt (measured 3.5 % apart
    // over a factor 1000 in Δt, the difference being the O(Δt) physics and
    // the strain the move adds at 1e-3)
    let rel = (long.kick / short.kick - 1.0).abs();
    assert!(
        rel < 0.1,
        "kick changes by {rel:.3} between Δt 1e-6 and 1e-3"
    );
    // ... and at a fixed relative disorder it falls as Δx (measured order 1.09)
    assert!(
        (0.8..1.4).contains(&order),
        "kick order in Δx {order:.2}, expected first order"
    );
    // the relative disorder, and with it the strain per step, does not
    // fall with n (the disorder floor of
    // docs/kernels-and-operators.md#the-divergence-of-a-solenoidal-field-on-disordered-particles):
    // measured 5 % apart
    let floor = (fine.before / short.before - 1.0).abs();
    assert!(floor < 0.15, "strain changes by {floor:.3} from n 32 to 64");
    // each pass adds its own kick: four passes move the particles' velocity
    // 2.4 times as much as one (measured), for a quarter of the divergence
    assert!(
        four.kick > 1.8 * short.kick,
        "four passes kick {:.3e} against one {:.3e}",
        four.kick,
        short.kick
    );
}
