//! Geometry of the bodies: boundary segments ([`Segment`]), rigid bodies
//! ([`Body`]) placed by their pose, and the validation of an outline as a
//! simple polygon.

use super::{BodyShape, BodyState};
use crate::BoundaryError;
use glam::DVec2;

/// One boundary segment in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start vertex.
    pub a: DVec2,
    /// End vertex.
    pub b: DVec2,
    /// Unit tangent `(b − a)/|b − a|`.
    pub t: DVec2,
    /// Unit normal pointing into the fluid.
    pub n: DVec2,
    /// Length `|b − a|`.
    pub len: f64,
    /// Index of the body the segment belongs to.
    pub body: u32,
}

impl Segment {
    pub(super) fn new(a: DVec2, b: DVec2, body: u32) -> Self {
        let d = b - a;
        let len = d.length();
        let t = d / len;
        // counter-clockwise polygon: the outward normal is the tangent turned clockwise
        Self {
            a,
            b,
            t,
            n: DVec2::new(t.y, -t.x),
            len,
            body,
        }
    }
    /// Signed distance to the segment's line (positive on the fluid side).
    #[inline]
    pub fn signed_distance(&self, p: DVec2) -> f64 {
        (p - self.a).dot(self.n)
    }
    /// Tangential parameter of the foot point (0 at `a`, `len` at `b`).
    #[inline]
    pub fn param(&self, p: DVec2) -> f64 {
        (p - self.a).dot(self.t)
    }
    /// Mirror image of `p` across the segment's line.
    #[inline]
    pub fn mirror(&self, p: DVec2) -> DVec2 {
        p - 2.0 * self.signed_distance(p) * self.n
    }
    /// Foot point of `p` on the segment's line.
    #[inline]
    pub fn foot(&self, p: DVec2) -> DVec2 {
        p - self.signed_distance(p) * self.n
    }
    /// Euclidean distance from `p` to the closed segment.
    #[inline]
    pub fn distance(&self, p: DVec2) -> f64 {
        let tau = self.param(p);
        if tau <= 0.0 {
            (p - self.a).length()
        } else if tau >= self.len {
            (p - self.b).length()
        } else {
            self.signed_distance(p).abs()
        }
    }
    /// Whether the foot point of `p` lies on the segment.
    #[inline]
    pub(super) fn foot_on(&self, p: DVec2) -> bool {
        let tau = self.param(p);
        (0.0..=self.len).contains(&tau)
    }
    /// Whether `p` is in the shadow (behind the line, foot on the segment).
    #[inline]
    pub fn in_shadow(&self, p: DVec2) -> bool {
        self.signed_distance(p) < 0.0 && self.foot_on(p)
    }
}

/// A rigid body: outline (body frame, counter-clockwise), state, and the
/// world-frame vertices of the current pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub(super) shape: Vec<DVec2>,
    pub(super) state: BodyState,
    pub(super) world: Vec<DVec2>,
    pub(super) lo: DVec2,
    pub(super) hi: DVec2,
}

impl Body {
    /// Vertices in the body frame (counter-clockwise).
    pub fn shape(&self) -> &[DVec2] {
        &self.shape
    }
    /// Vertices in world coordinates (counter-clockwise).
    pub fn vertices(&self) -> &[DVec2] {
        &self.world
    }
    /// Pose and motion.
    pub fn state(&self) -> &BodyState {
        &self.state
    }
    /// World bounding box `(lo, hi)` of the outline.
    pub fn bounding_box(&self) -> (DVec2, DVec2) {
        (self.lo, self.hi)
    }
    /// Whether `p` (world, unwrapped) is strictly inside the polygon
    /// (crossing-number test; points on the outline count as outside).
    pub fn contains(&self, p: DVec2) -> bool {
        if p.x <= self.lo.x || p.x >= self.hi.x || p.y <= self.lo.y || p.y >= self.hi.y {
            return false;
        }
        point_in_polygon(&self.world, p)
    }
    pub(super) fn place(&mut self) {
        let (s, c) = self.state.angle.sin_cos();
        let x0 = self.state.centre;
        self.world = self
            .shape
            .iter()
            .map(|v| x0 + DVec2::new(c * v.x - s * v.y, s * v.x + c * v.y))
            .collect();
        self.lo = self.world.iter().copied().fold(DVec2::INFINITY, DVec2::min);
        self.hi = self
            .world
            .iter()
            .copied()
            .fold(DVec2::NEG_INFINITY, DVec2::max);
    }
}

/// Whether `p` lies inside the closed polygon `v` (crossing-number test;
/// either orientation).
pub fn point_in_polygon(v: &[DVec2], p: DVec2) -> bool {
    let mut inside = false;
    let n = v.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (v[i], v[j]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
            if p.x < x {
                inside = !inside;
            }
        }
        j = i;
    }
    inside
}

/// Euclidean distance between the closed polygons `a` and `b` (vertex
/// lists, either orientation): 0 when their outlines cross or one lies
/// inside the other.
pub fn polygon_distance(a: &[DVec2], b: &[DVec2]) -> f64 {
    let edges = |v: &[DVec2]| -> Vec<(DVec2, DVec2)> {
        (0..v.len()).map(|i| (v[i], v[(i + 1) % v.len()])).collect()
    };
    let (ea, eb) = (edges(a), edges(b));
    if ea.iter().any(|&(p0, p1)| {
        eb.iter()
            .any(|&(q0, q1)| super::shapes::segments_intersect(p0, p1, q0, q1))
    }) || a.first().is_some_and(|&p| point_in_polygon(b, p))
        || b.first().is_some_and(|&p| point_in_polygon(a, p))
    {
        return 0.0;
    }
    // disjoint segments: the closest pair has a vertex at one end
    let to_segment = |p: DVec2, (s0, s1): (DVec2, DVec2)| {
        let d = s1 - s0;
        let tau = ((p - s0).dot(d) / d.length_squared()).clamp(0.0, 1.0);
        (p - (s0 + tau * d)).length()
    };
    let one_way = |v: &[DVec2], e: &[(DVec2, DVec2)]| {
        v.iter()
            .flat_map(|&p| e.iter().map(move |&s| to_segment(p, s)))
            .fold(f64::INFINITY, f64::min)
    };
    one_way(a, &eb).min(one_way(b, &ea))
}

pub(super) fn validate_shape(body: usize, shape: &BodyShape) -> Result<Vec<DVec2>, BoundaryError> {
    super::shapes::validate_outline(&shape.vertices).map_err(|e| BoundaryError::BadPolygon {
        body,
        reason: e.to_string(),
    })
}
