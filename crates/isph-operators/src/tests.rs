//! Operator tests against analytic fields on periodic lattices.
use super::*;
use glam::DVec2;
use isph_core::Domain;
use isph_kernels::{Kernel, KernelChoice};
use isph_neighbours::{build, Cutoff, NeighbourList};
use rand::{rngs::SmallRng, Rng, SeedableRng};
use std::f64::consts::PI;

const TAU: f64 = 2.0 * PI;

pub(crate) struct Lattice {
    pub pos: Vec<DVec2>,
    pub h: Vec<f64>,
    pub m: Vec<f64>,
    pub rho: Vec<f64>,
    pub nl: NeighbourList,
}

/// n×n lattice in the periodic unit box, optional uniform random jitter of ±jitter·dx.
pub(crate) fn lattice(n: usize, hdx: f64, jitter: f64, kernel: KernelChoice, seed: u64) -> Lattice {
    let dx = 1.0 / n as f64;
    let d = Domain::new(DVec2::ZERO, DVec2::ONE, [true, true]).unwrap();
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut pos = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let mut p = DVec2::new((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx);
            if jitter > 0.0 {
                p += DVec2::new(
                    rng.gen_range(-jitter..jitter),
                    rng.gen_range(-jitter..jitter),
                ) * dx;
            }
            pos.push(d.wrap(p));
        }
    }
    let h = vec![hdx * dx; pos.len()];
    let nl = build(
        &pos,
        &pos,
        &d,
        Cutoff::Uniform(kernel.support(hdx * dx)),
        true,
    )
    .unwrap();
    Lattice {
        m: vec![dx * dx; pos.len()],
        rho: vec![1.0; pos.len()],
        pos,
        h,
        nl,
    }
}

fn ctx(l: &Lattice, kernel: KernelChoice) -> SphContext<'_, KernelChoice> {
    SphContext {
        kernel,
        nl: &l.nl,
        h_t: &l.h,
        rho_t: &l.rho,
        h_s: &l.h,
        m_s: &l.m,
        rho_s: &l.rho,
        eta2: ETA2_DEFAULT,
        pairs: None,
    }
}

fn rel_l2(num: impl Iterator<Item = (f64, f64)>) -> f64 {
    let (mut e, mut r) = (0.0, 0.0);
    for (a, b) in num {
        e += (a - b) * (a - b);
        r += b * b;
    }
    (e / r).sqrt()
}

fn f(p: DVec2) -> f64 {
    (TAU * p.x).sin() * (TAU * p.y).cos()
}
fn grad_f(p: DVec2) -> DVec2 {
    TAU * DVec2::new(
        (TAU * p.x).cos() * (TAU * p.y).cos(),
        -(TAU * p.x).sin() * (TAU * p.y).sin(),
    )
}

/// (gradient error, divergence error, Laplacian error) on an n² lattice.
fn errors(n: usize, hdx: f64, jitter: f64, k: KernelChoice) -> [f64; 3] {
    let l = lattice(n, hdx, jitter, k, 42);
    let c = ctx(&l, k);
    let fv: Vec<f64> = l.pos.iter().map(|&p| f(p)).collect();
    let g = gradient(&c, &fv, &fv);
    let eg = rel_l2(
        g.iter()
            .zip(&l.pos)
            .flat_map(|(g, &p)| [(g.x, grad_f(p).x), (g.y, grad_f(p).y)]),
    );
    let u: Vec<DVec2> = fv.iter().map(|&v| DVec2::new(v, 0.0)).collect();
    let dv = divergence(&c, &u, &u);
    let ed = rel_l2(dv.iter().zip(&l.pos).map(|(d, &p)| (*d, grad_f(p).x)));
    let nu = vec![1.0; l.pos.len()];
    let lap = viscous_laplacian(&c, &nu, &nu, &u, &u);
    let el = rel_l2(
        lap.iter()
            .zip(&fv)
            .map(|(v, &fv)| (v.x, -2.0 * TAU * TAU * fv)),
    );
    [eg, ed, el]
}

fn order(e0: f64, e1: f64) -> f64 {
    (e0 / e1).log2()
}

#[test]
fn convergence_on_regular_lattice() {
    // A regular lattice isolates the smoothing error O(h²) from particle disorder.
    // h/dx = 2 keeps the lattice-sum (moment) error at 0.1 % so the h² term dominates
    // over the resolutions tested.
    for k in [KernelChoice::WendlandC2, KernelChoice::QuinticSpline] {
        let hdx = if k == KernelChoice::QuinticSpline {
            1.3
        } else {
            2.0
        };
        let res = [16usize, 32, 64];
        let e: Vec<[f64; 3]> = res.iter().map(|&n| errors(n, hdx, 0.0, k)).collect();
        println!("{k:?} h/dx={hdx} regular lattice: n, grad, div, lap, orders");
        for i in 0..res.len() {
            let o = if i > 0 {
                format!(
                    "{:.2} {:.2} {:.2}",
                    order(e[i - 1][0], e[i][0]),
                    order(e[i - 1][1], e[i][1]),
                    order(e[i - 1][2], e[i][2])
                )
            } else {
                String::new()
            };
            println!(
                "  {:4} {:.3e} {:.3e} {:.3e}  {o}",
                res[i], e[i][0], e[i][1], e[i][2]
            );
        }
        for (op, (a, b)) in e[0].iter().zip(&e[1]).enumerate() {
            let o = order(*a, *b);
            // smoothing error is O(h²); 1.7 leaves room for the lattice-sum floor
            assert!(o > 1.7, "{k:?} operator {op}: observed order {o:.2} < 1.7");
        }
    }
}

#[test]
fn disordered_lattice_errors() {
    // Uncorrected SPH operators are not consistent on disordered particles. Gradient and
    // divergence approach a floor set by the disorder; the Morris Laplacian's disorder error is
    // the uncancelled first-order term ∇f·Σ F_ab r_ab ~ |∇f| (δ/dx)/dx, i.e. it grows with n at
    // fixed relative jitter δ/dx and falls linearly with it. This is why shifting is not optional.
    let k = KernelChoice::WendlandC2;
    for hdx in [1.3, 1.5, 2.0] {
        println!("WendlandC2 h/dx={hdx}: n, jitter, grad, div, lap");
        for n in [16usize, 32, 64] {
            for jit in [0.1, 0.02] {
                let e = errors(n, hdx, jit, k);
                println!(
                    "  {:4} {:.2} {:.3e} {:.3e} {:.3e}",
                    n, jit, e[0], e[1], e[2]
                );
            }
        }
        let e10 = errors(64, hdx, 0.1, k);
        let e02 = errors(64, hdx, 0.02, k);
        // measured floor ≈ 5 % at 10 % jitter, h/dx = 1.3; a wrong sign or normalisation is O(1)
        assert!(e10[0] < 0.06 && e10[1] < 0.06, "h/dx={hdx}: {e10:?}");
        // linear dependence on jitter: 5× less jitter → ≥ 3× less Laplacian error (5× ideal,
        // less where the lattice floor contributes)
        assert!(
            e10[2] > 3.0 * e02[2],
            "h/dx={hdx}: lap {:.3e} vs {:.3e}",
            e10[2],
            e02[2]
        );
    }
}

#[test]
fn taylor_green_viscous_eigenvalue() {
    // ν∇² applied to the Taylor–Green mode returns −8π²ν/L² times the mode (here ν = 1,
    // L = 1); the relative error of the measured eigenvalue (Rayleigh quotient) is the
    // viscous decay-rate error of the TG case.
    println!("TG-mode Laplacian eigenvalue error, n = 50 and 100");
    // (kernel, h/dx, tolerance on |relative error| at n = 50 and at n = 100)
    let rows = [
        // the default kernel: the TG decay-rate targets, 1 % at 50² and 0.5 % at 100²;
        // measured −0.77 / −0.40 %, and η² = 0.01 h² (the DESIGN baseline) fails it (−1.64 % at 100²)
        (KernelChoice::WendlandC2, 1.5, [0.01, 0.005]),
        // its lattice-moment floor is −2.7 % at h/dx = 1.3 (measured −2.98 / −2.71 %, docs/numerics.md)
        (KernelChoice::WendlandC2, 1.3, [0.035, 0.035]),
        // the other kernels are within 1 % (measured ≤ 0.97 %, docs/numerics.md): a wrong
        // weight, normalisation or η would leave this band
        (KernelChoice::WendlandC2, 2.0, [0.015, 0.015]),
        (KernelChoice::CubicSpline, 1.3, [0.015, 0.015]),
        (KernelChoice::QuinticSpline, 1.0, [0.015, 0.015]),
        (KernelChoice::QuinticSpline, 1.3, [0.015, 0.015]),
    ];
    let exact = -2.0 * TAU * TAU;
    let mut failures = vec![];
    for (k, hdx, tol) in rows {
        let mut line = format!("  {k:?} h/dx={hdx}:");
        for (n, tol) in [50usize, 100].into_iter().zip(tol) {
            let l = lattice(n, hdx, 0.0, k, 1);
            let c = ctx(&l, k);
            let u: Vec<DVec2> = l
                .pos
                .iter()
                .map(|p| {
                    DVec2::new(
                        -(TAU * p.x).cos() * (TAU * p.y).sin(),
                        (TAU * p.x).sin() * (TAU * p.y).cos(),
                    )
                })
                .collect();
            let nu = vec![1.0; u.len()];
            let lap = viscous_laplacian(&c, &nu, &nu, &u, &u);
            let num: f64 = lap.iter().zip(&u).map(|(l, u)| l.dot(*u)).sum();
            let den: f64 = u.iter().map(|u| u.dot(*u)).sum();
            let lam = num / den;
            let err = (lam - exact) / exact;
            line += &format!(" {:+.3}%", 100.0 * err);
            if err.abs() >= tol {
                failures.push(format!(
                    "{k:?} h/dx={hdx} n={n}: eigenvalue {lam:.6} vs {exact:.6}, error {:+.3}% (tolerance {:.1}%)",
                    100.0 * err,
                    100.0 * tol
                ));
            }
        }
        println!("{line}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn shifting_vanishes_on_lattice_and_restores_order() {
    let k = KernelChoice::WendlandC2;
    let l = lattice(32, 1.5, 0.0, k, 0);
    let c = ctx(&l, k);
    let u = vec![DVec2::new(1.0, 0.0); l.pos.len()];
    let s = shifting(&c, &u, &u, 1.0, 1e-3, ShiftingParams::default());
    // perfect periodic lattice: R_a cancels to round-off
    assert!(
        s.iter().all(|d| d.length() < 1e-15),
        "{:?}",
        s.iter().map(|d| d.length()).fold(0.0, f64::max)
    );
    // a displaced particle is pushed back towards its lattice site
    let mut l2 = lattice(32, 1.5, 0.0, k, 0);
    let i = 16 * 32 + 16;
    let site = l2.pos[i];
    l2.pos[i].x += 0.2 / 32.0;
    let d = Domain::new(DVec2::ZERO, DVec2::ONE, [true, true]).unwrap();
    l2.nl = build(
        &l2.pos,
        &l2.pos,
        &d,
        Cutoff::Uniform(k.support(1.5 / 32.0)),
        true,
    )
    .unwrap();
    let c2 = ctx(&l2, k);
    let s2 = shifting(&c2, &u, &u, 1.0, 1e-3, ShiftingParams::default());
    assert!(
        s2[i].dot(site - l2.pos[i]) > 0.0,
        "shift {:?} must point back to the site",
        s2[i]
    );
    // a particle at rest is shifted by its neighbours' speed (local maximum),
    // not by its own: same shift as when everything moves at that speed
    let mut u_rest = u.clone();
    u_rest[i] = DVec2::ZERO;
    let nmax = ShiftingParams {
        local_speed: LocalSpeed::NeighbourMax,
        ..Default::default()
    };
    let s3 = shifting(&c2, &u_rest, &u_rest, 1.0, 1e-3, nmax);
    assert_eq!(s3[i], s2[i]);
    // with its own speed (zero) it falls to the C_FVPM floor
    let s3own = shifting(&c2, &u_rest, &u_rest, 1.0, 1e-3, ShiftingParams::default());
    assert!(s3own[i].length() < 0.5 * s2[i].length());
    // all at rest: only the C_FVPM floor d = r̄ C_FVPM remains (b = 0)
    let zero = vec![DVec2::ZERO; u.len()];
    let s4 = shifting(&c2, &zero, &zero, 1.0, 1e-3, ShiftingParams::default());
    // C′ = r̄·1e-4 < u_max Δt C = 4e-5 needs r̄ < 0.4: the ratio is C′/C′ of s2
    assert!(
        s4[i].length() < s2[i].length(),
        "{:?} vs {:?}",
        s4[i],
        s2[i]
    );
}

#[test]
fn ppe_couplings_are_positive_and_symmetric_on_uniform_mass() {
    let k = KernelChoice::WendlandC2;
    let l = lattice(20, 1.3, 0.2, k, 3);
    let c = ctx(&l, k);
    let unknown: Vec<u32> = (0..l.pos.len() as u32).collect();
    let cp = ppe_couplings(&c, &unknown);
    assert!(cp.coeffs.iter().all(|&v| v >= 0.0));
    let mut map = std::collections::HashMap::new();
    for a in 0..l.pos.len() {
        for k in cp.offsets[a]..cp.offsets[a + 1] {
            map.insert((a as u32, cp.cols[k]), cp.coeffs[k]);
        }
    }
    for ((a, b), v) in &map {
        let w = map[&(*b, *a)];
        // same pair geometry evaluated from both ends: equal up to the rounding of r_ab
        assert!((v - w).abs() <= 1e-12 * v.abs(), "c_ab {v} != c_ba {w}");
    }
}

#[test]
fn shepard_reproduces_constants_and_is_accurate() {
    let k = KernelChoice::WendlandC2;
    let l = lattice(40, 1.5, 0.1, k, 5);
    let d = Domain::new(DVec2::ZERO, DVec2::ONE, [true, true]).unwrap();
    let probes: Vec<DVec2> = (0..50)
        .map(|i| DVec2::new(0.013 + i as f64 / 50.0, 0.37))
        .collect();
    let nl = build(
        &probes,
        &l.pos,
        &d,
        Cutoff::Uniform(k.support(1.5 / 40.0)),
        false,
    )
    .unwrap();
    let hp = vec![1.5 / 40.0; probes.len()];
    let rp = vec![1.0; probes.len()];
    let c = SphContext {
        kernel: k,
        nl: &nl,
        h_t: &hp,
        rho_t: &rp,
        h_s: &l.h,
        m_s: &l.m,
        rho_s: &l.rho,
        eta2: ETA2_DEFAULT,
        pairs: None,
    };
    let ones = vec![3.5; l.pos.len()];
    assert!(shepard(&c, &ones).iter().all(|v| (v - 3.5).abs() < 1e-13));
    let fv: Vec<f64> = l.pos.iter().map(|&p| f(p)).collect();
    let s = shepard(&c, &fv);
    let e = rel_l2(s.iter().zip(&probes).map(|(s, &p)| (*s, f(p))));
    // smoothing error ~ (2π h)²/something: 2 % at h = 0.0375
    assert!(e < 0.03, "Shepard interpolation error {e}");
}

/// Solve L p = −∇²p_exact for p_exact = sin(2πx) sin(2πy) (periodic, mean zero) with the
/// SPH PPE operator; returns (relative L2 error of Cholesky, max |p_chol − p_cg|, cg iterations).
fn ppe_manufactured(n: usize, hdx: f64, jitter: f64) -> (f64, f64, usize) {
    use isph_ppe::{
        assemble, Couplings, NullSpace, PpeSolver, Preconditioner, SolveParams, SolverKind,
    };
    let k = KernelChoice::WendlandC2;
    let l = lattice(n, hdx, jitter, k, 17);
    let c = ctx(&l, k);
    let unknown: Vec<u32> = (0..l.pos.len() as u32).collect();
    let cp = ppe_couplings(&c, &unknown);
    let a = assemble(&Couplings {
        n: l.pos.len(),
        offsets: &cp.offsets,
        cols: &cp.cols,
        coeffs: &cp.coeffs,
        dirichlet_diag: None,
    })
    .unwrap();
    let exact: Vec<f64> = l
        .pos
        .iter()
        .map(|p| (TAU * p.x).sin() * (TAU * p.y).sin())
        .collect();
    // L = −∇² (ρ = 1): rhs = 8π² p_exact
    let rhs: Vec<f64> = exact.iter().map(|p| 2.0 * TAU * TAU * p).collect();
    let solve = |solver| {
        let mut x = vec![0.0; rhs.len()];
        let params = SolveParams {
            solver,
            rtol: 1e-10,
            atol: 0.0,
            max_iter: 2000,
            null_space: NullSpace::MeanZero,
            reuse_preconditioner: 1,
            reused_fine_level: Default::default(),
        };
        let info = PpeSolver::new().solve(&a, &rhs, &mut x, &params).unwrap();
        (x, info.iterations)
    };
    let (pc, _) = solve(SolverKind::Cholesky);
    let (pg, it) = solve(SolverKind::Pcg {
        preconditioner: Preconditioner::Amg,
    });
    let mean = exact.iter().sum::<f64>() / exact.len() as f64;
    let err = rel_l2(pc.iter().zip(&exact).map(|(p, e)| (*p, e - mean)));
    let diff = pc
        .iter()
        .zip(&pg)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    (err, diff, it)
}

#[test]
fn ppe_manufactured_solution_converges() {
    println!("PPE manufactured solution p = sin(2πx)sin(2πy), Wendland C2: n, jitter, L2 error, order, |chol−cg|, cg its");
    for (hdx, jitter) in [(1.5, 0.0), (1.5, 0.05), (2.0, 0.05)] {
        let mut prev: Option<f64> = None;
        let mut orders = vec![];
        for n in [16usize, 32, 64] {
            let (e, d, it) = ppe_manufactured(n, hdx, jitter);
            let o = prev.map(|p| order(p, e));
            println!(
                "  h/dx={hdx} {n:4} {jitter:.2} {e:.3e} {} {d:.1e} {it}",
                o.map(|o| format!("{o:.2}")).unwrap_or_else(|| "–".into())
            );
            // CG to rtol 1e-10 and the direct solve agree far below the discretisation error
            assert!(d < 1e-7, "Cholesky and CG differ by {d}");
            if let Some(o) = o {
                orders.push(o);
            }
            prev = Some(e);
        }
        if jitter == 0.0 {
            // smoothing error O(h²) on the regular lattice
            assert!(orders[0] > 1.7, "observed order {orders:?}");
        } else {
            // disorder adds an error that does not vanish at fixed relative jitter: the solution
            // error must still fall from 16² to 32² and stay below 5 %
            assert!(orders[0] > 0.5, "observed order {orders:?}");
            assert!(prev.is_some_and(|e| e < 0.05), "error {prev:?}");
        }
    }
}

#[test]
fn corrected_gradient_is_exact_for_linear_fields_on_disorder() {
    let k = KernelChoice::WendlandC2;
    let l = lattice(32, 1.3, 0.2, k, 23);
    let c = ctx(&l, k);
    let corr = gradient_correction(&c);
    let grad_true = DVec2::new(0.7, -1.9);
    // linear field, unwrapped: periodic seam pairs see the minimum-image offset, so evaluate
    // f through r_ab: f_b − f_a = −grad·r_ab exactly
    let mut g: Vec<DVec2> = (0..l.pos.len())
        .map(|a| {
            let mut acc = DVec2::ZERO;
            for kk in l.nl.range(a) {
                let b = l.nl.index[kk] as usize;
                let gw = k.grad(l.nl.r_ab[kk], l.nl.dist[kk], l.h[a]);
                acc += l.m[b] / l.rho[b] * (-grad_true.dot(l.nl.r_ab[kk])) * gw;
            }
            acc
        })
        .collect();
    let raw_err = g
        .iter()
        .map(|v| (*v - grad_true).length())
        .fold(0.0, f64::max);
    apply_correction(&corr, &mut g);
    let err = g
        .iter()
        .map(|v| (*v - grad_true).length())
        .fold(0.0, f64::max);
    // exact up to round-off (~1e-15 relative per pair, 30 pairs); uncorrected is O(10 %)
    assert!(err < 1e-12, "corrected error {err}");
    assert!(
        raw_err > 1e-2,
        "uncorrected error {raw_err} should be visibly wrong at 20 % jitter"
    );
}

/// The precomputed pair terms give bit-identical results to the direct
/// evaluation in every operator (variable h on a jittered lattice, every kernel).
#[test]
fn pair_terms_path_equals_direct_path() {
    for k in [
        KernelChoice::WendlandC2,
        KernelChoice::CubicSpline,
        KernelChoice::QuinticSpline,
    ] {
        let mut l = lattice(24, 1.5, 0.2, k, 3);
        let mut rng = SmallRng::seed_from_u64(9);
        let h0 = l.h[0];
        l.h.iter_mut()
            .for_each(|h| *h = h0 * rng.gen_range(0.8..1.0));
        let direct = ctx(&l, k);
        let terms = PairTerms::compute(&direct);
        assert_eq!(terms.len(), l.nl.n_pairs());
        let cached = SphContext {
            pairs: Some(&terms),
            ..direct
        };
        let n = l.pos.len();
        let fv: Vec<f64> = l.pos.iter().map(|&p| f(p)).collect();
        let u: Vec<DVec2> = l
            .pos
            .iter()
            .map(|&p| DVec2::new(f(p), grad_f(p).y))
            .collect();
        let nu: Vec<f64> = (0..n).map(|i| 1.0 + 0.01 * i as f64).collect();
        assert_eq!(
            viscous_laplacian(&direct, &nu, &nu, &u, &u),
            viscous_laplacian(&cached, &nu, &nu, &u, &u)
        );
        assert_eq!(divergence(&direct, &u, &u), divergence(&cached, &u, &u));
        assert_eq!(gradient(&direct, &fv, &fv), gradient(&cached, &fv, &fv));
        assert_eq!(
            velocity_gradient(&direct, &u, &u),
            velocity_gradient(&cached, &u, &u)
        );
        assert_eq!(gradient_correction(&direct), gradient_correction(&cached));
        assert_eq!(ppe_known_terms(&direct, &fv), ppe_known_terms(&cached, &fv));
        let unknown: Vec<u32> = (0..n as u32).collect();
        let (a, b) = (
            ppe_couplings(&direct, &unknown),
            ppe_couplings(&cached, &unknown),
        );
        assert_eq!(
            (&a.offsets, &a.cols, &a.coeffs),
            (&b.offsets, &b.cols, &b.coeffs)
        );
        // the general (Dirichlet-source) path of the couplings as well
        let mut unknown_d = unknown.clone();
        unknown_d[5] = u32::MAX;
        let (a, b) = (
            ppe_couplings(&direct, &unknown_d),
            ppe_couplings(&cached, &unknown_d),
        );
        assert_eq!(
            (&a.offsets, &a.cols, &a.coeffs),
            (&b.offsets, &b.cols, &b.coeffs)
        );
        // reuse of the buffers gives the same result
        let mut t2 = PairTerms::compute(&direct);
        t2.update(&direct);
        assert_eq!(t2, terms);
    }
}

/// The fused shifting pass equals the three separate operators bit for bit.
#[test]
fn fused_shifting_equals_separate_operators() {
    let k = KernelChoice::WendlandC2;
    let l = lattice(24, 1.5, 0.2, k, 5);
    let direct = ctx(&l, k);
    let terms = PairTerms::compute(&direct);
    let cached = SphContext {
        pairs: Some(&terms),
        ..direct
    };
    let fv: Vec<f64> = l.pos.iter().map(|&p| f(p)).collect();
    let u: Vec<DVec2> = l
        .pos
        .iter()
        .map(|&p| DVec2::new(f(p), grad_f(p).y))
        .collect();
    let sp = ShiftingParams::default();
    let (umax, dt) = (1.3, 1e-3);
    let fields = ShiftFields {
        u_t: &u,
        u_s: &u,
        p_t: &fv,
        p_s: &fv,
    };
    let nmax = ShiftingParams {
        local_speed: LocalSpeed::NeighbourMax,
        ..sp
    };
    for (c, sp) in [
        (&direct, sp),
        (&cached, sp),
        (&direct, nmax),
        (&cached, nmax),
    ] {
        for correct in [false, true] {
            let fused = shifting_with_gradients(c, fields, umax, dt, sp, correct);
            let dr = shifting(&direct, &u, &u, umax, dt, sp);
            let mut gu = velocity_gradient(&direct, &u, &u);
            let mut gp = gradient(&direct, &fv, &fv);
            if correct {
                let m = gradient_correction(&direct);
                apply_correction(&m, &mut gp);
                gu.iter_mut()
                    .zip(&m)
                    .for_each(|(g, m)| *g = [*m * g[0], *m * g[1]]);
            }
            for (a, s) in fused.iter().enumerate() {
                assert_eq!(s.dr, dr[a]);
                assert_eq!(s.grad_u, gu[a]);
                assert_eq!(s.grad_p, gp[a]);
            }
        }
    }
}

#[test]
fn kernel_sum_is_uniform_on_a_lattice_and_sees_a_void() {
    let k = KernelChoice::WendlandC2;
    let l = lattice(32, 1.5, 0.0, k, 1);
    let c = ctx(&l, k);
    let vol: Vec<f64> = l.m.iter().zip(&l.rho).map(|(m, r)| m / r).collect();
    let s = kernel_sum(&c, &vol);
    let (lo, hi) = s
        .iter()
        .fold((f64::INFINITY, 0.0f64), |a, &v| (a.0.min(v), a.1.max(v)));
    // periodic lattice: every particle sees the same neighbourhood (rounding only)
    assert!(hi - lo < 1e-12, "spread {}", hi - lo);
    // the lattice moment of Wendland C2 at h/Δx = 1.5 (helper-measured bias 5.1e-3)
    assert!((s[0] - 1.0).abs() < 0.01, "kernel sum {}", s[0]);
    // remove the particles of a 4×4 block: its neighbours' sums drop
    let hole: Vec<usize> = (0..l.pos.len())
        .filter(|&i| (l.pos[i] - DVec2::splat(0.5)).abs().max_element() < 0.05)
        .collect();
    assert_eq!(hole.len(), 16);
    let mut m = l.m.clone();
    for &i in &hole {
        m[i] = 0.0;
    }
    let c2 = SphContext {
        m_s: &m,
        ..ctx(&l, k)
    };
    let s2 = kernel_sum(&c2, &vol);
    let near = (0..l.pos.len())
        .filter(|i| !hole.contains(i))
        .map(|i| s2[i])
        .fold(f64::INFINITY, f64::min);
    // a particle next to a 4Δx hole misses a sizeable part of its support
    assert!(near < 0.9 * s[0], "min kernel sum next to the hole {near}");
}

#[test]
fn shifting_is_capped_next_to_a_near_coincident_neighbour() {
    // a particle 10⁻³ Δx from its lattice neighbour: the 1/r² weight alone
    // would shift it by ~10⁴ Δx; the cap holds |δr| at max_shift·r̄, pointing
    // away from the neighbour
    let k = KernelChoice::WendlandC2;
    let n = 32;
    let dx = 1.0 / n as f64;
    let mut l = lattice(n, 1.5, 0.0, k, 0);
    let i = 16 * n + 16;
    l.pos[i] = l.pos[i + 1] - DVec2::new(1e-3 * dx, 0.0);
    let d = Domain::new(DVec2::ZERO, DVec2::ONE, [true, true]).unwrap();
    l.nl = build(
        &l.pos,
        &l.pos,
        &d,
        Cutoff::Uniform(k.support(1.5 * dx)),
        true,
    )
    .unwrap();
    let c = ctx(&l, k);
    let u = vec![DVec2::new(1.0, 0.0); l.pos.len()];
    let p = ShiftingParams::default();
    let s = shifting(&c, &u, &u, 1.0, 0.2 * dx, p);
    let (mut sum, mut cnt) = (0.0, 0);
    for kk in l.nl.range(i) {
        let r = l.nl.dist[kk];
        if r > 0.0 && r < k.support(1.5 * dx) {
            sum += r;
            cnt += 1;
        }
    }
    let rbar = sum / cnt as f64;
    // 1e-12: the cap is applied exactly, up to rounding of the rescaling
    assert!(
        (s[i].length() - p.max_shift * rbar).abs() < 1e-12 * rbar,
        "{:?}",
        s[i]
    );
    assert!(s[i].x < 0.0 && s[i].y.abs() < 1e-9 * rbar, "{:?}", s[i]);
    // uncapped, the same shift is four orders of magnitude larger
    let free = ShiftingParams {
        max_shift: f64::INFINITY,
        ..p
    };
    let s_free = shifting(&c, &u, &u, 1.0, 0.2 * dx, free);
    assert!(s_free[i].length() > 1e3 * dx, "{:?}", s_free[i]);
    // particles far from the pair are not touched by the cap
    assert_eq!(s[0], s_free[0]);
}

/// Relative L2 errors (Morris, corrected) of the Laplacian of `(f, 0)` on an n² lattice.
fn laplacian_errors(n: usize, hdx: f64, jitter: f64, k: KernelChoice) -> (f64, f64) {
    let l = lattice(n, hdx, jitter, k, 42);
    let c = ctx(&l, k);
    let u: Vec<DVec2> = l.pos.iter().map(|&p| DVec2::new(f(p), 0.0)).collect();
    let nu = vec![1.0; l.pos.len()];
    let exact = |p: DVec2| -2.0 * TAU * TAU * f(p);
    let err = |lap: &[DVec2]| {
        rel_l2(
            lap.iter()
                .zip(&l.pos)
                .flat_map(|(v, &p)| [(v.x, exact(p)), (v.y, 0.0)]),
        )
    };
    let morris = viscous_laplacian(&c, &nu, &nu, &u, &u);
    let corrected = viscous_laplacian_corrected(&c, &nu, &nu, &u, &u);
    (err(&morris), err(&corrected))
}

#[test]
fn corrected_laplacian_is_bounded_on_disorder() {
    // At fixed relative jitter the Morris error grows with n (its first-order term goes like
    // 1/h); the corrected operator removes that term and is left with an O(disorder) floor
    // that does not grow with n (measured: 0.85 % at 5 % jitter, 3.4 % at 20 %).
    let res = [16usize, 32, 64, 128];
    for (k, hdx) in [
        (KernelChoice::QuinticSpline, 1.3),
        (KernelChoice::WendlandC2, 1.5),
    ] {
        for jit in [0.0, 0.05, 0.2] {
            println!("{k:?} h/dx={hdx} jitter {jit}: n, Morris, corrected, corrected order");
            let e: Vec<(f64, f64)> = res
                .iter()
                .map(|&n| laplacian_errors(n, hdx, jit, k))
                .collect();
            for i in 0..res.len() {
                let o = if i > 0 {
                    format!("{:.2}", order(e[i - 1].1, e[i].1))
                } else {
                    String::new()
                };
                println!("  {:4} {:.3e} {:.3e} {o}", res[i], e[i].0, e[i].1);
            }
            let (m, c) = e[3];
            if jit == 0.0 {
                // on a lattice the correction term vanishes by symmetry: the smoothing error
                // O(h²) remains (measured order 2.00; 1.8 leaves room for the lattice sums)
                let o = order(e[2].1, e[3].1);
                assert!(o > 1.8, "{k:?} lattice: order {o:.2} ({m:.3e} vs {c:.3e})");
            } else {
                // disorder: corrected at least 5× better at 128² (measured ≥ 30×)
                assert!(c < 0.2 * m, "{k:?} jitter {jit}: {m:.3e} vs {c:.3e}");
                // and its error does not grow with n (Morris: ×4 from 32² to 128²);
                // 1.2 allows the seed-to-seed scatter of the floor
                assert!(e[3].1 < 1.2 * e[1].1, "{k:?} jitter {jit}: {:?}", e);
            }
        }
    }
}

/// Sources on a jittered n×n lattice of the closed unit box (no periodic
/// images, so supports near the edges are one-sided) and targets on a
/// jittered 2n×2n lattice; the context interpolates with the sources' h.
struct CrossSets {
    src: Vec<DVec2>,
    h_s: Vec<f64>,
    m_s: Vec<f64>,
    rho_s: Vec<f64>,
    tgt: Vec<DVec2>,
    h_t: Vec<f64>,
    rho_t: Vec<f64>,
    nl: NeighbourList,
}

fn cross_sets(n: usize, jitter: f64, k: KernelChoice) -> CrossSets {
    let d = Domain::new(DVec2::ZERO, DVec2::ONE, [false, false]).unwrap();
    let mut rng = SmallRng::seed_from_u64(n as u64);
    let mut cloud = |m: usize| -> Vec<DVec2> {
        let dx = 1.0 / m as f64;
        (0..m * m)
            .map(|q| {
                let (i, j) = (q % m, q / m);
                let p = DVec2::new((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx);
                p + DVec2::new(
                    rng.gen_range(-jitter..jitter),
                    rng.gen_range(-jitter..jitter),
                ) * dx
            })
            .collect()
    };
    let src = cloud(n);
    let tgt = cloud(2 * n);
    let h = 1.5 / n as f64;
    let nl = build(&tgt, &src, &d, Cutoff::Uniform(k.support(h)), false).unwrap();
    CrossSets {
        h_s: vec![h; src.len()],
        m_s: vec![1.0 / (n * n) as f64; src.len()],
        rho_s: vec![1.0; src.len()],
        h_t: vec![h; tgt.len()],
        rho_t: vec![1.0; tgt.len()],
        src,
        tgt,
        nl,
    }
}

fn cross_ctx(c: &CrossSets, kernel: KernelChoice) -> SphContext<'_, KernelChoice> {
    SphContext {
        kernel,
        nl: &c.nl,
        h_t: &c.h_t,
        rho_t: &c.rho_t,
        h_s: &c.h_s,
        m_s: &c.m_s,
        rho_s: &c.rho_s,
        eta2: ETA2_DEFAULT,
        pairs: None,
    }
}

#[test]
fn mls_interpolation_is_exact_for_its_polynomials_on_one_sided_supports() {
    let k = KernelChoice::WendlandC2;
    let c = cross_sets(20, 0.2, k);
    let lin = |p: DVec2| 2.0 + 3.0 * p.x - 1.5 * p.y;
    let f: Vec<f64> = c.src.iter().map(|&p| lin(p)).collect();
    let g: Vec<f64> = c.src.iter().map(|&p| p.x * p.y).collect();
    let out = interpolate_mls(&cross_ctx(&c, k), &[&f, &g], MlsBasis::Linear);
    assert_eq!(out.shepard_fallbacks, 0);
    assert!(out.unreached.is_empty());
    let err = out.values[0]
        .iter()
        .zip(&c.tgt)
        .map(|(v, &p)| (v - lin(p)).abs())
        .fold(0.0, f64::max);
    // exact up to the rounding of a 3×3 solve and ~30-term sums of O(1) values
    assert!(err < 1e-12, "linear field reproduced to {err:.2e}");
    // a second field through the same weights: x·y is not linear, so the
    // fit must differ from it by the smoothing error, not by O(1)
    let e2 = out.values[1]
        .iter()
        .zip(&c.tgt)
        .map(|(v, &p)| (v - p.x * p.y).abs())
        .fold(0.0, f64::max);
    assert!(e2 > 1e-8 && e2 < 1e-2, "x·y interpolated to {e2:.2e}");
    // Shepard is not exact for the linear field where the support is one-sided
    let sh = shepard(&cross_ctx(&c, k), &f);
    let es = sh
        .iter()
        .zip(&c.tgt)
        .map(|(v, &p)| (v - lin(p)).abs())
        .fold(0.0, f64::max);
    assert!(es > 1e-3, "Shepard at the edges: {es:.2e}");
    // the quadratic basis reproduces x·y (and the linear field) as well
    let q = interpolate_mls(&cross_ctx(&c, k), &[&f, &g], MlsBasis::Quadratic);
    assert_eq!(q.linear_fallbacks + q.shepard_fallbacks, 0);
    for (vals, exact) in [
        (&q.values[0], &lin as &dyn Fn(DVec2) -> f64),
        (&q.values[1], &|p: DVec2| p.x * p.y),
    ] {
        let err = vals
            .iter()
            .zip(&c.tgt)
            .map(|(v, &p)| (v - exact(p)).abs())
            .fold(0.0, f64::max);
        // a 6×6 solve of entries up to (κ h / h)⁴ = 16: rounding ~1e-13
        assert!(err < 1e-11, "quadratic basis reproduces to {err:.2e}");
    }
}

#[test]
fn mls_interpolation_converges_at_second_and_third_order_up_to_the_edges() {
    let k = KernelChoice::WendlandC2;
    let mut rows = Vec::new();
    for n in [16, 32, 64] {
        let c = cross_sets(n, 0.1, k);
        let f: Vec<f64> = c.src.iter().map(|&p| super::tests::f(p)).collect();
        let ctx = cross_ctx(&c, k);
        let mls = interpolate_mls(&ctx, &[&f], MlsBasis::Linear);
        let q = interpolate_mls(&ctx, &[&f], MlsBasis::Quadratic);
        assert_eq!(q.linear_fallbacks + q.shepard_fallbacks, 0);
        let sh = shepard(&ctx, &f);
        let exact: Vec<f64> = c.tgt.iter().map(|&p| super::tests::f(p)).collect();
        let e_mls = rel_l2(mls.values[0].iter().copied().zip(exact.iter().copied()));
        let e_sh = rel_l2(sh.iter().copied().zip(exact.iter().copied()));
        let e_q = rel_l2(q.values[0].iter().copied().zip(exact.iter().copied()));
        rows.push((n, e_mls, e_sh, e_q));
    }
    println!("interpolation from n² (jitter 0.1, closed box) to (2n)²: MLS-linear, Shepard, MLS-quadratic");
    for w in rows.windows(2) {
        let ((n0, m0, s0, q0), (n1, m1, s1, q1)) = (w[0], w[1]);
        println!(
            "  {n0} → {n1}: {m0:.3e} → {m1:.3e} (order {:.2}); Shepard {s0:.3e} → {s1:.3e} (order {:.2}); \
             quadratic {q0:.3e} → {q1:.3e} (order {:.2})",
            order(m0, m1),
            order(s0, s1),
            order(q0, q1)
        );
        // the quadratic fit's error is O(h³) at one-sided supports, O(h⁴) inside
        // (measured orders 3.49, 3.41)
        assert!(
            order(q0, q1) > 2.5,
            "quadratic MLS order {:.2}",
            order(q0, q1)
        );
        assert!(q1 < 0.2 * m1, "quadratic {q1:.3e} against linear {m1:.3e}");
        // the smoothing error of a linear fit is O(h²) everywhere, the edges
        // included (measured orders 1.86, 1.95); 1.7 leaves room for the jitter
        assert!(order(m0, m1) > 1.7, "MLS order {:.2}", order(m0, m1));
        // Shepard's one-sided supports make it first order near the edges
        // (L2 orders 1.66, 1.63 measured): the linear fit must beat it
        assert!(m1 < s1, "MLS {m1:.3e} against Shepard {s1:.3e}");
    }
}

/// The SPH divergence of a smooth solenoidal field (the Taylor–Green
/// velocity) on a jittered lattice: the difference form has a disorder
/// floor that does not fall with n, the kernel-gradient-corrected one
/// (trace of `C ∇u`) converges. This is the divergence the projection is
/// asked to remove although the field has none
/// (`docs/kernels-and-operators.md#the-divergence-of-a-solenoidal-field-on-disordered-particles`,
/// `docs/projection-and-ppe.md#the-projection-is-approximate`).
#[test]
fn spurious_divergence_of_a_solenoidal_field_on_disorder() {
    let k = KernelChoice::QuinticSpline;
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mut rows = Vec::new();
    for n in [32usize, 64, 128] {
        let l = lattice(n, 1.3, 0.15, k, 7);
        let c = ctx(&l, k);
        let u: Vec<DVec2> = l
            .pos
            .iter()
            .map(|p| {
                let (x, y) = (TAU * p.x, TAU * p.y);
                DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos())
            })
            .collect();
        let plain = rms(&divergence(&c, &u, &u));
        let corr = gradient_correction(&c);
        let g = velocity_gradient(&c, &u, &u);
        let corrected: Vec<f64> = g
            .iter()
            .zip(&corr)
            .map(|(g, m)| (*m * g[0]).x + (*m * g[1]).y)
            .collect();
        rows.push((n, plain, rms(&corrected)));
    }
    println!(
        "rms ∇·u of Taylor–Green (|∇u| rms 4.44) at jitter 0.15: n, difference form, corrected"
    );
    for (n, p, c) in &rows {
        println!("  {n}: {p:.4e}  {c:.4e}");
    }
    for w in rows.windows(2) {
        let ((_, p0, c0), (_, p1, c1)) = (w[0], w[1]);
        // the difference form's error is the uncancelled first moment, set
        // by the relative disorder alone (measured 0.156, 0.161, 0.152)
        assert!((p1 / p0 - 1.0).abs() < 0.15, "floor {p0:.3e} → {p1:.3e}");
        // the corrected form is exact for linear fields: what remains is the
        // second-order term over a disordered support, first order in Δx
        // (measured orders 0.89, 0.98)
        assert!(order(c0, c1) > 0.7, "corrected order {:.2}", order(c0, c1));
    }
}
