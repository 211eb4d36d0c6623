//! Moving bodies: the step is Galilean invariant, so a body moving at
//! constant velocity through a fluid is the same scene as the body fixed in
//! the fluid moving the other way.

use glam::DVec2;
use isph_driver::{Case, Simulation};

/// A circle in a doubly periodic box, Re 20, a developed start-up field.
fn case(moving: bool, projection: &str) -> Case {
    let motion = if moving {
        "motion: Some((velocity: (-1.0, 0.0)))"
    } else {
        "motion: None"
    };
    let text = format!(
        r#"Case(
    name: "galilean",
    reynolds: 20.0,
    resolution: 8,
    t_end: 1.0,
    domain: (lo: (0.0, 0.0), hi: (8.0, 4.0), periodic: (true, true)),
    bodies: [(shape: Circle(0.5), centre: (4.0, 2.0), {motion})],
    initial: Uniform((1.0, 0.0)),
    driving: Constant((0.02, 0.0)),
    kernel: (kind: WendlandC2, h_over_dx: 1.5, eta2: 1e-4),
    time: (cfl: 0.2, viscous: 0.125, projection: {projection}),
    ppe: (solver: PcgAmg, rtol: 1e-12, max_iter: 500, reuse_preconditioner: 1, density_relaxation: 0.05),
    shifting: (enabled: true, c: 0.04, c_fvpm: 1e-4, local_speed: Reference),
    analysis: None,
    output: (series_every: 10, sort_every: 0),
)"#
    );
    Case::from_ron(&text, "galilean.ron").unwrap()
}

struct Diff {
    pos: f64,
    vel: f64,
    p: f64,
    force: f64,
    force_pairs: f64,
}

/// One step of the fixed scene from its developed state `s`, and one of the
/// moving scene from `s` seen from a frame moving at −U (velocities − U,
/// the body at the same place at t = 0): the largest differences.
fn one_step(projection: &str) -> Diff {
    let dt = 0.02;
    let u = DVec2::new(1.0, 0.0);
    let mut dev = Simulation::new(case(false, projection)).unwrap();
    for _ in 0..15 {
        dev.step(dt).unwrap();
    }
    let s = dev.particles().clone();
    let mut a = Simulation::new(case(false, projection)).unwrap();
    a.restore(s.clone(), 0.0, 0, a.driving().copied());
    let mut b = Simulation::new(case(true, projection)).unwrap();
    let mut sb = s;
    sb.vel.iter_mut().for_each(|v| *v -= u);
    b.restore(sb, 0.0, 0, b.driving().copied());
    a.step(dt).unwrap();
    b.step(dt).unwrap();
    let (pa, pb) = (a.particles(), b.particles());
    let dom = *a.domain();
    let max = |f: &dyn Fn(usize) -> f64| (0..pa.len()).map(f).fold(0.0, f64::max);
    let p_scale = max(&|i| pa.p[i].abs());
    let (fa, fb) = (a.body_forces()[0].total(), b.body_forces()[0].total());
    let (ga, gb) = (
        a.body_forces_pairs()[0].total(),
        b.body_forces_pairs()[0].total(),
    );
    assert_eq!(pa.id, pb.id, "same particles in the same order");
    Diff {
        pos: max(&|i| dom.min_image(pb.pos[i] - (pa.pos[i] - u * dt)).length()),
        vel: max(&|i| (pb.vel[i] - (pa.vel[i] - u)).length()),
        p: max(&|i| (pb.p[i] - pa.p[i]).abs()) / p_scale,
        force: (fb - fa).length() / fa.length(),
        force_pairs: (gb - ga).length() / ga.length(),
    }
}

/// Tolerance: the PPE is solved to rtol 1e-12 and every other operation of
/// the step is the same arithmetic on velocities differing by U, so the two
/// frames agree to round-off amplified by the solve (measured ≤ 2e-14;
/// 1e-10 is far above that and far below the 1e-3–1e-2 that a
/// frame-dependent term produces: 6e-3 in the positions before the images
/// followed the body through the shifting's refresh).
#[test]
fn one_step_is_galilean_invariant() {
    for projection in ["StepStart", "StepEnd"] {
        let d = one_step(projection);
        eprintln!(
            "{projection}: pos {:.2e} vel {:.2e} p {:.2e} force {:.2e} pairs {:.2e}",
            d.pos, d.vel, d.p, d.force, d.force_pairs
        );
        for (what, diff) in [
            ("positions", d.pos),
            ("velocities", d.vel),
            ("pressures", d.p),
            ("surface forces", d.force),
            ("pair forces", d.force_pairs),
        ] {
            assert!(diff < 1e-10, "{projection}: {what} differ by {diff:e}");
        }
    }
}
