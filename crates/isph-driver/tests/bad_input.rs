//! Malformed and unphysical input: each case must exit with code 2, print a
//! message naming the field (and file:line:column for syntax errors), and
//! leave no output directory behind.
mod scratch;
use std::path::{Path, PathBuf};
use std::process::Command;

const TG: &str = include_str!("../../../cases/taylor_green/case.ron");
const POIS: &str = include_str!("../../../cases/poiseuille/case.ron");
const SC: &str = include_str!("../../../cases/square_cylinder/case.ron");
const SA: &str = include_str!("../../../cases/square_array/case.ron");
const CAV: &str = include_str!("../../../cases/cavity/case.ron");
const OC: &str = include_str!("../../../cases/open_channel/case.ron");

fn scratch(name: &str) -> PathBuf {
    scratch::dir("bad-input", name)
}

/// Run `isph run FILE [--set ..] --out OUT`, return (exit code, stderr, whether OUT exists).
fn run_isph(
    dir: &Path,
    text: Option<&str>,
    sets: &[&str],
    out: Option<&Path>,
) -> (i32, String, bool) {
    let file = dir.join("case.ron");
    if let Some(t) = text {
        std::fs::write(&file, t).unwrap();
    }
    let out = out
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.join("out"));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_isph"));
    cmd.arg("run")
        .arg(&file)
        .arg("--quiet")
        .arg("--out")
        .arg(&out);
    for s in sets {
        cmd.arg("--set").arg(s);
    }
    let o = cmd.output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).to_string(),
        out.exists(),
    )
}

struct Bad {
    name: &'static str,
    text: String,
    sets: Vec<&'static str>,
    expect: Vec<String>,
    /// The whole first line of stderr (the scratch directory written `…`).
    exact: Option<&'static str>,
}

fn bad(name: &'static str, text: String, sets: &[&'static str], expect: &[&str]) -> Bad {
    Bad {
        name,
        text,
        sets: sets.to_vec(),
        expect: expect.iter().map(|s| s.to_string()).collect(),
        exact: None,
    }
}

/// A row whose first line of stderr must be `exact`.
fn exactly(name: &'static str, text: String, sets: &[&'static str], exact: &'static str) -> Bad {
    Bad {
        exact: Some(exact),
        ..bad(name, text, sets, &[])
    }
}

/// `text` with `a` replaced by `b`; `a` must occur in it (a stale pattern
/// would silently run the valid case).
fn edit(text: &str, a: &str, b: &str) -> String {
    assert!(text.contains(a), "pattern `{a}` not in the case");
    text.replace(a, b)
}

/// The scene-level rows: bodies against the domain, walls, open ends and
/// each other; windows and speeds against the run.
fn scene_cases() -> Vec<Bad> {
    let body = "bodies: [(shape: Square(1.0), centre: (12.5, 4.0))],";
    let sc = |b: &str| edit(SC, body, b);
    vec![
        exactly(
            "body outside the domain",
            sc("bodies: [(shape: Square(1.0), centre: (60.0, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: spans x ∈ [59.5, 60.5], outside the domain's [0, 50] by 10.5",
        ),
        exactly(
            "body cutting through a channel wall",
            sc("bodies: [(shape: Square(1.0), centre: (12.5, 0.2))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: cuts through walls[0]: reaches 0.3 behind it",
        ),
        exactly(
            "body closer to a wall than a kernel support",
            sc("bodies: [(shape: Square(1.0), centre: (12.5, 7.3))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.2 from walls[1], closer than one kernel support (0.3)",
        ),
        exactly(
            "rotated body whose corner nears a wall",
            sc("bodies: [(shape: Square(1.0), centre: (12.5, 0.9), angle: 0.7853981633974483)],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.1929 from walls[0], closer than one kernel support (0.3)",
        ),
        exactly(
            "body taller than the channel",
            sc("bodies: [(shape: Rectangle(1.0, 9.0), centre: (12.5, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: blocks the channel: 9 tall across a channel 8 high",
        ),
        exactly(
            "body reaching into the inlet buffer",
            sc("bodies: [(shape: Square(1.0), centre: (0.2, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: reaches 0.3 into the inlet buffer (x < 0)",
        ),
        exactly(
            "body next to the inlet line",
            sc("bodies: [(shape: Square(1.0), centre: (0.7, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.2 from the inlet buffer at x = 0, closer than one kernel support (0.3)",
        ),
        exactly(
            "body next to the outlet line",
            sc("bodies: [(shape: Square(1.0), centre: (49.3, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.2 from the outlet buffer at x = 50, closer than one kernel support (0.3)",
        ),
        exactly(
            "overlapping bodies",
            sc("bodies: [(shape: Square(1.0), centre: (12.5, 4.0)), (shape: Square(1.0), centre: (13.0, 4.2))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: overlaps bodies[1]",
        ),
        exactly(
            "body inside another",
            sc("bodies: [(shape: Square(2.0), centre: (12.5, 4.0)), (shape: Square(0.5), centre: (12.5, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: overlaps bodies[1]",
        ),
        exactly(
            "bodies closer than a kernel support",
            sc("bodies: [(shape: Square(1.0), centre: (12.5, 4.0)), (shape: Square(1.0), centre: (13.7, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.2 from bodies[1], closer than one kernel support (0.3)",
        ),
        exactly(
            "body gap below two particle spacings",
            sc("bodies: [(shape: Square(1.0), centre: (12.5, 4.0)), (shape: Square(1.0), centre: (13.7, 4.0))],"),
            &["checks.body_gap=Some(0.1)"],
            "error: …/case.ron: invalid value of `checks.body_gap`: 0.1 is below two particle spacings (2 Δx = 0.2), the least gap the method resolves",
        ),
        exactly(
            "body wider than the periodic period allows",
            edit(SA, "shape: Square(1.0)", "shape: Rectangle(3.9, 1.0)"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.1 from its periodic copy along x, closer than one kernel support (0.3)",
        ),
        exactly(
            "body at the edge of a closed domain without walls",
            edit(SA, "centre: (2.0, 2.0)", "centre: (0.6, 2.0)"),
            &["domain.periodic=(false, true)"],
            "error: …/case.ron: invalid value of `bodies[0]`: is 0.1 from the domain edge at x = 0, closer than one kernel support (0.3)",
        ),
        exactly(
            "self-crossing polygon outline",
            sc("bodies: [(shape: Polygon([(-0.5, -0.5), (0.5, 0.5), (0.5, -0.5), (-0.5, 0.5)]), centre: (12.5, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0].shape`: segments 0 and 2 intersect (not a simple polygon)",
        ),
        exactly(
            "polygon with a repeated vertex",
            sc("bodies: [(shape: Polygon([(0.0, 0.0), (1.0, 0.0), (1.0, 0.0), (0.0, 1.0)]), centre: (12.5, 4.0))],"),
            &[],
            "error: …/case.ron: invalid value of `bodies[0].shape`: segment 1 has zero length (repeated vertex; the polygon closes itself, do not repeat the first vertex)",
        ),
        exactly(
            "bluff-body analysis without a body",
            sc("bodies: [],"),
            &[],
            "error: …/case.ron: invalid value of `analysis`: BluffBody needs `bodies`",
        ),
        exactly(
            "bluff-body statistics starting after t_end",
            SC.to_string(),
            &["analysis.BluffBody.start=300.0"],
            "error: …/case.ron: invalid value of `analysis.start`: 300 must lie in [0, t_end)",
        ),
        exactly(
            "open-channel statistics starting after t_end",
            OC.to_string(),
            &["analysis.OpenChannel.transient=100.0"],
            "error: …/case.ron: invalid value of `analysis.transient`: 100 is not before t_end = 60: the statistics window would be empty",
        ),
        exactly(
            "steady-state test starting after t_end",
            CAV.to_string(),
            &["t_end=5.0"],
            "error: …/case.ron: invalid value of `time.steady.min_time`: 10 is not before t_end = 5: the steady-state test would never run",
        ),
        exactly(
            "Poiseuille sample time after t_end",
            POIS.to_string(),
            &["t_end=0.1"],
            "error: …/case.ron: invalid value of `analysis.times`: 0.2 must lie in (0, t_end]",
        ),
        exactly(
            "zero inflow speed",
            SC.to_string(),
            &["open.inflow=Parabolic(0.0)"],
            "error: …/case.ron: invalid value of `open.inflow`: 0 must be positive and finite",
        ),
        exactly(
            "cavity lid at rest",
            edit(CAV, "velocity: (1.0, 0.0)", "velocity: (0.0, 0.0)"),
            &[],
            "error: …/case.ron: invalid value of `analysis`: Cavity needs a moving lid, but every wall is at rest (give the lid's `velocity`)",
        ),
        exactly(
            "lid moving along its normal",
            edit(CAV, "velocity: (1.0, 0.0)", "velocity: (1.0, 0.5)"),
            &[],
            "error: …/case.ron: invalid value of `walls[1].velocity`: [1.0, 0.5] moves the wall along its normal by -0.5: a wall slides along itself only",
        ),
        exactly(
            "zero automatic snapshots",
            TG.to_string(),
            &["output.snapshot_frames=Some(0)"],
            "error: …/case.ron: invalid value of `output.snapshot_frames`: must be at least 1 (None turns automatic snapshots off)",
        ),
        exactly(
            "zero wall-clock checkpoint interval",
            TG.to_string(),
            &["output.checkpoint_wall_minutes=Some(0.0)"],
            "error: …/case.ron: invalid value of `output.checkpoint_wall_minutes`: 0 must be positive and finite",
        ),
    ]
}

/// `case.ron:LINE:` of the first line of `text` containing `needle`.
fn at(text: &str, needle: &str) -> String {
    let line = text
        .lines()
        .position(|l| l.contains(needle))
        .map_or(0, |i| i + 1);
    format!("case.ron:{line}:")
}

/// The Taylor–Green case with one body of shape `shape` (RON) at the centre.
fn body(shape: &str) -> String {
    assert!(TG.contains("initial: TaylorGreen,"));
    TG.replace(
        "initial: TaylorGreen,",
        &format!("initial: TaylorGreen,\n    bodies: [(shape: {shape}, centre: (0.5, 0.5), angle: 0.0)],"),
    )
}

/// An outline file whose fourth line has one value (absolute path).
fn malformed_outline() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/outline_malformed.csv")
        .display()
        .to_string()
}

fn cases() -> Vec<Bad> {
    let r = |a: &str, b: &str| {
        // a stale pattern would silently run the valid case: fail loudly instead
        assert!(TG.contains(a), "pattern `{a}` not in the Taylor–Green case");
        TG.replace(a, b)
    };
    vec![
        {
            let t = r("t_end: 1.0,", "t_end: 1.0,\n    reynold: 5.0,");
            let l = at(&t, "reynold:");
            bad(
                "misspelt field",
                t,
                &[],
                &[&l, "reynold", "expected one of", "`reynolds`"],
            )
        },
        bad(
            "unknown nested field",
            r("h_over_dx: 1.3,", "hdx: 1.5,"),
            &[],
            &["case.ron:", "hdx", "h_over_dx"],
        ),
        {
            let t = r("resolution: 50,", "resolution: \"fifty\",");
            let l = at(&t, "fifty");
            bad("string for integer", t, &[], &[&l, "field `resolution`"])
        },
        {
            let t = r("t_end: 1.0,", "t_end: true,");
            let l = at(&t, "t_end: true");
            bad("bool for float", t, &[], &[&l, "field `t_end`"])
        },
        bad(
            "missing required field",
            r("    t_end: 1.0,\n", ""),
            &[],
            &["case.ron:", "t_end"],
        ),
        bad(
            "unclosed record",
            TG.trim_end().trim_end_matches(')').to_string(),
            &[],
            &["case.ron:"],
        ),
        bad("empty file", String::new(), &[], &["case.ron:1:"]),
        bad(
            "zero reynolds (infinite viscosity)",
            r("reynolds: 100.0", "reynolds: 0.0"),
            &[],
            &["`reynolds`"],
        ),
        bad(
            "negative reynolds (negative viscosity)",
            r("reynolds: 100.0", "reynolds: -100.0"),
            &[],
            &["`reynolds`"],
        ),
        bad(
            "NaN reynolds",
            r("reynolds: 100.0", "reynolds: NaN"),
            &[],
            &["`reynolds`"],
        ),
        bad(
            "infinite end time",
            r("t_end: 1.0", "t_end: inf"),
            &[],
            &["`t_end`"],
        ),
        bad(
            "negative end time",
            r("t_end: 1.0", "t_end: -1.0"),
            &[],
            &["`t_end`"],
        ),
        bad(
            "zero resolution",
            r("resolution: 50", "resolution: 0"),
            &[],
            &["`resolution`"],
        ),
        bad(
            "absurd resolution",
            r("resolution: 50", "resolution: 1000000"),
            &[],
            &["`resolution`"],
        ),
        bad(
            "zero density",
            TG.replace("t_end: 1.0,", "t_end: 1.0,\n    density: 0.0,"),
            &[],
            &["`density`"],
        ),
        bad(
            "h/dx zero",
            r("h_over_dx: 1.3", "h_over_dx: 0.0"),
            &[],
            &["`kernel.h_over_dx`"],
        ),
        bad(
            "negative CFL",
            r("cfl: 0.2", "cfl: -0.2"),
            &[],
            &["`time.cfl`"],
        ),
        bad(
            "fixed dt above stability limit",
            r("cfl: 0.2,", "cfl: 0.2, fixed_dt: Some(0.5),"),
            &[],
            &["`time.fixed_dt`", "stability limit"],
        ),
        bad(
            "zero PPE tolerance",
            r("rtol: 1e-6", "rtol: 0.0"),
            &[],
            &["`ppe.rtol`"],
        ),
        bad(
            "non-positive density relaxation time",
            r(
                "rtol: 1e-6",
                "rtol: 1e-6, density_relaxation_time: Some(0.0)",
            ),
            &[],
            &["`ppe.density_relaxation_time`", "positive"],
        ),
        bad(
            "density relaxation given both per step and as a time",
            r(
                "rtol: 1e-6",
                "rtol: 1e-6, density_relaxation: 0.05, density_relaxation_time: Some(0.5)",
            ),
            &[],
            &["`ppe.density_relaxation_time`", "not both"],
        ),
        bad(
            "midpoint viscous step without the end-of-step projection",
            r("rtol: 1e-6", "rtol: 1e-6"),
            &["time.viscous_step=Midpoint", "time.projection=StepStart"],
            &["`time.viscous_step`", "StepEnd"],
        ),
        bad(
            "domain smaller than a kernel support",
            r("hi: (1.0, 1.0)", "hi: (0.05, 1.0)"),
            &[],
            &["`domain`", "kernel support"],
        ),
        bad(
            "inverted domain",
            r("hi: (1.0, 1.0)", "hi: (-1.0, 1.0)"),
            &[],
            &["`domain`"],
        ),
        bad(
            "unknown kernel",
            r("kind: QuinticSpline", "kind: Gaussian"),
            &[],
            &["case.ron:", "Gaussian"],
        ),
        bad(
            "zero wall normal",
            POIS.replace("normal: (0.0, 1.0)", "normal: (0.0, 0.0)"),
            &[],
            &["`walls[0]`"],
        ),
        bad(
            "geometry leaves no fluid in the domain",
            r(
                "initial: TaylorGreen,",
                "initial: TaylorGreen,\n    walls: [(point: (0.0, 2.0), normal: (0.0, 1.0))],",
            ),
            &["time.projection=StepStart"],
            &["no fluid particle"],
        ),
        bad(
            "Poiseuille analysis without walls",
            r(
                "analysis: TaylorGreen",
                "analysis: Poiseuille(times: [0.1])",
            ),
            &[],
            &["`analysis`", "two parallel walls"],
        ),
        bad(
            "RDF with negative gamma",
            POIS.replace(
                "driving: PoiseuillePeak(1.0)",
                "driving: Relaxed((flow_rate: 0.6, gamma: -0.1, initial_force: 1.0))",
            )
            .replace(
                "analysis: Poiseuille(times: [0.01, 0.05, 0.2])",
                "analysis: None",
            ),
            &[],
            &["`driving.gamma`"],
        ),
        bad(
            "--set on a missing path",
            TG.to_string(),
            &["kernel.hdx=1.2"],
            &["--set kernel.hdx", "no field `hdx`", "h_over_dx"],
        ),
        bad(
            "--set wrong type",
            TG.to_string(),
            &["resolution=\"x\""],
            &["--set resolution", "wrong type"],
        ),
        bad(
            "inflow initial field without open buffers",
            TG.to_string(),
            &["initial=Inflow"],
            &["`initial`", "open"],
        ),
        bad(
            "open buffers on an x-periodic domain",
            r(
                "analysis: TaylorGreen,",
                "analysis: None,\n    open: Some((inflow: Uniform(1.0), outlet: Frozen)),",
            ),
            &[],
            &["`open`", "periodic"],
        ),
        bad(
            "parabolic inflow without walls",
            r(
                "analysis: TaylorGreen,",
                "analysis: None,\n    open: Some((inflow: Parabolic(1.0), outlet: Orlanski(1.0))),",
            ),
            &["domain.periodic=(false, true)"],
            &["`open.inflow`", "walls"],
        ),
        bad(
            "--set without value",
            TG.to_string(),
            &["reynolds"],
            &["PATH=VALUE"],
        ),
        bad(
            "--set non-finite",
            TG.to_string(),
            &["reynolds=inf"],
            &["reynolds"],
        ),
        bad(
            "--set unphysical",
            TG.to_string(),
            &["reynolds=-1.0"],
            &["`reynolds`"],
        ),
        // prescribed motion: each names `bodies[0].motion`
        exactly(
            "negative motion ramp",
            SC.to_string(),
            &["bodies.0.motion=Some((velocity: (1.0, 0.0), ramp: -0.5))"],
            "error: …/case.ron: invalid value of `bodies[0].motion`: `ramp` must be ≥ 0, got -0.5",
        ),
        exactly(
            "plunge of zero frequency",
            SC.to_string(),
            &["bodies.0.motion=Some((plunge: Some((amplitude: 0.1, frequency: 0.0))))"],
            "error: …/case.ron: invalid value of `bodies[0].motion`: `plunge.frequency` must be > 0, got 0",
        ),
        exactly(
            "non-finite motion velocity",
            edit(
                SC,
                "bodies: [(shape: Square(1.0), centre: (12.5, 4.0))],",
                "bodies: [(shape: Square(1.0), centre: (12.5, 4.0), motion: Some((velocity: (NaN, 0.0))))],",
            ),
            &[],
            "error: …/case.ron: invalid value of `bodies[0].motion`: `velocity` must be finite",
        ),
        // bodies of any shape (issue #25): each names `bodies[0].shape`
        bad(
            "self-intersecting polygon",
            body("Polygon([(0.0, 0.0), (0.2, 0.2), (0.2, 0.0), (0.0, 0.2)])"),
            &[],
            &["`bodies[0].shape`", "segments 0 and 2 intersect"],
        ),
        bad(
            "polygon of two vertices",
            body("Polygon([(0.0, 0.0), (0.2, 0.2)])"),
            &[],
            &["`bodies[0].shape`", "2 vertices, need at least 3"],
        ),
        bad(
            "non-finite polygon vertex",
            body("Polygon([(0.0, 0.0), (0.2, NaN), (0.0, 0.2)])"),
            &[],
            &["`bodies[0].shape`", "vertex 1 is not finite"],
        ),
        bad(
            "NACA code of three digits",
            body("Naca4(\"012\", 0.3)"),
            &[],
            &["`bodies[0].shape`", "NACA code `012`", "four digits"],
        ),
        bad(
            "NACA code with a letter",
            body("Naca4(\"00a2\", 0.3)"),
            &[],
            &["`bodies[0].shape`", "NACA code `00a2`", "four digits"],
        ),
        bad(
            "NACA code of zero thickness",
            body("Naca4(\"2400\", 0.3)"),
            &[],
            &["`bodies[0].shape`", "zero thickness"],
        ),
        bad(
            "NACA chord zero",
            body("Naca4(\"0012\", 0.0)"),
            &[],
            &["`bodies[0].shape`", "chord = 0"],
        ),
        bad(
            "zero circle radius",
            body("Circle(0.0)"),
            &[],
            &["`bodies[0].shape`", "radius = 0"],
        ),
        bad(
            "negative ellipse semi-axis",
            body("Ellipse(0.2, -0.1)"),
            &[],
            &["`bodies[0].shape`", "semi-axis b = -0.1"],
        ),
        bad(
            "zero rectangle thickness",
            body("Rectangle(0.4, 0.0)"),
            &[],
            &["`bodies[0].shape`", "height = 0"],
        ),
        bad(
            "non-finite body angle",
            body("Circle(0.1)").replace("angle: 0.0", "angle: inf"),
            &[],
            &["`bodies[0].angle`"],
        ),
        bad(
            "missing outline file",
            body("Outline(\"no_such_outline.csv\")"),
            &[],
            &["`bodies[0].shape`", "no_such_outline.csv", "cannot read"],
        ),
        bad(
            "malformed outline file",
            body(&format!("Outline(\"{}\")", malformed_outline())),
            &[],
            &[
                "`bodies[0].shape`",
                "outline_malformed.csv",
                "line 4: `0.2` is not two comma-separated values",
            ],
        ),
    ]
}

#[test]
fn bad_input_table() {
    let mut table = String::from("| input | exit | message |\n|---|---|---|\n");
    let mut failures = vec![];
    let all: Vec<Bad> = cases().into_iter().chain(scene_cases()).collect();
    for (i, b) in all.iter().enumerate() {
        let dir = scratch(&format!("{i}"));
        let (code, err, out_exists) = run_isph(&dir, Some(&b.text), &b.sets, None);
        let msg = err
            .lines()
            .next()
            .unwrap_or("")
            .replace(dir.to_str().unwrap(), "…");
        table += &format!("| {} | {code} | {} |\n", b.name, msg.replace('|', "\\|"));
        if code != 2 {
            failures.push(format!("{}: exit {code}, stderr {err}", b.name));
        }
        if let Some(x) = b.exact {
            if msg != x {
                failures.push(format!("{}: first line\n  {msg}\nnot\n  {x}", b.name));
            }
        }
        for e in &b.expect {
            if !err.contains(e) {
                failures.push(format!("{}: message lacks `{e}`: {err}", b.name));
            }
        }
        if out_exists {
            failures.push(format!("{}: output directory was created", b.name));
        }
        if err.contains("panicked") {
            failures.push(format!("{}: panic: {err}", b.name));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    println!("{table}");
    assert!(all.len() >= 50, "{} rows", all.len());
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn missing_case_file_and_unwritable_output() {
    let dir = scratch("missing");
    let (code, err, _) = run_isph(&dir, None, &[], None);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("cannot read case file") && err.contains("case.ron"),
        "{err}"
    );
    // output path below a regular file cannot be created
    let blocker = dir.join("file");
    std::fs::write(&blocker, "x").unwrap();
    let out = blocker.join("out");
    let (code, err, exists) = run_isph(
        &dir,
        Some(&TG.replace("resolution: 50", "resolution: 8")),
        &["t_end=0.01"],
        Some(&out),
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("cannot write") && err.contains("out"), "{err}");
    assert!(!exists);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `isph ARGS…`: (exit code, stderr).
fn isph(args: &[&str]) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_isph"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

#[test]
fn a_directory_holding_a_run_is_refused_and_overwrite_replaces_it() {
    let dir = scratch("occupied");
    let case = dir.join("case.ron");
    std::fs::write(&case, TG.replace("resolution: 50", "resolution: 8")).unwrap();
    let out = dir.join("out");
    let (case_s, out_s) = (case.to_str().unwrap(), out.to_str().unwrap());
    let base = [
        "run",
        case_s,
        "--quiet",
        "--out",
        out_s,
        "--set",
        "t_end=0.01",
    ];
    let (code, err) = isph(&base);
    assert_eq!(code, 0, "{err}");
    let summary = std::fs::read(out.join("summary.json")).unwrap();

    // a second run into the finished one: refused, nothing touched
    let (code, err) = isph(&base);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("already holds a run (summary.json)"), "{err}");
    assert!(err.contains(&format!("isph resume {out_s}")), "{err}");
    assert!(err.contains("--overwrite"), "{err}");
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), summary);

    // --overwrite with bad input: refused as input, the earlier run kept
    let (code, err) = isph(&[&base[..], &["--overwrite", "--set", "reynolds=-1"]].concat());
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("`reynolds`"), "{err}");
    assert_eq!(std::fs::read(out.join("summary.json")).unwrap(), summary);

    // --overwrite with a good case: the earlier run's files replaced, the
    // user's own file kept
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let old_ckpts = isph_io::list_checkpoints(&out).unwrap();
    let (code, err) = isph(&[&base[..], &["--overwrite", "--set", "t_end=0.1"]].concat());
    assert_eq!(code, 0, "{err}");
    let new_summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(new_summary.contains("\"time\": 0.1,"), "{new_summary}");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
    // (the new run ends at a later step, so its checkpoint has another name)
    assert!(!old_ckpts.is_empty());
    for (_, p) in &old_ckpts {
        assert!(!p.exists(), "the earlier run's {} survived", p.display());
    }
    assert!(!isph_io::list_checkpoints(&out).unwrap().is_empty());

    // a run stopped early (a checkpoint, no summary) is a run too
    let out2 = dir.join("out2");
    let out2_s = out2.to_str().unwrap();
    let stopped = [
        "run",
        case_s,
        "--quiet",
        "--out",
        out2_s,
        "--stop-after",
        "1",
    ];
    let (code, err) = isph(&stopped);
    assert_eq!(code, 0, "{err}");
    assert!(!out2.join("summary.json").exists());
    let (code, err) = isph(&stopped);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("already holds a run (checkpoint_0000000001.h5)"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
