use super::*;

#[test]
fn images_are_mirrors_inside_the_body_only() {
    for sb in [square(), l_shape()] {
        let pos = lattice(&sb, -0.5, 2.5, DX);
        let im = sb
            .build(&pos, &vec![REACH; pos.len()], &open_domain(-1.0, 3.0))
            .unwrap();
        assert!(!im.is_empty());
        let body = &sb.bodies()[0];
        for k in 0..im.len() {
            let b = pos[im.parent[k] as usize];
            let r = im.reflect[k];
            let s0 = &sb.segments()[r[0] as usize];
            let want = match r[1] {
                NO_SEGMENT => s0.mirror(b),
                c => s0.mirror(sb.segments()[c as usize].mirror(b)),
            };
            // mirrors of lattice points: only rounding of a few operations
            assert!((im.pos[k] - want).length() < 1e-14, "image {k}");
            assert!(
                body.contains(im.pos[k]),
                "image {k} at {:?} outside the body",
                im.pos[k]
            );
            // zones ordered, each image seen by at least one target of its zone
            assert!(k == 0 || im.seg[k - 1] <= im.seg[k]);
            let seen = (0..pos.len())
                .any(|a| im.zone[a] == im.seg[k] && (pos[a] - im.pos[k]).length() < REACH);
            assert!(seen, "image {k} serves nobody");
        }
        // deterministic
        assert_eq!(
            im,
            sb.build(&pos, &vec![REACH; pos.len()], &open_domain(-1.0, 3.0))
                .unwrap()
        );
    }
}

#[test]
fn beta_rule_for_a_moving_rotating_body() {
    let st = BodyState {
        centre: DVec2::new(0.1, 0.2),
        angle: 0.4,
        velocity: DVec2::new(0.3, -0.1),
        omega: 2.0,
        ..BodyState::default()
    };
    let shape = rect(DVec2::splat(-0.5), DVec2::splat(0.5));
    for beta in [BetaRule::default(), BetaRule::MorrisMin { beta_max: 1.5 }] {
        let mut sb =
            SegmentedBoundary::new(vec![(shape.clone(), BodyState::default())], beta).unwrap();
        sb.set_pose(0, st.centre, st.angle).unwrap();
        sb.set_velocity(0, st.velocity, st.omega).unwrap();
        let pos = lattice(&sb, -1.0, 1.2, DX);
        let vel: Vec<DVec2> = pos
            .iter()
            .map(|p| DVec2::new(p.y.sin(), 0.5 * p.x))
            .collect();
        let im = sb
            .build(&pos, &vec![REACH; pos.len()], &open_domain(-2.0, 2.0))
            .unwrap();
        assert!(im.len() > 100);
        let u = sb.velocities(&im, &pos, &vel);
        let want_beta = if matches!(beta, BetaRule::MorrisMin { .. }) {
            1.5
        } else {
            2.0
        };
        for (k, uk) in u.iter().enumerate() {
            let b = im.parent[k] as usize;
            let sg = &sb.segments()[im.reflect[k][0] as usize];
            let foot = 0.5 * (pos[b] + im.pos[k]);
            // the foot point is on the face and the wall velocity is the material one
            assert!(sg.signed_distance(foot).abs() < 1e-14);
            let uw = st.velocity + st.omega * (foot - st.centre).perp();
            let want = vel[b] - want_beta * (vel[b] - uw);
            // a handful of flops on O(1) values
            assert!(
                (*uk - want).length() < 1e-13,
                "image {k}: {:?} vs {want:?}",
                uk
            );
        }
    }
    // double images at the concave corner of an L translating without rotation:
    // two β = 2 reflections give back the parent velocity
    let l = l_shape();
    let mut l2 = l.clone();
    l2.set_velocity(0, DVec2::new(0.7, -0.4), 0.0).unwrap();
    let pos = lattice(&l, -0.5, 2.5, DX);
    let vel: Vec<DVec2> = pos.iter().map(|p| DVec2::new(p.x, p.y * p.y)).collect();
    let im = l2
        .build(&pos, &vec![REACH; pos.len()], &open_domain(-1.0, 3.0))
        .unwrap();
    let u = l2.velocities(&im, &pos, &vel);
    let doubles: Vec<usize> = (0..im.len())
        .filter(|&k| im.reflect[k][1] != NO_SEGMENT)
        .collect();
    assert!(!doubles.is_empty());
    for &k in &doubles {
        assert!(
            (u[k] - vel[im.parent[k] as usize]).length() < 1e-13,
            "double {k}"
        );
    }
    // rotating L: the two reflection orders differ and are averaged
    l2.set_velocity(0, DVec2::ZERO, 1.0).unwrap();
    let u = l2.velocities(&im, &pos, &vel);
    let segs = l2.segments();
    for &k in &doubles {
        let b = im.parent[k] as usize;
        let (s0, s1) = (
            &segs[im.reflect[k][0] as usize],
            &segs[im.reflect[k][1] as usize],
        );
        let w = |s: &Segment, p: DVec2, v: DVec2| 2.0 * s.foot(p).perp() - v; // β = 2, ω = 1 about 0
        let o1 = w(s0, s1.mirror(pos[b]), w(s1, pos[b], vel[b]));
        let o2 = w(s1, s0.mirror(pos[b]), w(s0, pos[b], vel[b]));
        assert!((u[k] - 0.5 * (o1 + o2)).length() < 1e-13, "double {k}");
    }
}

#[test]
fn periodic_domain_wraps_images_and_straddling_bodies() {
    let dom = Domain::new(DVec2::new(0.0, -1.0), DVec2::new(4.0, 1.0), [true, false]).unwrap();
    let s = rect(DVec2::new(0.3, -0.5), DVec2::new(1.3, 0.5));
    let sb = SegmentedBoundary::new(vec![(s, BodyState::default())], BetaRule::default()).unwrap();
    // particle across the periodic boundary, 0.32 from the left face
    let pos = vec![DVec2::new(3.98, 0.0), DVec2::new(3.9, 0.0)];
    let im = sb.build(&pos, &[0.7, 0.7], &dom).unwrap();
    assert_eq!(im.zone[0], 3, "left face");
    let k = (0..im.len())
        .find(|&k| im.parent[k] == 0 && im.seg[k] == 3)
        .unwrap();
    // mirror of local x = −0.02 across x = 0.3
    assert!((im.pos[k] - DVec2::new(0.62, 0.0)).length() < 1e-14);
    let mut im2 = im.clone();
    sb.update_positions(&mut im2, &pos);
    assert_eq!(im2.pos, im.pos);
    // the box plus twice the reach must fit inside the periodic length
    assert_eq!(
        sb.build(&pos, &[1.6, 1.6], &dom),
        Err(BoundaryError::BodyWiderThanPeriod { body: 0, axis: 0 })
    );
    // a body straddling x = 0 gives the images of the same scene shifted
    // inside by 1.0 (wrapped), to round-off of the shift (1e-14); the
    // lattice is offset so that no distance ties with the reach
    let scene = |shift: f64| {
        let s = rect(DVec2::new(-0.2 + shift, -0.5), DVec2::new(0.8 + shift, 0.5));
        let sb =
            SegmentedBoundary::new(vec![(s, BodyState::default())], BetaRule::default()).unwrap();
        let pos: Vec<DVec2> = (0..40)
            .flat_map(|i| (0..20).map(move |j| (i, j)))
            .map(|(i, j)| DVec2::new(0.03 + 0.1 * i as f64, -0.97 + 0.1 * j as f64))
            .filter(|p| {
                !(-0.25..=0.85).contains(&p.x) && !(3.75..4.0).contains(&p.x) || p.y.abs() > 0.55
            })
            .map(|p| dom.wrap(p + DVec2::new(shift, 0.0)))
            .collect();
        let im = sb.build(&pos, &vec![0.35; pos.len()], &dom).unwrap();
        (pos, im)
    };
    let ((p0, a), (p1, b)) = (scene(0.0), scene(1.0));
    assert_eq!(p0.len(), p1.len());
    // at least the first lattice row along each face (4 × 10) has images
    assert!(a.len() >= 40, "{} images", a.len());
    assert_eq!((&a.zone, &a.parent, &a.seg), (&b.zone, &b.parent, &b.seg));
    for (x, y) in a.pos.iter().zip(&b.pos) {
        assert!((dom.min_image(*y - *x) - DVec2::new(1.0, 0.0)).length() < 1e-14);
    }
}

/// An accelerating body: the image pressures continue the linear field
/// `p = −ρ a·x` whose normal gradient is the wall condition
/// `∂p/∂n = −ρ a·n`, at every image (single and double mirrors of the L
/// shape's concave corner), to round-off; a body in steady motion has no
/// offsets.
#[test]
fn accelerating_body_images_continue_the_wall_pressure_gradient() {
    for mut sb in [square(), l_shape()] {
        let pos = lattice(&sb, -0.5, 2.5, DX);
        let rho = vec![1.3; pos.len()];
        let st = BodyState {
            velocity: DVec2::new(0.4, 0.0),
            ..*sb.bodies()[0].state()
        };
        sb.set_states(&[(0, st)]).unwrap();
        let im = sb
            .build(&pos, &vec![REACH; pos.len()], &open_domain(-1.0, 3.0))
            .unwrap();
        assert_eq!(sb.acceleration_offsets(&im, &pos, &rho), None);
        let a = DVec2::new(0.7, -1.9);
        sb.set_states(&[(
            0,
            BodyState {
                acceleration: a,
                ..st
            },
        )])
        .unwrap();
        let off = sb.acceleration_offsets(&im, &pos, &rho).unwrap();
        let field = |x: DVec2| -1.3 * a.dot(x);
        let mut doubles = 0;
        for (k, o) in off.iter().enumerate() {
            let b = im.parent[k] as usize;
            doubles += usize::from(im.reflect[k][1] != NO_SEGMENT);
            let pk = field(pos[b]) + o;
            assert!((pk - field(im.pos[k])).abs() < 1e-13, "image {k}");
        }
        assert!(doubles > 0 || sb.bodies()[0].vertices().len() == 4);
    }
}
