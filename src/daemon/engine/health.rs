//! What `status` says about each device: the outcome of the last call the engine made to it.

use super::error::Fault;
use crate::devices::robot::{ControllerState, RobotError};
use crate::devices::sensor::SensorError;
use std::fmt;

/// One device's state as the engine last saw it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceHealth {
    /// Nothing was asked of it yet.
    NotChecked,
    /// The last call succeeded.
    Connected,
    /// The robot answered, but its controller cannot move (e-stop, servos off, a fault).
    NotReady(String),
    /// The operator resumed after an error: the next call reopens the link.
    Reconnecting,
    /// The last call failed, and why.
    Error(String),
}

impl fmt::Display for DeviceHealth {
    /// The wire form of `status` (`protocol/operator.md`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceHealth::NotChecked => f.write_str("not checked"),
            DeviceHealth::Connected => f.write_str("connected"),
            DeviceHealth::NotReady(problem) => write!(f, "connected: {problem}"),
            DeviceHealth::Reconnecting => f.write_str("reconnecting"),
            DeviceHealth::Error(why) => write!(f, "error: {why}"),
        }
    }
}

/// Both devices.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Health {
    pub robot: DeviceHealth,
    pub sensor: DeviceHealth,
}

impl Default for Health {
    fn default() -> Self {
        Health {
            robot: DeviceHealth::NotChecked,
            sensor: DeviceHealth::NotChecked,
        }
    }
}

/// Why a controller that answered cannot move, if it cannot.
pub fn state_problem(state: &ControllerState) -> Option<String> {
    if state.estop {
        Some("the controller is e-stopped".into())
    } else if !state.servo_on {
        Some("the servos are off".into())
    } else if state.fault_code != 0 {
        Some(format!("the controller reports fault {}", state.fault_code))
    } else {
        None
    }
}

impl Health {
    /// Notes the outcome of a robot call.
    pub fn robot<T>(&mut self, outcome: Result<T, RobotError>) -> Result<T, Fault> {
        match outcome {
            Ok(v) => {
                self.robot = DeviceHealth::Connected;
                Ok(v)
            }
            Err(e) => {
                self.robot = DeviceHealth::Error(e.to_string());
                Err(Fault::Robot(e))
            }
        }
    }

    /// Notes a STATE reading: the robot's health then says whether the controller can move,
    /// and a controller that cannot is the fault.
    pub fn robot_ready(
        &mut self,
        outcome: Result<ControllerState, RobotError>,
    ) -> Result<ControllerState, Fault> {
        let state = self.robot(outcome)?;
        match state_problem(&state) {
            None => Ok(state),
            Some(problem) => {
                self.robot = DeviceHealth::NotReady(problem.clone());
                Err(Fault::NotReady(problem))
            }
        }
    }

    /// Notes the outcome of a sensor call.
    pub fn sensor<T>(&mut self, outcome: Result<T, SensorError>) -> Result<T, Fault> {
        match outcome {
            Ok(v) => {
                self.sensor = DeviceHealth::Connected;
                Ok(v)
            }
            Err(e) => {
                self.sensor = DeviceHealth::Error(e.to_string());
                Err(Fault::Sensor(e))
            }
        }
    }

    /// The operator resumes: devices in error get another chance.
    pub fn retrying(&mut self) {
        for device in [&mut self.robot, &mut self.sensor] {
            if matches!(device, DeviceHealth::Error(_)) {
                *device = DeviceHealth::Reconnecting;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(estop: bool, servo_on: bool, fault_code: u32) -> ControllerState {
        ControllerState {
            estop,
            servo_on,
            fault_code,
            mode: crate::devices::robot::ControllerMode::Auto,
            in_motion: false,
        }
    }

    #[test]
    fn a_controller_that_cannot_move_is_connected_but_refused() {
        let mut h = Health::default();
        assert_eq!(h.robot.to_string(), "not checked");
        assert!(h.robot_ready(Ok(state(false, true, 0))).is_ok());
        assert_eq!(h.robot, DeviceHealth::Connected);
        let e = h.robot_ready(Ok(state(true, true, 0))).unwrap_err();
        assert_eq!(e.to_string(), "the controller is e-stopped");
        assert_eq!(
            h.robot.to_string(),
            "connected: the controller is e-stopped"
        );
        let e = h.robot_ready(Ok(state(false, true, 7))).unwrap_err();
        assert_eq!(e.to_string(), "the controller reports fault 7");
    }

    #[test]
    fn resume_retries_only_the_devices_in_error() {
        let mut h = Health::default();
        let _ = h.sensor::<()>(Err(SensorError::LinkLost {
            address: "10.0.0.9:5000".into(),
        }));
        assert!(h.sensor.to_string().starts_with("error: "), "{}", h.sensor);
        let _ = h.robot_ready(Ok(state(false, false, 0)));
        h.retrying();
        assert_eq!(h.sensor, DeviceHealth::Reconnecting);
        assert_eq!(h.robot.to_string(), "connected: the servos are off");
    }
}
