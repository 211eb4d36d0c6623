//! Body forces by the surface integral of the traction (module docs,
//! "Surface-integral forces"): sample points on the segments, wall pressure
//! and velocity gradient by least-squares fits or image-based rules, and
//! their integration into forces and torques.

use super::{BodyForce, SegmentedBoundary, SegmentedImages};
use crate::BoundaryError;
use glam::DVec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Fluid fields for [`SegmentedBoundary::surface_forces`] (fluid particles
/// only, positions wrapped as for the neighbour search; images take their
/// parent's `m, ρ, h, ν, p` and the velocity passed separately).
#[derive(Debug, Clone, Copy)]
pub struct SurfaceFluid<'a> {
    pub pos: &'a [DVec2],
    pub vel: &'a [DVec2],
    pub p: &'a [f64],
    pub m: &'a [f64],
    pub rho: &'a [f64],
    pub h: &'a [f64],
    pub nu: &'a [f64],
}

/// Wall pressure at a sample point of [`SegmentedBoundary::surface_forces`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SurfacePressure {
    /// Linear moving-least-squares fit `p ≈ α + β·(x − x_s)` over the visible
    /// *real* fluid (kernel weights), `p(x_s) = α`: exact for linear fields
    /// whatever the normal gradient, error O(h² ∇∇p) (module docs).
    #[default]
    LinearFluid,
    /// Shepard interpolation over the visible fluid and the images of the
    /// zone (image pressure = parent pressure, the even continuation the PPE
    /// uses): second order where `∂p/∂n = 0`, but O(h ∂p/∂n) otherwise.
    ShepardImages,
}

/// Velocity gradient at a sample point of [`SegmentedBoundary::surface_forces`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SurfaceGradient {
    /// Quadratic weighted least-squares fit of `u_b − u_w` over the visible
    /// *real* fluid, `u_w` the wall velocity at the sample (5 coefficients
    /// per component: gradient and Hessian): exact for quadratic fields,
    /// error O(h²) (module docs).
    #[default]
    QuadraticFluid,
    /// Kernel-gradient-corrected SPH gradient (Bonet & Lok)
    /// `G⁻¹ Σ V_b (u_b − u_w) ⊗ ∇W` over the visible fluid and the images
    /// with their β-rule velocities (odd continuation about the wall): exact
    /// for linear fields, error O(h ∂²u/∂n²).
    BonetLokImages,
}

/// Options of [`SegmentedBoundary::surface_tractions`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceOptions {
    /// Largest distance between sample points along a segment (Δx/2 is ample).
    pub spacing: f64,
    pub pressure: SurfacePressure,
    pub gradient: SurfaceGradient,
}

impl SurfaceOptions {
    /// Default rules with sample spacing `spacing`.
    pub fn new(spacing: f64) -> Self {
        Self {
            spacing,
            pressure: SurfacePressure::default(),
            gradient: SurfaceGradient::default(),
        }
    }
}

/// One sample point of the surface integral: traction of the fluid on the
/// body there, `t = −p n + ρν(∇u + ∇uᵀ)·n`, and its weight `ds`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceSample {
    pub body: u32,
    /// Segment (zone) id.
    pub seg: u32,
    /// World position (on the segment).
    pub pos: DVec2,
    /// Outward normal (into the fluid).
    pub normal: DVec2,
    /// Length of the sub-segment (midpoint-rule weight).
    pub ds: f64,
    /// Interpolated wall pressure.
    pub p: f64,
    /// Velocity gradient `(∇u)_ij = ∂u_i/∂x_j` (glam column `j` is `∂u/∂x_j`).
    pub grad_u: glam::DMat2,
    /// Dynamic viscosity `ρν` (Shepard over the visible sources).
    pub mu: f64,
    /// Pressure traction `−p n`.
    pub traction_p: DVec2,
    /// Viscous traction `μ (∇u + ∇uᵀ)·n`.
    pub traction_v: DVec2,
    /// Number of visible sources (fluid and images) within their support.
    pub n_sources: u32,
    /// A chosen rule was singular at this point (too few visible fluid
    /// particles) and a fallback was used: Shepard with images for the
    /// pressure, Bonet–Lok with images (or, if that is singular too, the
    /// uncorrected SPH gradient) for the velocity gradient.
    pub fallback: bool,
}

/// Weighted normal equations `Σ w e eᵀ`, `Σ w e fᵀ` of a least-squares fit.
#[derive(Clone, Copy)]
struct Fit<const N: usize, const R: usize> {
    a: [[f64; N]; N],
    b: [[f64; R]; N],
}

impl<const N: usize, const R: usize> Fit<N, R> {
    fn new() -> Self {
        Self {
            a: [[0.0; N]; N],
            b: [[0.0; R]; N],
        }
    }
    #[inline]
    #[allow(clippy::needless_range_loop)]
    fn add(&mut self, w: f64, e: [f64; N], f: [f64; R]) {
        for i in 0..N {
            for j in 0..N {
                self.a[i][j] += w * e[i] * e[j];
            }
            for k in 0..R {
                self.b[i][k] += w * e[i] * f[k];
            }
        }
    }
    fn solve(&self) -> Option<[[f64; R]; N]> {
        isph_core::solve_dense(self.a, self.b, 1e-10)
    }
}

#[inline]
fn outer(a: DVec2, b: DVec2) -> glam::DMat2 {
    // (a ⊗ b)_ij = a_i b_j; glam matrices are column-major
    glam::DMat2::from_cols(a * b.x, a * b.y)
}

impl SegmentedBoundary {
    /// Sample points of every segment of the build `im`: `⌈|s|/spacing⌉`
    /// equal sub-segments, one point at each midpoint. Order: segment id,
    /// then along the segment. `(segment, position, ds)`.
    fn surface_points(im: &SegmentedImages, spacing: f64) -> Vec<(u32, DVec2, f64)> {
        let mut out = Vec::new();
        for (s, sg) in im.segs.iter().enumerate() {
            let k = ((sg.len / spacing).ceil() as usize).max(1);
            let ds = sg.len / k as f64;
            for j in 0..k {
                out.push((s as u32, sg.a + ((j as f64 + 0.5) * ds) * sg.t, ds));
            }
        }
        out
    }

    /// Force and torque on every body by the surface integral
    /// `F = ∮ (−p n + ρν(∇u + ∇uᵀ)·n) dS` (module docs, "Surface-integral
    /// forces") with the default rules ([`SurfacePressure::LinearFluid`],
    /// [`SurfaceGradient::QuadraticFluid`]). `im`: the images of the current
    /// build (pose unchanged since), `image_vel`: their β-rule velocities
    /// ([`velocities`](Self::velocities)), `spacing`: the largest distance
    /// between sample points along a segment (Δx/2 is ample).
    pub fn surface_forces(
        &self,
        im: &SegmentedImages,
        fluid: &SurfaceFluid<'_>,
        image_vel: &[DVec2],
        kernel: &impl isph_kernels::Kernel,
        spacing: f64,
    ) -> Result<Vec<BodyForce>, BoundaryError> {
        let samples =
            self.surface_tractions(im, fluid, image_vel, kernel, SurfaceOptions::new(spacing))?;
        Ok(self.integrate_tractions(&samples))
    }

    /// Sum of sample tractions into forces and torques about each body's
    /// `centre` (sequential, sample order: deterministic).
    pub fn integrate_tractions(&self, samples: &[SurfaceSample]) -> Vec<BodyForce> {
        let mut out = vec![BodyForce::default(); self.bodies.len()];
        for sm in samples {
            let b = sm.body as usize;
            let arm = sm.pos - self.bodies[b].state.centre;
            let (fp, fv) = (sm.ds * sm.traction_p, sm.ds * sm.traction_v);
            let f = &mut out[b];
            f.pressure += fp;
            f.viscous += fv;
            f.torque += arm.perp_dot(fp + fv);
        }
        out
    }

    /// The traction at every sample point (see
    /// [`surface_forces`](Self::surface_forces)) with the rules of `opts`;
    /// for pressure / skin-friction profiles and
    /// [`integrate_tractions`](Self::integrate_tractions). Order: segment
    /// id, then along the segment.
    pub fn surface_tractions(
        &self,
        im: &SegmentedImages,
        fluid: &SurfaceFluid<'_>,
        image_vel: &[DVec2],
        kernel: &impl isph_kernels::Kernel,
        opts: SurfaceOptions,
    ) -> Result<Vec<SurfaceSample>, BoundaryError> {
        let spacing = opts.spacing;
        let h_max = self.check_surface_input(im, fluid, image_vel, spacing)?;
        let pts = Self::surface_points(im, spacing);
        let dom = im.domain;
        let targets: Vec<DVec2> = pts.iter().map(|&(_, x, _)| dom.wrap(x)).collect();
        let sources: Vec<DVec2> = fluid
            .pos
            .iter()
            .map(|&x| dom.wrap(x))
            .chain(im.pos.iter().copied())
            .collect();
        let nl = isph_neighbours::build(
            &targets,
            &sources,
            &dom,
            isph_neighbours::Cutoff::Uniform(kernel.support(h_max)),
            false,
        )?;
        let input = SampleInput {
            im,
            fluid,
            image_vel,
            kernel,
            nl: &nl,
            inv_h: 1.0 / h_max,
        };
        let out = (0..pts.len())
            .into_par_iter()
            .map(|i| self.surface_sample(&input, i, pts[i], opts))
            .collect();
        Ok(out)
    }

    /// Checks the inputs of [`surface_tractions`](Self::surface_tractions)
    /// (array lengths, spacing, images of these bodies, smoothing lengths)
    /// and returns the largest smoothing length.
    fn check_surface_input(
        &self,
        im: &SegmentedImages,
        fluid: &SurfaceFluid<'_>,
        image_vel: &[DVec2],
        spacing: f64,
    ) -> Result<f64, BoundaryError> {
        let n = im.n_fluid();
        let bad = |what: &str, got: usize, want: usize| {
            Err(BoundaryError::BadSurfaceInput(format!(
                "{what} has {got} entries, expected {want}"
            )))
        };
        for (what, got) in [
            ("pos", fluid.pos.len()),
            ("vel", fluid.vel.len()),
            ("p", fluid.p.len()),
            ("m", fluid.m.len()),
            ("rho", fluid.rho.len()),
            ("h", fluid.h.len()),
            ("nu", fluid.nu.len()),
        ] {
            if got != n {
                return bad(what, got, n);
            }
        }
        if image_vel.len() != im.len() {
            return bad("image_vel", image_vel.len(), im.len());
        }
        if !(spacing.is_finite() && spacing > 0.0) {
            return Err(BoundaryError::BadSurfaceInput(format!(
                "spacing = {spacing} must be positive and finite"
            )));
        }
        if im.segs.len() != self.segs.len() {
            return Err(BoundaryError::BadSurfaceInput(
                "images were built for another set of bodies".into(),
            ));
        }
        let h_max = fluid.h.iter().copied().fold(0.0, f64::max);
        if !(h_max.is_finite() && h_max > 0.0) {
            return Err(BoundaryError::BadSurfaceInput(format!(
                "largest smoothing length {h_max} must be positive and finite"
            )));
        }
        Ok(h_max)
    }

    /// The traction at sample point `i`, `(segment, position, ds)` = `pt`,
    /// from the visible sources of its neighbour list.
    fn surface_sample<K: isph_kernels::Kernel>(
        &self,
        input: &SampleInput<'_, K>,
        i: usize,
        pt: (u32, DVec2, f64),
        opts: SurfaceOptions,
    ) -> SurfaceSample {
        let (s, x, ds) = pt;
        let sg = &input.im.segs[s as usize];
        let body = sg.body;
        let uw = self.bodies[body as usize].state.velocity_at(x);
        let sums = input.sums(i, s, x, uw);
        let (p, fallback_p) = sums.pressure(opts.pressure);
        let mu = sums.viscosity();
        let (grad_u, fallback_g) = sums.velocity_gradient(opts.gradient, input.inv_h);
        let fallback = fallback_p || fallback_g;
        let strain = grad_u + grad_u.transpose();
        let nrm = sg.n;
        SurfaceSample {
            body,
            seg: s,
            pos: x,
            normal: nrm,
            ds,
            p,
            grad_u,
            mu,
            traction_p: -p * nrm,
            traction_v: mu * (strain * nrm),
            n_sources: sums.count,
            fallback,
        }
    }
}

/// What the sample points of one [`SegmentedBoundary::surface_tractions`]
/// call share: the build, the fluid fields, the kernel and the neighbour
/// list of the sample points among fluid + images.
struct SampleInput<'a, K> {
    im: &'a SegmentedImages,
    fluid: &'a SurfaceFluid<'a>,
    image_vel: &'a [DVec2],
    kernel: &'a K,
    nl: &'a isph_neighbours::NeighbourList,
    /// Inverse of the largest smoothing length (scales the fits).
    inv_h: f64,
}

/// Sums over the visible sources of one sample point: Shepard sums and
/// Bonet–Lok moments over fluid + images, the least-squares normal
/// equations over the fluid only.
struct SourceSums {
    s0: f64,
    sp: f64,
    smu: f64,
    mom: glam::DMat2,
    gsum: glam::DMat2,
    pfit: Fit<3, 1>,
    ufit: Fit<5, 2>,
    /// Number of visible sources within their support.
    count: u32,
}

impl<K: isph_kernels::Kernel> SampleInput<'_, K> {
    /// The sums of sample point `i` on segment `s` at `x`, wall velocity `uw`.
    fn sums(&self, i: usize, s: u32, x: DVec2, uw: DVec2) -> SourceSums {
        let (im, fluid, image_vel, kernel, nl) =
            (self.im, self.fluid, self.image_vel, self.kernel, self.nl);
        let (n, inv_h) = (im.n_fluid(), self.inv_h);
        let mut sm = SourceSums {
            s0: 0.0,
            sp: 0.0,
            smu: 0.0,
            mom: glam::DMat2::ZERO,
            gsum: glam::DMat2::ZERO,
            pfit: Fit::<3, 1>::new(),
            ufit: Fit::<5, 2>::new(),
            count: 0u32,
        };
        for k in nl.range(i) {
            let src = nl.index[k] as usize;
            let r = nl.r_ab[k];
            let d = nl.dist[k];
            if !im.visible(s, src, x - r) {
                continue;
            }
            let (b, u) = if src < n {
                (src, fluid.vel[src])
            } else {
                (im.parent[src - n] as usize, image_vel[src - n])
            };
            let hb = fluid.h[b];
            if d >= kernel.support(hb) {
                continue;
            }
            sm.count += 1;
            let vol = fluid.m[b] / fluid.rho[b];
            let w = kernel.w(d, hb);
            let g = kernel.grad(r, d, hb);
            sm.s0 += vol * w;
            sm.sp += vol * w * fluid.p[b];
            sm.smu += vol * w * fluid.rho[b] * fluid.nu[b];
            let dxb = -r; // x_b − x_s
            sm.mom += outer(dxb, g) * vol;
            let du = u - uw;
            sm.gsum += outer(du, g) * vol;
            if src < n {
                let e = dxb * inv_h;
                let wv = w * vol;
                sm.pfit.add(wv, [1.0, e.x, e.y], [fluid.p[b]]);
                sm.ufit.add(
                    wv,
                    [e.x, e.y, 0.5 * e.x * e.x, e.x * e.y, 0.5 * e.y * e.y],
                    [du.x, du.y],
                );
            }
        }
        sm
    }
}

impl SourceSums {
    /// Shepard interpolation of the pressure over fluid + images.
    fn shepard_pressure(&self) -> f64 {
        if self.s0 > 0.0 {
            self.sp / self.s0
        } else {
            0.0
        }
    }

    /// Wall pressure by `rule`, and whether it fell back to Shepard.
    fn pressure(&self, rule: SurfacePressure) -> (f64, bool) {
        let shep = self.shepard_pressure();
        match rule {
            SurfacePressure::ShepardImages => (shep, false),
            SurfacePressure::LinearFluid => match self.pfit.solve() {
                Some(c) => (c[0][0], false),
                None => (shep, true),
            },
        }
    }

    /// Dynamic viscosity `ρν` by Shepard over fluid + images.
    fn viscosity(&self) -> f64 {
        if self.s0 > 0.0 {
            self.smu / self.s0
        } else {
            0.0
        }
    }

    /// Bonet & Lok: ∇u = A M⁻¹ with A = Σ V (u_b − u_w) ⊗ ∇W and
    /// M = Σ V (x_b − x_s) ⊗ ∇W (≈ I in the bulk), exact for linear u; the
    /// uncorrected sum (and `true`) where M is singular.
    fn bonet_lok(&self) -> (glam::DMat2, bool) {
        let (mom, gsum) = (self.mom, self.gsum);
        let det = mom.determinant();
        if det.is_finite() && det > 1e-3 {
            (gsum * mom.inverse(), false)
        } else {
            (gsum, true)
        }
    }

    /// Velocity gradient by `rule`, and whether a fallback was used.
    fn velocity_gradient(&self, rule: SurfaceGradient, inv_h: f64) -> (glam::DMat2, bool) {
        match rule {
            SurfaceGradient::BonetLokImages => self.bonet_lok(),
            SurfaceGradient::QuadraticFluid => match self.ufit.solve() {
                // rows 0, 1: ∂/∂x, ∂/∂y (scaled by h) of (u_x, u_y)
                Some(c) => (
                    glam::DMat2::from_cols(
                        DVec2::new(c[0][0], c[0][1]) * inv_h,
                        DVec2::new(c[1][0], c[1][1]) * inv_h,
                    ),
                    false,
                ),
                None => (self.bonet_lok().0, true),
            },
        }
    }
}
