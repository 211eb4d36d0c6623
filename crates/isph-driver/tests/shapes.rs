//! Bodies of any shape through the driver: an outline file named relative to
//! the case file, tessellation at the case's Δx, and the zone of every
//! particle as the snapshots write it.
mod scratch;
use isph_driver::config::{Case, ShapeConfig};
use isph_driver::Simulation;
use isph_kernels::Kernel;
use std::path::PathBuf;

const TG: &str = include_str!("../../../cases/taylor_green/case.ron");

fn scratch(name: &str) -> PathBuf {
    scratch::dir("shapes", name)
}

/// The Taylor–Green box (periodic, resolution 50) with `bodies` (RON).
fn with_bodies(bodies: &str) -> String {
    assert!(TG.contains("initial: TaylorGreen,"));
    TG.replace(
        "initial: TaylorGreen,",
        &format!("initial: TaylorGreen,\n    bodies: [{bodies}],"),
    )
}

#[test]
fn outline_file_is_read_relative_to_the_case_file() {
    let dir = scratch("outline");
    std::fs::create_dir_all(dir.join("geo")).unwrap();
    // a square written clockwise with a header comment and the first point
    // repeated at the end (both accepted)
    std::fs::write(
        dir.join("geo/square.csv"),
        "# x, y\n-0.1,-0.1\n-0.1, 0.1\n0.1,0.1\n\n0.1,-0.1\n-0.1,-0.1\n",
    )
    .unwrap();
    let case_file = dir.join("case.ron");
    std::fs::write(
        &case_file,
        with_bodies("(shape: Outline(\"geo/square.csv\"), centre: (0.5, 0.5))"),
    )
    .unwrap();
    let case = Case::load(&case_file, &[]).unwrap();
    let ShapeConfig::Outline(path) = &case.bodies[0].shape else {
        panic!("{:?}", case.bodies[0].shape)
    };
    // recorded absolute, so a resumed run finds it from anywhere
    assert!(std::path::Path::new(path).is_absolute(), "{path}");
    let v = case.bodies[0].shape.vertices(case.dx()).unwrap();
    let square = ShapeConfig::Square(0.2).vertices(case.dx()).unwrap();
    assert_eq!(v.len(), 4);
    // the same polygon as Square(0.2), counter-clockwise
    let area: f64 = (0..4).map(|i| v[i].perp_dot(v[(i + 1) % 4])).sum::<f64>() * 0.5;
    assert!((area - 0.04).abs() < 1e-15, "{area}");
    for p in &square {
        assert!(v.iter().any(|q| (*q - *p).length() < 1e-15), "{p:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn curved_bodies_are_tessellated_at_the_case_spacing_and_zoned() {
    // an ellipse and a NACA0012 at 10° incidence in one box, Δx = 1/50
    let text = with_bodies(
        "(shape: Ellipse(0.12, 0.06), centre: (0.3, 0.5), angle: 0.3), \
         (shape: Naca4(\"0012\", 0.3), centre: (0.7, 0.5), angle: -0.1745)",
    );
    let case = Case::from_ron(&text, "case.ron").unwrap();
    case.validate("case.ron").unwrap();
    let dx = case.dx();
    for b in &case.bodies {
        let v = b.shape.vertices(dx).unwrap();
        let n = v.len();
        let longest = (0..n)
            .map(|i| (v[(i + 1) % n] - v[i]).length())
            .fold(0.0, f64::max);
        // segments of about Δx: none longer (equal arcs of ≤ Δx; chords are shorter)
        assert!(longest <= dx && longest > 0.8 * dx, "{longest} vs {dx}");
    }
    // at resolution 8 the same ellipse has fewer segments
    let mut coarse = case.clone();
    coarse.resolution = 8;
    assert!(
        coarse.bodies[0].shape.vertices(coarse.dx()).unwrap().len()
            < case.bodies[0].shape.vertices(dx).unwrap().len()
    );
    let sim = Simulation::new(case).unwrap();
    let zone = sim.body_zones().unwrap().unwrap();
    let ps = sim.particles();
    assert_eq!(zone.len(), sim.all_particles().len());
    let sb = sim.bodies().unwrap();
    let reach = sim.kernel().support(ps.h[0]);
    let mut per_body = [0usize; 2];
    for (i, &z) in zone.iter().enumerate() {
        let d = sb
            .segments()
            .iter()
            .map(|s| s.distance(ps.pos[i]))
            .fold(f64::MAX, f64::min);
        if d < reach {
            assert!(z >= 0, "particle {i} at {d} from a body has no zone");
            per_body[sb.segments()[z as usize].body as usize] += 1;
        } else {
            assert_eq!(z, -1, "particle {i} at {d} is zoned");
        }
    }
    assert!(per_body[0] > 100 && per_body[1] > 100, "{per_body:?}");
    // the outlines the snapshots carry are the bodies' world vertices
    let outlines = sim.body_outlines();
    assert_eq!(outlines.len(), 2);
    assert_eq!(outlines[1][0], sb.bodies()[1].vertices()[0]);
}
