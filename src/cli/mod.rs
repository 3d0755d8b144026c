//! Command implementations.
pub mod ctl;
