//! Closed box (lid-driven cavity): centreline profiles and the primary
//! vortex from the stream function of the interpolated velocity.

use super::interpolate::interpolate;
use super::view::SimView;
use super::{Metrics, Table};
use glam::DVec2;

/// Points per centreline profile (Ghia et al.'s 129-point grid).
pub const CAVITY_PROFILE_POINTS: usize = 129;
/// Points per side of the stream-function grid (spacing L/256).
pub const CAVITY_PSI_POINTS: usize = 257;

/// Centreline profiles and primary vortex of a closed box.
pub(super) fn finish(sim: &SimView, metrics: &mut Metrics, tables: &mut Vec<Table>) {
    let (case, domain) = (sim.case(), sim.domain());
    let (lo, hi) = (domain.lo, domain.hi);
    let mid = 0.5 * (lo + hi);
    let u_ref = case.velocity;
    let n = CAVITY_PROFILE_POINTS;
    let along = |k: usize, a: f64, b: f64| a + (b - a) * k as f64 / (n - 1) as f64;
    let vert: Vec<DVec2> = (0..n)
        .map(|k| DVec2::new(mid.x, along(k, lo.y, hi.y)))
        .collect();
    let horz: Vec<DVec2> = (0..n)
        .map(|k| DVec2::new(along(k, lo.x, hi.x), mid.y))
        .collect();
    // stream function ψ(x, y) = ∫_lo^y u dy (ψ = 0 on the bottom wall) on a
    // fine grid of interpolated velocities, trapezoidal rule in y
    let g = CAVITY_PSI_POINTS;
    let grid: Vec<DVec2> = (0..g)
        .flat_map(|i| {
            (0..g).map(move |j| {
                DVec2::new(
                    lo.x + (hi.x - lo.x) * i as f64 / (g - 1) as f64,
                    lo.y + (hi.y - lo.y) * j as f64 / (g - 1) as f64,
                )
            })
        })
        .collect();
    // one interpolation (one image and neighbour build) for all points
    let mut points = Vec::with_capacity(2 * n + g * g);
    points.extend_from_slice(&vert);
    points.extend_from_slice(&horz);
    points.extend_from_slice(&grid);
    let Ok(u_all) = interpolate(sim, &points) else {
        return;
    };
    let (uv, rest) = u_all.split_at(n);
    let (uh, ug) = rest.split_at(n);
    tables.push(Table {
        file: "u_centreline.csv".into(),
        header: vec!["y".into(), "u".into()],
        rows: vert
            .iter()
            .zip(uv)
            .map(|(p, u)| vec![p.y, u.x / u_ref])
            .collect(),
    });
    tables.push(Table {
        file: "v_centreline.csv".into(),
        header: vec!["x".into(), "v".into()],
        rows: horz
            .iter()
            .zip(uh)
            .map(|(p, u)| vec![p.x, u.y / u_ref])
            .collect(),
    });
    let dy = (hi.y - lo.y) / (g - 1) as f64;
    let mut psi = vec![0.0; g * g];
    for i in 0..g {
        for j in 1..g {
            let k = i * g + j;
            psi[k] = psi[k - 1] + 0.5 * dy * (ug[k - 1].x + ug[k].x);
        }
    }
    let Some(c) = psi_minimum(&psi, g, lo, hi) else {
        return;
    };
    let scale = u_ref * case.length;
    metrics.insert("psi_min".into(), c.2 / scale);
    metrics.insert("vortex_x".into(), (c.0 - lo.x) / case.length);
    metrics.insert("vortex_y".into(), (c.1 - lo.y) / case.length);
    // ψ on the lid should return to 0: the closure error measures the
    // interpolated field's discrete mass balance
    let closure = (0..g).map(|i| psi[i * g + g - 1].abs()).fold(0.0, f64::max);
    metrics.insert("psi_lid_closure".into(), closure / scale);
}

/// Minimum of a grid function `f[i * g + j]` at `(x_i, y_j)`, refined by a
/// parabola through the neighbours along each axis: `(x, y, f_min)`.
pub fn psi_minimum(f: &[f64], g: usize, lo: DVec2, hi: DVec2) -> Option<(f64, f64, f64)> {
    let (k, &fmin) = f
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let (i, j) = (k / g, k % g);
    let h = DVec2::new(hi.x - lo.x, hi.y - lo.y) / (g - 1) as f64;
    // vertex of the parabola through (−1, a), (0, b), (1, c), clamped to ±½
    let vertex = |a: f64, b: f64, c: f64| {
        let d = a - 2.0 * b + c;
        if d > 0.0 {
            (0.5 * (a - c) / d).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let (mut sx, mut sy) = (0.0, 0.0);
    let mut value = fmin;
    if i > 0 && i + 1 < g {
        sx = vertex(f[k - g], fmin, f[k + g]);
        value +=
            0.5 * (f[k + g] - f[k - g]) * sx + 0.5 * (f[k - g] - 2.0 * fmin + f[k + g]) * sx * sx;
    }
    if j > 0 && j + 1 < g {
        sy = vertex(f[k - 1], fmin, f[k + 1]);
        value +=
            0.5 * (f[k + 1] - f[k - 1]) * sy + 0.5 * (f[k - 1] - 2.0 * fmin + f[k + 1]) * sy * sy;
    }
    Some((
        lo.x + (i as f64 + sx) * h.x,
        lo.y + (j as f64 + sy) * h.y,
        value,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn psi_minimum_finds_an_off_grid_paraboloid_vertex() {
        // f = (x − 0.61)² + 2 (y − 0.73)² − 0.1 on a 65² grid: the parabola
        // refinement is exact for a quadratic, so only rounding remains
        let g = 65;
        let (lo, hi) = (DVec2::ZERO, DVec2::ONE);
        let f: Vec<f64> = (0..g * g)
            .map(|k| {
                let (x, y) = ((k / g) as f64 / 64.0, (k % g) as f64 / 64.0);
                (x - 0.61).powi(2) + 2.0 * (y - 0.73).powi(2) - 0.1
            })
            .collect();
        let (x, y, v) = psi_minimum(&f, g, lo, hi).unwrap();
        assert!(
            (x - 0.61).abs() < 1e-12 && (y - 0.73).abs() < 1e-12,
            "{x} {y}"
        );
        assert!((v + 0.1).abs() < 1e-12, "{v}");
    }
}
