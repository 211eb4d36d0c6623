//! # isph-driver
//!
//! Composition of the isph crates into a solver: the RON scene
//! configuration ([`config`]), the projection-ISPH time step ([`sim`]),
//! reference comparisons ([`analysis`]) and the run loop with its outputs
//! ([`run`](mod@run)). The `isph` binary (`src/main.rs`) is a thin CLI over these.
//!
//! A scene pays only for the physics it names: no walls → no image
//! construction; no driving → no force; shifting off → no shifting pass.

pub mod analysis;
pub mod config;
pub mod run;
pub mod sim;

pub use config::Case;
pub use run::{resume, resume_with, run, RunOptions, Runner, Status, Summary};
pub use sim::Simulation;
