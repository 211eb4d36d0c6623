//! Checkpoint/restart: exact restart, and SIGKILL at random moments.
mod scratch;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const RDF: &str = include_str!("../../../cases/channel_rdf/case.ron");
const TG: &str = include_str!("../../../cases/taylor_green/case.ron");
const OPEN: &str = include_str!("../../../cases/open_channel/case.ron");
const ARRAY: &str = include_str!("../../../cases/square_array/case.ron");
const TOWED: &str = include_str!("../../../cases/towed_cylinder/case.ron");

fn scratch(name: &str) -> PathBuf {
    scratch::dir("restart", name)
}

fn isph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_isph"))
        .args(args)
        .output()
        .unwrap()
}

fn run_args<'a>(case: &'a str, out: &'a str, sets: &'a [&'a str]) -> Vec<&'a str> {
    let mut a = vec!["run", case, "--quiet", "--out", out];
    for s in sets {
        a.push("--set");
        a.push(s);
    }
    a
}

/// A Taylor–Green run (20², t_end 0.3, checkpoints every 8 steps) stopped
/// after 16 steps: the scratch directory and the run's output directory.
fn stopped_taylor_green(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch(name);
    let case = dir.join("case.ron");
    std::fs::write(&case, TG).unwrap();
    let out = dir.join("run");
    let sets = [
        "resolution=20",
        "t_end=0.3",
        "output.checkpoint_every_steps=8",
    ];
    let mut args = run_args(case.to_str().unwrap(), out.to_str().unwrap(), &sets);
    args.extend(["--stop-after", "16"]);
    let o = isph(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (dir, out)
}

/// Final state of a finished run: its newest checkpoint, summary metrics and series.
fn final_state(dir: &Path) -> (isph_io::Checkpoint, serde_json::Value, String) {
    let (_, ck) = isph_io::latest_checkpoint_loaded(dir).expect("final checkpoint");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    (
        ck,
        s["metrics"].clone(),
        std::fs::read_to_string(dir.join("series.csv")).unwrap(),
    )
}

fn assert_same(
    a: &(isph_io::Checkpoint, serde_json::Value, String),
    b: &(isph_io::Checkpoint, serde_json::Value, String),
) {
    if a.2 != b.2 {
        let first = a.2.lines().zip(b.2.lines()).find(|(x, y)| x != y);
        panic!("series differ, first differing rows: {first:?}");
    }
    assert_eq!(a.0.step, b.0.step);
    assert_eq!(a.0.time.to_bits(), b.0.time.to_bits());
    // Particles derives PartialEq on f64 columns; compare bits to be strict about -0.0/NaN
    let bits = |c: &isph_io::Checkpoint| {
        let p = &c.particles;
        let mut v: Vec<u64> = p.id.clone();
        for a in 0..p.len() {
            v.extend([p.pos[a].x, p.pos[a].y, p.vel[a].x, p.vel[a].y, p.p[a]].map(f64::to_bits));
        }
        v
    };
    let (ba, bb) = (bits(&a.0), bits(&b.0));
    if ba != bb {
        let n = a.0.particles.len();
        let first = (0..ba.len()).find(|&i| ba[i] != bb[i]).unwrap();
        let (pa, pb) = (&a.0.particles, &b.0.particles);
        let diff_pos = (0..n).filter(|&i| pa.pos[i] != pb.pos[i]).count();
        let diff_vel = (0..n).filter(|&i| pa.vel[i] != pb.vel[i]).count();
        let diff_p = (0..n)
            .filter(|&i| pa.p[i].to_bits() != pb.p[i].to_bits())
            .count();
        let diff_id = (0..n).filter(|&i| pa.id[i] != pb.id[i]).count();
        let maxdp = (0..n)
            .map(|i| (pa.p[i] - pb.p[i]).abs())
            .fold(0.0, f64::max);
        panic!("particle state differs: first index {first}, differing ids {diff_id}, pos {diff_pos}, vel {diff_vel}, p {diff_p}, max |dp| {maxdp:e}");
    }
    assert!(!a.0.controller_state.is_empty());
    assert_eq!(a.1, b.1, "metrics differ");
    assert_eq!(a.2, b.2, "series differ");
}

#[test]
fn straight_run_equals_stop_resume() {
    for (name, text, sets) in [
        (
            "rdf",
            RDF,
            vec![
                "resolution=20",
                "t_end=0.07",
                "output.checkpoint_every_steps=20",
                "output.snapshot_every_steps=25",
            ],
        ),
        (
            "tg",
            TG,
            vec![
                "resolution=20",
                "t_end=0.3",
                "output.checkpoint_every_steps=8",
            ],
        ),
        (
            // particles cross the inlet and outlet lines every step
            "open",
            OPEN,
            vec![
                "resolution=10",
                "t_end=0.6",
                // statistics from the start (the case's 2.0 lies after t_end)
                "analysis.transient=0.0",
                "output.checkpoint_every_steps=8",
            ],
        ),
        (
            // a body in a periodic box, wake statistics from t = 0: the
            // analyser's running means are in the checkpoint
            "array",
            ARRAY,
            vec![
                "t_end=0.1",
                "analysis.start=0.0",
                "output.checkpoint_every_steps=8",
            ],
        ),
        (
            // a body towed through the fluid: its pose is a function of the
            // clock, restored with it
            "towed",
            TOWED,
            vec![
                "resolution=8",
                "t_end=1.0",
                "analysis.start=0.0",
                "output.checkpoint_every_steps=8",
            ],
        ),
    ] {
        let dir = scratch(name);
        let case = dir.join("case.ron");
        std::fs::write(&case, text).unwrap();
        let (a, b) = (dir.join("a"), dir.join("b"));
        let o = isph(&run_args(
            case.to_str().unwrap(),
            a.to_str().unwrap(),
            &sets,
        ));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut args = run_args(case.to_str().unwrap(), b.to_str().unwrap(), &sets);
        // stops on the checkpoint cadence: the PPE preconditioner cache is
        // dropped there in both runs (an off-cadence stop resumes with a
        // fresh cache, which agrees only to the PPE tolerance)
        let k = match name {
            "rdf" => "40",
            _ => "16",
        };
        args.extend(["--stop-after", k]);
        let o = isph(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            !b.join("summary.json").exists(),
            "stopped run must not claim completion"
        );
        let o = isph(&["resume", b.to_str().unwrap(), "--quiet"]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_same(&final_state(&a), &final_state(&b));
        if a.join("bodies.csv").exists() {
            let read = |d: &Path| std::fs::read_to_string(d.join("bodies.csv")).unwrap();
            assert_eq!(read(&a), read(&b), "{name}: bodies.csv");
        }
        // provenance: the build and the inputs' stamp, equal for the
        // straight and the resumed run (the stamp is that of the resolved
        // configuration the checkpoint carries)
        let summary = |d: &Path| -> serde_json::Value {
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
        };
        let (sa, sb) = (&summary(&a), &summary(&b));
        assert_eq!(sa["build"], sb["build"]);
        assert!(sa["build"]["commit"]
            .as_str()
            .is_some_and(|c| !c.is_empty()));
        assert!(["debug", "release"].contains(&sa["build"]["profile"].as_str().unwrap()));
        let stamp = isph_driver::run::input_stamp(
            &std::fs::read_to_string(a.join("case.resolved.ron")).unwrap(),
        );
        assert_eq!(sa["input_stamp"].as_str(), Some(stamp.as_str()));
        assert_eq!(sa["input_stamp"], sb["input_stamp"]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Newest checkpoint step listed in `dir` (final names only: a file under
/// its final name is complete, checkpoints are renamed into place).
fn newest_listed_checkpoint(dir: &Path) -> Option<u64> {
    isph_io::list_checkpoints(dir)
        .ok()
        .and_then(|l| l.first().map(|c| c.0))
}

/// Poll until `ready()` holds; panics if `child` exits first or after 120 s.
fn wait_for(child: &mut std::process::Child, what: &str, mut ready: impl FnMut() -> bool) {
    let t0 = std::time::Instant::now();
    while !ready() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run exited ({status}) before {what}");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no {what} after 120 s"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn sigkill_at_random_moments_then_resume() {
    let dir = scratch("kill");
    let case = dir.join("case.ron");
    std::fs::write(&case, RDF).unwrap();
    let sets = [
        "resolution=20",
        // ≈ 5 700 steps: the 24 lives below take a few hundred of them
        "t_end=4.0",
        "output.checkpoint_every_steps=10",
        "output.snapshot_every_steps=5",
    ];
    let straight = dir.join("straight");
    let o = isph(&run_args(
        case.to_str().unwrap(),
        straight.to_str().unwrap(),
        &sets,
    ));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(straight.join("summary.json")).unwrap())
            .unwrap();
    let step_us = 1e6 * s["wall_seconds"].as_f64().unwrap() / s["steps"].as_f64().unwrap();
    // a kill lands up to 12 steps after its marker (see below)
    let spread_us = ((12.0 * step_us) as u64).max(1);

    // Each life of the run is killed (SIGKILL) once it has shown progress: the
    // first as soon as its output directory exists (with or without a first
    // checkpoint), every later one once it has written a checkpoint beyond the
    // one it resumed from. The kill then follows after a pseudo-random delay
    // of up to 12 steps (timed on the straight run), so that it lands anywhere
    // in the cycle of steps and writes of snapshots, checkpoints and
    // series.csv; no assertion depends on where it lands, and the 24 lives
    // take at most a few hundred of the run's steps.
    let out = dir.join("killed");
    let mut rng: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut log = vec![];
    let mut series_seen = 0;
    for kill in 0..24 {
        let start = newest_listed_checkpoint(&out);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_isph"));
        if isph_io::latest_checkpoint(&out).is_none() {
            cmd.args(run_args(
                case.to_str().unwrap(),
                out.to_str().unwrap(),
                &sets,
            ));
        } else {
            cmd.args(["resume", out.to_str().unwrap(), "--quiet"]);
        }
        let mut child = cmd
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let marker = if kill == 0 {
            wait_for(&mut child, "the output directory", || {
                out.join("case.resolved.ron").exists()
            });
            None
        } else {
            let mut seen = None;
            wait_for(&mut child, "a new checkpoint", || {
                seen = newest_listed_checkpoint(&out).filter(|&s| Some(s) > start);
                seen.is_some()
            });
            seen
        };
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        std::thread::sleep(Duration::from_micros(rng % spread_us));
        child.kill().unwrap(); // SIGKILL (or nothing if it has just exited)
        let status = child.wait().unwrap();
        assert!(
            !out.join("summary.json").exists(),
            "life {kill} finished the run ({status}): the test needs a longer t_end"
        );
        // the newest checkpoint must always open cleanly, and a kill never
        // loses one that was complete before it
        let (_, ck) = match isph_io::latest_checkpoint_loaded(&out) {
            Some(c) => c,
            None => {
                assert!(marker.is_none(), "checkpoint {marker:?} lost");
                println!("kill {kill}: before the first checkpoint");
                continue;
            }
        };
        assert!(
            Some(ck.step) >= marker,
            "kill {kill}: newest readable checkpoint {} older than {marker:?}, complete before the kill",
            ck.step
        );
        log.push(ck.step);
        // the series written with each checkpoint: whole rows, none past it
        // (a kill between the two writes leaves the previous checkpoint's;
        // only a kill right after the first checkpoint leaves none)
        let series = std::fs::read_to_string(out.join("series.csv"));
        assert!(
            series.is_ok() || ck.step == 10,
            "no series.csv at step {}",
            ck.step
        );
        if let Ok(series) = series {
            assert!(series.ends_with('\n'), "torn series.csv");
            let last: u64 = series
                .lines()
                .last()
                .and_then(|l| l.split(',').next())
                .and_then(|v| v.parse().ok())
                .unwrap_or(0);
            assert!(
                last <= ck.step,
                "series row {last} past checkpoint {}",
                ck.step
            );
            series_seen += 1;
        }
    }
    println!("checkpoint step after each kill: {log:?}");
    assert!(series_seen > 0, "no series.csv beside any checkpoint");
    // every life after the first wrote at least one checkpoint
    assert!(
        log.windows(2).all(|w| w[0] < w[1]),
        "no progress across a kill: {log:?}"
    );
    // finish the run
    let o = isph(&["resume", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same(&final_state(&straight), &final_state(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_with_overrides_continues_under_the_changed_case() {
    let (dir, out) = stopped_taylor_green("resume_set");
    // a later end time: the run goes on to it, and the checkpoints and
    // case.resolved.ron carry the new value
    let o = isph(&[
        "resume",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "t_end=0.4",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!((s["time"].as_f64().unwrap() - 0.4).abs() < 1e-9, "{s}");
    let resolved = std::fs::read_to_string(out.join("case.resolved.ron")).unwrap();
    assert!(resolved.contains("t_end: 0.4"), "{resolved}");
    let (_, ck) = isph_io::latest_checkpoint_loaded(&out).unwrap();
    assert!(ck.config.contains("t_end: 0.4"));
    // another kind of analysis cannot take over a running one: exit 1 with a reason
    let o = isph(&[
        "resume",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "analysis=None",
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("kind of analysis"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // a bad override is a clear error too
    let o = isph(&[
        "resume",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "t_end=abc",
    ]);
    assert!(!o.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigterm_stops_with_a_checkpoint_and_the_run_resumes_to_the_end() {
    let dir = scratch("sigterm");
    let case = dir.join("case.ron");
    std::fs::write(&case, RDF).unwrap();
    // no checkpoint cadence: any checkpoint is the one the signal wrote; a
    // snapshot every 20 steps marks that the run is past its first steps
    // (≈ 5 700 steps to t_end: it cannot finish before the signal arrives)
    let sets = [
        "resolution=20",
        "t_end=4.0",
        "output.snapshot_every_steps=20",
    ];
    let out = dir.join("a");
    let mut child = Command::new(env!("CARGO_BIN_EXE_isph"))
        .args(run_args(
            case.to_str().unwrap(),
            out.to_str().unwrap(),
            &sets,
        ))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let marker = out.join(isph_io::snapshot_file_name(20));
    wait_for(&mut child, "the snapshot of step 20", || marker.exists());
    assert!(
        isph_io::list_checkpoints(&out).unwrap().is_empty(),
        "a checkpoint before the signal"
    );
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "exit status {status:?}");
    assert!(
        !out.join("summary.json").exists(),
        "an interrupted run must not claim completion"
    );
    let list = isph_io::list_checkpoints(&out).unwrap();
    assert_eq!(list.len(), 1, "one checkpoint, the signal's: {list:?}");
    let ck = isph_io::read_checkpoint(&list[0].1).expect("checkpoint after SIGTERM");
    assert!(
        ck.step >= 20 && ck.time < 4.0,
        "step {} t {}",
        ck.step,
        ck.time
    );
    let state: serde_json::Value = serde_json::from_str(&ck.controller_state).unwrap();
    let stopped_wall = state["wall_before"].as_f64().unwrap();
    assert!(
        stopped_wall > 0.0,
        "the stopped process's wall time: {state}"
    );
    let o = isph(&["resume", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "ok");
    assert!((s["time"].as_f64().unwrap() - 4.0).abs() < 1e-9);
    assert_eq!(s["resumed_from_step"], ck.step);
    // the cost of the whole run counts the process that was stopped
    let (own, total) = (
        s["wall_seconds"].as_f64().unwrap(),
        s["wall_seconds_total"].as_f64().unwrap(),
    );
    // the two are read off the same clock a few statements apart
    assert!(
        (total - own - stopped_wall).abs() < 1e-3,
        "wall_seconds_total {total} vs this process's {own} + the stopped one's {stopped_wall}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn status_reports_a_stopped_run_then_its_end() {
    let (dir, out) = stopped_taylor_green("status");

    // the library view of a run stopped part-way
    let p = isph_driver::run::progress(&out).unwrap();
    assert_eq!(p.step, 16);
    assert!(p.ended.is_none(), "a stopped run has not ended");
    assert_eq!((p.t_start, p.t_end), (0.0, 0.3));
    assert!(p.time > 0.0 && p.time < 0.3, "t = {}", p.time);
    // the span done is the clock's fraction of t_end (exact arithmetic)
    assert_eq!(p.fraction(), p.time / 0.3);
    assert!(p.last_dt > 0.0);
    let left = p.steps_left().unwrap();
    assert_eq!(left, ((0.3 - p.time) / p.last_dt).ceil());
    assert!(
        p.seconds_per_step().unwrap() > 0.0,
        "the processes' wall time is recorded"
    );
    assert!(p.ppe_iterations_mean >= 1.0, "every step solves a PPE");

    // the command line prints it and points at `isph resume`
    let o = isph(&["status", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("step 16,"), "{text}");
    assert!(text.contains("isph resume"), "{text}");

    // resumed to the end: status reads summary.json
    let o = isph(&["resume", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = isph_driver::run::progress(&out).unwrap();
    assert_eq!(p.ended, Some(("ok".to_string(), "t_end".to_string())));
    assert_eq!(p.fraction(), 1.0);
    let o = isph(&["status", out.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("ended: ok (stopped by t_end)"));

    // a directory without a checkpoint is an input error (exit 2), not a panic
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = isph(&["status", empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no readable checkpoint"));
    assert!(matches!(
        isph_driver::run::progress(&empty),
        Err(isph_driver::run::RunError::Read { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
}
