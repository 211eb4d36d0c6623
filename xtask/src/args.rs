//! The options of `cargo xtask validate`.

use crate::matrix::Tier;
use anyhow::{bail, Context, Result};

/// What one `cargo xtask validate` invocation does.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// `--tier`: the rows that list this tier (default smoke).
    pub tier: Tier,
    /// `--case`: only this folder of `validation/`.
    pub case: Option<String>,
    /// `--runs`: only these row labels of the case.
    pub runs: Option<Vec<String>>,
    /// `--fresh`: rerun rows even when their resolved inputs are unchanged.
    pub fresh: bool,
    /// `--report`: the partial report's file-name suffix.
    pub report_suffix: Option<String>,
    /// `--jobs`: rows run at a time.
    pub jobs: usize,
}

impl Options {
    /// The options as the report's header repeats them (` --case C --runs A,B`).
    pub fn selection_flags(&self) -> String {
        self.case
            .as_ref()
            .map(|c| format!(" --case {c}"))
            .unwrap_or_default()
            + &self
                .runs
                .as_ref()
                .map(|r| format!(" --runs {}", r.join(",")))
                .unwrap_or_default()
    }
}

/// Parse the arguments after `validate` (`--help` is handled by the caller).
pub fn parse(args: &[String]) -> Result<Options> {
    let mut o = Options {
        tier: Tier::Smoke,
        case: None,
        runs: None,
        fresh: false,
        report_suffix: None,
        jobs: 1,
    };
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--tier" => {
                o.tier = match it.next().map(String::as_str) {
                    Some("smoke") => Tier::Smoke,
                    Some("standard") => Tier::Standard,
                    Some("full") => Tier::Full,
                    other => bail!("--tier expects smoke|standard|full, got {other:?}"),
                }
            }
            "--case" => o.case = Some(it.next().context("--case expects a name")?.clone()),
            "--runs" => {
                o.runs = Some(
                    it.next()
                        .context("--runs expects comma-separated labels")?
                        .split(',')
                        .map(|l| l.trim().to_string())
                        .filter(|l| !l.is_empty())
                        .collect(),
                )
            }
            "--fresh" => o.fresh = true,
            "--report" => {
                let r = it.next().context("--report expects a file-name suffix")?;
                if r.is_empty()
                    || !r
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                {
                    bail!("--report expects letters, digits, '_' or '-', got {r:?}");
                }
                o.report_suffix = Some(r.clone());
            }
            "--jobs" => {
                o.jobs = it
                    .next()
                    .and_then(|j| j.parse().ok())
                    .filter(|&j: &usize| j >= 1)
                    .context("--jobs expects a positive integer")?
            }
            other => bail!("unknown argument {other} (see cargo xtask validate --help)"),
        }
    }
    if o.runs.is_some() && o.case.is_none() {
        bail!("--runs needs --case (labels belong to one case)");
    }
    if o.report_suffix.is_some() && o.runs.is_none() {
        bail!("--report needs --runs (it names a partial report)");
    }
    Ok(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<Options> {
        let v: Vec<String> = s.split_whitespace().map(String::from).collect();
        parse(&v)
    }

    #[test]
    fn options_parse_and_depend_on_each_other() {
        let o = parse_str("").unwrap();
        assert_eq!((o.tier, o.jobs, o.fresh), (Tier::Smoke, 1, false));
        let o = parse_str("--tier full --case cavity --runs a,,b --report s-1 --jobs 2 --fresh")
            .unwrap();
        assert_eq!(o.tier, Tier::Full);
        assert_eq!(o.runs, Some(vec!["a".to_string(), "b".to_string()]));
        assert_eq!(o.report_suffix.as_deref(), Some("s-1"));
        assert_eq!((o.jobs, o.fresh), (2, true));
        assert_eq!(o.selection_flags(), " --case cavity --runs a,b");
        for (bad, msg) in [
            ("--runs a", "--runs needs --case"),
            ("--case c --report x", "--report needs --runs"),
            ("--case c --runs a --report x/y", "--report expects letters"),
            ("--jobs 0", "--jobs expects a positive integer"),
            ("--tier huge", "--tier expects"),
            ("--bogus", "unknown argument --bogus"),
        ] {
            let e = parse_str(bad).expect_err(bad).to_string();
            assert!(e.contains(msg), "{bad}: {e}");
        }
    }
}
