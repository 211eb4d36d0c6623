//! Phase "sources, neighbours and pair terms": the source set of one
//! configuration of the fluid, its CSR neighbour list (pairs hidden by a
//! model's filter removed) and the pair terms `∇W_ab` and Morris's factor,
//! computed once per configuration and shared by every operator.

use super::ghosts::{GeometryRef, Models, SourceSet};
use super::{SimError, StepPlan};
use glam::DVec2;
use isph_core::{Domain, Particles};
use isph_kernels::{Kernel, KernelChoice};
use isph_neighbours::{Cutoff, NeighbourList, NeighbourSearch};
use isph_operators as ops;
use rayon::prelude::*;

/// The fluid at one configuration with its sources and pairs.
pub struct Geometry {
    /// Fluid positions.
    pub pos: Vec<DVec2>,
    pub set: SourceSet,
    pub nl: NeighbourList,
    pub terms: ops::PairTerms,
}

impl Geometry {
    pub fn as_ref(&self) -> GeometryRef<'_> {
        GeometryRef {
            pos: &self.pos,
            set: &self.set,
            nl: &self.nl,
            terms: &self.terms,
        }
    }

    /// The operator context of this configuration (`pairs`: with the
    /// stored pair terms).
    pub fn context<'a>(
        &'a self,
        fluid: &'a Particles,
        plan: &StepPlan,
        pairs: bool,
    ) -> ops::SphContext<'a, KernelChoice> {
        context(
            fluid,
            plan,
            &self.nl,
            &self.set,
            pairs.then_some(&self.terms),
        )
    }

    /// Hand the list and terms back for reuse by the next step.
    pub fn into_storage(self) -> (NeighbourList, ops::PairTerms) {
        (self.nl, self.terms)
    }
}

/// Operator context: fluid targets, sources of `set`.
pub fn context<'a>(
    fluid: &'a Particles,
    plan: &StepPlan,
    nl: &'a NeighbourList,
    set: &'a SourceSet,
    pairs: Option<&'a ops::PairTerms>,
) -> ops::SphContext<'a, KernelChoice> {
    ops::SphContext {
        kernel: plan.kernel,
        nl,
        h_t: &fluid.h,
        rho_t: &fluid.rho,
        h_s: &set.h,
        m_s: &set.m,
        rho_s: &set.rho,
        eta2: plan.eta2,
        pairs,
    }
}

/// The neighbour list of the fluid at `pos` among the sources of `set`,
/// with the models' pair filters applied; a fluid particle without a
/// fluid neighbour stops the run.
#[allow(clippy::too_many_arguments)]
pub fn pairs_into(
    search: &mut NeighbourSearch,
    nl: &mut NeighbourList,
    models: &Models<'_>,
    fluid: &Particles,
    plan: &StepPlan,
    pos: &[DVec2],
    set: &SourceSet,
    domain: &Domain,
    step: u64,
) -> Result<(), SimError> {
    let n = pos.len();
    let cutoff = cutoff_for(plan.kernel, &fluid.h, &set.h);
    search
        .build_into(nl, pos, &set.pos, domain, cutoff, true)
        .map_err(|source| SimError::Neighbours { step, source })?;
    let filters: Vec<_> = models
        .iter()
        .zip(&set.blocks)
        .filter_map(|(m, blk)| Some((m.pair_filter(&blk.ghosts, n)?, blk.range.clone())))
        .collect();
    if !filters.is_empty() {
        nl.retain_pairs(|a, b, r| {
            let b = b as usize;
            filters.iter().all(|(keep, range)| {
                let local = range.contains(&b).then(|| b - range.start);
                keep(a, local, r)
            })
        });
    }
    check_isolated(fluid, step, nl, pos)
}

/// A fluid particle that sees no other fluid particle makes a zero PPE
/// row: stop with its id and position.
fn check_isolated(
    fluid: &Particles,
    step: u64,
    nl: &NeighbourList,
    pos: &[DVec2],
) -> Result<(), SimError> {
    let n = fluid.len();
    let lonely = |a: usize| !nl.range(a).any(|k| (nl.index[k] as usize) < n);
    if (0..n).into_par_iter().any(lonely) {
        let bad: Vec<usize> = (0..n).filter(|&a| lonely(a)).collect();
        return Err(SimError::Isolated {
            step,
            ids: bad.iter().take(10).map(|&a| fluid.id[a]).collect(),
            pos: pos[bad[0]],
        });
    }
    Ok(())
}

/// Cut-off of a neighbour search over targets with smoothing lengths `h`
/// and sources with `h_source`: uniform when every target has the same h.
fn cutoff_for<'a>(kernel: KernelChoice, h: &'a [f64], h_source: &'a [f64]) -> Cutoff<'a> {
    let h_max = h.iter().cloned().fold(0.0, f64::max);
    if h.iter().all(|&x| x == h_max) {
        Cutoff::Uniform(kernel.support(h_max))
    } else {
        Cutoff::VariableH {
            kappa: kernel.kappa(),
            h_target: h,
            h_source,
        }
    }
}
