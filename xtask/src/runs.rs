//! Running the rows of a case: the release `isph` binary, one run directory
//! per row under `target/validation/<tier>/<case>/<label>`, reused when its
//! resolved inputs are unchanged and resumed from its newest checkpoint
//! when it was interrupted.

use crate::matrix::RunSpec;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Build the release `isph` binary (through `$CARGO`) and return its path
/// (under `$CARGO_TARGET_DIR` when set, else the workspace's `target/`).
pub fn build_isph(root: &Path) -> Result<PathBuf> {
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .current_dir(root)
        .args(["build", "--release", "-p", "isph-driver", "--bin", "isph"])
        .status()
        .context("building isph")?;
    if !status.success() {
        bail!("building isph failed");
    }
    Ok(target_dir(root).join("release/isph"))
}

/// Cargo's target directory: `$CARGO_TARGET_DIR` when set (e.g. a second
/// build beside a running validation), else the workspace's `target/`.
pub fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
}

/// The run directory of row `label` of `case` in `tier`.
pub fn run_dir(root: &Path, tier: &str, case: &str, label: &str) -> PathBuf {
    root.join("target/validation")
        .join(tier)
        .join(case)
        .join(label)
}

/// How the rows of an invocation are run.
pub struct Runner<'a> {
    pub root: &'a Path,
    pub bin: &'a Path,
    pub tier: &'a str,
    pub fresh: bool,
    pub jobs: usize,
}

impl Runner<'_> {
    /// The run directory of `row` of `case`.
    pub fn out_of(&self, case: &str, row: &RunSpec) -> PathBuf {
        run_dir(self.root, self.tier, case, &row.label)
    }

    /// Run (or reuse, or resume) every row of case `name`, `jobs` at a time;
    /// the summaries in the order of `rows` (`None` for a row never started).
    ///
    /// All runs of the case come first, then the report in the spec's order,
    /// so the report does not depend on the job count.
    pub fn run_rows(
        &self,
        name: &str,
        spec_case: &str,
        rows: &[&RunSpec],
    ) -> Vec<Option<Result<serde_json::Value>>> {
        let done: Mutex<Vec<Option<Result<serde_json::Value>>>> =
            Mutex::new((0..rows.len()).map(|_| None).collect());
        // runs that start from another run's state (`initial_from`) wait for
        // every run that does not, so that `--jobs N` cannot start one before
        // the run it reads has finished
        for phase in [false, true] {
            let list: Vec<usize> = (0..rows.len())
                .filter(|&i| starts_from(rows[i]) == phase)
                .collect();
            let next = AtomicUsize::new(0);
            std::thread::scope(|scope| {
                for _ in 0..self.jobs.min(list.len()) {
                    scope.spawn(|| loop {
                        let q = next.fetch_add(1, Ordering::SeqCst);
                        let Some(&i) = list.get(q) else { break };
                        let res = self.run_row(name, spec_case, rows, i);
                        done.lock().expect("a run thread panicked")[i] = Some(res);
                    });
                }
            });
        }
        done.into_inner().expect("a run thread panicked")
    }

    /// Run row `i` of `rows`, with its progress lines on stderr.
    fn run_row(
        &self,
        name: &str,
        spec_case: &str,
        rows: &[&RunSpec],
        i: usize,
    ) -> Result<serde_json::Value> {
        let r = rows[i];
        eprintln!(
            "[{name}/{}] run {}/{} of this case: {}",
            r.label,
            i + 1,
            rows.len(),
            if r.set.is_empty() {
                "defaults".to_string()
            } else {
                r.set.join(" ")
            }
        );
        let case_file = self.root.join(r.case.as_deref().unwrap_or(spec_case));
        // with several jobs each run gets one thread (results do
        // not depend on the thread count; wall times stay comparable)
        let threads = (self.jobs > 1).then_some(1);
        let res = run_case(
            self.bin,
            &case_file,
            &r.set,
            &self.out_of(name, r),
            self.fresh,
            threads,
        );
        if let Ok(s) = &res {
            eprintln!(
                "[{name}/{}] {} in {:.1} s",
                r.label,
                s["status"],
                wall_of(s).unwrap_or(0.0)
            );
        }
        res
    }
}

/// What `isph --version` says of the binary's build
/// (`isph <version> <commit> (<tree>, <profile>)`).
pub fn binary_build(bin: &Path) -> Result<String> {
    let o = Command::new(bin)
        .arg("--version")
        .output()
        .with_context(|| format!("running {} --version", bin.display()))?;
    if !o.status.success() {
        bail!("{} --version failed", bin.display());
    }
    Ok(String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Whether a row starts from another run's state (`initial_from`).
fn starts_from(r: &RunSpec) -> bool {
    r.set
        .iter()
        .any(|s| s.trim_start().starts_with("initial_from"))
}

/// The cost of a run: the wall seconds of all its processes
/// (`wall_seconds_total`; older summaries: `wall_seconds`, this process
/// only), but at least `phase_seconds.total`, the time inside the steps
/// summed over every process. That lower bound also covers runs resumed
/// from checkpoints written before `wall_seconds_total` existed.
pub fn wall_of(s: &serde_json::Value) -> Option<f64> {
    let wall = s["wall_seconds_total"]
        .as_f64()
        .or_else(|| s["wall_seconds"].as_f64())?;
    // a run started from another (`initial_from`) also costs what that run
    // spent to reach its checkpoint
    let source = s["started_from"]["source_wall_seconds"]
        .as_f64()
        .unwrap_or(0.0);
    Some(wall.max(s["phase_seconds"]["total"].as_f64().unwrap_or(0.0)) + source)
}

/// Claim on a run directory, held while a run is driven: the file
/// `<run dir>.lock` beside it holds this process's id and is removed on drop.
/// A lock whose process is gone (no `/proc/<pid>`) is stale and taken over;
/// where `/proc` does not exist every lock counts as stale, so the guard is
/// best-effort there.
pub struct RunLock(PathBuf);

impl RunLock {
    pub fn claim(out: &Path) -> Result<Self> {
        let path = PathBuf::from(format!("{}.lock", out.display()));
        let me = std::process::id().to_string();
        if let Ok(pid) = std::fs::read_to_string(&path) {
            let pid = pid.trim();
            if pid != me && !pid.is_empty() && Path::new("/proc").join(pid).exists() {
                bail!(
                    "{} is in use by process {pid} (another `cargo xtask validate`?); \
                     if that process is not a validation run, remove {}",
                    out.display(),
                    path.display()
                );
            }
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(&path, &me)?;
        Ok(Self(path))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Steps between the checkpoints of validation runs.
const CHECKPOINT_EVERY: u64 = 2000;

/// Whether a row's overrides set the checkpoint cadence themselves (then the
/// xtask's default [`CHECKPOINT_EVERY`] is not added: the later `--set` wins).
fn sets_checkpoint_cadence(set: &[String]) -> bool {
    set.iter().any(|s| {
        s.split_once('=')
            .is_some_and(|(path, _)| path.trim() == "output.checkpoint_every_steps")
    })
}

/// Run (or reuse, or resume) one case; returns its summary.json.
pub fn run_case(
    bin: &Path,
    case: &Path,
    set: &[String],
    out: &Path,
    fresh: bool,
    threads: Option<usize>,
) -> Result<serde_json::Value> {
    // the binary's build (commit, tree state, profile) is part of the
    // stamp: a run of another build is neither reused nor resumed
    let build = binary_build(bin)?;
    let stamp = format!("{build}\n{}\n{}\n", case.display(), set.join("\n"));
    let stamp_path = out.join("inputs.txt");
    let summary_path = out.join("summary.json");
    let case_text =
        std::fs::read_to_string(case).with_context(|| format!("reading {}", case.display()))?;
    let stamp = format!("{stamp}{case_text}");
    if !fresh
        && summary_path.exists()
        && std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str())
    {
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary_path)?)?;
        eprintln!("reusing {}", out.display());
        return Ok(s);
    }
    // one process drives a run directory at a time (a second `validate`
    // would otherwise resume or delete a run that is still going)
    let _lock = RunLock::claim(out)?;
    // an interrupted run of the same inputs continues from its newest checkpoint
    let same_inputs = std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str());
    let has_checkpoint = std::fs::read_dir(out).is_ok_and(|d| {
        d.filter_map(|e| e.ok())
            .any(|e| e.file_name().to_string_lossy().starts_with("checkpoint_"))
    });
    let mut cmd = Command::new(bin);
    // relative paths in a run's overrides (`initial_from`) are taken from
    // the workspace root, wherever `cargo xtask` is called from
    cmd.current_dir(crate::root());
    if let Some(n) = threads {
        cmd.env("RAYON_NUM_THREADS", n.to_string());
    }
    if !fresh && same_inputs && has_checkpoint && !summary_path.exists() {
        eprintln!("resuming {} from its newest checkpoint", out.display());
        cmd.arg("resume").arg(out).arg("--quiet");
    } else {
        if out.exists() {
            std::fs::remove_dir_all(out)?;
        }
        std::fs::create_dir_all(out)?;
        std::fs::write(&stamp_path, &stamp)?;
        run_args(&mut cmd, case, out, set);
        // checkpoints so that an interrupted long run resumes instead of
        // restarting, unless the row sets its own cadence (a later --set
        // wins, so the default must not follow the row's)
        if !sets_checkpoint_cadence(set) {
            cmd.arg("--set").arg(format!(
                "output.checkpoint_every_steps=Some({CHECKPOINT_EVERY})"
            ));
        }
    }
    let o = cmd.output().context("running isph")?;
    std::fs::write(out.join("stderr.txt"), &o.stderr)?;
    if !summary_path.exists() {
        bail!(
            "{} produced no summary.json: {}",
            case.display(),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    Ok(serde_json::from_str(&std::fs::read_to_string(
        &summary_path,
    )?)?)
}

/// `run CASE --quiet --out OUT --set S…`: the arguments of a quiet run of
/// `case` with the overrides `set` (every caller of the binary's `run`).
pub fn run_args(
    cmd: &mut std::process::Command,
    case: impl AsRef<std::ffi::OsStr>,
    out: &Path,
    set: &[impl AsRef<std::ffi::OsStr>],
) {
    cmd.arg("run")
        .arg(case)
        .arg("--quiet")
        .arg("--out")
        .arg(out);
    for s in set {
        cmd.arg("--set").arg(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_row_that_sets_its_checkpoint_cadence_keeps_it() {
        let v = |xs: &[&str]| xs.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert!(sets_checkpoint_cadence(&v(&[
            "resolution=40",
            "output.checkpoint_every_steps=Some(500)"
        ])));
        assert!(sets_checkpoint_cadence(&v(&[
            " output.checkpoint_every_steps = None"
        ])));
        assert!(!sets_checkpoint_cadence(&v(&[
            "resolution=40",
            "t_end=310.0"
        ])));
        // another field with the same prefix is not the cadence
        assert!(!sets_checkpoint_cadence(&v(&[
            "output.checkpoint_every_steps_x=1"
        ])));
    }

    #[test]
    fn cost_of_a_resumed_run_counts_every_process() {
        let v = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap();
        // a run that was not resumed: its own wall time
        let one = v(
            r#"{"wall_seconds": 12.0, "wall_seconds_total": 12.0, "phase_seconds": {"total": 11.5}}"#,
        );
        assert_eq!(wall_of(&one), Some(12.0));
        // resumed: all processes
        let two = v(
            r#"{"wall_seconds": 5.0, "wall_seconds_total": 40.0, "phase_seconds": {"total": 38.0}}"#,
        );
        assert_eq!(wall_of(&two), Some(40.0));
        // resumed from a checkpoint older than the field: at least the step time of all processes
        let old = v(r#"{"wall_seconds": 5.0, "phase_seconds": {"total": 38.0}}"#);
        assert_eq!(wall_of(&old), Some(38.0));
        // started from another run: plus that run's cost to its checkpoint
        let from = v(
            r#"{"wall_seconds": 5.0, "wall_seconds_total": 5.0, "phase_seconds": {"total": 4.0},
                "started_from": {"checkpoint": "c.h5", "time": 1.0, "source_wall_seconds": 30.0}}"#,
        );
        assert_eq!(wall_of(&from), Some(35.0));
    }

    #[test]
    fn run_lock_refuses_a_live_owner_and_takes_over_a_stale_one() {
        let dir = std::env::temp_dir().join(format!("xtask-lock-{}", std::process::id()));
        let out = dir.join("run");
        let lock = dir.join("run.lock");
        std::fs::create_dir_all(&dir).unwrap();
        // pid 1 is alive on every Linux system
        std::fs::write(&lock, "1").unwrap();
        if Path::new("/proc/1").exists() {
            let e = RunLock::claim(&out)
                .err()
                .expect("a live owner must be refused");
            assert!(e.to_string().contains("in use by process 1"), "{e}");
        }
        // a pid that cannot exist (above the kernel's pid_max limit of 2^22)
        std::fs::write(&lock, "4294967295").unwrap();
        {
            let _l = RunLock::claim(&out).expect("a stale lock is taken over");
            assert_eq!(
                std::fs::read_to_string(&lock).unwrap(),
                std::process::id().to_string()
            );
        }
        assert!(!lock.exists(), "the lock is removed on drop");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
