//! Device links: the robot controller and the laser line sensor, each behind a trait.
pub mod robot;
