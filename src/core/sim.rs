//! A simulated cell with ground truth.
