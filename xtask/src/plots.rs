//! The report's figures as hand-written SVG: the line profiles of the runs
//! against the reference points, and the Pareto plot of error against cost.
//!
//! A figure is a grid of panels (small multiples: one per Reynolds number
//! of a profile plot) on shared axes with round tick values ("nice
//! numbers": steps of 1, 2 or 5 × 10^k; decades on log axes); reference
//! data are black markers, runs coloured lines or markers, and each panel
//! has its own legend below it.

use crate::matrix::{ProfileCmp, RunSpec};
use crate::metrics::{column, re_key, read_csv};
use crate::runs::run_dir;
use anyhow::Result;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// SVG of each run's profile against the reference points of its Reynolds
/// number: a panel per Reynolds number (increasing), its runs by resolution.
pub fn profile_plot(
    p: &ProfileCmp,
    dir: &Path,
    runs: &[&RunSpec],
    results: &BTreeMap<String, serde_json::Value>,
    root: &Path,
    tier: &str,
    case: &str,
) -> Result<Option<String>> {
    let ref_file = dir.join(&p.reference);
    let (rh, rrows) = read_csv(&ref_file)?;
    let rx = column(&rh, &rrows, &p.ref_x, &ref_file)?;
    // (Reynolds number, (resolution, curve)) of every run that has the profile
    let mut curves = Vec::new();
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
        let resolution = s["resolution"].as_f64().unwrap_or(f64::NAN);
        let curve = Series::new(&r.label, xs.into_iter().zip(ys).collect(), Style::Line);
        curves.push((re_key(s), (resolution, curve)));
    }
    if curves.is_empty() {
        return Ok(None);
    }
    let panels = group_by_key(curves)
        .into_iter()
        .map(|(key, mut runs)| {
            runs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut series = Vec::new();
            let ref_col = p.ref_y.replace("{reynolds}", &key);
            if let Ok(ry) = column(&rh, &rrows, &ref_col, &ref_file) {
                let pts = rx.iter().copied().zip(ry).collect();
                series.push(Series::new("Ghia et al. 1982", pts, Style::Reference));
            }
            series.extend(runs.into_iter().map(|(_, c)| c));
            Panel {
                title: format!("Re {key}"),
                series,
                labels: Vec::new(),
            }
        })
        .collect();
    let fig = Figure {
        title: &p.title,
        xlabel: &p.x,
        ylabel: &p.y,
        log: false,
        panels,
    };
    let file = format!("{tier}-{case}-{}.svg", p.metric);
    write_figure(root, &file, &fig.to_svg())?;
    Ok(Some(file))
}

/// The Pareto plot of `(label, wall seconds, error)` points (sorted by
/// cost), the Pareto-optimal ones (`front`) joined by a line; log axes.
pub fn pareto_plot(title: &str, error: &str, pts: &[(String, f64, f64)], front: &[bool]) -> String {
    let runs = pts.iter().map(|p| (p.1, p.2)).collect();
    let optimal = pts
        .iter()
        .zip(front)
        .filter(|(_, on)| **on)
        .map(|(p, _)| (p.1, p.2))
        .collect();
    let panel = Panel {
        title: String::new(),
        series: vec![
            Series::new("runs", runs, Style::Markers),
            Series::new("Pareto front", optimal, Style::Line),
        ],
        labels: pts.iter().map(|p| (p.1, p.2, p.0.clone())).collect(),
    };
    Figure {
        title,
        xlabel: "wall seconds",
        ylabel: error,
        log: true,
        panels: vec![panel],
    }
    .to_svg()
}

/// Write figure `file` into `validation/reports/`.
pub fn write_figure(root: &Path, file: &str, svg: &str) -> Result<()> {
    std::fs::create_dir_all(root.join("validation/reports"))?;
    std::fs::write(root.join("validation/reports").join(file), svg)?;
    Ok(())
}

/// Group `items` by their key, one group per panel: keys that are numbers
/// in increasing order, then the others in order of first appearance; the
/// items of a group keep their order.
pub fn group_by_key<T>(items: Vec<(String, T)>) -> Vec<(String, Vec<T>)> {
    let mut groups: Vec<(String, Vec<T>)> = Vec::new();
    for (key, item) in items {
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(item),
            None => groups.push((key, vec![item])),
        }
    }
    // a stable sort: non-numbers (NaN, compared as greater) keep their order
    let num = |k: &str| k.parse::<f64>().ok().filter(|v| !v.is_nan());
    groups.sort_by(|a, b| match (num(&a.0), num(&b.0)) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    groups
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// A run's curve: a coloured line.
    Line,
    /// Runs as coloured points (no order between them).
    Markers,
    /// Reference data: black open markers, drawn over the runs.
    Reference,
}

/// A plotted series: legend name, points, style.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
}

impl Series {
    pub fn new(name: &str, points: Vec<(f64, f64)>, style: Style) -> Self {
        Self {
            name: name.to_string(),
            points,
            style,
        }
    }
}

/// One panel of a figure: its title (e.g. `Re 100`), series, and text
/// labels at points.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub series: Vec<Series>,
    pub labels: Vec<(f64, f64, String)>,
}

/// Panels on shared axes (linear, or log10 on both for `log`).
pub struct Figure<'a> {
    pub title: &'a str,
    pub xlabel: &'a str,
    pub ylabel: &'a str,
    pub log: bool,
    pub panels: Vec<Panel>,
}

/// Colours of the runs of a panel, in order (black is the reference's).
const PALETTE: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// Panel geometry: margins left, right, top (panel title), below the frame
/// (tick labels and axis label), and the height of a legend entry.
const ML: f64 = 62.0;
const MR: f64 = 18.0;
const MT: f64 = 24.0;
const MB: f64 = 40.0;
const LEGEND_ROW: f64 = 15.0;
/// Height of the figure's title line.
const TITLE_H: f64 = 28.0;

impl Figure<'_> {
    /// The figure as a standalone SVG document.
    pub fn to_svg(&self) -> String {
        let n = self.panels.len().max(1);
        let cols = match n {
            1..=3 => n,
            4 => 2,
            _ => 3,
        };
        let rows = n.div_ceil(cols);
        // one panel gets more room (a Pareto plot and its point labels)
        let (pw, ph) = if n == 1 {
            (500.0, 330.0)
        } else {
            (270.0, 220.0)
        };
        let entries = self
            .panels
            .iter()
            .map(|p| p.series.len())
            .max()
            .unwrap_or(0);
        let cell_w = ML + pw + MR;
        let cell_h = MT + ph + MB + LEGEND_ROW * entries as f64 + 8.0;
        let (w, h) = (cols as f64 * cell_w, TITLE_H + rows as f64 * cell_h);
        let all = self.panels.iter().flat_map(|p| p.series.iter());
        let x = Axis::new(
            all.clone().flat_map(|s| s.points.iter().map(|p| p.0)),
            self.log,
        );
        let y = Axis::new(all.flat_map(|s| s.points.iter().map(|p| p.1)), self.log);
        let mut s = format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"11\">\n\
             <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
             <text x=\"{}\" y=\"19\" text-anchor=\"middle\" font-size=\"14\">{}</text>\n",
            w / 2.0,
            esc(self.title)
        );
        for (i, panel) in self.panels.iter().enumerate() {
            let (cx, cy) = (
                (i % cols) as f64 * cell_w,
                TITLE_H + (i / cols) as f64 * cell_h,
            );
            let _ = writeln!(s, "<g transform=\"translate({cx},{cy})\">");
            let frame = Frame {
                x: &x,
                y: &y,
                w: pw,
                h: ph,
            };
            self.panel_svg(&mut s, panel, &frame);
            s.push_str("</g>\n");
        }
        s.push_str("</svg>\n");
        s
    }

    /// One panel, in coordinates local to its grid cell.
    fn panel_svg(&self, s: &mut String, panel: &Panel, f: &Frame) {
        if !panel.title.is_empty() {
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"16\" text-anchor=\"middle\" font-size=\"12\" font-weight=\"bold\">{}</text>",
                ML + f.w / 2.0,
                esc(&panel.title)
            );
        }
        f.axes(s, self.xlabel, self.ylabel, self.log);
        let colour = colours(&panel.series);
        // runs first, the reference markers over them
        let order = [Style::Line, Style::Markers, Style::Reference];
        for style in order {
            for (ser, c) in panel.series.iter().zip(&colour) {
                if ser.style == style {
                    f.series(s, ser, c);
                }
            }
        }
        for (x, y, l) in &panel.labels {
            if let Some((px, py)) = f.at(*x, *y) {
                // above right of the point; in the frame's right part below
                // left of it (under a Pareto front, where no point can be)
                let (lx, ly, anchor) = if px > ML + 0.7 * f.w {
                    (px - 5.0, py + 12.0, "end")
                } else {
                    (px + 5.0, py - 4.0, "start")
                };
                let _ = writeln!(
                    s,
                    "<text x=\"{lx:.2}\" y=\"{ly:.2}\" text-anchor=\"{anchor}\" font-size=\"9\" fill=\"#444\">{}</text>",
                    esc(l)
                );
            }
        }
        for (k, (ser, c)) in panel.series.iter().zip(&colour).enumerate() {
            let ly = MT + f.h + MB + LEGEND_ROW * k as f64 + 6.0;
            s.push_str(&swatch(ser.style, c, ML + 4.0, ly));
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{}\">{}</text>",
                ML + 30.0,
                ly + 4.0,
                esc(&ser.name)
            );
        }
    }
}

/// The colour of each series of a panel: black for the reference, the
/// palette in order for the others.
fn colours(series: &[Series]) -> Vec<&'static str> {
    let mut k = 0;
    series
        .iter()
        .map(|s| {
            if s.style == Style::Reference {
                return "black";
            }
            k += 1;
            PALETTE[(k - 1) % PALETTE.len()]
        })
        .collect()
}

/// A legend's sample of a style, centred vertically on `y`, from `x`.
fn swatch(style: Style, c: &str, x: f64, y: f64) -> String {
    match style {
        Style::Line => format!(
            "<line x1=\"{x}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"{c}\" stroke-width=\"2\"/>",
            x + 20.0
        ),
        Style::Markers | Style::Reference => marker(style, c, x + 10.0, y),
    }
}

/// A point marker: a filled coloured dot for runs, a black ring for the reference.
fn marker(style: Style, c: &str, x: f64, y: f64) -> String {
    if style == Style::Reference {
        format!("<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"3.5\" fill=\"none\" stroke=\"black\" stroke-width=\"1.3\"/>")
    } else {
        format!("<circle cx=\"{x:.2}\" cy=\"{y:.2}\" r=\"3.5\" fill=\"{c}\" fill-opacity=\"0.8\"/>")
    }
}

/// The data range of an axis (padded), and its ticks.
#[derive(Debug)]
struct Axis {
    /// Bounds in plotted units (log10 of the value on a log axis).
    lo: f64,
    hi: f64,
    log: bool,
    ticks: Vec<f64>,
}

impl Axis {
    /// The axis over `values` (non-finite ones, and on a log axis those
    /// ≤ 0, left out), padded by 5 % of the range on either side.
    fn new(values: impl Iterator<Item = f64>, log: bool) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter_map(|v| plotted(v, log)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        } else if hi <= lo {
            (lo, hi) = (lo - 0.5, hi + 0.5);
        }
        let pad = 0.05 * (hi - lo);
        let (lo, hi) = (lo - pad, hi + pad);
        let ticks = if log {
            log_ticks(10f64.powf(lo), 10f64.powf(hi))
        } else {
            nice_ticks(lo, hi, 5)
        };
        Self { lo, hi, log, ticks }
    }

    /// Where `v` lies on the axis, 0 at `lo` and 1 at `hi` (`None` when it
    /// cannot be plotted).
    fn frac(&self, v: f64) -> Option<f64> {
        plotted(v, self.log).map(|t| (t - self.lo) / (self.hi - self.lo))
    }
}

/// `v` in plotted units: itself, or its log10 on a log axis; `None` for
/// non-finite values and, on a log axis, values ≤ 0.
fn plotted(v: f64, log: bool) -> Option<f64> {
    match log {
        _ if !v.is_finite() => None,
        true if v <= 0.0 => None,
        true => Some(v.log10()),
        false => Some(v),
    }
}

/// A panel's plot area (`w` × `h` at `(ML, MT)` of its cell) on two axes.
struct Frame<'a> {
    x: &'a Axis,
    y: &'a Axis,
    w: f64,
    h: f64,
}

impl Frame<'_> {
    /// The position of the point `(x, y)` in the cell, if it can be plotted.
    fn at(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        Some((
            ML + self.x.frac(x)? * self.w,
            MT + self.h - self.y.frac(y)? * self.h,
        ))
    }

    /// Grid lines, frame, tick marks and labels, axis labels.
    fn axes(&self, s: &mut String, xlabel: &str, ylabel: &str, log: bool) {
        let (b, r) = (MT + self.h, ML + self.w);
        let mut grid = String::new();
        let mut marks = String::new();
        for &t in &self.x.ticks {
            let Some(fx) = self.x.frac(t) else { continue };
            let px = ML + fx * self.w;
            let _ = write!(grid, "M{px:.2} {MT}V{b}");
            let _ = write!(marks, "M{px:.2} {b}v4");
            let _ = writeln!(
                s,
                "<text x=\"{px:.2}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
                b + 16.0,
                fmt_tick(t)
            );
        }
        for &t in &self.y.ticks {
            let Some(fy) = self.y.frac(t) else { continue };
            let py = b - fy * self.h;
            let _ = write!(grid, "M{ML} {py:.2}H{r}");
            let _ = write!(marks, "M{ML} {py:.2}h-4");
            let _ = writeln!(
                s,
                "<text x=\"{}\" y=\"{:.2}\" text-anchor=\"end\">{}</text>",
                ML - 7.0,
                py + 4.0,
                fmt_tick(t)
            );
        }
        let suffix = if log { " (log)" } else { "" };
        let _ = write!(
            s,
            "<path d=\"{grid}\" stroke=\"#e4e4e4\" fill=\"none\"/>\n\
             <rect x=\"{ML}\" y=\"{MT}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>\n\
             <path d=\"{marks}\" stroke=\"black\" fill=\"none\"/>\n\
             <text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}{suffix}</text>\n\
             <text x=\"14\" y=\"{}\" transform=\"rotate(-90 14 {})\" text-anchor=\"middle\">{}{suffix}</text>\n",
            self.w,
            self.h,
            ML + self.w / 2.0,
            b + 33.0,
            esc(xlabel),
            MT + self.h / 2.0,
            MT + self.h / 2.0,
            esc(ylabel),
        );
    }

    /// One series in colour `c`.
    fn series(&self, s: &mut String, ser: &Series, c: &str) {
        let pts: Vec<(f64, f64)> = ser
            .points
            .iter()
            .filter_map(|p| self.at(p.0, p.1))
            .collect();
        if ser.style == Style::Line && pts.len() > 1 {
            let d: Vec<String> = pts
                .iter()
                .map(|p| format!("{:.2},{:.2}", p.0, p.1))
                .collect();
            let _ = writeln!(
                s,
                "<polyline fill=\"none\" stroke=\"{c}\" stroke-width=\"1.6\" stroke-linejoin=\"round\" points=\"{}\"/>",
                d.join(" ")
            );
            return;
        }
        // markers (and a line of a single point, which would not show)
        let style = if ser.style == Style::Line {
            Style::Markers
        } else {
            ser.style
        };
        for p in pts {
            let _ = writeln!(s, "{}", marker(style, c, p.0, p.1));
        }
    }
}

/// The value `i × m × 10^k`, rounded as the decimal it is (dividing by an
/// exact power of ten rather than multiplying by an inexact one).
fn decimal(i: i64, m: i64, k: i32) -> f64 {
    if k >= 0 {
        (i * m) as f64 * 10f64.powi(k)
    } else {
        (i * m) as f64 / 10f64.powi(-k)
    }
}

/// Round ticks in `[lo, hi]`: multiples of a step of 1, 2 or 5 × 10^k,
/// the step whose number of ticks is nearest `target` (the larger step on
/// a tie) among those giving at least four ticks, else at least two.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return if lo.is_finite() { vec![lo] } else { Vec::new() };
    }
    let k0 = ((hi - lo) / target.max(1) as f64).log10().floor() as i32;
    // the best (miss, ticks) with at least four ticks, and with at least two
    let mut best: [Option<(usize, Vec<f64>)>; 2] = [None, None];
    for k in k0 - 1..=k0 + 1 {
        for m in [1, 2, 5] {
            let step = decimal(1, m, k);
            // a tick at a bound counts despite rounding of the quotient
            let (a, b) = (
                (lo / step - 1e-9).ceil() as i64,
                (hi / step + 1e-9).floor() as i64,
            );
            let n = b - a + 1;
            let miss = n.abs_diff(target as i64) as usize;
            for (slot, min) in best.iter_mut().zip([4, 2]) {
                // steps grow through the loop: `<=` keeps the larger on a tie
                if n >= min && slot.as_ref().is_none_or(|(m0, _)| miss <= *m0) {
                    *slot = Some((miss, (a..=b).map(|i| decimal(i, m, k)).collect()));
                }
            }
        }
    }
    let [four, two] = best;
    four.or(two).map(|b| b.1).unwrap_or_else(|| vec![lo, hi])
}

/// Ticks of a log axis over `[lo, hi]` (both > 0): the decades (at most
/// six of them when there are many); with fewer than three, also 2 and
/// 5 × 10^k, then every digit; on a range too short for those, round
/// linear ticks.
pub fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return Vec::new();
    }
    let (k_lo, k_hi) = (lo.log10().floor() as i32 - 1, hi.log10().ceil() as i32);
    let inside = |v: &f64| *v >= lo * (1.0 - 1e-12) && *v <= hi * (1.0 + 1e-12);
    let with = |ms: &[i64]| -> Vec<f64> {
        (k_lo..=k_hi)
            .flat_map(|k| ms.iter().map(move |&m| decimal(1, m, k)))
            .filter(inside)
            .collect()
    };
    let decades = with(&[1]);
    if decades.len() > 7 {
        let every = decades.len().div_ceil(6) as i32;
        return (k_lo..=k_hi)
            .filter(|k| k.rem_euclid(every) == 0)
            .map(|k| decimal(1, 1, k))
            .filter(inside)
            .collect();
    }
    for ticks in [
        decades,
        with(&[1, 2, 5]),
        with(&[1, 2, 3, 4, 5, 6, 7, 8, 9]),
    ] {
        if ticks.len() >= 3 {
            return ticks;
        }
    }
    nice_ticks(lo, hi, 4)
}

/// A tick value as short as it reads: `60`, `0.25`, `1e-4`, `2e5`.
fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() < 1e-3 || v.abs() >= 1e5 {
        format!("{v:e}")
    } else {
        format!("{v}")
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
    fn linear_ticks_are_round_numbers() {
        assert_eq!(nice_ticks(59.943, 132.14, 5), [60.0, 80.0, 100.0, 120.0]);
        assert_eq!(nice_ticks(-0.05, 1.05, 5), [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
        assert_eq!(nice_ticks(-0.52, 1.07, 5), [-0.5, 0.0, 0.5, 1.0]);
        assert_eq!(
            nice_ticks(0.0031, 0.0092, 5),
            [0.004, 0.005, 0.006, 0.007, 0.008, 0.009]
        );
        assert_eq!(nice_ticks(1.0e6, 4.5e6, 5), [1e6, 2e6, 3e6, 4e6]);
        // and they print as they read
        let shown: Vec<String> = nice_ticks(-0.05, 1.05, 5)
            .into_iter()
            .map(fmt_tick)
            .collect();
        assert_eq!(shown, ["0", "0.2", "0.4", "0.6", "0.8", "1"]);
        assert_eq!(fmt_tick(2e-5), "2e-5");
        assert_eq!(fmt_tick(-0.0), "0");
        // a degenerate range still gets a tick
        assert_eq!(nice_ticks(3.0, 3.0, 5), [3.0]);
    }

    #[test]
    fn log_ticks_are_decades_then_one_two_five() {
        // the Pareto plot's cost axis of today's report (59.9 s to 1416 s)
        assert_eq!(log_ticks(52.0, 1630.0), [100.0, 200.0, 500.0, 1000.0]);
        // and its error axis
        assert_eq!(log_ticks(0.0047, 0.022), [0.005, 0.01, 0.02]);
        assert_eq!(log_ticks(0.5, 2e3), [1.0, 10.0, 100.0, 1000.0]);
        // many decades: every third
        assert_eq!(log_ticks(1e-9, 1e3), [1e-9, 1e-6, 1e-3, 1.0, 1000.0]);
        // less than a factor of two: digits, then round linear values
        assert_eq!(log_ticks(0.0041, 0.0079), [0.005, 0.006, 0.007]);
        assert_eq!(log_ticks(0.0051, 0.0058), [0.0052, 0.0054, 0.0056, 0.0058]);
        let a = Axis::new([60.0, 1415.5].into_iter(), true);
        assert_eq!(a.ticks, [100.0, 200.0, 500.0, 1000.0]);
    }

    #[test]
    fn panels_follow_the_reynolds_number() {
        let items = vec![
            ("3200".to_string(), "re3200_n200"),
            ("100".to_string(), "re100_n50"),
            ("1000".to_string(), "re1000_n90"),
            ("100".to_string(), "re100_n100"),
            ("other".to_string(), "x"),
            ("400".to_string(), "re400"),
        ];
        let g = group_by_key(items);
        let keys: Vec<&str> = g.iter().map(|g| g.0.as_str()).collect();
        assert_eq!(keys, ["100", "400", "1000", "3200", "other"]);
        assert_eq!(g[0].1, ["re100_n50", "re100_n100"]);
        assert_eq!(g[2].1, ["re1000_n90"]);
    }

    /// Synthetic centreline profiles at three Reynolds numbers.
    fn example_profiles() -> Figure<'static> {
        let panels = [(100.0, 2), (1000.0, 3), (3200.0, 1)]
            .into_iter()
            .map(|(re, n)| {
                let shape =
                    |y: f64, a: f64| a * (y.powi(3) - 0.4 * (std::f64::consts::PI * y).sin());
                let reference: Vec<(f64, f64)> = (0..=16)
                    .map(|i| i as f64 / 16.0)
                    .map(|y| (y, shape(y, 1.0 + 0.1 * (re / 1000.0_f64).ln())))
                    .collect();
                let mut series = vec![Series::new("Ghia et al. 1982", reference, Style::Reference)];
                for k in 0..n {
                    let a = 1.0 + 0.1 * (re / 1000.0_f64).ln() - 0.04 * (n - k) as f64;
                    let pts = (0..=60)
                        .map(|i| i as f64 / 60.0)
                        .map(|y| (y, shape(y, a)))
                        .collect();
                    let label = format!("re{re}_n{}", 50 * (k + 1));
                    series.push(Series::new(&label, pts, Style::Line));
                }
                Panel {
                    title: format!("Re {re}"),
                    series,
                    labels: Vec::new(),
                }
            })
            .collect();
        Figure {
            title: "u on the vertical centreline x = 0.5",
            xlabel: "y",
            ylabel: "u",
            log: false,
            panels,
        }
    }

    #[test]
    fn a_figure_has_a_panel_per_group_and_black_reference_markers() {
        let svg = example_profiles().to_svg();
        // three panels side by side, each with its frame and title
        assert_eq!(svg.matches("<g transform=").count(), 3);
        for t in ["Re 100", "Re 1000", "Re 3200"] {
            assert!(svg.contains(&format!(">{t}</text>")), "{t}");
        }
        // 17 reference points per panel and one legend sample each, in black
        let rings = svg
            .matches("fill=\"none\" stroke=\"black\" stroke-width=\"1.3\"")
            .count();
        assert_eq!(rings, 3 * 18);
        // six run curves, coloured, with legend entries
        assert_eq!(svg.matches("<polyline").count(), 6);
        assert!(svg.contains(">re1000_n150</text>"));
        assert!(svg.contains("stroke=\"#1f77b4\""));
        // round ticks on the shared axes
        for t in [">0</text>", ">0.2</text>", ">1</text>", ">-0.2</text>"] {
            assert!(svg.contains(t), "{t}");
        }
        // the example, to look at (`rsvg-convert` or a browser)
        let dir = std::env::temp_dir();
        std::fs::write(dir.join("plot_example.svg"), &svg).unwrap();
        let pts: Vec<(String, f64, f64)> = [
            ("n40", 59.9, 0.0211),
            ("n60", 90.0, 0.012),
            ("n60_corr", 131.0, 0.0143),
            ("n90", 291.0, 0.0071),
            ("n90_ic0", 300.0, 0.0093),
            ("n130", 642.0, 0.0061),
            ("n200", 1415.0, 0.0050),
        ]
        .into_iter()
        .map(|(l, c, e)| (l.to_string(), c, e))
        .collect();
        let front = [true, true, false, true, false, true, true];
        let pareto = pareto_plot("Speed–accuracy trade", "profiles_rms", &pts, &front);
        assert!(pareto.contains(">100</text>") && pareto.contains(">0.01</text>"));
        assert!(pareto.contains("wall seconds (log)"));
        std::fs::write(dir.join("plot_example_pareto.svg"), pareto).unwrap();
    }
}
