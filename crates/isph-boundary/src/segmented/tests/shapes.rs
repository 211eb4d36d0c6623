//! Tessellated outlines against exact geometry, and the zones and images
//! around them (circle, ellipse, NACA0012, thin plate).

use super::*;
use crate::segmented::shapes::{self, polygon_area, polygon_perimeter, ShapeError};
use std::f64::consts::PI;

/// Observed order between two (segment length, error) pairs.
fn order(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.1 / b.1).ln() / (a.0 / b.0).ln()
}

/// Mean segment length of a closed polygon.
fn seg_len(v: &[DVec2]) -> f64 {
    polygon_perimeter(v) / v.len() as f64
}

/// Exact perimeter of an ellipse by the Gauss–Kummer series
/// `π(a+b) Σ C(½, k)² hᵏ`, `h = ((a−b)/(a+b))²` (terms to 1e-17).
fn ellipse_perimeter(a: f64, b: f64) -> f64 {
    let h = ((a - b) / (a + b)).powi(2);
    let (mut sum, mut c, mut hk) = (1.0, 1.0, 1.0);
    for k in 1..200 {
        // C(½, k) = C(½, k−1) (½ − k + 1)/k
        c *= (0.5 - (k as f64 - 1.0)) / k as f64;
        hk *= h;
        let t = c * c * hk;
        sum += t;
        if t < 1e-17 {
            break;
        }
    }
    PI * (a + b) * sum
}

/// (ℓ, area error, perimeter error) of `outline(dx)` against the exact values.
fn errors(
    dxs: &[f64],
    outline: impl Fn(f64) -> Vec<DVec2>,
    area: f64,
    perimeter: f64,
) -> Vec<(f64, f64, f64)> {
    dxs.iter()
        .map(|&dx| {
            let v = outline(dx);
            (
                seg_len(&v),
                (polygon_area(&v) - area).abs() / area,
                (polygon_perimeter(&v) - perimeter).abs() / perimeter,
            )
        })
        .collect()
}

fn print_orders(name: &str, e: &[(f64, f64, f64)]) -> (f64, f64) {
    let mut last = (0.0, 0.0);
    for (k, r) in e.iter().enumerate() {
        let (oa, op) = if k == 0 {
            (f64::NAN, f64::NAN)
        } else {
            let p = e[k - 1];
            (order((p.0, p.1), (r.0, r.1)), order((p.0, p.2), (r.0, r.2)))
        };
        println!(
            "{name}: ℓ = {:.4e}  area err {:.3e} (order {oa:.2})  perimeter err {:.3e} (order {op:.2})",
            r.0, r.1, r.2
        );
        last = (oa, op);
    }
    last
}

#[test]
fn circle_area_and_perimeter_converge_at_second_order() {
    let r = 1.0;
    let dxs = [0.2, 0.1, 0.05, 0.025, 0.0125];
    let e = errors(
        &dxs,
        |dx| shapes::circle(r, dx).unwrap(),
        PI * r * r,
        2.0 * PI * r,
    );
    let (oa, op) = print_orders("circle", &e);
    // inscribed regular polygon: both errors are (2π/n)²/6 and (2π/n)²/24 to
    // leading order, exactly second order in ℓ (1 % slack for the next term)
    assert!(
        (oa - 2.0).abs() < 0.02 && (op - 2.0).abs() < 0.02,
        "{oa} {op}"
    );
    // the rule: n = ⌈2πr/Δx⌉ rounded up to a multiple of 4, segments ≤ Δx
    for &dx in &dxs {
        let v = shapes::circle(r, dx).unwrap();
        assert_eq!(v.len() % 4, 0);
        assert!(seg_len(&v) <= dx && v.len() >= (2.0 * PI * r / dx).ceil() as usize);
        // front and back points are vertices
        assert!(v
            .iter()
            .any(|p| (*p - DVec2::new(-r, 0.0)).length() < 1e-14));
        assert!(v.iter().any(|p| (*p - DVec2::new(r, 0.0)).length() < 1e-14));
    }
}

#[test]
fn ellipse_area_and_perimeter_converge_at_second_order_with_equal_arcs() {
    let (a, b) = (2.0, 1.0);
    let p_exact = ellipse_perimeter(a, b);
    // Ramanujan's second approximation is within 1e-9 here (h = 1/9)
    let h = ((a - b) / (a + b)).powi(2);
    let ram = PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()));
    assert!((ram - p_exact).abs() / p_exact < 1e-9, "{ram} {p_exact}");
    let dxs = [0.4, 0.2, 0.1, 0.05, 0.025];
    let e = errors(
        &dxs,
        |dx| shapes::ellipse(a, b, dx).unwrap(),
        PI * a * b,
        p_exact,
    );
    let (oa, op) = print_orders("ellipse", &e);
    // inscribed polygon with vertices on the curve: errors O(ℓ²κ); the
    // finest pair is in the asymptotic range to 2 %
    assert!(
        (oa - 2.0).abs() < 0.05 && (op - 2.0).abs() < 0.05,
        "{oa} {op}"
    );
    for &dx in &dxs {
        let v = shapes::ellipse(a, b, dx).unwrap();
        // equal arcs: chords differ by O(ℓ²κ²) only (here ≤ (ℓκ)²/24 < 1 %)
        let lens: Vec<f64> = (0..v.len())
            .map(|i| (v[(i + 1) % v.len()] - v[i]).length())
            .collect();
        let (lo, hi) = lens
            .iter()
            .fold((f64::MAX, 0.0f64), |(l, u), &x| (l.min(x), u.max(x)));
        let kappa_max = a / (b * b);
        assert!(
            hi / lo - 1.0 < (hi * kappa_max).powi(2) / 12.0 + 1e-6,
            "dx {dx}: {lo} {hi}"
        );
        assert!(hi <= dx * (1.0 + 1e-9), "segments ≤ Δx: {hi} vs {dx}");
        // all four extreme points are vertices
        for e in [(a, 0.0), (0.0, b), (-a, 0.0), (0.0, -b)] {
            assert!(v
                .iter()
                .any(|p| (*p - DVec2::new(e.0, e.1)).length() < 1e-14));
        }
    }
}

/// Exact area of the closed-trailing-edge NACA 00TT section per unit chord²:
/// `2 ∫₀¹ y_t dξ = 10 t (0.2969·2/3 − 0.1260/2 − 0.3516/3 + 0.2843/4 − 0.1036/5)
/// = 0.680883 t` (0.0817060 for t = 0.12; the open-trailing-edge
/// coefficient −0.1015 would give 0.0822100).
fn naca00_area(t: f64) -> f64 {
    10.0 * t * (0.2969 * 2.0 / 3.0 - 0.1260 / 2.0 - 0.3516 / 3.0 + 0.2843 / 4.0 - 0.1036 / 5.0)
}

/// Lowest and highest crossing of a polygon with the vertical line x.
fn crossings_at(v: &[DVec2], x: f64) -> (f64, f64) {
    let n = v.len();
    (0..n)
        .filter_map(|i| {
            let (a, b) = (v[i], v[(i + 1) % n]);
            ((a.x - x) * (b.x - x) <= 0.0 && a.x != b.x)
                .then(|| a.y + (x - a.x) * (b.y - a.y) / (b.x - a.x))
        })
        .fold((f64::MAX, f64::MIN), |(lo, hi), y| (lo.min(y), hi.max(y)))
}

/// Thickness of a polygon along the vertical line x.
fn thickness_at(v: &[DVec2], x: f64) -> f64 {
    let (lo, hi) = crossings_at(v, x);
    hi - lo
}

#[test]
fn naca0012_thickness_area_and_trailing_edge() {
    let c = 2.0;
    assert!((naca00_area(0.12) - 0.081_706).abs() < 1e-6);
    // exact section: maximum thickness 0.12 c at ξ ≈ 0.30 (grid of 1e-4 c)
    let (xi_max, y_max) = (0..=10_000)
        .map(|k| {
            let xi = k as f64 * 1e-4;
            (xi, shapes::naca4_half_thickness(0.12, xi))
        })
        .fold((0.0, 0.0), |b, p| if p.1 > b.1 { p } else { b });
    println!(
        "NACA0012 exact: max thickness {:.6} c at ξ = {xi_max:.4}",
        2.0 * y_max
    );
    // the closed-TE coefficient moves the maximum by < 1e-5 c from 0.12 c
    assert!((2.0 * y_max - 0.12).abs() < 2e-5 && (xi_max - 0.30).abs() < 0.01);
    let dxs = [c / 25.0, c / 50.0, c / 100.0, c / 200.0, c / 400.0];
    let area = naca00_area(0.12) * c * c;
    let mut e = Vec::new();
    for &dx in &dxs {
        let v = shapes::naca4("0012", c, dx).unwrap();
        // sharp trailing edge: vertex 0 at (3c/4, 0); leading edge at (−c/4, 0)
        assert!((v[0] - DVec2::new(0.75 * c, 0.0)).length() < 1e-14 * c);
        assert!(v
            .iter()
            .any(|p| (*p - DVec2::new(-0.25 * c, 0.0)).length() < 1e-12 * c));
        // symmetric section: the lower surface mirrors the upper
        let n = v.len();
        for k in 1..n {
            assert!((v[n - k] - DVec2::new(v[k].x, -v[k].y)).length() < 1e-9 * c);
        }
        assert!(seg_len(&v) <= dx, "segments ≤ Δx");
        // shape validated as a simple polygon, counter-clockwise
        assert!(polygon_area(&v) > 0.0);
        crate::validate_outline(&v).unwrap();
        e.push((seg_len(&v), (polygon_area(&v) - area).abs() / area, 0.0));
        if dx == c / 200.0 {
            let t = thickness_at(&v, (0.30 - 0.25) * c) / c;
            println!("NACA0012 at c/Δx = 200: thickness at 0.30 c = {t:.6} c");
            // chord undercut ≤ ℓ²κ/8 with ℓ = c/200, κ ≈ 1/c there: 3e-6
            assert!((t - 0.120_007).abs() < 1e-5, "{t}");
        }
    }
    let mut last = 0.0;
    for k in 1..e.len() {
        last = order((e[k - 1].0, e[k - 1].1), (e[k].0, e[k].1));
        println!(
            "NACA0012: ℓ/c = {:.4e} area err {:.3e} order {last:.2}",
            e[k].0 / c,
            e[k].1
        );
    }
    // second order once the leading-edge radius (0.0158 c) is resolved
    assert!((last - 2.0).abs() < 0.15, "{last}");
    assert!(e[e.len() - 1].1 < 1e-4);
}

#[test]
fn cambered_naca_is_a_simple_polygon_and_codes_are_checked() {
    let v = shapes::naca4("2412", 1.0, 0.01).unwrap();
    crate::validate_outline(&v).unwrap();
    // camber: the outline's mean height at 0.4 c is the camber 0.02 c
    let (lo, hi) = crossings_at(&v, 0.4 - 0.25);
    let mid = 0.5 * (lo + hi);
    // thickness applied normal to a camber line of slope 0 at x = p: the
    // mid point is the camber to the chord undercut (1e-4 c)
    assert!((mid - 0.02).abs() < 2e-4, "{mid}");
    for (code, reason) in [
        ("012", "four digits"),
        ("00121", "four digits"),
        ("00a2", "four digits"),
        ("2400", "zero thickness"),
        ("2012", "position of maximum camber"),
    ] {
        let e = shapes::naca4(code, 1.0, 0.01).unwrap_err();
        assert!(matches!(e, ShapeError::BadNaca { .. }), "{code}");
        assert!(e.to_string().contains(reason), "{code}: {e}");
    }
    assert!(matches!(
        shapes::naca4("0012", -1.0, 0.01),
        Err(ShapeError::BadSize { what: "chord", .. })
    ));
    assert!(matches!(
        shapes::circle(1.0, 0.0),
        Err(ShapeError::BadSpacing(_))
    ));
    assert!(matches!(
        shapes::circle(1e9, 1e-3),
        Err(ShapeError::TooManySegments { .. })
    ));
    assert!(matches!(
        shapes::ellipse(f64::NAN, 1.0, 0.1),
        Err(ShapeError::BadSize { .. })
    ));
}

#[test]
fn self_intersecting_and_degenerate_outlines_are_refused() {
    let p = |v: &[(f64, f64)]| v.iter().map(|&(x, y)| DVec2::new(x, y)).collect::<Vec<_>>();
    let bow = p(&[(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)]);
    let e = crate::validate_outline(&bow).unwrap_err().to_string();
    assert!(e.contains("segments 0 and 2 intersect"), "{e}");
    // a star drawn with crossing strokes (pentagram), many crossings: the
    // first pair (lowest ids) is reported, as an all-pairs scan would
    let star: Vec<DVec2> = (0..5)
        .map(|k| {
            let th = 2.0 * PI * (2 * k) as f64 / 5.0;
            DVec2::new(th.cos(), th.sin())
        })
        .collect();
    let e = crate::validate_outline(&star).unwrap_err().to_string();
    assert!(e.contains("segments 0 and 2 intersect"), "{e}");
    // touching a non-adjacent segment counts as crossing
    let touch = p(&[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (1.0, 0.0), (0.0, 2.0)]);
    assert!(crate::validate_outline(&touch).is_err());
    assert!(crate::validate_outline(&p(&[(0.0, 0.0), (1.0, 0.0)])).is_err());
    assert!(crate::validate_outline(&p(&[(0.0, 0.0), (1.0, f64::INFINITY), (0.0, 1.0)])).is_err());
    assert!(crate::validate_outline(&p(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)])).is_err());
    // a clockwise outline comes back counter-clockwise
    let cw = p(&[(0.0, 0.0), (0.0, 1.0), (1.0, 1.0), (1.0, 0.0)]);
    assert!(polygon_area(&crate::validate_outline(&cw).unwrap()) > 0.0);
    // a large valid outline (circle of 8 000 segments) passes quickly
    let big = shapes::circle(1.0, 2.0 * PI / 8000.0).unwrap();
    assert_eq!(crate::validate_outline(&big).unwrap().len(), 8000);
}

/// Every lattice particle within the reach of the outline has exactly one
/// zone, a segment at its least distance; the others have none.
fn check_zones(outline: Vec<DVec2>, angle: f64, dx: f64) -> usize {
    let st = BodyState {
        angle,
        ..BodyState::at(DVec2::new(0.013, -0.007))
    };
    let sb = SegmentedBoundary::new(
        vec![(BodyShape { vertices: outline }, st)],
        BetaRule::default(),
    )
    .unwrap();
    let pos = lattice(&sb, -1.5, 1.5, dx);
    let reach = 3.0 * dx;
    let im = sb
        .build(&pos, &vec![reach; pos.len()], &open_domain(-10.0, 10.0))
        .unwrap();
    let mut zoned = 0;
    for (a, &p) in pos.iter().enumerate() {
        let d = sb
            .segments()
            .iter()
            .map(|s| s.distance(p))
            .fold(f64::MAX, f64::min);
        let z = im.zone[a];
        if d < reach {
            assert_ne!(z, NO_SEGMENT, "{p:?} at {d} has no zone");
            let dz = sb.segments()[z as usize].distance(p);
            assert!(
                dz <= d * (1.0 + 1e-12) + 1e-15,
                "{p:?}: zone at {dz}, nearest {d}"
            );
            zoned += 1;
        } else {
            assert_eq!(z, NO_SEGMENT, "{p:?} at {d} is zoned");
        }
    }
    zoned
}

#[test]
fn every_particle_near_a_circle_naca_or_plate_has_one_zone() {
    let dx = 0.02;
    let reach = 3.0 * dx;
    for (name, v, angle) in [
        ("circle", shapes::circle(0.5, dx).unwrap(), 0.0),
        ("ellipse", shapes::ellipse(0.8, 0.3, dx).unwrap(), 0.4),
        // aerofoil at an angle of attack of 8°: sharp trailing edge, small
        // leading-edge radius (0.0158 c ≈ 0.8 Δx)
        (
            "NACA0012",
            shapes::naca4("0012", 1.0, dx).unwrap(),
            -8f64.to_radians(),
        ),
        (
            "plate 1.5 Δx",
            shapes::rectangle(1.0, 1.5 * dx).unwrap(),
            0.0,
        ),
    ] {
        // the band within `reach` of a convex outline has area P r + π r²
        // (Steiner); one lattice particle per dx² (lattice-counting noise
        // along the outline ≲ 10 %)
        let band = (polygon_perimeter(&v) * reach + PI * reach * reach) / (dx * dx);
        let n = check_zones(v, angle, dx) as f64;
        println!("{name}: {n} zoned particles, band {band:.0}");
        assert!((n / band - 1.0).abs() < 0.1, "{name}: {n} vs {band}");
    }
}

#[test]
fn fluid_on_one_side_of_a_thin_plate_sees_nothing_of_the_other_side() {
    // plate 1.5 Δx thick, thinner than the support 3 Δx: without the zones
    // the two sides' supports overlap across it
    let (dx, len) = (DX, 1.0);
    let t = 1.5 * dx;
    let plate = BodyShape {
        vertices: shapes::rectangle(len, t).unwrap(),
    };
    let sb =
        SegmentedBoundary::new(vec![(plate, BodyState::default())], BetaRule::default()).unwrap();
    // rows half a spacing off each face: 2.5 Δx apart across the plate
    let pos: Vec<DVec2> = (0..40)
        .flat_map(|i| {
            (0..16).flat_map(move |j| {
                let (x, y) = (
                    -1.0 + (i as f64 + 0.5) * dx,
                    0.5 * t + (j as f64 + 0.5) * dx,
                );
                [DVec2::new(x, y), DVec2::new(x, -y)]
            })
        })
        .collect();
    let im = sb
        .build(&pos, &vec![REACH; pos.len()], &open_domain(-10.0, 10.0))
        .unwrap();
    let (top, bottom) = (0.5 * t, -0.5 * t);
    let (mut crossing_raw, mut images, mut round_the_end) = (0, 0, 0);
    for (a, &p) in pos.iter().enumerate() {
        if p.x.abs() >= 0.5 * len || im.zone[a] == NO_SEGMENT {
            continue;
        }
        let above = p.y > top;
        // the unfiltered supports reach across the plate
        crossing_raw += pos
            .iter()
            .filter(|q| (p - **q).length() < REACH && (q.y > top) != above && q.x.abs() < 0.5 * len)
            .count();
        for (j, _) in visible(&im, &pos, a, REACH) {
            if j >= pos.len() {
                // an image: its parent is on the target's side
                let parent = pos[im.parent[j - pos.len()] as usize];
                assert!(
                    if above {
                        parent.y > top
                    } else {
                        parent.y < bottom
                    },
                    "{p:?} (zone {}) sees an image of fluid at {parent:?} across the plate",
                    im.zone[a]
                );
                images += 1;
                continue;
            }
            // a real particle across the plate is hidden where its foot is on
            // the face (the shadow); only round the plate's ends it is seen
            let q = pos[j];
            if if above { q.y < bottom } else { q.y > top } {
                assert!(q.x.abs() > 0.5 * len, "{p:?} sees {q:?} through the plate");
                round_the_end += 1;
            }
        }
    }
    println!("thin plate: {images} images checked, {round_the_end} pairs round the ends");
    assert!(
        crossing_raw > 100,
        "the test needs supports overlapping the plate: {crossing_raw}"
    );
    assert!(images > 500, "{images}");
}
