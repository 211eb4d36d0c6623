//! Bluff body in a stream: drag and lift coefficients of the first body
//! every step, their statistics over the window `t ≥ start` (mean C_D, C_L
//! amplitude, Strouhal number from the lift spectrum, the same over the
//! window's two halves), the momentum balance of a driven periodic box, the
//! pressure difference between the body's front and back points, and the
//! recirculation length of the wake.

use super::signal::{
    dominant_frequency, harmonic_amplitude, noise_amplitude_scale, sample_mean, shedding_threshold,
    window_halves,
};
use super::view::SimView;
use super::wake::{recirculation_length, wake_line, wake_points, WakeMean};
use super::{Metrics, Table};

/// Parameters and running state.
#[derive(Debug, Clone)]
pub(super) struct BluffBody {
    /// Reference length D of the coefficients (units of L).
    pub(super) diameter: f64,
    /// Start of the statistics window.
    pub(super) start: f64,
    /// (t, C_D, C_L) every step (surface integral).
    pub(super) forces: Vec<(f64, f64, f64)>,
    /// (C_D, C_L) of the pair-sum estimator, same steps.
    pub(super) forces_pairs: Vec<(f64, f64)>,
    /// The wake centreline u_x summed over samples every
    /// [`WAKE_SAMPLE_INTERVAL`](super::WAKE_SAMPLE_INTERVAL) from the start
    /// of the statistics window.
    pub(super) wake: Option<WakeMean>,
    /// (p_front, p_back) on the first body, same steps as `forces`
    /// ([`SimView::front_back_pressure`]).
    pub(super) stagnation: Vec<(f64, f64)>,
}

impl BluffBody {
    pub(super) fn new(diameter: f64, start: f64) -> Self {
        Self {
            diameter,
            start,
            forces: vec![],
            forces_pairs: vec![],
            wake: None,
            stagnation: vec![],
        }
    }

    /// Take another diameter or window start (a resumed run).
    pub(super) fn reconfigure(&mut self, diameter: f64, start: f64) {
        if self.diameter != diameter || self.start != start {
            // the mean wake restarts with the new window (the per-step
            // force series are filtered by the window at the end instead)
            self.wake = None;
        }
        (self.diameter, self.start) = (diameter, start);
    }

    /// Every step: a wake sample when one is due, the force coefficients.
    pub(super) fn observe(&mut self, sim: &SimView) {
        let (diameter, start) = (self.diameter, self.start);
        self.wake
            .get_or_insert_with(|| WakeMean::starting_at(start))
            .sample(sim, diameter);
        if let Some((f, g)) = sim.first_body_forces() {
            let case = sim.case();
            let q = 0.5 * case.density * case.velocity.powi(2) * diameter * case.length;
            self.forces.push((sim.t(), f.x / q, f.y / q));
            self.forces_pairs.push((g.x / q, g.y / q));
            if let Some(pp) = sim.front_back_pressure() {
                self.stagnation.push(pp);
            }
        }
    }

    /// At the end: the window's statistics, the recirculation length of the
    /// final and of the mean wake, and the tables `wake_centreline.csv`,
    /// `wake_centreline_mean.csv` and `forces.csv`.
    pub(super) fn finish(&self, sim: &SimView, m: &mut Metrics, tables: &mut Vec<Table>) {
        let w: Vec<&(f64, f64, f64)> = self.forces.iter().filter(|f| f.0 >= self.start).collect();
        if w.len() >= 8 {
            self.window_statistics(sim, &w, m);
        }
        // recirculation length of the final state (meaningful when the wake
        // is steady, Re below the onset of shedding): the wake centreline of
        // the first body, Shepard-interpolated u_x at points every Δx/4 from
        // the rear face along the flow (+x) through the body centre (x from
        // the rear face, in units of `diameter`)
        if let Some(line) = wake_line(sim, self.diameter) {
            tables.push(Table {
                file: "wake_centreline.csv".into(),
                header: vec!["x_over_d".into(), "u".into()],
                rows: line.iter().map(|&(x, u)| vec![x, u]).collect(),
            });
            if let Some(lr) = recirculation_length(&line) {
                m.insert("recirculation_length".into(), lr);
            }
        }
        // and of the centreline averaged over the window: the final state
        // carries the particle-scale noise of one instant
        if let Some((x, w)) = wake_points(sim, self.diameter).zip(self.wake.as_ref()) {
            if let Some(line) = w.mean_line(&x) {
                if let Some(lr) = recirculation_length(&line) {
                    m.insert("recirculation_length_mean".into(), lr);
                }
                m.insert("wake_samples".into(), w.count() as f64);
                tables.push(Table {
                    file: "wake_centreline_mean.csv".into(),
                    header: vec!["x_over_d".into(), "u".into()],
                    rows: line.iter().map(|&(x, u)| vec![x, u]).collect(),
                });
            }
        }
        tables.push(Table {
            file: "forces.csv".into(),
            header: vec!["t".into(), "cd".into(), "cl".into()],
            rows: self.forces.iter().map(|f| vec![f.0, f.1, f.2]).collect(),
        });
    }

    /// Statistics of the force samples `w` of the window (at least 8).
    fn window_statistics(&self, sim: &SimView, w: &[&(f64, f64, f64)], m: &mut Metrics) {
        let k = w.len() as f64;
        let cd = w.iter().map(|f| f.1).sum::<f64>() / k;
        let cl = w.iter().map(|f| f.2).sum::<f64>() / k;
        let cl_rms = (w.iter().map(|f| (f.2 - cl).powi(2)).sum::<f64>() / k).sqrt();
        let (lo, hi) = w.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, f| {
            (a.0.min(f.2), a.1.max(f.2))
        });
        let cd_rms = (w.iter().map(|f| (f.1 - cd).powi(2)).sum::<f64>() / k).sqrt();
        let first = self.forces.len() - w.len();
        if self.forces_pairs.len() == self.forces.len() {
            let pairs = &self.forces_pairs[first..];
            m.insert(
                "cd_mean_pairsum".into(),
                pairs.iter().map(|f| f.0).sum::<f64>() / k,
            );
            let clp = pairs.iter().map(|f| f.1).sum::<f64>() / k;
            m.insert(
                "cl_rms_pairsum".into(),
                (pairs.iter().map(|f| (f.1 - clp).powi(2)).sum::<f64>() / k).sqrt(),
            );
        }
        if self.stagnation.len() == self.forces.len() {
            // Δp = p(front) − p(back), the pressure difference of the
            // Schäfer–Turek benchmark (in the case's pressure units)
            let dp: Vec<f64> = self.stagnation[first..].iter().map(|s| s.0 - s.1).collect();
            let mean = dp.iter().sum::<f64>() / k;
            m.insert("delta_p".into(), mean);
            m.insert(
                "delta_p_rms".into(),
                (dp.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / k).sqrt(),
            );
        }
        m.insert("cd_mean".into(), cd);
        m.insert("cd_rms".into(), cd_rms);
        m.insert("cl_mean".into(), cl);
        m.insert("cl_rms".into(), cl_rms);
        // sinusoid-equivalent amplitude √2·rms: robust to the per-step
        // force spikes of a coarse particle set (half the peak-to-peak
        // is kept as cl_peak)
        m.insert("cl_amplitude".into(), std::f64::consts::SQRT_2 * cl_rms);
        m.insert("cl_peak".into(), 0.5 * (hi - lo));
        let series: Vec<(f64, f64)> = w.iter().map(|f| (f.0, f.2)).collect();
        self.shedding(sim, &series, cl_rms, m);
        m.insert("window_time".into(), w[w.len() - 1].0 - w[0].0);
        // the window's own scatter: the same statistics over its two
        // halves in time, the yardstick for a difference between two
        // runs over windows of this length
        self.strouhal_halves(sim, &series, m);
        let drag: Vec<(f64, f64)> = w.iter().map(|f| (f.0, f.1)).collect();
        if let Some([ca, cb]) = window_halves(&drag).map(|h| h.map(sample_mean)) {
            m.insert("cd_mean_half1".into(), ca);
            m.insert("cd_mean_half2".into(), cb);
            if cd != 0.0 {
                m.insert("cd_mean_halves_spread".into(), ((ca - cb) / cd).abs());
            }
        }
        self.momentum_balance(sim, cd, m);
    }

    /// Lift harmonic and, when it stands out of the noise, the Strouhal
    /// number of the lift `series` `(t, C_L)` of rms `cl_rms`.
    fn shedding(&self, sim: &SimView, series: &[(f64, f64)], cl_rms: f64, m: &mut Metrics) {
        let Some(freq) = dominant_frequency(series) else {
            return;
        };
        let n = series.len();
        // amplitude of the shedding harmonic itself (the rms-based
        // amplitude above also counts the per-step force noise)
        let a = harmonic_amplitude(series, freq);
        if let Some(a) = a {
            m.insert("cl_amplitude_harmonic".into(), a);
        }
        // A steady wake has no shedding: its lift spectrum is the
        // per-step noise and its largest peak is anywhere. Shedding
        // counts as detected when the harmonic stands out of noise.
        let snr = a.map_or(0.0, |a| a / noise_amplitude_scale(cl_rms, n));
        m.insert("cl_harmonic_snr".into(), snr);
        if snr > shedding_threshold(n) {
            let span = series[n - 1].0 - series[0].0;
            let (u, length) = (sim.case().velocity, sim.case().length);
            m.insert("strouhal".into(), freq * self.diameter * length / u);
            m.insert("shedding_cycles".into(), freq * span);
        }
    }

    /// The Strouhal number over the two halves of the window, when the
    /// whole window has one.
    fn strouhal_halves(&self, sim: &SimView, series: &[(f64, f64)], m: &mut Metrics) {
        let Some(st) = m.get("strouhal").copied() else {
            return;
        };
        let freqs = window_halves(series)
            .and_then(|[a, b]| Some((dominant_frequency(a)?, dominant_frequency(b)?)));
        if let Some((fa, fb)) = freqs {
            let case = sim.case();
            let to_st = self.diameter * case.length / case.velocity;
            m.insert("strouhal_half1".into(), fa * to_st);
            m.insert("strouhal_half2".into(), fb * to_st);
            m.insert(
                "strouhal_halves_spread".into(),
                ((fa - fb) * to_st / st).abs(),
            );
        }
    }

    /// Momentum balance: a driving force on the fluid is carried by the
    /// body (only without walls and open ends, which carry momentum too).
    fn momentum_balance(&self, sim: &SimView, cd: f64, m: &mut Metrics) {
        let fx = sim.driving_x();
        if fx != 0.0 && sim.walls().is_none() && sim.open().is_none() {
            let case = sim.case();
            let q = 0.5 * case.density * case.velocity.powi(2) * self.diameter * case.length;
            let mass: f64 = sim.particles().m.iter().sum();
            let ratio = cd * q / (fx * mass);
            m.insert("drag_over_driving".into(), ratio);
            m.insert("drag_balance_error".into(), (ratio - 1.0).abs());
        }
    }
}
