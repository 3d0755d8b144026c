//! The mathematics as a user meets it: the five-point pose, the ML estimator, the planner,
//! `scpcal solve`, visibility, and the geometry document.

pub mod five_point_sim;
pub mod geometry_doc;
pub mod ml_cli;
pub mod ml_coverage;
pub mod ml_validation;
pub mod ml_vs_seed;
pub mod plan;
pub mod plan_daemon;
pub mod plan_default_poses;
pub mod solve_cli;
pub mod visibility;
