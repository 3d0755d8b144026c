//! `scpcal`: on-site sensor-center-position (SCP) calibration for a robot cell that carries a
//! laser line sensor on its flange, after Jeong & Kang (1998), with a maximum-likelihood
//! estimator that goes past the seed paper's.
//!
//! # Layout
//! The folders follow the architecture: a pure core, the formats and devices around it, the
//! campaign engine and operator interface on top.
//!
//! - [`core`]: pure math, no I/O and no async.
//!   - [`core::pose`]: rigid transforms, the `Trans·Rz·Ry·Rx` pose convention, mm/degree edges.
//!   - [`core::robot`]: serial chains in standard or modified DH, forward kinematics and the
//!     derivatives of the flange pose with respect to every kinematic parameter.
//!   - [`core::jig`]: the five-string prism jig and the crossing of the laser sheet with it.
//!   - [`core::five_point`]: the jig's pose in the sensor frame from the five points of one
//!     profile (the seed's closed form, refined by least squares).
//!   - [`core::measurement`]: the sensor's measurement model (predicted `(y, z)` per string) with
//!     its derivatives.
//!   - [`core::identify`]: the unknowns ([`core::identify::ParamId`]) and the estimators; the
//!     seed's (`seed`) with its Fig. 5 evaluation (`evaluation`).
//!   - [`core::profile`]: laser profiles: finding the five strings, rendering synthetic ones.
//!   - [`core::sim`]: a simulated cell with ground truth (the world the mocks serve).
//! - [`format`]: file formats (the dataset of `protocol/dataset.md`).
//! - [`solve`]: the identification layer: a dataset and typed options in, a typed solution and
//!   its report (`protocol/solve-report.md`) out; used by `scpcal solve` and the daemon alike.
//! - [`report`]: pure formatting of a solve's ML sections and its SVG picture.
//! - [`devices`]: links to the robot controller (`protocol/robot.md`) and the laser sensor
//!   (`protocol/sensor.md`), each behind a trait.
//! - [`mock`]: the other end of those wires, serving a simulated cell, for tests and the demo.
//! - [`daemon`]: configuration, campaign engine, persistence, operator interface, service.
//! - [`cli`]: the commands behind `src/main.rs`.
pub mod cli;
pub mod core;
pub mod daemon;
pub mod devices;
pub mod format;
pub mod mock;
pub mod report;
pub mod solve;
