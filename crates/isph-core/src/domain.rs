use crate::{CoreError, DVec2};
use serde::{Deserialize, Serialize};

/// Axis-aligned computational domain `[lo, hi)` with optional periodicity per
/// axis.
///
/// Along a periodic axis positions are wrapped into `[lo, hi)` and
/// displacements use the minimum-image convention. Along a non-periodic axis
/// the box is only a bound used for sanity checks (particle escape) and for
/// the neighbour-search grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Domain {
    pub lo: DVec2,
    pub hi: DVec2,
    pub periodic: [bool; 2],
}

impl Domain {
    /// A validated domain.
    pub fn new(lo: DVec2, hi: DVec2, periodic: [bool; 2]) -> Result<Self, CoreError> {
        if !(lo.is_finite() && hi.is_finite() && lo.x < hi.x && lo.y < hi.y) {
            return Err(CoreError::InvalidDomain { lo, hi });
        }
        Ok(Self { lo, hi, periodic })
    }

    /// Edge lengths.
    #[inline]
    pub fn size(&self) -> DVec2 {
        self.hi - self.lo
    }

    /// Wrap a position into the box along the periodic axes.
    #[inline]
    pub fn wrap(&self, mut p: DVec2) -> DVec2 {
        let l = self.size();
        if self.periodic[0] {
            p.x = wrap_1d(p.x, self.lo.x, l.x);
        }
        if self.periodic[1] {
            p.y = wrap_1d(p.y, self.lo.y, l.y);
        }
        p
    }

    /// Minimum-image form of a displacement `d = r_a - r_b`.
    #[inline]
    pub fn min_image(&self, mut d: DVec2) -> DVec2 {
        let l = self.size();
        if self.periodic[0] {
            d.x = min_image_1d(d.x, l.x);
        }
        if self.periodic[1] {
            d.y = min_image_1d(d.y, l.y);
        }
        d
    }

    /// Whether `p` lies inside the box (periodic axes always count as inside).
    #[inline]
    pub fn contains(&self, p: DVec2) -> bool {
        (self.periodic[0] || (p.x >= self.lo.x && p.x <= self.hi.x))
            && (self.periodic[1] || (p.y >= self.lo.y && p.y <= self.hi.y))
    }
}

/// `d − l·round(d/l)` (round half away from zero). The common cases
/// `|d| < 1.5 l` (displacements of wrapped positions) are decided by
/// comparisons with `l/2` and `3l/2`, which avoids the software `round`
/// call and the division in pair loops. The result equals the general
/// formula except for `d` within an ulp of an odd multiple of `l/2`, where
/// both images are equally near.
#[inline]
fn min_image_1d(d: f64, l: f64) -> f64 {
    let half = 0.5 * l;
    if d.abs() < half {
        d
    } else if d >= half && d < 3.0 * half {
        d - l
    } else if d <= -half && d > -3.0 * half {
        d + l
    } else {
        d - l * (d / l).round()
    }
}

#[inline]
fn wrap_1d(x: f64, lo: f64, l: f64) -> f64 {
    let mut y = x - lo;
    y -= l * (y / l).floor();
    // floor can return l exactly through rounding for tiny negative y.
    if y >= l {
        y -= l;
    }
    if y < 0.0 {
        y = 0.0;
    }
    lo + y
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_and_min_image() {
        let d = Domain::new(DVec2::new(0.0, -1.0), DVec2::new(2.0, 1.0), [true, false]).unwrap();
        assert_eq!(d.wrap(DVec2::new(2.5, 3.0)), DVec2::new(0.5, 3.0));
        assert_eq!(d.wrap(DVec2::new(-0.5, 0.0)), DVec2::new(1.5, 0.0));
        assert_eq!(d.wrap(DVec2::new(2.0, 0.0)).x, 0.0);
        let w = d.wrap(DVec2::new(-1e-17, 0.0)).x;
        assert!((0.0..2.0).contains(&w));
        assert_eq!(d.min_image(DVec2::new(1.5, 1.5)), DVec2::new(-0.5, 1.5));
        // every branch of the comparison form equals d − l·round(d/l)
        for i in -400..=400 {
            let x = i as f64 * 0.01 + 1e-3 * (i % 7) as f64;
            let want = x - 2.0 * (x / 2.0).round();
            assert_eq!(d.min_image(DVec2::new(x, 0.0)).x, want, "x = {x}");
        }
        for x in [1.0, -1.0, 3.0, -3.0, 0.999_999_999_999, 2.999_999_999_999] {
            assert_eq!(
                d.min_image(DVec2::new(x, 0.0)).x,
                x - 2.0 * (x / 2.0).round()
            );
        }
        assert!(d.contains(DVec2::new(10.0, 0.5)));
        assert!(!d.contains(DVec2::new(0.0, 1.5)));
    }

    #[test]
    fn rejects_empty_box() {
        assert!(Domain::new(DVec2::ZERO, DVec2::new(1.0, 0.0), [false; 2]).is_err());
        assert!(Domain::new(DVec2::ZERO, DVec2::new(f64::NAN, 1.0), [false; 2]).is_err());
    }
}
