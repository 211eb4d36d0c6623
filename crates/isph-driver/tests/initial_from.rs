//! `initial_from`: a run started from another run of the same scene at
//! another resolution (grid sequencing): the state carried over, its
//! accuracy, open buffers, and the errors for a wrong source.
use isph_driver::{config::Case, run::RunError, Runner};
use std::f64::consts::PI;
use std::path::PathBuf;

const TG: &str = include_str!("../../../cases/taylor_green/case.ron");
const OPEN: &str = include_str!("../../../cases/open_channel/case.ron");

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isph-from-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn case(text: &str, sets: &[String]) -> Case {
    let mut c = Case::from_ron(text, "case").unwrap();
    for s in sets {
        c = c.with_override(s).unwrap();
    }
    c.validate("case").unwrap();
    c
}

/// rms of |u − u_TG(t)| over the particles, relative to the rms of u_TG(t)
/// (Taylor–Green at Re = 100 in the unit box, U = 1).
fn tg_error(pos: &[glam::DVec2], vel: &[glam::DVec2], t: f64) -> f64 {
    let decay = (-8.0 * PI * PI * t / 100.0).exp();
    let (mut e, mut r) = (0.0, 0.0);
    for (p, v) in pos.iter().zip(vel) {
        let (x, y) = (2.0 * PI * p.x, 2.0 * PI * p.y);
        let u = glam::DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos()) * decay;
        e += (*v - u).length_squared();
        r += u.length_squared();
    }
    (e / r).sqrt()
}

#[test]
fn a_fine_run_starts_from_a_coarse_one_at_its_time_and_accuracy() {
    let coarse_dir = scratch("tg-coarse");
    let coarse = case(TG, &["resolution=32".into(), "t_end=0.1".into()]);
    let r = Runner::new(coarse, &coarse_dir).unwrap();
    r.run(&mut isph_driver::run::Quiet, None).unwrap().unwrap();
    let (_, ck) = isph_io::latest_checkpoint_loaded(&coarse_dir).unwrap();
    let e_coarse = tg_error(&ck.particles.pos, &ck.particles.vel, ck.time);

    let fine_dir = scratch("tg-fine");
    let fine = case(
        TG,
        &[
            "resolution=64".into(),
            "t_end=0.15".into(),
            format!("initial_from=Some(\"{}\")", coarse_dir.display()),
        ],
    );
    let r = Runner::new(fine, &fine_dir).unwrap();
    assert_eq!(r.sim.time(), ck.time, "the clock is taken over");
    assert_eq!(r.sim.particles().len(), 64 * 64);
    let ps = &r.sim.particles();
    let e_start = tg_error(&ps.pos, &ps.vel, r.sim.time());
    let ke_ratio = r.sim.kinetic_energy() / (0.25 * (-16.0 * PI * PI * ck.time / 100.0).exp());
    println!(
        "TG 32² → 64² at t = {:.4}: coarse error {e_coarse:.3e}, fine start {e_start:.3e}, \
         kinetic energy / exact {ke_ratio:.5}",
        ck.time
    );
    // the start carries the coarse run's error plus the interpolation's
    // (quadratic MLS at 32² points: 4e-4 on a sinusoid of this wavenumber in
    // the operator test); measured 5.75e-3 against 5.86e-3
    assert!(
        e_start < e_coarse + 1e-3,
        "fine start {e_start:.3e} against coarse {e_coarse:.3e}"
    );
    // a linear fit would lose ≈ 6 % of the energy to its smoothing (measured
    // 0.938); the quadratic keeps it to 0.2 % (measured 0.998)
    assert!(
        (ke_ratio - 1.0).abs() < 0.005,
        "kinetic energy ratio {ke_ratio}"
    );
    // the resolved configuration names the checkpoint it started from
    let resolved = std::fs::read_to_string(fine_dir.join("case.resolved.ron")).unwrap();
    assert!(resolved.contains("initial_from") && resolved.contains("checkpoint_"));
    let s = r.run(&mut isph_driver::run::Quiet, None).unwrap().unwrap();
    assert!((s.time - 0.15).abs() < 1e-9);
    // summary.json states where the run started and what that start cost
    let sf = s
        .started_from
        .as_ref()
        .expect("started_from in the summary");
    assert_eq!(sf.time, ck.time);
    assert!(sf.checkpoint.contains("checkpoint_") && sf.source_wall_seconds > 0.0);
    let (_, fin) = isph_io::latest_checkpoint_loaded(&fine_dir).unwrap();
    let e_end = tg_error(&fin.particles.pos, &fin.particles.vel, fin.time);
    println!(
        "  after {} steps to t = {:.4}: error {e_end:.3e}",
        s.steps, fin.time
    );
    // the finer run sheds the coarse run's error (measured 5.75e-3 → 1.70e-3
    // in 13 steps); a restart transient (the interpolated field is not
    // discretely solenoidal on the new particles) that grew would show here
    assert!(
        e_end < e_start,
        "error grew from {e_start:.3e} to {e_end:.3e}"
    );
    let _ = std::fs::remove_dir_all(&coarse_dir);
    let _ = std::fs::remove_dir_all(&fine_dir);
}

#[test]
fn an_open_channel_starts_from_a_coarser_one_buffers_included() {
    let coarse_dir = scratch("open-coarse");
    // statistics from the start (the case's transient 2.0 lies after t_end)
    let coarse = case(OPEN, &["t_end=0.6".into(), "analysis.transient=0.0".into()]);
    let res = coarse.resolution;
    let r = Runner::new(coarse, &coarse_dir).unwrap();
    r.run(&mut isph_driver::run::Quiet, None).unwrap().unwrap();
    let (_, ck) = isph_io::latest_checkpoint_loaded(&coarse_dir).unwrap();
    // Poiseuille u = 4y(1 − y) (peak 1, H = 1): the channel is started on it
    // and stays on it to the PPE and smoothing errors
    let profile_error =
        |pos: &[glam::DVec2], vel: &[glam::DVec2], kind: Option<&[isph_core::ParticleKind]>| {
            let (mut e, mut r) = (0.0, 0.0);
            for (i, (p, v)) in pos.iter().zip(vel).enumerate() {
                if kind.is_some_and(|k| k[i] != isph_core::ParticleKind::Fluid) {
                    continue;
                }
                let u = 4.0 * p.y * (1.0 - p.y);
                e += (v.x - u).powi(2) + v.y.powi(2);
                r += u * u;
            }
            (e / r).sqrt()
        };
    let e_coarse = profile_error(
        &ck.particles.pos,
        &ck.particles.vel,
        Some(&ck.particles.kind),
    );
    let fine_dir = scratch("open-fine");
    let fine = case(
        OPEN,
        &[
            format!("resolution={}", 2 * res),
            "t_end=0.7".into(),
            "analysis.transient=0.0".into(),
            format!("initial_from=Some(\"{}\")", coarse_dir.display()),
        ],
    );
    let r = Runner::new(fine, &fine_dir).unwrap();
    let e_fine = profile_error(&r.sim.particles().pos, &r.sim.particles().vel, None);
    let buffers_moving = r
        .sim
        .buffers()
        .unwrap()
        .vel
        .iter()
        .filter(|v| v.x > 0.0)
        .count();
    println!(
        "open channel {res} → {}: profile error {e_coarse:.3e} → {e_fine:.3e}; {} of {} buffer particles moving",
        2 * res,
        buffers_moving,
        r.sim.buffers().unwrap().len()
    );
    // the quadratic fit is exact for the parabola, at the walls' one-sided
    // supports too: the start carries the coarse run's deviation from it and
    // nothing more
    assert!(
        e_fine < e_coarse + 1e-4,
        "profile error {e_coarse:.3e} → {e_fine:.3e}"
    );
    // the buffers are part of the start: every inlet and outlet particle
    // of a developed channel moves downstream
    assert_eq!(buffers_moving, r.sim.buffers().unwrap().len());
    r.run(&mut isph_driver::run::Quiet, None).unwrap().unwrap();
    let _ = std::fs::remove_dir_all(&coarse_dir);
    let _ = std::fs::remove_dir_all(&fine_dir);
}

/// A finished Taylor–Green run at 16² to t = 0.02, to start others from.
fn short_tg_run(name: &str) -> PathBuf {
    let dir = scratch(name);
    let c = case(TG, &["resolution=16".into(), "t_end=0.02".into()]);
    Runner::new(c, &dir)
        .unwrap()
        .run(&mut isph_driver::run::Quiet, None)
        .unwrap()
        .unwrap();
    dir
}

#[test]
fn a_wrong_source_is_a_setup_error_that_names_initial_from() {
    let coarse_dir = short_tg_run("tg-src");
    let from = format!("initial_from=Some(\"{}\")", coarse_dir.display());
    let base: [String; 0] = [];
    let expect_setup = |sets: Vec<String>, needle: &str| {
        let out = scratch("tg-bad");
        let c = case(TG, &sets);
        match Runner::new(c, &out) {
            Err(e @ RunError::Setup(_)) => {
                let m = e.to_string();
                assert!(m.contains("initial_from") && m.contains(needle), "{m}");
                assert!(!out.exists(), "a setup error leaves no output directory");
            }
            Err(e) => panic!("expected a setup error, got {e}"),
            Ok(_) => panic!("expected a setup error for {sets:?}"),
        }
    };
    let with = |extra: &[&str]| {
        let mut v: Vec<String> = base.to_vec();
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    expect_setup(
        with(&["initial_from=Some(\"/nonexistent/run\")"]),
        "no such directory",
    );
    expect_setup(with(&[&from, "domain.hi=(2.0, 1.0)"]), "another domain");
    expect_setup(with(&[&from, "t_end=0.01"]), "t_end");
    // and the configuration itself: an empty path
    let c = Case::from_ron(TG, "case")
        .unwrap()
        .with_override("initial_from=Some(\" \")")
        .unwrap();
    let e = c.validate("case").unwrap_err().to_string();
    assert!(e.contains("initial_from"), "{e}");
    let _ = std::fs::remove_dir_all(&coarse_dir);
}

#[test]
fn isph_check_loads_and_checks_the_run_it_would_start_from() {
    let coarse_dir = short_tg_run("tg-check-src");
    let tg = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../cases/taylor_green/case.ron"
    );
    let check = |sets: &[String]| {
        let mut a = vec!["check".to_string(), tg.to_string()];
        for s in sets {
            a.push("--set".into());
            a.push(s.clone());
        }
        std::process::Command::new(env!("CARGO_BIN_EXE_isph"))
            .args(&a)
            .output()
            .unwrap()
    };
    let from = format!("initial_from=Some(\"{}\")", coarse_dir.display());
    let ok = check(&["resolution=32".into(), from.clone()]);
    let out = String::from_utf8_lossy(&ok.stdout);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(out.contains("// starts at t = 0.02"), "{out}");
    let bad = check(&[from, "domain.hi=(2.0, 1.0)".into()]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(2));
    assert!(
        err.contains("initial_from") && err.contains("another domain"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&coarse_dir);
}

const RDF: &str = include_str!("../../../cases/channel_rdf/case.ron");

#[test]
fn the_driving_force_state_is_taken_over_only_for_the_same_forcing() {
    let src = scratch("rdf-src");
    let c = case(RDF, &["resolution=20".into(), "t_end=0.3".into()]);
    Runner::new(c, &src)
        .unwrap()
        .run(&mut isph_driver::run::Quiet, None)
        .unwrap()
        .unwrap();
    let from = format!("initial_from=Some(\"{}\")", src.display());
    let out = scratch("rdf-fine");
    // same Re and forcing: the relaxed controller continues where it was
    let same = case(RDF, &["t_end=0.4".into(), from.clone()]);
    let r = Runner::new(same, &out).unwrap();
    let (_, ck) = isph_io::latest_checkpoint_loaded(&src).unwrap();
    let st: serde_json::Value = serde_json::from_str(&ck.controller_state).unwrap();
    let carried = serde_json::to_value(r.sim.driving()).unwrap();
    assert_eq!(
        carried, st["driving"],
        "the controller state is carried over"
    );
    let fresh = isph_driver::Simulation::new(case(RDF, &[]))
        .unwrap()
        .driving()
        .copied();
    assert_ne!(
        r.sim.driving().copied(),
        fresh,
        "the controller moved during the source run"
    );
    drop(r);
    let _ = std::fs::remove_dir_all(&out);
    // another Reynolds number (a continuation): this case's own forcing
    let other = case(RDF, &["t_end=0.4".into(), "reynolds=2.0".into(), from]);
    let own = isph_driver::Simulation::new(case(RDF, &["reynolds=2.0".into()]))
        .unwrap()
        .driving()
        .copied();
    let r = Runner::new(other, &out).unwrap();
    assert_eq!(r.sim.driving().copied(), own);
    drop(r);
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&src);
}
