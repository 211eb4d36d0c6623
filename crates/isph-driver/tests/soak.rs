//! Soak: a channel with an inlet, an outlet and a body run for 3000 steps
//! with checkpoints and snapshots, stopped and resumed half-way; the
//! particles and the mass that entered and left balance the final state
//! exactly, and nothing is NaN.
use isph_core::ParticleKind;
use isph_driver::config::Case;
use isph_driver::{run, RunOptions, Simulation, Status};

/// A square body (side D = 1) in a channel 3D high and 8D long, parabolic
/// inflow ramped over 2 D/U, Re 50 on U_max and D, 10 particles per D:
/// the set-up of `cases/square_cylinder` at a quarter of its size.
const CASE: &str = r#"Case(
    name: "soak",
    reynolds: 50.0,
    resolution: 10,
    t_end: 1000.0,
    domain: (lo: (0.0, 0.0), hi: (8.0, 3.0), periodic: (false, false)),
    walls: [
        (point: (0.0, 0.0), normal: (0.0, 1.0)),
        (point: (0.0, 3.0), normal: (0.0, -1.0)),
    ],
    bodies: [(shape: Square(1.0), centre: (2.5, 1.5))],
    open: Some((inflow: Parabolic(1.0), ramp_time: 2.0, outlet: Orlanski(1.0), flux_correction: true)),
    initial: Rest,
    driving: PoiseuillePeak(1.0),
    kernel: (kind: WendlandC2, h_over_dx: 1.5, eta2: 1e-4),
    time: (cfl: 0.2, viscous: 0.125, max_steps: Some(3000)),
    ppe: (solver: PcgAmg, rtol: 1e-6, max_iter: 500, reuse_preconditioner: 10, density_relaxation: 0.05),
    shifting: (enabled: true, c: 0.04, c_fvpm: 1e-4, local_speed: NeighbourMax),
    checks: (max_speed_factor: 20.0, body_penetration: Reflect),
    output: (series_every: 10, sort_every: 50, snapshot_every_steps: Some(250), checkpoint_every_steps: Some(500)),
)"#;

#[test]
fn open_channel_with_a_body_runs_3000_steps_through_a_resume_and_balances() {
    let dir = std::env::temp_dir().join(format!("isph-soak-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let case = Case::from_ron(CASE, "soak.ron").unwrap();
    case.validate("soak.ron").unwrap();
    let start = Simulation::new(case.clone())
        .unwrap()
        .all_particles()
        .into_owned();
    let count = |ps: &isph_core::Particles, kind: ParticleKind| {
        ps.kind.iter().filter(|k| **k == kind).count() as i64
    };
    let fluid_mass = |ps: &isph_core::Particles| {
        (0..ps.len())
            .filter(|&i| ps.kind[i] == ParticleKind::Fluid)
            .map(|i| ps.m[i])
            .sum::<f64>()
    };
    let opts = RunOptions {
        out: dir.clone(),
        stop_after_steps: Some(1500),
        ..Default::default()
    };
    let wall = std::time::Instant::now();
    assert!(run::run(case, &opts).unwrap().is_none());
    let (_, half) = isph_io::latest_checkpoint_loaded(&dir).unwrap();
    assert_eq!(half.step, 1500);
    let s = run::resume(
        &dir,
        &RunOptions {
            out: dir.clone(),
            ..Default::default()
        },
    )
    .unwrap()
    .unwrap();
    let seconds = wall.elapsed().as_secs_f64();
    assert_eq!(s.status, Status::Ok, "{:?}", s.reason);
    assert_eq!((s.steps, s.resumed_from_step), (3000, Some(1500)));

    let (_, end) = isph_io::latest_checkpoint_loaded(&dir).unwrap();
    assert_eq!(end.step, 3000);
    let ps = &end.particles;
    let state: serde_json::Value = serde_json::from_str(&end.controller_state).unwrap();
    let tot = &state["open_totals"];
    let n = |k: &str| {
        tot[k]
            .as_i64()
            .unwrap_or_else(|| panic!("open_totals.{k}: {tot}"))
    };
    let m = |k: &str| {
        tot[k]
            .as_f64()
            .unwrap_or_else(|| panic!("open_totals.{k}: {tot}"))
    };

    // fluid: what entered from the inlet and came back through the outlet,
    // less what left through the outlet; the buffers: what was created
    // upstream and deleted downstream
    let fluid0 = count(&start, ParticleKind::Fluid);
    let fluid = count(ps, ParticleKind::Fluid);
    let fluid_balance = fluid0 + n("entered") + n("returned") - n("left");
    let total_balance = start.len() as i64 + n("created") - n("deleted");
    let mass0 = fluid_mass(&start);
    let mass = fluid_mass(ps);
    let mass_balance = mass0 + m("mass_in") + m("mass_returned") - m("mass_out");
    let mass_error = (mass - mass_balance).abs() / mass;
    println!(
        "soak: {} steps to t = {:.3} ({} + resume + {}), {:.1} s in this profile",
        s.steps,
        s.time,
        half.step,
        s.steps - half.step,
        seconds
    );
    println!(
        "fluid particles: {fluid0} at the start, +{} entered, +{} returned, -{} left: {fluid_balance} expected, {fluid} found",
        n("entered"),
        n("returned"),
        n("left")
    );
    println!(
        "all particles (fluid and buffers): {} at the start, +{} created, -{} deleted: {total_balance} expected, {} found",
        start.len(),
        n("created"),
        n("deleted"),
        ps.len()
    );
    println!(
        "fluid mass: {mass0:.12} at the start, +{:.6} in, +{:.6} returned, -{:.6} out: {mass_balance:.12} expected, {mass:.12} found (relative {mass_error:.1e})",
        m("mass_in"),
        m("mass_returned"),
        m("mass_out")
    );
    // the channel was flushed more than once: the inflow is not a trickle
    assert!(n("left") > fluid0, "{tot}");
    assert_eq!(fluid, fluid_balance);
    assert_eq!(ps.len() as i64, total_balance);
    // sums of ~1e4 equal masses in another order: round-off ~1e-16 × count
    assert!(mass_error < 1e-11, "{mass_error:e}");

    // no NaN anywhere: particles, the series, the summary's metrics
    let finite = |v: &[glam::DVec2]| v.iter().all(|p| p.is_finite());
    assert!(finite(&ps.pos) && finite(&ps.vel));
    assert!(ps
        .p
        .iter()
        .chain(&ps.m)
        .chain(&ps.rho)
        .all(|x| x.is_finite()));
    let series = std::fs::read_to_string(dir.join("series.csv")).unwrap();
    assert_eq!(series.lines().count(), 1 + 300, "one row every 10 steps");
    assert!(!series.to_lowercase().contains("nan") && !series.contains("inf"));
    assert!(s.metrics.values().all(|v| v.is_finite()), "{:?}", s.metrics);

    // the snapshots: every 250 steps from 0, once each, across the resume
    let index = isph_io::SeriesIndex::read(&dir.join("soak.vtkhdf.series")).unwrap();
    let times: Vec<f64> = index.entries().iter().map(|e| e.time).collect();
    assert_eq!(times.len(), 13, "{times:?}");
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
    for k in (0..=3000).step_by(250) {
        assert!(
            dir.join(isph_io::snapshot_file_name(k)).exists(),
            "step {k}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
