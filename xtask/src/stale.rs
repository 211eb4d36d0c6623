//! `cargo xtask stale [--check]` (also `cargo xtask validate --stale`):
//! which reports in `validation/reports/` no longer describe the code.
//!
//! A report is current when the commit its runs were built at (its
//! provenance line) has the same sources as `HEAD` for everything the runs
//! depend on: `crates/`, `Cargo.toml`, `Cargo.lock` (and a
//! `rust-toolchain[.toml]`), the case files its validation matrices run and
//! the case folders in `validation/`, Markdown files there excepted (a
//! case's README is read by no run). A report without a provenance line, or
//! built from a modified tree, cannot be tied to a commit and is listed as
//! such.
//!
//! **Results-identical.** A report whose commit differs from `HEAD` *only*
//! in the build's sources (`crates/`, the manifests, the toolchain file) is
//! listed as `current (results-identical)` when fingerprint attestations
//! ([`crate::attest`], `validation/fingerprints/<key>.txt`) exist for the key
//! of its commit's tree and for `HEAD`'s, and [`attest::compare`] finds them
//! in agreement: same machine, CPU model and `rustc`; every fingerprint row
//! both ran on the same inputs has the same state digest, steps, status and
//! particle count; every metric both report has the same bits; no row the
//! report's build ran is refused by `HEAD`'s. The comparison covers *all*
//! rows, not only those of the report's cases: the scheme variants (solvers,
//! projections, viscous steps, outlets) are each exercised on one scene, and
//! a report's matrix may run them on another; a difference anywhere means the
//! change is not behaviour-neutral. In addition every case file the report's
//! matrices run must have at least one row compared bit-identical (a case
//! without a fingerprint row, or whose rows the old build refused, has no
//! evidence). A change to a report's case files or to its `validation/<case>/`
//! folder makes it STALE whatever the attestations say.
//!
//! What this does and does not show: the two builds produce bit-identical
//! states and metrics for a few dozen steps of every scene and variant, at
//! small resolutions, on the machine that wrote the attestations. It does not
//! prove runs of thousands of steps identical: code first taken late in a run
//! (a steady state or `t_end` reached, statistics windows that open after the
//! fingerprint's steps, shedding that has not started, particles that reach
//! the outlet, checkpoint/restart, `initial_from`, snapshots), other
//! resolutions, and options no row selects are not exercised; nor does it
//! cover the metrics that `cargo xtask validate` derives itself (xtask is not
//! a dependency of a report here, before or after this rule). It is a strong
//! test for changes meant to leave existing scenes alone (a new boundary
//! model, a refactor), not a replacement for re-running reports whose
//! physics changed. A report run on another machine is excused by
//! attestations of this one: the claim is about the two builds, not about
//! that machine's floating point.

use crate::attest::{self, Attestation};
use crate::matrix;
use crate::report::git;
use anyhow::{bail, Result};
use std::collections::BTreeSet;
use std::path::Path;

/// What the staleness check found for one report.
#[derive(Debug, PartialEq)]
pub enum State {
    /// Built at a commit whose dependencies equal `HEAD`'s.
    Current { commit: String },
    /// Built at `commit`, whose build sources differ from `HEAD`'s, but the
    /// fingerprint attestations of the two agree (`justified_by`: which
    /// pair, per build).
    ResultsIdentical {
        commit: String,
        justified_by: Vec<String>,
    },
    /// Built at `commit`; `changed` files it depends on differ since, and
    /// `why` no attestation excuses it.
    Stale {
        commit: String,
        changed: Vec<String>,
        why: String,
    },
    /// The runs were built from a tree with uncommitted changes.
    Modified { commit: String },
    /// No provenance line: the report predates provenance records.
    Unknown,
}

impl State {
    pub fn is_current(&self) -> bool {
        matches!(self, State::Current { .. } | State::ResultsIdentical { .. })
    }

    /// A one-word name of the state (`current`, `results-identical`,
    /// `STALE`, `MODIFIED`, `UNKNOWN`).
    pub fn word(&self) -> &'static str {
        match self {
            State::Current { .. } => "current",
            State::ResultsIdentical { .. } => "results-identical",
            State::Stale { .. } => "STALE",
            State::Modified { .. } => "MODIFIED",
            State::Unknown => "UNKNOWN",
        }
    }
}

/// The builds a report's provenance line names: `(commit, tree)` pairs,
/// from every ``built at commit `<sha>` (<tree>, <profile>)`` in it.
pub fn builds_of(report: &str) -> Vec<(String, String)> {
    const KEY: &str = "built at commit `";
    let mut out = Vec::new();
    let mut rest = report;
    while let Some(i) = rest.find(KEY) {
        rest = &rest[i + KEY.len()..];
        let Some(end) = rest.find('`') else { break };
        let commit = rest[..end].to_string();
        let tree = rest[end + 1..]
            .trim_start()
            .strip_prefix('(')
            .and_then(|r| r.split([',', ')']).next())
            .unwrap_or("unknown")
            .trim()
            .to_string();
        out.push((commit, tree));
        rest = &rest[end..];
    }
    out
}

/// The case folder a report's section heading names
/// (`## Title (`name`)`), if the line is one.
pub fn section_case(line: &str) -> Option<&str> {
    line.strip_prefix("## ")?
        .trim_end()
        .strip_suffix("`)")?
        .rsplit_once("(`")
        .map(|(_, n)| n)
}

/// The case folders a report has sections for (`## Title (`name`)`).
pub fn cases_of(report: &str) -> Vec<String> {
    let out: BTreeSet<String> = report
        .lines()
        .filter_map(section_case)
        .map(str::to_string)
        .collect();
    out.into_iter().collect()
}

/// The case files the validation matrices of `cases` run (as in
/// `validation/<case>/validation.ron` at the working tree).
fn case_files(root: &Path, cases: &[String]) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for c in cases {
        if let Ok(spec) = matrix::load(&root.join("validation").join(c).join("validation.ron")) {
            out.extend(
                std::iter::once(&spec.case)
                    .chain(spec.runs.iter().filter_map(|r| r.case.as_ref()))
                    .cloned(),
            );
        }
    }
    out
}

/// Everything the runs of `cases` depend on, as paths for `git diff`.
fn dependencies(root: &Path, cases: &[String]) -> Vec<String> {
    let mut paths: BTreeSet<String> = attest::KEY_PATHS.iter().map(|s| s.to_string()).collect();
    for c in cases {
        paths.insert(format!("validation/{c}"));
    }
    for case_file in case_files(root, cases) {
        if let Some(dir) = Path::new(&case_file).parent() {
            paths.insert(dir.display().to_string());
        }
    }
    paths.into_iter().collect()
}

/// Whether `path` (from `git diff --name-only`) is documentation that no
/// run reads: a Markdown file in a case or validation folder (a case's
/// README). Files under `crates/` always count (they build the binary).
fn is_documentation(path: &str) -> bool {
    path.ends_with(".md") && !path.starts_with("crates/")
}

/// Whether `path` (from `git diff --name-only`) is a source of the build
/// (one of [`attest::KEY_PATHS`] or under one).
fn is_build_source(path: &str) -> bool {
    attest::KEY_PATHS
        .iter()
        .any(|k| path == *k || path.starts_with(&format!("{k}/")))
}

/// Why a report built at `commit`, whose build sources (only) differ from
/// `HEAD`'s, still describes `HEAD`: the attestation pair and what it
/// compared; `Err` says why not.
fn results_identical(
    root: &Path,
    commit: &str,
    cases: &[String],
) -> std::result::Result<String, String> {
    let key = |c: &str| attest::key_at(root, c).map_err(|e| e.to_string());
    let (old_key, new_key) = (key(commit)?, key("HEAD")?);
    let load = |k: &str, what: &str| match Attestation::load(root, k) {
        Ok(Some(a)) => Ok(a),
        Ok(None) => Err(format!(
            "no fingerprint attestation {}/{k}.txt for the build of {what}",
            attest::DIR
        )),
        Err(e) => Err(format!("{e:#}")),
    };
    let old = load(&old_key, attest::short(commit))?;
    let new = load(&new_key, "HEAD")?;
    justify(&old, &new, &case_files(root, cases))
}

/// The rule of [`results_identical`] on two attestations (of the report's
/// build and of HEAD's) and the case files the report's matrices run.
pub fn justify(
    old: &Attestation,
    new: &Attestation,
    case_files: &BTreeSet<String>,
) -> std::result::Result<String, String> {
    let pair = format!(
        "{}.txt (built at {}) against {}.txt (built at {})",
        old.key,
        attest::short(&old.commit),
        new.key,
        attest::short(&new.commit)
    );
    let c = attest::compare(old, new);
    if let Some(why) = c.incomparable {
        return Err(format!("{pair}: {why}"));
    }
    if !c.differences.is_empty() {
        return Err(format!(
            "{pair}: {} difference(s): {}{}",
            c.differences.len(),
            c.differences
                .iter()
                .take(3)
                .cloned()
                .collect::<Vec<_>>()
                .join("; "),
            if c.differences.len() > 3 { "; …" } else { "" }
        ));
    }
    let rows = crate::fingerprint::rows();
    let uncovered: Vec<&str> = case_files
        .iter()
        .filter(|f| {
            !rows
                .iter()
                .any(|(label, case, _)| case == f && c.identical.contains(*label))
        })
        .map(String::as_str)
        .collect();
    if !uncovered.is_empty() {
        return Err(format!(
            "{pair}: no fingerprint row of {} compared",
            uncovered.join(", ")
        ));
    }
    Ok(format!(
        "fingerprints {pair}: {} rows bit-identical{}",
        c.identical.len(),
        if c.not_compared.is_empty() {
            String::new()
        } else {
            format!(", not compared: {}", c.not_compared.join("; "))
        }
    ))
}

/// The state of one report's text.
pub fn state_of(root: &Path, report: &str) -> State {
    let builds = builds_of(report);
    if builds.is_empty() {
        return State::Unknown;
    }
    let cases = cases_of(report);
    let paths = dependencies(root, &cases);
    let mut changed = BTreeSet::new();
    let mut justified_by = Vec::new();
    let mut why = Vec::new();
    for (commit, tree) in &builds {
        if tree != "clean" {
            return State::Modified {
                commit: commit.clone(),
            };
        }
        let mut args = vec!["diff", "--name-only", commit.as_str(), "HEAD", "--"];
        args.extend(paths.iter().map(String::as_str));
        let Some(out) = git(root, &args) else {
            return State::Stale {
                commit: commit.clone(),
                changed: vec![format!("(commit {commit} not in this repository)")],
                why: "its sources cannot be compared".into(),
            };
        };
        let here: Vec<String> = out
            .lines()
            .filter(|p| !is_documentation(p))
            .map(str::to_string)
            .collect();
        if here.is_empty() {
            continue;
        }
        if here.iter().any(|p| !is_build_source(p)) {
            why.push("its case or validation files changed".to_string());
        } else {
            match results_identical(root, commit, &cases) {
                Ok(j) => justified_by.push(j),
                Err(e) => why.push(e),
            }
        }
        changed.extend(here);
    }
    let commit = builds[0].0.clone();
    if changed.is_empty() {
        State::Current { commit }
    } else if why.is_empty() {
        State::ResultsIdentical {
            commit,
            justified_by,
        }
    } else {
        State::Stale {
            commit,
            changed: changed.into_iter().collect(),
            why: why.join("; "),
        }
    }
}

/// `cargo xtask stale [--check]`: list every report with its state; with
/// `--check`, fail when one is not current.
pub fn stale(args: &[String], root: &Path) -> Result<()> {
    let check = args.iter().any(|a| a == "--check");
    if let Some(a) = args.iter().find(|a| *a != "--check" && *a != "--stale") {
        bail!("unknown argument {a} (usage: cargo xtask stale [--check])");
    }
    let dir = root.join("validation/reports");
    let mut files: Vec<_> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "md"))
        .collect();
    files.sort();
    let head = git(root, &["rev-parse", "--short", "HEAD"]).unwrap_or_else(|| "?".into());
    println!("reports against HEAD {head}:\n");
    let mut not_current = 0;
    for f in &files {
        let text = std::fs::read_to_string(f)?;
        let state = state_of(root, &text);
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let short = |c: &str| c.get(..10).unwrap_or(c).to_string();
        let line = match &state {
            State::Current { commit } => format!("current   (built at {})", short(commit)),
            State::ResultsIdentical {
                commit,
                justified_by,
            } => format!(
                "current   (results-identical: built at {}; {})",
                short(commit),
                justified_by.join("; ")
            ),
            State::Stale {
                commit,
                changed,
                why,
            } => format!(
                "STALE     (built at {}; {} file(s) it depends on changed since: {}{}; {why})",
                short(commit),
                changed.len(),
                changed
                    .iter()
                    .take(3)
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", "),
                if changed.len() > 3 { ", …" } else { "" }
            ),
            State::Modified { commit } => format!(
                "MODIFIED  (built at {} from a tree with uncommitted changes)",
                short(commit)
            ),
            State::Unknown => format!(
                "UNKNOWN   (no provenance line; file last committed {})",
                git(
                    root,
                    &[
                        "log",
                        "-1",
                        "--format=%h %ad",
                        "--date=short",
                        "--",
                        &f.display().to_string()
                    ]
                )
                .filter(|s| !s.is_empty())
                .unwrap_or_else(|| "never".into())
            ),
        };
        if !state.is_current() {
            not_current += 1;
        }
        println!("{name:<45} {line}");
    }
    println!(
        "\n{} of {} reports current",
        files.len() - not_current,
        files.len()
    );
    if check && not_current > 0 {
        bail!("{not_current} report(s) not current");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn provenance_and_cases_are_read_back() {
        let r = "# Validation report\n\nProvenance: every run by `isph` built at commit `abc123` (clean, release). Workspace …\n\n\
                 ## Open channel, Re = 50 (`open_channel`)\n\n## Lid-driven cavity (`cavity`)\n";
        assert_eq!(
            builds_of(r),
            vec![("abc123".to_string(), "clean".to_string())]
        );
        assert_eq!(
            cases_of(r),
            vec!["cavity".to_string(), "open_channel".to_string()]
        );
        let two = "runs by more than one build: built at commit `a1` (clean, release) ran x/y; built at commit `b2` (modified, release) ran z";
        assert_eq!(
            builds_of(two),
            vec![
                ("a1".to_string(), "clean".to_string()),
                ("b2".to_string(), "modified".to_string())
            ]
        );
        assert!(builds_of("no provenance here").is_empty());
    }

    #[test]
    fn a_report_without_provenance_or_from_a_modified_tree_is_not_current() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        assert_eq!(state_of(&root, "## X (`cavity`)\n"), State::Unknown);
        let m = "built at commit `0000000000000000000000000000000000000000` (modified, release)";
        assert!(matches!(state_of(&root, m), State::Modified { .. }));
        // a report built at HEAD from a clean tree is current
        let head = git(&root, &["rev-parse", "HEAD"]).expect("the tests run in a git checkout");
        let at_head = format!("built at commit `{head}` (clean, release)\n## X (`cavity`)\n");
        assert_eq!(state_of(&root, &at_head), State::Current { commit: head });
    }

    #[test]
    fn build_sources_are_told_from_case_files() {
        assert!(is_build_source("crates/isph-core/src/lib.rs"));
        assert!(is_build_source("Cargo.lock"));
        assert!(is_build_source("rust-toolchain.toml"));
        assert!(!is_build_source("cases/cavity/case.ron"));
        assert!(!is_build_source("validation/cavity/validation.ron"));
        assert!(!is_build_source("crates-old/x.rs"));
    }

    fn att(commit: &str, state: &str, rows: &[&str]) -> Attestation {
        let text = format!(
            "key k{commit}\ncommit {commit}\nrows_at {commit}\nprofile release\narch a\nos o\ncpu c\nrustc r\n{}",
            rows.iter()
                .map(|l| format!("row {l} input 01 state {state} steps 1 status ok particles 1\n  m 3ff0000000000000\n"))
                .collect::<String>()
        );
        Attestation::parse(&text).unwrap()
    }

    #[test]
    fn a_case_readme_is_documentation_a_case_file_is_not() {
        assert!(is_documentation("cases/towed_cylinder/README.md"));
        assert!(!is_documentation("cases/towed_cylinder/case.ron"));
        assert!(!is_documentation("validation/cavity/ghia_u.csv"));
        assert!(!is_documentation("crates/isph-core/README.md"));
    }

    #[test]
    fn results_identical_needs_agreement_and_a_row_of_every_case_file() {
        let files = |f: &[&str]| f.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
        let cavity = files(&["cases/cavity/case.ron"]);
        let old = att("c1", "aa", &["cavity", "taylor_green"]);
        let ok = justify(&old, &att("c2", "aa", &["cavity", "taylor_green"]), &cavity).unwrap();
        assert!(
            ok.contains(
                "kc1.txt (built at c1) against kc2.txt (built at c2): 2 rows bit-identical"
            ),
            "{ok}"
        );
        // a differing row anywhere (not only the report's) is a difference
        let mut new = att("c2", "aa", &["cavity"]);
        new.rows.extend(att("c2", "bb", &["taylor_green"]).rows);
        let e = justify(&old, &new, &cavity).unwrap_err();
        assert!(e.contains("taylor_green: state aa → bb"), "{e}");
        // a case file of the report without a compared row: no evidence
        let both = att("c2", "aa", &["cavity", "taylor_green"]);
        let e = justify(
            &old,
            &both,
            &files(&["cases/cavity/case.ron", "cases/cylinder_channel/case.ron"]),
        )
        .unwrap_err();
        assert!(
            e.contains("no fingerprint row of cases/cylinder_channel/case.ron"),
            "{e}"
        );
    }
}
