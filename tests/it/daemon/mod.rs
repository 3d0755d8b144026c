//! The daemon end to end against the mock cell: campaigns, faults at every phase, motion
//! safety at the wire, power loss, start-up, stuck motion, a dropped sensor.

pub mod check_config;
pub mod daemon_e2e;
pub mod demo;
pub mod faults;
pub mod flush_in_flight;
pub mod mock_follow;
pub mod motion_safety;
pub mod motion_safety_protocols;
pub mod power_loss;
pub mod sensor_drop;
pub mod start_up;
pub mod stuck_motion;
pub mod systemd;
