//! `cargo xtask fingerprint`: a short run of every case and of the scheme
//! variants that take other code paths, reduced to the final state's digest
//! (`summary.json`'s `state_digest`) and a digest of its metrics. Two builds
//! whose fingerprints agree produced bit-identical states and metrics on
//! every row: the check behind a refactor that must not change behaviour.
//!
//! The digests are those of one machine: floating-point results may differ
//! between CPUs (faer picks its SIMD path at run time), so compare files
//! written on the same machine.
//!
//! `--attest` writes the rows bit-exactly to `validation/fingerprints/<key>.txt`
//! ([`crate::attest`]), from a clean tree only; `--binary PATH [--commit SHA]`
//! runs today's rows and case files with another build of `isph` (e.g. one
//! built at the commit of an old report), recording a row whose options
//! that build refuses (exit code 2) as absent.

use crate::attest::{self, Attestation, Machine, Row};
use crate::report::git;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// (label, case, overrides): every case at a small resolution and a few
/// dozen steps, then the options that select other branches of the step.
pub fn rows() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
    let tg = "cases/taylor_green/case.ron";
    let po = "cases/poiseuille/case.ron";
    let oc = "cases/open_channel/case.ron";
    let sc = "cases/square_cylinder/case.ron";
    let sa = "cases/square_array/case.ron";
    vec![
        (
            "taylor_green",
            tg,
            vec!["resolution=24", "time.max_steps=Some(30)"],
        ),
        (
            "taylor_green_stepstart",
            tg,
            vec![
                "resolution=24",
                "time.max_steps=Some(30)",
                "time.projection=StepStart",
            ],
        ),
        (
            "taylor_green_midpoint_passes2_gradcorr",
            tg,
            vec![
                "resolution=24",
                "time.max_steps=Some(30)",
                "time.viscous_step=Midpoint",
                "ppe.passes=2",
                "kernel.gradient_correction=true",
            ],
        ),
        (
            "taylor_green_cholesky_corrected",
            tg,
            vec![
                "resolution=20",
                "time.max_steps=Some(20)",
                "ppe.solver=Cholesky",
                "kernel.viscous=MorrisCorrected",
            ],
        ),
        (
            "poiseuille",
            po,
            vec!["resolution=20", "time.max_steps=Some(40)"],
        ),
        (
            "poiseuille_stepend_jacobi",
            po,
            vec![
                "resolution=20",
                "time.max_steps=Some(40)",
                "time.projection=StepEnd",
                "ppe.solver=PcgJacobi",
            ],
        ),
        (
            "channel_rdf",
            "cases/channel_rdf/case.ron",
            vec!["resolution=20", "time.max_steps=Some(40)"],
        ),
        (
            "cavity",
            "cases/cavity/case.ron",
            vec![
                "resolution=24",
                "time.max_steps=Some(40)",
                "ppe.solver=PcgIc0",
            ],
        ),
        (
            "open_channel",
            oc,
            vec!["resolution=16", "time.max_steps=Some(60)"],
        ),
        (
            "open_channel_lagged_frozen_stepend",
            oc,
            vec![
                "resolution=16",
                "time.max_steps=Some(60)",
                "open.outlet=Frozen",
                "open.pressure=Lagged",
                "ppe.passes=2",
                "ppe.density_relaxation=0.05",
                "time.projection=StepEnd",
            ],
        ),
        (
            "square_array",
            sa,
            vec![
                "resolution=8",
                "time.max_steps=Some(40)",
                "analysis.BluffBody.start=0.0",
            ],
        ),
        (
            "square_array_stepend_midpoint",
            sa,
            vec![
                "resolution=8",
                "time.max_steps=Some(40)",
                "analysis.BluffBody.start=0.0",
                "time.projection=StepEnd",
                "time.viscous_step=Midpoint",
            ],
        ),
        (
            "square_cylinder",
            sc,
            vec![
                "resolution=6",
                "domain.hi=(24.0, 8.0)",
                "bodies.0.centre=(6.0, 4.0)",
                "time.max_steps=Some(60)",
                "analysis.BluffBody.start=0.0",
                "ppe.density_relaxation=0.0",
                "ppe.density_relaxation_time=Some(0.5)",
            ],
        ),
        (
            "square_cylinder_stepend",
            sc,
            vec![
                "resolution=6",
                "domain.hi=(24.0, 8.0)",
                "bodies.0.centre=(6.0, 4.0)",
                "time.max_steps=Some(60)",
                "analysis.BluffBody.start=0.0",
                "time.projection=StepEnd",
                "ppe.passes=2",
                "kernel.gradient_correction=true",
            ],
        ),
        (
            "square_cylinder_b4",
            "cases/square_cylinder_b4/case.ron",
            vec![
                "resolution=6",
                "time.max_steps=Some(40)",
                "analysis.BluffBody.start=0.0",
            ],
        ),
        (
            "cylinder_channel",
            "cases/cylinder_channel/case.ron",
            vec![
                "resolution=8",
                "time.max_steps=Some(40)",
                "analysis.BluffBody.start=0.0",
            ],
        ),
        (
            // a towed body, crossing the periodic boundary within the steps
            "towed_cylinder",
            "cases/towed_cylinder/case.ron",
            vec![
                "resolution=8",
                "bodies.0.centre=(1.0, 4.0)",
                "time.max_steps=Some(40)",
                "analysis.BluffBody.start=0.0",
            ],
        ),
        (
            // a thin body towed through the fluid
            "towed_plate",
            "cases/towed_plate/case.ron",
            vec![
                "resolution=8",
                "time.max_steps=Some(40)",
                "analysis.BluffBody.start=0.0",
            ],
        ),
    ]
}

/// The options of `cargo xtask fingerprint`.
#[derive(Debug, Default)]
struct Options {
    write: Option<PathBuf>,
    check: Option<PathBuf>,
    attest: bool,
    binary: Option<PathBuf>,
    commit: Option<String>,
}

const USAGE: &str =
    "fingerprint [--write FILE] [--check FILE] [--attest] [--binary PATH [--commit SHA]]";

fn parse(args: &[String]) -> Result<Options> {
    let mut o = Options::default();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || {
            it.next()
                .cloned()
                .with_context(|| format!("{a} expects a value ({USAGE})"))
        };
        match a.as_str() {
            "--write" => o.write = Some(value()?.into()),
            "--check" => o.check = Some(value()?.into()),
            "--binary" => o.binary = Some(value()?.into()),
            "--commit" => o.commit = Some(value()?),
            "--attest" => o.attest = true,
            other => bail!("unknown argument {other} ({USAGE})"),
        }
    }
    if o.commit.is_some() && o.binary.is_none() {
        bail!("--commit names the commit of a --binary ({USAGE})");
    }
    Ok(o)
}

/// A digest of a row's inputs: the case file's path and bytes and the
/// overrides, so that attestations compare only rows run on equal inputs.
fn input_digest(root: &Path, case: &str, set: &[&str]) -> Result<String> {
    let mut bytes = format!("{case}\n").into_bytes();
    bytes.extend(std::fs::read(root.join(case)).with_context(|| format!("reading {case}"))?);
    for s in set {
        bytes.extend(format!("\n--set {s}").as_bytes());
    }
    Ok(format!("{:016x}", attest::fnv(&bytes)))
}

/// What one row's run gave: its summary, or why the binary refused it.
enum Outcome {
    Ran(serde_json::Value),
    Refused(String),
}

/// Run one row with `bin` into `out`.
fn run_row(bin: &Path, root: &Path, out: &Path, case: &str, set: &[&str]) -> Result<Outcome> {
    if out.exists() {
        std::fs::remove_dir_all(out)?;
    }
    let mut cmd = Command::new(bin);
    cmd.current_dir(root);
    crate::runs::run_args(&mut cmd, case, out, set);
    let o = cmd
        .output()
        .with_context(|| format!("running {}", bin.display()))?;
    let summary = out.join("summary.json");
    if summary.exists() {
        return Ok(Outcome::Ran(serde_json::from_str(
            &std::fs::read_to_string(&summary)?,
        )?));
    }
    let stderr = String::from_utf8_lossy(&o.stderr);
    let reason = stderr
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("no message")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    if o.status.code() == Some(2) {
        Ok(Outcome::Refused(format!("exit code 2: {reason}")))
    } else {
        bail!("no summary.json ({}): {stderr}", o.status)
    }
}

pub fn fingerprint(args: &[String], root: &Path) -> Result<()> {
    let opts = parse(args)?;
    let head = git(root, &["rev-parse", "HEAD"]).context("not in a git checkout")?;
    if opts.attest {
        let dirty = git(root, &["status", "--porcelain", "--untracked-files=no"])
            .context("git status failed")?;
        if !dirty.is_empty() {
            bail!("refusing --attest on a modified tree (commit first):\n{dirty}");
        }
    }
    let bin = match &opts.binary {
        Some(b) => b.clone(),
        None => crate::runs::build_isph(root)?,
    };
    let target = crate::runs::target_dir(root);
    let mut lines = Vec::new();
    let mut attested = BTreeMap::new();
    let mut builds = BTreeMap::new();
    for (label, case, set) in rows() {
        let input = input_digest(root, case, &set)?;
        let out = target.join("fingerprint").join(label);
        let line = match run_row(&bin, root, &out, case, &set).with_context(|| label.to_string())? {
            Outcome::Ran(s) => {
                let metrics = serde_json::to_string(&s["metrics"])?;
                builds
                    .entry(crate::report::build_of(&s["build"]).unwrap_or_else(|| "unknown".into()))
                    .or_insert_with(|| s["build"].clone());
                attested.insert(
                    label.to_string(),
                    Row::Ran {
                        input,
                        state: s["state_digest"].as_str().unwrap_or("-").to_string(),
                        steps: s["steps"].as_u64().unwrap_or(0),
                        status: s["status"].as_str().unwrap_or("?").to_string(),
                        particles: s["particles"].as_u64().unwrap_or(0),
                        metrics: attest::metric_bits(&s["metrics"]),
                    },
                );
                format!(
                    "{label:<40} state {} steps {:>4} status {:<8} particles {:>6} metrics {:016x}",
                    s["state_digest"].as_str().unwrap_or("-"),
                    s["steps"],
                    s["status"].as_str().unwrap_or("?"),
                    s["particles"],
                    attest::fnv(metrics.as_bytes())
                )
            }
            Outcome::Refused(reason) if opts.binary.is_some() => {
                attested.insert(
                    label.to_string(),
                    Row::Absent {
                        input,
                        reason: reason.clone(),
                    },
                );
                format!("{label:<40} absent ({reason})")
            }
            Outcome::Refused(reason) => bail!("{label}: this build refuses the row: {reason}"),
        };
        println!("{line}");
        lines.push(line);
    }
    let text = lines.join("\n") + "\n";
    if let Some(w) = &opts.write {
        std::fs::write(w, &text).with_context(|| format!("writing {}", w.display()))?;
    }
    if opts.attest {
        let build = match builds.len() {
            1 => builds.into_values().next().unwrap_or_default(),
            0 => bail!("no row ran: nothing to attest"),
            _ => bail!(
                "the rows were run by more than one build: {:?}",
                builds.keys()
            ),
        };
        write_attestation(root, &opts, &head, &build, attested)?;
    }
    if let Some(c) = &opts.check {
        check_against(c, &text)?;
    }
    Ok(())
}

/// Write the attestation of the build that ran `rows`.
fn write_attestation(
    root: &Path,
    opts: &Options,
    head: &str,
    build: &serde_json::Value,
    rows: BTreeMap<String, Row>,
) -> Result<()> {
    let commit = build["commit"].as_str().unwrap_or("unknown").to_string();
    if build["tree"].as_str() != Some("clean") {
        bail!("the binary was built from a modified tree ({build}): only a clean build can be attested");
    }
    match &opts.commit {
        Some(c) if !commit.starts_with(c.as_str()) => {
            bail!("--commit {c}, but the binary was built at {commit}")
        }
        // cargo does not rebuild for a commit that changes no source, so
        // the binary may name an earlier commit with the same dependency tree
        None if opts.binary.is_none()
            && attest::key_at(root, &commit)? != attest::key_at(root, head)? =>
        {
            bail!("the binary was built at {commit}, whose crates and manifests are not HEAD's")
        }
        _ => {}
    }
    let key = attest::key_at(root, &commit)?;
    let a = Attestation {
        key: key.clone(),
        commit,
        rows_at: head.to_string(),
        profile: build["profile"].as_str().unwrap_or("unknown").to_string(),
        machine: Machine::this(root),
        rows,
    };
    let path = Attestation::path(root, &key);
    if let Some(old) = Attestation::load(root, &key)? {
        let c = attest::compare(&old, &a);
        println!(
            "{} existed (built at {}): {}",
            path.display(),
            attest::short(&old.commit),
            if c.agrees() && old.rows == a.rows {
                "the same rows, bit-identical".to_string()
            } else {
                format!("replaced; {:?}", c)
            }
        );
    }
    std::fs::create_dir_all(root.join(attest::DIR))?;
    std::fs::write(&path, a.to_text()).with_context(|| format!("writing {}", path.display()))?;
    println!(
        "attestation: {} (key {key}, built at {}, {} rows, {} absent)",
        path.display(),
        a.commit,
        a.rows.len(),
        a.rows
            .values()
            .filter(|r| matches!(r, Row::Absent { .. }))
            .count()
    );
    Ok(())
}

/// `--check FILE`: compare this run's lines with a file an earlier build
/// wrote, by row label.
fn check_against(file: &Path, text: &str) -> Result<()> {
    let old =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let by_label = |t: &str| -> BTreeMap<String, String> {
        t.lines()
            .filter_map(|l| {
                l.split_whitespace()
                    .next()
                    .map(|k| (k.to_string(), l.to_string()))
            })
            .collect()
    };
    let (was, now) = (by_label(&old), by_label(text));
    let mut differ = 0;
    for (label, a) in &was {
        match now.get(label) {
            Some(b) if a == b => {}
            Some(b) => {
                differ += 1;
                println!("DIFFERS\n  was {a}\n  now {b}");
            }
            None => {
                differ += 1;
                println!("ONLY IN {}: {a}", file.display());
            }
        }
    }
    for (label, b) in &now {
        if !was.contains_key(label) {
            println!("NEW ROW (not in {}): {b}", file.display());
        }
    }
    if differ > 0 {
        bail!(
            "{differ} of {} rows differ from {}",
            was.len(),
            file.display()
        );
    }
    println!(
        "all {} rows of {} bit-identical{}",
        was.len(),
        file.display(),
        if now.len() > was.len() {
            " (this build runs more)"
        } else {
            ""
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options() {
        let a = |s: &[&str]| parse(&s.iter().map(|x| x.to_string()).collect::<Vec<_>>());
        let o = a(&["--attest", "--binary", "/b/isph", "--commit", "abc"]).unwrap();
        assert!(o.attest);
        assert_eq!(o.binary, Some(PathBuf::from("/b/isph")));
        assert_eq!(o.commit.as_deref(), Some("abc"));
        assert!(a(&["--commit", "abc"]).is_err());
        assert!(a(&["--binary"]).is_err());
        assert!(a(&["--frobnicate"]).is_err());
    }

    #[test]
    fn every_row_reads_a_case_file_and_the_labels_are_unique() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut seen = std::collections::BTreeSet::new();
        for (label, case, set) in rows() {
            assert!(seen.insert(label), "{label} twice");
            assert!(!label.contains(char::is_whitespace));
            let d = input_digest(&root, case, &set).unwrap();
            assert_eq!(d.len(), 16);
            assert_ne!(d, input_digest(&root, case, &set[1..]).unwrap());
        }
    }
}
