//! Unit tests of the segmented boundary, by concern; the shared fixtures
//! (bodies, lattices, brute-force kernel sums) are here.

mod forces;
mod images;
mod kernel_sums;
mod penetration;
mod ppe;
mod shapes;
mod surface;
mod zones;

use super::*;
use isph_kernels::{Kernel, KernelWendlandC2};

const DX: f64 = 0.05;
const H: f64 = 1.5 * DX;
const REACH: f64 = 2.0 * H;

fn rect(lo: DVec2, hi: DVec2) -> BodyShape {
    BodyShape {
        vertices: vec![lo, DVec2::new(hi.x, lo.y), hi, DVec2::new(lo.x, hi.y)],
    }
}

fn square() -> SegmentedBoundary {
    let s = rect(DVec2::splat(-0.5), DVec2::splat(0.5));
    SegmentedBoundary::new(vec![(s, BodyState::default())], BetaRule::default()).unwrap()
}

/// L-shape: concave vertex at (1, 1) between segment 2 (top of the foot,
/// normal +y) and segment 3 (right face of the stem, normal +x).
fn l_shape() -> SegmentedBoundary {
    let v = [
        (0.0, 0.0),
        (2.0, 0.0),
        (2.0, 1.0),
        (1.0, 1.0),
        (1.0, 2.0),
        (0.0, 2.0),
    ];
    let s = BodyShape {
        vertices: v.iter().map(|&(x, y)| DVec2::new(x, y)).collect(),
    };
    SegmentedBoundary::new(vec![(s, BodyState::default())], BetaRule::default()).unwrap()
}

fn open_domain(lo: f64, hi: f64) -> Domain {
    Domain::new(DVec2::splat(lo), DVec2::splat(hi), [false, false]).unwrap()
}

/// Lattice `(i + 1/2) dx` over `[lo, hi]²`, without the points inside `sb`.
fn lattice(sb: &SegmentedBoundary, lo: f64, hi: f64, dx: f64) -> Vec<DVec2> {
    let n = ((hi - lo) / dx).round() as i64;
    let mut v = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let p = DVec2::new(lo + (i as f64 + 0.5) * dx, lo + (j as f64 + 0.5) * dx);
            if !sb.bodies().iter().any(|b| b.contains(p)) {
                v.push(p);
            }
        }
    }
    v
}

/// Sources seen by target `a` (fluid then images, filtered), brute force.
fn visible(im: &SegmentedImages, pos: &[DVec2], a: usize, reach: f64) -> Vec<(usize, DVec2)> {
    let src = pos.iter().chain(&im.pos);
    src.enumerate()
        .filter_map(|(j, &q)| {
            let r = pos[a] - q;
            (r.length() < reach && im.keep(a, j, r)).then_some((j, r))
        })
        .collect()
}

fn shepard(im: &SegmentedImages, pos: &[DVec2], a: usize, dx: f64, h: f64) -> f64 {
    let k = KernelWendlandC2;
    visible(im, pos, a, 2.0 * h)
        .iter()
        .map(|&(_, r)| dx * dx * k.w(r.length(), h))
        .sum()
}

/// Worst |S − S_bulk| over the zoned targets, and S_bulk.
fn worst_shepard(sb: &SegmentedBoundary, pos: &[DVec2], far: DVec2, dx: f64) -> (f64, f64, u32) {
    let h = 1.5 * dx;
    let im = sb
        .build(pos, &vec![2.0 * h; pos.len()], &open_domain(-10.0, 10.0))
        .unwrap();
    let ib = pos.iter().position(|p| (*p - far).length() < 1e-9).unwrap();
    let bulk = shepard(&im, pos, ib, dx, h);
    let mut worst = (0.0f64, 0u32);
    for a in 0..pos.len() {
        if im.zone[a] != NO_SEGMENT {
            let e = (shepard(&im, pos, a, dx, h) - bulk).abs();
            if e > worst.0 {
                worst = (e, a as u32);
            }
        }
    }
    (worst.0, bulk, worst.1)
}
