use super::*;

const TG: &str = include_str!("../../../../cases/taylor_green/case.ron");
const POIS: &str = include_str!("../../../../cases/poiseuille/case.ron");
const RDF: &str = include_str!("../../../../cases/channel_rdf/case.ron");

fn tg() -> Case {
    Case::from_ron(TG, "tg.ron").unwrap()
}

#[test]
fn bundled_cases_parse_and_validate() {
    for (name, text) in [("tg", TG), ("pois", POIS), ("rdf", RDF)] {
        let c = Case::from_ron(text, name).unwrap();
        c.validate(name).unwrap();
    }
}

#[test]
fn unknown_field_names_file_line_col_and_accepted_fields() {
    let text = TG.replace("t_end: 1.0,", "t_end: 1.0,\n    reynold: 5.0,");
    let e = Case::from_ron(&text, "cases/x.ron")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("cases/x.ron:"), "{e}");
    assert!(e.contains("reynold"), "{e}");
    assert!(e.contains("reynolds"), "accepted fields listed: {e}");
    let ConfigError::Syntax { line, .. } = Case::from_ron(&text, "x").unwrap_err() else {
        panic!()
    };
    let expect = text.lines().position(|l| l.contains("reynold:")).unwrap() + 1;
    assert_eq!(line, expect);
}

#[test]
fn wrong_type_is_a_syntax_error_with_position() {
    let text = TG.replace("resolution: 50,", "resolution: \"fifty\",");
    let e = Case::from_ron(&text, "x.ron").unwrap_err().to_string();
    assert!(
        e.starts_with("x.ron:6:") && e.contains("integer") && e.contains("field `resolution`"),
        "{e}"
    );
}

#[test]
fn overrides_top_level_nested_enum_and_lists() {
    let c = tg().with_override("reynolds=400").unwrap();
    assert_eq!(c.reynolds, 400.0);
    let c = c.with_override("resolution=64").unwrap();
    assert_eq!(c.resolution, 64);
    let c = c.with_override("kernel.kind=QuinticSpline").unwrap();
    assert_eq!(c.kernel.kind, isph_kernels::KernelChoice::QuinticSpline);
    let c = c.with_override("time.fixed_dt=1e-3").unwrap();
    assert_eq!(c.time.fixed_dt, Some(1e-3));
    let c = c.with_override("ppe.solver=Cholesky").unwrap();
    assert_eq!(c.ppe.solver, PpeSolverConfig::Cholesky);
    let p = Case::from_ron(POIS, "p")
        .unwrap()
        .with_override("analysis.times=[0.1, 0.2]")
        .unwrap();
    assert_eq!(
        p.analysis,
        Analysis::Poiseuille {
            times: vec![0.1, 0.2]
        }
    );
    let p = p.with_override("walls.1.velocity=(1.0, 0.0)").unwrap();
    assert_eq!(p.walls[1].velocity, [1.0, 0.0]);
    let r = Case::from_ron(RDF, "r")
        .unwrap()
        .with_override("driving.gamma=0.05")
        .unwrap();
    assert!(matches!(r.driving, Driving::Relaxed(RelaxedConfig { gamma, .. }) if gamma == 0.05));
}

#[test]
fn override_errors_name_the_path() {
    let e = tg()
        .with_override("kernel.hdx=1.2")
        .unwrap_err()
        .to_string();
    assert!(e.contains("kernel.hdx") && e.contains("h_over_dx"), "{e}");
    let e = tg().with_override("nonsense=1").unwrap_err().to_string();
    assert!(e.contains("no field `nonsense`"), "{e}");
    let e = tg().with_override("reynolds").unwrap_err().to_string();
    assert!(e.contains("PATH=VALUE"), "{e}");
    let e = tg()
        .with_override("resolution=\"x\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("wrong type"), "{e}");
    let e = tg().with_override("reynolds=inf").unwrap_err().to_string();
    assert!(e.contains("reynolds"), "{e}");
}

#[test]
fn unphysical_values_are_rejected_by_name() {
    let cases = [
        ("reynolds=0.0", "reynolds"),
        ("reynolds=-5.0", "reynolds"),
        ("resolution=1", "resolution"),
        ("resolution=100000", "resolution"),
        ("t_end=0.0", "t_end"),
        ("kernel.h_over_dx=9.0", "kernel.h_over_dx"),
        ("time.cfl=5.0", "time.cfl"),
        ("time.fixed_dt=1.0", "time.fixed_dt"),
        ("ppe.rtol=2.0", "ppe.rtol"),
        ("ppe.max_iter=0", "ppe.max_iter"),
        ("ppe.passes=0", "ppe.passes"),
        ("ppe.passes=17", "ppe.passes"),
        ("domain.hi=(0.05, 1.0)", "domain"),
        ("domain.hi=(-1.0, 1.0)", "domain"),
        ("density=0.0", "density"),
    ];
    for (o, field) in cases {
        let c = tg().with_override(o).unwrap();
        let e = c.validate("tg.ron").unwrap_err().to_string();
        assert!(e.contains(&format!("`{field}`")), "{o}: {e}");
    }
    let c = tg()
        .with_override("time.fixed_dt=1.0")
        .unwrap()
        .with_override("time.allow_unstable=true")
        .unwrap();
    c.validate("tg.ron").unwrap();
}

#[test]
fn density_relaxation_time_gives_a_per_step_fraction_proportional_to_dt() {
    let mut ppe = PpeConfig {
        density_relaxation: 0.05,
        ..PpeConfig::default()
    };
    // per-step form: the same γ whatever Δt
    assert_eq!(ppe.relaxation_for_step(0.01), 0.05);
    assert_eq!(ppe.relaxation_for_step(0.02), 0.05);
    ppe.density_relaxation = 0.0;
    ppe.density_relaxation_time = Some(0.5);
    // time form: γ = Δt/τ, so γ/Δt (the relaxation rate) is 1/τ for every Δt
    assert_eq!(ppe.relaxation_for_step(0.025), 0.05);
    assert_eq!(ppe.relaxation_for_step(0.0125), 0.025);
    // a step longer than τ relaxes fully, never overshoots
    assert_eq!(ppe.relaxation_for_step(2.0), 1.0);
    let c = tg()
        .with_override("ppe.density_relaxation_time=Some(0.5)")
        .unwrap();
    c.validate("tg").unwrap();
}

#[test]
fn a_case_built_in_code_equals_the_minimal_ron_file() {
    let ron = r#"Case(name: "c", reynolds: 40.0, resolution: 12, t_end: 2.0,
        domain: (lo: (0.0, -1.0), hi: (3.0, 1.0), periodic: (true, false)))"#;
    let domain = DomainConfig {
        lo: [0.0, -1.0],
        hi: [3.0, 1.0],
        periodic: (true, false),
    };
    assert_eq!(
        Case::new("c", domain, 40.0, 12, 2.0),
        Case::from_ron(ron, "c.ron").unwrap()
    );
}
