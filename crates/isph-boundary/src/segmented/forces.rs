//! Body forces by pair sums: the reaction of the fluid–image pair forces
//! (module docs, "Body forces"), and the CSR helper that collects the pairs.

use super::{SegmentedBoundary, SegmentedImages, NO_SEGMENT};
use glam::DVec2;

/// One fluid–image pair for [`SegmentedBoundary::body_forces`]: target `a`,
/// image index `k` (not the source index), `∇_aW_ak` and the Morris factor
/// `F_ak = r_ak·∇_aW_ak/(r_ak² + η²)` the driver already has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImagePair {
    pub target: u32,
    pub image: u32,
    pub grad_w: DVec2,
    pub morris: f64,
}

/// The image pairs of a CSR neighbour list whose sources are the `n_fluid`
/// fluid particles followed by the images; `grad` and `morris` are per pair
/// (as `isph_operators::PairTerms`). Order: by target, then list order.
pub fn image_pairs_from_csr(
    n_fluid: usize,
    offsets: &[usize],
    index: &[u32],
    grad: &[DVec2],
    morris: &[f64],
) -> Vec<ImagePair> {
    let n = offsets.len().saturating_sub(1);
    let mut out = Vec::new();
    for a in 0..n {
        for k in offsets[a]..offsets[a + 1] {
            let src = index[k] as usize;
            if src >= n_fluid {
                out.push(ImagePair {
                    target: a as u32,
                    image: (src - n_fluid) as u32,
                    grad_w: grad[k],
                    morris: morris[k],
                });
            }
        }
    }
    out
}

/// Fluid fields for [`SegmentedBoundary::body_forces`] (fluid particles only;
/// images take their parent's `p, m, ρ, ν`).
#[derive(Debug, Clone, Copy)]
pub struct FluidState<'a> {
    pub vel: &'a [DVec2],
    pub p: &'a [f64],
    pub m: &'a [f64],
    pub rho: &'a [f64],
    pub nu: &'a [f64],
}

/// Force and torque (about the body's `centre`) exerted by the fluid on a body.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyForce {
    pub pressure: DVec2,
    pub viscous: DVec2,
    pub torque: f64,
}

impl BodyForce {
    /// Pressure plus viscous force.
    pub fn total(&self) -> DVec2 {
        self.pressure + self.viscous
    }
}

impl SegmentedBoundary {
    /// Force and torque on every body (module docs): `−Σ f_ak` over the pairs
    /// whose target sees the image (pairs with `zone[a] ≠ seg[k]` are
    /// skipped, so an unfiltered pair list may be passed). `image_vel`: the
    /// image velocities used in the viscous term. Summed sequentially in
    /// pair order (deterministic).
    pub fn body_forces(
        &self,
        im: &SegmentedImages,
        fluid: &FluidState<'_>,
        image_vel: &[DVec2],
        pairs: impl IntoIterator<Item = ImagePair>,
    ) -> Vec<BodyForce> {
        let mut out = vec![BodyForce::default(); self.bodies.len()];
        for pr in pairs {
            let (a, k) = (pr.target as usize, pr.image as usize);
            let s = im.zone[a];
            if s == NO_SEGMENT || s != im.seg[k] {
                continue;
            }
            let b = im.parent[k] as usize;
            let (ma, mb) = (fluid.m[a], fluid.m[b]);
            let (ra, rb) = (fluid.rho[a], fluid.rho[b]);
            let fp = -ma * mb * (fluid.p[a] / (ra * ra) + fluid.p[b] / (rb * rb)) * pr.grad_w;
            let fv = ma * mb * (fluid.nu[a] + fluid.nu[b]) / rb
                * pr.morris
                * (fluid.vel[a] - image_vel[k]);
            let sg = &im.segs[s as usize];
            let body = sg.body as usize;
            let x = im.local[a];
            let tau = sg.param(x).clamp(0.0, sg.len);
            let arm = sg.a + tau * sg.t - self.bodies[body].state.centre;
            let f = &mut out[body];
            f.pressure -= fp;
            f.viscous -= fv;
            f.torque -= arm.perp_dot(fp + fv);
        }
        out
    }
}
