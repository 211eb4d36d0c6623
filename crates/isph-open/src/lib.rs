//! # isph-open
//!
//! Forcing of periodic channels and (later) inlet/outlet buffers
//! (Khorasanizade & Sousa 2015a, IJNMF, doi:10.1002/fld.4074).
//!
//! Implemented: [`driving`] — the constant driving force and the relaxed
//! driving force (RDF) that steers a periodic channel to a target flow rate.
//! Inlet/outlet buffers with Orlanski and frozen-velocity outlets are a
//! separate issue and will live in their own modules.

pub mod driving;

pub use driving::{DrivingError, DrivingForce, RelaxedDrivingForce};
