use super::*;

#[test]
fn forces_of_pressure_and_viscous_drag() {
    let sb = square();
    let pos = lattice(&sb, -1.0, 1.0, DX);
    let n = pos.len();
    let dom = open_domain(-2.0, 2.0);
    let im = sb.build(&pos, &vec![REACH; n], &dom).unwrap();
    let k = KernelWendlandC2;
    let pairs: Vec<ImagePair> = (0..n)
        .filter(|&a| im.zone[a] != NO_SEGMENT)
        .flat_map(|a| {
            let im = &im;
            let pos = &pos;
            im.pos.iter().enumerate().filter_map(move |(kk, q)| {
                let r = pos[a] - *q;
                let d = r.length();
                (d < REACH).then(|| {
                    let g = k.grad(r, d, H);
                    ImagePair {
                        target: a as u32,
                        image: kk as u32,
                        grad_w: g,
                        morris: r.dot(g) / (d * d + 0.01 * H * H),
                    }
                })
            })
        })
        .collect();
    let m = vec![DX * DX; n];
    let rho = vec![1.0; n];
    let zero_u = vec![DVec2::ZERO; n];
    // uniform pressure on the bottom face only: F = p·L·(0, 1), L = 1
    let p1 = vec![1.0; n];
    let nu0 = vec![0.0; n];
    let st = FluidState {
        vel: &zero_u,
        p: &p1,
        m: &m,
        rho: &rho,
        nu: &nu0,
    };
    let uimg = vec![DVec2::ZERO; im.len()];
    let bottom: Vec<ImagePair> = pairs
        .iter()
        .copied()
        .filter(|pr| im.zone[pr.target as usize] == 0)
        .collect();
    let f = sb.body_forces(&im, &st, &uimg, bottom);
    eprintln!("unit pressure on the bottom zone: F = {:?}", f[0].pressure);
    // the corner wedges of the zone add pressure beyond the face ends: measured
    // F_y = 1.0 + O(reach/L); the x part cancels by symmetry up to rounding
    assert!(
        (f[0].pressure.y - 1.0).abs() < 0.05 && f[0].pressure.x.abs() < 1e-12,
        "{:?}",
        f[0]
    );
    // all zones: a closed body in uniform pressure feels no net force
    let f = sb.body_forces(&im, &st, &uimg, pairs.iter().copied());
    assert!(
        f[0].pressure.length() < 1e-12 && f[0].torque.abs() < 1e-12,
        "{:?}",
        f[0]
    );
    // linear pressure p = 1 − y: F = −∫∇p dA = (0, 1). The pairs sample the
    // pressure about half a support from the face, a first-order offset:
    // check the error halves with dx (same square, dx and dx/2)
    let lift = |dx: f64| {
        let (h, reach) = (1.5 * dx, 3.0 * dx);
        let pos = lattice(&sb, -1.0, 1.0, dx);
        let n = pos.len();
        let im = sb.build(&pos, &vec![reach; n], &dom).unwrap();
        let mut pairs = Vec::new();
        for a in (0..n).filter(|&a| im.zone[a] != NO_SEGMENT) {
            for (kk, q) in im.pos.iter().enumerate() {
                let r = pos[a] - *q;
                let d = r.length();
                if d < reach {
                    let g = k.grad(r, d, h);
                    pairs.push(ImagePair {
                        target: a as u32,
                        image: kk as u32,
                        grad_w: g,
                        morris: 0.0,
                    });
                }
            }
        }
        let pl: Vec<f64> = pos.iter().map(|x| 1.0 - x.y).collect();
        let (m, rho, z) = (vec![dx * dx; n], vec![1.0; n], vec![0.0; n]);
        let u = vec![DVec2::ZERO; n];
        let st = FluidState {
            vel: &u,
            p: &pl,
            m: &m,
            rho: &rho,
            nu: &z,
        };
        sb.body_forces(&im, &st, &vec![DVec2::ZERO; im.len()], pairs)[0].pressure
    };
    let (f1, f2) = (lift(DX), lift(0.5 * DX));
    let (e1, e2) = ((f1 - DVec2::Y).length(), (f2 - DVec2::Y).length());
    eprintln!(
        "p = 1 − y: F = {f1:?} (dx = {DX}), {f2:?} (dx/2); error ratio {:.3}",
        e1 / e2
    );
    // measured 6.2 % at dx = L/20 (reach 0.15 L); first order: ratio ≈ 2
    assert!(e1 < 0.08 && (1.7..2.3).contains(&(e1 / e2)), "{e1} {e2}");
    // body moving with U = (1, 0) through fluid at rest: drag opposes U
    let mut mv = sb.clone();
    mv.set_velocity(0, DVec2::X, 0.0).unwrap();
    let nu = vec![0.01; n];
    let st = FluidState {
        p: &nu0,
        nu: &nu,
        ..st
    };
    let uimg = mv.velocities(&im, &pos, &zero_u);
    let f = mv.body_forces(&im, &st, &uimg, pairs.iter().copied());
    eprintln!(
        "translating square: viscous F = {:?}, torque {:.3e}",
        f[0].viscous, f[0].torque
    );
    assert!(
        f[0].viscous.x < 0.0 && f[0].viscous.y.abs() < 1e-12 * f[0].viscous.x.abs().max(1e-300)
    );
    // rotating: the viscous torque opposes ω
    mv.set_velocity(0, DVec2::ZERO, 1.0).unwrap();
    let uimg = mv.velocities(&im, &pos, &zero_u);
    let f = mv.body_forces(&im, &st, &uimg, pairs.iter().copied());
    // net force only from the bisector tie rule (lower id), which breaks the
    // four-fold symmetry on lattice points on the diagonals: measured
    // 1.7e-4 against torque/arm 0.87
    assert!(
        f[0].torque < 0.0 && f[0].viscous.length() < 1e-3 * f[0].torque.abs() / 0.5,
        "{:?}",
        f[0]
    );
}
