//! # isph-adapt
//!
//! Adaptive resolution for isph: dynamic flow-based particle splitting
//! (Khorasanizade & Sousa 2015c), planned for the adaptive cases listed in
//! `docs/results/README.md#planned-cases-not-implemented`.
//!
//! **Status: not implemented yet.** The crate exists so that the workspace
//! layout and dependency graph are final; it exports nothing. Particle
//! shifting, the other adaptive element of the method, is a per-step
//! operator and lives in `isph-operators::shifting` (modified Xu et al. 2009).
//! The foundations splitting needs are in place: per-particle mass and
//! smoothing length in `isph-core::Particles`, variable-h pair
//! symmetrisation in `isph-kernels::h_ab`, variable-h neighbour search
//! (`isph-neighbours::Cutoff::VariableH`) and a PPE assembly that
//! symmetrises unequal-mass couplings.
