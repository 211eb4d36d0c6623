//! Solvers: sparse direct Cholesky and preconditioned conjugate gradients.

use std::time::Instant;

use rayon::prelude::*;

use crate::amg::{Amg, CurrentFineWork};
use crate::assemble::PpeMatrix;
use crate::chol::{self, Chol, Symbolic};
use crate::error::PpeError;
use crate::ic0::Ic0;
use crate::kernels::{self, Csr32Ref, CHUNK};

/// What a reused AMG hierarchy smooths its finest level with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ReusedFineLevel {
    /// The matrix it was built from (mapped through a renumbering, with
    /// Jacobi on the unknowns that entered since): `M⁻¹ = Sᵀ B S + J`.
    #[default]
    Stored,
    /// The current matrix: smoother and residual of the finest level on
    /// the matrix being solved, prolongation through the renumbering, the
    /// coarser levels as stored (`Amg::apply_on_current`). Only the coarse
    /// correction ages.
    Current,
}

/// Treatment of the null space of the operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum NullSpace {
    /// The matrix is assumed non-singular (a Dirichlet diagonal is present).
    #[default]
    None,
    /// Pure Neumann / periodic problem: the null space is the constant
    /// vector. The right-hand side is projected to mean zero (which makes the
    /// system consistent) and the mean-zero solution is returned. Requires a
    /// matrix without Dirichlet diagonal ([`PpeMatrix::has_dirichlet`] false)
    /// whose coupling graph is connected. No regularisation is ever added.
    MeanZero,
}

/// Preconditioner of the conjugate-gradient solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preconditioner {
    /// Diagonal scaling.
    Jacobi,
    /// Zero fill-in incomplete Cholesky on the lower triangle, with an
    /// automatic Manteuffel diagonal shift if a pivot breaks down.
    IncompleteCholesky0,
    /// Smoothed-aggregation AMG V-cycle (damped-Jacobi smoothing, Galerkin
    /// coarse operators, direct solve on the coarsest level).
    Amg,
}

/// Solver selection.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// Sparse direct supernodal LLᵀ (faer, AMD ordering). The symbolic
    /// factorisation is cached while the sparsity pattern is unchanged.
    /// The solve is run as CG preconditioned by the factor, so it takes one
    /// iteration with a fresh factor (and a few with a factor reused from an
    /// earlier, slightly different matrix, see
    /// [`SolveParams::reuse_preconditioner`]).
    Cholesky,
    /// Preconditioned conjugate gradients.
    Pcg {
        /// Preconditioner.
        preconditioner: Preconditioner,
    },
}

/// Parameters of [`PpeSolver::solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveParams {
    /// Solver.
    pub solver: SolverKind,
    /// Relative tolerance: stop when `‖b − Ax‖₂ ≤ max(rtol ‖b‖₂, atol)`
    /// (with `b` the projected right-hand side for [`NullSpace::MeanZero`]).
    pub rtol: f64,
    /// Absolute tolerance on `‖b − Ax‖₂`.
    pub atol: f64,
    /// Maximum number of CG iterations.
    pub max_iter: usize,
    /// Null-space treatment.
    pub null_space: NullSpace,
    /// Rebuild the preconditioner / Cholesky numerics at most every `k`
    /// solves while `n` is unchanged (`1` = every solve). A reused
    /// preconditioner is built from an earlier matrix; it remains symmetric
    /// positive definite so CG stays valid, it only converges a bit slower.
    /// If a solve with a reused preconditioner fails to converge, the
    /// preconditioner is rebuilt and the solve continued automatically.
    pub reuse_preconditioner: usize,
    /// With an AMG preconditioner reused for later matrices: which matrix
    /// its finest level smooths with ([`ReusedFineLevel`]).
    pub reused_fine_level: ReusedFineLevel,
}

impl Default for SolveParams {
    fn default() -> Self {
        Self {
            solver: SolverKind::Pcg {
                preconditioner: Preconditioner::Amg,
            },
            rtol: 1e-8,
            atol: 0.0,
            max_iter: 1000,
            null_space: NullSpace::None,
            reuse_preconditioner: 1,
            reused_fine_level: ReusedFineLevel::Stored,
        }
    }
}

/// Statistics of one solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolveInfo {
    /// CG iterations (0 if the warm start already satisfied the tolerance).
    pub iterations: usize,
    /// Initial relative residual `‖b − Ax₀‖₂ / ‖b‖₂`.
    pub initial_residual: f64,
    /// Final relative residual `‖b − Ax‖₂ / ‖b‖₂`, recomputed from scratch.
    pub residual: f64,
    /// Wall time spent building preconditioner / factorisation.
    pub setup_seconds: f64,
    /// Wall time spent in the iteration.
    pub solve_seconds: f64,
    /// Whether the preconditioner (or factorisation) was rebuilt.
    pub rebuilt_preconditioner: bool,
}

enum Built {
    Jacobi(Vec<f64>),
    Ic0(Ic0),
    Amg(Box<Amg>),
    Chol(Chol),
}

impl Built {
    fn apply(&mut self, r: &[f64], z: &mut [f64]) {
        match self {
            Built::Jacobi(d) => {
                z.par_chunks_mut(CHUNK)
                    .zip(r.par_chunks(CHUNK))
                    .zip(d.par_chunks(CHUNK))
                    .for_each(|((zc, rc), dc)| {
                        for ((zi, ri), di) in zc.iter_mut().zip(rc).zip(dc) {
                            *zi = ri * di;
                        }
                    });
            }
            Built::Ic0(f) => f.apply(r, z),
            Built::Amg(a) => a.apply(r, z),
            Built::Chol(c) => {
                z.copy_from_slice(r);
                c.solve_in_place(z);
            }
        }
    }
}

struct Cached {
    built: Built,
    solver: SolverKind,
    null_space: NullSpace,
    n: usize,
    age: usize,
    /// Set after [`PpeSolver::renumber`]: the preconditioner belongs to an
    /// older numbering and is applied through this map.
    remap: Option<Remap>,
    /// Set for a reused AMG hierarchy under [`ReusedFineLevel::Current`]
    /// (filled at the start of every solve with age > 0).
    current: Option<CurrentFine>,
}

/// The finest level of a reused AMG hierarchy on the current matrix.
struct CurrentFine {
    /// `ω / a_ii` of the current matrix (ω of the stored finest level).
    w_dinv: Vec<f64>,
    /// The identity map, for a hierarchy reused without renumbering
    /// (otherwise `Remap::old_of_new` is the map).
    identity: Vec<u32>,
    work: CurrentFineWork,
}

/// A preconditioner `B` built for `n_old` unknowns applied to renumbered
/// ones: `M⁻¹ = Sᵀ B S + J`. Row `i` of `Sᵀ` picks the old unknown
/// `old_of_new[i]` (none when `u32::MAX`): itself when `exact[i]`, or for a
/// new unknown a *proxy*, an old unknown next to it whose coarse-grid
/// correction it shares (the piecewise-constant prolongation of an
/// aggregation AMG). `J` is Jacobi on the rows that are not exact. `M⁻¹` is
/// symmetric positive definite whenever `B` is: `xᵀSᵀBSx ≥ 0`, and `Sx = 0`
/// with `x ≠ 0` needs a non-exact entry of `x`, which `J` sees (the exact
/// rows are injective). So PCG stays valid; only its rate suffers on the
/// new rows.
struct Remap {
    old_of_new: Vec<u32>,
    exact: Vec<bool>,
    n_old: usize,
    /// 1/A_ii of the current matrix, set at the start of every solve.
    inv_diag: Vec<f64>,
    r_old: Vec<f64>,
    z_old: Vec<f64>,
}

impl Cached {
    /// `z ← M⁻¹ r`; `a` is the matrix being solved.
    fn apply(&mut self, a: Csr32Ref<'_>, r: &[f64], z: &mut [f64]) {
        if let (Some(cf), Built::Amg(amg)) = (self.current.as_mut(), &mut self.built) {
            let map = self.remap.as_ref().map_or(&cf.identity, |m| &m.old_of_new);
            amg.apply_on_current(a, &cf.w_dinv, map, &mut cf.work, r, z);
            return;
        }
        let Some(m) = self.remap.as_mut() else {
            self.built.apply(r, z);
            return;
        };
        m.r_old.iter_mut().for_each(|v| *v = 0.0);
        // (a fixed, sequential order: the sums into shared proxies are deterministic)
        for (i, &o) in m.old_of_new.iter().enumerate() {
            if o != u32::MAX {
                m.r_old[o as usize] += r[i];
            }
        }
        self.built.apply(&m.r_old, &mut m.z_old);
        for (i, (&o, &exact)) in m.old_of_new.iter().zip(&m.exact).enumerate() {
            let coarse = if o != u32::MAX {
                m.z_old[o as usize]
            } else {
                0.0
            };
            z[i] = if exact {
                coarse
            } else {
                coarse + r[i] * m.inv_diag[i]
            };
        }
    }
}

impl Cached {
    /// Prepares (or clears) the [`ReusedFineLevel::Current`] finest level
    /// for a solve of `a`: only an AMG hierarchy with a level above its
    /// coarse solve that was built from an earlier matrix (age > 0) uses it.
    fn set_current_fine(&mut self, a: &PpeMatrix, mode: ReusedFineLevel) {
        let omega = match &self.built {
            Built::Amg(amg) if mode == ReusedFineLevel::Current && self.age > 0 => amg.fine_omega(),
            _ => None,
        };
        let Some(omega) = omega else {
            self.current = None;
            return;
        };
        let cf = self.current.get_or_insert_with(|| CurrentFine {
            w_dinv: Vec::new(),
            identity: Vec::new(),
            work: CurrentFineWork::default(),
        });
        cf.w_dinv.clear();
        cf.w_dinv.extend(
            a.diag()
                .iter()
                .map(|&d| if d > 0.0 { omega / d } else { 0.0 }),
        );
        if self.remap.is_none() && cf.identity.len() != a.n() {
            cf.identity.clear();
            cf.identity.extend(0..a.n() as u32);
        }
    }
}

/// Reusable PPE solver. Keep one per simulation: it caches the symbolic
/// Cholesky factorisation (keyed on the exact sparsity pattern), the
/// preconditioner, and the CG work vectors.
#[derive(Default)]
pub struct PpeSolver {
    symbolic: Option<(Vec<usize>, Vec<usize>, Symbolic)>,
    cached: Option<Cached>,
    b: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

impl std::fmt::Debug for PpeSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PpeSolver")
            .field("has_symbolic", &self.symbolic.is_some())
            .field("has_preconditioner", &self.cached.is_some())
            .finish()
    }
}

fn check_params(a: &PpeMatrix, p: &SolveParams) -> Result<(), PpeError> {
    let valid = |t: f64| t.is_finite() && t >= 0.0;
    if !valid(p.rtol) || !valid(p.atol) {
        return Err(PpeError::InvalidInput(format!(
            "tolerances must be finite and non-negative (rtol = {}, atol = {})",
            p.rtol, p.atol
        )));
    }
    if p.reuse_preconditioner == 0 {
        return Err(PpeError::InvalidInput(
            "reuse_preconditioner must be at least 1".into(),
        ));
    }
    if p.null_space == NullSpace::MeanZero && a.has_dirichlet() {
        return Err(PpeError::InvalidInput(
            "NullSpace::MeanZero requires a matrix without Dirichlet diagonal \
             (the matrix is non-singular; use NullSpace::None)"
                .into(),
        ));
    }
    Ok(())
}

/// Checks the arguments of [`PpeSolver::solve`].
fn check_solve_args(
    a: &PpeMatrix,
    rhs: &[f64],
    x: &[f64],
    p: &SolveParams,
) -> Result<(), PpeError> {
    let n = a.n();
    for (what, len) in [("rhs", rhs.len()), ("x", x.len())] {
        if len != n {
            return Err(PpeError::LengthMismatch {
                what,
                expected: n,
                got: len,
            });
        }
    }
    if let Some(index) = kernels::first_non_finite(rhs) {
        return Err(PpeError::NonFinite { what: "rhs", index });
    }
    if let Some(index) = kernels::first_non_finite(x) {
        return Err(PpeError::NonFinite { what: "x", index });
    }
    check_params(a, p)
}

/// Preconditioner set-up of one solve: whether it was (re)built, and the
/// wall time spent on it.
struct Setup {
    rebuilt: bool,
    seconds: f64,
}

/// Outcome of one CG run.
struct CgOutcome {
    iterations: usize,
    converged: bool,
}

impl PpeSolver {
    /// Creates an empty solver.
    pub fn new() -> Self {
        Self::default()
    }

    /// Human-readable description of the cached preconditioner (AMG level
    /// sizes and operator complexity, IC(0) shift, …), if one is built.
    pub fn preconditioner_summary(&self) -> Option<String> {
        let c = self.cached.as_ref()?;
        Some(match &c.built {
            Built::Jacobi(_) => "Jacobi".to_string(),
            Built::Ic0(f) => format!("IC(0), diagonal shift {}", f.shift),
            Built::Amg(a) => format!(
                "SA-AMG, {} levels, sizes {:?}, operator complexity {:.2}",
                a.num_levels(),
                a.level_sizes(),
                a.operator_complexity()
            ),
            Built::Chol(_) => "sparse Cholesky (LLᵀ, AMD)".to_string(),
        })
    }

    /// Drops all cached factorisations and preconditioners.
    pub fn clear(&mut self) {
        self.symbolic = None;
        self.cached = None;
    }

    /// Whether the next [`solve`](Self::solve) with `p` builds its
    /// preconditioner afresh whatever the matrix: nothing is cached, or the
    /// cached one was built for other parameters or has served its
    /// `p.reuse_preconditioner` steps. [`clear`](Self::clear) then changes
    /// nothing a later solve computes.
    pub fn rebuilds_next(&self, p: &SolveParams) -> bool {
        self.cached.as_ref().is_none_or(|c| {
            c.age >= p.reuse_preconditioner || c.solver != p.solver || c.null_space != p.null_space
        })
    }

    /// [`solve`](Self::solve) once more within the same time step (a further
    /// projection pass with the same matrix): the cached preconditioner is
    /// used as by `solve` but does not age, so `reuse_preconditioner`
    /// still counts time steps, not solves.
    ///
    /// # Errors
    /// As [`solve`](Self::solve).
    pub fn solve_again(
        &mut self,
        a: &PpeMatrix,
        rhs: &[f64],
        x: &mut [f64],
        p: &SolveParams,
    ) -> Result<SolveInfo, PpeError> {
        // the age the step's first solve saw (it counted the step itself)
        if let Some(c) = self.cached.as_mut() {
            c.age = c.age.saturating_sub(1);
        }
        self.solve(a, rhs, x, p)
    }

    /// Solves `A x = rhs`. On entry `x` is the warm start, on exit the
    /// solution (mean-zero for [`NullSpace::MeanZero`]).
    ///
    /// # Errors
    /// * [`PpeError::LengthMismatch`] / [`PpeError::NonFinite`] /
    ///   [`PpeError::InvalidInput`] for invalid arguments;
    /// * [`PpeError::Factorisation`] if a factorisation fails;
    /// * [`PpeError::NotConverged`] if `max_iter` is reached (`x` then holds
    ///   the last iterate);
    /// * [`PpeError::Breakdown`] if CG meets non-positive curvature.
    pub fn solve(
        &mut self,
        a: &PpeMatrix,
        rhs: &[f64],
        x: &mut [f64],
        p: &SolveParams,
    ) -> Result<SolveInfo, PpeError> {
        check_solve_args(a, rhs, x, p)?;
        let n = a.n();
        let mean_zero = p.null_space == NullSpace::MeanZero;
        let bnorm = self.set_rhs(n, rhs, x, mean_zero);
        if n == 0 || bnorm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return Ok(SolveInfo {
                iterations: 0,
                initial_residual: 0.0,
                residual: 0.0,
                setup_seconds: 0.0,
                solve_seconds: 0.0,
                rebuilt_preconditioner: false,
            });
        }
        let tol = (p.rtol * bnorm).max(p.atol);
        let csr = a.csr32();

        let t0 = Instant::now();
        let rebuilt = self.prepare_preconditioner(a, p)?;
        let mut setup = Setup {
            rebuilt,
            seconds: t0.elapsed().as_secs_f64(),
        };

        let t1 = Instant::now();
        self.true_residual(csr, x, mean_zero);
        let initial_residual = kernels::norm2(&self.r) / bnorm;
        let (iterations, converged) = self.iterate(a, x, tol, p, mean_zero, &mut setup)?;
        if mean_zero {
            kernels::project_mean_zero(x);
        }
        csr.residual(&self.b, x, &mut self.r);
        let residual = kernels::norm2(&self.r) / bnorm;
        let solve_seconds = t1.elapsed().as_secs_f64();
        if let Some(c) = self.cached.as_mut() {
            c.age += 1;
        }
        if !converged {
            return Err(PpeError::NotConverged {
                iterations,
                residual,
                rtol: p.rtol,
            });
        }
        Ok(SolveInfo {
            iterations,
            initial_residual,
            residual,
            setup_seconds: setup.seconds,
            solve_seconds,
            rebuilt_preconditioner: setup.rebuilt,
        })
    }

    /// Sizes the work vectors for `n` unknowns and stores the right-hand
    /// side in `self.b` (`b` and the warm start `x` projected to mean zero
    /// with `mean_zero`); returns `‖b‖₂`.
    fn set_rhs(&mut self, n: usize, rhs: &[f64], x: &mut [f64], mean_zero: bool) -> f64 {
        for v in [
            &mut self.b,
            &mut self.r,
            &mut self.z,
            &mut self.p,
            &mut self.q,
        ] {
            v.resize(n, 0.0);
        }
        self.b.copy_from_slice(rhs);
        if mean_zero {
            kernels::project_mean_zero(&mut self.b);
            kernels::project_mean_zero(x);
        }
        kernels::norm2(&self.b)
    }

    /// Makes the cached preconditioner fit for a solve of `a`: rebuilt
    /// unless it matches `p` and `a`'s size and has not aged out
    /// (`reuse_preconditioner`), then prepared for `a` (the current finest
    /// level of a reused AMG hierarchy, or the Jacobi part of a renumbered
    /// one). Returns whether it was rebuilt.
    fn prepare_preconditioner(&mut self, a: &PpeMatrix, p: &SolveParams) -> Result<bool, PpeError> {
        let n = a.n();
        let reusable = self.cached.as_ref().is_some_and(|c| {
            c.n == n
                && c.solver == p.solver
                && c.null_space == p.null_space
                && c.age < p.reuse_preconditioner
        });
        let mut rebuilt = false;
        if !reusable {
            self.rebuild(a, p)?;
            rebuilt = true;
        }
        if let Some(c) = self.cached.as_mut() {
            c.set_current_fine(a, p.reused_fine_level);
        }
        // (the Jacobi part of `Sᵀ B S + J`; the current-fine path has its own smoother)
        if let Some(m) = self
            .cached
            .as_mut()
            .filter(|c| c.current.is_none())
            .and_then(|c| c.remap.as_mut())
        {
            m.inv_diag.clear();
            m.inv_diag.extend(
                a.diag()
                    .iter()
                    .map(|&d| if d > 0.0 { 1.0 / d } else { 0.0 }),
            );
        }
        Ok(rebuilt)
    }

    /// `self.r ← b − A x`, projected to mean zero with `mean_zero`.
    fn true_residual(&mut self, a: Csr32Ref<'_>, x: &[f64], mean_zero: bool) {
        a.residual(&self.b, x, &mut self.r);
        if mean_zero {
            kernels::project_mean_zero(&mut self.r);
        }
    }

    /// CG runs from the current `x` (`self.r` holds its residual) until the
    /// true residual meets `tol` or the budget `max_iter` is spent; a reused
    /// preconditioner that fails is rebuilt once (its time added to
    /// `setup`) with a fresh budget, and a run whose recursive residual
    /// converged but whose true one did not is restarted up to three times.
    /// Returns the total iterations and whether it converged.
    fn iterate(
        &mut self,
        a: &PpeMatrix,
        x: &mut [f64],
        tol: f64,
        p: &SolveParams,
        mean_zero: bool,
        setup: &mut Setup,
    ) -> Result<(usize, bool), PpeError> {
        let csr = a.csr32();
        let mut iterations = 0;
        let mut budget = p.max_iter;
        let mut restarts = 0;
        let converged = loop {
            let out = self.cg(csr, x, tol, budget, mean_zero, iterations)?;
            iterations += out.iterations;
            budget -= out.iterations;
            // Independent check of the true residual (guards against drift of
            // the recursively updated residual).
            self.true_residual(csr, x, mean_zero);
            if out.converged && kernels::norm2(&self.r) <= tol {
                break true;
            }
            let stale = !setup.rebuilt && self.cached.as_ref().is_some_and(|c| c.age > 0);
            if stale {
                // A reused preconditioner built from an earlier matrix did not
                // do the job: rebuild it from the current matrix and continue
                // from the last iterate with a fresh iteration budget.
                let ts = Instant::now();
                self.rebuild(a, p)?;
                setup.seconds += ts.elapsed().as_secs_f64();
                setup.rebuilt = true;
                budget = p.max_iter;
                continue;
            }
            if out.converged && budget > 0 && restarts < 3 {
                // Recursive residual converged but the true one did not:
                // restart CG from the current iterate.
                restarts += 1;
                continue;
            }
            break false;
        };
        Ok((iterations, converged))
    }

    fn rebuild(&mut self, a: &PpeMatrix, p: &SolveParams) -> Result<(), PpeError> {
        self.cached = None;
        let csr = a.csr();
        let built = match p.solver {
            SolverKind::Cholesky => {
                let same = self
                    .symbolic
                    .as_ref()
                    .is_some_and(|(ptr, idx, _)| ptr == a.row_ptr() && idx == a.col_idx());
                if !same {
                    let sym = chol::symbolic(csr)?;
                    self.symbolic = Some((a.row_ptr().to_vec(), a.col_idx().to_vec(), sym));
                }
                // Invariant: `self.symbolic` was filled just above if absent.
                let sym = match &self.symbolic {
                    Some((_, _, s)) => s.clone(),
                    None => return Err(PpeError::Factorisation("missing symbolic".into())),
                };
                let pin = (p.null_space == NullSpace::MeanZero && a.n() > 0).then_some(0);
                Built::Chol(Chol::factor(sym, csr, pin)?)
            }
            SolverKind::Pcg { preconditioner } => match preconditioner {
                Preconditioner::Jacobi => {
                    let d = a.diag();
                    if let Some(i) = d.iter().position(|&v| !(v > 0.0 && v.is_finite())) {
                        return Err(PpeError::Factorisation(format!(
                            "Jacobi: non-positive diagonal {} in row {i}",
                            d[i]
                        )));
                    }
                    Built::Jacobi(d.par_iter().map(|v| 1.0 / v).collect())
                }
                Preconditioner::IncompleteCholesky0 => Built::Ic0(Ic0::new(csr)?),
                Preconditioner::Amg => Built::Amg(Box::new(Amg::new(csr, !a.has_dirichlet())?)),
            },
        };
        self.cached = Some(Cached {
            built,
            solver: p.solver,
            null_space: p.null_space,
            n: a.n(),
            age: 0,
            remap: None,
            current: None,
        });
        Ok(())
    }

    /// The unknowns were renumbered (particles added, removed or reordered):
    /// new unknown `i` is old unknown `old_of_new[i]`, or new when
    /// `u32::MAX`. A cached PCG preconditioner is kept and applied through
    /// the map, with Jacobi on the new unknowns, until it ages out
    /// (`reuse_preconditioner`); a Cholesky factorisation, which is a direct
    /// solve of one matrix, is dropped. An invalid map (an index out of
    /// range or repeated) also drops the cache. Meant for reorderings (a
    /// Morton sort): every unknown that enters is a hole in the hierarchy
    /// (measured, test `renumbered_preconditioner_solves_the_new_system`:
    /// 16 / 20 / 43 / 240 AMG-PCG iterations for 0 / 1 / 5 / 40 of 1600
    /// unknowns exchanged, 15–17 with a fresh hierarchy); when unknowns
    /// enter, use [`PpeSolver::renumber_with_proxies`].
    pub fn renumber(&mut self, old_of_new: &[u32]) {
        self.renumber_with_proxies(old_of_new, &[]);
    }

    /// As [`PpeSolver::renumber`], and a new unknown `i` (`old_of_new[i] =
    /// u32::MAX`) shares the coarse-grid correction of the old unknown
    /// `proxy[i]` (a neighbour: for a particle that enters, the closest
    /// particle that was there), plus Jacobi on itself. `proxy` is empty
    /// (no proxies) or as long as `old_of_new`; its entries for old unknowns
    /// are ignored, `u32::MAX` means none. Measured on the same test: 40
    /// entering unknowns cost 240 iterations without proxies and 31 with
    /// (5: 43 and 21; a fresh hierarchy 15–17).
    pub fn renumber_with_proxies(&mut self, old_of_new: &[u32], proxy: &[u32]) {
        let Some(c) = self.cached.as_mut() else {
            return;
        };
        if matches!(c.solver, SolverKind::Cholesky)
            || !(proxy.is_empty() || proxy.len() == old_of_new.len())
        {
            self.cached = None;
            return;
        }
        // the map and exactness in terms of the unknowns `B` was built for
        let n_prev = c.n;
        let through = |o: u32| -> (u32, bool) {
            match &c.remap {
                Some(m) => match (m.old_of_new.get(o as usize), m.exact.get(o as usize)) {
                    (Some(&v), Some(&e)) => (v, e),
                    _ => (u32::MAX, false),
                },
                None if (o as usize) < n_prev => (o, true),
                None => (u32::MAX, false),
            }
        };
        let mut composed = Vec::with_capacity(old_of_new.len());
        let mut exact = Vec::with_capacity(old_of_new.len());
        for (i, &o) in old_of_new.iter().enumerate() {
            let (v, e) = if o != u32::MAX {
                if o as usize >= n_prev {
                    self.cached = None;
                    return;
                }
                through(o)
            } else {
                match proxy.get(i) {
                    Some(&q) if q != u32::MAX && (q as usize) < n_prev => (through(q).0, false),
                    _ => (u32::MAX, false),
                }
            };
            composed.push(v);
            exact.push(e && v != u32::MAX);
        }
        let n_old = c.remap.as_ref().map_or(c.n, |m| m.n_old);
        let mut seen = vec![false; n_old];
        for (&o, &e) in composed.iter().zip(&exact) {
            if o == u32::MAX {
                continue;
            }
            match seen.get_mut(o as usize) {
                Some(s) if !(e && *s) => *s |= e,
                _ => {
                    self.cached = None;
                    return;
                }
            }
        }
        c.n = old_of_new.len();
        c.remap = Some(Remap {
            old_of_new: composed,
            exact,
            n_old,
            inv_diag: Vec::new(),
            r_old: vec![0.0; n_old],
            z_old: vec![0.0; n_old],
        });
    }

    /// Preconditioned CG from the current `x`; `self.b` holds the rhs and
    /// `self.r` the (projected) residual `b − A x` on entry, which the
    /// caller has just computed (so it is not computed again here).
    fn cg(
        &mut self,
        a: Csr32Ref<'_>,
        x: &mut [f64],
        tol: f64,
        max_iter: usize,
        mean_zero: bool,
        it0: usize,
    ) -> Result<CgOutcome, PpeError> {
        let Some(cached) = self.cached.as_mut() else {
            return Err(PpeError::InvalidInput("no preconditioner built".into()));
        };
        let m = cached;
        let (r, z, pv, q) = (&mut self.r, &mut self.z, &mut self.p, &mut self.q);
        if kernels::norm2(r) <= tol {
            return Ok(CgOutcome {
                iterations: 0,
                converged: true,
            });
        }
        m.apply(a, r, z);
        if mean_zero {
            kernels::project_mean_zero(z);
        }
        pv.copy_from_slice(z);
        let mut rz = kernels::dot(r, z);
        for it in 1..=max_iter {
            let pq = a.matvec_dot(pv, q);
            let positive = |t: f64| t.is_finite() && t > 0.0;
            if !positive(pq) || !positive(rz) {
                return Err(PpeError::Breakdown {
                    iteration: it0 + it,
                    reason: format!(
                        "non-positive or non-finite curvature (pᵀAp = {pq:e}, rᵀz = {rz:e})"
                    ),
                });
            }
            let alpha = rz / pq;
            let rr = kernels::cg_update(alpha, pv, q, x, r);
            let rnorm = if mean_zero {
                kernels::project_mean_zero(r);
                kernels::norm2(r)
            } else {
                rr.sqrt()
            };
            if rnorm <= tol {
                return Ok(CgOutcome {
                    iterations: it,
                    converged: true,
                });
            }
            m.apply(a, r, z);
            if mean_zero {
                kernels::project_mean_zero(z);
            }
            let rz_new = kernels::dot(r, z);
            let beta = rz_new / rz;
            rz = rz_new;
            kernels::xpby(z, beta, pv);
        }
        Ok(CgOutcome {
            iterations: max_iter,
            converged: false,
        })
    }
}
