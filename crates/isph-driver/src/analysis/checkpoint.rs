//! The checkpointed form of an [`Analyser`]: one flat record holding the
//! analysis kind and the series of every analysis (empty for the others),
//! so that checkpoints stay readable across versions (fields added later
//! default to empty) and are written exactly as before the analyses got
//! their own state.

use super::bluff_body::BluffBody;
use super::channel::ChannelFlowRate;
use super::open_channel::{OpenChannel, OpenChannelState};
use super::poiseuille::Poiseuille;
use super::taylor_green::TaylorGreen;
use super::wake::WakeMean;
use super::{Analyser, Metrics, Reflections, State, Table};
use crate::config::Analysis;
use serde::{Deserialize, Serialize};

/// The record as written (borrowed from the analyser).
#[derive(Serialize)]
#[serde(rename = "Analyser")]
struct Written<'a> {
    kind: Analysis,
    ke: &'a [(f64, f64)],
    tg_mode: &'a [(f64, f64)],
    channel: &'a [(f64, f64, f64)],
    sampled: &'a [f64],
    open: Option<&'a OpenChannelState>,
    forces: &'a [(f64, f64, f64)],
    forces_pairs: &'a [(f64, f64)],
    reflections: (u64, u64, f64),
    wake: Option<&'a WakeMean>,
    #[serde(skip_serializing_if = "<[_]>::is_empty")]
    stagnation: &'a [(f64, f64)],
    metrics: &'a Metrics,
    tables: &'a [Table],
}

/// The record as read.
#[derive(Deserialize)]
#[serde(rename = "Analyser")]
struct Read {
    kind: Analysis,
    ke: Vec<(f64, f64)>,
    #[serde(default)]
    tg_mode: Vec<(f64, f64)>,
    channel: Vec<(f64, f64, f64)>,
    sampled: Vec<f64>,
    #[serde(default)]
    open: Option<OpenChannelState>,
    #[serde(default)]
    forces: Vec<(f64, f64, f64)>,
    #[serde(default)]
    forces_pairs: Vec<(f64, f64)>,
    #[serde(default)]
    reflections: (u64, u64, f64),
    #[serde(default)]
    wake: Option<WakeMean>,
    #[serde(default)]
    stagnation: Vec<(f64, f64)>,
    metrics: Metrics,
    tables: Vec<Table>,
}

impl Serialize for Analyser {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let r = &self.reflections;
        let mut w = Written {
            kind: self.state.kind(),
            ke: &[],
            tg_mode: &[],
            channel: &[],
            sampled: &[],
            open: None,
            forces: &[],
            forces_pairs: &[],
            reflections: (r.total, r.most, r.last),
            wake: None,
            stagnation: &[],
            metrics: &self.metrics,
            tables: &self.tables,
        };
        match &self.state {
            State::TaylorGreen(a) => (w.ke, w.tg_mode) = (&a.ke, &a.tg_mode),
            State::Poiseuille(a) => w.sampled = &a.sampled,
            State::ChannelFlowRate(a) => w.channel = &a.channel,
            State::OpenChannel(a) => w.open = a.state.as_ref(),
            State::BluffBody(a) => {
                (w.forces, w.forces_pairs) = (&a.forces, &a.forces_pairs);
                w.wake = a.wake.as_ref();
                w.stagnation = &a.stagnation;
            }
            State::Cavity | State::None => {}
        }
        w.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Analyser {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let r = Read::deserialize(d)?;
        let state = match r.kind {
            Analysis::None => State::None,
            Analysis::TaylorGreen => State::TaylorGreen(TaylorGreen {
                ke: r.ke,
                tg_mode: r.tg_mode,
            }),
            Analysis::Poiseuille { times } => State::Poiseuille(Poiseuille {
                times,
                sampled: r.sampled,
            }),
            Analysis::ChannelFlowRate => {
                State::ChannelFlowRate(ChannelFlowRate { channel: r.channel })
            }
            Analysis::OpenChannel {
                stations,
                transient,
            } => State::OpenChannel(OpenChannel {
                stations,
                transient,
                state: r.open,
            }),
            Analysis::BluffBody { diameter, start } => State::BluffBody(BluffBody {
                diameter,
                start,
                forces: r.forces,
                forces_pairs: r.forces_pairs,
                wake: r.wake,
                stagnation: r.stagnation,
            }),
            Analysis::Cavity => State::Cavity,
        };
        let (total, most, last) = r.reflections;
        Ok(Analyser {
            state,
            reflections: Reflections { total, most, last },
            metrics: r.metrics,
            tables: r.tables,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Case;
    use crate::sim::Simulation;

    /// A checkpoint record round-trips to the same text, and one written
    /// before the analyses had their own state (every series present) reads.
    #[test]
    fn the_checkpoint_record_round_trips_and_old_records_read() {
        let text = r#"Case(name: "w", reynolds: 40.0, resolution: 10, t_end: 1.0,
            domain: (lo: (0.0, 0.0), hi: (8.0, 4.0), periodic: (true, true)),
            bodies: [(shape: Square(1.0), centre: (1.5, 2.0))],
            driving: Constant((0.5, 0.0)),
            analysis: BluffBody(diameter: 1.0, start: 0.0))"#;
        let case = Case::from_ron(text, "test").unwrap();
        let sim = Simulation::new(case.clone()).unwrap();
        let mut a = Analyser::new(&case);
        a.observe(&sim);
        a.metrics.insert("x".into(), 1.5);
        let json = serde_json::to_string(&a).unwrap();
        assert!(
            json.starts_with(r#"{"kind":{"BluffBody":{"diameter":1.0,"start":0.0}},"ke":[],"tg_mode":[],"channel":[],"sampled":[],"open":null,"forces":["#),
            "{json}"
        );
        assert!(json.contains(r#""wake":{"next":0.5,"#), "{json}");
        let b: Analyser = serde_json::from_str(&json).unwrap();
        assert_eq!(serde_json::to_string(&b).unwrap(), json);
        // the oldest form: no tg_mode, forces, reflections or wake
        let old = r#"{"kind":"TaylorGreen","ke":[[0.0,1.0],[0.1,0.9]],"channel":[],"sampled":[],"metrics":{},"tables":[]}"#;
        let c: Analyser = serde_json::from_str(old).unwrap();
        assert_eq!(
            serde_json::to_string(&c).unwrap(),
            r#"{"kind":"TaylorGreen","ke":[[0.0,1.0],[0.1,0.9]],"tg_mode":[],"channel":[],"sampled":[],"open":null,"forces":[],"forces_pairs":[],"reflections":[0,0,0.0],"wake":null,"metrics":{},"tables":[]}"#
        );
    }
}
