//! Building a scene from a [`Case`]: the boundary models it names, the
//! lattice fill of the fluid region (minus what the solids occupy), the
//! initial field, the open-boundary buffers and the PPE solver parameters.
//! A scene pays only for the physics it names.

use super::ghosts::{BodyGhosts, GhostSource, OpenBoundary, WallGhosts};
use super::phases::Storage;
use super::{PhaseTimes, SimError, Simulation, StepPlan, StepStats};
use crate::config::{
    BetaConfig, BufferPressure, Case, Driving, InflowConfig, Initial, OutletConfig,
    PpeSolverConfig, ReusedFineLevelConfig,
};
use glam::DVec2;
use isph_boundary::{
    BetaRule, BodyForce, BodyShape, BodyState, SegmentedBoundary, WallImage, WallStraight,
};
use isph_core::{Domain, ParticleInit, ParticleKind, Particles};
use isph_kernels::Kernel;
use isph_open::{
    DrivingForce, InflowProfile, OpenChannel, OpenChannelParams, OutletVelocity,
    RelaxedDrivingForce, TransferTotals,
};
use isph_operators as ops;
use isph_ppe::{NullSpace, PpeSolver, Preconditioner, SolveParams, SolverKind};
use std::f64::consts::PI;

fn setup<E: std::fmt::Display>(e: E) -> SimError {
    SimError::Setup(e.to_string())
}

fn beta_rule(b: BetaConfig) -> BetaRule {
    match b {
        BetaConfig::SlidesMax(b) => BetaRule::SlidesMax { beta_max: b },
        BetaConfig::MorrisMin(b) => BetaRule::MorrisMin { beta_max: b },
    }
}

fn walls(case: &Case) -> Result<Option<WallImage>, SimError> {
    if case.walls.is_empty() {
        return Ok(None);
    }
    let ws = case
        .walls
        .iter()
        .map(|w| WallStraight {
            point: w.point.into(),
            normal: w.normal.into(),
            velocity: w.velocity.into(),
        })
        .collect();
    WallImage::new(ws, beta_rule(case.wall_beta))
        .map(Some)
        .map_err(setup)
}

fn bodies(case: &Case) -> Result<Option<SegmentedBoundary>, SimError> {
    if case.bodies.is_empty() {
        return Ok(None);
    }
    let list = case
        .bodies
        .iter()
        .map(|b| {
            let state = BodyState {
                angle: b.angle,
                ..BodyState::at(DVec2::from(b.centre))
            };
            let vertices = b.shape.vertices(case.dx()).map_err(setup)?;
            Ok((BodyShape { vertices }, state))
        })
        .collect::<Result<_, SimError>>()?;
    SegmentedBoundary::new(list, beta_rule(case.wall_beta))
        .map(Some)
        .map_err(setup)
}

fn driving(case: &Case) -> Result<Option<DrivingForce>, SimError> {
    let (nu, u_ref, l_ref) = (case.nu(), case.velocity, case.length);
    Ok(match case.driving {
        Driving::None => None,
        Driving::Constant(f) => Some(DrivingForce::Constant(f.into())),
        Driving::PoiseuillePeak(u) => {
            let hgt = case
                .channel_height()
                .ok_or_else(|| SimError::Setup("PoiseuillePeak needs two walls".into()))?;
            Some(DrivingForce::Constant(DVec2::new(
                8.0 * nu * u * u_ref / (hgt * hgt),
                0.0,
            )))
        }
        Driving::Relaxed(r) => {
            let mut c = RelaxedDrivingForce::new(
                DVec2::X,
                r.flow_rate * u_ref * l_ref,
                r.gamma,
                r.initial_force * u_ref * u_ref / l_ref,
            )
            .map_err(setup)?;
            c.max_factor = r.max_factor;
            Some(DrivingForce::Relaxed(c))
        }
    })
}

fn open_channel(case: &Case, dxx: f64, h: f64) -> Result<Option<OpenChannel>, SimError> {
    let Some(o) = &case.open else {
        return Ok(None);
    };
    let (lo, hi) = (DVec2::from(case.domain.lo), DVec2::from(case.domain.hi));
    let u_ref = case.velocity;
    let support = case.kernel.kind.support(h);
    let layers = o
        .layers
        .unwrap_or((support / dxx - 1e-9).ceil() as usize)
        .max(1);
    let inflow = match o.inflow {
        InflowConfig::Uniform(u) => InflowProfile::Uniform { u: u * u_ref },
        InflowConfig::Parabolic(u) => {
            let hgt = case
                .channel_height()
                .ok_or_else(|| SimError::Setup("a Parabolic inflow needs two walls".into()))?;
            let y_lo = case.walls[0].point[1].min(case.walls[1].point[1]);
            InflowProfile::Parabolic {
                u_max: u * u_ref,
                y_lo,
                y_hi: y_lo + hgt,
            }
        }
    };
    let outlet = match o.outlet {
        OutletConfig::Orlanski(c) => OutletVelocity::Orlanski { speed: c * u_ref },
        OutletConfig::Frozen => OutletVelocity::Frozen,
    };
    OpenChannel::new(OpenChannelParams {
        x_in: lo.x,
        x_out: hi.x,
        layers,
        dx: dxx,
        inflow,
        ramp_time: o.ramp_time,
        outlet,
        flux_correction: o.flux_correction,
    })
    .map(Some)
    .map_err(setup)
}

fn ppe_params(case: &Case) -> SolveParams {
    SolveParams {
        solver: match case.ppe.solver {
            PpeSolverConfig::Cholesky => SolverKind::Cholesky,
            PpeSolverConfig::PcgJacobi => SolverKind::Pcg {
                preconditioner: Preconditioner::Jacobi,
            },
            PpeSolverConfig::PcgIc0 => SolverKind::Pcg {
                preconditioner: Preconditioner::IncompleteCholesky0,
            },
            PpeSolverConfig::PcgAmg => SolverKind::Pcg {
                preconditioner: Preconditioner::Amg,
            },
        },
        rtol: case.ppe.rtol,
        atol: 0.0,
        max_iter: case.ppe.max_iter,
        // lagged buffer pressures are Dirichlet values: no null space then
        null_space: if case
            .open
            .is_some_and(|o| o.pressure == BufferPressure::Lagged)
        {
            NullSpace::None
        } else {
            NullSpace::MeanZero
        },
        reuse_preconditioner: case.ppe.reuse_preconditioner,
        reused_fine_level: match case.ppe.reused_fine_level {
            ReusedFineLevelConfig::Stored => isph_ppe::ReusedFineLevel::Stored,
            ReusedFineLevelConfig::Current => isph_ppe::ReusedFineLevel::Current,
        },
    }
}

impl Simulation {
    /// Build the scene of `case`: lattice fill, initial field, and only the
    /// boundary models it names.
    pub fn new(case: Case) -> Result<Self, SimError> {
        Self::with_sources(case, Vec::new())
    }

    /// [`Simulation::new`] with further boundary models `extra`, placed
    /// after the case's own in every source set; the lattice fill leaves
    /// out what their solids occupy ([`GhostSource::occupies`]).
    pub fn with_sources(case: Case, extra: Vec<Box<dyn GhostSource>>) -> Result<Self, SimError> {
        let lo = DVec2::from(case.domain.lo);
        let hi = DVec2::from(case.domain.hi);
        let domain =
            Domain::new(lo, hi, [case.domain.periodic.0, case.domain.periodic.1]).map_err(setup)?;
        let kernel = case.kernel.kind;
        let walls = walls(&case)?;
        let channel_walls: Vec<WallStraight> =
            walls.as_ref().map_or(Vec::new(), |w| w.walls().to_vec());
        let mut ghosts: Vec<Box<dyn GhostSource>> = Vec::new();
        if let Some(walls) = walls {
            ghosts.push(Box::new(WallGhosts { walls, kernel }));
        }
        if let Some(bodies) = bodies(&case)? {
            let motions = case
                .bodies
                .iter()
                .zip(bodies.bodies())
                .map(|(c, b)| {
                    c.motion
                        .map(|m| m.motion())
                        .filter(|m| !m.is_rest())
                        .map(|m| (m, *b.state()))
                })
                .collect();
            let mut model = BodyGhosts {
                bodies,
                motions,
                kernel,
            };
            // the pose at t = 0 (harmonic terms with a phase)
            model.advance(0.0, &domain);
            ghosts.push(Box::new(model));
        }
        ghosts.extend(extra);
        let driving = driving(&case)?;
        let (u_ref, l_ref) = (case.velocity, case.length);

        // lattice fill of the fluid region
        let size = domain.size();
        let dx = case.dx();
        let nx = (size.x / dx).round().max(1.0) as usize;
        let ny = (size.y / dx).round().max(1.0) as usize;
        let (dxx, dxy) = (size.x / nx as f64, size.y / ny as f64);
        let h = case.kernel.h_over_dx * dx;
        let rho = case.density;
        let open = open_channel(&case, dxx, h)?;
        let init_vel = |p: DVec2| -> (DVec2, f64) {
            match (&open, case.initial) {
                (Some(oc), Initial::Inflow) => (oc.inflow_velocity(p.y, 0.0), 0.0),
                _ => initial_field(case.initial, p, u_ref, l_ref, rho),
            }
        };
        let mut particles = Particles::new();
        for j in 0..ny {
            for i in 0..nx {
                let mut p = lo + DVec2::new((i as f64 + 0.5) * dxx, (j as f64 + 0.5) * dxy);
                if case.initial_jitter > 0.0 {
                    let k = (j * nx + i) as u64;
                    let d = DVec2::new(unit_hash(2 * k), unit_hash(2 * k + 1)) * 2.0 - 1.0;
                    p = domain.wrap(p + case.initial_jitter * d * DVec2::new(dxx, dxy));
                }
                if ghosts.iter().any(|g| g.occupies(p, dx)) {
                    continue;
                }
                let (vel, pr) = init_vel(p);
                particles.push(ParticleInit {
                    kind: ParticleKind::Fluid,
                    pos: p,
                    vel,
                    p: pr,
                    m: rho * dxx * dxy,
                    h,
                    rho,
                });
            }
        }
        if particles.is_empty() {
            return Err(SimError::Setup(
                "no fluid particle inside the domain and walls".into(),
            ));
        }
        // buffers on the rows of the lattice; the search domain grows by the
        // buffers and a margin of two supports along x
        let built = match &open {
            None => None,
            Some(oc) => {
                let rows: Vec<f64> = (0..ny)
                    .map(|j| lo.y + (j as f64 + 0.5) * dxy)
                    .filter(|&y| {
                        channel_walls
                            .iter()
                            .all(|w| w.distance(DVec2::new(lo.x, y)) > 0.0)
                    })
                    .collect();
                let template = ParticleInit {
                    kind: ParticleKind::Fluid,
                    pos: DVec2::ZERO,
                    vel: DVec2::ZERO,
                    p: 0.0,
                    m: rho * dxx * dxy,
                    h,
                    rho,
                };
                let buffers = oc.initial_buffers(
                    &rows,
                    template,
                    0.0,
                    |r| init_vel(r).0,
                    particles.next_id(),
                );
                let margin = DVec2::new(oc.width() + 2.0 * kernel.support(h), 0.0);
                let ext = Domain::new(lo - margin, hi + margin, [false, case.domain.periodic.1])
                    .map_err(setup)?;
                Some((buffers, ext))
            }
        };
        let (open, domain) = match (open, built) {
            (Some(channel), Some((buffers, ext))) => {
                let lagged = case
                    .open
                    .is_some_and(|o| o.pressure == BufferPressure::Lagged);
                let ob = OpenBoundary {
                    channel,
                    buffers,
                    totals: TransferTotals::default(),
                    lagged,
                };
                (Some(ob), ext)
            }
            _ => (None, domain),
        };
        let shifting = case.shifting.enabled.then_some(ops::ShiftingParams {
            c: case.shifting.c,
            c_fvpm: case.shifting.c_fvpm,
            local_speed: case.shifting.local_speed,
            max_shift: case.shifting.max_shift,
        });
        let solids: usize = ghosts.iter().map(|g| g.solids()).sum();
        let mut sim = Simulation {
            plan: StepPlan::new(&case),
            ppe_params: ppe_params(&case),
            case,
            particles,
            domain,
            open,
            ghosts,
            body_forces: vec![BodyForce::default(); solids],
            body_forces_pairs: vec![BodyForce::default(); solids],
            driving,
            shifting,
            t: 0.0,
            step: 0,
            times: PhaseTimes::default(),
            last: StepStats::default(),
            ppe: PpeSolver::new(),
            work: Storage::default(),
        };
        sim.sort();
        sim.last.kinetic_energy = sim.kinetic_energy();
        sim.last.flow_rate = sim.flow_rate();
        sim.last.max_speed = sim.max_speed();
        sim.last.force = sim.driving.map(|d| d.acceleration()).unwrap_or_default();
        Ok(sim)
    }
}

/// Deterministic uniform number in [0, 1) from an index (SplitMix64 finaliser).
fn unit_hash(k: u64) -> f64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Initial velocity and pressure at `p`.
fn initial_field(init: Initial, p: DVec2, u: f64, l: f64, rho: f64) -> (DVec2, f64) {
    match init {
        // Inflow is resolved by the caller from the open-boundary model
        Initial::Rest | Initial::Inflow => (DVec2::ZERO, 0.0),
        Initial::Uniform(v) => (DVec2::from(v) * u, 0.0),
        Initial::TaylorGreen => {
            let (x, y) = (2.0 * PI * p.x / l, 2.0 * PI * p.y / l);
            (
                DVec2::new(-u * x.cos() * y.sin(), u * x.sin() * y.cos()),
                -0.25 * rho * u * u * ((2.0 * x).cos() + (2.0 * y).cos()),
            )
        }
    }
}
