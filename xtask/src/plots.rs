//! The report's figures as hand-written SVG: the line profiles of the runs
//! against the reference points, and the Pareto plot of error against cost.

use crate::matrix::{ProfileCmp, RunSpec};
use crate::metrics::{column, re_key, read_csv};
use crate::runs::run_dir;
use anyhow::Result;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// SVG of each run's profile against the reference points of its Reynolds number.
pub fn profile_plot(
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
        let out = run_dir(root, tier, case, &r.label);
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
    write_figure(
        root,
        &file,
        &svg_plot(&p.title, &p.x, &p.y, &series, &[], false),
    )?;
    Ok(Some(file))
}

/// The Pareto plot of `(label, wall seconds, error)` points (sorted by
/// cost), the Pareto-optimal ones (`front`) joined by a line; log axes.
pub fn pareto_plot(title: &str, error: &str, pts: &[(String, f64, f64)], front: &[bool]) -> String {
    let series = vec![
        (
            "runs".to_string(),
            pts.iter().map(|p| (p.1, p.2)).collect::<Vec<_>>(),
            false,
        ),
        (
            "Pareto front".to_string(),
            pts.iter()
                .zip(front)
                .filter(|(_, on)| **on)
                .map(|(p, _)| (p.1, p.2))
                .collect(),
            true,
        ),
    ];
    let labels: Vec<(f64, f64, String)> = pts.iter().map(|p| (p.1, p.2, p.0.clone())).collect();
    svg_plot(title, "wall seconds", error, &series, &labels, true)
}

/// Write figure `file` into `validation/reports/`.
pub fn write_figure(root: &Path, file: &str, svg: &str) -> Result<()> {
    std::fs::create_dir_all(root.join("validation/reports"))?;
    std::fs::write(root.join("validation/reports").join(file), svg)?;
    Ok(())
}

/// A plotted series: name, points, drawn as a line (else as markers).
pub type Series = (String, Vec<(f64, f64)>, bool);

/// A minimal line/scatter plot as SVG: `(name, points, as_line)`; optional
/// point labels; log axes for the Pareto plot.
pub fn svg_plot(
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
