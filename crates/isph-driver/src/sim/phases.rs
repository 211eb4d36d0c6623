//! Phases "predict", "project" and "correct and move" of the step.
//!
//! * predict: `u* = uⁿ + Δt (ν∇²uⁿ + f)` with the β-rule ghost velocities;
//!   with the end-of-step projection also the predicted end velocity
//!   `ũ = u* − Δt ∇pⁿ/ρ`, the predicted end and midpoint configurations
//!   with their own sources and pairs, and with the midpoint viscous step
//!   the viscous term again at the midpoint with `ū = (uⁿ + ũ)/2`;
//! * project: `L pⁿ⁺¹ = −(∇·u*)/Δt` with `L = −∇·(1/ρ ∇)` (ghost unknowns
//!   their parents' or known values), the density-invariance source
//!   `−γ (1 − Σ V W / S₀)/Δt²`, then `uⁿ⁺¹ = u* − (Δt/ρ)∇pⁿ⁺¹`, repeated
//!   on `uⁿ⁺¹` for further passes with the same matrix;
//! * correct and move: `rⁿ⁺¹ = rⁿ + Δt (uⁿ + uⁿ⁺¹)/2` and the forces on
//!   the solids.

use super::geometry::{self, Geometry};
use super::ghosts::{At, ForceInput, Known, Models, Offsets, SolidForces, SourceSet};
use super::{PhaseTimes, PpeRecovery, SimError, StepPlan};
use glam::DVec2;
use isph_core::{Domain, Particles};
use isph_kernels::KernelChoice;
use isph_neighbours::{NeighbourList, NeighbourSearch};
use isph_operators as ops;
use isph_ppe::{
    assemble_reusing, Couplings, PpeMatrix, PpeSolver, Preconditioner, SolveInfo, SolveParams,
    SolverKind,
};
use rayon::prelude::*;
use std::time::Instant;

/// What every phase of one step reads.
#[derive(Clone, Copy)]
pub struct StepCtx<'a> {
    pub plan: &'a StepPlan,
    pub models: &'a Models<'a>,
    /// The fluid at the start of the step.
    pub fluid: &'a Particles,
    pub domain: &'a Domain,
    /// Time at the start of the step.
    pub t: f64,
    pub step: u64,
    pub dt: f64,
    /// Body acceleration of the driving force.
    pub force: DVec2,
}

impl StepCtx<'_> {
    fn at<'p>(&'p self, ahead: f64, fluid: &'p [DVec2]) -> At<'p> {
        At {
            step: self.step,
            t: self.t,
            ahead,
            fluid,
            domain: self.domain,
        }
    }
}

/// Storage of the per-configuration pairs and terms kept between steps
/// (recomputed every step; kept only to save allocations).
#[derive(Default)]
pub struct Storage {
    pub search: NeighbourSearch,
    pub start: (NeighbourList, ops::PairTerms),
    pub end: (NeighbourList, ops::PairTerms),
    pub mid: (NeighbourList, ops::PairTerms),
    pub couplings: Option<ops::PpeCouplings>,
    pub matrix: Option<PpeMatrix>,
}

/// The configuration of the fluid at `pos`, `ahead` into the step: its
/// sources, neighbour list and (with `terms`) its pair terms.
pub fn configuration(
    cx: &StepCtx<'_>,
    search: &mut NeighbourSearch,
    storage: (NeighbourList, ops::PairTerms),
    ahead: f64,
    pos: Vec<DVec2>,
) -> Result<Geometry, SimError> {
    let set = SourceSet::build(cx.models, &cx.at(ahead, &pos), cx.fluid, cx.plan.nu)?;
    let (mut nl, mut terms) = storage;
    geometry::pairs_into(
        search, &mut nl, cx.models, cx.fluid, cx.plan, &pos, &set, cx.domain, cx.step,
    )?;
    terms.update(&geometry::context(cx.fluid, cx.plan, &nl, &set, None));
    Ok(Geometry {
        pos,
        set,
        nl,
        terms,
    })
}

/// The predicted end and midpoint of a step (end-of-step projection).
pub struct Ends {
    pub end: Geometry,
    pub mid: Geometry,
}

/// The result of the prediction.
pub struct Prediction {
    pub u_star: Vec<DVec2>,
    /// Source velocities at `rⁿ` from `uⁿ`.
    pub u_src0: Vec<DVec2>,
    pub ends: Option<Ends>,
    /// The midpoint viscous step's `ū` and its source velocities.
    pub mid_viscous: Option<(Vec<DVec2>, Vec<DVec2>)>,
}

impl Prediction {
    /// The configurations of the PPE and of the pressure gradient.
    pub fn ppe_and_gradient<'a>(&'a self, g0: &'a Geometry) -> (&'a Geometry, &'a Geometry) {
        match &self.ends {
            Some(e) => (&e.end, &e.mid),
            None => (g0, g0),
        }
    }
}

/// The viscous Laplacian of the plan.
fn laplacian(
    plan: &StepPlan,
    ctx: &ops::SphContext<'_, KernelChoice>,
    nu_t: &[f64],
    nu_s: &[f64],
    u: &[DVec2],
    u_s: &[DVec2],
) -> Vec<DVec2> {
    match plan.viscous {
        ops::ViscousOperator::Morris => ops::viscous_laplacian(ctx, nu_t, nu_s, u, u_s),
        ops::ViscousOperator::MorrisCorrected => {
            ops::viscous_laplacian_corrected(ctx, nu_t, nu_s, u, u_s)
        }
    }
}

/// Phase "predict".
pub fn predict(
    cx: &StepCtx<'_>,
    g0: &Geometry,
    storage: &mut Storage,
    times: &mut PhaseTimes,
) -> Result<Prediction, SimError> {
    let (ps, plan, dt, n) = (cx.fluid, cx.plan, cx.dt, cx.fluid.len());
    let t0 = Instant::now();
    let vel0 = &ps.vel;
    let ctx = g0.context(ps, plan, true);
    let u_src0 = g0.set.velocities(cx.models, vel0);
    let nu_t = vec![plan.nu; n];
    let advance = |lap: &[DVec2]| -> Vec<DVec2> {
        vel0.par_iter()
            .zip(lap)
            .map(|(u, l)| *u + dt * (*l + cx.force))
            .collect()
    };
    let mut u_star = advance(&laplacian(plan, &ctx, &nu_t, &g0.set.nu, vel0, &u_src0));
    times.viscous += t0.elapsed().as_secs_f64();
    if !plan.at_end() {
        return Ok(Prediction {
            u_star,
            u_src0,
            ends: None,
            mid_viscous: None,
        });
    }
    // the constraint at the predicted end of the step, the gradient at its
    // midpoint, each with its own sources (buffers moved kinematically,
    // images rebuilt at the moved positions)
    let t0 = Instant::now();
    let p_old = &ps.p;
    let off0 = g0.set.pressure_offsets(cx.models, cx.force, cx.domain);
    let g_old = ops::gradient(
        &ctx,
        p_old,
        &g0.set
            .pressures(cx.models, p_old, Known::Stored, off0.as_ref()),
    );
    let domain = *cx.domain;
    let u_pred: Vec<DVec2> = (0..n)
        .into_par_iter()
        .map(|a| u_star[a] - (dt / ps.rho[a]) * g_old[a])
        .collect();
    let (mut r_end, mut r_mid): (Vec<DVec2>, Vec<DVec2>) = (0..n)
        .into_par_iter()
        .map(|a| {
            let d = 0.5 * dt * (vel0[a] + u_pred[a]);
            (domain.wrap(ps.pos[a] + d), domain.wrap(ps.pos[a] + 0.5 * d))
        })
        .unzip();
    // a predicted position inside a solid is put back as the final one
    // would be (the images need every parent outside)
    for (r, ahead) in [(&mut r_end, dt), (&mut r_mid, 0.5 * dt)] {
        for m in cx.models {
            let mut v = vec![DVec2::ZERO; n];
            m.reflect(cx.t + ahead, r, &mut v, &domain);
        }
    }
    let set_end = SourceSet::build(cx.models, &cx.at(dt, &r_end), ps, plan.nu)?;
    let set_mid = SourceSet::build(cx.models, &cx.at(0.5 * dt, &r_mid), ps, plan.nu)?;
    let mut paired = |store: (NeighbourList, ops::PairTerms), pos: Vec<DVec2>, set: SourceSet| {
        let (mut nl, terms) = store;
        geometry::pairs_into(
            &mut storage.search,
            &mut nl,
            cx.models,
            ps,
            plan,
            &pos,
            &set,
            cx.domain,
            cx.step,
        )?;
        Ok::<_, SimError>(Geometry {
            pos,
            set,
            nl,
            terms,
        })
    };
    let mut end = paired(std::mem::take(&mut storage.end), r_end, set_end)?;
    let mut mid = paired(std::mem::take(&mut storage.mid), r_mid, set_mid)?;
    for g in [&mut end, &mut mid] {
        g.terms
            .update(&geometry::context(ps, plan, &g.nl, &g.set, None));
    }
    times.neighbours += t0.elapsed().as_secs_f64();
    // the midpoint viscous step: the viscous term again at the predicted
    // midpoint with ū = (uⁿ + ũ)/2 and its images there
    let mid_viscous = match plan.viscous_step {
        crate::config::ViscousStep::Midpoint => {
            let t0 = Instant::now();
            let u_mid: Vec<DVec2> = vel0
                .par_iter()
                .zip(&u_pred)
                .map(|(a, b)| 0.5 * (*a + *b))
                .collect();
            let us_mid = mid.set.velocities(cx.models, &u_mid);
            let ctx_mid = mid.context(ps, plan, true);
            u_star = advance(&laplacian(
                plan,
                &ctx_mid,
                &nu_t,
                &mid.set.nu,
                &u_mid,
                &us_mid,
            ));
            times.viscous += t0.elapsed().as_secs_f64();
            Some((u_mid, us_mid))
        }
        crate::config::ViscousStep::Euler => None,
    };
    Ok(Prediction {
        u_star,
        u_src0,
        ends: Some(Ends { end, mid }),
        mid_viscous,
    })
}

/// The result of the projection.
pub struct Projection {
    pub vel1: Vec<DVec2>,
    pub p: Vec<f64>,
    pub iterations: usize,
    pub residual: f64,
    pub recovery: PpeRecovery,
}

/// The PPE solver, its parameters and cache.
pub struct PpeState<'a> {
    pub solver: &'a mut PpeSolver,
    pub params: &'a SolveParams,
}

/// Phase "project": the PPE and the correction, all passes.
pub fn project(
    cx: &StepCtx<'_>,
    g0: &Geometry,
    pred: &Prediction,
    storage: &mut Storage,
    ppe: PpeState<'_>,
    times: &mut PhaseTimes,
) -> Result<Projection, SimError> {
    let (ps, plan, dt, n, step) = (cx.fluid, cx.plan, cx.dt, cx.fluid.len(), cx.step);
    let (g_ppe, g_grad) = pred.ppe_and_gradient(g0);
    let ctx_ppe = g_ppe.context(ps, plan, true);
    let ctx_grad = g_grad.context(ps, plan, true);
    let u_star = &pred.u_star;

    let sys = ppe_system(cx, g_ppe, u_star, times);
    let t0 = Instant::now();
    let PpeSystem {
        rhs,
        deficit,
        gamma,
        offsets,
        dirichlet,
    } = sys;
    let mut cp = storage.couplings.take().unwrap_or(ops::PpeCouplings {
        offsets: Vec::new(),
        cols: Vec::new(),
        coeffs: Vec::new(),
    });
    ops::ppe_couplings_into(&ctx_ppe, &g_ppe.set.unknown, &mut cp);
    times.ppe_couplings += t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let matrix = assemble_reusing(
        &Couplings {
            n,
            offsets: &cp.offsets,
            cols: &cp.cols,
            coeffs: &cp.coeffs,
            dirichlet_diag: dirichlet.as_deref(),
        },
        storage.matrix.take(),
    )
    .map_err(|source| SimError::Ppe { step, source })?;
    storage.couplings = Some(cp);
    times.ppe_assembly += t0.elapsed().as_secs_f64();
    let mut p = ps.p.clone();
    let (info, recovery) = solve_ppe(ppe.solver, ppe.params, &matrix, &rhs, &mut p, &ps.p)
        .map_err(|source| SimError::Ppe { step, source })?;
    times.ppe_setup += info.setup_seconds;
    times.ppe_solve += info.solve_seconds;

    // correction
    let t0 = Instant::now();
    let offsets_grad = match &pred.ends {
        Some(_) => g_grad.set.pressure_offsets(cx.models, cx.force, cx.domain),
        None => offsets,
    };
    let p_src = g_grad
        .set
        .pressures(cx.models, &p, Known::Stored, offsets_grad.as_ref());
    let mut gp = ops::gradient(&ctx_grad, &p, &p_src);
    let corr = plan
        .gradient_correction
        .then(|| ops::gradient_correction(&ctx_grad));
    if let Some(c) = &corr {
        ops::apply_correction(c, &mut gp);
    }
    let rho = &ps.rho;
    let mut vel1: Vec<DVec2> = u_star
        .par_iter()
        .zip(&gp)
        .zip(rho)
        .map(|((u, g), r)| *u - (dt / r) * *g)
        .collect();
    let mut out = Projection {
        vel1: Vec::new(),
        p: Vec::new(),
        iterations: info.iterations,
        residual: info.residual,
        recovery,
    };
    // further passes: project uⁿ⁺¹ again at the same configuration with the
    // same matrix; the pressure increments add up
    let zero = if plan.passes > 1 {
        vec![0.0; n]
    } else {
        Vec::new()
    };
    for _ in 1..plan.passes {
        let us1 = g_ppe.set.velocities(cx.models, &vel1);
        let d1 = ops::divergence(&ctx_ppe, &vel1, &us1);
        // the same source as the first pass's, with uⁿ⁺¹ for u*
        let rhs2: Vec<f64> = match &deficit {
            Some(def) => d1
                .par_iter()
                .zip(def)
                .map(|(d, e)| -d / dt - gamma * e / (dt * dt))
                .collect(),
            None => d1.par_iter().map(|d| -d / dt).collect(),
        };
        let mut dp = vec![0.0; n];
        // the cached preconditioner does not age with a further pass; a
        // failed solve takes the first pass's recovery path
        let info2 = match ppe.solver.solve_again(&matrix, &rhs2, &mut dp, ppe.params) {
            Ok(i) => i,
            Err(_) => {
                dp.fill(0.0);
                solve_ppe(ppe.solver, ppe.params, &matrix, &rhs2, &mut dp, &zero)
                    .map_err(|source| SimError::Ppe { step, source })?
                    .0
            }
        };
        times.ppe_setup += info2.setup_seconds;
        times.ppe_solve += info2.solve_seconds;
        out.iterations += info2.iterations;
        out.residual = out.residual.max(info2.residual);
        // the increment has no hydrostatic offsets and no known values
        let dp_src = g_grad.set.pressures(cx.models, &dp, Known::Zero, None);
        let mut g2 = ops::gradient(&ctx_grad, &dp, &dp_src);
        if let Some(c) = &corr {
            ops::apply_correction(c, &mut g2);
        }
        vel1.par_iter_mut()
            .zip(&g2)
            .zip(rho)
            .for_each(|((u, g), r)| *u -= (dt / r) * *g);
        p.par_iter_mut().zip(&dp).for_each(|(p, d)| *p += d);
    }
    storage.matrix = Some(matrix);
    times.correction += t0.elapsed().as_secs_f64();
    out.vel1 = vel1;
    out.p = p;
    Ok(out)
}

/// The PPE's right-hand side and known terms at the configuration `g_ppe`.
struct PpeSystem {
    rhs: Vec<f64>,
    /// The density-invariance deficits `1 − k/S₀` (kept for further passes).
    deficit: Option<Vec<f64>>,
    gamma: f64,
    /// Hydrostatic offsets of the ghosts (walls under a body force).
    offsets: Option<Offsets>,
    /// The known pressures' couplings, on the diagonal.
    dirichlet: Option<Vec<f64>>,
}

/// `−(∇·u*)/Δt`, the density-invariance source, the hydrostatic offsets'
/// and the known (lagged) pressures' terms.
fn ppe_system(
    cx: &StepCtx<'_>,
    g_ppe: &Geometry,
    u_star: &[DVec2],
    times: &mut PhaseTimes,
) -> PpeSystem {
    let (ps, plan, dt) = (cx.fluid, cx.plan, cx.dt);
    let ctx_ppe = g_ppe.context(ps, plan, true);
    let t0 = Instant::now();
    let us_src = g_ppe.set.velocities(cx.models, u_star);
    let div = ops::divergence(&ctx_ppe, u_star, &us_src);
    times.divergence += t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let mut rhs: Vec<f64> = div.par_iter().map(|d| -d / dt).collect();
    let gamma = plan.relaxation.gamma(dt);
    // density invariance: a particle missing part of its support is a
    // pressure sink; the deficits 1 − k/S₀ are kept for further passes
    let deficit: Option<Vec<f64>> = (gamma > 0.0).then(|| {
        let vol: Vec<f64> = ps.m.iter().zip(&ps.rho).map(|(m, r)| m / r).collect();
        let ks = ops::kernel_sum(&ctx_ppe, &vol);
        let s0 = plan.lattice_kernel_sum;
        ks.par_iter().map(|k| 1.0 - k / s0).collect()
    });
    if let Some(def) = &deficit {
        rhs.par_iter_mut()
            .zip(def)
            .for_each(|(r, e)| *r -= gamma * e / (dt * dt));
    }
    let offsets = g_ppe.set.pressure_offsets(cx.models, cx.force, cx.domain);
    if let Some(off) = &offsets {
        let known = ops::ppe_known_terms(&ctx_ppe, &g_ppe.set.offsets_column(off));
        rhs.iter_mut().zip(&known).for_each(|(r, k)| *r += k);
    }
    // known (lagged) pressures: their values on the right, their couplings
    // on the diagonal
    let dirichlet = if g_ppe.set.has_known() {
        let (q, ind) = g_ppe.set.known_columns(cx.models);
        let known = ops::ppe_known_terms(&ctx_ppe, &q);
        rhs.iter_mut().zip(&known).for_each(|(r, k)| *r += k);
        Some(ops::ppe_known_terms(&ctx_ppe, &ind))
    } else {
        None
    };
    times.ppe_couplings += t0.elapsed().as_secs_f64();
    PpeSystem {
        rhs,
        deficit,
        gamma,
        offsets,
        dirichlet,
    }
}

/// Phase "correct and move": `rⁿ⁺¹` and the forces on the solids
/// (`None` when the scene has none).
pub fn advect_and_forces(
    cx: &StepCtx<'_>,
    g0: &Geometry,
    pred: &Prediction,
    proj: &Projection,
    times: &mut PhaseTimes,
) -> Result<(Vec<DVec2>, Option<SolidForces>), SimError> {
    let t0 = Instant::now();
    let (ps, dt) = (cx.fluid, cx.dt);
    let domain = *cx.domain;
    let pos1: Vec<DVec2> = ps
        .pos
        .par_iter()
        .zip(&ps.vel)
        .zip(&proj.vel1)
        .map(|((r, u0), u1)| domain.wrap(*r + 0.5 * dt * (*u0 + *u1)))
        .collect();
    let mut forces: Option<SolidForces> = None;
    if cx.models.iter().any(|m| m.solids() > 0) {
        let nu_t = vec![cx.plan.nu; ps.len()];
        let input = ForceInput {
            start: g0.as_ref(),
            mid: pred.ends.as_ref().map(|e| e.mid.as_ref()),
            vel0: &ps.vel,
            p: &proj.p,
            vel1: &proj.vel1,
            m: &ps.m,
            rho: &ps.rho,
            h: &ps.h,
            nu: &nu_t,
            u_src0: &pred.u_src0,
            mid_viscous: pred
                .mid_viscous
                .as_ref()
                .map(|(u, us)| (u.as_slice(), us.as_slice())),
            dx: cx.plan.dx,
        };
        for (i, m) in cx.models.iter().enumerate() {
            if let Some(f) = m.forces(&input, i, cx.step)? {
                let all = forces.get_or_insert(SolidForces {
                    surface: Vec::new(),
                    pairs: Vec::new(),
                });
                all.surface.extend(f.surface);
                all.pairs.extend(f.pairs);
            }
        }
    }
    times.correction += t0.elapsed().as_secs_f64();
    Ok((pos1, forces))
}

/// Solve the PPE warm-started from `p = p_prev` (the previous pressure).
///
/// A preconditioner reused from an earlier matrix can stop being positive
/// definite for the current one (a PCG breakdown with rᵀz < 0 in a healthy
/// Re 1000 cavity flow): then the solve is repeated with a fresh one. If
/// that fails too, Jacobi-PCG, positive definite for any matrix with a
/// positive diagonal, gets the last word.
pub fn solve_ppe(
    ppe: &mut PpeSolver,
    params: &SolveParams,
    matrix: &PpeMatrix,
    rhs: &[f64],
    p: &mut [f64],
    p_prev: &[f64],
) -> Result<(SolveInfo, PpeRecovery), isph_ppe::PpeError> {
    let mut err = match ppe.solve(matrix, rhs, p, params) {
        Ok(info) => return Ok((info, PpeRecovery::None)),
        Err(e) => e,
    };
    ppe.clear();
    if params.reuse_preconditioner > 1 {
        p.copy_from_slice(p_prev);
        match ppe.solve(matrix, rhs, p, params) {
            Ok(info) => return Ok((info, PpeRecovery::Rebuilt)),
            Err(e) => err = e,
        }
    }
    let jacobi = SolverKind::Pcg {
        preconditioner: Preconditioner::Jacobi,
    };
    if matches!(
        params.solver,
        SolverKind::Pcg {
            preconditioner: Preconditioner::Jacobi
        }
    ) {
        return Err(err);
    }
    let fallback = SolveParams {
        solver: jacobi,
        max_iter: params.max_iter.max(20 * rhs.len().isqrt().max(100)),
        ..*params
    };
    p.copy_from_slice(p_prev);
    let info = PpeSolver::new().solve(matrix, rhs, p, &fallback)?;
    Ok((info, PpeRecovery::JacobiFallback))
}
