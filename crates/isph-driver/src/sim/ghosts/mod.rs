//! Ghost sources: every particle a fluid particle interacts with that is
//! not itself advanced by the projection step.
//!
//! A fluid particle `a` sums over *sources*: the fluid itself, then one
//! block per boundary model, in the order the models were registered. The
//! scene's models are the open-boundary buffers ([`OpenBoundary`]), the
//! wall images ([`WallGhosts`]) and the segmented-body images
//! ([`BodyGhosts`]); a new boundary model plugs in by implementing
//! [`GhostSource`] and being registered with the simulation, with no edit
//! to the phases of the step.
//!
//! A block is built from the sources laid down before it (its *prefix*):
//! wall images mirror the fluid and the buffer particles; body images
//! mirror the fluid. A ghost either copies its smoothing length, mass,
//! density and pressure unknown from a parent in the prefix
//! ([`Columns::Parent`]) or carries its own ([`Columns::Own`], the buffer
//! particles). [`SourceSet`] owns the concatenation and hands out each
//! block's range; a pressure unknown of `u32::MAX` marks a source whose
//! pressure is a known (Dirichlet) value in the PPE.

mod bodies;
pub mod buffers;
mod walls;

pub use bodies::BodyGhosts;
pub use buffers::OpenBoundary;
pub use walls::WallGhosts;

use super::SimError;
use glam::DVec2;
use isph_boundary::BodyForce;
use isph_core::{Domain, Particles};
use isph_neighbours::NeighbourList;
use isph_operators::PairTerms;
use std::any::Any;
use std::ops::Range;

/// The configuration a source set is built for.
#[derive(Clone, Copy)]
pub struct At<'a> {
    pub step: u64,
    /// Time at the start of the step.
    pub t: f64,
    /// Time since the start of the step of this configuration (0 at `rⁿ`,
    /// `Δt/2` at the predicted midpoint, `Δt` at the predicted end).
    pub ahead: f64,
    /// Fluid positions.
    pub fluid: &'a [DVec2],
    pub domain: &'a Domain,
}

/// The source columns laid down before a model's block (fluid first).
#[derive(Clone, Copy)]
pub struct Prefix<'a> {
    pub n_fluid: usize,
    pub pos: &'a [DVec2],
    pub h: &'a [f64],
    pub rho: &'a [f64],
}

/// Where a block's smoothing lengths, masses, densities and pressure
/// unknowns come from.
pub enum Columns {
    /// Those of a source of the prefix (an image copies its parent's).
    Parent(Vec<u32>),
    /// The ghosts' own (`unknown[k] = u32::MAX`: a known pressure).
    Own {
        h: Vec<f64>,
        m: Vec<f64>,
        rho: Vec<f64>,
        unknown: Vec<u32>,
    },
}

/// One model's ghosts in one source set: positions, columns and the
/// model's own state of this build (downcast by the model only).
pub struct GhostBlock {
    pub pos: Vec<DVec2>,
    pub columns: Columns,
    pub state: Box<dyn Any + Send + Sync>,
}

/// Which values sources with a known pressure take.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Known {
    /// Their stored values (a pressure field).
    Stored,
    /// Zero (a pressure increment of a further projection pass).
    Zero,
}

/// What a model's [`GhostSource::forces`] sees: the fluid and its sources
/// at `rⁿ` (`start`) and, with the end-of-step projection, at the predicted
/// midpoint where the pressure gradient acts (`mid`).
pub struct ForceInput<'a> {
    pub start: GeometryRef<'a>,
    pub mid: Option<GeometryRef<'a>>,
    /// `uⁿ`, `pⁿ⁺¹`, `uⁿ⁺¹`, mass, density, h and ν of the fluid.
    pub vel0: &'a [DVec2],
    pub p: &'a [f64],
    pub vel1: &'a [DVec2],
    pub m: &'a [f64],
    pub rho: &'a [f64],
    pub h: &'a [f64],
    pub nu: &'a [f64],
    /// Source velocities at `rⁿ` from `uⁿ` (the viscous step's).
    pub u_src0: &'a [DVec2],
    /// The midpoint viscous step's fluid and source velocities, if taken.
    pub mid_viscous: Option<(&'a [DVec2], &'a [DVec2])>,
    /// Lattice spacing (surface samples every Δx/2).
    pub dx: f64,
}

/// A source set with its pairs and pair terms.
#[derive(Clone, Copy)]
pub struct GeometryRef<'a> {
    pub pos: &'a [DVec2],
    pub set: &'a SourceSet,
    pub nl: &'a NeighbourList,
    pub terms: &'a PairTerms,
}

/// Forces on a model's solids: the surface-traction integral and the
/// fluid–ghost pair sum, one entry per solid.
pub struct SolidForces {
    pub surface: Vec<BodyForce>,
    pub pairs: Vec<BodyForce>,
}

/// A boundary model that contributes sources to the fluid's sums.
pub trait GhostSource: Send + Sync {
    /// Short name of the model (`walls`, `bodies`, `buffers`).
    fn name(&self) -> &'static str;
    /// The model itself, for callers that know its concrete type
    /// (analyses reading a wall's position, the open-boundary phase).
    fn as_any(&self) -> &dyn Any;
    /// The ghosts for fluid positions `at.fluid` after the sources `prefix`.
    fn build(&self, at: &At<'_>, prefix: &Prefix<'_>) -> Result<GhostBlock, SimError>;
    /// Move the ghosts of `block` with their parents to a new
    /// configuration (the same pairs, e.g. after shifting); `prefix`: the
    /// new positions of the sources before the block.
    fn refresh(&self, block: &mut GhostBlock, at: &At<'_>, prefix: &[DVec2]);
    /// Velocities of the ghosts, appended to `out`, which holds those of
    /// the prefix (fluid velocities first); `pos`: the whole set's positions.
    fn velocities(&self, block: &GhostBlock, n_fluid: usize, pos: &[DVec2], out: &mut Vec<DVec2>);
    /// Pressures of the ghosts appended to `out`, which holds those of the
    /// prefix (the fluid's first); `known`: the values of sources with a
    /// known pressure; `offsets`: this block's [`Self::pressure_offsets`].
    fn pressures(
        &self,
        block: &GhostBlock,
        n_fluid: usize,
        known: Known,
        offsets: Option<&[f64]>,
        out: &mut Vec<f64>,
    );
    /// The stored values of this block's known pressures (`Columns::Own`
    /// blocks whose unknowns are `u32::MAX`); images of such sources copy
    /// their parents'.
    fn known_pressures<'b>(&self, _block: &'b GhostBlock) -> Option<&'b [f64]> {
        None
    }
    /// Hydrostatic pressure offsets of the ghosts under the body
    /// acceleration `force` (`None`: none).
    fn pressure_offsets(
        &self,
        _block: &GhostBlock,
        _prefix: &Prefix<'_>,
        _force: DVec2,
        _domain: &Domain,
    ) -> Option<Vec<f64>> {
        None
    }
    /// The model's pair filter for the configuration of `block`, if it
    /// hides some pairs: whether fluid target `a` interacts with a source,
    /// given `local = Some(k)` for the block's own ghost `k` and `None` for
    /// any other source, and `r_ab` as in the neighbour list. Asked once
    /// per configuration, called once per pair.
    fn pair_filter<'b>(
        &'b self,
        _block: &'b GhostBlock,
        _n_fluid: usize,
    ) -> Option<PairFilter<'b>> {
        None
    }
    /// Whether the model's solid occupies the lattice point `p` (`dx`: the
    /// lattice spacing): the scene's fill leaves it out.
    fn occupies(&self, _p: DVec2, _dx: f64) -> bool {
        false
    }
    /// Put fluid particles that entered the model's solid, as it is at time
    /// `t`, back out (positions wrapped by `domain`); returns how many.
    fn reflect(&self, _t: f64, _pos: &mut [DVec2], _vel: &mut [DVec2], _domain: &Domain) -> usize {
        0
    }
    /// A fluid particle inside the model's solid, as it is at time `t`,
    /// stops the run.
    fn check(
        &self,
        _t: f64,
        _step: u64,
        _pos: &[DVec2],
        _ids: &[u64],
        _domain: &Domain,
    ) -> Result<(), SimError> {
        Ok(())
    }
    /// Bring the model's own state to time `t` (a moving solid's pose),
    /// after a step is committed or the clock is set.
    fn advance(&mut self, _t: f64, _domain: &Domain) {}
    /// Number of solids whose forces [`Self::forces`] reports.
    fn solids(&self) -> usize {
        0
    }
    /// Forces on the model's solids at the end of the correction (`me`:
    /// the model's block index in the sets of `input`).
    fn forces(
        &self,
        _input: &ForceInput<'_>,
        _me: usize,
        _step: u64,
    ) -> Result<Option<SolidForces>, SimError> {
        Ok(None)
    }
}

/// A pair filter (see [`GhostSource::pair_filter`]): `(a, local, r_ab)`.
pub type PairFilter<'b> = Box<dyn Fn(usize, Option<usize>, DVec2) -> bool + 'b>;

/// A block and its range in the set.
pub struct Block {
    pub range: Range<usize>,
    pub ghosts: GhostBlock,
}

/// The sources of one configuration: the fluid, then each model's block.
pub struct SourceSet {
    pub n_fluid: usize,
    pub pos: Vec<DVec2>,
    pub h: Vec<f64>,
    pub m: Vec<f64>,
    pub rho: Vec<f64>,
    pub nu: Vec<f64>,
    /// PPE unknown of each source (`u32::MAX`: a known pressure).
    pub unknown: Vec<u32>,
    /// One block per model, in the models' order.
    pub blocks: Vec<Block>,
}

/// The models of a scene, in their order in every source set.
pub type Models<'a> = [&'a dyn GhostSource];

impl SourceSet {
    /// The sources of the fluid `fluid` (h, m, ρ; positions `at.fluid`)
    /// and of every model, with viscosity `nu` everywhere.
    pub fn build(
        models: &Models<'_>,
        at: &At<'_>,
        fluid: &Particles,
        nu: f64,
    ) -> Result<Self, SimError> {
        let n = at.fluid.len();
        let mut set = SourceSet {
            n_fluid: n,
            pos: at.fluid.to_vec(),
            h: fluid.h.clone(),
            m: fluid.m.clone(),
            rho: fluid.rho.clone(),
            nu: Vec::new(),
            unknown: (0..n as u32).collect(),
            blocks: Vec::with_capacity(models.len()),
        };
        for model in models {
            let prefix = Prefix {
                n_fluid: n,
                pos: &set.pos,
                h: &set.h,
                rho: &set.rho,
            };
            let ghosts = model.build(at, &prefix)?;
            let start = set.pos.len();
            set.pos.extend_from_slice(&ghosts.pos);
            match &ghosts.columns {
                Columns::Parent(parent) => {
                    for &a in parent {
                        let a = a as usize;
                        set.h.push(set.h[a]);
                        set.m.push(set.m[a]);
                        set.rho.push(set.rho[a]);
                        set.unknown.push(set.unknown[a]);
                    }
                }
                Columns::Own { h, m, rho, unknown } => {
                    set.h.extend_from_slice(h);
                    set.m.extend_from_slice(m);
                    set.rho.extend_from_slice(rho);
                    set.unknown.extend_from_slice(unknown);
                }
            }
            set.blocks.push(Block {
                range: start..set.pos.len(),
                ghosts,
            });
        }
        set.nu = vec![nu; set.pos.len()];
        Ok(set)
    }

    /// Number of sources.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the set has no source (a scene without fluid).
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// The model's state of block `i`, if it is of type `T`.
    pub fn state<T: 'static>(&self, i: usize) -> Option<&T> {
        self.blocks.get(i)?.ghosts.state.downcast_ref()
    }

    /// Move the set to new fluid positions `fluid` with the same pairs:
    /// every block refreshed after its prefix.
    pub fn refresh(&mut self, models: &Models<'_>, at: &At<'_>) {
        let n = self.n_fluid;
        self.pos[..n].copy_from_slice(at.fluid);
        for (model, block) in models.iter().zip(&mut self.blocks) {
            let (prefix, rest) = self.pos.split_at_mut(block.range.start);
            model.refresh(&mut block.ghosts, at, prefix);
            rest[..block.range.len()].copy_from_slice(&block.ghosts.pos);
        }
    }

    /// Velocities of all sources: the fluid's `vel`, then each block's.
    pub fn velocities(&self, models: &Models<'_>, vel: &[DVec2]) -> Vec<DVec2> {
        let mut v = Vec::with_capacity(self.len());
        v.extend_from_slice(vel);
        for (model, block) in models.iter().zip(&self.blocks) {
            model.velocities(&block.ghosts, self.n_fluid, &self.pos, &mut v);
        }
        debug_assert_eq!(v.len(), self.len());
        v
    }

    /// Pressures of all sources: the fluid's `p`, then each block's
    /// (`offsets`: [`Self::pressure_offsets`]).
    pub fn pressures(
        &self,
        models: &Models<'_>,
        p: &[f64],
        known: Known,
        offsets: Option<&Offsets>,
    ) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.len());
        v.extend_from_slice(p);
        for (i, (model, block)) in models.iter().zip(&self.blocks).enumerate() {
            let off = offsets.and_then(|o| o.blocks[i].as_deref());
            model.pressures(&block.ghosts, self.n_fluid, known, off, &mut v);
        }
        debug_assert_eq!(v.len(), self.len());
        v
    }

    /// Hydrostatic pressure offsets of the ghosts under `force` (`None`
    /// when no model has any).
    pub fn pressure_offsets(
        &self,
        models: &Models<'_>,
        force: DVec2,
        domain: &Domain,
    ) -> Option<Offsets> {
        let blocks: Vec<Option<Vec<f64>>> = models
            .iter()
            .zip(&self.blocks)
            .map(|(model, block)| {
                let s = block.range.start;
                let prefix = Prefix {
                    n_fluid: self.n_fluid,
                    pos: &self.pos[..s],
                    h: &self.h[..s],
                    rho: &self.rho[..s],
                };
                model.pressure_offsets(&block.ghosts, &prefix, force, domain)
            })
            .collect();
        blocks
            .iter()
            .any(Option::is_some)
            .then_some(Offsets { blocks })
    }

    /// The offsets as one column over all sources (zero elsewhere).
    pub fn offsets_column(&self, off: &Offsets) -> Vec<f64> {
        let mut q = vec![0.0; self.len()];
        for (block, o) in self.blocks.iter().zip(&off.blocks) {
            if let Some(o) = o {
                q[block.range.clone()].copy_from_slice(o);
            }
        }
        q
    }

    /// Whether some source has a known pressure.
    pub fn has_known(&self) -> bool {
        self.unknown.contains(&u32::MAX)
    }

    /// The known pressures as a column over all sources and its indicator
    /// (1 where known), zero elsewhere: the PPE's Dirichlet data.
    pub fn known_columns(&self, models: &Models<'_>) -> (Vec<f64>, Vec<f64>) {
        let len = self.len();
        let (mut q, mut ind) = (vec![0.0; len], vec![0.0; len]);
        for (model, block) in models.iter().zip(&self.blocks) {
            let r = block.range.clone();
            match &block.ghosts.columns {
                Columns::Own { unknown, .. } => {
                    if let Some(vals) = model.known_pressures(&block.ghosts) {
                        for (k, &u) in unknown.iter().enumerate() {
                            if u == u32::MAX {
                                q[r.start + k] = vals[k];
                                ind[r.start + k] = 1.0;
                            }
                        }
                    }
                }
                Columns::Parent(parent) => {
                    for (k, &a) in parent.iter().enumerate() {
                        if self.unknown[r.start + k] == u32::MAX {
                            q[r.start + k] = q[a as usize];
                            ind[r.start + k] = 1.0;
                        }
                    }
                }
            }
        }
        (q, ind)
    }

    /// The models' named ranges (`fluid` first).
    pub fn ranges<'m>(
        &self,
        models: &'m Models<'_>,
    ) -> impl Iterator<Item = (&'static str, Range<usize>)> + 'm
    where
        Self: 'm,
    {
        let fluid = std::iter::once(("fluid", 0..self.n_fluid));
        let blocks: Vec<_> = self.blocks.iter().map(|b| b.range.clone()).collect();
        fluid.chain(models.iter().zip(blocks).map(|(m, r)| (m.name(), r)))
    }

    /// The number of ghosts of the model named `name`.
    pub fn count(&self, models: &Models<'_>, name: &str) -> usize {
        self.ranges(models)
            .filter(|(n, _)| *n == name)
            .map(|(_, r)| r.len())
            .sum()
    }
}

/// Hydrostatic pressure offsets per block (see
/// [`SourceSet::pressure_offsets`]).
pub struct Offsets {
    pub blocks: Vec<Option<Vec<f64>>>,
}
