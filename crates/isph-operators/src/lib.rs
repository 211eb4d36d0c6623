//! # isph-operators
//!
//! Discrete SPH operators evaluated on a CSR
//! [`NeighbourList`](isph_neighbours::NeighbourList) whose targets
//! are the particles being updated and whose sources are every particle they
//! interact with (fluid, wall images, buffers). Notation of the baseline
//! scheme (`docs/scheme.md#notation`): pair `a`–`b`, `r_ab = r_a − r_b`, `W_ab = W(|r_ab|, h_ab)` with
//! `h_ab = (h_a + h_b)/2`, `V_b = m_b/ρ_b`, `η² = 10⁻⁴ h_ab²` by default (see [`ETA2_DEFAULT`]).
//!
//! | operator | formula | reference |
//! | --- | --- | --- |
//! | [`viscous_laplacian`] | `Σ_b m_b (ν_a+ν_b) (r_ab·∇_aW_ab) / (ρ_b (r_ab²+η²)) (u_a − u_b)` | Morris, Fox & Zhu (1997) doi:10.1006/jcph.1997.5776 |
//! | [`viscous_laplacian_corrected`] | `−2 Σ_b V_b (ν_a+ν_b) F_ab (u_a − u_b − r_ab·(∇u)_a) / Σ_b V_b F_ab r_ab²`, `F_ab = r_ab·∇_aW_ab/(r_ab²+η²)` | first-order correction of Fatehi & Manzari (2011), Comput. Math. Appl. 61:482–498, doi:10.1016/j.camwa.2010.11.028 (trace normalisation, see fn doc) |
//! | [`divergence`](fn@divergence) | `Σ_b V_b (u_b − u_a)·∇_aW_ab` | Cummins & Rudman (1999) doi:10.1006/jcph.1999.6246 |
//! | [`gradient`](fn@gradient) | `Σ_b V_b (f_b − f_a) ∇_aW_ab` | idem |
//! | [`ppe_couplings`] | `(L p)_a = Σ_b c_ab (p_a − p_b)`, `c_ab = −2 m_b (r_ab·∇_aW_ab) / (ρ_a ρ_b (r_ab²+η²))` i.e. `L = −∇·(1/ρ ∇)` | Shao & Lo (2003) doi:10.1016/S0309-1708(03)00030-7 |
//! | [`shifting`](fn@shifting) | modified Xu et al. (2009) doi:10.1016/j.jcp.2009.05.032, slides "Particle shifting" (see fn doc) | Khorasanizade & Sousa (2014) doi:10.1002/fld.3949 |
//! | [`shepard`] | `Σ_b V_b f_b W_ab / Σ_b V_b W_ab` | Shepard (1968) |
//! | [`interpolate_mls`] | moving least squares, linear or quadratic basis, weights `V_b W_ab` | Lancaster & Šalkauskas (1981) doi:10.1090/S0025-5718-1981-0616367-1 |
//!
//! Every operator is parallel over targets (rayon) and deterministic: each
//! target sums its own pairs in list order.
//!
//! Validation status: unit-tested against analytic fields on square and
//! jittered lattices with observed convergence orders (`cargo test -p
//! isph-operators -- --nocapture` prints the tables; see
//! `docs/kernels-and-operators.md#accuracy-on-a-lattice-and-on-disordered-particles`).
//!
//! # Example
//!
//! The SPH gradient of the linear field `f = 3x − 2y` on a square lattice,
//! at the particles whose support lies inside the lattice:
//!
//! ```rust
//! use glam::DVec2;
//! use isph_core::Domain;
//! use isph_kernels::{Kernel, KernelChoice};
//! use isph_neighbours::{build, Cutoff};
//! use isph_operators::{apply_correction, gradient, gradient_correction, SphContext, ETA2_DEFAULT};
//!
//! let (n, dx) = (20, 0.05);
//! let kernel = KernelChoice::WendlandC2;
//! let h = 1.5 * dx;
//! let pos: Vec<DVec2> = (0..n * n)
//!     .map(|k| DVec2::new((k % n) as f64 + 0.5, (k / n) as f64 + 0.5) * dx)
//!     .collect();
//! let domain = Domain::new(DVec2::ZERO, DVec2::ONE, [false, false]).unwrap();
//! let nl = build(&pos, &pos, &domain, Cutoff::Uniform(kernel.support(h)), true).unwrap();
//! let (hs, m, rho) = (vec![h; n * n], vec![dx * dx; n * n], vec![1.0; n * n]);
//! let ctx = SphContext {
//!     kernel,
//!     nl: &nl,
//!     h_t: &hs,
//!     rho_t: &rho,
//!     h_s: &hs,
//!     m_s: &m,
//!     rho_s: &rho,
//!     eta2: ETA2_DEFAULT,
//!     pairs: None,
//! };
//! let f: Vec<f64> = pos.iter().map(|p| 3.0 * p.x - 2.0 * p.y).collect();
//! let exact = DVec2::new(3.0, -2.0);
//! let inside = |p: DVec2| (p.min_element() > h * 2.0) && (p.max_element() < 1.0 - h * 2.0);
//!
//! let mut g = gradient(&ctx, &f, &f);
//! for (g, p) in g.iter().zip(&pos).filter(|(_, p)| inside(**p)) {
//!     // the lattice moment Σ V_b r_ab ⊗ ∇W_ab of the Wendland C2 at h/Δx = 1.5
//!     // is 0.26 % off −I (docs/kernels-and-operators.md): the gradient is off by as much
//!     assert!((*g - exact).length() < 5e-3 * exact.length(), "{p}: {g}");
//! }
//! // the kernel-gradient correction makes it exact for linear fields …
//! apply_correction(&gradient_correction(&ctx), &mut g);
//! // … up to the edges; the four corner particles see less than a quarter
//! // of a support, where `gradient_correction` leaves the gradient uncorrected
//! let corner = |p: DVec2| (p - DVec2::splat(0.5)).abs().min_element() > 0.45;
//! for (g, p) in g.iter().zip(&pos).filter(|(_, p)| !corner(**p)) {
//!     // round-off of sums of O(1/Δx) terms
//!     assert!((*g - exact).length() < 1e-10, "{p}: {g}");
//! }
//! ```

mod context;
mod divergence;
mod gradient;
mod interpolate;
mod ppe;
mod shifting;
mod viscous;

pub use context::{PairTerms, SphContext, ETA2_DEFAULT};
pub use divergence::divergence;
pub use gradient::{apply_correction, gradient, gradient_correction, velocity_gradient};
pub use interpolate::{interpolate_mls, shepard, Interpolated, MlsBasis};
pub use ppe::{kernel_sum, ppe_couplings, ppe_couplings_into, ppe_known_terms, PpeCouplings};
pub use shifting::{
    shifting, shifting_with_gradients, LocalSpeed, ShiftFields, ShiftUpdate, ShiftingParams,
};
pub use viscous::{viscous_laplacian, viscous_laplacian_corrected, ViscousOperator};

#[cfg(test)]
mod tests;
