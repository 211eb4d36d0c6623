//! Metrics derived from a run's output files: line profiles and points
//! against reference data (CSV reading, linear interpolation).

use crate::matrix::Validation;
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// Read a CSV with a header row (lines starting with `#` skipped).
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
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

pub fn column(h: &[String], rows: &[Vec<f64>], name: &str, file: &Path) -> Result<Vec<f64>> {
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
pub fn interp(xs: &[f64], ys: &[f64], x: f64) -> f64 {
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

pub fn re_key(summary: &serde_json::Value) -> String {
    let re = summary["reynolds"].as_f64().unwrap_or(f64::NAN);
    if re.fract() == 0.0 {
        format!("{re:.0}")
    } else {
        format!("{re}")
    }
}

/// Profile and point comparisons of one run, added to its metrics.
pub fn derive_metrics(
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_linear_inside_and_constant_outside() {
        let (xs, ys) = ([0.0, 1.0, 3.0], [0.0, 2.0, 0.0]);
        assert_eq!(interp(&xs, &ys, 0.5), 1.0);
        assert_eq!(interp(&xs, &ys, 2.0), 1.0);
        assert_eq!(interp(&xs, &ys, -1.0), 0.0);
        assert_eq!(interp(&xs, &ys, 9.0), 0.0);
        assert!(interp(&[], &[], 0.0).is_nan());
    }

    #[test]
    fn csv_skips_comments_and_names_a_missing_column() {
        let path = std::env::temp_dir().join(format!("xtask-csv-{}.csv", std::process::id()));
        std::fs::write(&path, "# provenance\n y , Re100\n0, 1.5\n\n1,x\n").unwrap();
        let (h, rows) = read_csv(&path).unwrap();
        assert_eq!(h, ["y", "Re100"]);
        assert_eq!(column(&h, &rows, "y", &path).unwrap(), [0.0, 1.0]);
        let re = column(&h, &rows, "Re100", &path).unwrap();
        assert_eq!(re[0], 1.5);
        assert!(re[1].is_nan());
        let e = column(&h, &rows, "Re400", &path).err().unwrap().to_string();
        assert!(e.contains("no column `Re400` (has y, Re100)"), "{e}");
        std::fs::remove_file(&path).unwrap();
        let key = |re: f64| re_key(&serde_json::json!({ "reynolds": re }));
        assert_eq!(
            (key(100.0), key(2.5)),
            ("100".to_string(), "2.5".to_string())
        );
    }
}
