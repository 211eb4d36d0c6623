//! What a run keeps: a write that fails (a full disk) stops the run with the
//! previous checkpoint intact and resumable; wall-clock checkpoints leave
//! the run bit-identical; the default snapshot cadence.
mod scratch;
use isph_driver::config::Case;
use isph_driver::run::{self, ExistingRun, RunError};
use isph_driver::RunOptions;
use std::path::{Path, PathBuf};
use std::process::Command;

const TG: &str = include_str!("../../../cases/taylor_green/case.ron");
const OPEN: &str = include_str!("../../../cases/open_channel/case.ron");
const CAVITY: &str = include_str!("../../../cases/cavity/case.ron");

fn scratch(name: &str) -> PathBuf {
    scratch::dir("outputs", name)
}

fn case(text: &str, sets: &[&str]) -> Case {
    let mut c = Case::from_ron(text, "case.ron").unwrap();
    for s in sets {
        c = c.with_override(s).unwrap();
    }
    c.validate("case.ron").unwrap();
    c
}

fn opts(out: &Path) -> RunOptions {
    RunOptions {
        out: out.to_path_buf(),
        ..Default::default()
    }
}

/// Files of `dir` whose names start with `prefix` and end with `suffix`.
fn files(dir: &Path, prefix: &str, suffix: &str) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(prefix) && n.ends_with(suffix))
        .collect();
    v.sort();
    v
}

/// Taylor–Green at 16², a snapshot every 2 steps and a checkpoint every 4.
const WRITES: [&str; 4] = [
    "resolution=16",
    "t_end=0.2",
    "output.snapshot_every_steps=Some(2)",
    "output.checkpoint_every_steps=Some(4)",
];

/// Run Taylor–Green with `sets` on a disk with room for half of what the
/// run writes: the write that fails names `failing` (a snapshot or a
/// checkpoint); the run stops with its previous checkpoint intact and
/// resumes from it to the uninterrupted run's final state.
fn full_disk(name: &str, sets: &[&str], failing: &str) {
    let dir = scratch(name);
    // the uninterrupted run, and the bytes it writes
    let start = u64::MAX / 2;
    isph_io::simulate_free_space(Some(start));
    let straight = run::run(case(TG, sets), &opts(&dir.join("straight")))
        .unwrap()
        .unwrap();
    let written = start - isph_io::simulated_free_space().unwrap();

    let out = dir.join("full");
    isph_io::simulate_free_space(Some(written / 2));
    let err = run::run(case(TG, sets), &opts(&out)).unwrap_err();
    isph_io::simulate_free_space(None);
    println!("the run on a full disk: error: {err}");
    let RunError::Stopped { step, kept, source } = &err else {
        panic!("not a stopped run: {err}");
    };
    assert!(
        source.to_string().contains("no space left on device"),
        "{err}"
    );
    assert!(source.to_string().contains(failing), "{err}");
    let kept = kept
        .as_ref()
        .expect("a checkpoint was written before the disk filled");
    assert!(kept.step < *step && kept.step % 4 == 0, "{err}");
    assert!(err.to_string().contains("is intact"), "{err}");
    // the failed write left no temporary file and no partial checkpoint
    assert_eq!(files(&out, ".", ".tmp"), Vec::<String>::new());
    let (newest, ck) = isph_io::latest_checkpoint_loaded(&out).unwrap();
    assert_eq!((newest, ck.step), (kept.path.clone(), kept.step));
    assert!(!out.join("summary.json").exists());

    // space again: the run resumes from that checkpoint and ends as the
    // uninterrupted one did, to the bit
    let resumed = run::resume(&out, &opts(&out)).unwrap().unwrap();
    println!(
        "resumed from step {} to step {}: state {} (uninterrupted: {})",
        kept.step, resumed.steps, resumed.state_digest, straight.state_digest
    );
    assert_eq!(resumed.resumed_from_step, Some(kept.step));
    assert_eq!(resumed.state_digest, straight.state_digest);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_stops_the_run_at_a_snapshot_and_the_previous_checkpoint_resumes() {
    full_disk("full-snap", &WRITES, "snap_");
}

#[test]
fn a_full_disk_stops_the_run_at_a_checkpoint_and_the_previous_checkpoint_resumes() {
    // no snapshots: the checkpoints are the largest writes
    full_disk(
        "full-ckpt",
        &[
            "resolution=16",
            "t_end=0.2",
            "output.checkpoint_every_steps=Some(4)",
        ],
        "checkpoint_",
    );
}

/// `umount`s its mount point when dropped.
struct Mounted(PathBuf);

impl Drop for Mounted {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// A small tmpfs at `at`, or why there cannot be one here.
fn tmpfs(at: &Path, size: &str) -> Result<Mounted, String> {
    let uid = Command::new("id")
        .arg("-u")
        .output()
        .map_err(|e| e.to_string())?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Err("not root: cannot mount a tmpfs".into());
    }
    let o = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(at)
        .output()
        .map_err(|e| format!("mount: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "mount failed: {}",
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    Ok(Mounted(at.to_path_buf()))
}

#[test]
fn a_full_tmpfs_stops_isph_with_exit_1_and_the_run_resumes_after_remount() {
    let dir = scratch("tmpfs");
    let mnt = dir.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    // Taylor–Green at 24² with a snapshot every step: ≈ 50 kB a snapshot,
    // past 1 MiB within the run's 58 steps
    let mount = match tmpfs(&mnt, "1m") {
        Ok(m) => m,
        Err(why) => {
            println!("skipped: {why}");
            return;
        }
    };
    let case_file = dir.join("case.ron");
    std::fs::write(&case_file, TG).unwrap();
    let out = mnt.join("run");
    let isph = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_isph"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = isph(&[
        "run",
        case_file.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "resolution=24",
        "--set",
        "t_end=0.3",
        "--set",
        "output.snapshot_every_steps=Some(1)",
        "--set",
        "output.checkpoint_every_steps=Some(5)",
    ]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    println!(
        "isph run on a 1 MiB tmpfs: exit {:?}\n{err}",
        o.status.code()
    );
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("is intact"), "{err}");
    assert!(
        err.contains(&format!("resume with: isph resume {}", out.display())),
        "{err}"
    );
    let (_, ck) = isph_io::latest_checkpoint_loaded(&out).expect("an intact checkpoint");
    assert_eq!(ck.step % 5, 0);
    assert_eq!(files(&out, ".", ".tmp"), Vec::<String>::new());

    // more room: the run resumes to its end
    let o = Command::new("mount")
        .args(["-o", "remount,size=64m"])
        .arg(&mnt)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = isph(&["resume", out.to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    println!(
        "isph resume after the remount: exit {:?}\n{err}",
        o.status.code()
    );
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(out.join("summary.json").exists());
    drop(mount);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wall_clock_checkpoints_leave_the_run_bit_identical() {
    let dir = scratch("wall");
    // open channel at 16 per length (particles enter and leave, the AMG
    // preconditioner is reused for 10 steps): 60 steps
    let sets = ["resolution=16", "time.max_steps=Some(60)"];
    let without = [&sets[..], &["output.checkpoint_wall_minutes=None"]].concat();
    // a wall-clock interval that is due after every step
    let every = [&sets[..], &["output.checkpoint_wall_minutes=Some(1e-12)"]].concat();
    let a = run::run(case(OPEN, &without), &opts(&dir.join("a")))
        .unwrap()
        .unwrap();
    let b_out = dir.join("b");
    let b = run::run(case(OPEN, &every), &opts(&b_out))
        .unwrap()
        .unwrap();
    assert_eq!(a.state_digest, b.state_digest);
    // the run without them wrote its final checkpoint only; the other kept
    // the two newest of many: the final one and one before it
    let steps = |d: &Path| -> Vec<u64> {
        isph_io::list_checkpoints(d)
            .unwrap()
            .into_iter()
            .map(|(s, _)| s)
            .collect()
    };
    assert_eq!(steps(&dir.join("a")), vec![60]);
    let kept = steps(&b_out);
    println!("wall-clock checkpoints kept: steps {kept:?}");
    assert!(kept.len() == 2 && kept[0] == 60 && kept[1] < 60, "{kept:?}");
    // a kill after that earlier checkpoint: resumed from it, the run ends
    // as the uninterrupted one
    std::fs::remove_file(b_out.join(isph_io::checkpoint_file_name(60))).unwrap();
    std::fs::remove_file(b_out.join("summary.json")).unwrap();
    let c = run::resume(&b_out, &opts(&b_out)).unwrap().unwrap();
    assert_eq!(c.resumed_from_step, Some(kept[1]));
    assert_eq!(c.state_digest, a.state_digest);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_long_default_run_writes_snapshots_and_a_short_one_none() {
    let dir = scratch("cadence");
    // the cavity at 12 per length: Δt = 0.2 h/U = 0.025, 2400 steps to
    // t_end = 60, so a snapshot every 48 steps; stopped after 100
    let long = case(CAVITY, &["resolution=12"]);
    assert_eq!(long.auto_snapshot_every(), Some(48));
    let out = dir.join("long");
    let r = run::run_observed(
        long,
        &RunOptions {
            out: out.clone(),
            stop_after_steps: Some(100),
            existing: ExistingRun::Refuse,
        },
        &mut run::Quiet,
    )
    .unwrap();
    assert!(r.is_none());
    assert_eq!(
        files(&out, "snap_", ".vtkhdf"),
        [0, 48, 96].map(isph_io::snapshot_file_name).to_vec()
    );
    assert!(out.join("cavity.vtkhdf.series").exists());
    // Taylor–Green at 16²: 0.1 / 0.0325 → 4 steps, nothing but the end
    let short = case(TG, &["resolution=16", "t_end=0.1"]);
    assert_eq!(short.auto_snapshot_every(), None);
    let out = dir.join("short");
    run::run(short, &opts(&out)).unwrap().unwrap();
    assert_eq!(files(&out, "snap_", ".vtkhdf"), Vec::<String>::new());
    assert_eq!(isph_io::list_checkpoints(&out).unwrap().len(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}
