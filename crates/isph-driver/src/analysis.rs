//! Comparison of a run with its reference solution (the `metrics` of
//! `summary.json`) and the CSV profiles behind it.

use crate::config::{Analysis, BodyPenetration, Case, Driving};
use crate::sim::Simulation;
use glam::DVec2;
use std::collections::BTreeMap;
use std::f64::consts::PI;

/// Metrics are named numbers.
pub type Metrics = BTreeMap<String, f64>;

/// A CSV table produced by the analysis (file name, header, rows).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Table {
    pub file: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

/// Running analysis state (checkpointed with the simulation).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Analyser {
    kind: Analysis,
    ke: Vec<(f64, f64)>,
    /// Taylor–Green: (t, amplitude of the analytic mode in the particle
    /// velocities, least squares), every step.
    #[serde(default)]
    tg_mode: Vec<(f64, f64)>,
    channel: Vec<(f64, f64, f64)>,
    sampled: Vec<f64>,
    #[serde(default)]
    open: Option<OpenChannelState>,
    /// Bluff body: (t, C_D, C_L) every step (surface integral).
    #[serde(default)]
    forces: Vec<(f64, f64, f64)>,
    /// (C_D, C_L) of the pair-sum estimator, same steps.
    #[serde(default)]
    forces_pairs: Vec<(f64, f64)>,
    /// Particles put back out of a body (`checks.body_penetration =
    /// Reflect`): total, largest in one step, time of the last.
    #[serde(default)]
    reflections: (u64, u64, f64),
    /// Bluff body: the wake centreline u_x summed over samples every
    /// [`WAKE_SAMPLE_INTERVAL`] from the start of the statistics window.
    #[serde(default)]
    wake: Option<WakeMean>,
    pub metrics: Metrics,
    pub tables: Vec<Table>,
}

/// Time between two samples of the mean wake centreline, in units of
/// diameter/velocity (the wake of a square cylinder at Re 40 settles over
/// tens of these).
pub const WAKE_SAMPLE_INTERVAL: f64 = 0.5;

/// Running sum of the wake centreline (`Analyser::wake`).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
struct WakeMean {
    /// Time of the next sample.
    next: f64,
    /// Σ u_x/U at each centreline point.
    sum: Vec<f64>,
    /// Number of samples.
    count: usize,
}

/// Running state of the open-channel analysis.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
struct OpenChannelState {
    /// Fluid mass at t = 0.
    mass0: f64,
    /// At the end of the transient: time, totals, fluid mass.
    window_start: Option<(f64, isph_open::TransferTotals, f64)>,
    /// Fluid count after the transient: min, max, sum, samples.
    count: (usize, usize, f64, u64),
    /// Next profile sample time.
    next_sample: f64,
    /// Worst L2 / max error of u per station over the samples, and samples taken.
    worst_l2: Vec<f64>,
    worst_linf: Vec<f64>,
    samples: u64,
}

/// Series solution of start-up Poiseuille flow (Morris et al. 1997), `y` from the lower wall.
pub fn poiseuille_series(y: f64, t: f64, f: f64, nu: f64, h: f64) -> f64 {
    let mut u = f / (2.0 * nu) * y * (h - y);
    for n in 0..200 {
        let k = (2 * n + 1) as f64;
        let decay = (-k * k * PI * PI * nu * t / (h * h)).exp();
        if decay < 1e-18 {
            break;
        }
        u -= 4.0 * f * h * h / (nu * PI.powi(3) * k.powi(3)) * (PI * y * k / h).sin() * decay;
    }
    u
}

/// Least-squares slope of `ln y` against `t` over the samples with `y > 0`
/// (`None` with fewer than two).
fn log_slope(samples: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .filter(|(_, y)| *y > 0.0)
        .map(|(t, y)| (*t, y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (st, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mt, my) = (st / n, sy / n);
    let num: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
    (den > 0.0).then(|| num / den)
}

/// Amplitude `A` of the Taylor–Green mode `φ = (−cos kx sin ky, sin kx cos ky)`,
/// `k = 2π/L`, in the particle velocities: the mass-weighted least-squares
/// fit `A = Σ m u·φ / Σ m |φ|²` (the exact solution has `A = U e^{−2νk²t}`).
fn taylor_green_mode_amplitude(pos: &[DVec2], vel: &[DVec2], m: &[f64], length: f64) -> f64 {
    let k = 2.0 * PI / length;
    let (mut num, mut den) = (0.0, 0.0);
    for ((r, u), m) in pos.iter().zip(vel).zip(m) {
        let (x, y) = (k * r.x, k * r.y);
        let phi = DVec2::new(-x.cos() * y.sin(), x.sin() * y.cos());
        num += m * u.dot(phi);
        den += m * phi.length_squared();
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

impl Analyser {
    pub fn new(case: &Case) -> Self {
        Self {
            kind: case.analysis.clone(),
            ke: vec![],
            tg_mode: vec![],
            channel: vec![],
            sampled: vec![],
            open: None,
            forces: vec![],
            forces_pairs: vec![],
            reflections: (0, 0, 0.0),
            wake: None,
            metrics: Metrics::new(),
            tables: vec![],
        }
    }

    /// Take the analysis parameters of a changed case (a resume with
    /// overrides, e.g. another averaging start). The running state stays;
    /// `false` (and nothing changed) when the kind of analysis differs.
    pub fn reconfigure(&mut self, kind: &Analysis) -> bool {
        if std::mem::discriminant(&self.kind) != std::mem::discriminant(kind) {
            return false;
        }
        if self.kind != *kind {
            // the mean wake restarts with the new window (the per-step
            // force series are filtered by the window at the end instead)
            self.wake = None;
        }
        self.kind = kind.clone();
        true
    }

    /// Times at which the run must land exactly (analysis samples).
    pub fn stop_times(&self) -> Vec<f64> {
        match &self.kind {
            Analysis::Poiseuille { times } => times.clone(),
            _ => vec![],
        }
    }

    /// Observe the state after a step (or the initial state).
    pub fn observe(&mut self, sim: &Simulation) {
        let k = sim.last().reflections as u64;
        if k > 0 {
            let r = &mut self.reflections;
            *r = (r.0 + k, r.1.max(k), sim.time());
        }
        match &self.kind {
            Analysis::TaylorGreen => {
                self.ke.push((sim.time(), sim.kinetic_energy()));
                let ps = &sim.particles();
                let a = taylor_green_mode_amplitude(&ps.pos, &ps.vel, &ps.m, sim.case().length);
                self.tg_mode.push((sim.time(), a));
            }
            Analysis::ChannelFlowRate => {
                let f = sim.driving().map(|d| d.acceleration().x).unwrap_or(0.0);
                self.channel.push((sim.time(), f, sim.flow_rate()));
            }
            Analysis::Poiseuille { times } => {
                let due: Vec<f64> = times
                    .iter()
                    .cloned()
                    .filter(|t| {
                        (sim.time() - t).abs() <= 1e-9 * t.max(1.0) && !self.sampled.contains(t)
                    })
                    .collect();
                for t in due {
                    self.sampled.push(t);
                    self.poiseuille_sample(sim, &format!("t{t}"));
                }
            }
            Analysis::OpenChannel {
                stations,
                transient,
            } => {
                let (stations, transient) = (*stations, *transient);
                self.open_channel_observe(sim, stations, transient);
            }
            Analysis::BluffBody { diameter, start } => {
                let (diameter, start) = (*diameter, *start);
                self.wake_sample(sim, diameter, start);
                if let Some(f) = sim.body_forces().first() {
                    let q = 0.5
                        * sim.case().density
                        * sim.case().velocity.powi(2)
                        * diameter
                        * sim.case().length;
                    let f = f.total();
                    self.forces.push((sim.time(), f.x / q, f.y / q));
                    let g = sim
                        .body_forces_pairs()
                        .first()
                        .map(|g| g.total())
                        .unwrap_or_default();
                    self.forces_pairs.push((g.x / q, g.y / q));
                }
            }
            Analysis::Cavity | Analysis::None => {}
        }
    }

    /// Bluff body at the end: mean C_D, C_L amplitude, Strouhal number.
    fn bluff_body_finish(&mut self, sim: &Simulation, diameter: f64, start: f64) {
        let w: Vec<&(f64, f64, f64)> = self.forces.iter().filter(|f| f.0 >= start).collect();
        let m = &mut self.metrics;
        if w.len() >= 8 {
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
            if let Some(freq) = dominant_frequency(&series) {
                // amplitude of the shedding harmonic itself (the rms-based
                // amplitude above also counts the per-step force noise)
                let a = harmonic_amplitude(&series, freq);
                if let Some(a) = a {
                    m.insert("cl_amplitude_harmonic".into(), a);
                }
                // A steady wake has no shedding: its lift spectrum is the
                // per-step noise and its largest peak is anywhere. Shedding
                // counts as detected when the harmonic stands out of noise.
                let snr = a.map_or(0.0, |a| a / noise_amplitude_scale(cl_rms, w.len()));
                m.insert("cl_harmonic_snr".into(), snr);
                if snr > shedding_threshold(w.len()) {
                    let span = w[w.len() - 1].0 - w[0].0;
                    let u = sim.case().velocity;
                    m.insert("strouhal".into(), freq * diameter * sim.case().length / u);
                    m.insert("shedding_cycles".into(), freq * span);
                }
            }
            m.insert("window_time".into(), w[w.len() - 1].0 - w[0].0);
            // the window's own scatter: the same statistics over its two
            // halves in time, the yardstick for a difference between two
            // runs over windows of this length
            if let Some(st) = m.get("strouhal").copied() {
                let freqs = window_halves(&series)
                    .and_then(|[a, b]| Some((dominant_frequency(a)?, dominant_frequency(b)?)));
                if let Some((fa, fb)) = freqs {
                    let to_st = diameter * sim.case().length / sim.case().velocity;
                    m.insert("strouhal_half1".into(), fa * to_st);
                    m.insert("strouhal_half2".into(), fb * to_st);
                    m.insert(
                        "strouhal_halves_spread".into(),
                        ((fa - fb) * to_st / st).abs(),
                    );
                }
            }
            let drag: Vec<(f64, f64)> = w.iter().map(|f| (f.0, f.1)).collect();
            if let Some([ca, cb]) = window_halves(&drag).map(|h| h.map(sample_mean)) {
                m.insert("cd_mean_half1".into(), ca);
                m.insert("cd_mean_half2".into(), cb);
                if cd != 0.0 {
                    m.insert("cd_mean_halves_spread".into(), ((ca - cb) / cd).abs());
                }
            }
            // momentum balance: a driving force on the fluid is carried by the body (and walls)
            let fx = sim.driving().map(|d| d.acceleration().x).unwrap_or(0.0);
            // (only without walls and open ends, which carry momentum too)
            if fx != 0.0 && sim.walls().is_none() && sim.open_channel().is_none() {
                let q = 0.5
                    * sim.case().density
                    * sim.case().velocity.powi(2)
                    * diameter
                    * sim.case().length;
                let mass: f64 = sim.particles().m.iter().sum();
                let ratio = cd * q / (fx * mass);
                m.insert("drag_over_driving".into(), ratio);
                m.insert("drag_balance_error".into(), (ratio - 1.0).abs());
            }
        }
        // recirculation length of the final state (meaningful when the wake
        // is steady, Re below the onset of shedding)
        if let Some(lr) = self.final_recirculation_length(sim, diameter) {
            self.metrics.insert("recirculation_length".into(), lr);
        }
        // and of the centreline averaged over the window: the final state
        // carries the particle-scale noise of one instant
        if let Some((x, w)) = wake_points(sim, diameter).zip(self.wake.as_ref()) {
            if w.count > 0 && w.sum.len() == x.len() {
                let line: Vec<(f64, f64)> = x
                    .iter()
                    .zip(&w.sum)
                    .map(|(&x, &s)| (x, s / w.count as f64))
                    .collect();
                if let Some(lr) = recirculation_length(&line) {
                    self.metrics.insert("recirculation_length_mean".into(), lr);
                }
                self.metrics.insert("wake_samples".into(), w.count as f64);
                self.tables.push(Table {
                    file: "wake_centreline_mean.csv".into(),
                    header: vec!["x_over_d".into(), "u".into()],
                    rows: line.iter().map(|&(x, u)| vec![x, u]).collect(),
                });
            }
        }
        self.tables.push(Table {
            file: "forces.csv".into(),
            header: vec!["t".into(), "cd".into(), "cl".into()],
            rows: self.forces.iter().map(|f| vec![f.0, f.1, f.2]).collect(),
        });
    }

    /// Wake centreline of the first body at the end of the run: Shepard-
    /// interpolated u_x at points every Δx/4 from the rear face along the
    /// flow (+x) through the body centre, written to `wake_centreline.csv`
    /// (x measured from the rear face, in units of `diameter`); returns the
    /// recirculation length L_r/D ([`recirculation_length`]).
    fn final_recirculation_length(&mut self, sim: &Simulation, diameter: f64) -> Option<f64> {
        let line = wake_line(sim, diameter)?;
        self.tables.push(Table {
            file: "wake_centreline.csv".into(),
            header: vec!["x_over_d".into(), "u".into()],
            rows: line.iter().map(|&(x, u)| vec![x, u]).collect(),
        });
        recirculation_length(&line)
    }

    /// Add the wake centreline to the running mean when a sample is due
    /// (every [`WAKE_SAMPLE_INTERVAL`] from `start`).
    fn wake_sample(&mut self, sim: &Simulation, diameter: f64, start: f64) {
        let w = self.wake.get_or_insert_with(|| WakeMean {
            next: start,
            ..Default::default()
        });
        if sim.time() + 1e-12 < w.next {
            return;
        }
        let interval = WAKE_SAMPLE_INTERVAL * diameter / sim.case().velocity;
        while w.next <= sim.time() + 1e-12 {
            w.next += interval;
        }
        let Some(line) = wake_line(sim, diameter) else {
            return;
        };
        if w.sum.is_empty() {
            w.sum = vec![0.0; line.len()];
        }
        // (a sample with a point left without neighbours is dropped whole: the
        // sum must stay finite, it is checkpointed as JSON)
        if w.sum.len() == line.len() && line.iter().all(|l| l.1.is_finite()) {
            w.sum.iter_mut().zip(&line).for_each(|(s, l)| *s += l.1);
            w.count += 1;
        }
    }

    /// Open channel, every step: count and mass bookkeeping, profile samples
    /// every half flow-through time after the transient.
    fn open_channel_observe(&mut self, sim: &Simulation, stations: usize, transient: f64) {
        let Some(g) = OpenChannelGeometry::of(sim) else {
            return;
        };
        let mass: f64 = sim.particles().m.iter().sum();
        let st = self.open.get_or_insert_with(|| OpenChannelState {
            mass0: mass,
            count: (usize::MAX, 0, 0.0, 0),
            next_sample: transient * g.flow_through,
            worst_l2: vec![0.0; stations],
            worst_linf: vec![0.0; stations],
            ..Default::default()
        });
        if sim.time() + 1e-12 < transient * g.flow_through {
            return;
        }
        if st.window_start.is_none() {
            st.window_start = Some((sim.time(), sim.open_totals(), mass));
        }
        let n = sim.particles().len();
        st.count.0 = st.count.0.min(n);
        st.count.1 = st.count.1.max(n);
        st.count.2 += n as f64;
        st.count.3 += 1;
        if sim.time() + 1e-12 >= st.next_sample {
            st.next_sample += 0.5 * g.flow_through;
            if let Some(errs) = g.profile_errors(sim, stations) {
                for (k, e) in errs.iter().enumerate() {
                    st.worst_l2[k] = st.worst_l2[k].max(e.l2);
                    st.worst_linf[k] = st.worst_linf[k].max(e.linf);
                }
                st.samples += 1;
            }
        }
    }

    /// Open channel, at the end: profiles, mass balance, particle count.
    fn open_channel_finish(&mut self, sim: &Simulation, stations: usize) {
        let Some(g) = OpenChannelGeometry::of(sim) else {
            return;
        };
        let Some(st) = self.open.clone() else {
            return;
        };
        let m = &mut self.metrics;
        let tot = sim.open_totals();
        let mass: f64 = sim.particles().m.iter().sum();
        // counted balance: no particle lost or duplicated anywhere
        let net_in = tot.mass_in - tot.mass_out + tot.mass_returned;
        m.insert(
            "mass_balance_error".into(),
            ((mass - st.mass0) - net_in).abs() / tot.mass_in.max(f64::MIN_POSITIVE),
        );
        // created mass against the prescribed (continuous) inflow
        let prescribed = sim.case().density * g.flux_integral(sim);
        m.insert("inflow_mass".into(), tot.mass_in);
        m.insert("inflow_mass_prescribed".into(), prescribed);
        m.insert(
            "inflow_mass_error".into(),
            (tot.mass_in - prescribed).abs() / prescribed.max(f64::MIN_POSITIVE),
        );
        m.insert("flow_through_times".into(), sim.time() / g.flow_through);
        if let Some((t0, tot0, mass0)) = st.window_start {
            let d_in = tot.mass_in - tot0.mass_in;
            let d_out = (tot.mass_out - tot0.mass_out) - (tot.mass_returned - tot0.mass_returned);
            m.insert("window_start_time".into(), t0);
            m.insert(
                "window_mass_change".into(),
                (mass - mass0) / d_in.max(f64::MIN_POSITIVE),
            );
            let deficit = (d_in - d_out) / d_in.max(f64::MIN_POSITIVE);
            m.insert("window_outflow_deficit".into(), deficit);
            m.insert("window_outflow_deficit_abs".into(), deficit.abs());
        }
        if st.count.3 > 0 {
            let mean = st.count.2 / st.count.3 as f64;
            m.insert("count_mean".into(), mean);
            m.insert("count_min".into(), st.count.0 as f64);
            m.insert("count_max".into(), st.count.1 as f64);
            m.insert(
                "count_variation".into(),
                (st.count.1 as f64 - st.count.0 as f64) / mean,
            );
        }
        m.insert("particles_deleted".into(), tot.deleted as f64);
        m.insert("particles_returned".into(), tot.returned as f64);
        // profiles at the end (tables) and the worst over all samples
        if let Some(errs) = g.profile_errors(sim, stations) {
            let mut worst = (0.0f64, 0.0f64);
            for (k, e) in errs.iter().enumerate() {
                let l2 = e.l2.max(st.worst_l2.get(k).copied().unwrap_or(0.0));
                let linf = e.linf.max(st.worst_linf.get(k).copied().unwrap_or(0.0));
                m.insert(format!("profile_l2_x{k}"), l2);
                m.insert(format!("profile_l2_end_x{k}"), e.l2);
                m.insert(format!("flow_rate_error_x{k}"), e.flow_rate_error);
                m.insert(format!("max_abs_v_x{k}"), e.v_max);
                worst = (worst.0.max(l2), worst.1.max(linf));
                self.tables.push(Table {
                    file: format!("profile_x{k}.csv"),
                    header: vec!["y".into(), "u".into(), "v".into(), "u_exact".into()],
                    rows: e.rows.clone(),
                });
            }
            m.insert("profile_l2_max".into(), worst.0);
            m.insert("profile_linf_max".into(), worst.1);
            m.insert("profile_samples".into(), st.samples as f64 + 1.0);
        }
    }

    fn poiseuille_sample(&mut self, sim: &Simulation, label: &str) {
        let case = &sim.case();
        let (Some(hgt), Some(y0)) = (
            case.channel_height(),
            case.walls.first().map(|w| w.point[1]),
        ) else {
            return;
        };
        let f = sim.driving().map(|d| d.acceleration().x).unwrap_or(0.0);
        let umax = f * hgt * hgt / (8.0 * sim.nu());
        let ps = &sim.particles();
        let mut rows: Vec<Vec<f64>> = (0..ps.len())
            .map(|a| {
                let y = ps.pos[a].y - y0;
                vec![
                    y,
                    ps.vel[a].x,
                    poiseuille_series(y, sim.time(), f, sim.nu(), hgt),
                ]
            })
            .collect();
        rows.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let n = rows.len() as f64;
        let l2 = (rows.iter().map(|r| (r[1] - r[2]).powi(2)).sum::<f64>() / n).sqrt() / umax;
        let linf = rows.iter().map(|r| (r[1] - r[2]).abs()).fold(0.0, f64::max) / umax;
        let vmax = ps.vel.iter().map(|v| v.y.abs()).fold(0.0, f64::max) / umax;
        self.metrics.insert(format!("l2_error_{label}"), l2);
        self.metrics.insert(format!("linf_error_{label}"), linf);
        self.metrics.insert(format!("max_abs_v_{label}"), vmax);
        let worst = self
            .metrics
            .get("max_l2_error")
            .copied()
            .unwrap_or(0.0)
            .max(l2);
        self.metrics.insert("max_l2_error".into(), worst);
        self.tables.push(Table {
            file: format!("profile_{label}.csv"),
            header: vec!["y".into(), "u".into(), "u_exact".into()],
            rows,
        });
    }

    /// Final metrics at the end of the run.
    pub fn finish(&mut self, sim: &Simulation) {
        if sim.case().checks.body_penetration == BodyPenetration::Reflect {
            let (n, most, last) = self.reflections;
            self.metrics.insert("body_reflections".into(), n as f64);
            self.metrics
                .insert("body_reflections_max_step".into(), most as f64);
            if n > 0 {
                self.metrics
                    .insert("body_reflection_last_time".into(), last);
            }
        }
        match self.kind.clone() {
            Analysis::TaylorGreen => {
                let b_exact = -8.0 * PI * PI * sim.nu() / (sim.case().length * sim.case().length);
                // least-squares fit of ln E = c + 2 b t over all samples
                if let Some(s) = log_slope(&self.ke) {
                    let b = 0.5 * s;
                    self.metrics.insert("decay_rate".into(), b);
                    self.metrics.insert("decay_rate_exact".into(), b_exact);
                    self.metrics
                        .insert("decay_rate_error".into(), ((b - b_exact) / b_exact).abs());
                }
                // the same for the mode amplitude, ln A = c + b t: blind to the
                // particle-scale velocity noise that E also counts
                if let Some(b) = log_slope(&self.tg_mode) {
                    self.metrics.insert("mode_decay_rate".into(), b);
                    self.metrics.insert(
                        "mode_decay_rate_error".into(),
                        ((b - b_exact) / b_exact).abs(),
                    );
                }
                let (u, l) = (sim.case().velocity, sim.case().length);
                let g = (b_exact * sim.time()).exp();
                let ps = &sim.particles();
                let (mut e2, mut r2) = (0.0, 0.0);
                for a in 0..ps.len() {
                    let (x, y) = (2.0 * PI * ps.pos[a].x / l, 2.0 * PI * ps.pos[a].y / l);
                    let ex = DVec2::new(-u * x.cos() * y.sin(), u * x.sin() * y.cos()) * g;
                    e2 += (ps.vel[a] - ex).length_squared();
                    r2 += ex.length_squared();
                }
                self.metrics
                    .insert("l2_velocity_error".into(), (e2 / r2).sqrt());
                self.metrics
                    .insert("max_speed_ratio".into(), sim.max_speed() / (u * g));
                // the mode columns only when every step has one (a run resumed
                // from a checkpoint written before they existed has not)
                let mode = (self.tg_mode.len() == self.ke.len()).then_some(&self.tg_mode);
                let mut header = vec![
                    "t".into(),
                    "kinetic_energy".into(),
                    "kinetic_energy_exact".into(),
                ];
                if mode.is_some() {
                    header.extend(["mode_amplitude".into(), "mode_amplitude_exact".into()]);
                }
                let rows = self
                    .ke
                    .iter()
                    .enumerate()
                    .map(|(k, (t, e))| {
                        let mut row = vec![*t, *e, self.ke[0].1 * (2.0 * b_exact * t).exp()];
                        if let Some(m) = mode {
                            row.extend([m[k].1, u * (b_exact * t).exp()]);
                        }
                        row
                    })
                    .collect();
                self.tables.push(Table {
                    file: "energy.csv".into(),
                    header,
                    rows,
                });
            }
            Analysis::Poiseuille { .. } => self.poiseuille_sample(sim, "steady"),
            Analysis::ChannelFlowRate => {
                let Driving::Relaxed(r) = sim.case().driving else {
                    return;
                };
                let Some(hgt) = sim.case().channel_height() else {
                    return;
                };
                let m0 = r.flow_rate * sim.case().velocity * sim.case().length;
                let f_an = 12.0 * sim.nu() * m0 / hgt.powi(3);
                let tail: Vec<&(f64, f64, f64)> = self
                    .channel
                    .iter()
                    .filter(|c| c.0 >= 0.9 * sim.time())
                    .collect();
                let k = tail.len().max(1) as f64;
                let f_mean = tail.iter().map(|c| c.1).sum::<f64>() / k;
                let m_mean = tail.iter().map(|c| c.2).sum::<f64>() / k;
                let f_end = sim.driving().map(|d| d.acceleration().x).unwrap_or(0.0);
                let m_end = sim.flow_rate();
                self.metrics.insert("flow_rate".into(), m_end);
                self.metrics.insert("flow_rate_target".into(), m0);
                self.metrics
                    .insert("flow_rate_error".into(), ((m_end - m0) / m0).abs());
                self.metrics.insert(
                    "flow_rate_error_tail_mean".into(),
                    ((m_mean - m0) / m0).abs(),
                );
                self.metrics.insert("force".into(), f_end);
                self.metrics.insert("force_analytic".into(), f_an);
                self.metrics
                    .insert("force_error".into(), ((f_end - f_an) / f_an).abs());
                self.metrics.insert(
                    "force_error_tail_mean".into(),
                    ((f_mean - f_an) / f_an).abs(),
                );
                // particle velocities against the parabola of the target flow rate
                let umax = 1.5 * m0 / hgt;
                let y0 = sim.case().walls[0].point[1].min(sim.case().walls[1].point[1]);
                let ps = &sim.particles();
                let se: f64 = (0..ps.len())
                    .map(|a| {
                        let s = (ps.pos[a].y - y0) / hgt;
                        (ps.vel[a].x - 4.0 * umax * s * (1.0 - s)).powi(2)
                    })
                    .sum();
                self.metrics.insert(
                    "profile_l2".into(),
                    (se / ps.len().max(1) as f64).sqrt() / umax,
                );
                self.tables.push(Table {
                    file: "driving.csv".into(),
                    header: vec!["t".into(), "force".into(), "flow_rate".into()],
                    rows: self.channel.iter().map(|c| vec![c.0, c.1, c.2]).collect(),
                });
            }
            Analysis::Cavity => self.cavity(sim),
            Analysis::OpenChannel { stations, .. } => self.open_channel_finish(sim, stations),
            Analysis::BluffBody { diameter, start } => self.bluff_body_finish(sim, diameter, start),
            Analysis::None => {}
        }
    }

    /// Centreline profiles and primary vortex of a closed box.
    fn cavity(&mut self, sim: &Simulation) {
        let (lo, hi) = (sim.domain().lo, sim.domain().hi);
        let mid = 0.5 * (lo + hi);
        let u_ref = sim.case().velocity;
        let n = CAVITY_PROFILE_POINTS;
        let along = |k: usize, a: f64, b: f64| a + (b - a) * k as f64 / (n - 1) as f64;
        let vert: Vec<DVec2> = (0..n)
            .map(|k| DVec2::new(mid.x, along(k, lo.y, hi.y)))
            .collect();
        let horz: Vec<DVec2> = (0..n)
            .map(|k| DVec2::new(along(k, lo.x, hi.x), mid.y))
            .collect();
        // stream function ψ(x, y) = ∫_lo^y u dy (ψ = 0 on the bottom wall) on a
        // fine grid of interpolated velocities, trapezoidal rule in y
        let g = CAVITY_PSI_POINTS;
        let grid: Vec<DVec2> = (0..g)
            .flat_map(|i| {
                (0..g).map(move |j| {
                    DVec2::new(
                        lo.x + (hi.x - lo.x) * i as f64 / (g - 1) as f64,
                        lo.y + (hi.y - lo.y) * j as f64 / (g - 1) as f64,
                    )
                })
            })
            .collect();
        // one interpolation (one image and neighbour build) for all points
        let mut points = Vec::with_capacity(2 * n + g * g);
        points.extend_from_slice(&vert);
        points.extend_from_slice(&horz);
        points.extend_from_slice(&grid);
        let Ok(u_all) = interpolate_velocity(sim, &points) else {
            return;
        };
        let (uv, rest) = u_all.split_at(n);
        let (uh, ug) = rest.split_at(n);
        self.tables.push(Table {
            file: "u_centreline.csv".into(),
            header: vec!["y".into(), "u".into()],
            rows: vert
                .iter()
                .zip(uv)
                .map(|(p, u)| vec![p.y, u.x / u_ref])
                .collect(),
        });
        self.tables.push(Table {
            file: "v_centreline.csv".into(),
            header: vec!["x".into(), "v".into()],
            rows: horz
                .iter()
                .zip(uh)
                .map(|(p, u)| vec![p.x, u.y / u_ref])
                .collect(),
        });
        let dy = (hi.y - lo.y) / (g - 1) as f64;
        let mut psi = vec![0.0; g * g];
        for i in 0..g {
            for j in 1..g {
                let k = i * g + j;
                psi[k] = psi[k - 1] + 0.5 * dy * (ug[k - 1].x + ug[k].x);
            }
        }
        let Some(c) = psi_minimum(&psi, g, lo, hi) else {
            return;
        };
        let scale = u_ref * sim.case().length;
        self.metrics.insert("psi_min".into(), c.2 / scale);
        self.metrics
            .insert("vortex_x".into(), (c.0 - lo.x) / sim.case().length);
        self.metrics
            .insert("vortex_y".into(), (c.1 - lo.y) / sim.case().length);
        // ψ on the lid should return to 0: the closure error measures the
        // interpolated field's discrete mass balance
        let closure = (0..g).map(|i| psi[i * g + g - 1].abs()).fold(0.0, f64::max);
        self.metrics
            .insert("psi_lid_closure".into(), closure / scale);
    }
}

/// Points per centreline profile (Ghia et al.'s 129-point grid).
pub const CAVITY_PROFILE_POINTS: usize = 129;
/// Points per side of the stream-function grid (spacing L/256).
pub const CAVITY_PSI_POINTS: usize = 257;

/// Minimum of a grid function `f[i * g + j]` at `(x_i, y_j)`, refined by a
/// parabola through the neighbours along each axis: `(x, y, f_min)`.
pub fn psi_minimum(f: &[f64], g: usize, lo: DVec2, hi: DVec2) -> Option<(f64, f64, f64)> {
    let (k, &fmin) = f
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let (i, j) = (k / g, k % g);
    let h = DVec2::new(hi.x - lo.x, hi.y - lo.y) / (g - 1) as f64;
    // vertex of the parabola through (−1, a), (0, b), (1, c), clamped to ±½
    let vertex = |a: f64, b: f64, c: f64| {
        let d = a - 2.0 * b + c;
        if d > 0.0 {
            (0.5 * (a - c) / d).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    let (mut sx, mut sy) = (0.0, 0.0);
    let mut value = fmin;
    if i > 0 && i + 1 < g {
        sx = vertex(f[k - g], fmin, f[k + g]);
        value +=
            0.5 * (f[k + g] - f[k - g]) * sx + 0.5 * (f[k - g] - 2.0 * fmin + f[k + g]) * sx * sx;
    }
    if j > 0 && j + 1 < g {
        sy = vertex(f[k - 1], fmin, f[k + 1]);
        value +=
            0.5 * (f[k + 1] - f[k - 1]) * sy + 0.5 * (f[k - 1] - 2.0 * fmin + f[k + 1]) * sy * sy;
    }
    Some((
        lo.x + (i as f64 + sx) * h.x,
        lo.y + (j as f64 + sy) * h.y,
        value,
    ))
}

/// Shepard-normalised SPH interpolation of the velocity at arbitrary
/// `points`: `u(x) = Σ_b V_b u_b W(x − x_b) / Σ_b V_b W(x − x_b)` over the
/// fluid particles and their wall images (β-rule velocities), so that points
/// on and near a wall see the wall velocity. NaN where no particle is within reach.
pub fn interpolate_velocity(
    sim: &Simulation,
    points: &[DVec2],
) -> Result<Vec<DVec2>, isph_neighbours::NeighbourError> {
    use isph_kernels::Kernel;
    // fluid and open-boundary buffer particles alike are sources
    let all = sim.all_particles();
    let ps: &isph_core::Particles = &all;
    let h_max = ps.h.iter().cloned().fold(0.0, f64::max);
    let reach: Vec<f64> = ps.h.iter().map(|&h| sim.kernel().support(h)).collect();
    let images = match &sim.walls() {
        Some(w) => w.build(&ps.pos, &reach, &sim.domain()),
        None => isph_boundary::Images::default(),
    };
    let mut pos = ps.pos.clone();
    pos.extend_from_slice(&images.pos);
    let mut vel = ps.vel.clone();
    if let Some(w) = &sim.walls() {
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
        &sim.domain(),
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

/// Points on the wake centreline of the first body: every Δx/4 from the rear
/// face along +x through the body centre, up to 10 diameters (or the domain
/// end); returns the points' x measured from the rear face in diameters.
fn wake_points(sim: &Simulation, diameter: f64) -> Option<Vec<f64>> {
    wake_geometry(sim, diameter)
        .map(|(pts, x0)| pts.iter().map(|p| (p.x - x0) / diameter).collect())
}

fn wake_geometry(sim: &Simulation, diameter: f64) -> Option<(Vec<DVec2>, f64)> {
    let body = sim.bodies().as_ref()?.bodies().first()?;
    let (lo, hi) = body.bounding_box();
    let yc = 0.5 * (lo.y + hi.y);
    let (step, x_end) = (0.25 * sim.case().dx(), hi.x + 10.0 * diameter);
    // 10 diameters inclusive, or up to the fluid's end exclusive: the domain
    // end, or the outlet line of an open channel, whose search domain extends
    // past its outlet buffer into empty space (a point on a periodic end or
    // past the buffer has no interpolant and would poison the running mean)
    let x_lim = match &sim.open_channel() {
        Some(oc) => oc.params().x_out,
        None => sim.domain().hi.x,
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
/// interpolation, [`interpolate_velocity`]).
fn wake_line(sim: &Simulation, diameter: f64) -> Option<Vec<(f64, f64)>> {
    let (pts, x0) = wake_geometry(sim, diameter)?;
    let u = interpolate_velocity(sim, &pts).ok()?;
    Some(
        pts.iter()
            .zip(&u)
            .map(|(p, v)| ((p.x - x0) / diameter, v.x / sim.case().velocity))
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

/// Standard deviation `σ √(2/N)` of each coefficient of a least-squares
/// sinusoid fitted to `n` samples of white noise of rms `sigma`: the scale
/// of the amplitude such a fit finds in noise alone (Rayleigh-distributed).
pub fn noise_amplitude_scale(sigma: f64, n: usize) -> f64 {
    sigma * (2.0 / n.max(1) as f64).sqrt()
}

/// Signal-to-noise ratio (amplitude over [`noise_amplitude_scale`]) above
/// which a spectral peak of `n` samples is taken as a real oscillation: the
/// largest of ~n/2 independent Rayleigh amplitudes exceeds `k` with
/// probability ≈ (n/2)·exp(−k²/2), set here to 10⁻³, so k = √(2 ln(500 n)).
pub fn shedding_threshold(n: usize) -> f64 {
    (2.0 * (500.0 * n.max(1) as f64).ln()).sqrt()
}

/// Frequency of the largest spectral peak of an unevenly sampled signal
/// `(t, y)`: linear resampling onto 2^k ≥ the sample count points, mean
/// removed, Hann window, zero padding ×4, radix-2 FFT, and a parabola
/// through the log magnitudes of the peak bin and its neighbours. None when
/// the signal is flat or too short.
pub fn dominant_frequency(series: &[(f64, f64)]) -> Option<f64> {
    let n_in = series.len();
    if n_in < 8 {
        return None;
    }
    let (t0, t1) = (series[0].0, series[n_in - 1].0);
    if t1 <= t0 {
        return None;
    }
    let n = n_in.next_power_of_two().min(1 << 16);
    let dt = (t1 - t0) / (n - 1) as f64;
    let mut y = Vec::with_capacity(n);
    let mut j = 0;
    for i in 0..n {
        let t = t0 + i as f64 * dt;
        while j + 2 < n_in && series[j + 1].0 < t {
            j += 1;
        }
        let (a, b) = (series[j], series[j + 1]);
        let s = if b.0 > a.0 {
            ((t - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        y.push(a.1 + s * (b.1 - a.1));
    }
    let mean = y.iter().sum::<f64>() / n as f64;
    let m = 4 * n;
    let mut re = vec![0.0; m];
    let mut im = vec![0.0; m];
    for (i, v) in y.iter().enumerate() {
        let hann = 0.5 - 0.5 * (2.0 * PI * i as f64 / (n - 1) as f64).cos();
        re[i] = (v - mean) * hann;
    }
    fft_in_place(&mut re, &mut im);
    let mag: Vec<f64> = (0..m / 2)
        .map(|k| (re[k] * re[k] + im[k] * im[k]).sqrt())
        .collect();
    let (kmax, &peak) = mag
        .iter()
        .enumerate()
        .skip(1)
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    if peak <= 0.0 || kmax + 1 >= mag.len() {
        return None;
    }
    let (l, c, r) = (
        mag[kmax - 1].max(1e-300).ln(),
        peak.ln(),
        mag[kmax + 1].max(1e-300).ln(),
    );
    let den = l - 2.0 * c + r;
    let shift = if den < 0.0 { 0.5 * (l - r) / den } else { 0.0 };
    Some((kmax as f64 + shift) / (m as f64 * dt))
}

/// The two halves in time of a signal `(t, y)`, split at the middle of its
/// time span. A statistic over each half (its [`sample_mean`], its
/// [`dominant_frequency`]) measures how well a window of this length pins
/// it down: two runs whose St or mean C_D differ by less than their halves
/// do cannot be told apart by that window. None when a half holds fewer
/// than 8 samples.
pub fn window_halves(series: &[(f64, f64)]) -> Option<[&[(f64, f64)]; 2]> {
    let n = series.len();
    if n < 16 {
        return None;
    }
    let mid = 0.5 * (series[0].0 + series[n - 1].0);
    let split = series.partition_point(|s| s.0 < mid);
    let (a, b) = series.split_at(split);
    if a.len() < 8 || b.len() < 8 {
        return None;
    }
    Some([a, b])
}

/// Mean of the values `y` of samples `(t, y)` (unweighted, as `cd_mean`).
pub fn sample_mean(series: &[(f64, f64)]) -> f64 {
    series.iter().map(|s| s.1).sum::<f64>() / series.len().max(1) as f64
}

/// Amplitude of the harmonic of frequency `freq` in an unevenly sampled
/// signal `(t, y)`: the weighted least-squares fit of
/// `a + b cos ωt + c sin ωt` (ω = 2π·freq, trapezoidal weights, so that the
/// fit is that of the piecewise-linear signal), amplitude `√(b² + c²)`.
/// Uncorrelated per-step noise averages out of it, unlike the rms or the
/// peak-to-peak of the raw signal. None when the 3×3 normal equations are
/// singular (fewer than three distinct samples, or ω·span ≈ 0).
pub fn harmonic_amplitude(series: &[(f64, f64)], freq: f64) -> Option<f64> {
    let n = series.len();
    if n < 3 || freq.is_nan() || freq <= 0.0 {
        return None;
    }
    let w = 2.0 * PI * freq;
    let t0 = series[0].0;
    let (mut ata, mut aty) = (glam::DMat3::ZERO, glam::DVec3::ZERO);
    for k in 0..n {
        let lo = series[k.saturating_sub(1)].0;
        let hi = series[(k + 1).min(n - 1)].0;
        let wt = 0.5 * (hi - lo);
        let (t, y) = series[k];
        let phase = w * (t - t0);
        let f = glam::DVec3::new(1.0, phase.cos(), phase.sin());
        aty += wt * y * f;
        // f fᵀ, column by column (symmetric)
        ata += glam::DMat3::from_cols(f.x * f, f.y * f, f.z * f) * wt;
    }
    // singular when a sample set cannot tell the three functions apart
    let scale = ata.x_axis.x.abs().max(f64::MIN_POSITIVE);
    if ata.determinant().abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let c = ata.inverse() * aty;
    Some(c.y.hypot(c.z))
}

/// Iterative radix-2 Cooley–Tukey FFT (length a power of two).
fn fft_in_place(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -2.0 * PI / len as f64;
        for start in (0..n).step_by(len) {
            for k in 0..len / 2 {
                let (wr, wi) = ((ang * k as f64).cos(), (ang * k as f64).sin());
                let (a, b) = (start + k, start + k + len / 2);
                let (xr, xi) = (re[b] * wr - im[b] * wi, re[b] * wi + im[b] * wr);
                re[b] = re[a] - xr;
                im[b] = im[a] - xi;
                re[a] += xr;
                im[a] += xi;
            }
        }
        len <<= 1;
    }
}

/// Open channel geometry as the analysis sees it.
struct OpenChannelGeometry {
    x_in: f64,
    x_out: f64,
    y_lo: f64,
    hgt: f64,
    /// Peak of the fully developed parabola with the inflow's flow rate.
    u_max: f64,
    /// L / U_mean.
    flow_through: f64,
}

/// Errors of one station's profile.
struct StationErrors {
    l2: f64,
    linf: f64,
    v_max: f64,
    flow_rate_error: f64,
    rows: Vec<Vec<f64>>,
}

/// Points per station profile, walls included.
const OPEN_PROFILE_POINTS: usize = 41;

impl OpenChannelGeometry {
    fn of(sim: &Simulation) -> Option<Self> {
        let oc = sim.open_channel()?;
        let hgt = sim.case().channel_height()?;
        let y_lo = sim.case().walls[0].point[1].min(sim.case().walls[1].point[1]);
        let p = oc.params();
        let mean = match p.inflow {
            isph_open::InflowProfile::Uniform { u } => u,
            isph_open::InflowProfile::Parabolic { u_max, .. } => 2.0 / 3.0 * u_max,
        };
        Some(Self {
            x_in: p.x_in,
            x_out: p.x_out,
            y_lo,
            hgt,
            u_max: 1.5 * mean,
            flow_through: (p.x_out - p.x_in) / mean,
        })
    }

    /// ∫₀ᵗ Q_in dt per unit depth (the ramp integrated exactly).
    fn flux_integral(&self, sim: &Simulation) -> f64 {
        let Some(oc) = sim.open_channel() else {
            return 0.0;
        };
        let (t, tr) = (sim.time(), oc.params().ramp_time);
        let ramp_int = if tr > 0.0 && t < tr {
            0.5 * t - 0.5 * tr / PI * (PI * t / tr).sin()
        } else if tr > 0.0 {
            0.5 * tr + (t - tr)
        } else {
            t
        };
        2.0 / 3.0 * self.u_max * self.hgt * ramp_int
    }

    /// Shepard-interpolated u(y) at `stations` stations `x_in + (k + ½)L/S`
    /// against the parabola of the inflow's flow rate.
    fn profile_errors(&self, sim: &Simulation, stations: usize) -> Option<Vec<StationErrors>> {
        let ny = OPEN_PROFILE_POINTS;
        let len = self.x_out - self.x_in;
        let mut pts = Vec::with_capacity(stations * ny);
        for k in 0..stations {
            let x = self.x_in + (k as f64 + 0.5) * len / stations as f64;
            for j in 0..ny {
                pts.push(DVec2::new(
                    x,
                    self.y_lo + self.hgt * j as f64 / (ny - 1) as f64,
                ));
            }
        }
        let u = interpolate_velocity(sim, &pts).ok()?;
        let exact = |y: f64| {
            let s = (y - self.y_lo) / self.hgt;
            4.0 * self.u_max * s * (1.0 - s)
        };
        Some(
            (0..stations)
                .map(|k| {
                    let range = k * ny..(k + 1) * ny;
                    let rows: Vec<Vec<f64>> = range
                        .clone()
                        .map(|i| vec![pts[i].y, u[i].x, u[i].y, exact(pts[i].y)])
                        .collect();
                    let l2 = (rows.iter().map(|r| (r[1] - r[3]).powi(2)).sum::<f64>() / ny as f64)
                        .sqrt()
                        / self.u_max;
                    let linf =
                        rows.iter().map(|r| (r[1] - r[3]).abs()).fold(0.0, f64::max) / self.u_max;
                    let v_max = rows.iter().map(|r| r[2].abs()).fold(0.0, f64::max) / self.u_max;
                    // trapezoidal flow rate against the parabola's 2/3 u_max H
                    let dy = self.hgt / (ny - 1) as f64;
                    let q: f64 = rows
                        .windows(2)
                        .map(|w| 0.5 * (w[0][1] + w[1][1]) * dy)
                        .sum();
                    let q0 = 2.0 / 3.0 * self.u_max * self.hgt;
                    StationErrors {
                        l2,
                        linf,
                        v_max,
                        flow_rate_error: (q - q0) / q0,
                        rows,
                    }
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taylor_green_mode_amplitude_ignores_particle_scale_noise() {
        // 32² lattice, u = 0.7 φ + 0.05 (−1)^(i+j) (1, 1): the checkerboard is
        // discretely orthogonal to φ, so the fit returns 0.7 to rounding
        let (n, l) = (32usize, 2.0);
        let dx = l / n as f64;
        let k = 2.0 * PI / l;
        let (mut pos, mut vel) = (vec![], vec![]);
        for j in 0..n {
            for i in 0..n {
                let r = DVec2::new((i as f64 + 0.5) * dx, (j as f64 + 0.5) * dx);
                let phi = DVec2::new(
                    -(k * r.x).cos() * (k * r.y).sin(),
                    (k * r.x).sin() * (k * r.y).cos(),
                );
                let s = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
                pos.push(r);
                vel.push(0.7 * phi + 0.05 * s * DVec2::ONE);
            }
        }
        let m = vec![dx * dx; n * n];
        let a = taylor_green_mode_amplitude(&pos, &vel, &m, l);
        // rounding of 1024 products of O(1) terms
        assert!((a - 0.7).abs() < 1e-12, "A = {a}");
        // the noise carries energy: the kinetic-energy reading is biased, this is not
        let e: f64 = vel
            .iter()
            .zip(&m)
            .map(|(u, m)| 0.5 * m * u.length_squared())
            .sum();
        let e_mode = 0.5 * 0.7f64.powi(2) * 0.5 * l * l;
        assert!(e / e_mode - 1.0 > 0.01, "E/E_mode = {}", e / e_mode);
    }

    #[test]
    fn log_slope_recovers_an_exponential_rate() {
        let s: Vec<(f64, f64)> = (0..50)
            .map(|k| (0.02 * k as f64, 3.0 * (-0.79 * 0.02 * k as f64).exp()))
            .collect();
        let b = log_slope(&s).unwrap();
        // exact for an exponential up to rounding of ln
        assert!((b + 0.79).abs() < 1e-12, "b = {b}");
        assert!(log_slope(&s[..1]).is_none());
    }

    #[test]
    fn dominant_frequency_recovers_a_noisy_sine_on_uneven_samples() {
        // 12.3 cycles of f = 0.1413 with a drift, a harmonic and uneven Δt
        let f0 = 0.1413;
        let mut t = 0.0;
        let mut s = vec![];
        let mut k = 0u64;
        while t < 87.0 {
            let y = 0.4 * (2.0 * PI * f0 * t).sin() + 0.05 * (4.0 * PI * f0 * t).cos() + 0.002 * t;
            s.push((t, y));
            k += 1;
            t += 0.02 + 0.01 * ((k * 7919) % 13) as f64 / 13.0;
        }
        let f = dominant_frequency(&s).unwrap();
        // Hann + ×4 padding + parabolic refinement: well below the bin width 1/87 (8 %)
        assert!((f - f0).abs() / f0 < 5e-3, "f = {f}");
        assert!(dominant_frequency(&s[..4]).is_none());
    }

    #[test]
    fn shedding_is_detected_in_a_noisy_sine_and_not_in_noise_alone() {
        // the per-step noise of a coarse body's lift (rms 0.7) with and
        // without a 0.3 sinusoid at f = 0.13, 2000 samples over 80 time units
        let (n, f0) = (2000usize, 0.13);
        let noise = |k: u64| {
            // splitmix64 of k: independent uniform samples (an affine map of
            // k alone would be a Weyl sequence, i.e. a spectral line)
            let mut z = k.wrapping_mul(0x9e3779b97f4a7c15);
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
            z ^= z >> 31;
            let r = (z >> 11) as f64 / (1u64 << 53) as f64;
            // uniform on [−1.21, 1.21): rms 0.7
            (2.0 * r - 1.0) * 0.7 * 3f64.sqrt()
        };
        let snr_of = |amp: f64| {
            let s: Vec<(f64, f64)> = (0..n)
                .map(|k| {
                    let t = 0.04 * k as f64;
                    (t, amp * (2.0 * PI * f0 * t).sin() + noise(k as u64 + 1))
                })
                .collect();
            let rms = (s.iter().map(|p| p.1 * p.1).sum::<f64>() / n as f64).sqrt();
            let f = dominant_frequency(&s).unwrap();
            harmonic_amplitude(&s, f).unwrap() / noise_amplitude_scale(rms, n)
        };
        let k = shedding_threshold(n);
        // k = √(2 ln 10⁶) = 5.26 at n = 2000
        assert!((k - 5.26).abs() < 0.01, "k = {k}");
        let (with, without) = (snr_of(0.3), snr_of(0.0));
        // 0.3 / (0.76 √(2/2000)) ≈ 12.5: well above; noise alone below
        assert!(with > k, "signal snr {with}");
        assert!(without < k, "noise snr {without}");
    }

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
    fn window_halves_see_a_drift_and_a_chirp() {
        // uneven samples of y = c(t) + sin(2π φ(t)) over t = 0–200: a mean
        // drifting linearly from 1.0 to 1.2 and a frequency rising linearly
        // from 0.125 to 0.135 (a chirp, f = dφ/dt)
        let (f0, f1, tend) = (0.125, 0.135, 200.0);
        let (mut t, mut k, mut s) = (0.0, 0u64, vec![]);
        while t <= tend {
            let phase = f0 * t + 0.5 * (f1 - f0) / tend * t * t;
            s.push((t, 1.0 + 0.2 * t / tend + (2.0 * PI * phase).sin()));
            k += 1;
            t += 0.01 + 0.004 * ((k * 7919) % 13) as f64 / 13.0;
        }
        let [a, b] = window_halves(&s).unwrap();
        let (ma, mb) = (sample_mean(a), sample_mean(b));
        let (fa, fb) = (
            dominant_frequency(a).unwrap(),
            dominant_frequency(b).unwrap(),
        );
        // the halves' means are 1.05 and 1.15 plus the sine's unfinished
        // cycle, which biases a mean over T by ≤ 1/(π f T) ≈ 0.025 (13 cycles)
        assert!(
            (ma - 1.05).abs() < 0.025 && (mb - 1.15).abs() < 0.025,
            "{ma} {mb}"
        );
        // mean frequencies 0.1275 and 0.1325; 1e-3 (0.8 %): the chirp
        // broadens each half's peak by its own 0.005, whose centre the
        // parabolic fit finds to a fraction of the 0.0025 zero-padded bin
        assert!(
            (fa - 0.1275).abs() < 1e-3 && (fb - 0.1325).abs() < 1e-3,
            "{fa} {fb}"
        );
        // a stationary sine: both halves agree to the peak fit's bias
        let st: Vec<(f64, f64)> = s
            .iter()
            .map(|&(t, _)| (t, (2.0 * PI * 0.13 * t).sin()))
            .collect();
        let [a, b] = window_halves(&st).unwrap();
        let (ga, gb) = (dominant_frequency(a), dominant_frequency(b));
        // 2e-4 (0.15 %): the parabola through log magnitudes of a Hann peak
        // has a bias ≪ the 0.0025 bin
        assert!((ga.unwrap() - gb.unwrap()).abs() < 2e-4, "{ga:?} {gb:?}");
        assert!(window_halves(&s[..15]).is_none());
    }

    #[test]
    fn harmonic_amplitude_ignores_per_step_noise() {
        // a 0.6 sine at f0 with a mean, a second harmonic, a drift and
        // spiky noise of rms ≈ 0.9 (the shape of a coarse body's C_L),
        // unevenly sampled over 10.4 cycles
        let f0 = 0.13;
        let (mut t, mut s, mut k) = (0.0, vec![], 0u64);
        while t < 80.0 {
            k += 1;
            // deterministic pseudo-random noise in [−1, 1), spikes ×3 every 7th sample
            let r = ((k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407)
                >> 11) as f64
                / (1u64 << 53) as f64)
                * 2.0
                - 1.0;
            let noise = if k % 7 == 0 { 3.0 * r } else { 0.6 * r };
            let y = 0.1
                + 0.6 * (2.0 * PI * f0 * t + 0.4).sin()
                + 0.08 * (4.0 * PI * f0 * t).cos()
                + 0.001 * t
                + noise;
            s.push((t, y));
            t += 0.012 + 0.004 * ((k * 7919) % 13) as f64 / 13.0;
        }
        let a = harmonic_amplitude(&s, f0).unwrap();
        // ≈ 6000 samples of noise rms ≈ 0.9: the fit's standard error is
        // ≈ 0.9·√(2/6000) ≈ 0.016, so 5 % (0.03) is two standard errors
        assert!((a - 0.6).abs() < 0.03, "a = {a}");
        // the clean sine alone is fitted to rounding
        let clean: Vec<(f64, f64)> = s
            .iter()
            .map(|&(t, _)| (t, 0.6 * (2.0 * PI * f0 * t + 0.4).sin()))
            .collect();
        // 1e-3: the fit of a sampled sine over a non-integer number of
        // cycles is exact for the continuous piecewise-linear signal, not
        // the sine (linear interpolation error ~ (ωΔt)²/8 ≈ 5e-6)
        let ac = harmonic_amplitude(&clean, f0).unwrap();
        assert!((ac - 0.6).abs() < 1e-3, "clean a = {ac}");
        assert!(harmonic_amplitude(&s[..2], f0).is_none());
    }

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
        let line = wake_line(&sim, 1.0).unwrap();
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

    #[test]
    fn psi_minimum_finds_an_off_grid_paraboloid_vertex() {
        // f = (x − 0.61)² + 2 (y − 0.73)² − 0.1 on a 65² grid: the parabola
        // refinement is exact for a quadratic, so only rounding remains
        let g = 65;
        let (lo, hi) = (DVec2::ZERO, DVec2::ONE);
        let f: Vec<f64> = (0..g * g)
            .map(|k| {
                let (x, y) = ((k / g) as f64 / 64.0, (k % g) as f64 / 64.0);
                (x - 0.61).powi(2) + 2.0 * (y - 0.73).powi(2) - 0.1
            })
            .collect();
        let (x, y, v) = psi_minimum(&f, g, lo, hi).unwrap();
        assert!(
            (x - 0.61).abs() < 1e-12 && (y - 0.73).abs() < 1e-12,
            "{x} {y}"
        );
        assert!((v + 0.1).abs() < 1e-12, "{v}");
    }

    #[test]
    fn series_starts_at_rest_and_reaches_parabola() {
        let (f, nu, h) = (8.0, 1.0, 1.0);
        for i in 1..10 {
            let y = i as f64 / 10.0;
            // 200 terms of an alternating-free series converging like 1/k³·exp: < 1e-6 at t = 0
            assert!(poiseuille_series(y, 0.0, f, nu, h).abs() < 1e-6);
            let steady = f / (2.0 * nu) * y * (h - y);
            assert!((poiseuille_series(y, 10.0, f, nu, h) - steady).abs() < 1e-12);
        }
        // centreline at the first e-folding time of the slowest mode, against direct evaluation
        let t = 1.0 / (PI * PI);
        let u = poiseuille_series(0.5, t, f, nu, h);
        let expect = 1.0
            - 32.0 / PI.powi(3)
                * ((-1.0f64).exp() - (-9.0f64).exp() / 27.0 + (-25.0f64).exp() / 125.0);
        assert!((u - expect).abs() < 1e-4, "{u} vs {expect}");
    }
}
