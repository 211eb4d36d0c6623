//! Inlet and outlet buffers ([`OpenChannel`]): layers of particles beyond
//! the open ends whose velocity is imposed (inflow profile; Orlanski or
//! frozen outlet) and whose pressure is that of their closest fluid
//! particle, their *link*: its PPE unknown (implicit zero normal gradient)
//! or, with lagged buffer pressures, its value of the previous step (a
//! known, Dirichlet value).

use super::{At, Columns, GhostBlock, GhostSource, Known, Prefix};
use crate::sim::SimError;
use glam::DVec2;
use isph_core::Particles;
use isph_open::{OpenChannel, TransferTotals};
use std::any::Any;

/// The open ends of a channel: the buffer particles and their model.
pub struct OpenBoundary {
    pub channel: OpenChannel,
    /// The buffer particles (kinds `InletBuffer`/`OutletBuffer`) at the
    /// start of the step.
    pub buffers: Particles,
    /// Particles that entered, left or returned so far.
    pub totals: TransferTotals,
    /// Buffer pressures are known values in the PPE (`BufferPressure::Lagged`).
    pub lagged: bool,
}

/// A buffer block's state: the buffer particles at the block's
/// configuration and the link of each.
pub struct BufferState {
    pub particles: Particles,
    pub links: Vec<u32>,
}

fn state(block: &GhostBlock) -> &BufferState {
    // Invariant: a set hands each model only the blocks its own `build` made,
    // so the state is of this model's type and the downcast cannot fail.
    block
        .state
        .downcast_ref()
        .expect("a buffer block holds its particles")
}

impl OpenBoundary {
    /// The buffer particles moved kinematically by `ahead` from the start
    /// of the step at time `t`.
    pub fn moved(&self, ahead: f64, t: f64) -> Particles {
        let mut b = self.buffers.clone();
        if ahead != 0.0 {
            self.channel.move_buffers(ahead, t, &mut b);
        }
        b
    }
}

impl GhostSource for OpenBoundary {
    fn name(&self) -> &'static str {
        "buffers"
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn build(&self, at: &At<'_>, _prefix: &Prefix<'_>) -> Result<GhostBlock, SimError> {
        let particles = self.moved(at.ahead, at.t);
        let links = self
            .channel
            .links(at.fluid, &particles)
            .map_err(|source| SimError::Open {
                step: at.step,
                source,
            })?;
        let unknown = if self.lagged {
            vec![u32::MAX; links.len()]
        } else {
            links.clone()
        };
        Ok(GhostBlock {
            pos: particles.pos.clone(),
            columns: Columns::Own {
                h: particles.h.clone(),
                m: particles.m.clone(),
                rho: particles.rho.clone(),
                unknown,
            },
            state: Box::new(BufferState { particles, links }),
        })
    }
    fn refresh(&self, block: &mut GhostBlock, at: &At<'_>, _prefix: &[DVec2]) {
        // the block is this model's (see `state`)
        let st: &mut BufferState = block
            .state
            .downcast_mut()
            .expect("a buffer block holds its particles");
        st.particles = self.moved(at.ahead, at.t);
        block.pos.copy_from_slice(&st.particles.pos);
    }
    fn velocities(&self, block: &GhostBlock, _n: usize, _pos: &[DVec2], out: &mut Vec<DVec2>) {
        out.extend_from_slice(&state(block).particles.vel);
    }
    fn pressures(
        &self,
        block: &GhostBlock,
        _n: usize,
        known: Known,
        _offsets: Option<&[f64]>,
        out: &mut Vec<f64>,
    ) {
        let st = state(block);
        match (self.lagged, known) {
            (true, Known::Stored) => out.extend_from_slice(&st.particles.p),
            (true, Known::Zero) => out.extend(std::iter::repeat_n(0.0, st.links.len())),
            (false, _) => {
                for &f in &st.links {
                    let pf = out[f as usize];
                    out.push(pf);
                }
            }
        }
    }
    fn known_pressures<'b>(&self, block: &'b GhostBlock) -> Option<&'b [f64]> {
        self.lagged.then(|| state(block).particles.p.as_slice())
    }
}
