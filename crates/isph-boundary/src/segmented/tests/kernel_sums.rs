use super::*;

#[test]
fn shepard_is_exact_on_aligned_lattices() {
    // the mirrored lattice coincides with the missing lattice points, so every
    // zoned particle sees exactly a bulk neighbourhood: only rounding remains
    let sq = square();
    let pos = lattice(&sq, -1.0, 1.0, DX);
    let (e, bulk, _) = worst_shepard(&sq, &pos, DVec2::new(0.875, 0.875), DX);
    eprintln!(
        "square: S_bulk − 1 = {:.3e}, worst |S − S_bulk| = {e:.3e}",
        bulk - 1.0
    );
    assert!(e < 1e-12, "square: {e}");
    // without the zone filter the corners double count
    let im = sq
        .build(&pos, &vec![REACH; pos.len()], &open_domain(-2.0, 2.0))
        .unwrap();
    let k = KernelWendlandC2;
    let worst_unfiltered = (0..pos.len())
        .filter(|&a| im.zone[a] != NO_SEGMENT)
        .map(|a| {
            let s: f64 = pos
                .iter()
                .chain(&im.pos)
                .map(|q| DX * DX * k.w((pos[a] - *q).length(), H))
                .sum();
            (s - bulk).abs()
        })
        .fold(0.0, f64::max);
    eprintln!("square without the zone filter: worst |S − S_bulk| = {worst_unfiltered:.3e}");
    assert!(worst_unfiltered > 1e-2, "{worst_unfiltered}");

    let l = l_shape();
    let pos = lattice(&l, -0.5, 2.5, DX);
    let (e, _, _) = worst_shepard(&l, &pos, DVec2::new(2.275, 2.275), DX);
    eprintln!("L-shape: worst |S − S_bulk| = {e:.3e}");
    assert!(e < 1e-12, "L: {e}");

    // thin plate (thickness 2 dx < reach 3 dx): fluid behind the plate is hidden
    let plate = SegmentedBoundary::new(
        vec![(
            rect(DVec2::new(-0.5, -0.05), DVec2::new(0.5, 0.05)),
            BodyState::default(),
        )],
        BetaRule::default(),
    )
    .unwrap();
    let pos = lattice(&plate, -1.0, 1.0, DX);
    let (e, _, _) = worst_shepard(&plate, &pos, DVec2::new(0.875, 0.875), DX);
    eprintln!("thin plate: worst |S − S_bulk| = {e:.3e}");
    assert!(e < 1e-12, "plate: {e}");
    let im = plate
        .build(&pos, &vec![REACH; pos.len()], &open_domain(-2.0, 2.0))
        .unwrap();
    let above = pos
        .iter()
        .position(|p| (*p - DVec2::new(0.025, 0.075)).length() < 1e-9)
        .unwrap();
    let below = pos
        .iter()
        .position(|p| (*p - DVec2::new(0.025, -0.075)).length() < 1e-9)
        .unwrap();
    assert_eq!(im.zone[above], 2);
    assert!(!im.keep(above, below, pos[above] - pos[below]));
    assert!(im.keep(above, above, DVec2::ZERO));
}

#[test]
fn shepard_near_a_rotated_square() {
    // not lattice-aligned: images are a reflected lattice, so the kernel sum
    // depends on how the lattice is cut; compare with a single tilted
    // straight wall (WallImage) on the same lattice, which isolates what the
    // corners and zones add
    let (angle, c) = (0.3f64, DVec2::new(0.013, -0.007));
    let s = rect(DVec2::splat(-0.5), DVec2::splat(0.5));
    let sb = SegmentedBoundary::new(
        vec![(
            s,
            BodyState {
                angle,
                ..BodyState::at(c)
            },
        )],
        BetaRule::default(),
    )
    .unwrap();
    let pos = lattice(&sb, -1.2, 1.2, DX);
    let dom = open_domain(-10.0, 10.0);
    let im = sb.build(&pos, &vec![REACH; pos.len()], &dom).unwrap();
    let far = pos
        .iter()
        .position(|p| (*p - DVec2::new(1.075, 1.075)).length() < 1e-9)
        .unwrap();
    let bulk = shepard(&im, &pos, far, DX, H);
    let (mut face, mut corner) = (Vec::new(), Vec::new());
    for a in 0..pos.len() {
        let z = im.zone[a];
        if z == NO_SEGMENT {
            continue;
        }
        let sg = &sb.segments()[z as usize];
        let tau = sg.param(pos[a]);
        let e = shepard(&im, &pos, a, DX, H) - bulk;
        if tau > REACH && tau < sg.len - REACH {
            face.push(e);
        } else {
            corner.push(e);
        }
    }
    // the same lattice against the infinite line of the right face
    let n = DVec2::new(angle.cos(), angle.sin());
    let wall = crate::WallImage::new(
        vec![crate::WallStraight {
            point: c + 0.5 * n,
            normal: n,
            velocity: DVec2::ZERO,
        }],
        BetaRule::default(),
    )
    .unwrap();
    let half: Vec<DVec2> = (0..400 * 400)
        .map(|i| {
            DVec2::new(
                -5.0 + ((i % 400) as f64 + 0.5) * DX,
                -10.0 + ((i / 400) as f64 + 0.5) * DX,
            )
        })
        .filter(|p| (*p - c - 0.5 * n).dot(n) >= 0.0 && (*p - c).length() < 2.0)
        .collect();
    let wim = wall.build(&half, &vec![REACH; half.len()], &dom);
    let k = KernelWendlandC2;
    let mut wall_err = Vec::new();
    for (a, p) in half.iter().enumerate() {
        let d = (*p - c - 0.5 * n).dot(n);
        if d < REACH && (*p - c).length() < 1.0 {
            let s: f64 = half
                .iter()
                .chain(&wim.pos)
                .map(|q| DX * DX * k.w((*p - *q).length(), H))
                .sum();
            wall_err.push(s - bulk);
            let _ = a;
        }
    }
    let stats = |v: &[f64]| {
        let max = v.iter().fold(0.0f64, |m, e| m.max(e.abs()));
        let rms = (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        (max, rms, mean)
    };
    let (f, cr, w) = (stats(&face), stats(&corner), stats(&wall_err));
    eprintln!(
        "rotated square, |S − S_bulk| (max, rms, mean): faces {:.3e} {:.3e} {:.3e} ({} pts), corners {:.3e} {:.3e} {:.3e} ({} pts), tilted straight wall {:.3e} {:.3e} {:.3e} ({} pts)",
        f.0, f.1, f.2, face.len(), cr.0, cr.1, cr.2, corner.len(), w.0, w.1, w.2, wall_err.len()
    );
    // measured: faces 0.227 / rms 0.060, corners 0.224 / 0.060, wall 0.209 /
    // 0.055. Faces are straight-wall mirrors: the same statistics up to
    // sampling (four differently cut stretches of lattice), 20 % margin
    assert!(
        f.0 <= 1.2 * w.0 && f.1 <= 1.2 * w.1,
        "faces {f:?} vs wall {w:?}"
    );
    // corners add no error beyond the cut-lattice noise of a straight wall
    // (same bound), and no bias larger than half the wall's rms scatter
    assert!(
        cr.0 <= 1.2 * w.0 && cr.1 <= 1.2 * w.1,
        "corners {cr:?} vs wall {w:?}"
    );
    assert!(cr.2.abs() <= 0.5 * w.1, "corner bias {cr:?} vs wall {w:?}");
}

#[test]
fn sampled_circle_with_segments_shorter_than_the_support() {
    // 64-gon of radius 0.5: segments 0.049 long, support radius 0.15
    let nv = 64;
    let verts: Vec<DVec2> = (0..nv)
        .map(|i| 0.5 * DVec2::from_angle(2.0 * std::f64::consts::PI * i as f64 / nv as f64))
        .collect();
    let sb = SegmentedBoundary::new(
        vec![(BodyShape { vertices: verts }, BodyState::default())],
        BetaRule::default(),
    )
    .unwrap();
    let pos = lattice(&sb, -1.0, 1.0, DX);
    let dom = open_domain(-2.0, 2.0);
    let im = sb.build(&pos, &vec![REACH; pos.len()], &dom).unwrap();
    let far = pos
        .iter()
        .position(|p| (*p - DVec2::new(0.875, 0.875)).length() < 1e-9)
        .unwrap();
    let bulk = shepard(&im, &pos, far, DX, H);
    let errs: Vec<f64> = (0..pos.len())
        .filter(|&a| im.zone[a] != NO_SEGMENT)
        .map(|a| shepard(&im, &pos, a, DX, H) - bulk)
        .collect();
    let max = errs.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let mean = errs.iter().sum::<f64>() / errs.len() as f64;
    eprintln!(
        "64-gon circle: |S − S_bulk| max {max:.3e} rms {rms:.3e} mean {mean:.3e} ({} pts)",
        errs.len()
    );
    // measured max 0.178, mean 1.2e-3: a cut lattice, like the tilted straight
    // wall of `shepard_near_a_rotated_square` (max 0.209); the bias bound
    // catches images restricted to one segment's shadow (mean −0.040)
    assert!(max < 0.25 && mean.abs() < 0.01, "max {max}, mean {mean}");
    for k in 0..im.len() {
        assert!(
            sb.bodies()[0].contains(im.pos[k]),
            "image {k} outside the body"
        );
    }
}

#[test]
fn notch_with_an_acute_concave_corner() {
    // square with a V notch in its top face: fluid wedge of 67° at (0, 0.2)
    let v = [
        (-0.5, -0.5),
        (0.5, -0.5),
        (0.5, 0.5),
        (0.2, 0.5),
        (0.0, 0.2),
        (-0.2, 0.5),
        (-0.5, 0.5),
    ];
    let shape = BodyShape {
        vertices: v.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
    };
    let sb =
        SegmentedBoundary::new(vec![(shape, BodyState::default())], BetaRule::default()).unwrap();
    assert_eq!(sb.concave[3], [NO_SEGMENT, 4]);
    let pos = lattice(&sb, -1.0, 1.0, DX);
    let im = sb
        .build(&pos, &vec![REACH; pos.len()], &open_domain(-2.0, 2.0))
        .unwrap();
    let far = pos
        .iter()
        .position(|p| (*p - DVec2::new(0.875, 0.875)).length() < 1e-9)
        .unwrap();
    let bulk = shepard(&im, &pos, far, DX, H);
    let (mut notch, mut rest) = (0.0f64, 0.0f64);
    for a in (0..pos.len()).filter(|&a| im.zone[a] != NO_SEGMENT) {
        let e = (shepard(&im, &pos, a, DX, H) - bulk).abs();
        if (pos[a] - DVec2::new(0.0, 0.2)).length() < REACH {
            notch = notch.max(e);
        } else {
            rest = rest.max(e);
        }
    }
    eprintln!("V notch (67° concave): worst |S − S_bulk| within one support of the notch vertex {notch:.3e}, elsewhere {rest:.3e}");
    for k in 0..im.len() {
        assert!(
            sb.bodies()[0].contains(im.pos[k]),
            "image {k} at {:?} outside the body",
            im.pos[k]
        );
    }
    // measured 0.112 at the notch vertex, 0.160 elsewhere (slanted faces cut
    // the lattice): the single and double mirrors tile a non-right concave
    // angle only approximately, yet stay within the cut-lattice noise of a
    // tilted straight wall (0.209, `shepard_near_a_rotated_square`)
    assert!(notch < 0.21 && rest < 0.21, "{notch} {rest}");
}
