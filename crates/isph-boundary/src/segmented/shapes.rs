//! Outlines of the standard body shapes in the body frame, tessellated into
//! segments of about the particle spacing, and the validation of any outline
//! as a simple polygon.
//!
//! **Tessellation rule.** A curved outline of perimeter `P` becomes the
//! closed polygon of `n` vertices on the exact curve at equal arc length
//! `P/n`, with `n = ⌈P/Δx⌉` (at least 8) and, for the circle and the
//! ellipse, `n` rounded up to a multiple of 4, so that the four extreme
//! points (front, back, top, bottom) are vertices and the polygon keeps
//! both symmetries. The vertices lie on the curve (an inscribed polygon):
//! the polygon's area and perimeter fall short of the curve's by `O(ℓ²)`
//! in the segment length `ℓ = P/n` (tests). Arc length is measured on a
//! fine polyline of the parametrised curve (`64 n` chords, at least 4096;
//! relative perimeter error `O((64 n)⁻²)`) and inverted by linear
//! interpolation in the parameter.
//!
//! * [`circle`] `(r)`: centred on the body origin, first vertex at `(r, 0)`.
//! * [`ellipse`] `(a, b)`: semi-axes `a` along x and `b` along y, centred,
//!   first vertex at `(a, 0)`.
//! * [`naca4`] `("MPTT", c)`: the NACA four-digit aerofoil (maximum camber
//!   `M`% of the chord at `P`/10 of the chord, thickness `TT`% of the chord)
//!   with the closed-trailing-edge thickness coefficient `−0.1036`
//!   (`y_t = 5 t c [0.2969 √ξ − 0.1260 ξ − 0.3516 ξ² + 0.2843 ξ³ − 0.1036 ξ⁴]`,
//!   `ξ = x/c`, which is exactly zero at `ξ = 1`), thickness applied normal
//!   to the camber line. Chord along +x, leading edge at `(−c/4, 0)` and
//!   trailing edge at `(3c/4, 0)`: the body origin is the quarter-chord
//!   point, about which the body's `angle` rotates it (an angle of attack α
//!   for a stream along +x is `angle = −α`). The surface is parametrised by
//!   `ξ = cos²(πφ)`, `φ ∈ [0, 1)` (trailing edge, upper surface, leading
//!   edge at `φ = ½`, lower surface), smooth through the leading edge; the
//!   trailing edge (`φ = 0`) is a vertex, so the sharp edge is kept.
//! * [`rectangle`] `(w, h)`: four vertices, centred (straight faces need
//!   no tessellation: a zone is a whole face).
//!
//! Outlines are returned counter-clockwise in the body frame; the pose
//! places them in the world ([`super::Body`]), so a moving body keeps its
//! outline.

use glam::DVec2;
use std::f64::consts::PI;

/// Most segments one outline may have: zoning is `O(near × segments)` per
/// step (module docs, limitations), so a much finer outline would dominate
/// the step.
pub const MAX_SEGMENTS: usize = 20_000;

/// Fewest segments of a tessellated curve.
pub const MIN_SEGMENTS: usize = 8;

/// An outline that cannot be built or is not a simple polygon.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    /// A size is zero, negative or not finite.
    #[error("{what} = {value} must be positive and finite")]
    BadSize { what: &'static str, value: f64 },
    /// The tessellation spacing is zero, negative or not finite.
    #[error("tessellation spacing {0} must be positive and finite")]
    BadSpacing(f64),
    /// Not a NACA four-digit code that describes an aerofoil.
    #[error("NACA code `{code}`: {reason}")]
    BadNaca { code: String, reason: &'static str },
    /// The outline would have more than [`MAX_SEGMENTS`] segments.
    #[error("{n} segments at spacing {spacing} exceed the limit of {max} (a body far larger than the particle spacing)")]
    TooManySegments { n: usize, spacing: f64, max: usize },
    /// Not a simple polygon (fewer than 3 vertices, a non-finite vertex, a
    /// repeated vertex, crossing segments, zero area).
    #[error("{0}")]
    NotSimple(String),
}

/// Vertices on the closed curve `f(φ)`, `φ ∈ [0, 1)` (`f(1) = f(0)`), at
/// equal arc length, `n` of them (see the module docs), starting at `f(0)`.
fn equal_arc_length(f: impl Fn(f64) -> DVec2, n: usize) -> Vec<DVec2> {
    let m = (64 * n).max(4096);
    let pts: Vec<DVec2> = (0..=m).map(|j| f(j as f64 / m as f64)).collect();
    let mut cum = Vec::with_capacity(m + 1);
    cum.push(0.0);
    for j in 0..m {
        let s = cum[j] + (pts[j + 1] - pts[j]).length();
        cum.push(s);
    }
    let total = cum[m];
    (0..n)
        .map(|k| {
            let s = total * k as f64 / n as f64;
            // first chord whose end reaches s
            let j = cum.partition_point(|&c| c < s).clamp(1, m);
            let (s0, s1) = (cum[j - 1], cum[j]);
            let w = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
            f((j as f64 - 1.0 + w) / m as f64)
        })
        .collect()
}

/// Perimeter of the closed curve `f` on a polyline of `m` chords.
fn polyline_perimeter(f: impl Fn(f64) -> DVec2, m: usize) -> f64 {
    (0..m)
        .map(|j| (f((j + 1) as f64 / m as f64) - f(j as f64 / m as f64)).length())
        .sum()
}

fn positive(what: &'static str, value: f64) -> Result<(), ShapeError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ShapeError::BadSize { what, value })
    }
}

/// Number of segments for perimeter `p` at spacing `dx`: `⌈p/dx⌉`, at least
/// [`MIN_SEGMENTS`], rounded up to a multiple of `multiple`.
fn segment_count(p: f64, dx: f64, multiple: usize) -> Result<usize, ShapeError> {
    if !(dx.is_finite() && dx > 0.0) {
        return Err(ShapeError::BadSpacing(dx));
    }
    let raw = (p / dx).ceil();
    if raw.is_nan() || raw > MAX_SEGMENTS as f64 {
        return Err(ShapeError::TooManySegments {
            n: if raw.is_finite() {
                raw as usize
            } else {
                usize::MAX
            },
            spacing: dx,
            max: MAX_SEGMENTS,
        });
    }
    let n = (raw as usize).max(MIN_SEGMENTS);
    Ok(n.div_ceil(multiple) * multiple)
}

/// Circle of radius `r`, tessellated at spacing `dx` (module docs).
pub fn circle(r: f64, dx: f64) -> Result<Vec<DVec2>, ShapeError> {
    positive("radius", r)?;
    let n = segment_count(2.0 * PI * r, dx, 4)?;
    Ok((0..n)
        .map(|k| {
            let th = 2.0 * PI * k as f64 / n as f64;
            r * DVec2::new(th.cos(), th.sin())
        })
        .collect())
}

/// Ellipse of semi-axes `a` (x) and `b` (y), tessellated at equal arc
/// length at spacing `dx` (module docs).
pub fn ellipse(a: f64, b: f64, dx: f64) -> Result<Vec<DVec2>, ShapeError> {
    positive("semi-axis a", a)?;
    positive("semi-axis b", b)?;
    let f = |phi: f64| {
        let th = 2.0 * PI * phi;
        DVec2::new(a * th.cos(), b * th.sin())
    };
    // perimeter estimate for the count only (1e-6 relative is plenty)
    let p = polyline_perimeter(f, 4096);
    let n = segment_count(p, dx, 4)?;
    let mut v = equal_arc_length(f, n);
    // the quarter points are the extreme points by symmetry: snap them
    for (k, e) in [(0, DVec2::new(a, 0.0)), (n / 4, DVec2::new(0.0, b))]
        .into_iter()
        .chain([
            (n / 2, DVec2::new(-a, 0.0)),
            (3 * n / 4, DVec2::new(0.0, -b)),
        ])
    {
        v[k] = e;
    }
    Ok(v)
}

/// Parameters of a NACA four-digit code: `(m, p, t)` as fractions of the chord.
pub fn naca4_parameters(code: &str) -> Result<(f64, f64, f64), ShapeError> {
    let bad = |reason| ShapeError::BadNaca {
        code: code.to_string(),
        reason,
    };
    let d: Vec<u32> = code.chars().filter_map(|c| c.to_digit(10)).collect();
    if code.chars().count() != 4 || d.len() != 4 {
        return Err(bad("must be exactly four digits, e.g. \"0012\""));
    }
    let m = f64::from(d[0]) / 100.0;
    let p = f64::from(d[1]) / 10.0;
    let t = f64::from(d[2] * 10 + d[3]) / 100.0;
    if t == 0.0 {
        return Err(bad("zero thickness (the last two digits)"));
    }
    if m > 0.0 && p == 0.0 {
        return Err(bad(
            "a cambered aerofoil needs the position of maximum camber (second digit) in 1–9",
        ));
    }
    Ok((m, p, t))
}

/// Half thickness of the closed-trailing-edge NACA four-digit section at
/// `ξ = x/c ∈ [0, 1]`, in units of the chord.
pub fn naca4_half_thickness(t: f64, xi: f64) -> f64 {
    5.0 * t
        * (0.2969 * xi.sqrt() - 0.1260 * xi - 0.3516 * xi * xi + 0.2843 * xi.powi(3)
            - 0.1036 * xi.powi(4))
}

/// Camber line `y_c(ξ)` and its slope of a NACA four-digit section.
fn camber(m: f64, p: f64, xi: f64) -> (f64, f64) {
    if m == 0.0 {
        (0.0, 0.0)
    } else if xi < p {
        (
            m / (p * p) * (2.0 * p * xi - xi * xi),
            2.0 * m / (p * p) * (p - xi),
        )
    } else {
        let q = (1.0 - p) * (1.0 - p);
        (
            m / q * (1.0 - 2.0 * p + 2.0 * p * xi - xi * xi),
            2.0 * m / q * (p - xi),
        )
    }
}

/// NACA four-digit aerofoil `code` of chord `chord`, closed trailing edge,
/// tessellated at equal arc length at spacing `dx` (module docs).
pub fn naca4(code: &str, chord: f64, dx: f64) -> Result<Vec<DVec2>, ShapeError> {
    let (m, p, t) = naca4_parameters(code)?;
    positive("chord", chord)?;
    let f = move |phi: f64| {
        let xi = (PI * phi).cos().powi(2);
        let yt = naca4_half_thickness(t, xi);
        let (yc, slope) = camber(m, p, xi);
        let th = slope.atan();
        // upper surface for φ < ½ (trailing edge to leading edge), lower after
        let side = if phi < 0.5 { 1.0 } else { -1.0 };
        let x = xi - side * yt * th.sin();
        let y = yc + side * yt * th.cos();
        chord * DVec2::new(x - 0.25, y)
    };
    let perimeter = polyline_perimeter(f, 8192);
    let n = segment_count(perimeter, dx, 2)?;
    Ok(equal_arc_length(f, n))
}

/// Rectangle of width `w` (x) and height `h` (y), centred, four vertices.
pub fn rectangle(w: f64, h: f64) -> Result<Vec<DVec2>, ShapeError> {
    positive("width", w)?;
    positive("height", h)?;
    let (a, b) = (0.5 * w, 0.5 * h);
    Ok(vec![
        DVec2::new(-a, -b),
        DVec2::new(a, -b),
        DVec2::new(a, b),
        DVec2::new(-a, b),
    ])
}

/// Signed area of a closed polygon (positive counter-clockwise).
pub fn polygon_area(v: &[DVec2]) -> f64 {
    let n = v.len();
    (0..n).map(|i| v[i].perp_dot(v[(i + 1) % n])).sum::<f64>() * 0.5
}

/// Perimeter of a closed polygon.
pub fn polygon_perimeter(v: &[DVec2]) -> f64 {
    let n = v.len();
    (0..n).map(|i| (v[(i + 1) % n] - v[i]).length()).sum()
}

/// Whether closed segments `p0p1` and `q0q1` intersect (touching included).
pub(super) fn segments_intersect(p0: DVec2, p1: DVec2, q0: DVec2, q1: DVec2) -> bool {
    let o = |a: DVec2, b: DVec2, c: DVec2| (b - a).perp_dot(c - a);
    let on = |a: DVec2, b: DVec2, c: DVec2| {
        c.x >= a.x.min(b.x) && c.x <= a.x.max(b.x) && c.y >= a.y.min(b.y) && c.y <= a.y.max(b.y)
    };
    let (d1, d2) = (o(q0, q1, p0), o(q0, q1, p1));
    let (d3, d4) = (o(p0, p1, q0), o(p0, p1, q1));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    (d1 == 0.0 && on(q0, q1, p0))
        || (d2 == 0.0 && on(q0, q1, p1))
        || (d3 == 0.0 && on(p0, p1, q0))
        || (d4 == 0.0 && on(p0, p1, q1))
}

/// The first pair `(i, j)`, `i < j`, of non-adjacent segments of the closed
/// polygon `v` that intersect (lowest `i`, then lowest `j`). A sweep over
/// the segments' x-extents: `O(n log n + k)` for `k` pairs of overlapping
/// extents, which is `O(n)` for the convex-ish outlines of bodies.
fn first_crossing(v: &[DVec2]) -> Option<(usize, usize)> {
    let n = v.len();
    let seg = |i: usize| (v[i], v[(i + 1) % n]);
    let xlo = |i: usize| v[i].x.min(v[(i + 1) % n].x);
    let xhi = |i: usize| v[i].x.max(v[(i + 1) % n].x);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| xlo(a).total_cmp(&xlo(b)));
    let mut best: Option<(usize, usize)> = None;
    for (k, &a) in order.iter().enumerate() {
        let hi = xhi(a);
        for &b in &order[k + 1..] {
            if xlo(b) > hi {
                break;
            }
            let (i, j) = (a.min(b), a.max(b));
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            if adjacent {
                continue;
            }
            let ((p0, p1), (q0, q1)) = (seg(i), seg(j));
            if segments_intersect(p0, p1, q0, q1) && best.is_none_or(|bst| (i, j) < bst) {
                best = Some((i, j));
            }
        }
    }
    best
}

/// Validate `v` as a closed simple polygon (at least 3 finite vertices, no
/// repeated vertex, no crossing or touching of non-adjacent segments,
/// non-zero area) and return it counter-clockwise.
pub fn validate_outline(v: &[DVec2]) -> Result<Vec<DVec2>, ShapeError> {
    let bad = |reason: String| ShapeError::NotSimple(reason);
    if v.len() < 3 {
        return Err(bad(format!("{} vertices, need at least 3", v.len())));
    }
    if let Some(i) = v.iter().position(|p| !p.is_finite()) {
        return Err(bad(format!("vertex {i} is not finite")));
    }
    let n = v.len();
    let scale = v.iter().map(|p| (*p - v[0]).length()).fold(0.0, f64::max);
    for i in 0..n {
        if (v[(i + 1) % n] - v[i]).length() <= 1e-12 * scale {
            return Err(bad(format!(
                "segment {i} has zero length (repeated vertex; the polygon closes itself, do not repeat the first vertex)"
            )));
        }
    }
    if let Some((i, j)) = first_crossing(v) {
        return Err(bad(format!(
            "segments {i} and {j} intersect (not a simple polygon)"
        )));
    }
    let area = polygon_area(v);
    if area.abs() <= 1e-12 * scale * scale {
        return Err(bad("zero area".into()));
    }
    let mut out = v.to_vec();
    if area < 0.0 {
        out.reverse();
    }
    Ok(out)
}
