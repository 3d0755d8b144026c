//! The one integration-test binary; each module covers one area.
mod dataset_doc;
mod five_point_sim;
mod ml_cli;
mod ml_coverage;
mod ml_validation;
mod ml_vs_seed;
mod operator;
mod plan;
mod robot_link;
mod sensor_link;
mod solve_cli;
