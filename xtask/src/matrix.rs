//! The validation matrix: the types of `validation/<case>/validation.ron`
//! (rows, checks, tables, plots) and the choice of the rows a tier runs.

use anyhow::{bail, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize)]
pub enum Tier {
    Smoke,
    Standard,
    Full,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Validation {
    pub case: String,
    pub title: String,
    pub reference: String,
    pub runs: Vec<RunSpec>,
    pub checks: Vec<Check>,
    #[serde(default)]
    pub convergence: Vec<Convergence>,
    /// Line profiles (CSV of a run) against reference points.
    #[serde(default)]
    pub profiles: Vec<ProfileCmp>,
    /// A point given by two metrics (e.g. a vortex centre) against a reference row.
    #[serde(default)]
    pub points: Vec<PointCmp>,
    /// Runs whose outcome (stable or stopped with a diagnosis) is tabulated.
    #[serde(default)]
    pub stability: Vec<Stability>,
    /// Error against wall time, with the Pareto-optimal runs marked.
    #[serde(default)]
    pub pareto: Vec<Pareto>,
    /// Runs against a base run of the same resolution (a longer domain,
    /// another outlet condition): relative changes of metrics, with a bound.
    #[serde(default)]
    pub comparisons: Vec<Comparison>,
    /// Published values (with where each was read) shown next to a run's
    /// metric: a table of deviations, no pass/fail (for values whose
    /// provenance is too weak for a check, e.g. read third-hand).
    #[serde(default)]
    pub literature: Vec<Literature>,
}

impl Validation {
    /// Labels referred to by checks, tables and comparisons that name no run
    /// of the spec (a typo would silently drop a check or a table row).
    pub fn unknown_labels(&self) -> Vec<String> {
        let known: std::collections::BTreeSet<&str> =
            self.runs.iter().map(|r| r.label.as_str()).collect();
        let mut refs: Vec<&str> = Vec::new();
        refs.extend(self.checks.iter().map(|c| c.run.as_str()));
        refs.extend(self.literature.iter().map(|l| l.run.as_str()));
        for c in &self.comparisons {
            refs.push(&c.base);
            refs.extend(c.runs.iter().map(String::as_str));
        }
        for r in self
            .convergence
            .iter()
            .map(|c| &c.runs)
            .chain(self.stability.iter().map(|s| &s.runs))
            .chain(self.pareto.iter().map(|p| &p.runs))
        {
            refs.extend(r.iter().map(String::as_str));
        }
        let mut bad: Vec<String> = refs
            .into_iter()
            .filter(|l| !known.contains(l))
            .map(String::from)
            .collect();
        bad.sort();
        bad.dedup();
        bad
    }
}

/// One published value against a run's metric.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Literature {
    pub run: String,
    pub metric: String,
    pub value: f64,
    /// Who computed it, and where it was read (quote in the case's reference file).
    pub source: String,
}

/// Relative change `|m_run − m_base| / |m_base|` of each metric; a check
/// (pass when below `max_rel` and both runs ended ok) when `max_rel` is set.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    pub title: String,
    pub base: String,
    pub runs: Vec<String>,
    pub metrics: Vec<String>,
    #[serde(default)]
    pub max_rel: Option<f64>,
    #[serde(default)]
    pub reason: String,
}

/// Profile comparison: adds metrics `<metric>_rms` and `<metric>_max` (absolute
/// deviations at the reference abscissae, profile linearly interpolated).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileCmp {
    pub title: String,
    /// CSV written by the run, and its abscissa and ordinate columns.
    pub file: String,
    pub x: String,
    pub y: String,
    /// CSV in `validation/<case>/` (`#` comments), abscissa column, and the
    /// ordinate column; `{reynolds}` is replaced by the run's Reynolds number.
    pub reference: String,
    pub ref_x: String,
    pub ref_y: String,
    pub metric: String,
}

/// Adds metric `<metric>` = distance between `(x, y)` metrics and the reference row
/// whose `key` column equals the run's Reynolds number.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointCmp {
    pub x: String,
    pub y: String,
    pub reference: String,
    pub key: String,
    pub ref_x: String,
    pub ref_y: String,
    pub metric: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stability {
    pub title: String,
    pub runs: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pareto {
    pub title: String,
    pub runs: Vec<String>,
    /// Error metric (smaller is better).
    pub error: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub label: String,
    pub tiers: Vec<Tier>,
    pub set: Vec<String>,
    /// Another case file for this run (a comparison case, e.g. the periodic
    /// channel next to the open one); default: the validation's `case`.
    #[serde(default)]
    pub case: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Check {
    pub run: String,
    pub metric: String,
    #[serde(default = "no_limit")]
    pub max: f64,
    /// Lower bound (e.g. a number of shedding cycles), default none.
    #[serde(default)]
    pub min: Option<f64>,
    pub reason: String,
}

fn no_limit() -> f64 {
    f64::INFINITY
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Convergence {
    pub title: String,
    /// Runs in order of increasing resolution.
    pub runs: Vec<String>,
    pub metrics: Vec<String>,
    /// Print observed orders of metrics that are errors (tending to zero);
    /// off for physical quantities (St, C_D), which get the relative change
    /// from the previous row instead, and for scatter tables.
    #[serde(default = "yes")]
    pub orders: bool,
}

fn yes() -> bool {
    true
}

impl Tier {
    /// The tier's name on the command line and in file names (`smoke`, …).
    pub fn name(self) -> String {
        format!("{self:?}").to_lowercase()
    }
}

/// The case folders of `validation/` that hold a `validation.ron`, sorted;
/// only the one named `only` when given (an error if it has none).
pub fn case_dirs(root: &Path, only: Option<&str>) -> Result<Vec<PathBuf>> {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(root.join("validation"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("validation.ron").exists())
        .collect();
    cases.sort();
    if let Some(name) = only {
        cases.retain(|p| p.file_name().is_some_and(|f| f == name));
        if cases.is_empty() {
            bail!("no validation/{name}/validation.ron");
        }
    }
    Ok(cases)
}

/// Parse a `validation.ron`, refusing one that refers to a label no run has.
pub fn load(spec_path: &Path) -> Result<Validation> {
    let text = std::fs::read_to_string(spec_path)?;
    let spec: Validation =
        ron::from_str(&text).map_err(|e| anyhow::anyhow!("{}:{}", spec_path.display(), e))?;
    let unknown = spec.unknown_labels();
    if !unknown.is_empty() {
        bail!(
            "{}: no run is labelled {}",
            spec_path.display(),
            unknown.join(", ")
        );
    }
    Ok(spec)
}

/// The rows of a tier that an invocation runs, and those `--runs` left out.
pub struct Selection<'a> {
    pub runs: Vec<&'a RunSpec>,
    pub left_out: Vec<&'a RunSpec>,
}

/// The rows of `spec` listing `tier`, split by `--runs` (every row when
/// `None`); a label of `only_runs` that the tier does not have is an error.
pub fn select_rows<'a>(
    spec: &'a Validation,
    tier: Tier,
    only_runs: Option<&[String]>,
    spec_path: &Path,
) -> Result<Selection<'a>> {
    let all_runs: Vec<&RunSpec> = spec
        .runs
        .iter()
        .filter(|r| r.tiers.contains(&tier))
        .collect();
    if let Some(want) = only_runs {
        let absent: Vec<&String> = want
            .iter()
            .filter(|l| !all_runs.iter().any(|r| &r.label == *l))
            .collect();
        if !absent.is_empty() {
            bail!(
                "{}: tier {} has no run {absent:?}",
                spec_path.display(),
                tier.name()
            );
        }
    }
    let (runs, left_out) = all_runs
        .iter()
        .partition(|r| only_runs.is_none_or(|w| w.contains(&r.label)));
    Ok(Selection { runs, left_out })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_validation_spec_parses_and_names_only_its_own_runs() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../validation");
        let mut seen = 0;
        for e in std::fs::read_dir(&root).unwrap() {
            let path = e.unwrap().path().join("validation.ron");
            let Ok(text) = std::fs::read_to_string(&path) else {
                continue;
            };
            let spec: Validation =
                ron::from_str(&text).unwrap_or_else(|err| panic!("{}: {err}", path.display()));
            assert!(
                spec.unknown_labels().is_empty(),
                "{}: unknown labels {:?}",
                path.display(),
                spec.unknown_labels()
            );
            seen += 1;
        }
        // the six validation cases of issues #2, #3 and #5 at least
        assert!(seen >= 6, "found {seen} specs");
        // and the check itself can fail
        let bad: Validation = ron::from_str(
            r#"Validation(case: "c", title: "t", reference: "r", runs: [],
                checks: [(run: "nope", metric: "m", max: 1.0, reason: "")])"#,
        )
        .unwrap();
        assert_eq!(bad.unknown_labels(), vec!["nope".to_string()]);
    }

    #[test]
    fn a_tier_runs_its_rows_and_runs_narrows_them() {
        let spec: Validation = ron::from_str(
            r#"Validation(case: "c", title: "t", reference: "r", checks: [], runs: [
                (label: "a", tiers: [Smoke, Full], set: []),
                (label: "b", tiers: [Full], set: []),
                (label: "c", tiers: [Standard], set: []),
            ])"#,
        )
        .unwrap();
        let labels = |v: &[&RunSpec]| v.iter().map(|r| r.label.clone()).collect::<Vec<_>>();
        let p = Path::new("v.ron");
        let all = select_rows(&spec, Tier::Full, None, p).unwrap();
        assert_eq!(labels(&all.runs), ["a", "b"]);
        assert!(all.left_out.is_empty());
        let some = select_rows(&spec, Tier::Full, Some(&["b".to_string()]), p).unwrap();
        assert_eq!(labels(&some.runs), ["b"]);
        assert_eq!(labels(&some.left_out), ["a"]);
        // a row of another tier is not there to be chosen
        let e = select_rows(&spec, Tier::Full, Some(&["c".to_string()]), p)
            .err()
            .expect("c is not a Full row");
        assert!(e.to_string().contains("tier full has no run"), "{e}");
        assert_eq!(Tier::Standard.name(), "standard");
    }
}
