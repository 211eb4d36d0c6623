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
//! Finished runs whose resolved inputs and binary build are unchanged are
//! reused (so an interrupted tier resumes), unless `--fresh`.
//!
//! ```text
//! cargo xtask stale [--check]      # also: cargo xtask validate --stale
//! cargo xtask readme [--check]
//! cargo xtask fingerprint [--write FILE] [--check FILE] [--attest] [--binary PATH [--commit SHA]]
//! ```
//! `stale` lists the reports whose runs were built at a commit that differs
//! from HEAD in what they depend on (a change to `crates/` alone is excused
//! when fingerprint attestations show it results-identical: [`stale`]);
//! `readme` regenerates the README's case table from `validation/readme.ron`
//! and the reports (`--check`: fail when it differs or cites a report that is
//! not current, as CI does); `fingerprint` runs a few dozen steps of every
//! case and scheme variant, and `--attest` records them ([`attest`]).

mod args;
mod attest;
mod fingerprint;
mod matrix;
mod metrics;
mod plots;
mod readme;
mod report;
mod runs;
mod stale;

use anyhow::{bail, Context, Result};
use report::{CaseReport, Tally};
use runs::Runner;
use std::path::{Path, PathBuf};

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
  --stale                      run nothing: list the reports that no longer describe the code
  -h, --help                   print this text

usage: cargo xtask stale [--check]
Lists every report in validation/reports/ as current, current (results-identical)
(only crates/ or the manifests changed since its build, and the fingerprint
attestations of its build and of HEAD's agree bit for bit), STALE (the crates, case
or validation files its runs depend on changed since the commit they were built at),
MODIFIED (built from a tree with uncommitted changes) or UNKNOWN (no provenance
line); --check fails unless every report is current or results-identical.

usage: cargo xtask readme [--check]
Regenerates the README's case table from validation/readme.ron and the reports it
cites, marking a figure from a report that is not current (stale); --check fails
when the README differs or cites a report that is not current (CI).

usage: cargo xtask fingerprint [--write FILE] [--check FILE] [--attest] [--binary PATH [--commit SHA]]

Runs every case and the scheme variants for a few dozen steps and prints each
row's final-state digest and metrics digest; --check compares with a file an
earlier build wrote (bit-identity of a refactor, on one machine). --attest (clean
tree only) writes validation/fingerprints/<key>.txt, every row bit-exact, for the
key of the build's crates/ and manifests; --binary runs today's rows with another
build of isph (e.g. one built at an old report's commit; --commit checks which),
recording a row whose options it refuses as absent.
";

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("validate") if args[1..].iter().any(|a| a == "-h" || a == "--help") => {
            print!("{USAGE}");
            Ok(())
        }
        Some("validate") if args[1..].iter().any(|a| a == "--stale") => {
            stale::stale(&args[1..], &root())
        }
        Some("validate") => validate(&args[1..]),
        Some("stale") => stale::stale(&args[1..], &root()),
        Some("readme") => readme::readme(&args[1..], &root()),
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

/// `cargo xtask validate`: run the rows of the tier, write the report, and
/// fail if any check fails.
fn validate(args: &[String]) -> Result<()> {
    let opts = args::parse(args)?;
    let root = root();
    let bin = runs::build_isph(&root)?;
    let tier = opts.tier.name();
    let cases = matrix::case_dirs(&root, opts.case.as_deref())?;
    let runner = Runner {
        root: &root,
        bin: &bin,
        tier: &tier,
        fresh: opts.fresh,
        jobs: opts.jobs,
    };
    let mut report = String::new();
    let mut tally = Tally::default();
    let mut builds = Vec::new();
    for dir in &cases {
        validate_case(&opts, &runner, dir, &mut report, &mut tally, &mut builds)?;
    }
    report.insert_str(
        0,
        &(report::header(&opts) + &report::provenance(&root, &builds)?),
    );
    report::summary(&mut report, &tally);
    write_report(&root, &opts, &report)?;
    if tally.failures.is_empty() {
        eprintln!("all checks passed");
        Ok(())
    } else {
        for f in &tally.failures {
            eprintln!("FAIL {f}");
        }
        bail!("{} check(s) outside tolerance", tally.failures.len())
    }
}

/// Run the rows of one case (`validation/<case>/`) that the options select
/// and append its section to the report (nothing when it has none).
fn validate_case(
    opts: &args::Options,
    runner: &Runner,
    dir: &Path,
    report: &mut String,
    tally: &mut Tally,
    builds: &mut Vec<(String, serde_json::Value)>,
) -> Result<()> {
    let name = dir
        .file_name()
        .map(|f| f.to_string_lossy().to_string())
        .unwrap_or_default();
    let spec_path = dir.join("validation.ron");
    let spec = matrix::load(&spec_path)?;
    let rows = matrix::select_rows(&spec, opts.tier, opts.runs.as_deref(), &spec_path)?;
    if rows.runs.is_empty() {
        return Ok(());
    }
    let done = runner.run_rows(&name, &spec.case, &rows.runs);
    let summaries = rows
        .runs
        .iter()
        .zip(done)
        .map(|(r, res)| {
            let mut summary = res.context("a run was not started")??;
            metrics::derive_metrics(&spec, dir, &runner.out_of(&name, r), &mut summary)?;
            Ok(summary)
        })
        .collect::<Result<Vec<_>>>()?;
    for (r, s) in rows.runs.iter().zip(&summaries) {
        builds.push((format!("{name}/{}", r.label), s["build"].clone()));
    }
    let case = CaseReport {
        name: &name,
        dir,
        spec: &spec,
        runs: &rows.runs,
        left_out: &rows.left_out,
        root: runner.root,
        tier: runner.tier,
    };
    case.write(report, tally, summaries)
}

/// Write the report to `validation/reports/` under the name the options give it.
fn write_report(root: &Path, opts: &args::Options, report: &str) -> Result<()> {
    let dir = root.join("validation/reports");
    std::fs::create_dir_all(&dir)?;
    let file = report::report_file(
        &opts.tier.name(),
        opts.case.as_deref(),
        opts.runs.is_some(),
        opts.report_suffix.as_deref(),
    );
    std::fs::write(dir.join(&file), report)?;
    eprintln!("report: validation/reports/{file}");
    Ok(())
}
