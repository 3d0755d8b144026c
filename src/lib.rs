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
//!     profile (the seed's closed form, refined by least squares), and the campaign's quality
//!     gate on it ([`core::five_point::QualityGate`]: engine, `scpcal visibility` and the
//!     kinematics bench call the same one).
//!   - [`core::measurement`]: the sensor's measurement model (predicted `(y, z)` per string) with
//!     its derivatives.
//!   - [`core::identify`]: the unknowns ([`core::identify::ParamId`]) and the estimators; the
//!     seed's (`seed`) with its Fig. 5 evaluation (`evaluation`).
//!   - [`core::profile`]: laser profiles: finding the five strings, rendering synthetic ones.
//!   - [`core::sim`]: a simulated cell with ground truth (the world the mocks serve).
//!   - [`core::testkit`]: the standard cell, robot, jig and view that tests, benches and
//!     examples share (never called by the product).
//!   - [`core::visibility`]: how well one pose sees the jig: field-of-view margins, the sheet's
//!     tilt against the strings, the quality gate's refusals under noise.
//!   - [`core::lsq`]: the one damped least-squares kernel (five-point refinement, ML/MAP
//!     estimator, inverse kinematics).
//!   - [`core::ik`]: numerical inverse kinematics of the nominal model within joint limits.
//!   - [`core::point`]: `point_in_base`, where a measured point lands given a calibration
//!     (`protocol/kinematics.md`).
//!   - [`core::align`]: the best rigid alignment of two point sets (the held-out point error).
//!   - [`core::identify::prior`] and [`core::identify::selection`]: MAP priors per kinematic
//!     parameter; choosing the kinematic model on held-out placements.
//!   - [`core::data`]: the calibration data in core units (samples, placements, the nominal
//!     robot, jig and sensor) that every estimator takes.
//!   - [`core::fov`]: the sensor's field of view and the checks of a view against it.
//!   - [`core::plan`]: pose planning, including whole-arm viewpoints (`viewpoints`), the
//!     predicted point error over a workspace (`point_error`) and its 90 % quantile over
//!     arms drawn from the priors (`point_error_quantile`), the design minimising it
//!     (`whole_arm`), the planner's `scp-and-kinematics` objective built on them
//!     (`planner::point_plan`) and its workspace as a box in the base frame (`workspace`).
//!   - [`core::verify`]: `ctl verify` as a statistical test: the SCP change since the
//!     calibration fitted to the verification poses (`fixed`: the jig standing still), the
//!     chi-square verdict `ok`/`drift`/`recalibrate`, its power before anything moves
//!     (`power`, `stats`), the trend over stored verifications (`trend`).
//! - [`format`]: file formats (the dataset of `protocol/dataset.md`, the campaign journal of
//!   `protocol/journal.md`, the plan of `protocol/plan.md`).
//! - [`solve`]: the identification layer: a dataset and typed options in, a typed solution and
//!   its report (`protocol/solve-report.md`) out; used by `scpcal solve` and the daemon alike.
//!   [`solve::kinematics`]: which kinematic parameters (`none`, `listed`, `select` on held-out
//!   placements) with their priors, and the report's sections on them.
//! - [`export`]: the calibration in controllers' and ROS's own syntax (`protocol/export.md`),
//!   pure functions of the identified `t_flange_sensor`.
//! - [`report`]: pure formatting of results: the ML report sections, the SVG picture, the
//!   verdict against the `[acceptance]` criteria, UTC dates; [`report::trend_svg`]: the
//!   trend of a calibration's stored verifications as a picture (`ctl history
//!   --verifications --svg`).
//! - [`devices`]: links to the robot controller and the laser sensor, each behind a trait;
//!   [`devices::backoff`]: the one reconnection schedule.
//!   - [`devices::robot::guard`]: `Guarded<W: RobotWire>`, the robot contract written once
//!     (limits, readiness, settling, STOP policy, backoff, link statistics) in front of every
//!     protocol's wire; [`devices::robot::settings`]: the validated settings every link
//!     shares, below the protocols and `config.rs`.
//!   - [`devices::robot::line`]: the line protocol (`protocol/robot.md`).
//!   - [`devices::robot::simple_message`]: ROS-Industrial simple_message to the ABB, Fanuc,
//!     Motoman and Stäubli server programs (`protocol/simple-message.md`).
//!   - [`devices::robot::ur`]: Universal Robots, URScript moves on the secondary interface
//!     and state over RTDE (`protocol/ur.md`).
//!   - [`devices::robot::kuka`]: KUKA KR C4/KR C5 over EthernetKRL or KUKAVARPROXY, with the
//!     KRL programs of `deploy/kuka/` (`protocol/kuka.md`, `docs/kuka.md`).
//!   - [`devices::sensor::link`]: the sensor link skeleton (connect with backoff, timeouts,
//!     re-triggering, freshness, bad-frame counting) every sensor protocol runs under as a
//!     [`devices::sensor::link::SensorWire`]: [`devices::sensor::tcp`] (`protocol/sensor.md`)
//!     and GenICam.
//!   - [`devices::sensor::genicam`]: GenICam 3D profilers over GigE Vision
//!     (`protocol/genicam.md`): pure payload decoders; the libaravis wire with the cargo
//!     feature `genicam`.
//!   - [`devices::sensor::gocator`]: LMI Gocator profilers over the Gocator Protocol
//!     (`protocol/gocator.md`): pure decoders of the control, data and health channels and
//!     the wire under the sensor link skeleton.
//! - [`mock`]: the other end of those wires, serving a simulated cell, for tests and the demo
//!   ([`mock::simple_message`]: one behaviour per vendor server program; [`mock::ur`]: a
//!   Universal Robots controller's RTDE server and script sink; [`mock::kuka`]: a KUKA
//!   controller running the shipped KRL programs, behind EthernetKRL or KUKAVARPROXY; `mock::genicam`: aravis's
//!   GigE Vision device emulator as a 3D profiler, feature `genicam`; [`mock::gocator`]: an
//!   LMI Gocator's control, data and health channels; [`mock::follow`]: a robot this process
//!   does not drive, followed read-only through the daemon's own wire, for `mock-cell
//!   --sensor-only --follow`).
//! - [`daemon`]: configuration, campaign engine, persistence, operator interface, service;
//!   `daemon::job`, the job state machine every interface shows (derived from the engine's
//!   status); `daemon::plc::modbus`, the cell PLC's Modbus TCP register map
//!   (`protocol/modbus.md`); `daemon::plc::opcua`, its OPC UA server (`protocol/opcua.md`;
//!   the server behind the cargo feature `opcua`, the `[opcua]` section and the address
//!   space as data in every build);
//!   [`daemon::verifications`]: every `verify` kept in the state directory, the last one
//!   being what the PLC interface shows; [`daemon::clock`]: the calendar time verifications
//!   are dated and scheduled checks come due by (the wall clock; a manual one in tests).
//! - [`cli`]: the commands behind `src/main.rs` (`cli::ctl`: the operator's client, split
//!   into arguments and dispatch, printing, following the event stream, output; `cli::demo`:
//!   the demo campaign, driven as an operator, as a PLC (`demo/modbus.rs`) or with a bump and
//!   `verify` (`demo/verify.rs`)).
//!
//! Beside the code: `docs/architecture.md` (the floors, the invariants, where to start
//! reading), `protocol/` (every wire and file format, and `geometry.md`: the frames and
//! the jig), `docs/integrator.md` (setting up a cell), `config/` (`scpcal.toml`, the example;
//! `reference.toml`, every key with its default).
pub mod cli;
pub mod core;
pub mod daemon;
pub mod devices;
pub mod export;
pub mod format;
pub mod mock;
pub mod report;
pub mod solve;
