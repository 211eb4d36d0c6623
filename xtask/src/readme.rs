//! `cargo xtask readme [--check]`: the README's case table, generated from
//! the committed reports so that it states no figure a report does not hold.
//!
//! `validation/readme.ron` lists the rows; each status is a template whose
//! placeholders `{REPORT:CASE:RUN:METRIC:FORMAT}` take the value of METRIC of
//! row RUN in the section of CASE of `validation/reports/REPORT.md` (a key
//! metric of the runs table, a checked metric, or the row's `steps`,
//! `particles` or `wall_s`). FORMAT is `pN` (per cent, N decimals), `fN`
//! (N decimals) or `eN` (scientific, N decimals); METRIC`.check` with
//! FORMAT `check` gives `passes` or `fails`, the result of that metric's
//! check in the report. The generated table sits
//! between the markers `<!-- cases:begin -->` and `<!-- cases:end -->` and
//! names the commit of every report it cites. A figure taken from a report
//! that `cargo xtask stale` does not find current (or results-identical) is
//! marked `(stale)`; `--check` fails when the README differs from what the
//! reports give or when it cites such a report, naming it (CI runs it).

use crate::stale::{builds_of, section_case, state_of, State};
use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const BEGIN: &str = "<!-- cases:begin -->";
const END: &str = "<!-- cases:end -->";

/// One row of the README's case table.
#[derive(Debug, Deserialize)]
struct Row {
    case: String,
    reference: String,
    status: String,
    /// Page under `docs/results/` (without `.md`).
    results: String,
}

/// The values a report holds: `(case, run, metric) → value`.
pub type Values = BTreeMap<(String, String, String), f64>;

/// Read the values of a report's runs tables and checks tables.
pub fn values_of(report: &str) -> Values {
    let mut out = Values::new();
    let mut case = String::new();
    let mut runs_header: Option<Vec<String>> = None;
    // a table of metrics per run (comparisons, resolution studies): every
    // column but the bookkeeping ones is a metric
    let mut metric_header: Option<Vec<String>> = None;
    let mut precision: std::collections::HashMap<(String, String, String), usize> =
        std::collections::HashMap::new();
    for line in report.lines() {
        if line.starts_with("## ") {
            if let Some(n) = section_case(line) {
                case = n.to_string();
            }
            continue;
        }
        if !line.starts_with('|') {
            runs_header = None;
            metric_header = None;
            continue;
        }
        let cells: Vec<String> = line
            .trim()
            .trim_matches('|')
            .split('|')
            .map(|c| c.trim().to_string())
            .collect();
        if cells.first().is_some_and(|c| c == "run") {
            runs_header = (cells.get(1).is_some_and(|c| c == "overrides")
                && cells.get(2).is_some_and(|c| c == "status"))
            .then(|| cells.clone());
            metric_header = (runs_header.is_none() && cells.get(1).is_some_and(|c| c != "metric"))
                .then(|| cells.clone());
            continue;
        }
        if cells
            .iter()
            .all(|c| c.chars().all(|ch| ch == '-' || ch == ':'))
        {
            continue;
        }
        let run = cells[0].clone();
        // a value printed in several tables is kept at its most digits
        let mut put = |metric: &str, v: &str| {
            let v = v.trim();
            if let Ok(x) = v.parse::<f64>() {
                let digits = v
                    .split(['e', 'E'])
                    .next()
                    .map_or(0, |m| m.chars().filter(char::is_ascii_digit).count());
                let key = (case.clone(), run.clone(), metric.to_string());
                if precision.get(&key).is_none_or(|&d| digits > d) {
                    precision.insert(key.clone(), digits);
                    out.insert(key, x);
                }
            }
        };
        if let Some(h) = &runs_header {
            for (name, cell) in h.iter().zip(&cells) {
                match name.as_str() {
                    "steps" | "particles" => put(name, cell),
                    "wall s" => put("wall_s", cell),
                    "key metrics" => {
                        for kv in cell.split(", ") {
                            if let Some((k, v)) = kv.split_once('=') {
                                put(k.trim(), v);
                            }
                        }
                    }
                    _ => {}
                }
            }
        } else if let Some(h) = &metric_header {
            const NOT_METRICS: [&str; 8] = [
                "status",
                "resolution",
                "particles",
                "wall s",
                "change",
                "order",
                "input",
                "overrides",
            ];
            for (name, cell) in h.iter().zip(&cells).skip(1) {
                if !NOT_METRICS.contains(&name.as_str()) {
                    put(name, cell);
                }
            }
        } else if cells.len() == 6 && ["pass", "FAIL", "**FAIL**"].contains(&cells[4].as_str()) {
            // a checks row: run, metric, value, tolerance, result, reason
            let (metric, value) = (cells[1].clone(), cells[2].clone());
            put(&metric, &value);
            put(
                &format!("{metric}.check"),
                if cells[4] == "pass" { "1" } else { "0" },
            );
        }
    }
    out
}

/// Format `x` as FORMAT says.
fn format_value(x: f64, fmt: &str) -> Result<String> {
    if fmt == "check" {
        return Ok(if x == 1.0 { "passes" } else { "fails" }.to_string());
    }
    let (kind, digits) = fmt.split_at(1);
    let n: usize = digits
        .parse()
        .map_err(|_| anyhow!("format `{fmt}`: expected p, f or e and a digit count"))?;
    Ok(match kind {
        "p" => format!("{:.*}", n, 100.0 * x),
        "f" => format!("{x:.n$}"),
        "e" => format!("{x:.n$e}"),
        _ => bail!("format `{fmt}`: expected p, f or e and a digit count"),
    })
}

/// The mark after a figure from a report in `state` (empty when current).
fn mark(state: &State) -> &'static str {
    if state.is_current() {
        ""
    } else {
        " (stale)"
    }
}

/// Fill a template; returns the text and the reports it cited.
fn fill(template: &str, reports: &mut Reports) -> Result<(String, BTreeSet<String>)> {
    let mut out = String::new();
    let mut cited = BTreeSet::new();
    let mut rest = template;
    while let Some(i) = rest.find('{') {
        out.push_str(&rest[..i]);
        let end = rest[i..]
            .find('}')
            .ok_or_else(|| anyhow!("unclosed placeholder in `{template}`"))?;
        let ph = &rest[i + 1..i + end];
        let parts: Vec<&str> = ph.split(':').collect();
        let [report, case, run, metric, fmt] = parts[..] else {
            bail!("placeholder `{{{ph}}}`: expected REPORT:CASE:RUN:METRIC:FORMAT");
        };
        let r = reports.load(report)?;
        let x = r
            .values
            .get(&(case.to_string(), run.to_string(), metric.to_string()))
            .ok_or_else(|| {
                anyhow!("validation/reports/{report}.md holds no {metric} of row {run} of {case}")
            })?;
        out.push_str(&format_value(*x, fmt)?);
        out.push_str(mark(&r.state));
        cited.insert(report.to_string());
        rest = &rest[i + end + 1..];
    }
    out.push_str(rest);
    Ok((out, cited))
}

/// What the table takes from one report.
struct Cited {
    values: Values,
    /// What the table says of its build: " at" and the short commit, or " (no provenance)".
    commit: String,
    /// What `cargo xtask stale` finds.
    state: State,
}

/// The reports read so far.
struct Reports<'a> {
    root: &'a Path,
    read: BTreeMap<String, Cited>,
}

impl Reports<'_> {
    fn load(&mut self, name: &str) -> Result<&Cited> {
        if !self.read.contains_key(name) {
            let path = self
                .root
                .join("validation/reports")
                .join(format!("{name}.md"));
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let commit = builds_of(&text)
                .first()
                .map(|(c, _)| c.get(..7).unwrap_or(c).to_string())
                .map(|c| format!(" at `{c}`"))
                .unwrap_or_else(|| " (no provenance)".to_string());
            let cited = Cited {
                values: values_of(&text),
                commit,
                state: state_of(self.root, &text),
            };
            self.read.insert(name.to_string(), cited);
        }
        Ok(&self.read[name])
    }
}

/// The generated table (with its markers), and the cited reports that are
/// not current (`name: state`).
pub fn table(root: &Path) -> Result<(String, Vec<String>)> {
    let spec_path = root.join("validation/readme.ron");
    let text = std::fs::read_to_string(&spec_path)
        .with_context(|| format!("reading {}", spec_path.display()))?;
    let rows: Vec<Row> =
        ron::from_str(&text).map_err(|e| anyhow!("{}:{e}", spec_path.display()))?;
    let mut reports = Reports {
        root,
        read: BTreeMap::new(),
    };
    let mut out = format!(
        "{BEGIN}\n<!-- generated by `cargo xtask readme` from validation/readme.ron and the reports; do not edit -->\n\n\
         | case | reference | status | measured in | results |\n| --- | --- | --- | --- | --- |\n"
    );
    for r in &rows {
        let (status, cited) = fill(&r.status, &mut reports)
            .with_context(|| format!("{}: row {}", spec_path.display(), r.case))?;
        let mut measured = Vec::new();
        for c in &cited {
            let commit = reports.load(c)?.commit.clone();
            measured.push(format!("[{c}](validation/reports/{c}.md){commit}"));
        }
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | [{}](docs/results/{}.md) |\n",
            r.case,
            r.reference,
            status,
            if measured.is_empty() {
                "–".to_string()
            } else {
                measured.join(", ")
            },
            r.results,
            r.results
        ));
    }
    out.push('\n');
    out.push_str(END);
    let not_current = reports
        .read
        .iter()
        .filter(|(_, r)| !r.state.is_current())
        .map(|(n, r)| format!("validation/reports/{n}.md: {}", r.state.word()))
        .collect();
    Ok((out, not_current))
}

/// `cargo xtask readme [--check]`.
pub fn readme(args: &[String], root: &Path) -> Result<()> {
    let check = args.iter().any(|a| a == "--check");
    if let Some(a) = args.iter().find(|a| *a != "--check") {
        bail!("unknown argument {a} (usage: cargo xtask readme [--check])");
    }
    let path = root.join("README.md");
    let readme = std::fs::read_to_string(&path)?;
    let (Some(b), Some(e)) = (readme.find(BEGIN), readme.find(END)) else {
        bail!("README.md has no {BEGIN} … {END} markers");
    };
    let (table, not_current) = table(root)?;
    let new = format!("{}{}{}", &readme[..b], table, &readme[e + END.len()..]);
    for n in &not_current {
        eprintln!(
            "README.md cites a report that is not current (its figures marked \"(stale)\"): {n}"
        );
    }
    if check {
        if new != readme {
            bail!("README.md's case table differs from the reports: run `cargo xtask readme`");
        }
        if !not_current.is_empty() {
            bail!(
                "README.md cites {} report(s) that `cargo xtask stale` does not find current: {}",
                not_current.len(),
                not_current.join(", ")
            );
        }
        eprintln!("README.md's case table matches the reports");
    } else if new != readme {
        std::fs::write(&path, new)?;
        eprintln!("README.md's case table regenerated");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const REPORT: &str = "\
# Validation report

Provenance: every run by `isph` built at commit `0123456789abcdef` (clean, release).

## Open channel (`open_channel`)

| run | overrides | status | steps | particles | wall s | input | key metrics |
|---|---|---|---|---|---|---|---|
| n40 | `` | ok | 8064 | 6320 | 592.8 | abcd | profile_l2_max=1.260e-2, mass_balance_error=8.9e-16 |

### Checks

| run | metric | value | tolerance | result | reason |
|---|---|---|---|---|---|
| n40 | count_variation | 1.745e-2 | ≤ 2.000e-2 | pass | why |

## Cavity (`cavity`)

| run | overrides | status | steps | particles | wall s | key metrics |
|---|---|---|---|---|---|---|
| n40 | `` | ok | 10 | 100 | 1.0 | profiles_rms=2.0e-3 |
";

    #[test]
    fn values_are_read_from_comparison_tables() {
        let r = "## Towed (`towed`)\n\n| run | status | wall s | cd_mean | change | recirculation_length_mean | change |\n|---|---|---|---|---|---|---|\n| fixed | ok | 33.0 | 2.5296e0 | base | 8.7504e-1 | base |\n| towed | ok | 33.2 | 2.5330e0 | +0.13 % | 8.7730e-1 | +0.26 % |\n";
        let v = values_of(r);
        let get = |run: &str, m: &str| {
            v.get(&("towed".to_string(), run.to_string(), m.to_string()))
                .copied()
        };
        assert_eq!(get("towed", "cd_mean"), Some(2.5330));
        assert_eq!(get("fixed", "recirculation_length_mean"), Some(0.87504));
        assert_eq!(get("towed", "change"), None);
        assert_eq!(get("towed", "wall s"), None);
    }

    #[test]
    fn values_are_read_per_case_from_runs_and_checks_tables() {
        let v = values_of(REPORT);
        let get = |c: &str, r: &str, m: &str| v.get(&(c.into(), r.into(), m.into())).copied();
        assert_eq!(get("open_channel", "n40", "profile_l2_max"), Some(1.26e-2));
        assert_eq!(
            get("open_channel", "n40", "count_variation"),
            Some(1.745e-2)
        );
        assert_eq!(get("open_channel", "n40", "particles"), Some(6320.0));
        assert_eq!(get("open_channel", "n40", "wall_s"), Some(592.8));
        assert_eq!(get("cavity", "n40", "profiles_rms"), Some(2.0e-3));
        assert_eq!(get("cavity", "n40", "profile_l2_max"), None);
        assert_eq!(
            get("open_channel", "n40", "count_variation.check"),
            Some(1.0)
        );
    }

    #[test]
    fn a_figure_from_a_report_that_is_not_current_is_marked() {
        let c = State::Current { commit: "a".into() };
        assert_eq!(mark(&c), "");
        let r = State::ResultsIdentical {
            commit: "a".into(),
            justified_by: vec![],
        };
        assert_eq!(mark(&r), "");
        assert_eq!(mark(&State::Unknown), " (stale)");
        let s = State::Stale {
            commit: "a".into(),
            changed: vec!["crates/x.rs".into()],
            why: "no attestation".into(),
        };
        assert_eq!(mark(&s), " (stale)");
        assert_eq!(mark(&State::Modified { commit: "a".into() }), " (stale)");
    }

    #[test]
    fn formats() {
        assert_eq!(format_value(1.26e-2, "p2").unwrap(), "1.26");
        assert_eq!(format_value(0.13652, "f4").unwrap(), "0.1365");
        assert_eq!(format_value(2.186e-3, "e2").unwrap(), "2.19e-3");
        assert!(format_value(1.0, "x2").is_err());
        assert!(format_value(1.0, "p").is_err());
        assert_eq!(format_value(1.0, "check").unwrap(), "passes");
        assert_eq!(format_value(0.0, "check").unwrap(), "fails");
    }

    #[test]
    fn a_template_names_what_it_cannot_fill() {
        let dir = std::env::temp_dir().join(format!("isph-readme-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("validation/reports")).unwrap();
        std::fs::write(dir.join("validation/reports/r.md"), REPORT).unwrap();
        let mut reps = Reports {
            root: &dir,
            read: BTreeMap::new(),
        };
        // the report's commit is not in a repository there: not current
        let (s, cited) = fill("error {r:open_channel:n40:profile_l2_max:p2} %", &mut reps).unwrap();
        assert_eq!(s, "error 1.26 (stale) %");
        assert_eq!(cited.into_iter().collect::<Vec<_>>(), vec!["r".to_string()]);
        let e = fill("{r:open_channel:n30:profile_l2_max:p2}", &mut reps).unwrap_err();
        assert!(
            e.to_string()
                .contains("no profile_l2_max of row n30 of open_channel"),
            "{e}"
        );
        assert!(fill("{r:open_channel}", &mut reps).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
