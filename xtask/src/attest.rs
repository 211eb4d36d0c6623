//! Fingerprint attestations (`validation/fingerprints/<key>.txt`): the
//! fingerprint rows of one `isph` build, stated bit-exactly, so that
//! `cargo xtask stale` can tell a report whose crates changed since its
//! build but whose results did not.
//!
//! The key names the *dependency tree* of a build: a digest of the git ids of
//! `crates/`, `Cargo.toml`, `Cargo.lock` (and `rust-toolchain[.toml]` when
//! there is one) at its commit. Two commits with the same key build the same
//! binary (on one machine and toolchain), so one attestation serves both.
//!
//! An attestation records the commit its binary was built at, the commit
//! whose fingerprint rows and case files it ran (`rows_at`), the profile, the
//! machine (arch, OS, CPU model) and `rustc -V`, and per row: a digest of the
//! row's inputs (the case file's bytes and the `--set` overrides), the final
//! state's digest, steps, status, particle count and every metric as the hex
//! of its `f64` bits. A row whose options the binary rejects is recorded as
//! absent (with the reason), not as a result.
//!
//! [`compare`] states whether the build attested by `new` reproduced, bit for
//! bit, every row `old` ran: the rule behind "current (results-identical)"
//! in [`crate::stale`].

use crate::report::git;
use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The paths whose git ids make a build's key (those that go into the
/// `isph` binary; the toolchain files only when present).
pub const KEY_PATHS: [&str; 5] = [
    "crates",
    "Cargo.toml",
    "Cargo.lock",
    "rust-toolchain",
    "rust-toolchain.toml",
];

/// Where the attestations are kept, relative to the workspace.
pub const DIR: &str = "validation/fingerprints";

/// FNV-1a over bytes.
pub fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The key of a dependency tree from the git ids of [`KEY_PATHS`] (`None`:
/// absent at that commit): 16 hex digits.
pub fn key_of(ids: &[(&str, Option<&str>)]) -> String {
    let text: String = ids
        .iter()
        .map(|(p, id)| format!("{p} {}\n", id.unwrap_or("absent")))
        .collect();
    format!("{:016x}", fnv(text.as_bytes()))
}

/// The key of `commit`'s dependency tree (`crates/`, `Cargo.toml` and
/// `Cargo.lock` must exist there).
pub fn key_at(root: &Path, commit: &str) -> Result<String> {
    let mut ids = Vec::new();
    for p in KEY_PATHS {
        let id = git(
            root,
            &["rev-parse", "--verify", "-q", &format!("{commit}:{p}")],
        );
        if id.is_none() && ["crates", "Cargo.toml", "Cargo.lock"].contains(&p) {
            bail!("commit {commit} has no {p} in this repository");
        }
        ids.push((p, id));
    }
    Ok(key_of(
        &ids.iter()
            .map(|(p, id)| (*p, id.as_deref()))
            .collect::<Vec<_>>(),
    ))
}

/// One fingerprint row as attested.
#[derive(Debug, Clone, PartialEq)]
pub enum Row {
    /// The row ran: its final state and metrics (name → hex of the f64's
    /// bits, or `null`).
    Ran {
        input: String,
        state: String,
        steps: u64,
        status: String,
        particles: u64,
        metrics: BTreeMap<String, String>,
    },
    /// The binary refused the row's inputs (an option it does not know).
    Absent { input: String, reason: String },
}

impl Row {
    fn input(&self) -> &str {
        match self {
            Row::Ran { input, .. } | Row::Absent { input, .. } => input,
        }
    }
}

/// The metrics of a `summary.json` as attested: each value as the hex of
/// its `f64` bits (exact: serde_json parses with `float_roundtrip`), `null`
/// for a value that is not a number.
pub fn metric_bits(metrics: &serde_json::Value) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    if let Some(m) = metrics.as_object() {
        for (k, v) in m {
            let s = match v.as_f64() {
                Some(x) => format!("{:016x}", x.to_bits()),
                None => "null".to_string(),
            };
            out.insert(k.clone(), s);
        }
    }
    out
}

/// The machine and toolchain an attestation's digests belong to.
#[derive(Debug, Clone, PartialEq)]
pub struct Machine {
    pub arch: String,
    pub os: String,
    pub cpu: String,
    pub rustc: String,
}

impl Machine {
    /// This machine, and the `rustc` the workspace builds with.
    pub fn this(root: &Path) -> Machine {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let rustc = std::process::Command::new("rustc")
            .current_dir(root)
            .arg("-V")
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        Machine {
            arch: std::env::consts::ARCH.into(),
            os: std::env::consts::OS.into(),
            cpu,
            rustc,
        }
    }
}

/// One attestation file.
#[derive(Debug, Clone, PartialEq)]
pub struct Attestation {
    pub key: String,
    /// The commit the attested binary was built at.
    pub commit: String,
    /// The commit whose fingerprint rows and case files were run.
    pub rows_at: String,
    pub profile: String,
    pub machine: Machine,
    pub rows: BTreeMap<String, Row>,
}

impl Attestation {
    /// The file's text (line-oriented; metric lines also give the value).
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "# isph fingerprint attestation, written by `cargo xtask fingerprint --attest`\n\
             # (xtask/src/attest.rs): every row bit-exact; digests hold for this machine and toolchain only\n\
             key {}\ncommit {}\nrows_at {}\nprofile {}\narch {}\nos {}\ncpu {}\nrustc {}\n",
            self.key,
            self.commit,
            self.rows_at,
            self.profile,
            self.machine.arch,
            self.machine.os,
            self.machine.cpu,
            self.machine.rustc
        );
        for (label, row) in &self.rows {
            match row {
                Row::Ran {
                    input,
                    state,
                    steps,
                    status,
                    particles,
                    metrics,
                } => {
                    s += &format!(
                        "row {label} input {input} state {state} steps {steps} status {status} particles {particles}\n"
                    );
                    for (m, bits) in metrics {
                        let value = u64::from_str_radix(bits, 16)
                            .map(|b| format!("{:e}", f64::from_bits(b)))
                            .unwrap_or_default();
                        s += &format!("  {m} {bits} {value}\n");
                    }
                }
                Row::Absent { input, reason } => {
                    s += &format!("row {label} input {input} absent {reason}\n");
                }
            }
        }
        s
    }

    /// Read a file [`Attestation::to_text`] wrote.
    pub fn parse(text: &str) -> Result<Attestation> {
        let mut head: BTreeMap<&str, String> = BTreeMap::new();
        let mut rows: BTreeMap<String, Row> = BTreeMap::new();
        let mut current: Option<String> = None;
        for (n, line) in text.lines().enumerate() {
            let ctx = || format!("line {}: `{line}`", n + 1);
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            if let Some(m) = line.strip_prefix("  ") {
                let label = current.as_ref().with_context(ctx)?;
                let mut w = m.split_whitespace();
                let (Some(name), Some(bits)) = (w.next(), w.next()) else {
                    bail!("{}: expected `  METRIC BITS [VALUE]`", ctx());
                };
                match rows.get_mut(label) {
                    Some(Row::Ran { metrics, .. }) => {
                        metrics.insert(name.into(), bits.into());
                    }
                    _ => bail!("{}: a metric of a row that did not run", ctx()),
                }
                continue;
            }
            let (word, rest) = line.split_once(' ').unwrap_or((line, ""));
            if word != "row" {
                head.insert(word, rest.trim().to_string());
                continue;
            }
            let w: Vec<&str> = rest.split_whitespace().collect();
            let row = match w[..] {
                [label, "input", input, "state", state, "steps", steps, "status", status, "particles", particles] => {
                    (
                        label,
                        Row::Ran {
                            input: input.into(),
                            state: state.into(),
                            steps: steps.parse().with_context(ctx)?,
                            status: status.into(),
                            particles: particles.parse().with_context(ctx)?,
                            metrics: BTreeMap::new(),
                        },
                    )
                }
                [label, "input", input, "absent", ..] => (
                    label,
                    Row::Absent {
                        input: input.into(),
                        reason: w[4..].join(" "),
                    },
                ),
                _ => bail!("{}: not a row line", ctx()),
            };
            current = Some(row.0.to_string());
            rows.insert(row.0.to_string(), row.1);
        }
        let mut get = |k: &str| {
            head.remove(k)
                .with_context(|| format!("no `{k}` line in the attestation"))
        };
        Ok(Attestation {
            key: get("key")?,
            commit: get("commit")?,
            rows_at: get("rows_at")?,
            profile: get("profile")?,
            machine: Machine {
                arch: get("arch")?,
                os: get("os")?,
                cpu: get("cpu")?,
                rustc: get("rustc")?,
            },
            rows,
        })
    }

    /// The file of this attestation under the workspace.
    pub fn path(root: &Path, key: &str) -> PathBuf {
        root.join(DIR).join(format!("{key}.txt"))
    }

    /// The attestation of `key`, if one is committed (an unreadable file is
    /// an error: it must not pass for a missing one silently).
    pub fn load(root: &Path, key: &str) -> Result<Option<Attestation>> {
        let p = Self::path(root, key);
        if !p.exists() {
            return Ok(None);
        }
        let t = std::fs::read_to_string(&p)?;
        Attestation::parse(&t)
            .with_context(|| format!("reading {}", p.display()))
            .map(Some)
    }
}

/// What [`compare`] found between the attestation of a report's build
/// (`old`) and of HEAD's (`new`).
#[derive(Debug, Default, PartialEq)]
pub struct Comparison {
    /// Rows both ran on the same inputs, with every figure both report
    /// bit-identical.
    pub identical: BTreeSet<String>,
    /// What differs (`row: what`): a state, a step or particle count, a
    /// status, a metric both report, or a row `old` ran that `new` refuses.
    pub differences: Vec<String>,
    /// Rows not compared, with why (absent from one file, refused by the
    /// old build, or run on different inputs).
    pub not_compared: Vec<String>,
    /// Why the two cannot be compared at all (different machine or
    /// toolchain, a build that was not release), if so.
    pub incomparable: Option<String>,
}

impl Comparison {
    /// No difference, and the two are comparable.
    pub fn agrees(&self) -> bool {
        self.incomparable.is_none() && self.differences.is_empty()
    }
}

/// Compare two attestations row by row (every row, not only those of one
/// case: the scheme variants are spread over the scenes, so a report's runs
/// may take a path that another case's row exercises).
///
/// - the machine (arch, OS, CPU model), `rustc -V` and the profile
///   (`release`) must agree, else nothing is compared;
/// - a row in both, on the same inputs, must have the same state digest,
///   steps, status and particle count, and every metric that both report
///   must have the same bits (a metric only one build reports is not a
///   difference: a newer build may add metrics);
/// - a row `old` ran and `new` refuses is a difference (HEAD could not
///   rerun it); a row `old` refuses, a row missing from either file, or a
///   row whose inputs differ between the files is not compared.
pub fn compare(old: &Attestation, new: &Attestation) -> Comparison {
    let mut c = Comparison::default();
    if old.machine != new.machine {
        c.incomparable = Some(format!(
            "attested on different machines or toolchains ({} / {} / {} / {} against {} / {} / {} / {})",
            old.machine.arch, old.machine.os, old.machine.cpu, old.machine.rustc,
            new.machine.arch, new.machine.os, new.machine.cpu, new.machine.rustc
        ));
        return c;
    }
    if old.profile != "release" || new.profile != "release" {
        c.incomparable = Some(format!(
            "profiles {} and {} (release builds only)",
            old.profile, new.profile
        ));
        return c;
    }
    let labels: BTreeSet<&String> = old.rows.keys().chain(new.rows.keys()).collect();
    for label in labels {
        let (Some(a), Some(b)) = (old.rows.get(label), new.rows.get(label)) else {
            let missing = if old.rows.contains_key(label) {
                &new.commit
            } else {
                &old.commit
            };
            c.not_compared.push(format!(
                "{label}: not in the attestation of {}",
                short(missing)
            ));
            continue;
        };
        if a.input() != b.input() {
            c.not_compared
                .push(format!("{label}: run on different inputs"));
            continue;
        }
        match (a, b) {
            (Row::Absent { reason, .. }, _) => c.not_compared.push(format!(
                "{label}: refused by the build at {} ({reason})",
                short(&old.commit)
            )),
            (Row::Ran { .. }, Row::Absent { reason, .. }) => c.differences.push(format!(
                "{label}: refused by the build at {} ({reason})",
                short(&new.commit)
            )),
            (
                Row::Ran {
                    state: s1,
                    steps: n1,
                    status: st1,
                    particles: p1,
                    metrics: m1,
                    ..
                },
                Row::Ran {
                    state: s2,
                    steps: n2,
                    status: st2,
                    particles: p2,
                    metrics: m2,
                    ..
                },
            ) => {
                let before = c.differences.len();
                let mut differ = |what: String| c.differences.push(format!("{label}: {what}"));
                if s1 != s2 {
                    differ(format!("state {s1} → {s2}"));
                }
                if n1 != n2 {
                    differ(format!("steps {n1} → {n2}"));
                }
                if st1 != st2 {
                    differ(format!("status {st1} → {st2}"));
                }
                if p1 != p2 {
                    differ(format!("particles {p1} → {p2}"));
                }
                for (m, x) in m1 {
                    if let Some(y) = m2.get(m) {
                        if x != y {
                            differ(format!("{m} {x} → {y}"));
                        }
                    }
                }
                if c.differences.len() == before {
                    c.identical.insert(label.clone());
                }
            }
        }
    }
    c
}

/// The first ten characters of a commit id.
pub fn short(c: &str) -> &str {
    c.get(..10).unwrap_or(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn machine() -> Machine {
        Machine {
            arch: "x86_64".into(),
            os: "linux".into(),
            cpu: "Some CPU".into(),
            rustc: "rustc 1.0.0".into(),
        }
    }

    fn ran(state: &str, metrics: &[(&str, f64)]) -> Row {
        Row::Ran {
            input: "00aa".into(),
            state: state.into(),
            steps: 30,
            status: "ok".into(),
            particles: 576,
            metrics: metrics
                .iter()
                .map(|(k, v)| (k.to_string(), format!("{:016x}", v.to_bits())))
                .collect(),
        }
    }

    fn att(commit: &str, rows: Vec<(&str, Row)>) -> Attestation {
        Attestation {
            key: "k".into(),
            commit: commit.into(),
            rows_at: commit.into(),
            profile: "release".into(),
            machine: machine(),
            rows: rows.into_iter().map(|(l, r)| (l.to_string(), r)).collect(),
        }
    }

    #[test]
    fn the_key_follows_the_ids_only() {
        let a = key_of(&[("crates", Some("t1")), ("Cargo.toml", Some("b1"))]);
        assert_eq!(a.len(), 16);
        assert_eq!(
            a,
            key_of(&[("crates", Some("t1")), ("Cargo.toml", Some("b1"))])
        );
        assert_ne!(
            a,
            key_of(&[("crates", Some("t2")), ("Cargo.toml", Some("b1"))])
        );
        assert_ne!(a, key_of(&[("crates", Some("t1")), ("Cargo.toml", None)]));
        // in this repository: HEAD's key is that of its own tree ids, and a
        // commit that is not there has none
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let head = key_at(&root, "HEAD").expect("the tests run in a git checkout");
        let ids: Vec<(&str, Option<String>)> = KEY_PATHS
            .iter()
            .map(|p| {
                (
                    *p,
                    git(
                        &root,
                        &["rev-parse", "-q", "--verify", &format!("HEAD:{p}")],
                    ),
                )
            })
            .collect();
        let ids: Vec<(&str, Option<&str>)> = ids.iter().map(|(p, i)| (*p, i.as_deref())).collect();
        assert_eq!(head, key_of(&ids));
        assert!(key_at(&root, "0000000000000000000000000000000000000000").is_err());
    }

    #[test]
    fn the_text_reads_back() {
        let mut a = att(
            "c1",
            vec![
                (
                    "tg",
                    ran("9def", &[("decay_rate_error", 1.25e-2), ("x", -0.0)]),
                ),
                (
                    "cyl",
                    Row::Absent {
                        input: "11".into(),
                        reason: "isph: unknown field `Circle`".into(),
                    },
                ),
            ],
        );
        if let Some(Row::Ran { metrics, .. }) = a.rows.get_mut("tg") {
            metrics.insert("nan".into(), "null".into());
        }
        assert_eq!(Attestation::parse(&a.to_text()).unwrap(), a);
        assert!(Attestation::parse("key k\n").is_err());
        assert!(Attestation::parse(&(a.to_text() + "row broken\n")).is_err());
    }

    #[test]
    fn equal_rows_agree() {
        let old = att("c1", vec![("tg", ran("9def", &[("e", 1.0)]))]);
        let new = att("c2", vec![("tg", ran("9def", &[("e", 1.0)]))]);
        let c = compare(&old, &new);
        assert!(c.agrees(), "{c:?}");
        assert_eq!(c.identical.len(), 1);
    }

    #[test]
    fn a_differing_digest_or_metric_bit_is_a_difference() {
        let old = att("c1", vec![("tg", ran("9def", &[("e", 1.0)]))]);
        let c = compare(&old, &att("c2", vec![("tg", ran("9dee", &[("e", 1.0)]))]));
        assert!(!c.agrees());
        assert!(c.differences[0].contains("state 9def → 9dee"), "{c:?}");
        let one_ulp = f64::from_bits(1.0f64.to_bits() + 1);
        let c = compare(
            &old,
            &att("c2", vec![("tg", ran("9def", &[("e", one_ulp)]))]),
        );
        assert_eq!(c.differences.len(), 1, "{c:?}");
        assert!(c.identical.is_empty());
    }

    #[test]
    fn a_metric_only_one_build_reports_is_not_a_difference() {
        let old = att("c1", vec![("tg", ran("9def", &[("e", 1.0)]))]);
        let new = att("c2", vec![("tg", ran("9def", &[("e", 1.0), ("new", 3.0)]))]);
        assert!(compare(&old, &new).agrees());
        assert!(compare(&new, &old).agrees());
    }

    #[test]
    fn absent_rows() {
        let absent = Row::Absent {
            input: "00aa".into(),
            reason: "unknown option".into(),
        };
        let both = |r: Row| vec![("tg", ran("9def", &[])), ("cyl", r)];
        // refused by the old build: not compared
        let c = compare(
            &att("c1", both(absent.clone())),
            &att("c2", both(ran("1", &[]))),
        );
        assert!(c.agrees(), "{c:?}");
        assert_eq!(c.identical.len(), 1);
        assert!(c.not_compared[0].starts_with("cyl: refused by the build at c1"));
        // ran by the old build, refused by the new: a difference
        let c = compare(&att("c1", both(ran("1", &[]))), &att("c2", both(absent)));
        assert!(!c.agrees());
        // missing from one file, or run on other inputs: not compared
        let c = compare(
            &att("c1", vec![("tg", ran("9def", &[]))]),
            &att("c2", both(ran("1", &[]))),
        );
        assert!(c.agrees());
        assert_eq!(
            c.not_compared,
            vec!["cyl: not in the attestation of c1".to_string()]
        );
        let mut other = ran("2", &[]);
        if let Row::Ran { input, .. } = &mut other {
            *input = "ffff".into();
        }
        let c = compare(&att("c1", both(ran("1", &[]))), &att("c2", both(other)));
        assert!(c.agrees());
        assert_eq!(
            c.not_compared,
            vec!["cyl: run on different inputs".to_string()]
        );
    }

    #[test]
    fn other_machines_or_profiles_are_not_compared() {
        let old = att("c1", vec![("tg", ran("9def", &[]))]);
        let mut new = old.clone();
        new.machine.rustc = "rustc 2.0.0".into();
        let c = compare(&old, &new);
        assert!(!c.agrees() && c.incomparable.is_some());
        let mut new = old.clone();
        new.profile = "debug".into();
        assert!(!compare(&old, &new).agrees());
    }
}
