//! Open channel between two walls with inlet and outlet buffers: velocity
//! profiles at stations along the channel against the parabola of the
//! inflow's flow rate, mass balance, and the fluid particle count after the
//! start-up transient.

use super::interpolate::interpolate;
use super::view::SimView;
use super::{Metrics, Table};
use glam::DVec2;
use std::f64::consts::PI;

/// Parameters and running state.
#[derive(Debug, Clone)]
pub(super) struct OpenChannel {
    /// Number of profile stations.
    pub(super) stations: usize,
    /// Start-up time excluded from the statistics, in flow-through times.
    pub(super) transient: f64,
    /// From the first observation of an open channel on.
    pub(super) state: Option<OpenChannelState>,
}

/// Running state of the open-channel analysis.
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub(super) struct OpenChannelState {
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
    /// Every sample: time and the L2 error per station (`profile_samples.csv`).
    #[serde(default)]
    history: Vec<(f64, Vec<f64>)>,
}

impl OpenChannel {
    pub(super) fn new(stations: usize, transient: f64) -> Self {
        Self {
            stations,
            transient,
            state: None,
        }
    }

    /// Every step: count and mass bookkeeping, profile samples every half
    /// flow-through time after the transient.
    pub(super) fn observe(&mut self, sim: &SimView) {
        let (stations, transient) = (self.stations, self.transient);
        let Some(g) = OpenChannelGeometry::of(sim) else {
            return;
        };
        let (t, ps, totals) = (sim.t(), sim.particles(), sim.open_totals());
        let mass: f64 = ps.m.iter().sum();
        let st = self.state.get_or_insert_with(|| OpenChannelState {
            mass0: mass,
            count: (usize::MAX, 0, 0.0, 0),
            next_sample: transient * g.flow_through,
            worst_l2: vec![0.0; stations],
            worst_linf: vec![0.0; stations],
            ..Default::default()
        });
        if t + 1e-12 < transient * g.flow_through {
            return;
        }
        if st.window_start.is_none() {
            st.window_start = Some((t, totals, mass));
        }
        let n = ps.len();
        st.count.0 = st.count.0.min(n);
        st.count.1 = st.count.1.max(n);
        st.count.2 += n as f64;
        st.count.3 += 1;
        if t + 1e-12 >= st.next_sample {
            st.next_sample += 0.5 * g.flow_through;
            if let Some(errs) = g.profile_errors(sim, stations) {
                for (k, e) in errs.iter().enumerate() {
                    st.worst_l2[k] = st.worst_l2[k].max(e.l2);
                    st.worst_linf[k] = st.worst_linf[k].max(e.linf);
                }
                st.history.push((t, errs.iter().map(|e| e.l2).collect()));
                st.samples += 1;
            }
        }
    }

    /// At the end: mass balance, particle count, profiles.
    pub(super) fn finish(&self, sim: &SimView, m: &mut Metrics, tables: &mut Vec<Table>) {
        let Some(g) = OpenChannelGeometry::of(sim) else {
            return;
        };
        let Some(st) = &self.state else {
            return;
        };
        mass_balance(sim, &g, st, m);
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
        let tot = sim.open_totals();
        m.insert("particles_deleted".into(), tot.deleted as f64);
        m.insert("particles_returned".into(), tot.returned as f64);
        // profiles at the end (tables) and the worst over all samples
        if let Some(errs) = g.profile_errors(sim, self.stations) {
            let mut worst = (0.0f64, 0.0f64);
            for (k, e) in errs.iter().enumerate() {
                let l2 = e.l2.max(st.worst_l2.get(k).copied().unwrap_or(0.0));
                let linf = e.linf.max(st.worst_linf.get(k).copied().unwrap_or(0.0));
                m.insert(format!("profile_l2_x{k}"), l2);
                m.insert(format!("profile_l2_end_x{k}"), e.l2);
                m.insert(format!("flow_rate_error_x{k}"), e.flow_rate_error);
                m.insert(format!("max_abs_v_x{k}"), e.v_max);
                worst = (worst.0.max(l2), worst.1.max(linf));
                tables.push(Table {
                    file: format!("profile_x{k}.csv"),
                    header: vec!["y".into(), "u".into(), "v".into(), "u_exact".into()],
                    rows: e.rows.clone(),
                });
            }
            m.insert("profile_l2_max".into(), worst.0);
            m.insert("profile_linf_max".into(), worst.1);
            // incompressible flow carries the same flux through every
            // station: a spread is particles thinning or piling up along x
            let (lo, hi) = errs
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), e| {
                    (lo.min(e.flow_rate_error), hi.max(e.flow_rate_error))
                });
            m.insert("flow_rate_spread".into(), hi - lo);
            m.insert("profile_samples".into(), st.samples as f64 + 1.0);
            // the samples' history and the mean over samples and the end
            // (the worst sample is a maximum over ~18 draws of a noisy
            // field; the mean says where the error sits)
            let mut rows: Vec<Vec<f64>> = st
                .history
                .iter()
                .map(|(t, l2)| std::iter::once(*t).chain(l2.iter().copied()).collect())
                .collect();
            rows.push(
                std::iter::once(sim.t())
                    .chain(errs.iter().map(|e| e.l2))
                    .collect(),
            );
            let mut mean_max = 0.0f64;
            for k in 0..errs.len() {
                let mean = rows.iter().map(|r| r[k + 1]).sum::<f64>() / rows.len() as f64;
                m.insert(format!("profile_l2_mean_x{k}"), mean);
                mean_max = mean_max.max(mean);
            }
            m.insert("profile_l2_mean_max".into(), mean_max);
            tables.push(Table {
                file: "profile_samples.csv".into(),
                header: std::iter::once("t".to_string())
                    .chain((0..errs.len()).map(|k| format!("l2_x{k}")))
                    .collect(),
                rows,
            });
        }
    }
}

/// Counted mass balance, created against prescribed inflow mass, and the
/// balance over the window after the transient.
fn mass_balance(sim: &SimView, g: &OpenChannelGeometry, st: &OpenChannelState, m: &mut Metrics) {
    let (t, tot, density) = (sim.t(), sim.open_totals(), sim.case().density);
    let mass: f64 = sim.particles().m.iter().sum();
    // counted balance: no particle lost or duplicated anywhere
    let net_in = tot.mass_in - tot.mass_out + tot.mass_returned;
    m.insert(
        "mass_balance_error".into(),
        ((mass - st.mass0) - net_in).abs() / tot.mass_in.max(f64::MIN_POSITIVE),
    );
    // created mass against the prescribed (continuous) inflow
    let prescribed = density * g.flux_integral(sim);
    m.insert("inflow_mass".into(), tot.mass_in);
    m.insert("inflow_mass_prescribed".into(), prescribed);
    m.insert(
        "inflow_mass_error".into(),
        (tot.mass_in - prescribed).abs() / prescribed.max(f64::MIN_POSITIVE),
    );
    m.insert("flow_through_times".into(), t / g.flow_through);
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
    fn of(sim: &SimView) -> Option<Self> {
        let (oc, case) = (sim.open()?, sim.case());
        let hgt = case.channel_height()?;
        let y_lo = case.walls[0].point[1].min(case.walls[1].point[1]);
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
    fn flux_integral(&self, sim: &SimView) -> f64 {
        let Some(oc) = sim.open() else {
            return 0.0;
        };
        let (t, tr) = (sim.t(), oc.params().ramp_time);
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
    fn profile_errors(&self, sim: &SimView, stations: usize) -> Option<Vec<StationErrors>> {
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
        let u = interpolate(sim, &pts).ok()?;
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
