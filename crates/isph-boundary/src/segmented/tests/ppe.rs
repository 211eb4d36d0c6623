use super::*;
use std::collections::HashMap;

/// `(∇²f)_a = Σ_b 2 V_b (f_a − f_b) F_ab` over the visible sources (project PPE form).
fn laplacian(im: &SegmentedImages, pos: &[DVec2], f: &[f64], a: usize, dx: f64) -> f64 {
    let (k, h) = (KernelWendlandC2, 1.5 * dx);
    let n = pos.len();
    visible(im, pos, a, 2.0 * h)
        .iter()
        .map(|&(j, r)| {
            let fb = if j < n {
                f[j]
            } else {
                f[im.parent[j - n] as usize]
            };
            let d = r.length();
            2.0 * dx * dx * (f[a] - fb) * r.dot(k.grad(r, d, h)) / (d * d + 0.01 * h * h)
        })
        .sum()
}

/// Same operator on a plain point set (no body, no images).
fn laplacian_plain(pts: &[DVec2], f: &dyn Fn(DVec2) -> f64, x: DVec2, dx: f64) -> f64 {
    let (k, h) = (KernelWendlandC2, 1.5 * dx);
    pts.iter()
        .map(|&q| {
            let r = x - q;
            let d = r.length();
            if d >= 2.0 * h {
                return 0.0;
            }
            2.0 * dx * dx * (f(x) - f(q)) * r.dot(k.grad(r, d, h)) / (d * d + 0.01 * h * h)
        })
        .sum()
}

/// `cos 2πξ cos 2πη` in the body frame: zero normal gradient on every face
/// of the unit square, `∇²p = −8π² p`.
fn neumann_field(st: BodyState) -> impl Fn(DVec2) -> f64 {
    move |x: DVec2| {
        let d = x - st.centre;
        let (s, c) = st.angle.sin_cos();
        let xi = DVec2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
        (2.0 * std::f64::consts::PI * xi.x).cos() * (2.0 * std::f64::consts::PI * xi.y).cos()
    }
}

#[test]
fn laplacian_of_a_zero_normal_gradient_field() {
    let dx = 0.025;
    let pi2 = 8.0 * std::f64::consts::PI.powi(2);
    // aligned square: the images carry the field at their own positions and
    // sit on the lattice, so the operator equals the bulk operator on the
    // full lattice (body interior included) up to summation order
    let sq = square();
    let st = *sq.bodies()[0].state();
    let p = neumann_field(st);
    let pos = lattice(&sq, -1.0, 1.0, dx);
    let full: Vec<DVec2> = {
        let empty = SegmentedBoundary {
            bodies: vec![],
            first: vec![0],
            segs: vec![],
            concave: vec![],
            beta: BetaRule::default(),
        };
        lattice(&empty, -1.0, 1.0, dx)
    };
    let f: Vec<f64> = pos.iter().map(|&x| p(x)).collect();
    let im = sq
        .build(&pos, &vec![3.0 * dx; pos.len()], &open_domain(-2.0, 2.0))
        .unwrap();
    let (mut same, mut trunc_near) = (0.0f64, 0.0f64);
    for a in (0..pos.len()).filter(|&a| im.zone[a] != NO_SEGMENT) {
        let l = laplacian(&im, &pos, &f, a, dx);
        let lf = laplacian_plain(&full, &p, pos[a], dx);
        same = same.max((l - lf).abs());
        trunc_near = trunc_near.max((l + pi2 * f[a]).abs());
    }
    let trunc_bulk = pos
        .iter()
        .filter(|x| x.abs().max_element() > 0.6 && x.abs().max_element() < 0.8)
        .map(|&x| (laplacian_plain(&full, &p, x, dx) + pi2 * p(x)).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "aligned square: max |∇²p − ∇²p_bulk-operator| = {same:.3e}; truncation error / 8π²: near {:.3e}, bulk {:.3e}",
        trunc_near / pi2,
        trunc_bulk / pi2
    );
    // summation-order rounding on terms of size ~8π²: 1e-9 absolute
    assert!(same < 1e-9, "{same}");

    // rotated square: images off the lattice; error near the body relative to
    // the bulk truncation error of the same lattice
    let s = rect(DVec2::splat(-0.5), DVec2::splat(0.5));
    let st = BodyState {
        angle: 0.3,
        ..BodyState::at(DVec2::new(0.013, -0.007))
    };
    let sb = SegmentedBoundary::new(vec![(s, st)], BetaRule::default()).unwrap();
    let p = neumann_field(st);
    let pos = lattice(&sb, -1.0, 1.0, dx);
    let f: Vec<f64> = pos.iter().map(|&x| p(x)).collect();
    let im = sb
        .build(&pos, &vec![3.0 * dx; pos.len()], &open_domain(-2.0, 2.0))
        .unwrap();
    let (mut face, mut corner) = (0.0f64, 0.0f64);
    for a in (0..pos.len()).filter(|&a| im.zone[a] != NO_SEGMENT) {
        let e = (laplacian(&im, &pos, &f, a, dx) + pi2 * f[a]).abs() / pi2;
        let sg = &sb.segments()[im.zone[a] as usize];
        let tau = sg.param(pos[a]);
        if tau > 3.0 * dx && tau < sg.len - 3.0 * dx {
            face = face.max(e);
        } else {
            corner = corner.max(e);
        }
    }
    // reference: the same lattice against the infinite line of one face
    // (straight-wall images, crate::WallImage), targets along that face
    let n = DVec2::new(st.angle.cos(), st.angle.sin());
    let x0 = st.centre + 0.5 * n;
    let wall = crate::WallImage::new(
        vec![crate::WallStraight {
            point: x0,
            normal: n,
            velocity: DVec2::ZERO,
        }],
        BetaRule::default(),
    )
    .unwrap();
    let half: Vec<DVec2> = full
        .iter()
        .copied()
        .filter(|x| (*x - x0).dot(n) >= 0.0)
        .collect();
    let wim = wall.build(&half, &vec![3.0 * dx; half.len()], &open_domain(-2.0, 2.0));
    let mut src = half.clone();
    src.extend_from_slice(&wim.pos);
    let wall_err = half
        .iter()
        .filter(|x| (**x - x0).dot(n) < 3.0 * dx && (**x - x0).dot(n.perp()).abs() < 0.5 - 3.0 * dx)
        .map(|&x| (laplacian_plain(&src, &p, x, dx) + pi2 * p(x)).abs() / pi2)
        .fold(0.0, f64::max);
    eprintln!(
        "rotated square: |∇²p error| / 8π² near faces {face:.3e}, near corners {corner:.3e}; one face as a straight wall {wall_err:.3e}"
    );
    // a lattice cut at an angle puts particles up to ~0 from the face and
    // images off-lattice; the straight-wall image method has the same error.
    // Faces are straight-wall mirrors (10 % for the different stretches
    // sampled); corners must not be worse than twice the straight wall
    assert!(face <= 1.1 * wall_err, "faces {face} vs wall {wall_err}");
    assert!(
        corner <= 2.0 * wall_err,
        "corners {corner} vs wall {wall_err}"
    );
}

/// Merged PPE couplings `m_au ≥ 0` (row `a`, unknown `u`) over the visible sources.
fn ppe_couplings(im: &SegmentedImages, pos: &[DVec2], dx: f64) -> Vec<HashMap<u32, f64>> {
    let (k, h) = (KernelWendlandC2, 1.5 * dx);
    let n = pos.len();
    let all: Vec<DVec2> = pos.iter().chain(&im.pos).copied().collect();
    (0..n)
        .map(|a| {
            let mut row = HashMap::new();
            for (j, q) in all.iter().enumerate() {
                let r = pos[a] - *q;
                let d = r.length();
                if d >= 2.0 * h || d == 0.0 || !im.keep(a, j, r) {
                    continue;
                }
                let u = if j < n { j as u32 } else { im.parent[j - n] };
                if u as usize == a {
                    continue;
                }
                let c = -2.0 * dx * dx * r.dot(k.grad(r, d, h)) / (d * d + 0.01 * h * h);
                *row.entry(u).or_insert(0.0) += c;
            }
            row
        })
        .collect()
}

#[test]
fn ppe_asymmetry_near_corners() {
    let dx = 0.025;
    let reach = 3.0 * dx;
    let sq = square();
    let pos = lattice(&sq, -0.8, 0.8, dx);
    let im = sq
        .build(&pos, &vec![reach; pos.len()], &open_domain(-2.0, 2.0))
        .unwrap();
    let m = ppe_couplings(&im, &pos, dx);
    let get = |a: usize, b: u32| m[a].get(&b).copied().unwrap_or(0.0);
    let (mut max_c, mut max_d, mut fro_d, mut fro, mut n_asym, mut n_pairs) =
        (0.0f64, 0.0f64, 0.0, 0.0, 0, 0);
    let corners = sq.bodies()[0].vertices().to_vec();
    for a in 0..pos.len() {
        for (&b, &c) in &m[a] {
            let d = c - get(b as usize, a as u32);
            max_c = max_c.max(c);
            fro += c * c;
            fro_d += d * d;
            n_pairs += 1;
            if d.abs() > 1e-12 * c.max(1.0) {
                n_asym += 1;
                max_d = max_d.max(d.abs());
                let near_corner = corners.iter().any(|v| {
                    (pos[a] - *v).length() < 2.0 * reach
                        && (pos[b as usize] - *v).length() < 2.0 * reach
                });
                assert!(
                    near_corner,
                    "asymmetric pair ({a}, {b}) at {:?} / {:?} away from corners",
                    pos[a], pos[b as usize]
                );
            }
        }
    }
    eprintln!(
        "square PPE couplings: {n_asym} of {n_pairs} asymmetric (all within 2 reach of a corner); max |m_ab − m_ba| / max m = {:.3e}; ‖M − Mᵀ‖_F / ‖M‖_F = {:.3e}",
        max_d / max_c,
        (fro_d / fro).sqrt()
    );
    assert!(
        n_asym > 0,
        "the per-zone images do make some couplings asymmetric"
    );
    // effect of the pairwise average (isph_ppe::assemble) on the Laplacian of
    // the zero-normal-gradient field: the raw rows are the bulk operator here
    let st = *sq.bodies()[0].state();
    let p = neumann_field(st);
    let f: Vec<f64> = pos.iter().map(|&x| p(x)).collect();
    let pi2 = 8.0 * std::f64::consts::PI.powi(2);
    let (mut raw_err, mut sym_err, mut trunc) = (0.0f64, 0.0f64, 0.0f64);
    for a in (0..pos.len()).filter(|&a| im.zone[a] != NO_SEGMENT) {
        let raw: f64 = m[a]
            .iter()
            .map(|(&b, &c)| -c * (f[a] - f[b as usize]))
            .sum();
        let sym: f64 = m[a]
            .iter()
            .map(|(&b, &c)| -0.5 * (c + get(b as usize, a as u32)) * (f[a] - f[b as usize]))
            .sum::<f64>()
            + m.iter()
                .enumerate()
                .filter(|(b, row)| {
                    row.contains_key(&(a as u32)) && !m[a].contains_key(&(*b as u32))
                })
                .map(|(b, row)| -0.5 * row[&(a as u32)] * (f[a] - f[b]))
                .sum::<f64>();
        let bulk = laplacian(&im, &pos, &f, a, dx);
        raw_err = raw_err.max((raw - bulk).abs());
        sym_err = sym_err.max((sym - bulk).abs());
        trunc = trunc.max((bulk + pi2 * f[a]).abs());
    }
    eprintln!(
        "symmetrisation: max |L_sym − L_raw| / 8π² = {:.3e} (truncation error near the body {:.3e})",
        sym_err / pi2,
        trunc / pi2
    );
    // raw rows are the operator itself (rounding only)
    assert!(raw_err < 1e-9, "{raw_err}");
    // measured 0.4× the truncation error: the average perturbs corner rows
    // by less than the discretisation error itself
    assert!(sym_err < trunc, "{sym_err} vs {trunc}");
}
