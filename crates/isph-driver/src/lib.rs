//! # isph-driver
//!
//! Composition of the isph crates into a solver: the scene configuration
//! ([`config`], from RON or built in code), the projection-ISPH time step
//! as a pipeline of phases over pluggable boundary models ([`sim`]),
//! reference comparisons ([`analysis`]) and the run loop with its outputs
//! ([`mod@run`]). The `isph` binary (`src/main.rs`, feature `cli`) is a thin
//! command line over these.
//!
//! A scene pays only for the physics it names: no walls → no image
//! construction; no driving → no force; shifting off → no shifting pass.
//!
//! A plane Poiseuille flow started from rest, in a periodic channel between
//! two walls, driven by the force that gives a unit peak velocity:
//!
//! ```
//! use isph_driver::config::{Case, DomainConfig, Driving, WallConfig};
//! let channel = DomainConfig { lo: [0.0, 0.0], hi: [0.5, 1.0], periodic: (true, false) };
//! let mut case = Case::new("channel", channel, 1.0, 20, 0.05);
//! let wall = |y: f64, ny: f64| WallConfig { point: [0.0, y], normal: [0.0, ny], velocity: [0.0, 0.0] };
//! case.walls = vec![wall(0.0, 1.0), wall(1.0, -1.0)];
//! case.driving = Driving::PoiseuillePeak(1.0);
//! case.validate("channel").unwrap();
//! let mut sim = isph_driver::Simulation::new(case).unwrap();
//! while sim.time() < 0.05 {
//!     let dt = sim.next_dt().min(0.05 - sim.time());
//!     sim.step(dt).unwrap();
//! }
//! // the flow accelerates from rest at the driving acceleration 8νU/H² = 8
//! // (Re 1): after 0.05 time units the mean speed is below 8 × 0.05 = 0.4
//! let q = sim.flow_rate();
//! assert!(q > 0.0 && q < 0.4, "flow rate {q}");
//! let walls: Vec<_> = sim.ghost_sources().iter().map(|g| g.name()).collect();
//! assert_eq!(walls, ["walls"]);
//! ```

pub mod analysis;
pub mod config;
pub mod run;
pub mod sim;

pub use config::Case;
pub use run::{
    resume, resume_observed, resume_with, run, run_observed, RunObserver, RunOptions, Runner,
    Status, Summary,
};
pub use sim::Simulation;
