//! The wake centreline of the first body: Shepard-interpolated u_x behind
//! its rear face, its running mean over the statistics window, and the
//! recirculation length.

use super::interpolate::interpolate;
use super::view::SimView;
use glam::DVec2;

/// Time between two samples of the mean wake centreline, in units of
/// D/U (D = `diameter` × L) (the wake of a square cylinder at Re 40 settles over
/// tens of these).
pub const WAKE_SAMPLE_INTERVAL: f64 = 0.5;

/// Running sum of the wake centreline.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub(super) struct WakeMean {
    /// Time of the next sample.
    next: f64,
    /// Σ u_x/U at each centreline point.
    sum: Vec<f64>,
    /// Number of samples.
    count: usize,
}

impl WakeMean {
    /// A mean whose first sample is due at `start`.
    pub(super) fn starting_at(start: f64) -> Self {
        Self {
            next: start,
            ..Default::default()
        }
    }

    /// Add the wake centreline to the running mean when a sample is due
    /// (every [`WAKE_SAMPLE_INTERVAL`] from the start).
    pub(super) fn sample(&mut self, sim: &SimView, diameter: f64) {
        let (t, velocity) = (sim.t(), sim.case().velocity);
        if t + 1e-12 < self.next {
            return;
        }
        let interval = WAKE_SAMPLE_INTERVAL * diameter * sim.case().length / velocity;
        while self.next <= t + 1e-12 {
            self.next += interval;
        }
        let Some(line) = wake_line(sim, diameter) else {
            return;
        };
        if self.sum.is_empty() {
            self.sum = vec![0.0; line.len()];
        }
        // (a sample with a point left without neighbours is dropped whole: the
        // sum must stay finite, it is checkpointed as JSON)
        if self.sum.len() == line.len() && line.iter().all(|l| l.1.is_finite()) {
            self.sum.iter_mut().zip(&line).for_each(|(s, l)| *s += l.1);
            self.count += 1;
        }
    }

    /// The mean centreline `(x/D, ū_x/U)` at the points `x` (None before
    /// the first sample or when the line's points changed).
    pub(super) fn mean_line(&self, x: &[f64]) -> Option<Vec<(f64, f64)>> {
        if self.count > 0 && self.sum.len() == x.len() {
            Some(
                x.iter()
                    .zip(&self.sum)
                    .map(|(&x, &s)| (x, s / self.count as f64))
                    .collect(),
            )
        } else {
            None
        }
    }

    pub(super) fn count(&self) -> usize {
        self.count
    }
}

/// Points on the wake centreline of the first body: every Δx/4 from the rear
/// face along +x through the body centre, up to 10 diameters (or the domain
/// end); returns the points' x measured from the rear face in diameters.
pub(super) fn wake_points(sim: &SimView, diameter: f64) -> Option<Vec<f64>> {
    let d = diameter * sim.case().length;
    wake_geometry(sim, diameter).map(|(pts, x0)| pts.iter().map(|p| (p.x - x0) / d).collect())
}

fn wake_geometry(sim: &SimView, diameter: f64) -> Option<(Vec<DVec2>, f64)> {
    let (lo, hi) = sim.first_body_box()?;
    let yc = 0.5 * (lo.y + hi.y);
    // `diameter` is in units of L
    let d = diameter * sim.case().length;
    let (step, x_end) = (0.25 * sim.case().dx(), hi.x + 10.0 * d);
    // 10 diameters inclusive, or up to the fluid's end exclusive: the domain
    // end, or the outlet line of an open channel, whose search domain extends
    // past its outlet buffer into empty space (a point on a periodic end or
    // past the buffer has no interpolant and would poison the running mean)
    // (periodic along x: up to the body's own periodic copy, which a towed
    // body brings inside the domain's x range)
    let dom = sim.domain();
    let x_lim = match sim.open() {
        Some(oc) => oc.params().x_out,
        None if dom.periodic[0] => (lo.x + dom.size().x).max(dom.hi.x),
        None => dom.hi.x,
    };
    let n = if x_end < x_lim {
        ((x_end - hi.x) / step).floor()
    } else {
        ((x_lim - hi.x) / step).ceil() - 1.0
    }
    .max(0.0) as usize;
    let pts = (1..=n)
        .map(|k| DVec2::new(hi.x + step * k as f64, yc))
        .collect();
    Some((pts, hi.x))
}

/// The wake centreline `(x/D, u_x/U)` of the current state (Shepard
/// interpolation, [`interpolate_velocity`](super::interpolate_velocity)),
/// `u_x` relative to the body (a towed body's wake in its own frame).
pub(super) fn wake_line(sim: &SimView, diameter: f64) -> Option<Vec<(f64, f64)>> {
    let (pts, x0) = wake_geometry(sim, diameter)?;
    let dom = sim.domain();
    let wrapped: Vec<DVec2> = pts.iter().map(|&p| dom.wrap(p)).collect();
    let u = interpolate(sim, &wrapped).ok()?;
    let d = diameter * sim.case().length;
    let ub = sim.first_body_velocity().unwrap_or_default().x;
    Some(
        pts.iter()
            .zip(&u)
            .map(|(p, v)| ((p.x - x0) / d, (v.x - ub) / sim.case().velocity))
            .collect(),
    )
}

/// Recirculation length from a wake centreline `(x, u)` sampled downstream of
/// a body's rear face (x increasing from it): the position of the first
/// upward zero crossing of u after a reversed-flow region that starts within
/// the first `0.5` of x (linear interpolation between the samples); `Some(0)`
/// when the flow at the first samples is not reversed (no recirculation),
/// None when there are no samples or the reversed region does not end within
/// the sampled line (or a sample is NaN before the crossing).
pub fn recirculation_length(line: &[(f64, f64)]) -> Option<f64> {
    let head = &line[..line.iter().take_while(|p| p.0 <= 0.5).count()];
    let Some(k0) = head.iter().position(|p| p.1 < 0.0) else {
        return (!line.is_empty() && head.iter().all(|p| p.1.is_finite())).then_some(0.0);
    };
    for w in line[k0..].windows(2) {
        let ((x0, u0), (x1, u1)) = (w[0], w[1]);
        if !(u0.is_finite() && u1.is_finite()) {
            return None;
        }
        if u0 < 0.0 && u1 >= 0.0 {
            return Some(x0 + (x1 - x0) * (-u0) / (u1 - u0));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Case;
    use crate::sim::Simulation;

    #[test]
    fn recirculation_length_finds_the_reattachment_point() {
        // u = (x − 2.151)(x + 0.3) / 10 behind the face: reversed on
        // [0, 2.151), zero crossing between samples 0.025 apart
        let line: Vec<(f64, f64)> = (1..=400)
            .map(|k| {
                let x = 0.025 * k as f64;
                (x, (x - 2.151) * (x + 0.3) / 10.0)
            })
            .collect();
        let lr = recirculation_length(&line).unwrap();
        // linear interpolation of a parabola over 0.025: error ≤ u''Δx²/8 / u' ≈ 3e-5
        assert!((lr - 2.151).abs() < 1e-4, "L_r = {lr}");
        // attached flow: no reversed samples near the face
        let fwd: Vec<(f64, f64)> = line.iter().map(|&(x, _)| (x, 0.1 + x)).collect();
        assert_eq!(recirculation_length(&fwd), Some(0.0));
        // the reversed region does not end within the line
        let open: Vec<(f64, f64)> = line.iter().map(|&(x, _)| (x, -0.1)).collect();
        assert_eq!(recirculation_length(&open), None);
        assert_eq!(recirculation_length(&[]), None);
    }

    #[test]
    fn wake_line_of_a_short_open_channel_ends_at_the_outlet() {
        // the body's rear face 6D before the outlet: the 10D line stops at the
        // outlet line, where the search domain (extended past the outlet
        // buffer) would still go on into empty space; every sample has an
        // interpolant (at t = 0 the inflow: u = 1)
        let text = r#"Case(name: "w", reynolds: 40.0, resolution: 10, t_end: 1.0,
            domain: (lo: (0.0, 0.0), hi: (8.0, 4.0), periodic: (false, true)),
            bodies: [(shape: Square(1.0), centre: (1.5, 2.0))],
            open: Some((inflow: Uniform(1.0), outlet: Frozen)), initial: Inflow)"#;
        let case = Case::from_ron(text, "test").unwrap();
        let sim = Simulation::new(case).unwrap();
        assert!(
            sim.domain().hi.x > 8.5,
            "the search domain extends past the outlet"
        );
        let line = wake_line(&SimView::new(&sim), 1.0).unwrap();
        let last = line.last().unwrap().0;
        // rear face at x = 2: the last sample lies within Δx/4 (= 0.025 D) before x = 8
        assert!(
            (6.0 - 0.025 - 1e-12..6.0).contains(&last),
            "last sample at {last}"
        );
        for &(x, u) in &line {
            assert!(u.is_finite(), "no interpolant at x/D = {x}");
        }
    }
}
