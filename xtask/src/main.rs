//! `cargo xtask` — project automation (the rust-analyzer pattern: plain Rust,
//! no extra tools).
//!
//! ```text
//! cargo xtask validate [--tier smoke|standard|full] [--case NAME] [--runs L1,L2,...] [--report SUFFIX] [--jobs N] [--fresh]
//! ```
//! `--runs` (with `--case`) drives only the named rows of the tier: a
//! partial report `<tier>-<case>-partial.md` that lists the rows left out
//! (for long tiers finished over several sessions; the full report needs
//! every row). `--report SUFFIX` (with `--runs`) names it
//! `<tier>-<case>-SUFFIX.md` instead, so that a study of a few rows does not
//! overwrite the partial report of others.
//! For every `validation/<case>/validation.ron` (or only NAME), runs the
//! runs of the tier with the release `isph` binary, compares the metrics of
//! their `summary.json` with the tolerances, writes
//! `validation/reports/<tier>.md` (convergence tables with observed orders,
//! error next to wall time) and exits non-zero if any check fails.
//! Finished runs whose resolved inputs are unchanged are reused (so an
//! interrupted tier resumes), unless `--fresh`.

mod fingerprint;

use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Deserialize)]
enum Tier {
    Smoke,
    Standard,
    Full,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Validation {
    case: String,
    title: String,
    reference: String,
    runs: Vec<RunSpec>,
    checks: Vec<Check>,
    #[serde(default)]
    convergence: Vec<Convergence>,
    /// Line profiles (CSV of a run) against reference points.
    #[serde(default)]
    profiles: Vec<ProfileCmp>,
    /// A point given by two metrics (e.g. a vortex centre) against a reference row.
    #[serde(default)]
    points: Vec<PointCmp>,
    /// Runs whose outcome (stable or stopped with a diagnosis) is tabulated.
    #[serde(default)]
    stability: Vec<Stability>,
    /// Error against wall time, with the Pareto-optimal runs marked.
    #[serde(default)]
    pareto: Vec<Pareto>,
    /// Runs against a base run of the same resolution (a longer domain,
    /// another outlet condition): relative changes of metrics, with a bound.
    #[serde(default)]
    comparisons: Vec<Comparison>,
    /// Published values (with where each was read) shown next to a run's
    /// metric: a table of deviations, no pass/fail (for values whose
    /// provenance is too weak for a check, e.g. read third-hand).
    #[serde(default)]
    literature: Vec<Literature>,
}

impl Validation {
    /// Labels referred to by checks, tables and comparisons that name no run
    /// of the spec (a typo would silently drop a check or a table row).
    fn unknown_labels(&self) -> Vec<String> {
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
struct Literature {
    run: String,
    metric: String,
    value: f64,
    /// Who computed it, and where it was read (quote in the case's reference file).
    source: String,
}

/// Relative change `|m_run − m_base| / |m_base|` of each metric; a check
/// (pass when below `max_rel` and both runs ended ok) when `max_rel` is set.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Comparison {
    title: String,
    base: String,
    runs: Vec<String>,
    metrics: Vec<String>,
    #[serde(default)]
    max_rel: Option<f64>,
    #[serde(default)]
    reason: String,
}

/// Profile comparison: adds metrics `<metric>_rms` and `<metric>_max` (absolute
/// deviations at the reference abscissae, profile linearly interpolated).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileCmp {
    title: String,
    /// CSV written by the run, and its abscissa and ordinate columns.
    file: String,
    x: String,
    y: String,
    /// CSV in `validation/<case>/` (`#` comments), abscissa column, and the
    /// ordinate column; `{reynolds}` is replaced by the run's Reynolds number.
    reference: String,
    ref_x: String,
    ref_y: String,
    metric: String,
}

/// Adds metric `<metric>` = distance between `(x, y)` metrics and the reference row
/// whose `key` column equals the run's Reynolds number.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PointCmp {
    x: String,
    y: String,
    reference: String,
    key: String,
    ref_x: String,
    ref_y: String,
    metric: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Stability {
    title: String,
    runs: Vec<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Pareto {
    title: String,
    runs: Vec<String>,
    /// Error metric (smaller is better).
    error: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunSpec {
    label: String,
    tiers: Vec<Tier>,
    set: Vec<String>,
    /// Another case file for this run (a comparison case, e.g. the periodic
    /// channel next to the open one); default: the validation's `case`.
    #[serde(default)]
    case: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Check {
    run: String,
    metric: String,
    #[serde(default = "no_limit")]
    max: f64,
    /// Lower bound (e.g. a number of shedding cycles), default none.
    #[serde(default)]
    min: Option<f64>,
    reason: String,
}

fn no_limit() -> f64 {
    f64::INFINITY
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Convergence {
    title: String,
    /// Runs in order of increasing resolution.
    runs: Vec<String>,
    metrics: Vec<String>,
    /// Print observed orders of metrics that are errors (tending to zero);
    /// off for physical quantities (St, C_D), which get the relative change
    /// from the previous row instead, and for scatter tables.
    #[serde(default = "yes")]
    orders: bool,
}

fn yes() -> bool {
    true
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Usage text of `cargo xtask` (printed by `--help` and on a missing command).
const USAGE: &str = "\
usage: cargo xtask validate [OPTIONS]

Runs the physics validation of validation/<case>/validation.ron with the release
isph binary and writes validation/reports/<tier>.md (or a partial report).

options:
  --tier smoke|standard|full   which rows to run: those listing the tier (default smoke)
  --case NAME                  only this case (a folder of validation/)
  --runs L1,L2,...             only these row labels of the case (needs --case); writes
                               <tier>-<case>-partial.md listing the rows left out
  --report SUFFIX              name the partial report <tier>-<case>-SUFFIX.md (needs --runs)
  --jobs N                     run N rows at a time (default 1; rows started from another
                               row's state by initial_from run after all others)
  --fresh                      rerun rows even when their resolved inputs are unchanged
  -h, --help                   print this text

usage: cargo xtask fingerprint [--write FILE] [--check FILE]

Runs every case and the scheme variants for a few dozen steps and prints each
row's final-state digest and metrics digest; --check compares with a file an
earlier build wrote (bit-identity of a refactor, on one machine).
";

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("validate") if args[1..].iter().any(|a| a == "-h" || a == "--help") => {
            print!("{USAGE}");
            Ok(())
        }
        Some("validate") => validate(&args[1..]),
        Some("fingerprint") => fingerprint::fingerprint(&args[1..], &root()),
        Some("-h" | "--help" | "help") => {
            print!("{USAGE}");
            Ok(())
        }
        _ => {
            eprint!("{USAGE}");
            std::process::exit(2)
        }
    }
}

fn validate(args: &[String]) -> Result<()> {
    let mut tier = Tier::Smoke;
    let mut only: Option<String> = None;
    let mut only_runs: Option<Vec<String>> = None;
    let mut fresh = false;
    let mut report_suffix: Option<String> = None;
    let mut jobs: usize = 1;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--tier" => {
                tier = match it.next().map(String::as_str) {
                    Some("smoke") => Tier::Smoke,
                    Some("standard") => Tier::Standard,
                    Some("full") => Tier::Full,
                    other => bail!("--tier expects smoke|standard|full, got {other:?}"),
                }
            }
            "--case" => only = Some(it.next().context("--case expects a name")?.clone()),
            "--runs" => {
                only_runs = Some(
                    it.next()
                        .context("--runs expects comma-separated labels")?
                        .split(',')
                        .map(|l| l.trim().to_string())
                        .filter(|l| !l.is_empty())
                        .collect(),
                )
            }
            "--fresh" => fresh = true,
            "--report" => {
                let r = it.next().context("--report expects a file-name suffix")?;
                if r.is_empty()
                    || !r
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                {
                    bail!("--report expects letters, digits, '_' or '-', got {r:?}");
                }
                report_suffix = Some(r.clone());
            }
            "--jobs" => {
                jobs = it
                    .next()
                    .and_then(|j| j.parse().ok())
                    .filter(|&j: &usize| j >= 1)
                    .context("--jobs expects a positive integer")?
            }
            other => bail!("unknown argument {other} (see cargo xtask validate --help)"),
        }
    }
    if only_runs.is_some() && only.is_none() {
        bail!("--runs needs --case (labels belong to one case)");
    }
    if report_suffix.is_some() && only_runs.is_none() {
        bail!("--report needs --runs (it names a partial report)");
    }
    let root = root();
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .current_dir(&root)
        .args(["build", "--release", "-p", "isph-driver", "--bin", "isph"])
        .status()
        .context("building isph")?;
    if !status.success() {
        bail!("building isph failed");
    }
    let bin = root.join("target/release/isph");
    let tier_name = format!("{tier:?}").to_lowercase();
    let mut cases: Vec<PathBuf> = std::fs::read_dir(root.join("validation"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("validation.ron").exists())
        .collect();
    cases.sort();
    if let Some(name) = &only {
        cases.retain(|p| p.file_name().is_some_and(|f| f == name.as_str()));
        if cases.is_empty() {
            bail!("no validation/{name}/validation.ron");
        }
    }

    let mut report = format!(
        "# Validation report — tier `{tier_name}`\n\nGenerated by `cargo xtask validate --tier {tier_name}{}`. \
         Machine: {} threads; {}. Every error is shown next to its cost (wall seconds of the release binary; a run started from another run, `initial_from`, includes what that run spent to reach its checkpoint).\n\n",
        only.as_ref().map(|c| format!(" --case {c}")).unwrap_or_default()
            + &only_runs
                .as_ref()
                .map(|r| format!(" --runs {}", r.join(",")))
                .unwrap_or_default(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        if jobs > 1 {
            format!("{jobs} runs at a time, one thread each")
        } else if let Ok(n) = std::env::var("RAYON_NUM_THREADS") {
            // the runs inherit it: say so, their wall times depend on it
            format!("one run at a time, RAYON_NUM_THREADS={n}")
        } else {
            "one run at a time, all threads".to_string()
        }
    );
    let mut failures = Vec::new();
    let mut summary_rows = Vec::new();
    for dir in &cases {
        let name = dir
            .file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default();
        let spec_path = dir.join("validation.ron");
        let text = std::fs::read_to_string(&spec_path)?;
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
        let all_runs: Vec<&RunSpec> = spec
            .runs
            .iter()
            .filter(|r| r.tiers.contains(&tier))
            .collect();
        if let Some(want) = &only_runs {
            let absent: Vec<&String> = want
                .iter()
                .filter(|l| !all_runs.iter().any(|r| &r.label == *l))
                .collect();
            if !absent.is_empty() {
                bail!(
                    "{}: tier {tier_name} has no run {absent:?}",
                    spec_path.display()
                );
            }
        }
        let (runs, left_out): (Vec<&RunSpec>, Vec<&RunSpec>) = all_runs
            .iter()
            .partition(|r| only_runs.as_ref().is_none_or(|w| w.contains(&r.label)));
        if runs.is_empty() {
            continue;
        }
        let _ = writeln!(
            report,
            "## {} (`{name}`)\n\nReference: {}\n",
            spec.title, spec.reference
        );
        if !left_out.is_empty() {
            let _ = writeln!(
                report,
                "**Partial report** (`--runs`): the rows {} of this tier were not run in this invocation; their checks and table entries are missing.\n",
                left_out
                    .iter()
                    .map(|r| format!("`{}`", r.label))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let mut results: BTreeMap<String, serde_json::Value> = BTreeMap::new();
        let _ = writeln!(report, "| run | overrides | status | steps | particles | wall s | key metrics |\n|---|---|---|---|---|---|---|");
        let out_of = |r: &RunSpec| {
            root.join("target/validation")
                .join(&tier_name)
                .join(&name)
                .join(&r.label)
        };
        // all runs of the case first (`--jobs` at a time), then the report in
        // the spec's order, so the report does not depend on the job count
        // runs that start from another run's state (`initial_from`) wait for
        // every run that does not, so that `--jobs N` cannot start one before
        // the run it reads has finished
        let starts_from = |r: &RunSpec| {
            r.set
                .iter()
                .any(|s| s.trim_start().starts_with("initial_from"))
        };
        let done: std::sync::Mutex<Vec<Option<Result<serde_json::Value>>>> =
            std::sync::Mutex::new((0..runs.len()).map(|_| None).collect());
        for phase in [false, true] {
            let list: Vec<usize> = (0..runs.len())
                .filter(|&i| starts_from(runs[i]) == phase)
                .collect();
            let next = std::sync::atomic::AtomicUsize::new(0);
            std::thread::scope(|scope| {
                for _ in 0..jobs.min(list.len()) {
                    scope.spawn(|| loop {
                        let q = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        let Some(&i) = list.get(q) else { break };
                        let r = &runs[i];
                        eprintln!(
                            "[{name}/{}] run {}/{} of this case: {}",
                            r.label,
                            i + 1,
                            runs.len(),
                            if r.set.is_empty() {
                                "defaults".to_string()
                            } else {
                                r.set.join(" ")
                            }
                        );
                        let case_file = root.join(r.case.as_deref().unwrap_or(&spec.case));
                        // with several jobs each run gets one thread (results do
                        // not depend on the thread count; wall times stay comparable)
                        let threads = (jobs > 1).then_some(1);
                        let res = run_case(&bin, &case_file, &r.set, &out_of(r), fresh, threads);
                        if let Ok(s) = &res {
                            eprintln!(
                                "[{name}/{}] {} in {:.1} s",
                                r.label,
                                s["status"],
                                wall_of(s).unwrap_or(0.0)
                            );
                        }
                        done.lock().expect("a run thread panicked")[i] = Some(res);
                    });
                }
            });
        }
        let done = done.into_inner().expect("a run thread panicked");
        for (r, res) in runs.iter().zip(done) {
            let out = out_of(r);
            let mut summary = res.context("a run was not started")??;
            derive_metrics(&spec, dir, &out, &mut summary)?;
            let metrics = summary["metrics"].as_object().cloned().unwrap_or_default();
            // metrics named by this run's checks, by the convergence tables
            // it is in and by its published values, in that order
            let mut names: Vec<&str> = spec
                .checks
                .iter()
                .filter(|c| c.run == r.label)
                .map(|c| c.metric.as_str())
                .collect();
            names.extend(
                spec.convergence
                    .iter()
                    .filter(|c| c.runs.contains(&r.label))
                    .flat_map(|c| c.metrics.iter().map(String::as_str)),
            );
            names.extend(
                spec.literature
                    .iter()
                    .filter(|l| l.run == r.label)
                    .map(|l| l.metric.as_str()),
            );
            let mut seen = std::collections::BTreeSet::new();
            names.retain(|m| seen.insert(*m));
            let key: Vec<String> = names
                .iter()
                .filter_map(|m| {
                    metrics
                        .get(*m)
                        .and_then(|v| v.as_f64())
                        .map(|v| format!("{m}={v:.3e}"))
                })
                .collect();
            let _ = writeln!(
                report,
                "| {} | `{}` | {} | {} | {} | {:.1} | {} |",
                r.label,
                r.set.join(" "),
                summary["status"].as_str().unwrap_or("?"),
                summary["steps"],
                summary["particles"],
                wall_of(&summary).unwrap_or(f64::NAN),
                key.join(", ")
            );
            results.insert(r.label.clone(), summary);
        }
        report.push('\n');

        for conv in &spec.convergence {
            let present: Vec<&String> = conv
                .runs
                .iter()
                .filter(|l| results.contains_key(*l))
                .collect();
            if present.len() < 2 {
                continue;
            }
            let _ = writeln!(report, "### {}\n", conv.title);
            let mut head = String::from("| run | resolution | particles | wall s |");
            let mut sep = String::from("|---|---|---|---|");
            for m in &conv.metrics {
                if conv.orders {
                    let _ = write!(head, " {m} | order |");
                    sep.push_str("---|---|");
                } else {
                    let _ = write!(head, " {m} | change |");
                    sep.push_str("---|---|");
                }
            }
            let _ = writeln!(report, "{head}\n{sep}");
            let mut prev: Option<(f64, Vec<f64>)> = None;
            for l in present {
                let s = &results[l];
                let res = s["resolution"].as_f64().unwrap_or(f64::NAN);
                let vals: Vec<f64> = conv
                    .metrics
                    .iter()
                    .map(|m| s["metrics"][m].as_f64().unwrap_or(f64::NAN))
                    .collect();
                let mut row = format!(
                    "| {l} | {res} | {} | {:.1} |",
                    s["particles"],
                    wall_of(s).unwrap_or(f64::NAN)
                );
                for (i, v) in vals.iter().enumerate() {
                    if !conv.orders {
                        let change = prev
                            .as_ref()
                            .map_or_else(|| "–".into(), |(_, p)| pct_change(*v, p[i]));
                        let _ = write!(row, " {v:.4e} | {change} |");
                        continue;
                    }
                    let order = prev
                        .as_ref()
                        .map(|(r0, p)| format!("{:.2}", (p[i] / v).ln() / (res / r0).ln()))
                        .unwrap_or_else(|| "–".into());
                    let _ = write!(row, " {v:.3e} | {order} |");
                }
                let _ = writeln!(report, "{row}");
                prev = Some((res, vals));
            }
            report.push('\n');
        }

        // profile plots show the runs behind the checks and convergence
        // tables (not every knob variant)
        let shown: Vec<&RunSpec> = runs
            .iter()
            .copied()
            .filter(|r| {
                spec.checks.iter().any(|c| c.run == r.label)
                    || spec.convergence.iter().any(|c| c.runs.contains(&r.label))
            })
            .collect();
        for prof in &spec.profiles {
            let svg = profile_plot(prof, dir, &shown, &results, &root, &tier_name, &name)?;
            if let Some(f) = svg {
                let _ = writeln!(report, "### {}\n\n![{}]({f})\n", prof.title, prof.title);
            }
        }
        for st in &spec.stability {
            if !st.runs.iter().any(|l| results.contains_key(l)) {
                continue;
            }
            let _ = writeln!(report, "### {}\n\n| run | overrides | outcome | stopped by | t reached | steps | diagnosis |\n|---|---|---|---|---|---|---|", st.title);
            for l in &st.runs {
                let (Some(s), Some(r)) = (results.get(l), runs.iter().find(|r| &r.label == l))
                else {
                    continue;
                };
                let status = s["status"].as_str().unwrap_or("?");
                let outcome = match status {
                    "ok" => "stable (bounded energy)",
                    "diverged" => "stopped with a diagnosis",
                    _ => "**error**",
                };
                let _ = writeln!(
                    report,
                    "| {l} | `{}` | {outcome} | {} | {:.3} | {} | {} |",
                    r.set.join(" "),
                    s["stopped_by"].as_str().unwrap_or("?"),
                    s["time"].as_f64().unwrap_or(f64::NAN),
                    s["steps"],
                    s["reason"].as_str().unwrap_or("–").replace('|', "\\|")
                );
                let pass = status == "ok" || (status == "diverged" && s["reason"].is_string());
                summary_rows.push(format!(
                    "| {name} | {l} | outcome (ok or diagnosed) | {} |",
                    if pass { "pass" } else { "FAIL" }
                ));
                if !pass {
                    failures.push(format!("{name}/{l}: status {status} without a diagnosis"));
                }
            }
            report.push('\n');
        }
        for (k, pa) in spec.pareto.iter().enumerate() {
            let mut pts: Vec<(String, f64, f64)> = pa
                .runs
                .iter()
                .filter_map(|l| {
                    let s = results.get(l)?;
                    let e = s["metrics"][&pa.error].as_f64()?;
                    (s["status"].as_str() == Some("ok"))
                        .then(|| (l.clone(), wall_of(s).unwrap_or(f64::NAN), e))
                })
                .collect();
            if pts.is_empty() {
                continue;
            }
            pts.sort_by(|a, b| a.1.total_cmp(&b.1));
            let mut best = f64::INFINITY;
            let front: Vec<bool> = pts
                .iter()
                .map(|p| {
                    let on = p.2 < best;
                    best = best.min(p.2);
                    on
                })
                .collect();
            let _ = writeln!(report, "### {}\n\n| run | overrides | wall s | {} | Pareto-optimal |\n|---|---|---|---|---|", pa.title, pa.error);
            for (p, on) in pts.iter().zip(&front) {
                let set = runs
                    .iter()
                    .find(|r| r.label == p.0)
                    .map(|r| r.set.join(" "))
                    .unwrap_or_default();
                let _ = writeln!(
                    report,
                    "| {} | `{set}` | {:.1} | {:.3e} | {} |",
                    p.0,
                    p.1,
                    p.2,
                    if *on { "**yes**" } else { "" }
                );
            }
            // runs that stopped have a cost but no error: listed, not plotted
            let stopped: Vec<String> = pa
                .runs
                .iter()
                .filter_map(|l| {
                    let s = results.get(l)?;
                    (s["status"].as_str() != Some("ok")).then(|| {
                        format!(
                            "{l} ({} at t = {:.3})",
                            s["status"].as_str().unwrap_or("?"),
                            s["time"].as_f64().unwrap_or(f64::NAN)
                        )
                    })
                })
                .collect();
            if !stopped.is_empty() {
                let _ = writeln!(report, "\nStopped before a result: {}.", stopped.join(", "));
            }
            let file = if k == 0 {
                format!("{tier_name}-{name}-pareto.svg")
            } else {
                format!("{tier_name}-{name}-pareto{}.svg", k + 1)
            };
            let series = vec![
                (
                    "runs".to_string(),
                    pts.iter().map(|p| (p.1, p.2)).collect::<Vec<_>>(),
                    false,
                ),
                (
                    "Pareto front".to_string(),
                    pts.iter()
                        .zip(&front)
                        .filter(|(_, on)| **on)
                        .map(|(p, _)| (p.1, p.2))
                        .collect(),
                    true,
                ),
            ];
            let labels: Vec<(f64, f64, String)> =
                pts.iter().map(|p| (p.1, p.2, p.0.clone())).collect();
            std::fs::create_dir_all(root.join("validation/reports"))?;
            std::fs::write(
                root.join("validation/reports").join(&file),
                svg_plot(&pa.title, "wall seconds", &pa.error, &series, &labels, true),
            )?;
            let _ = writeln!(report, "\n![{}]({file})\n", pa.title);
        }

        for cmp in &spec.comparisons {
            let Some(base) = results.get(&cmp.base) else {
                continue;
            };
            let present: Vec<&String> = cmp
                .runs
                .iter()
                .filter(|l| results.contains_key(*l))
                .collect();
            if present.is_empty() {
                continue;
            }
            let _ = writeln!(report, "### {}\n", cmp.title);
            let mut head = String::from("| run | status | wall s |");
            let mut sep = String::from("|---|---|---|");
            for m in &cmp.metrics {
                let _ = write!(head, " {m} | change |");
                sep.push_str("---|---|");
            }
            let _ = writeln!(report, "{head}\n{sep}");
            let value = |s: &serde_json::Value, m: &str| s["metrics"][m].as_f64();
            for l in std::iter::once(&cmp.base).chain(present.iter().copied()) {
                let s = &results[l];
                let mut row = format!(
                    "| {l} | {} | {:.1} |",
                    s["status"].as_str().unwrap_or("?"),
                    wall_of(s).unwrap_or(f64::NAN)
                );
                for m in &cmp.metrics {
                    let (v, b) = (value(s, m), value(base, m));
                    let change = match (v, b) {
                        _ if l == &cmp.base => "base".to_string(),
                        (Some(v), Some(b)) => pct_change(v, b),
                        _ => "–".to_string(),
                    };
                    let shown = v
                        .map(|v| format!("{v:.4e}"))
                        .unwrap_or_else(|| "missing".into());
                    let _ = write!(row, " {shown} | {change} |");
                }
                let _ = writeln!(report, "{row}");
                if l == &cmp.base {
                    continue;
                }
                let Some(max_rel) = cmp.max_rel else {
                    continue;
                };
                for m in &cmp.metrics {
                    let both_ok =
                        s["status"].as_str() == Some("ok") && base["status"].as_str() == Some("ok");
                    let rel = match (value(s, m), value(base, m)) {
                        (Some(v), Some(b)) if b != 0.0 => Some(((v - b) / b).abs()),
                        _ => None,
                    };
                    let pass = both_ok && rel.is_some_and(|r| r.is_finite() && r <= max_rel);
                    summary_rows.push(format!(
                        "| {name} | {l} vs {} | {m} change ≤ {:.1} % | {} |",
                        cmp.base,
                        100.0 * max_rel,
                        if pass { "pass" } else { "FAIL" }
                    ));
                    if !pass {
                        failures.push(format!(
                            "{name}/{l}: {m} changes by {rel:?} against {} (bound {max_rel}; {})",
                            cmp.base, cmp.reason
                        ));
                    }
                }
            }
            if !cmp.reason.is_empty() {
                let _ = writeln!(report, "\n{}", cmp.reason);
            }
            report.push('\n');
        }

        let lit: Vec<&Literature> = spec
            .literature
            .iter()
            .filter(|l| results.contains_key(&l.run))
            .collect();
        if !lit.is_empty() {
            let _ = writeln!(report, "### Published values (shown, not checked)\n\n| run | status | metric | this code | published | deviation | source |\n|---|---|---|---|---|---|---|");
            for l in lit {
                let s = &results[&l.run];
                let v = s["metrics"][&l.metric].as_f64();
                let dev = v.map_or_else(|| "–".into(), |v| pct_change(v, l.value));
                let _ = writeln!(
                    report,
                    "| {} | {} | {} | {} | {} | {dev} | {} |",
                    l.run,
                    s["status"].as_str().unwrap_or("?"),
                    l.metric,
                    v.map(|v| format!("{v:.4}"))
                        .unwrap_or_else(|| "missing".into()),
                    l.value,
                    l.source
                );
            }
            report.push('\n');
        }

        let _ = writeln!(report, "### Checks\n\n| run | metric | value | tolerance | result | reason |\n|---|---|---|---|---|---|");
        for c in &spec.checks {
            let Some(s) = results.get(&c.run) else {
                continue;
            };
            let status_ok = s["status"].as_str() == Some("ok");
            let v = s["metrics"][&c.metric].as_f64();
            let pass = status_ok
                && v.is_some_and(|v| v.is_finite() && v <= c.max && c.min.is_none_or(|m| v >= m));
            let bound = match c.min {
                Some(m) if c.max.is_finite() => format!("[{m:.3e}, {:.3e}]", c.max),
                Some(m) => format!("≥ {m:.3e}"),
                None => format!("≤ {:.3e}", c.max),
            };
            let _ = writeln!(
                report,
                "| {} | {} | {} | {} | {} | {} |",
                c.run,
                c.metric,
                v.map(|v| format!("{v:.3e}"))
                    .unwrap_or_else(|| "missing".into()),
                bound,
                if pass { "pass" } else { "**FAIL**" },
                c.reason
            );
            summary_rows.push(format!(
                "| {name} | {} | {} | {} |",
                c.run,
                c.metric,
                if pass { "pass" } else { "FAIL" }
            ));
            if !pass {
                failures.push(format!(
                    "{name}/{}: {} = {:?} (tolerance {bound}; status {})",
                    c.run, c.metric, v, s["status"]
                ));
            }
        }
        report.push('\n');
    }
    let _ = writeln!(
        report,
        "## Summary\n\n| case | run | metric | result |\n|---|---|---|---|\n{}\n",
        summary_rows.join("\n")
    );
    let dir = root.join("validation/reports");
    std::fs::create_dir_all(&dir)?;
    let file = report_file(
        &tier_name,
        only.as_deref(),
        only_runs.is_some(),
        report_suffix.as_deref(),
    );
    std::fs::write(dir.join(&file), &report)?;
    eprintln!("report: validation/reports/{file}");
    if failures.is_empty() {
        eprintln!("all checks passed");
        Ok(())
    } else {
        for f in &failures {
            eprintln!("FAIL {f}");
        }
        bail!("{} check(s) outside tolerance", failures.len())
    }
}

/// The cost of a run: the wall seconds of all its processes
/// (`wall_seconds_total`; older summaries: `wall_seconds`, this process
/// only), but at least `phase_seconds.total`, the time inside the steps
/// summed over every process. That lower bound also covers runs resumed
/// from checkpoints written before `wall_seconds_total` existed.
fn wall_of(s: &serde_json::Value) -> Option<f64> {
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

/// Relative change of `v` from `base` in per cent, signed ("–" when `base` is 0).
/// The report's file name: `<tier>.md` for every case, `<tier>-<case>.md`
/// for one, `<tier>-<case>-partial.md` (or `-<suffix>.md`) for some of its rows.
fn report_file(tier: &str, case: Option<&str>, partial: bool, suffix: Option<&str>) -> String {
    match (case, partial) {
        (Some(c), true) => format!("{tier}-{c}-{}.md", suffix.unwrap_or("partial")),
        (Some(c), false) => format!("{tier}-{c}.md"),
        (None, _) => format!("{tier}.md"),
    }
}

fn pct_change(v: f64, base: f64) -> String {
    if base == 0.0 {
        "–".into()
    } else {
        format!("{:+.2} %", 100.0 * (v - base) / base.abs())
    }
}

/// Claim on a run directory, held while a run is driven: the file
/// `<run dir>.lock` beside it holds this process's id and is removed on drop.
/// A lock whose process is gone (no `/proc/<pid>`) is stale and taken over;
/// where `/proc` does not exist every lock counts as stale, so the guard is
/// best-effort there.
struct RunLock(PathBuf);

impl RunLock {
    fn claim(out: &Path) -> Result<Self> {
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
fn run_case(
    bin: &Path,
    case: &Path,
    set: &[String],
    out: &Path,
    fresh: bool,
    threads: Option<usize>,
) -> Result<serde_json::Value> {
    let stamp = format!("{}\n{}\n", case.display(), set.join("\n"));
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
    cmd.current_dir(root());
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
        cmd.arg("run")
            .arg(case)
            .arg("--quiet")
            .arg("--out")
            .arg(out);
        for s in set {
            cmd.arg("--set").arg(s);
        }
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

/// Read a CSV with a header row (lines starting with `#` skipped).
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty());
    let header: Vec<String> = lines
        .next()
        .context("empty CSV")?
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse::<f64>().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    Ok((header, rows))
}

fn column(h: &[String], rows: &[Vec<f64>], name: &str, file: &Path) -> Result<Vec<f64>> {
    let i = h.iter().position(|c| c == name).with_context(|| {
        format!(
            "{}: no column `{name}` (has {})",
            file.display(),
            h.join(", ")
        )
    })?;
    Ok(rows
        .iter()
        .map(|r| r.get(i).copied().unwrap_or(f64::NAN))
        .collect())
}

/// Linear interpolation of (xs, ys) (xs increasing) at x.
fn interp(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let k = xs.partition_point(|v| *v < x);
    if k == 0 {
        return ys[0];
    }
    if k >= xs.len() {
        return ys[xs.len() - 1];
    }
    let t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
    ys[k - 1] + t * (ys[k] - ys[k - 1])
}

fn re_key(summary: &serde_json::Value) -> String {
    let re = summary["reynolds"].as_f64().unwrap_or(f64::NAN);
    if re.fract() == 0.0 {
        format!("{re:.0}")
    } else {
        format!("{re}")
    }
}

/// Profile and point comparisons of one run, added to its metrics.
fn derive_metrics(
    spec: &Validation,
    dir: &Path,
    out: &Path,
    summary: &mut serde_json::Value,
) -> Result<()> {
    if summary["status"].as_str() != Some("ok") {
        return Ok(());
    }
    let key = re_key(summary);
    let mut add = BTreeMap::new();
    for p in &spec.profiles {
        let run_file = out.join(&p.file);
        let ref_file = dir.join(&p.reference);
        let (h, rows) = read_csv(&run_file)?;
        let (xs, ys) = (
            column(&h, &rows, &p.x, &run_file)?,
            column(&h, &rows, &p.y, &run_file)?,
        );
        let (rh, rrows) = read_csv(&ref_file)?;
        let col = p.ref_y.replace("{reynolds}", &key);
        let Ok(ry) = column(&rh, &rrows, &col, &ref_file) else {
            continue; // no reference at this Reynolds number
        };
        let rx = column(&rh, &rrows, &p.ref_x, &ref_file)?;
        let dev: Vec<f64> = rx
            .iter()
            .zip(&ry)
            .map(|(x, y)| interp(&xs, &ys, *x) - y)
            .collect();
        let rms = (dev.iter().map(|d| d * d).sum::<f64>() / dev.len() as f64).sqrt();
        let max = dev.iter().map(|d| d.abs()).fold(0.0, f64::max);
        add.insert(format!("{}_rms", p.metric), rms);
        add.insert(format!("{}_max", p.metric), max);
    }
    for p in &spec.points {
        let ref_file = dir.join(&p.reference);
        let (rh, rrows) = read_csv(&ref_file)?;
        let keys = column(&rh, &rrows, &p.key, &ref_file)?;
        let re: f64 = key.parse().unwrap_or(f64::NAN);
        let Some(i) = keys.iter().position(|k| *k == re) else {
            continue;
        };
        let (rx, ry) = (
            column(&rh, &rrows, &p.ref_x, &ref_file)?[i],
            column(&rh, &rrows, &p.ref_y, &ref_file)?[i],
        );
        let m = &summary["metrics"];
        if let (Some(x), Some(y)) = (m[&p.x].as_f64(), m[&p.y].as_f64()) {
            add.insert(
                p.metric.clone(),
                ((x - rx).powi(2) + (y - ry).powi(2)).sqrt(),
            );
        }
    }
    // combined profile figures over all profiles of the run
    let rms: Vec<f64> = spec
        .profiles
        .iter()
        .filter_map(|p| add.get(&format!("{}_rms", p.metric)).copied())
        .collect();
    if rms.len() > 1 {
        add.insert(
            "profiles_rms".into(),
            rms.iter().cloned().fold(0.0, f64::max),
        );
        let max = spec
            .profiles
            .iter()
            .filter_map(|p| add.get(&format!("{}_max", p.metric)).copied())
            .fold(0.0, f64::max);
        add.insert("profiles_max".into(), max);
    }
    if let Some(obj) = summary["metrics"].as_object_mut() {
        for (k, v) in add {
            obj.insert(k, serde_json::json!(v));
        }
    }
    Ok(())
}

/// SVG of each run's profile against the reference points of its Reynolds number.
fn profile_plot(
    p: &ProfileCmp,
    dir: &Path,
    runs: &[&RunSpec],
    results: &BTreeMap<String, serde_json::Value>,
    root: &Path,
    tier: &str,
    case: &str,
) -> Result<Option<String>> {
    let mut series = Vec::new();
    let mut refs_done = std::collections::BTreeSet::new();
    let (rh, rrows) = read_csv(&dir.join(&p.reference))?;
    let rx = column(&rh, &rrows, &p.ref_x, &dir.join(&p.reference))?;
    for r in runs {
        let out = root
            .join("target/validation")
            .join(tier)
            .join(case)
            .join(&r.label);
        let Some(s) = results.get(&r.label) else {
            continue;
        };
        if s["status"].as_str() != Some("ok") {
            continue;
        }
        let Ok((h, rows)) = read_csv(&out.join(&p.file)) else {
            continue;
        };
        let (xs, ys) = (
            column(&h, &rows, &p.x, &out)?,
            column(&h, &rows, &p.y, &out)?,
        );
        series.push((
            format!("{} (Re {})", r.label, re_key(s)),
            xs.into_iter().zip(ys).collect::<Vec<_>>(),
            true,
        ));
        let key = re_key(s);
        if refs_done.insert(key.clone()) {
            if let Ok(ry) = column(
                &rh,
                &rrows,
                &p.ref_y.replace("{reynolds}", &key),
                &dir.join(&p.reference),
            ) {
                series.push((
                    format!("Ghia et al. 1982, Re {key}"),
                    rx.iter().cloned().zip(ry).collect(),
                    false,
                ));
            }
        }
    }
    if series.is_empty() {
        return Ok(None);
    }
    let file = format!("{tier}-{case}-{}.svg", p.metric);
    std::fs::create_dir_all(root.join("validation/reports"))?;
    std::fs::write(
        root.join("validation/reports").join(&file),
        svg_plot(&p.title, &p.x, &p.y, &series, &[], false),
    )?;
    Ok(Some(file))
}

/// A plotted series: name, points, drawn as a line (else as markers).
type Series = (String, Vec<(f64, f64)>, bool);

/// A minimal line/scatter plot as SVG: `(name, points, as_line)`; optional
/// point labels; log axes for the Pareto plot.
fn svg_plot(
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[Series],
    labels: &[(f64, f64, String)],
    log: bool,
) -> String {
    let (w, h, ml, mr, mt, mb) = (640.0, 440.0, 70.0, 200.0, 30.0, 50.0);
    let tr = |v: f64| if log { v.max(1e-300).log10() } else { v };
    let pts = series
        .iter()
        .flat_map(|s| s.1.iter())
        .filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in pts {
        x0 = x0.min(tr(p.0));
        x1 = x1.max(tr(p.0));
        y0 = y0.min(tr(p.1));
        y1 = y1.max(tr(p.1));
    }
    if x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
        x1 = x0 + 1.0;
    }
    if y1.partial_cmp(&y0) != Some(std::cmp::Ordering::Greater) {
        y1 = y0 + 1.0;
    }
    let (dx, dy) = (0.05 * (x1 - x0), 0.05 * (y1 - y0));
    let (x0, x1, y0, y1) = (x0 - dx, x1 + dx, y0 - dy, y1 + dy);
    let px = |x: f64| ml + (tr(x) - x0) / (x1 - x0) * (w - ml - mr);
    let py = |y: f64| h - mb - (tr(y) - y0) / (y1 - y0) * (h - mt - mb);
    let colours = [
        "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    ];
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"11\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"18\" text-anchor=\"middle\" font-size=\"13\">{}</text>\n\
         <rect x=\"{ml}\" y=\"{mt}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>\n",
        (w - mr + ml) / 2.0,
        esc(title),
        w - ml - mr,
        h - mt - mb
    );
    for k in 0..=4 {
        let fx = x0 + (x1 - x0) * k as f64 / 4.0;
        let fy = y0 + (y1 - y0) * k as f64 / 4.0;
        let (vx, vy) = if log {
            (10f64.powf(fx), 10f64.powf(fy))
        } else {
            (fx, fy)
        };
        let xp = ml + (w - ml - mr) * k as f64 / 4.0;
        let yp = h - mb - (h - mt - mb) * k as f64 / 4.0;
        let _ = write!(
            s,
            "<text x=\"{xp}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n",
            h - mb + 15.0,
            fmt_tick(vx),
            ml - 4.0,
            yp + 4.0,
            fmt_tick(vy)
        );
    }
    let _ = write!(
        s,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}{}</text>\n<text x=\"14\" y=\"{}\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">{}{}</text>\n",
        (w - mr + ml) / 2.0,
        h - 12.0,
        esc(xlabel),
        if log { " (log)" } else { "" },
        (h - mb + mt) / 2.0,
        (h - mb + mt) / 2.0,
        esc(ylabel),
        if log { " (log)" } else { "" }
    );
    for (i, (name, p, line)) in series.iter().enumerate() {
        let c = colours[i % colours.len()];
        let good: Vec<&(f64, f64)> = p
            .iter()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if *line {
            let d: Vec<String> = good
                .iter()
                .map(|p| format!("{:.2},{:.2}", px(p.0), py(p.1)))
                .collect();
            let _ = writeln!(
                s,
                "<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"1.5\" points=\"{}\"/>",
                d.join(" ")
            );
        } else {
            for q in &good {
                let _ = writeln!(
                    s,
                    "<circle cx=\"{:.2}\" cy=\"{:.2}\" r=\"3.5\" fill=\"none\" stroke=\"{c}\"/>",
                    px(q.0),
                    py(q.1)
                );
            }
        }
        let ly = mt + 14.0 * i as f64 + 10.0;
        let _ = writeln!(
            s,
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{c}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{}</text>",
            w - mr + 8.0,
            w - mr + 24.0,
            w - mr + 28.0,
            ly + 4.0,
            esc(name)
        );
    }
    for (x, y, l) in labels {
        let _ = writeln!(
            s,
            "<text x=\"{:.2}\" y=\"{:.2}\" font-size=\"9\">{}</text>",
            px(*x) + 5.0,
            py(*y) - 4.0,
            esc(l)
        );
    }
    s.push_str("</svg>\n");
    s
}

fn fmt_tick(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e4) {
        format!("{v:.1e}")
    } else {
        format!("{v:.3}")
    }
}

fn esc(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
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
    fn report_names() {
        assert_eq!(report_file("full", None, false, None), "full.md");
        assert_eq!(
            report_file("full", Some("cavity"), false, None),
            "full-cavity.md"
        );
        assert_eq!(
            report_file("full", Some("cavity"), true, None),
            "full-cavity-partial.md"
        );
        assert_eq!(
            report_file("full", Some("cavity"), true, Some("study")),
            "full-cavity-study.md"
        );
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
