//! File formats.
pub mod dataset;
