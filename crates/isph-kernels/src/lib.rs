//! # isph-kernels
//!
//! Two-dimensional SPH smoothing kernels `W(r, h)` and their gradients,
//! normalised so that `∫ W dA = 1` in the plane.
//!
//! | type | support | normalisation α_d | reference |
//! | --- | --- | --- | --- |
//! | [`KernelWendlandC2`] (default) | 2h | 7 / (4π h²) | Wendland (1995) doi:10.1007/BF02123482 |
//! | [`KernelCubicSpline`] | 2h | 10 / (7π h²) | Monaghan & Lattanzio (1985) |
//! | [`KernelQuinticSpline`] | 3h | 7 / (478π h²) | Morris, Fox & Zhu (1997) doi:10.1006/jcph.1997.5776 |
//!
//! With `q = r/h`:
//! * Wendland C2: `W = α (1 − q/2)⁴ (2q + 1)`, `q < 2`;
//! * cubic: `W = α (1 − 1.5q² + 0.75q³)` for `q < 1`, `α (2 − q)³/4` for `1 ≤ q < 2`;
//! * quintic: `W = α [(3−q)⁵₊ − 6(2−q)⁵₊ + 15(1−q)⁵₊]`.
//!
//! Variable smoothing length (particle splitting) uses the arithmetic mean
//! [`h_ab`]` = (h_a + h_b)/2`, which keeps pair interactions symmetric.
//!
//! The gradient convention is `∇_a W_ab = (r_ab / r) dW/dr` with
//! `r_ab = r_a − r_b`, so `∇_a W_ab = −∇_b W_ab` (antisymmetric).
//!
//! Validation status: unit-tested (normalisation and zero mean gradient by
//! quadrature, compact support, analytic derivative against finite
//! differences, antisymmetry, lattice moment `Σ V_b r_ab ⊗ ∇W_ab ≈ −I`).
//!
//! # Example
//!
//! The sum of `W Δx²` over a square lattice approximates `∫ W dA = 1`, and
//! the gradient is the derivative of `W` with respect to the first
//! particle's position:
//!
//! ```rust
//! use glam::DVec2;
//! use isph_kernels::{Kernel, KernelChoice};
//!
//! let k = KernelChoice::WendlandC2;
//! let dx = 0.1;
//! let h = 1.5 * dx;
//! assert_eq!(k.support(h), 2.0 * h);
//! assert_eq!(k.w(2.0 * h, h), 0.0); // compact support
//!
//! // Shepard sum Σ_b W(|r_ab|, h) V_b around a lattice node, V_b = Δx²
//! let reach = (k.support(h) / dx).ceil() as i32;
//! let mut sum = 0.0;
//! for i in -reach..=reach {
//!     for j in -reach..=reach {
//!         let r_ab = -DVec2::new(i as f64, j as f64) * dx;
//!         sum += k.w(r_ab.length(), h) * dx * dx;
//!     }
//! }
//! // the lattice sum of the Wendland C2 at h/Δx = 1.5 is 0.51 % above 1
//! // (quadrature error); a wrong normalisation constant would miss by far more
//! assert!((sum - 1.0).abs() < 0.01, "Σ W V = {sum}");
//!
//! // ∇_a W_ab against a central difference in the position of a
//! let (r_a, r_b) = (DVec2::new(0.03, -0.02), DVec2::new(-0.1, 0.05));
//! let w_at = |ra: DVec2| k.w((ra - r_b).length(), h);
//! let r_ab = r_a - r_b;
//! let g = k.grad(r_ab, r_ab.length(), h);
//! let e = 1e-6 * h;
//! let fd = DVec2::new(
//!     w_at(r_a + DVec2::X * e) - w_at(r_a - DVec2::X * e),
//!     w_at(r_a + DVec2::Y * e) - w_at(r_a - DVec2::Y * e),
//! ) / (2.0 * e);
//! // central-difference truncation O(e²) plus cancellation ~1e-16 W/e: ≪ 1e-6 relative
//! assert!((fd - g).length() < 1e-6 * g.length(), "{fd} vs {g}");
//! // antisymmetry: ∇_a W_ab = −∇_b W_ab
//! assert_eq!(k.grad(-r_ab, r_ab.length(), h), -g);
//! ```

use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A radially symmetric 2-D smoothing kernel.
pub trait Kernel: Send + Sync {
    /// Support radius in units of h (κ: W = 0 for r ≥ κh).
    fn kappa(&self) -> f64;
    /// Kernel value W(r, h).
    fn w(&self, r: f64, h: f64) -> f64;
    /// Radial derivative dW/dr (≤ 0).
    fn dw_dr(&self, r: f64, h: f64) -> f64;
    /// Support radius κh.
    #[inline]
    fn support(&self, h: f64) -> f64 {
        self.kappa() * h
    }
    /// `(dW/dr) / r` for `r > 0`, the factor of the gradient
    /// `∇_aW_ab = r_ab (dW/dr)/r`. Kernels override it with a form that
    /// needs fewer divisions (it is evaluated for every pair of every step).
    #[inline]
    fn grad_factor(&self, r: f64, h: f64) -> f64 {
        self.dw_dr(r, h) / r
    }
    /// [`grad_factor`](Self::grad_factor) given `inv_h = 1/h` as well (pair
    /// loops with a uniform `h` compute the reciprocal once per target). The
    /// kernels here return exactly `grad_factor(r, h)` when `inv_h == 1.0 / h`.
    #[inline]
    fn grad_factor_inv(&self, r: f64, h: f64, inv_h: f64) -> f64 {
        let _ = inv_h;
        self.grad_factor(r, h)
    }
    /// Gradient ∇_a W_ab for the displacement `r_ab = r_a − r_b` of length `r`.
    #[inline]
    fn grad(&self, r_ab: DVec2, r: f64, h: f64) -> DVec2 {
        if r > 0.0 {
            r_ab * self.grad_factor(r, h)
        } else {
            DVec2::ZERO
        }
    }
}

/// Symmetrised smoothing length of a pair, `(h_a + h_b) / 2`.
#[inline]
pub fn h_ab(h_a: f64, h_b: f64) -> f64 {
    0.5 * (h_a + h_b)
}

/// Wendland C2 kernel (2-D), support 2h.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelWendlandC2;

impl Kernel for KernelWendlandC2 {
    #[inline]
    fn kappa(&self) -> f64 {
        2.0
    }
    #[inline]
    fn w(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 2.0 {
            return 0.0;
        }
        let a = 7.0 / (4.0 * PI * h * h);
        let t = 1.0 - 0.5 * q;
        let t2 = t * t;
        a * t2 * t2 * (2.0 * q + 1.0)
    }
    #[inline]
    fn dw_dr(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 2.0 {
            return 0.0;
        }
        let a = 7.0 / (4.0 * PI * h * h);
        let t = 1.0 - 0.5 * q;
        -5.0 * a * q * t * t * t / h
    }
    /// `−(35/4π) (1 − q/2)³ / h⁴`: one division.
    #[inline]
    fn grad_factor(&self, r: f64, h: f64) -> f64 {
        self.grad_factor_inv(r, h, 1.0 / h)
    }
    #[inline]
    fn grad_factor_inv(&self, r: f64, _h: f64, ih: f64) -> f64 {
        let q = r * ih;
        if q >= 2.0 {
            return 0.0;
        }
        let t = 1.0 - 0.5 * q;
        let ih2 = ih * ih;
        (-35.0 / (4.0 * PI)) * (t * t * t) * (ih2 * ih2)
    }
}

/// Cubic B-spline kernel (2-D), support 2h.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelCubicSpline;

impl Kernel for KernelCubicSpline {
    #[inline]
    fn kappa(&self) -> f64 {
        2.0
    }
    #[inline]
    fn w(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        let a = 10.0 / (7.0 * PI * h * h);
        if q < 1.0 {
            a * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        } else if q < 2.0 {
            let t = 2.0 - q;
            a * 0.25 * t * t * t
        } else {
            0.0
        }
    }
    #[inline]
    fn dw_dr(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        let a = 10.0 / (7.0 * PI * h * h);
        if q < 1.0 {
            a * (-3.0 * q + 2.25 * q * q) / h
        } else if q < 2.0 {
            let t = 2.0 - q;
            -a * 0.75 * t * t / h
        } else {
            0.0
        }
    }
    /// `(10/7π)(−3 + 9q/4)/h⁴` for `q < 1`, `−(10/7π)(3/4)(2 − q)²/(h³ r)`
    /// for `1 ≤ q < 2`.
    #[inline]
    fn grad_factor(&self, r: f64, h: f64) -> f64 {
        self.grad_factor_inv(r, h, 1.0 / h)
    }
    #[inline]
    fn grad_factor_inv(&self, r: f64, _h: f64, ih: f64) -> f64 {
        let q = r * ih;
        let c = 10.0 / (7.0 * PI);
        let ih2 = ih * ih;
        if q < 1.0 {
            c * (-3.0 + 2.25 * q) * (ih2 * ih2)
        } else if q < 2.0 {
            let t = 2.0 - q;
            -0.75 * c * t * t * (ih2 * ih) / r
        } else {
            0.0
        }
    }
}

/// Quintic B-spline kernel (2-D), support 3h.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelQuinticSpline;

impl Kernel for KernelQuinticSpline {
    #[inline]
    fn kappa(&self) -> f64 {
        3.0
    }
    #[inline]
    fn w(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 3.0 {
            return 0.0;
        }
        let a = 7.0 / (478.0 * PI * h * h);
        let p5 = |x: f64| if x > 0.0 { x * x * x * x * x } else { 0.0 };
        a * (p5(3.0 - q) - 6.0 * p5(2.0 - q) + 15.0 * p5(1.0 - q))
    }
    #[inline]
    fn dw_dr(&self, r: f64, h: f64) -> f64 {
        let q = r / h;
        if q >= 3.0 {
            return 0.0;
        }
        let a = 7.0 / (478.0 * PI * h * h);
        let p4 = |x: f64| if x > 0.0 { x * x * x * x } else { 0.0 };
        -5.0 * a * (p4(3.0 - q) - 6.0 * p4(2.0 - q) + 15.0 * p4(1.0 - q)) / h
    }
    /// `−5 (7/478π) [(3−q)⁴₊ − 6(2−q)⁴₊ + 15(1−q)⁴₊] / (h³ r)`: two divisions.
    #[inline]
    fn grad_factor(&self, r: f64, h: f64) -> f64 {
        self.grad_factor_inv(r, h, 1.0 / h)
    }
    #[inline]
    fn grad_factor_inv(&self, r: f64, _h: f64, ih: f64) -> f64 {
        let q = r * ih;
        if q >= 3.0 {
            return 0.0;
        }
        let p4 = |x: f64| if x > 0.0 { x * x * x * x } else { 0.0 };
        let poly = p4(3.0 - q) - 6.0 * p4(2.0 - q) + 15.0 * p4(1.0 - q);
        (-5.0 * 7.0 / (478.0 * PI)) * poly * (ih * ih * ih) / r
    }
}

/// Run-time kernel choice (what a case file names). Dispatch is a `match` on
/// a field-less enum, which the branch predictor makes free in particle loops.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum KernelChoice {
    #[default]
    WendlandC2,
    CubicSpline,
    QuinticSpline,
}

macro_rules! dispatch {
    ($s:expr, $k:ident => $e:expr) => {
        match $s {
            KernelChoice::WendlandC2 => {
                let $k = KernelWendlandC2;
                $e
            }
            KernelChoice::CubicSpline => {
                let $k = KernelCubicSpline;
                $e
            }
            KernelChoice::QuinticSpline => {
                let $k = KernelQuinticSpline;
                $e
            }
        }
    };
}

impl Kernel for KernelChoice {
    #[inline]
    fn kappa(&self) -> f64 {
        dispatch!(self, k => k.kappa())
    }
    #[inline]
    fn w(&self, r: f64, h: f64) -> f64 {
        dispatch!(self, k => k.w(r, h))
    }
    #[inline]
    fn dw_dr(&self, r: f64, h: f64) -> f64 {
        dispatch!(self, k => k.dw_dr(r, h))
    }
    #[inline]
    fn grad_factor(&self, r: f64, h: f64) -> f64 {
        dispatch!(self, k => k.grad_factor(r, h))
    }
    #[inline]
    fn grad_factor_inv(&self, r: f64, h: f64, inv_h: f64) -> f64 {
        dispatch!(self, k => k.grad_factor_inv(r, h, inv_h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [KernelChoice; 3] = [
        KernelChoice::WendlandC2,
        KernelChoice::CubicSpline,
        KernelChoice::QuinticSpline,
    ];

    /// Midpoint quadrature over the square [-κh, κh]², n×n cells.
    fn quad(k: &KernelChoice, h: f64, n: usize) -> (f64, DVec2, [f64; 4]) {
        let r = k.support(h);
        let d = 2.0 * r / n as f64;
        let (mut s, mut g, mut m) = (0.0, DVec2::ZERO, [0.0; 4]);
        for i in 0..n {
            for j in 0..n {
                // offset so that no node sits at the origin
                let x = DVec2::new(-r + (i as f64 + 0.5) * d, -r + (j as f64 + 0.5) * d);
                let rr = x.length();
                s += k.w(rr, h) * d * d;
                let gw = k.grad(x, rr, h);
                g += gw * d * d;
                // ∫ x ⊗ ∇W dA = −I
                m[0] += x.x * gw.x * d * d;
                m[1] += x.x * gw.y * d * d;
                m[2] += x.y * gw.x * d * d;
                m[3] += x.y * gw.y * d * d;
            }
        }
        (s, g, m)
    }

    #[test]
    fn normalised_zero_mean_gradient_unit_moment() {
        for k in ALL {
            for h in [0.37, 1.0, 2.5] {
                let (s, g, m) = quad(&k, h, 800);
                // midpoint rule on 800² cells of a C² (at least) kernel: error ≪ 1e-5
                assert!((s - 1.0).abs() < 1e-5, "{k:?} h={h}: ∫W = {s}");
                // symmetric grid: the gradient integral cancels to round-off
                assert!(g.length() < 1e-10 / h, "{k:?}: ∫∇W = {g:?}");
                // same quadrature accuracy as ∫W
                assert!(
                    (m[0] + 1.0).abs() < 1e-4 && (m[3] + 1.0).abs() < 1e-4,
                    "{k:?}: {m:?}"
                );
                assert!(m[1].abs() < 1e-10 && m[2].abs() < 1e-10);
            }
        }
    }

    #[test]
    fn compact_support_and_positivity() {
        for k in ALL {
            let h = 0.5; // exact in binary so that r/h at r = κh is exactly κ
            let rs = k.support(h);
            assert_eq!(k.w(rs, h), 0.0);
            assert_eq!(k.w(rs * 1.0001, h), 0.0);
            assert_eq!(k.dw_dr(rs, h), 0.0);
            assert_eq!(k.dw_dr(5.0 * rs, h), 0.0);
            for i in 0..1000 {
                let r = rs * i as f64 / 1000.0;
                assert!(k.w(r, h) > 0.0, "{k:?} W({r}) not positive inside support");
                assert!(k.dw_dr(r, h) <= 0.0, "{k:?} W increasing at {r}");
            }
        }
    }

    #[test]
    fn derivative_matches_finite_difference() {
        for k in ALL {
            let h = 1.3;
            for i in 1..300 {
                let r = k.support(h) * i as f64 / 300.0;
                let e = 1e-6;
                let fd = (k.w(r + e, h) - k.w(r - e, h)) / (2.0 * e);
                // central difference error O(e²·W''') plus cancellation ~1e-16/e: ≪ 1e-7
                assert!(
                    (fd - k.dw_dr(r, h)).abs() < 1e-7,
                    "{k:?} r={r}: fd {fd} vs {}",
                    k.dw_dr(r, h)
                );
            }
        }
    }

    #[test]
    fn gradient_is_antisymmetric() {
        for k in ALL {
            let rab = DVec2::new(0.3, -0.45);
            let r = rab.length();
            assert_eq!(k.grad(rab, r, 0.5), -k.grad(-rab, r, 0.5));
            assert_eq!(k.grad(DVec2::ZERO, 0.0, 0.5), DVec2::ZERO);
        }
    }

    #[test]
    fn lattice_moment_is_minus_identity() {
        // Σ_b V_b r_ab ⊗ ∇_a W_ab on a square lattice of spacing dx = 1
        for k in ALL {
            for (hdx, tol) in [(1.2, 0.04), (1.3, 0.04), (1.5, 0.01), (2.0, 0.002)] {
                let mut m = [0.0; 4];
                let n = 10;
                for i in -n..=n {
                    for j in -n..=n {
                        let rab = -DVec2::new(i as f64, j as f64);
                        let r = rab.length();
                        let g = k.grad(rab, r, hdx);
                        m[0] += rab.x * g.x;
                        m[1] += rab.x * g.y;
                        m[2] += rab.y * g.x;
                        m[3] += rab.y * g.y;
                    }
                }
                // lattice-sum (quadrature) error: Wendland C2 is 3.6 % low at h/dx = 1.2 and 2.6 % at
                // 1.3, all kernels are within 1 % from h/dx = 1.5 and 0.2 % at 2.0 (measured table in
                // docs/kernels-and-operators.md#accuracy-on-a-lattice-and-on-disordered-particles);
                // tol fails if the normalisation or gradient were wrong.
                assert!(
                    (m[0] + 1.0).abs() < tol && (m[3] + 1.0).abs() < tol,
                    "{k:?} h/dx={hdx}: {m:?}"
                );
                assert!(m[1].abs() < 1e-12 && m[2].abs() < 1e-12);
            }
        }
    }

    #[test]
    fn variable_h_is_symmetric() {
        assert_eq!(h_ab(0.1, 0.3), h_ab(0.3, 0.1));
        assert!((h_ab(0.1, 0.3) - 0.2).abs() < 1e-15);
    }

    #[test]
    fn grad_factor_matches_dw_dr_over_r() {
        for k in ALL {
            for h in [0.37, 1.0, 2.5] {
                // near the edge of the support (1 − q/2)³ amplifies the
                // rounding of q, and near r = 0 the quintic's polynomial
                // cancels, so compare relative to the peak value
                let scale = (k.dw_dr(0.01 * h, h) / (0.01 * h)).abs();
                for i in 1..400 {
                    let r = k.support(h) * i as f64 / 399.0;
                    let want = k.dw_dr(r, h) / r;
                    let got = k.grad_factor(r, h);
                    assert_eq!(got, k.grad_factor_inv(r, h, 1.0 / h));
                    assert!(
                        (got - want).abs() <= 1e-11 * scale,
                        "{k:?} h={h} r={r}: {got} vs {want}"
                    );
                }
                assert_eq!(k.grad(DVec2::ZERO, 0.0, h), DVec2::ZERO);
            }
        }
    }
}
