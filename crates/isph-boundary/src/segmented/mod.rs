//! Segmented Boundary Algorithm (SBA) with tessellation for solid bodies
//! given as closed polygons (convex and concave vertices, thin bodies,
//! rigid motion).
//!
//! **Idea.** The outline of a body is cut into straight segments. Every
//! fluid particle `a` within its kernel support of a body is assigned to one
//! segment `s_a`, its *zone* (the bisector partition, below). The particle
//! sees the body only through that segment: mirror images
//! `M_s(b) = x_b − 2 d_s(x_b) n_s` of the fluid particles `b` in front of
//! the segment's line (plus single and double mirrors at concave corners),
//! with the parent's pressure (zero normal gradient) and the β-rule
//! velocity `u_k = u_b − β (u_b − u_w)`, `u_w` the rigid-body velocity at
//! the foot point. Images serve only the targets of their own zone, which
//! keeps convex corners from double counting and hides the fluid behind
//! thin bodies. Body forces follow as the reaction of the fluid–image pair
//! forces or, more accurately, from the surface integral of the traction.
//!
//! Source: Khorasanizade & Sousa (2015b), *A two-dimensional Segmented
//! Boundary Algorithm for complex moving solid boundaries in Smoothed
//! Particle Hydrodynamics*, Comput. Phys. Commun. (2016),
//! [doi:10.1016/j.cpc.2015.10.025](https://doi.org/10.1016/j.cpc.2015.10.025).
//! The paper itself was not available when this module was written: it is a
//! reconstruction of the method, and the rules below were chosen and
//! measured here. The image-velocity rule is that of
//! Khorasanizade & Sousa (2014), Int. J. Numer. Meth. Fluids 76,
//! [doi:10.1002/fld.3949](https://doi.org/10.1002/fld.3949), after Morris
//! et al. (1997), as in [`crate::image`].
//!
//! # Geometry
//!
//! A body is a closed simple polygon (vertices in the body frame, either
//! orientation; stored counter-clockwise; curved shapes tessellated by
//! [`shapes`] into segments of about the particle spacing, `n = ⌈P/Δx⌉`
//! vertices on the curve at equal arc length) placed by a pose `(x_c, θ)`:
//! `x = x_c + R(θ) ξ`. Segment `s` runs from vertex `v_s` to `v_{s+1}` with
//! unit tangent `t_s` and outward (into the fluid) unit normal `n_s`. For a
//! point `x`: signed distance `d_s(x) = (x − v_s)·n_s`, tangential parameter
//! `τ_s(x) = (x − v_s)·t_s`, mirror `M_s(x) = x − 2 d_s(x) n_s`. The
//! *shadow* of `s` is `{x : d_s(x) < 0, 0 ≤ τ_s(x) ≤ |s|}` (the half strip
//! behind the segment). A vertex is *convex* when the body protrudes into the
//! fluid (square corners) and *concave* when the fluid sits in a wedge
//! narrower than π (inner corner of an L).
//!
//! # Tessellation (zone of a fluid particle)
//!
//! A fluid particle `a` closer to the body than its reach `r_a` (the kernel
//! support) is assigned to one segment `s_a`; farther particles get
//! [`NO_SEGMENT`]. The zones are the bisector partition: `s_a` is the segment
//! nearest to `a` (Euclidean distance to the closed segment); at a convex
//! vertex, where both adjacent segments are equally near (the nearest point
//! is the vertex), the one with the larger signed distance `d_s(a)` wins —
//! `d_{s−1} = d_s` is exactly the vertex bisector. At a concave vertex the
//! nearest-segment rule is the bisector itself. Remaining exact ties (points
//! on a bisector) go to the lower segment id, so the assignment is
//! deterministic. Where the reach is smaller than the local feature size this
//! is the half-plane partition by the vertex bisectors; unlike raw
//! half-planes it stays a partition for thin bodies and short segments.
//!
//! # Images (per target zone)
//!
//! The images serve one zone: image `k` has a zone `seg[k]` and only targets
//! with `s_a == seg[k]` may interact with it ([`SegmentedImages::keep`]). The
//! images of zone `s` fill its *image region* behind the line of `s`:
//! 1. mirrors `M_s(b)` of fluid particles `b` in front of the line
//!    (`d_s(b) > 0`) that land in the shadow of `s` (foot on the segment) or
//!    strictly inside the body. The second case matters for outlines sampled
//!    into segments shorter than the support (circles, ellipses, aerofoils):
//!    the whole body behind the tangent line is filled, not a strip one
//!    segment wide (64-gon circle: kernel-sum bias −4.0 % with shadows only,
//!    +0.1 % with this rule; test `sampled_circle_…`);
//! 2. at each concave end vertex between `s` and its neighbour `s′`: the
//!    region behind `s′` in front of `s` (`d_s ≥ 0`), by mirrors `M_{s′}(b)`
//!    landing in the shadow of `s′` or inside the body, and the wedge behind
//!    both lines outside both shadows that rule 1 cannot reach (its `M_s`
//!    parent would be in the body), by double mirrors `M_s(M_{s′}(b))` (the
//!    point reflection for a right angle), as [`crate::WallImage`] does at
//!    concave corners.
//!
//! An image is created only when it lies within `max(r_a, r_b)` of a target
//! of its zone (`b` the parent).
//!
//! **Convex corners (no image on the fluid side).** A mirror `M_s(b)` of a
//! fluid particle `b` beyond the end of `s` (`τ_s(b) < 0` or `> |s|`) lands
//! outside the body, next to the adjacent face, on top of real fluid, and
//! outside the shadow: rule 1 never creates it. A target in the corner wedge
//! therefore sees the real fluid along the adjacent face directly and images
//! only where the body is; on a lattice aligned with the faces its kernel
//! sum is exact (tests).
//!
//! **Thin bodies.** Where the body is thinner than the reach, the image
//! region of `s` extends past the opposite face into fluid. There the real
//! fluid is *hidden* from the zone's targets ([`SegmentedImages::keep`]
//! returns `false` for a real source inside the image region of `s_a`), so a
//! target above a plate sees a full wall (mirrors across its face) and never
//! the fluid under the plate. For bodies thicker than twice the reach no
//! real particle is ever in an image region and the rule is inert.
//!
//! # Velocity, pressure
//!
//! Image velocity by the β rule of [`BetaRule`]: `u_k = u_b − β (u_b − u_w)`
//! with `u_w = v + ω × (x_f − x_c)` the rigid-body velocity at the foot point
//! `x_f` of the parent on the mirror line (β = 2 for a true mirror with the
//! default rule: `(u_b + u_k)/2 = u_w`). Double images apply the rule for
//! each line and average both orders, like [`crate::WallImage`]. Image
//! pressure is the parent pressure (zero normal gradient), so in the PPE the
//! image's unknown is its parent's ([`SegmentedImages::unknowns`]).
//!
//! # PPE symmetry
//!
//! The coupling of `a` to the image of `b` and that of `b` to the image of
//! `a` differ when `a` and `b` are in different zones or when only one of
//! them has its foot on the segment (near convex corners), so the raw PPE
//! couplings `m_ab` (images mapped to their parent's unknown) are not
//! symmetric. Measured on an aligned lattice around a square of side 40 Δx
//! (h = 1.5 Δx, Wendland C2; test `ppe_asymmetry_near_corners`): 72 of
//! 59 048 couplings are asymmetric, all within two supports of a corner;
//! `max |m_ab − m_ba| / max m = 0.34`, `‖M − Mᵀ‖_F / ‖M‖_F = 1.3e-2`.
//!
//! Treatment: the pairwise average `c̄_ab = (m_ab + m_ba)/2` with the
//! diagonal equal to the off-diagonal row sum, which `isph_ppe::assemble`
//! already applies to any coupling graph, so the driver needs nothing extra.
//! All `m_ab ≥ 0`, so the averaged matrix is a weighted graph Laplacian:
//! symmetric positive semi-definite with the constants as null space, as
//! CG/Cholesky need. Its price, measured on the same square for the
//! zero-normal-gradient field `cos 2πx cos 2πy`: the averaged rows differ
//! from the raw (consistent) operator by at most 9.1e-3·8π², against a
//! truncation error of the raw operator of 2.3e-2·8π² there — the
//! symmetrisation error stays below the discretisation error and only on
//! corner rows. A rule symmetric by construction (dropping the images that
//! make a coupling one-sided, e.g. a corner-wedge target's mirrors of face
//! particles) was not adopted: those images are exactly what fills the
//! corner targets' supports, so it would trade the exact kernel sum of
//! `shepard_is_exact_on_aligned_lattices` for symmetry that the average
//! provides anyway.
//!
//! # Body forces
//!
//! The force on a body is the reaction of the fluid–image interactions:
//! `F = − Σ_a Σ_{k visible to a} f_ak`, with the pair force on `a`
//! `f_ak = m_a m_k [ −(p_a/ρ_a² + p_k/ρ_k²) ∇_aW_ak
//!                   + (ν_a + ν_k)/ρ_k · F_ak (u_a − u_k) ]`,
//! `F_ak = r_ak·∇_aW_ak / (r_ak² + η²)` the Morris factor and `m_k, ρ_k, ν_k`
//! the parent's. The pressure part uses the symmetric (sum) form, which is
//! exact for a uniform pressure (`Σ V_a 2 G = 1` per unit wall length); the
//! difference form of the momentum equation would give no normal force.
//! Torque about `x_c` with the lever arm to the target's foot point on its
//! segment ([`SegmentedBoundary::body_forces`]). The pairs sample the
//! pressure about half a support away from the face, a first-order offset:
//! for `p = 1 − y` on a unit square the force is 6.2 % high at Δx = L/20 and
//! 3.0 % at L/40 (test `forces_of_pressure_and_viscous_drag`); a uniform
//! pressure on one face gives `p L` within 0.45 %. For accurate
//! coefficients use the surface integral below.
//!
//! # Surface-integral forces
//!
//! [`SegmentedBoundary::surface_forces`] integrates the traction
//! `F = ∮ (−p n + ρν(∇u + ∇uᵀ)·n) dS` (n out of the body, force on the
//! body; torque about `x_c`) by the midpoint rule on sub-segments of length
//! ≤ `spacing`. At each sample point `x_s` of segment `s` the sources are
//! those a fluid particle of zone `s` would see ([`SegmentedImages::visible`],
//! the rule of `keep`): real fluid outside the image region of `s` and the
//! images with `seg == s`, found by `isph_neighbours::build` with the sample
//! points as targets (cut-off `κ h_max`, kernel of the source's `h`).
//!
//! * **Pressure** ([`SurfacePressure`]). Default `LinearFluid`: weighted
//!   linear least squares `p ≈ α + β·(x − x_s)` over the visible real fluid
//!   (weights `V_b W`), `p(x_s) = α`. Exact for linear fields, error
//!   O(h² ∇∇p). `ShepardImages` (Shepard over fluid + images, image
//!   pressure = parent pressure) is the even continuation the PPE uses: it
//!   is second order only where `∂p/∂n = 0` and otherwise off by
//!   O(h ∂p/∂n) — at a no-slip wall `∂p/∂n = ρ f·n + μ∇²u·n`, which the
//!   body force `f` of a driven periodic array does not make zero, hence the
//!   fluid-only fit as default.
//! * **Velocity gradient** ([`SurfaceGradient`]). Default `QuadraticFluid`:
//!   weighted least squares of `u_b − u_w` (wall velocity at `x_s`) on the
//!   basis `ξ, η, ξ²/2, ξη, η²/2` over the visible real fluid: exact for
//!   quadratic fields, error O(h²). `BonetLokImages`:
//!   `G⁻¹ Σ V_b (u_b − u_w) ⊗ ∇W` over fluid + images with the β-rule
//!   velocities (the odd continuation about the wall): exact for linear
//!   fields, but the even part of the profile (`∂²u/∂n²`, non-zero when a
//!   pressure gradient drives the flow along the wall) gives O(h) errors.
//! * `μ = ρν` by Shepard over the visible sources. Samples where a fit is
//!   singular (fewer than 3 / 5 usable fluid neighbours) fall back to the
//!   image rules and are flagged ([`SurfaceSample::fallback`]).
//!
//! Measured (unit tests, Wendland C2, h = 1.5 Δx, spacing Δx/2, unit square
//! D = 1, relative force error; "rot." = rotated by 0.3 rad, cut lattice):
//!
//! | field | estimator | D/Δx = 10 | 20 | 40 | order |
//! | --- | --- | --- | --- | --- | --- |
//! | `p = 1 + y/2` | pair sum | 1.26e-1 | 6.23e-2 | 3.00e-2 | 1.0 |
//! |  | surface, Shepard + images | 1.29e-1 | 6.66e-2 | 3.38e-2 | 1.0 |
//! |  | surface, linear fluid | 1.8e-15 | 6.3e-16 | 2.1e-15 | exact |
//! | `p` cubic | pair sum | 1.68e-1 | 8.10e-2 | 3.88e-2 | 1.1 |
//! |  | surface, linear fluid | 7.25e-3 | 2.13e-3 | 5.68e-4 | 1.8–1.9 |
//! | `p = 1 + y/2`, rot. | pair sum | 2.33e-2 | 1.34e-1 | 9.80e-2 | none |
//! |  | surface, linear fluid | 8.5e-16 | 3.3e-16 | 9.1e-16 | exact |
//! | `p` cubic, rot. | pair sum | 4.46e-2 | 1.48e-1 | 8.61e-2 | none |
//! |  | surface, linear fluid | 3.62e-3 | 9.06e-4 | 2.56e-4 | 1.8–2.0 |
//!
//! Viscous force on the 4-long top face of a body translating under a
//! shear profile `u = U + γ̇y′ + κy′² + λy′³` (exact `4μγ̇`):
//!
//! | profile | estimator | D/Δx = 10 | 20 | 40 | order |
//! | --- | --- | --- | --- | --- | --- |
//! | Couette | pair sum (top zone) | 2.14e-2 | 1.83e-2 | 1.67e-2 | ~0.2 |
//! |  | surface, both gradients | 3e-16 | 7e-16 | 5e-16 | exact |
//! | Couette, rot. 0.4 | pair sum | 5.57e-2 | 1.60e-2 | 2.08e-2 | none |
//! | cubic | pair sum | 8.62e-2 | 3.13e-2 | 6.99e-3 | 1.5–2.2 |
//! |  | surface, Bonet–Lok + images | 1.94e-1 | 8.63e-2 | 4.05e-2 | 1.1 |
//! |  | surface, quadratic fluid | 2.52e-2 | 6.31e-3 | 1.58e-3 | 2.0 |
//! | cubic, rot. 0.4 | surface, quadratic fluid | 3.73e-2 | 9.33e-3 | 2.33e-3 | 2.0 |
//!
//! Fluid moving rigidly with a translating, rotating body (rotated square in
//! a periodic domain; L-shape) and uniform pressure: surface force and
//! torque ≤ 7e-15 (rounding), where the pair sum gives a spurious viscous
//! torque (4.0e-2 and 0.21, i.e. its Morris term is not objective under
//! rotation). L-shape under `p = 1 + y/2`: force and torque exact to 5e-15
//! (pair sum 4 % and 5 % off). On a lattice jittered by ±0.2 Δx
//! (D/Δx = 20, rotated square) the linear field stays exact (pair sum 48 %
//! off: its sum form weighs the absolute pressure level by the disordered
//! kernel sums). Pointwise noise amplification (rms of the wall estimate
//! over rms of iid particle noise): pressure 0.44 (Shepard + images) vs
//! 0.80 (linear fluid); `h ∂u_t/∂n` 0.61 (Bonet–Lok) vs 2.5 (quadratic
//! fluid) — the price of the one-sided fits, partly averaged out along the
//! faces; switch rules with [`SurfaceOptions`] if a flow is noisy.
//!
//! Not measured here: a steady flow solution (e.g. the driven periodic
//! square array, whose pair-sum force was 0.921 of the driving force).
//!
//! # Periodicity
//!
//! A body may sit in a periodic domain and straddle its periodic boundaries
//! (a towed body crosses them): geometry is evaluated on particle positions
//! unwrapped next to the body (minimum image about the centre of its box),
//! image positions are returned wrapped, and a straddling body gives the
//! images of the same scene translated inside (test
//! `periodic_domain_wraps_images_and_straddling_bodies`). Its box inflated
//! by twice the largest reach on each side must be shorter than the period,
//! else [`BoundaryError::BodyWiderThanPeriod`] (the body would meet its own
//! copy).
//!
//! # Measured (unit tests)
//!
//! Kernel sum `Σ V_b W_ab` over visible fluid and images, Wendland C2,
//! h = 1.5 Δx, compared with the bulk value of the same lattice
//! (`S_bulk − 1 = 5.1e-3`): on lattices aligned with the faces the images
//! fall on the missing lattice points and the error is rounding only
//! (≤ 5.3e-15) for a square (faces and convex corners), an L-shape (concave
//! corner) and a plate two Δx thick; without the zone filter the square's
//! corner targets are off by 0.25. Around a square rotated by 0.3 rad, where
//! the lattice is cut at an angle (particles arbitrarily close to a face),
//! the worst error is 0.23 at faces and 0.22 at corners, the same as for a
//! single tilted straight wall with [`crate::WallImage`] (0.21): the corners
//! add nothing beyond the cut-lattice noise of a straight wall. A 64-gon circle (segments a third of the support) gives max 0.18, mean
//! +1.2e-3; a V notch with a 67° concave corner 0.11 at the notch vertex.
//! The Laplacian of a zero-normal-gradient field equals the bulk operator to
//! 1.5e-13 near the aligned square (truncation error 2.3e-2 of 8π², bulk
//! 1.7e-2).
//!
//! Cost: `build` for 247 500 particles around a square (600 images) takes
//! 5 ms on 2 cores: one parallel O(N) pass per body (unwrap and box test),
//! then work on the particles near the body only — O(near × segments) for
//! zoning, a hash grid of each zone's targets for the image search.
//!
//! # Limitations
//!
//! * A particle sees the images of one zone of one body; two bodies closer
//!   than twice the reach, or a concave corner whose arms are thinner than
//!   the reach, are not treated specially (kernel deficit there).
//! * A plate thinner than the reach (tested at 1.5 Δx) keeps its two sides
//!   apart along its faces: no target sees an image of fluid from the other
//!   side, and real fluid across the plate is hidden where its foot lies on
//!   the target's face. Round the plate's ends (within about a reach of a
//!   convex corner) a target of a face zone sees real fluid beyond the end
//!   face, as at any convex corner: 4 such pairs on a 1 × 1.5 Δx plate at
//!   Δx = 0.05 (test `fluid_on_one_side_of_a_thin_plate_…`).
//! * Thin parts are handled through the shadow of the target's own segment:
//!   where a thin part is sampled into segments shorter than the support
//!   (an aerofoil's trailing edge), fluid across it outside that shadow stays
//!   visible (a leak over the last few segments). A line-of-sight test per
//!   pair would close it; not done.
//! * Zoning is O(near × segments of the body): fine for tens to hundreds
//!   of segments; a segment grid would be needed for much finer outlines.
//! * No hydrostatic pressure offset for images under gravity yet (the
//!   straight-wall model has `WallImage::pressure_offsets`).
//!
//! # Validation status
//!
//! Unit-tested (zones, mirrors, kernel sums on lattices around a square, an
//! L-shape, a thin plate, a rotated square, a 64-gon circle and a V notch,
//! the Laplacian of a zero-normal-gradient field, β-rule velocities of a moving body, PPE
//! asymmetry, penetration, forces of a uniform and a linear pressure and
//! the sign of viscous drag and torque; surface-integral forces of
//! manufactured pressure and shear fields and of rigid motion; tessellated
//! circles, ellipses and NACA four-digit sections against their exact
//! area, perimeter and thickness, their zones, and a 1.5 Δx plate).
//! Validated on flows: the periodic square array's momentum balance,
//! the Schäfer–Turek cylinder in a channel (`cases/cylinder_channel`,
//! measured figures in `docs/results/cylinder_channel.md`) and, for
//! prescribed motion ([`PrescribedMotion`]), Galilean invariance: a circle
//! towed through fluid at rest against the same circle fixed in a stream
//! (`cases/towed_cylinder`, `docs/results/towed_cylinder.md`).
//!
//! # Use in a time step
//!
//! Zones and images, the neighbour search over fluid plus images with the
//! zone filter, image velocities and pressures, the two force estimators,
//! then the body motion (a unit square at rest in a uniform pressure, so
//! both estimators must give no force):
//!
//! ```rust
//! use glam::DVec2;
//! use isph_boundary::segmented::{
//!     image_pairs_from_csr, BodyShape, BodyState, FluidState, SegmentedBoundary, SurfaceFluid,
//! };
//! use isph_boundary::BetaRule;
//! use isph_core::Domain;
//! use isph_kernels::{Kernel, KernelWendlandC2};
//! use isph_neighbours::Cutoff;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let square = BodyShape {
//!     vertices: vec![
//!         DVec2::new(-0.5, -0.5),
//!         DVec2::new(0.5, -0.5),
//!         DVec2::new(0.5, 0.5),
//!         DVec2::new(-0.5, 0.5),
//!     ],
//! };
//! let mut sba =
//!     SegmentedBoundary::new(vec![(square, BodyState::default())], BetaRule::default())?;
//! let domain = Domain::new(DVec2::splat(-1.0), DVec2::splat(1.0), [false, false])?;
//! // fluid: a lattice of spacing dx around the body, at rest, p = 1
//! let (dx, kernel) = (0.05, KernelWendlandC2);
//! let h = 1.5 * dx;
//! let pos: Vec<DVec2> = (0..40 * 40)
//!     .map(|i| DVec2::new((i % 40) as f64 + 0.5, (i / 40) as f64 + 0.5) * dx - DVec2::ONE)
//!     .filter(|&x| !sba.bodies()[0].contains(x))
//!     .collect();
//! let n = pos.len();
//! let (vel, p) = (vec![DVec2::ZERO; n], vec![1.0; n]);
//! let (m, rho, hh, nu) = (vec![dx * dx; n], vec![1.0; n], vec![h; n], vec![1e-2; n]);
//!
//! // zones + images
//! let im = sba.build(&pos, &vec![kernel.support(h); n], &domain)?;
//! // sources: the fluid, then the images; an image's PPE unknown is its parent's
//! let sources: Vec<DVec2> = pos.iter().chain(&im.pos).copied().collect();
//! let unknown: Vec<u32> = (0..n as u32).chain(im.unknowns().iter().copied()).collect();
//! assert_eq!(unknown.len(), sources.len());
//! // neighbour search over the sources, then drop the pairs the zones forbid
//! // (`im.pair_mask` gives the same as a mask over the CSR list)
//! let cutoff = Cutoff::Uniform(kernel.support(h));
//! let mut nl = isph_neighbours::build(&pos, &sources, &domain, cutoff, true)?;
//! nl.retain_pairs(|a, src, r_ab| im.keep(a, src as usize, r_ab));
//! // image velocities (β rule) and pressures (the parents')
//! let u_img = sba.velocities(&im, &pos, &vel);
//! assert!(im.pressures(&p).iter().all(|&q| q == 1.0));
//!
//! // body force by the pair sums, from the driver's per-pair kernel terms
//! let grad: Vec<DVec2> = (0..nl.index.len())
//!     .map(|k| kernel.grad(nl.r_ab[k], nl.dist[k], h))
//!     .collect();
//! let morris: Vec<f64> = (0..nl.index.len())
//!     .map(|k| nl.r_ab[k].dot(grad[k]) / (nl.dist[k].powi(2) + 0.01 * h * h))
//!     .collect();
//! let fluid = FluidState { vel: &vel, p: &p, m: &m, rho: &rho, nu: &nu };
//! let pairs = image_pairs_from_csr(n, &nl.offsets, &nl.index, &grad, &morris);
//! let f_pair = sba.body_forces(&im, &fluid, &u_img, pairs);
//! // or by the surface integral of the traction
//! let surf = SurfaceFluid { pos: &pos, vel: &vel, p: &p, m: &m, rho: &rho, h: &hh, nu: &nu };
//! let f_surf = sba.surface_forces(&im, &surf, &u_img, &kernel, 0.5 * dx)?;
//! assert!(f_pair[0].total().length() < 1e-10 && f_surf[0].total().length() < 1e-10);
//!
//! // move the body for the next step, and check that no particle is inside it
//! sba.set_pose(0, DVec2::new(0.005, 0.0), 0.01)?;
//! sba.set_velocity(0, DVec2::new(0.5, 0.0), 1.0)?;
//! sba.check_penetration(&pos, &domain)?;
//! # Ok(())
//! # }
//! ```
//!
//! # Code layout
//!
//! `mod.rs`: the public types, the [`SegmentedBoundary`] and
//! [`SegmentedImages`] structs, construction and body motion;
//! `geometry.rs`: [`Segment`], [`Body`]; `shapes.rs`: the outlines of
//! circles, ellipses, NACA four-digit aerofoils and rectangles tessellated at
//! the particle spacing, and the validation of any outline as a simple
//! polygon ([`shapes`]); `zones.rs`:
//! zone assignment and the pair filter ([`SegmentedImages::keep`]);
//! `images.rs`: building and updating the images, their β-rule velocities;
//! `penetration.rs`: penetration checks and reflection; `forces.rs`: the
//! pair-sum body forces; `surface.rs`: the surface-integral forces.

mod forces;
mod geometry;
mod images;
mod motion;
mod penetration;
pub mod shapes;
mod surface;
mod zones;

pub use forces::{image_pairs_from_csr, BodyForce, FluidState, ImagePair};
pub use geometry::{point_in_polygon, polygon_distance, Body, Segment};
pub use motion::{Harmonic, MotionError, PrescribedMotion};
pub use shapes::{validate_outline, ShapeError};
pub use surface::{SurfaceFluid, SurfaceGradient, SurfaceOptions, SurfacePressure, SurfaceSample};

use crate::{BetaRule, BoundaryError};
use geometry::validate_shape;
use glam::DVec2;
use isph_core::Domain;
use serde::{Deserialize, Serialize};

/// Zone of a fluid particle that is not near any body.
pub const NO_SEGMENT: u32 = u32::MAX;

/// A body outline in its own frame: a closed polygon (the last vertex
/// connects to the first), any orientation, at least three vertices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyShape {
    pub vertices: Vec<DVec2>,
}

/// Pose and rigid motion of a body: world position of the body-frame origin
/// `centre` (also the reference point of the rotation and the torque),
/// angle `angle` (rad, counter-clockwise), translational `velocity` and
/// angular velocity `omega` (rad/s, counter-clockwise), and their rates
/// `acceleration` and `alpha` (zero for a body at rest or in steady motion).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BodyState {
    pub centre: DVec2,
    pub angle: f64,
    pub velocity: DVec2,
    pub omega: f64,
    #[serde(default)]
    pub acceleration: DVec2,
    #[serde(default)]
    pub alpha: f64,
}

impl BodyState {
    /// A body at rest at `centre`, unrotated.
    pub fn at(centre: DVec2) -> Self {
        Self {
            centre,
            ..Self::default()
        }
    }

    /// Rigid-body velocity `v + ω × (x − x_c)` of the material point at `x`.
    #[inline]
    pub fn velocity_at(&self, x: DVec2) -> DVec2 {
        self.velocity + self.omega * (x - self.centre).perp()
    }

    /// Rigid-body acceleration `a + α × r − ω² r`, `r = x − x_c`, of the
    /// material point at `x`.
    #[inline]
    pub fn acceleration_at(&self, x: DVec2) -> DVec2 {
        let r = x - self.centre;
        self.acceleration + self.alpha * r.perp() - self.omega * self.omega * r
    }

    /// Whether some material point of the body accelerates.
    pub fn accelerates(&self) -> bool {
        self.acceleration != DVec2::ZERO || self.alpha != 0.0 || self.omega != 0.0
    }
}

/// A fluid particle put back out of a body by
/// [`SegmentedBoundary::reflect_penetrations`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reflection {
    /// Index of the particle.
    pub index: usize,
    /// Body it was inside.
    pub body: usize,
    /// How far inside it was (distance to the closest segment's line).
    pub depth: f64,
}

/// Solid bodies by the segmented boundary algorithm (see module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentedBoundary {
    bodies: Vec<Body>,
    /// First global segment id of each body, plus the total at the end.
    first: Vec<u32>,
    segs: Vec<Segment>,
    /// Concave neighbours of each segment: `[at start vertex, at end vertex]`.
    concave: Vec<[u32; 2]>,
    beta: BetaRule,
}

/// Images of one build (see module docs). Image `k` is source `n_fluid + k`
/// when the driver appends the images after the fluid.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentedImages {
    /// Parent fluid particle of each image.
    pub parent: Vec<u32>,
    /// Image positions (wrapped along periodic axes).
    pub pos: Vec<DVec2>,
    /// Zone (segment id) each image serves: only targets `a` with
    /// `zone[a] == seg[k]` see image `k`.
    pub seg: Vec<u32>,
    /// Mirror line(s), segment ids: `[s, NO_SEGMENT]` for `M_s(b)`,
    /// `[s, s′]` for the double mirror `M_s(M_{s′}(b))`.
    pub reflect: Vec<[u32; 2]>,
    /// Zone of every fluid particle ([`NO_SEGMENT`] when far from all bodies).
    pub zone: Vec<u32>,
    /// Position of every zoned fluid particle unwrapped next to its body
    /// (equal to the input position for the others).
    local: Vec<DVec2>,
    segs: Vec<Segment>,
    concave: Vec<[u32; 2]>,
    /// Unwrapping reference point of each body.
    origin: Vec<DVec2>,
    domain: Domain,
}

impl SegmentedImages {
    /// Number of images.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }
    /// Number of fluid particles the images were built for.
    pub fn n_fluid(&self) -> usize {
        self.zone.len()
    }
    /// PPE unknown of each image: its parent's.
    pub fn unknowns(&self) -> &[u32] {
        &self.parent
    }
    /// Image pressures: the parents' (zero normal gradient).
    pub fn pressures(&self, p: &[f64]) -> Vec<f64> {
        self.parent.iter().map(|&b| p[b as usize]).collect()
    }
}

impl SegmentedBoundary {
    /// Validated bodies (simple polygons, finite poses) and the β rule.
    pub fn new(bodies: Vec<(BodyShape, BodyState)>, beta: BetaRule) -> Result<Self, BoundaryError> {
        let bm = match beta {
            BetaRule::SlidesMax { beta_max } | BetaRule::MorrisMin { beta_max } => beta_max,
        };
        if !(1.0..=10.0).contains(&bm) {
            return Err(BoundaryError::BadBeta(bm));
        }
        if bodies.len() >= u32::MAX as usize {
            return Err(BoundaryError::BadPolygon {
                body: bodies.len(),
                reason: "too many bodies".into(),
            });
        }
        let mut out = Vec::with_capacity(bodies.len());
        for (i, (shape, state)) in bodies.into_iter().enumerate() {
            let shape = validate_shape(i, &shape)?;
            check_state(i, &state)?;
            let mut b = Body {
                shape,
                state,
                world: Vec::new(),
                lo: DVec2::ZERO,
                hi: DVec2::ZERO,
            };
            b.place();
            out.push(b);
        }
        let total: usize = out.iter().map(|b| b.shape.len()).sum();
        if total >= u32::MAX as usize {
            return Err(BoundaryError::BadPolygon {
                body: out.len().saturating_sub(1),
                reason: "too many segments".into(),
            });
        }
        let mut me = Self {
            bodies: out,
            first: Vec::new(),
            segs: Vec::new(),
            concave: Vec::new(),
            beta,
        };
        me.rebuild_segments();
        Ok(me)
    }

    fn rebuild_segments(&mut self) {
        self.first.clear();
        self.segs.clear();
        self.concave.clear();
        for (bi, b) in self.bodies.iter().enumerate() {
            let f = self.segs.len() as u32;
            self.first.push(f);
            let v = &b.world;
            let n = v.len();
            for i in 0..n {
                self.segs
                    .push(Segment::new(v[i], v[(i + 1) % n], bi as u32));
            }
            for i in 0..n {
                let prev = (i + n - 1) % n;
                let next = (i + 1) % n;
                let s = &self.segs[f as usize + i];
                // concave vertex: the outline turns clockwise (fluid wedge < π)
                let at_start = s.t.perp_dot(self.segs[f as usize + prev].t) > 1e-12;
                let at_end = self.segs[f as usize + next].t.perp_dot(s.t) > 1e-12;
                self.concave.push([
                    if at_start {
                        f + prev as u32
                    } else {
                        NO_SEGMENT
                    },
                    if at_end { f + next as u32 } else { NO_SEGMENT },
                ]);
            }
        }
        self.first.push(self.segs.len() as u32);
    }

    /// The bodies.
    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }
    /// All segments (body 0's first, in outline order), world coordinates.
    pub fn segments(&self) -> &[Segment] {
        &self.segs
    }
    /// Global segment ids of body `body` (`None` if there is no such body).
    pub fn segment_range(&self, body: usize) -> Option<std::ops::Range<u32>> {
        (body < self.bodies.len()).then(|| self.first[body]..self.first[body + 1])
    }
    /// The β rule.
    pub fn beta(&self) -> BetaRule {
        self.beta
    }

    /// Move body `body` to `centre` with angle `angle` (rad).
    pub fn set_pose(
        &mut self,
        body: usize,
        centre: DVec2,
        angle: f64,
    ) -> Result<(), BoundaryError> {
        self.update_state(body, |st| BodyState {
            centre,
            angle,
            ..st
        })?;
        self.bodies[body].place();
        self.rebuild_segments();
        Ok(())
    }

    /// Set the whole state (pose and velocities) of each listed body, then
    /// place the outlines and rebuild the segments once.
    pub fn set_states(&mut self, states: &[(usize, BodyState)]) -> Result<(), BoundaryError> {
        for &(body, st) in states {
            self.update_state(body, |_| st)?;
            self.bodies[body].place();
        }
        self.rebuild_segments();
        Ok(())
    }

    /// Set the translational and angular velocity of body `body`.
    pub fn set_velocity(
        &mut self,
        body: usize,
        velocity: DVec2,
        omega: f64,
    ) -> Result<(), BoundaryError> {
        self.update_state(body, |st| BodyState {
            velocity,
            omega,
            ..st
        })
    }

    /// Replace the state of body `body` by `f(state)` after validating it.
    fn update_state(
        &mut self,
        body: usize,
        f: impl FnOnce(BodyState) -> BodyState,
    ) -> Result<(), BoundaryError> {
        let n = self.bodies.len();
        let b = self
            .bodies
            .get_mut(body)
            .ok_or(BoundaryError::UnknownBody { body, n })?;
        let st = f(b.state);
        check_state(body, &st)?;
        b.state = st;
        Ok(())
    }
}

fn check_state(body: usize, s: &BodyState) -> Result<(), BoundaryError> {
    if s.centre.is_finite()
        && s.angle.is_finite()
        && s.velocity.is_finite()
        && s.omega.is_finite()
        && s.acceleration.is_finite()
        && s.alpha.is_finite()
    {
        Ok(())
    } else {
        Err(BoundaryError::NonFinitePose { body })
    }
}

#[cfg(test)]
mod tests;
