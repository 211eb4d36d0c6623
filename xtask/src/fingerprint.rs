//! `cargo xtask fingerprint`: a short run of every case and of the scheme
//! variants that take other code paths, reduced to the final state's digest
//! (`summary.json`'s `state_digest`) and a digest of its metrics. Two builds
//! whose fingerprints agree produced bit-identical states and metrics on
//! every row: the check behind a refactor that must not change behaviour.
//!
//! The digests are those of one machine: floating-point results may differ
//! between CPUs (faer picks its SIMD path at run time), so compare files
//! written on the same machine.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

/// (label, case, overrides): every case at a small resolution and a few
/// dozen steps, then the options that select other branches of the step.
fn rows() -> Vec<(&'static str, &'static str, Vec<&'static str>)> {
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
    ]
}

/// FNV-1a over bytes (the metrics' JSON text).
fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

pub fn fingerprint(args: &[String], root: &Path) -> Result<()> {
    let mut write: Option<PathBuf> = None;
    let mut check: Option<PathBuf> = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--write" => write = Some(it.next().context("--write expects a file")?.into()),
            "--check" => check = Some(it.next().context("--check expects a file")?.into()),
            other => bail!("unknown argument {other} (fingerprint [--write FILE] [--check FILE])"),
        }
    }
    let bin = crate::runs::build_isph(root)?;
    let target = crate::runs::target_dir(root);
    let mut lines = Vec::new();
    for (label, case, set) in rows() {
        let out = target.join("fingerprint").join(label);
        if out.exists() {
            std::fs::remove_dir_all(&out)?;
        }
        let mut cmd = Command::new(&bin);
        cmd.current_dir(root)
            .arg("run")
            .arg(case)
            .arg("--quiet")
            .arg("--out")
            .arg(&out);
        for s in &set {
            cmd.arg("--set").arg(s);
        }
        let o = cmd.output().context("running isph")?;
        let summary = out.join("summary.json");
        if !summary.exists() {
            bail!(
                "{label}: no summary.json: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary)?)?;
        let metrics = serde_json::to_string(&s["metrics"])?;
        let line = format!(
            "{label:<40} state {} steps {:>4} status {:<8} particles {:>6} metrics {:016x}",
            s["state_digest"].as_str().unwrap_or("-"),
            s["steps"],
            s["status"].as_str().unwrap_or("?"),
            s["particles"],
            fnv(metrics.as_bytes())
        );
        println!("{line}");
        lines.push(line);
    }
    let text = lines.join("\n") + "\n";
    if let Some(w) = write {
        std::fs::write(&w, &text).with_context(|| format!("writing {}", w.display()))?;
    }
    if let Some(c) = check {
        let old =
            std::fs::read_to_string(&c).with_context(|| format!("reading {}", c.display()))?;
        let mut differ = 0;
        for (a, b) in old.lines().zip(text.lines()) {
            if a != b {
                differ += 1;
                println!("DIFFERS\n  was {a}\n  now {b}");
            }
        }
        if old.lines().count() != text.lines().count() {
            bail!(
                "{} has {} rows, this build {}",
                c.display(),
                old.lines().count(),
                text.lines().count()
            );
        }
        if differ > 0 {
            bail!(
                "{differ} of {} rows differ from {}",
                lines.len(),
                c.display()
            );
        }
        println!("all {} rows bit-identical to {}", lines.len(), c.display());
    }
    Ok(())
}
