use super::*;

#[test]
fn zones_of_a_square_are_the_bisector_partition() {
    let sb = square();
    // segments: 0 bottom, 1 right, 2 top, 3 left (counter-clockwise from (−½, −½))
    assert_eq!(sb.assign(DVec2::new(0.0, -0.6), 0.2), 0);
    assert_eq!(sb.assign(DVec2::new(0.6, 0.0), 0.2), 1);
    // corner wedge: further beyond the right face than below the bottom → right
    assert_eq!(sb.assign(DVec2::new(0.6, -0.55), 0.2), 1);
    assert_eq!(sb.assign(DVec2::new(0.55, -0.6), 0.2), 0);
    // on the bisectors: lower segment id
    assert_eq!(sb.assign(DVec2::new(0.6, -0.6), 0.2), 0);
    assert_eq!(sb.assign(DVec2::new(-0.6, -0.6), 0.2), 0);
    assert_eq!(sb.assign(DVec2::new(0.6, 0.6), 0.2), 1);
    assert_eq!(sb.assign(DVec2::new(0.0, -0.8), 0.2), NO_SEGMENT);
    // a convex polygon's bisector partition is argmax of the signed distances
    let mut n = 0;
    for j in 0..161 {
        for i in 0..161 {
            let p = DVec2::new(-0.8 + i as f64 * 0.01 + 1e-4, -0.8 + j as f64 * 0.01 + 3e-4);
            if sb.bodies()[0].contains(p) {
                continue;
            }
            let d = sb
                .segments()
                .iter()
                .map(|s| s.distance(p))
                .fold(f64::MAX, f64::min);
            let z = sb.assign(p, 0.2);
            if d >= 0.2 {
                assert_eq!(z, NO_SEGMENT, "{p:?}");
                continue;
            }
            let best = (0..4u32)
                .max_by(|&x, &y| {
                    let (a, b) = (&sb.segments()[x as usize], &sb.segments()[y as usize]);
                    a.signed_distance(p).total_cmp(&b.signed_distance(p))
                })
                .unwrap();
            assert_eq!(z, best, "{p:?}");
            n += 1;
        }
    }
    assert!(n > 5000, "ring sampled: {n}");
}

#[test]
fn zones_of_an_l_shape_split_the_concave_corner_by_its_bisector() {
    let sb = l_shape();
    assert_eq!(sb.concave[2], [NO_SEGMENT, 3]);
    assert_eq!(sb.concave[3], [2, NO_SEGMENT]);
    for s in [0, 1, 4, 5] {
        assert_eq!(sb.concave[s], [NO_SEGMENT; 2], "segment {s}");
    }
    assert_eq!(sb.assign(DVec2::new(1.2, 1.1), 0.3), 2);
    assert_eq!(sb.assign(DVec2::new(1.1, 1.2), 0.3), 3);
    // on the bisector: lower id
    assert_eq!(sb.assign(DVec2::new(1.15, 1.15), 0.3), 2);
    // every point within reach gets one zone; in the wedge it is the nearer face
    for j in 0..60 {
        for i in 0..60 {
            let p = DVec2::new(1.0 + 0.005 * i as f64 + 1e-4, 1.0 + 0.005 * j as f64 + 7e-4);
            let (d2, d3) = (p.y - 1.0, p.x - 1.0);
            let z = sb.assign(p, 0.3);
            if d2.min(d3) >= 0.3 {
                assert_eq!(z, NO_SEGMENT);
            } else {
                assert_eq!(z, if d2 < d3 { 2 } else { 3 }, "{p:?}");
            }
        }
    }
    // and around the whole outline every point closer than the reach is zoned
    let pos = lattice(&sb, -0.5, 2.5, 0.02);
    let im = sb
        .build(&pos, &vec![0.1; pos.len()], &open_domain(-1.0, 3.0))
        .unwrap();
    for (a, p) in pos.iter().enumerate() {
        let d = sb
            .segments()
            .iter()
            .map(|s| s.distance(*p))
            .fold(f64::MAX, f64::min);
        assert_eq!(im.zone[a] != NO_SEGMENT, d < 0.1, "{p:?}");
        if im.zone[a] != NO_SEGMENT {
            let s = &sb.segments()[im.zone[a] as usize];
            assert_eq!(s.distance(*p), d, "zone is a nearest segment at {p:?}");
        }
    }
}

#[test]
fn csr_helpers_and_position_update() {
    let sb = square();
    let pos = lattice(&sb, -1.0, 1.0, DX);
    let dom = open_domain(-2.0, 2.0);
    let mut im = sb.build(&pos, &vec![REACH; pos.len()], &dom).unwrap();
    // brute-force CSR over fluid + images, every fluid particle a target
    let all: Vec<DVec2> = pos.iter().chain(&im.pos).copied().collect();
    let (mut offsets, mut index, mut r_ab, mut grad, mut morris) =
        (vec![0], vec![], vec![], vec![], vec![]);
    let k = KernelWendlandC2;
    for pa in &pos {
        for (j, q) in all.iter().enumerate() {
            let r = *pa - *q;
            if r.length() < REACH {
                index.push(j as u32);
                r_ab.push(r);
                grad.push(k.grad(r, r.length(), H));
                morris.push(j as f64);
            }
        }
        offsets.push(index.len());
    }
    let mask = im.pair_mask(&offsets, &index, &r_ab);
    let (mut kept_images, mut dropped_images) = (0, 0);
    for a in 0..pos.len() {
        for p in offsets[a]..offsets[a + 1] {
            let src = index[p] as usize;
            assert_eq!(mask[p], im.keep(a, src, r_ab[p]));
            if src >= pos.len() {
                assert_eq!(mask[p], im.zone[a] == im.seg[src - pos.len()]);
                kept_images += mask[p] as usize;
                dropped_images += !mask[p] as usize;
            } else {
                // thick body: no real particle is ever hidden
                assert!(mask[p]);
            }
        }
    }
    assert!(
        kept_images > 0 && dropped_images > 0,
        "{kept_images} {dropped_images}"
    );
    let pairs = image_pairs_from_csr(pos.len(), &offsets, &index, &grad, &morris);
    let n_img = index.iter().filter(|&&j| j as usize >= pos.len()).count();
    assert_eq!(pairs.len(), n_img);
    for pr in &pairs {
        assert_eq!(
            pr.morris as usize,
            pos.len() + pr.image as usize,
            "pair carries its own terms"
        );
    }
    // moved parents: same image set, mirrored anew
    let moved: Vec<DVec2> = pos.iter().map(|p| *p + DVec2::new(1e-3, -2e-3)).collect();
    sb.update_positions(&mut im, &moved);
    for kk in 0..im.len() {
        let s = &sb.segments()[im.reflect[kk][0] as usize];
        assert!((im.pos[kk] - s.mirror(moved[im.parent[kk] as usize])).length() < 1e-14);
    }
}
