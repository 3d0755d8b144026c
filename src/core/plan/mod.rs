//! Pose planning: candidate configurations around each taught pose, the selection that
//! minimises the predicted uncertainty of the SCP, and the order that keeps travel short.
pub mod candidates;
pub mod design;
