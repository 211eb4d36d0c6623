use super::*;

/// Images, fluid arrays and the surface samples of `pos` around `sb`
/// (uniform Δx, h = 1.5 Δx, ρ = 1, Wendland C2, spacing Δx/2).
#[allow(clippy::too_many_arguments)]
fn surface_run(
    sb: &SegmentedBoundary,
    pos: &[DVec2],
    dom: &Domain,
    dx: f64,
    p: &[f64],
    vel: &[DVec2],
    nu: f64,
    pressure: SurfacePressure,
    gradient: SurfaceGradient,
) -> (SegmentedImages, Vec<SurfaceSample>) {
    let n = pos.len();
    let h = 1.5 * dx;
    let im = sb.build(pos, &vec![2.0 * h; n], dom).unwrap();
    let uimg = sb.velocities(&im, pos, vel);
    let (m, rho, hh, nn) = (vec![dx * dx; n], vec![1.0; n], vec![h; n], vec![nu; n]);
    let fl = SurfaceFluid {
        pos,
        vel,
        p,
        m: &m,
        rho: &rho,
        h: &hh,
        nu: &nn,
    };
    let smp = sb
        .surface_tractions(
            &im,
            &fl,
            &uimg,
            &KernelWendlandC2,
            SurfaceOptions {
                spacing: 0.5 * dx,
                pressure,
                gradient,
            },
        )
        .unwrap();
    (im, smp)
}

/// The pair-sum estimator [`SegmentedBoundary::body_forces`] with
/// brute-force fluid–image pairs (targets of `zones`, or all if `None`).
#[allow(clippy::too_many_arguments)]
fn pair_sum(
    sb: &SegmentedBoundary,
    im: &SegmentedImages,
    pos: &[DVec2],
    dx: f64,
    p: &[f64],
    vel: &[DVec2],
    nu: f64,
    zones: Option<&[u32]>,
) -> BodyForce {
    let (h, k) = (1.5 * dx, KernelWendlandC2);
    let n = pos.len();
    let mut pairs = Vec::new();
    for a in (0..n).filter(|&a| im.zone[a] != NO_SEGMENT) {
        if zones.is_some_and(|z| !z.contains(&im.zone[a])) {
            continue;
        }
        for (kk, q) in im.pos.iter().enumerate() {
            let r = pos[a] - *q;
            let d = r.length();
            if d < 2.0 * h {
                let g = k.grad(r, d, h);
                pairs.push(ImagePair {
                    target: a as u32,
                    image: kk as u32,
                    grad_w: g,
                    morris: r.dot(g) / (d * d + 0.01 * h * h),
                });
            }
        }
    }
    let (m, rho, nn) = (vec![dx * dx; n], vec![1.0; n], vec![nu; n]);
    let st = FluidState {
        vel,
        p,
        m: &m,
        rho: &rho,
        nu: &nn,
    };
    let uimg = sb.velocities(im, pos, vel);
    sb.body_forces(im, &st, &uimg, pairs)[0]
}

/// A tiny body far away, so `lattice` keeps every point.
fn open_sq() -> SegmentedBoundary {
    let s = rect(DVec2::splat(50.0), DVec2::splat(51.0));
    SegmentedBoundary::new(vec![(s, BodyState::default())], BetaRule::default()).unwrap()
}

fn placed_square(angle: f64, c: DVec2) -> SegmentedBoundary {
    let s = rect(DVec2::splat(-0.5), DVec2::splat(0.5));
    let st = BodyState {
        angle,
        ..BodyState::at(c)
    };
    SegmentedBoundary::new(vec![(s, st)], BetaRule::default()).unwrap()
}

#[test]
fn surface_forces_of_manufactured_pressure_fields() {
    // unit square (A = 1), aligned and rotated by 0.3 rad off-centre;
    // F = −∫_body ∇p dA = −∮ p n dS. p1 = 1 + 0.5 y → (0, −0.5) exactly;
    // p2 = p1 + 0.4 y² + 0.3 y³ + 0.2 x² y (cubic: the fit error of a
    // quadratic is a constant per face and cancels on a square) → exact
    // by two-point Gauss quadrature on each side (exact for cubics)
    let p1 = |x: DVec2| 1.0 + 0.5 * x.y;
    let p2 =
        |x: DVec2| 1.0 + 0.5 * x.y + 0.4 * x.y * x.y + 0.3 * x.y.powi(3) + 0.2 * x.x * x.x * x.y;
    let gauss = |sb: &SegmentedBoundary, f: &dyn Fn(DVec2) -> f64| {
        let g = 0.5 / 3f64.sqrt();
        sb.segments()
            .iter()
            .map(|sg| {
                let mid = 0.5 * (sg.a + sg.b);
                let q = f(mid - g * sg.len * sg.t) + f(mid + g * sg.len * sg.t);
                -0.5 * q * sg.len * sg.n
            })
            .fold(DVec2::ZERO, |a, b| a + b)
    };
    let dom = open_domain(-2.0, 2.0);
    let zero = 0.0;
    let mut table = String::new();
    for (name, angle, c) in [
        ("aligned", 0.0, DVec2::ZERO),
        ("rotated", 0.3, DVec2::new(0.013, -0.007)),
    ] {
        let sb = placed_square(angle, c);
        let exact1 = DVec2::new(0.0, -0.5);
        assert!((gauss(&sb, &p1) - exact1).length() < 1e-14);
        let exact2 = gauss(&sb, &p2);
        // errors[field][method][resolution], methods: pair, Shepard, linear
        let mut err = [[[0.0f64; 3]; 3]; 2];
        for (ri, dx) in [0.1, 0.05, 0.025].into_iter().enumerate() {
            let pos = lattice(&sb, -1.2, 1.2, dx);
            let u = vec![DVec2::ZERO; pos.len()];
            for (fi, (f, ex)) in [(&p1 as &dyn Fn(DVec2) -> f64, exact1), (&p2, exact2)]
                .into_iter()
                .enumerate()
            {
                let p: Vec<f64> = pos.iter().map(|&x| f(x)).collect();
                let (im, sh) = surface_run(
                    &sb,
                    &pos,
                    &dom,
                    dx,
                    &p,
                    &u,
                    zero,
                    SurfacePressure::ShepardImages,
                    SurfaceGradient::QuadraticFluid,
                );
                let (_, li) = surface_run(
                    &sb,
                    &pos,
                    &dom,
                    dx,
                    &p,
                    &u,
                    zero,
                    SurfacePressure::LinearFluid,
                    SurfaceGradient::QuadraticFluid,
                );
                assert!(li.iter().all(|s| s.n_sources > 10 && !s.fallback));
                let fp = pair_sum(&sb, &im, &pos, dx, &p, &u, zero, None).pressure;
                let fs = sb.integrate_tractions(&sh)[0].pressure;
                let fl = sb.integrate_tractions(&li)[0];
                // no viscosity, no velocity: the viscous part vanishes identically
                assert_eq!(fl.viscous, DVec2::ZERO);
                for (mi, fm) in [fp, fs, fl.pressure].into_iter().enumerate() {
                    err[fi][mi][ri] = (fm - ex).length() / ex.length();
                }
            }
        }
        for (fi, field) in ["p1 = 1 + y/2", "p2 (cubic)"].iter().enumerate() {
            for (mi, method) in ["pair sum", "surface Shepard+images", "surface linear fluid"]
                .iter()
                .enumerate()
            {
                let e = err[fi][mi];
                table += &format!(
                    "{name:8} {field:15} {method:23} D/dx=10 {:.3e}  20 {:.3e}  40 {:.3e}  orders {:.2} {:.2}\n",
                    e[0],
                    e[1],
                    e[2],
                    (e[0] / e[1]).log2(),
                    (e[1] / e[2]).log2()
                );
            }
        }
        eprintln!("{table}");
        let lin = err[0][2];
        // linear fit exact for a linear field, midpoint rule exact for a
        // linear integrand along each sub-segment: rounding only
        assert!(lin.iter().all(|&e| e < 1e-10), "{name}: {lin:?}");
        let q = err[1][2];
        let order = (q[0] / q[2]).log2() / 2.0;
        // quadratic field: O(h²) interpolation and O(spacing²) quadrature
        assert!(order >= 1.5, "{name}: linear-fit order {order}, {q:?}");
        // and at the coarsest resolution already better than the pair sum
        for fi in 0..2 {
            assert!(err[fi][2][0] < err[fi][0][0], "{name} field {fi}: {err:?}");
        }
    }
    eprintln!("relative force error |F − F_exact|/|F_exact|:\n{table}");
}

#[test]
fn surface_viscous_traction_of_a_shear_flow() {
    // long body (−2, −1)…(2, 0) in its frame, top face y′ = 0 (segment 2,
    // length 4), translating with U along its top face; fluid above it
    // with u = (U + γ̇ y′ + κ y′² + λ y′³) t: Couette (κ = λ = 0) and a
    // curved profile. Exact traction on the top face μ γ̇ t, total
    // 4 μ γ̇ t; p = 0.
    let (gamma, nu, big_u) = (0.8, 0.05, 0.3);
    let shape = rect(DVec2::new(-2.0, -1.0), DVec2::new(2.0, 0.0));
    let dom = open_domain(-5.0, 5.0);
    let mu_g = nu * gamma;
    let mut table = String::new();
    for (angle, c) in [(0.0, DVec2::ZERO), (0.4, DVec2::new(0.011, 0.023))] {
        let mut sb = SegmentedBoundary::new(
            vec![(
                shape.clone(),
                BodyState {
                    angle,
                    ..BodyState::at(c)
                },
            )],
            BetaRule::default(),
        )
        .unwrap();
        let top = sb.segments()[2];
        let t = -top.t; // the top segment runs in −x′
        sb.set_velocity(0, big_u * t, 0.0).unwrap();
        // err[profile][method][resolution]: pair sum, Bonet–Lok, quadratic
        let mut err = [[[0.0f64; 3]; 3]; 2];
        for (ri, dx) in [0.1, 0.05, 0.025].into_iter().enumerate() {
            let pos: Vec<DVec2> = lattice(&sb, -3.0, 3.0, dx)
                .into_iter()
                .filter(|&x| top.signed_distance(x) > 0.0)
                .collect();
            let p = vec![0.0; pos.len()];
            for (fi, (kappa, lambda)) in [(0.0, 0.0), (1.0, 2.0)].into_iter().enumerate() {
                let vel: Vec<DVec2> = pos
                    .iter()
                    .map(|&x| {
                        let y = top.signed_distance(x);
                        (big_u + gamma * y + kappa * y * y + lambda * y * y * y) * t
                    })
                    .collect();
                let mut im_out = None;
                for (mi, rule) in [
                    SurfaceGradient::BonetLokImages,
                    SurfaceGradient::QuadraticFluid,
                ]
                .into_iter()
                .enumerate()
                {
                    let (im, smp) = surface_run(
                        &sb,
                        &pos,
                        &dom,
                        dx,
                        &p,
                        &vel,
                        nu,
                        SurfacePressure::LinearFluid,
                        rule,
                    );
                    let mut total = DVec2::ZERO;
                    for sm in smp.iter().filter(|s| s.seg == 2) {
                        assert!(!sm.fallback && sm.traction_p.length() < 1e-12, "{sm:?}");
                        if fi == 0 {
                            // both gradients are exact for a linear field (the
                            // β-rule images, β = 2, are its exact odd
                            // continuation): rounding only
                            assert!(
                                (sm.traction_v - mu_g * t).length() < 1e-10 * mu_g,
                                "{rule:?} {sm:?}"
                            );
                        }
                        total += sm.ds * sm.traction_v;
                    }
                    err[fi][mi + 1][ri] = (total - 4.0 * mu_g * t).length() / (4.0 * mu_g);
                    im_out = Some(im);
                }
                let im = im_out.unwrap();
                let fp = pair_sum(&sb, &im, &pos, dx, &p, &vel, nu, Some(&[2])).viscous;
                err[fi][0][ri] = (fp - 4.0 * mu_g * t).length() / (4.0 * mu_g);
            }
        }
        for (fi, field) in ["Couette", "cubic profile"].iter().enumerate() {
            for (mi, method) in [
                "pair sum (top zone)",
                "surface Bonet–Lok+images",
                "surface quadratic fluid",
            ]
            .iter()
            .enumerate()
            {
                let e = err[fi][mi];
                table += &format!(
                    "angle {angle:3} {field:13} {method:25} D/dx=10 {:.3e}  20 {:.3e}  40 {:.3e}  orders {:.2} {:.2}\n",
                    e[0],
                    e[1],
                    e[2],
                    (e[0] / e[1]).log2(),
                    (e[1] / e[2]).log2()
                );
            }
        }
        let q = err[1][2];
        let order = (q[0] / q[2]).log2() / 2.0;
        // quadratic fit of a cubic profile: O(h²) gradient error
        assert!(order >= 1.5, "angle {angle}: order {order}, {q:?}");
        for ri in 0..3 {
            // the one-sided quadratic fit beats the image-based gradient
            // (O(h κ) from the even part of the profile)
            assert!(err[1][2][ri] < err[1][1][ri], "angle {angle}: {err:?}");
        }
    }
    eprintln!("viscous force on one face, relative error:\n{table}");
}

#[test]
fn rigid_motion_with_the_body_gives_no_force() {
    // fluid moving rigidly with the body (v, ω) and uniform pressure: the
    // strain rate and ∮ n dS vanish, so F = 0 and torque = 0 exactly; a
    // rotated square in a periodic domain (neighbour search across the
    // seam) and an L-shape (concave corner, double images)
    let (v, omega, p0, nu) = (DVec2::new(0.3, -0.2), 0.7, 2.0, 0.05);
    let cases: Vec<(&str, SegmentedBoundary, Domain, f64)> = vec![
        (
            "rotated square, periodic",
            placed_square(0.3, DVec2::new(0.013, -0.007)),
            Domain::new(DVec2::splat(-1.5), DVec2::splat(1.5), [true, true]).unwrap(),
            1.5,
        ),
        ("L-shape", l_shape(), open_domain(-1.0, 3.0), 1.0),
    ];
    for (name, mut sb, dom, half) in cases {
        sb.set_velocity(0, v, omega).unwrap();
        let c = sb.bodies()[0].state().centre;
        let (lo, hi) = if half == 1.0 {
            (-0.5, 2.5)
        } else {
            (-half, half)
        };
        let dx = 0.05;
        let pos = lattice(&sb, lo, hi, dx);
        let vel: Vec<DVec2> = pos
            .iter()
            .map(|&x| v + omega * dom.min_image(x - c).perp())
            .collect();
        let p = vec![p0; pos.len()];
        let (im, smp) = surface_run(
            &sb,
            &pos,
            &dom,
            dx,
            &p,
            &vel,
            nu,
            SurfacePressure::LinearFluid,
            SurfaceGradient::QuadraticFluid,
        );
        assert!(smp.iter().all(|s| !s.fallback));
        let f = sb.integrate_tractions(&smp)[0];
        let scale = nu * omega * 4.0; // μ ω × perimeter-ish: a viscous force scale
        let fpair = pair_sum(&sb, &im, &pos, dx, &p, &vel, nu, None);
        eprintln!(
            "{name}: surface F = {:?} (p) {:?} (visc), torque {:.2e}; pair sum viscous {:?}, torque {:.3e}",
            f.pressure, f.viscous, f.torque, fpair.viscous, fpair.torque
        );
        // rounding only: the rigid field is linear, its β-rule images are
        // exact continuations and its gradient is antisymmetric
        assert!(f.viscous.length() < 1e-10 * scale, "{name}: {f:?}");
        assert!(f.torque.abs() < 1e-10 * scale, "{name}: {f:?}");
        // Σ n ds over a closed polygon: rounding of p0 × perimeter
        assert!(f.pressure.length() < 1e-12 * p0 * 8.0, "{name}: {f:?}");
    }
}

#[test]
fn surface_forces_on_disordered_particles() {
    // lattice jittered by up to ±0.2 Δx per axis (fixed LCG), square rotated
    // by 0.3 rad, D/Δx = 20: (1) polynomial fields, where the fits stay
    // exact/second order on any point set while the pair sum picks up the
    // disorder; (2) value noise: rms of the wall estimates over the
    // samples per unit noise (pointwise amplification)
    let sb = placed_square(0.3, DVec2::new(0.013, -0.007));
    let dx = 0.05;
    let h = 1.5 * dx;
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let body = sb.bodies()[0].clone();
    let pos: Vec<DVec2> = lattice(&open_sq(), -1.2, 1.2, dx)
        .into_iter()
        .map(|x| x + 0.2 * dx * DVec2::new(rnd(), rnd()))
        .filter(|&x| !body.contains(x) && sb.segments().iter().all(|s| s.distance(x) > 0.1 * dx))
        .collect();
    let n = pos.len();
    let dom = open_domain(-2.0, 2.0);
    let u0 = vec![DVec2::ZERO; n];
    // (1) linear and cubic pressure
    let p1: Vec<f64> = pos.iter().map(|x| 1.0 + 0.5 * x.y).collect();
    let (im, li) = surface_run(
        &sb,
        &pos,
        &dom,
        dx,
        &p1,
        &u0,
        0.0,
        SurfacePressure::LinearFluid,
        SurfaceGradient::QuadraticFluid,
    );
    assert!(li.iter().all(|s| !s.fallback));
    let ex = DVec2::new(0.0, -0.5);
    let e_lin = (sb.integrate_tractions(&li)[0].pressure - ex).length() / 0.5;
    let e_pair = (pair_sum(&sb, &im, &pos, dx, &p1, &u0, 0.0, None).pressure - ex).length() / 0.5;
    // linear consistency holds on any point set: rounding only
    assert!(e_lin < 1e-10, "{e_lin}");
    // (1b) a constant pressure p = 1: no net force on a closed body. The
    // surface integral of a constant over the closed outline is zero
    // whatever the point set; the pair sum's p_a/ρ² + p_b/ρ² form is not
    // zero-order consistent on disordered particles, so it sees the
    // pressure level (printed: its force per unit level)
    let pc = vec![1.0; n];
    let (_, lc) = surface_run(
        &sb,
        &pos,
        &dom,
        dx,
        &pc,
        &u0,
        0.0,
        SurfacePressure::LinearFluid,
        SurfaceGradient::QuadraticFluid,
    );
    let f_const_surface = sb.integrate_tractions(&lc)[0].pressure.length();
    let f_const_pair = pair_sum(&sb, &im, &pos, dx, &pc, &u0, 0.0, None).pressure;
    // 1e-10: rounding of ≈ 160 samples' n·ds (unit pressure, unit side)
    assert!(f_const_surface < 1e-10, "{f_const_surface}");
    // (2) noise: p = σ ξ, u = σ ξ t-components, ξ uniform in ±1 (rms 1/√3)
    let sigma = 1.0;
    let pn: Vec<f64> = (0..n).map(|_| sigma * rnd()).collect();
    let un: Vec<DVec2> = (0..n).map(|_| sigma * DVec2::new(rnd(), rnd())).collect();
    let rms_in = sigma / 3f64.sqrt();
    let mut amp = Vec::new();
    for (pr, gr) in [
        (
            SurfacePressure::ShepardImages,
            SurfaceGradient::BonetLokImages,
        ),
        (
            SurfacePressure::LinearFluid,
            SurfaceGradient::QuadraticFluid,
        ),
    ] {
        let (_, smp) = surface_run(&sb, &pos, &dom, dx, &pn, &un, 1.0, pr, gr);
        let m = smp.len() as f64;
        let rp = (smp.iter().map(|s| s.p * s.p).sum::<f64>() / m).sqrt() / rms_in;
        // normal derivative of the tangential velocity, in units of σ/h
        let rg = (smp
            .iter()
            .map(|s| {
                let t = s.normal.perp();
                (s.grad_u * s.normal).dot(t).powi(2)
            })
            .sum::<f64>()
            / m)
            .sqrt()
            * h
            / rms_in;
        amp.push((rp, rg));
    }
    eprintln!(
        "disordered lattice (±0.2 Δx), D/Δx = 20: p = 1 + y/2 force error: surface linear {e_lin:.2e}, pair sum {e_pair:.3e}; \
         p = 1: surface {f_const_surface:.2e}, pair sum {f_const_pair:?}; \
         noise amplification (wall value rms / particle rms): pressure Shepard+images {:.3}, linear fluid {:.3}; \
         h ∂u_t/∂n: Bonet–Lok+images {:.3}, quadratic fluid {:.3}",
        amp[0].0, amp[1].0, amp[0].1, amp[1].1
    );
    // a one-sided fit over ~25 weighted neighbours should not amplify
    // pointwise noise beyond the particle values themselves (ill-conditioned
    // fits would); the quadratic gradient fit amplifies more than the
    // image gradient but stays within a few σ/h
    assert!(amp[1].0 < 1.0, "{amp:?}");
    assert!(amp[1].1 < 5.0, "{amp:?}");
}

#[test]
fn surface_force_and_torque_of_a_linear_pressure_on_an_l_shape() {
    // concave corner and a torque arm: p = 1 + 0.5 y on the L-shape (area
    // 3, ∫x dA = 2.5 about its reference point, the origin):
    // F = −∫∇p dA = (0, −1.5), τ = −∫ r × ∇p dA = −0.5 · 2.5 = −1.25
    let sb = l_shape();
    let dx = 0.05;
    let pos = lattice(&sb, -0.5, 2.5, dx);
    let p: Vec<f64> = pos.iter().map(|x| 1.0 + 0.5 * x.y).collect();
    let u = vec![DVec2::ZERO; pos.len()];
    let (im, smp) = surface_run(
        &sb,
        &pos,
        &open_domain(-1.0, 3.0),
        dx,
        &p,
        &u,
        0.0,
        SurfacePressure::LinearFluid,
        SurfaceGradient::QuadraticFluid,
    );
    assert!(smp.iter().all(|s| !s.fallback));
    let f = sb.integrate_tractions(&smp)[0];
    let fp = pair_sum(&sb, &im, &pos, dx, &p, &u, 0.0, None);
    eprintln!(
        "L-shape, p = 1 + y/2: surface F = {:?}, τ = {:.15}; pair sum F = {:?}, τ = {:.4}",
        f.pressure, f.torque, fp.pressure, fp.torque
    );
    // linear field, linear fit, midpoint rule exact on linear integrands
    // (also the lever arm × p): rounding only
    assert!(
        (f.pressure - DVec2::new(0.0, -1.5)).length() < 1e-12,
        "{f:?}"
    );
    assert!((f.torque + 1.25).abs() < 1e-12, "{f:?}");
}
