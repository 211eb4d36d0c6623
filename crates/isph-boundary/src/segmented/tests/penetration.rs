use super::*;

#[test]
fn reflect_penetrations_puts_particles_back_without_adding_energy() {
    // unit square at (0.5, 0.5) in a large open domain
    let dom = Domain::new(DVec2::new(-2.0, -2.0), DVec2::new(3.0, 3.0), [false, false]).unwrap();
    let shape = BodyShape {
        vertices: vec![
            DVec2::new(-0.5, -0.5),
            DVec2::new(0.5, -0.5),
            DVec2::new(0.5, 0.5),
            DVec2::new(-0.5, 0.5),
        ],
    };
    let sb = SegmentedBoundary::new(
        vec![(shape, BodyState::at(DVec2::new(0.5, 0.5)))],
        BetaRule::default(),
    )
    .unwrap();
    // inside near the top face moving down; inside near the right face
    // moving out; one outside (untouched)
    let mut pos = vec![
        DVec2::new(0.4, 0.97),
        DVec2::new(0.98, 0.3),
        DVec2::new(1.5, 0.5),
    ];
    let mut vel = vec![
        DVec2::new(0.3, -0.2),
        DVec2::new(0.1, 0.0),
        DVec2::new(1.0, 1.0),
    ];
    let r = sb.reflect_penetrations(&mut pos, &mut vel, &dom);
    assert_eq!(r.len(), 2);
    // mirrored across the closest face, to rounding
    assert!(
        (pos[0] - DVec2::new(0.4, 1.03)).length() < 1e-12,
        "{:?}",
        pos[0]
    );
    assert!(
        (pos[1] - DVec2::new(1.02, 0.3)).length() < 1e-12,
        "{:?}",
        pos[1]
    );
    assert!((r[0].depth - 0.03).abs() < 1e-12 && (r[1].depth - 0.02).abs() < 1e-12);
    // inward normal velocity removed, tangential kept; outward kept
    assert_eq!(vel[0], DVec2::new(0.3, 0.0));
    assert_eq!(vel[1], DVec2::new(0.1, 0.0));
    assert_eq!(
        (pos[2], vel[2]),
        (DVec2::new(1.5, 0.5), DVec2::new(1.0, 1.0))
    );
    assert!(sb.check_penetration(&pos, &dom).is_ok());
    // nothing inside: nothing done
    assert!(sb.reflect_penetrations(&mut pos, &mut vel, &dom).is_empty());
}

#[test]
fn penetration_and_bad_input() {
    let sb = square();
    let dom = open_domain(-2.0, 2.0);
    let pos = vec![
        DVec2::new(0.0, -0.6),
        DVec2::new(0.7, 0.7),
        DVec2::new(0.2, 0.49),
        DVec2::new(0.0, 0.0),
    ];
    let want = BoundaryError::BodyPenetration {
        index: 2,
        pos: pos[2],
        body: 0,
    };
    assert_eq!(sb.check_penetration(&pos, &dom), Err(want.clone()));
    assert_eq!(sb.build(&pos, &[0.1; 4], &dom), Err(want));
    assert!(sb.check_penetration(&pos[..2], &dom).is_ok());
    // a particle on the outline is not inside
    assert!(sb.check_penetration(&[DVec2::new(0.5, 0.1)], &dom).is_ok());
    assert!(matches!(
        sb.build(&pos[..2], &[0.1, f64::NAN], &dom),
        Err(BoundaryError::BadReach { index: 1, .. })
    ));
    assert!(matches!(
        sb.build(&pos[..2], &[0.1], &dom),
        Err(BoundaryError::BadReach { .. })
    ));

    let mk = |v: &[(f64, f64)]| BodyShape {
        vertices: v.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
    };
    let new =
        |s: BodyShape| SegmentedBoundary::new(vec![(s, BodyState::default())], BetaRule::default());
    let bad = |r: Result<SegmentedBoundary, BoundaryError>| {
        matches!(r, Err(BoundaryError::BadPolygon { body: 0, .. }))
    };
    assert!(bad(new(mk(&[(0.0, 0.0), (1.0, 0.0)]))), "two vertices");
    assert!(
        bad(new(mk(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 0.0)]))),
        "repeated first vertex"
    );
    assert!(
        bad(new(mk(&[(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]))),
        "bow tie"
    );
    assert!(
        bad(new(mk(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]))),
        "zero area"
    );
    assert!(
        bad(new(mk(&[(0.0, 0.0), (f64::NAN, 0.0), (1.0, 1.0)]))),
        "NaN"
    );
    let sq = mk(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]);
    let nan = BodyState {
        omega: f64::NAN,
        ..BodyState::default()
    };
    assert_eq!(
        SegmentedBoundary::new(vec![(sq.clone(), nan)], BetaRule::default()),
        Err(BoundaryError::NonFinitePose { body: 0 })
    );
    assert_eq!(
        SegmentedBoundary::new(
            vec![(sq.clone(), BodyState::default())],
            BetaRule::MorrisMin { beta_max: 0.5 }
        ),
        Err(BoundaryError::BadBeta(0.5))
    );
    let mut ok = new(sq.clone()).unwrap();
    assert_eq!(
        ok.set_pose(1, DVec2::ZERO, 0.0),
        Err(BoundaryError::UnknownBody { body: 1, n: 1 })
    );
    assert_eq!(
        ok.set_pose(0, DVec2::ZERO, f64::INFINITY),
        Err(BoundaryError::NonFinitePose { body: 0 })
    );
    // clockwise input is reversed: outward normals either way
    let cw = new(mk(&[(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)])).unwrap();
    let ccw = new(sq).unwrap();
    for sb in [cw, ccw] {
        for s in sb.segments() {
            assert!(
                s.signed_distance(DVec2::splat(0.5)) < 0.0,
                "normal points out of the body"
            );
        }
    }
}
