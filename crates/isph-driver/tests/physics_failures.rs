//! Physics failures stop the run with status `diverged`, the reason, the
//! step, the particle ids, a diagnostic snapshot, and exit code 3.
use std::process::Command;

const TG: &str = include_str!("../../../cases/taylor_green/case.ron");
const POIS: &str = include_str!("../../../cases/poiseuille/case.ron");

fn run(name: &str, text: &str, sets: &[&str]) -> (i32, serde_json::Value, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("isph-phys-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let case = dir.join("case.ron");
    std::fs::write(&case, text).unwrap();
    let out = dir.join("out");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_isph"));
    cmd.arg("run")
        .arg(&case)
        .arg("--quiet")
        .arg("--out")
        .arg(&out);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    let o = cmd.output().unwrap();
    let s = std::fs::read_to_string(out.join("summary.json"))
        .unwrap_or_else(|_| panic!("{name}: no summary: {}", String::from_utf8_lossy(&o.stderr)));
    (
        o.status.code().unwrap_or(-1),
        serde_json::from_str(&s).unwrap(),
        out,
    )
}

#[test]
fn each_failure_is_diagnosed() {
    // a circle towed across the Poiseuille channel towards its upper wall
    let towed = POIS.replace(
        "analysis: Poiseuille(times: [0.01, 0.05, 0.2]),",
        "analysis: None,\n    bodies: [(shape: Circle(0.1), centre: (1.0, 0.5), motion: Some((velocity: (0.0, 1.0))))],",
    );
    assert_ne!(towed, POIS);
    let cases: Vec<(&str, &str, Vec<&str>, &str, bool)> = vec![
        // (name, case, overrides, text the reason must contain, particle ids expected)
        (
            "speed limit",
            TG,
            vec!["resolution=16", "checks.max_speed_factor=0.5"],
            "exceeds the limit",
            true,
        ),
        (
            "PPE not converged",
            TG,
            vec![
                "resolution=16",
                "ppe.max_iter=1",
                "ppe.rtol=1e-12",
                "ppe.solver=PcgJacobi",
            ],
            "pressure Poisson solve failed: not converged",
            false,
        ),
        (
            "Δt far above the stable limit",
            TG,
            vec![
                "resolution=16",
                "time.fixed_dt=0.5",
                "time.allow_unstable=true",
                "t_end=20.0",
            ],
            "exceeds",
            false,
        ),
        (
            "wall crossing",
            POIS,
            vec![
                "resolution=20",
                "time.fixed_dt=0.05",
                "time.allow_unstable=true",
                "checks.max_speed_factor=1e9",
                // (with the shift cap the energy check fires first otherwise)
                "checks.max_energy_factor=1e30",
            ],
            "crossed wall",
            true,
        ),
        (
            "moving body driven into a wall",
            &towed,
            vec!["resolution=20", "domain.hi=(2.0, 1.0)"],
            "from walls[1], less than one particle spacing",
            false,
        ),
        (
            "isolated particle",
            TG,
            vec![
                "resolution=16",
                "kernel.kind=WendlandC2",
                // support 2h = Δx: the lattice neighbours sit exactly on it
                "kernel.h_over_dx=0.5",
            ],
            "no fluid neighbour within the kernel support",
            true,
        ),
        (
            "particle escape",
            TG,
            vec![
                "resolution=16",
                "domain.periodic=(false, false)",
                "initial=Uniform((1.0, 0.0))",
                "analysis=None",
                "t_end=0.5",
            ],
            "left the domain",
            true,
        ),
    ];
    let mut table = String::from("| failure | exit | reason |\n|---|---|---|\n");
    for (name, text, sets, want, ids) in cases {
        let (code, s, out) = run(&name.replace(' ', "_"), text, &sets);
        let reason = s["reason"].as_str().unwrap_or("").to_string();
        table += &format!("| {name} | {code} | {reason} |\n");
        assert_eq!(code, 3, "{name}: exit code {code}, {s}");
        assert_eq!(s["status"], "diverged", "{name}: {s}");
        assert!(
            reason.contains(want),
            "{name}: reason `{reason}` lacks `{want}`"
        );
        assert!(
            s["failed_step"].as_u64().is_some(),
            "{name}: no failed step"
        );
        if ids {
            assert!(
                s["particle_ids"].as_array().is_some_and(|a| !a.is_empty()),
                "{name}: no particle ids: {s}"
            );
        }
        assert!(
            out.join("diverged.vtkhdf").exists(),
            "{name}: no diagnostic snapshot"
        );
        let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
        assert!(
            !series.contains("NaN") && !series.contains("inf"),
            "{name}: non-finite output"
        );
    }
    println!("{table}");
}
