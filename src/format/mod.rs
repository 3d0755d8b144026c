//! File formats.
pub mod dataset;
pub mod plan;
