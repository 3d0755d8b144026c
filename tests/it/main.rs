//! The one integration-test binary; each module covers one area.
mod daemon_e2e;
mod daemon_harness;
mod dataset_doc;
mod faults;
mod five_point_sim;
mod ml_cli;
mod ml_coverage;
mod ml_validation;
mod ml_vs_seed;
mod motion_safety;
mod operator;
mod power_loss;
mod robot_link;
mod sensor_link;
mod solve_cli;
