//! Comparison of a run with its reference solution (the `metrics` of
//! `summary.json`) and the CSV profiles behind it.
//!
//! One module per analysis of [`config::Analysis`](crate::config::Analysis),
//! each with its own running state: `taylor_green`, `poiseuille`,
//! `channel` (relaxed-driving channel flow rate), `open_channel`,
//! `bluff_body` (with its wake centreline in `wake`) and `cavity`. The
//! signal tools they share (fits, FFT, window halves) are in `signal`, the
//! velocity interpolation in `interpolate`; `view` is the one place that
//! reads the simulation, and `checkpoint` the checkpointed form of an
//! [`Analyser`].

use crate::config::{Analysis, BodyPenetration, Case};
use crate::sim::Simulation;
use std::collections::BTreeMap;

mod bluff_body;
mod cavity;
mod channel;
mod checkpoint;
mod interpolate;
mod open_channel;
mod poiseuille;
mod signal;
mod taylor_green;
mod view;
mod wake;

pub use cavity::{psi_minimum, CAVITY_PROFILE_POINTS, CAVITY_PSI_POINTS};
pub use interpolate::interpolate_velocity;
pub use poiseuille::poiseuille_series;
pub use signal::{
    dominant_frequency, harmonic_amplitude, noise_amplitude_scale, sample_mean, shedding_threshold,
    window_halves,
};
pub use wake::{recirculation_length, WAKE_SAMPLE_INTERVAL};

use bluff_body::BluffBody;
use channel::ChannelFlowRate;
use open_channel::OpenChannel;
use poiseuille::Poiseuille;
use taylor_green::TaylorGreen;
use view::SimView;

/// Metrics are named numbers.
pub type Metrics = BTreeMap<String, f64>;

/// A CSV table produced by the analysis (file name, header, rows).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Table {
    pub file: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

/// Running analysis state: the case's analysis with its own state, the
/// body reflections, and the metrics and tables so far (checkpointed with
/// the simulation as one flat record, see `checkpoint.rs`).
#[derive(Debug, Clone)]
pub struct Analyser {
    state: State,
    reflections: Reflections,
    pub metrics: Metrics,
    pub tables: Vec<Table>,
}

/// The analysis of the case with its parameters and running state.
#[derive(Debug, Clone)]
enum State {
    None,
    TaylorGreen(TaylorGreen),
    Poiseuille(Poiseuille),
    ChannelFlowRate(ChannelFlowRate),
    OpenChannel(OpenChannel),
    BluffBody(BluffBody),
    Cavity,
}

/// Particles put back out of a body (`checks.body_penetration = Reflect`),
/// whatever the analysis.
#[derive(Debug, Clone, Copy, Default)]
struct Reflections {
    total: u64,
    /// Largest number in one step.
    most: u64,
    /// Time of the last.
    last: f64,
}

impl State {
    /// The analysis `kind` before its first observation.
    fn new(kind: &Analysis) -> Self {
        match kind {
            Analysis::None => State::None,
            Analysis::TaylorGreen => State::TaylorGreen(TaylorGreen::default()),
            Analysis::Poiseuille { times } => State::Poiseuille(Poiseuille::new(times)),
            Analysis::ChannelFlowRate => State::ChannelFlowRate(ChannelFlowRate::default()),
            Analysis::OpenChannel {
                stations,
                transient,
            } => State::OpenChannel(OpenChannel::new(*stations, *transient)),
            Analysis::BluffBody { diameter, start } => {
                State::BluffBody(BluffBody::new(*diameter, *start))
            }
            Analysis::Cavity => State::Cavity,
        }
    }

    /// The analysis and its parameters.
    fn kind(&self) -> Analysis {
        match self {
            State::None => Analysis::None,
            State::TaylorGreen(_) => Analysis::TaylorGreen,
            State::Poiseuille(p) => Analysis::Poiseuille {
                times: p.times.clone(),
            },
            State::ChannelFlowRate(_) => Analysis::ChannelFlowRate,
            State::OpenChannel(o) => Analysis::OpenChannel {
                stations: o.stations,
                transient: o.transient,
            },
            State::BluffBody(b) => Analysis::BluffBody {
                diameter: b.diameter,
                start: b.start,
            },
            State::Cavity => Analysis::Cavity,
        }
    }
}

impl Reflections {
    fn observe(&mut self, sim: &SimView) {
        let k = sim.reflections();
        if k > 0 {
            *self = Reflections {
                total: self.total + k,
                most: self.most.max(k),
                last: sim.t(),
            };
        }
    }

    fn finish(&self, metrics: &mut Metrics) {
        metrics.insert("body_reflections".into(), self.total as f64);
        metrics.insert("body_reflections_max_step".into(), self.most as f64);
        if self.total > 0 {
            metrics.insert("body_reflection_last_time".into(), self.last);
        }
    }
}

impl Analyser {
    pub fn new(case: &Case) -> Self {
        Self {
            state: State::new(&case.analysis),
            reflections: Reflections::default(),
            metrics: Metrics::new(),
            tables: vec![],
        }
    }

    /// Take the analysis parameters of a changed case (a resume with
    /// overrides, e.g. another averaging start). The running state stays;
    /// `false` (and nothing changed) when the kind of analysis differs.
    pub fn reconfigure(&mut self, kind: &Analysis) -> bool {
        match (&mut self.state, kind) {
            (State::Poiseuille(p), Analysis::Poiseuille { times }) => p.times = times.clone(),
            (
                State::OpenChannel(o),
                Analysis::OpenChannel {
                    stations,
                    transient,
                },
            ) => (o.stations, o.transient) = (*stations, *transient),
            (State::BluffBody(b), Analysis::BluffBody { diameter, start }) => {
                b.reconfigure(*diameter, *start)
            }
            (State::None, Analysis::None)
            | (State::TaylorGreen(_), Analysis::TaylorGreen)
            | (State::ChannelFlowRate(_), Analysis::ChannelFlowRate)
            | (State::Cavity, Analysis::Cavity) => {}
            _ => return false,
        }
        true
    }

    /// Times at which the run must land exactly (analysis samples).
    pub fn stop_times(&self) -> Vec<f64> {
        match &self.state {
            State::Poiseuille(p) => p.times.clone(),
            _ => vec![],
        }
    }

    /// Observe the state after a step (or the initial state).
    pub fn observe(&mut self, sim: &Simulation) {
        let sim = SimView::new(sim);
        self.reflections.observe(&sim);
        match &mut self.state {
            State::TaylorGreen(a) => a.observe(&sim),
            State::ChannelFlowRate(a) => a.observe(&sim),
            State::Poiseuille(a) => a.observe(&sim, &mut self.metrics, &mut self.tables),
            State::OpenChannel(a) => a.observe(&sim),
            State::BluffBody(a) => a.observe(&sim),
            State::Cavity | State::None => {}
        }
    }

    /// Final metrics at the end of the run.
    pub fn finish(&mut self, sim: &Simulation) {
        let sim = SimView::new(sim);
        let (metrics, tables) = (&mut self.metrics, &mut self.tables);
        if sim.case().checks.body_penetration == BodyPenetration::Reflect {
            self.reflections.finish(metrics);
        }
        match &self.state {
            State::TaylorGreen(a) => a.finish(&sim, metrics, tables),
            State::Poiseuille(a) => a.finish(&sim, metrics, tables),
            State::ChannelFlowRate(a) => a.finish(&sim, metrics, tables),
            State::Cavity => cavity::finish(&sim, metrics, tables),
            State::OpenChannel(a) => a.finish(&sim, metrics, tables),
            State::BluffBody(a) => a.finish(&sim, metrics, tables),
            State::None => {}
        }
    }
}
