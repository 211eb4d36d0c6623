//! `cargo xtask stale [--check]` (also `cargo xtask validate --stale`):
//! which reports in `validation/reports/` no longer describe the code.
//!
//! A report is current when the commit its runs were built at (its
//! provenance line) has the same sources as `HEAD` for everything the runs
//! depend on: `crates/`, `Cargo.toml`, `Cargo.lock`, the case files its
//! validation matrices run and the case folders in `validation/`. A report
//! without a provenance line, or built from a modified tree, cannot be tied
//! to a commit and is listed as such.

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
    /// Built at `commit`; `changed` files it depends on differ since.
    Stale {
        commit: String,
        changed: Vec<String>,
    },
    /// The runs were built from a tree with uncommitted changes.
    Modified { commit: String },
    /// No provenance line: the report predates provenance records.
    Unknown,
}

impl State {
    pub fn is_current(&self) -> bool {
        matches!(self, State::Current { .. })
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

/// Everything the runs of `cases` depend on, as paths for `git diff`.
fn dependencies(root: &Path, cases: &[String]) -> Vec<String> {
    let mut paths: BTreeSet<String> = ["crates", "Cargo.toml", "Cargo.lock"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for c in cases {
        paths.insert(format!("validation/{c}"));
        if let Ok(spec) = matrix::load(&root.join("validation").join(c).join("validation.ron")) {
            for case_file in
                std::iter::once(&spec.case).chain(spec.runs.iter().filter_map(|r| r.case.as_ref()))
            {
                if let Some(dir) = Path::new(case_file).parent() {
                    paths.insert(dir.display().to_string());
                }
            }
        }
    }
    paths.into_iter().collect()
}

/// The state of one report's text.
pub fn state_of(root: &Path, report: &str) -> State {
    let builds = builds_of(report);
    if builds.is_empty() {
        return State::Unknown;
    }
    let paths = dependencies(root, &cases_of(report));
    let mut changed = BTreeSet::new();
    for (commit, tree) in &builds {
        if tree != "clean" {
            return State::Modified {
                commit: commit.clone(),
            };
        }
        let mut args = vec!["diff", "--name-only", commit.as_str(), "HEAD", "--"];
        args.extend(paths.iter().map(String::as_str));
        match git(root, &args) {
            Some(out) => changed.extend(out.lines().map(str::to_string)),
            None => {
                return State::Stale {
                    commit: commit.clone(),
                    changed: vec![format!("(commit {commit} not in this repository)")],
                }
            }
        }
    }
    let commit = builds[0].0.clone();
    if changed.is_empty() {
        State::Current { commit }
    } else {
        State::Stale {
            commit,
            changed: changed.into_iter().collect(),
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
            State::Stale { commit, changed } => format!(
                "STALE     (built at {}; {} file(s) it depends on changed since: {}{})",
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
}
