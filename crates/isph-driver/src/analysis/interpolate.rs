//! Shepard interpolation of the particle velocity at arbitrary points.

use super::view::SimView;
use crate::sim::Simulation;
use glam::DVec2;

/// Shepard-normalised SPH interpolation of the velocity at arbitrary
/// `points`: `u(x) = Σ_b V_b u_b W(x − x_b) / Σ_b V_b W(x − x_b)` over the
/// fluid particles and their wall images (β-rule velocities), so that points
/// on and near a wall see the wall velocity. NaN where no particle is within reach.
pub fn interpolate_velocity(
    sim: &Simulation,
    points: &[DVec2],
) -> Result<Vec<DVec2>, isph_neighbours::NeighbourError> {
    interpolate(&SimView::new(sim), points)
}

/// [`interpolate_velocity`] on a view.
pub(super) fn interpolate(
    sim: &SimView,
    points: &[DVec2],
) -> Result<Vec<DVec2>, isph_neighbours::NeighbourError> {
    use isph_kernels::Kernel;
    // fluid and open-boundary buffer particles alike are sources
    let all = sim.all_particles();
    let ps: &isph_core::Particles = &all;
    let h_max = ps.h.iter().cloned().fold(0.0, f64::max);
    let reach: Vec<f64> = ps.h.iter().map(|&h| sim.kernel().support(h)).collect();
    let images = match sim.walls() {
        Some(w) => w.build(&ps.pos, &reach, sim.domain()),
        None => isph_boundary::Images::default(),
    };
    let mut pos = ps.pos.clone();
    pos.extend_from_slice(&images.pos);
    let mut vel = ps.vel.clone();
    if let Some(w) = sim.walls() {
        vel.extend(w.velocities(&images, &ps.pos, &ps.vel));
    }
    let gather = |f: &[f64]| -> Vec<f64> {
        let mut v = f.to_vec();
        v.extend(images.parent.iter().map(|&a| f[a as usize]));
        v
    };
    let (h_s, m_s, rho_s) = (gather(&ps.h), gather(&ps.m), gather(&ps.rho));
    let nl = isph_neighbours::build(
        points,
        &pos,
        sim.domain(),
        isph_neighbours::Cutoff::Uniform(sim.kernel().support(h_max)),
        false,
    )?;
    let h_t = vec![h_max; points.len()];
    let rho_t = vec![sim.case().density; points.len()];
    let ctx = isph_operators::SphContext {
        kernel: sim.kernel(),
        nl: &nl,
        h_t: &h_t,
        rho_t: &rho_t,
        h_s: &h_s,
        m_s: &m_s,
        rho_s: &rho_s,
        eta2: sim.case().kernel.eta2,
        pairs: None,
    };
    let ux: Vec<f64> = vel.iter().map(|v| v.x).collect();
    let uy: Vec<f64> = vel.iter().map(|v| v.y).collect();
    let (ix, iy) = (
        isph_operators::shepard(&ctx, &ux),
        isph_operators::shepard(&ctx, &uy),
    );
    Ok(ix
        .into_iter()
        .zip(iy)
        .map(|(x, y)| DVec2::new(x, y))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Case;

    #[test]
    fn interpolation_sees_the_moving_wall_through_images() {
        // Couette field u = y between a fixed wall at y = 0 and a lid at y = 1
        // moving at U = 1: the β = 2 images continue u = y linearly, so the
        // Shepard interpolant of this linear field is exact (to rounding) on
        // the lattice's symmetric supports, walls included
        let text = r#"Case(name: "c", reynolds: 10.0, resolution: 20, t_end: 1.0,
            domain: (lo: (0.0, 0.0), hi: (1.0, 1.0), periodic: (true, false)),
            walls: [(point: (0.0, 0.0), normal: (0.0, 1.0)),
                    (point: (0.0, 1.0), normal: (0.0, -1.0), velocity: (1.0, 0.0))])"#;
        let case = Case::from_ron(text, "test").unwrap();
        let mut sim = Simulation::new(case).unwrap();
        let ps = sim.particles_mut();
        for a in 0..ps.len() {
            ps.vel[a] = DVec2::new(ps.pos[a].y, 0.0);
        }
        let pts: Vec<DVec2> = (0..=8).map(|k| DVec2::new(0.3, k as f64 / 8.0)).collect();
        let u = interpolate_velocity(&sim, &pts).unwrap();
        for (p, u) in pts.iter().zip(&u) {
            // 1e-12: rounding of sums over ≈ 30 neighbours
            assert!(
                (u.x - p.y).abs() < 1e-12 && u.y.abs() < 1e-12,
                "{p:?}: {u:?}"
            );
        }
    }
}
