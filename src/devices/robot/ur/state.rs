//! The controller state this link reads over RTDE, and what it means for the engine.
//!
//! Mode values: `Universal_Robots_Client_Library:include/ur_client_library/ur/datatypes.h`
//! (`RobotMode`, `SafetyMode`), `include/ur_client_library/rtde/data_package.h`
//! (`RUNTIME_STATE`), `include/ur_client_library/rtde/rtde_client.h` (`UrRtdeRobotStatusBits`).

use super::recipe::{FieldType, Recipe, Value};
use super::rtde::RtdeError;
use crate::devices::robot::message::{ControllerMode, ControllerState};

/// The output recipe this link sets up, in this order.
pub const OUTPUT_VARIABLES: [&str; 8] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "target_q",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "robot_status_bits",
];

/// The type the controller reports for each variable of [`OUTPUT_VARIABLES`] (and a few more
/// the mock serves), per `data_package.cpp` `g_type_list`.
pub fn output_type(name: &str) -> Option<FieldType> {
    Some(match name {
        "timestamp" | "speed_scaling" | "target_speed_fraction" => FieldType::Double,
        "actual_q" | "actual_qd" | "target_q" => FieldType::Vector6d,
        "robot_mode" | "safety_mode" | "safety_status" => FieldType::Int32,
        "runtime_state" | "robot_status_bits" | "safety_status_bits" => FieldType::Uint32,
        _ => return None,
    })
}

/// `RobotMode`: the arm is powered, brakes released, ready.
pub const ROBOT_MODE_RUNNING: i32 = 7;
pub const ROBOT_MODE_POWER_OFF: i32 = 3;
pub const ROBOT_MODE_IDLE: i32 = 5;
/// `SafetyMode` values this link tells apart.
pub const SAFETY_NORMAL: i32 = 1;
pub const SAFETY_REDUCED: i32 = 2;
pub const SAFETY_PROTECTIVE_STOP: i32 = 3;
pub const SAFETY_SAFEGUARD_STOP: i32 = 5;
pub const SAFETY_SYSTEM_EMERGENCY_STOP: i32 = 6;
pub const SAFETY_ROBOT_EMERGENCY_STOP: i32 = 7;
pub const SAFETY_FAULT: i32 = 9;
/// `SafetyMode` 15 and 20: emergency stops from an IMMI or PROFIsafe.
const SAFETY_OTHER_EMERGENCY_STOPS: [i32; 2] = [15, 20];
/// `RUNTIME_STATE`.
pub const RUNTIME_STOPPED: u32 = 1;
pub const RUNTIME_PLAYING: u32 = 2;
pub const RUNTIME_PAUSED: u32 = 4;
/// `robot_status_bits` bit 1: a program is running.
pub const STATUS_BIT_POWER_ON: u32 = 1 << 0;
pub const STATUS_BIT_PROGRAM_RUNNING: u32 = 1 << 1;
/// A safety mode other than normal, reduced or an e-stop is reported as fault `1000 + mode`
/// (so protective stop is fault 1003).
pub const SAFETY_FAULT_BASE: u32 = 1000;

/// One data package of [`OUTPUT_VARIABLES`]. Joints in radians, as on the wire.
#[derive(Debug, Clone, PartialEq)]
pub struct UrState {
    /// Controller uptime, s.
    pub timestamp_s: f64,
    pub actual_q_rad: [f64; 6],
    pub actual_qd_rad_s: [f64; 6],
    pub target_q_rad: [f64; 6],
    pub robot_mode: i32,
    pub safety_mode: i32,
    pub runtime_state: u32,
    pub robot_status_bits: u32,
}

impl UrState {
    /// The recipe for [`OUTPUT_VARIABLES`] under `id` (what a correct controller answers).
    pub fn recipe(id: u8) -> Recipe {
        Recipe {
            id,
            fields: OUTPUT_VARIABLES
                .iter()
                .map(|n| (n.to_string(), output_type(n).unwrap_or(FieldType::Double)))
                .collect(),
        }
    }

    /// Reads the values of a package decoded with [`UrState::recipe`].
    pub fn from_values(values: &[Value]) -> Result<UrState, RtdeError> {
        let wrong = || RtdeError::Data("values do not match the link's recipe".into());
        match values {
            [Value::Double(timestamp_s), Value::Vector6d(actual_q_rad), Value::Vector6d(actual_qd_rad_s), Value::Vector6d(target_q_rad), Value::Int32(robot_mode), Value::Int32(safety_mode), Value::Uint32(runtime_state), Value::Uint32(robot_status_bits)] => {
                Ok(UrState {
                    timestamp_s: *timestamp_s,
                    actual_q_rad: *actual_q_rad,
                    actual_qd_rad_s: *actual_qd_rad_s,
                    target_q_rad: *target_q_rad,
                    robot_mode: *robot_mode,
                    safety_mode: *safety_mode,
                    runtime_state: *runtime_state,
                    robot_status_bits: *robot_status_bits,
                })
            }
            _ => Err(wrong()),
        }
    }

    /// The values in [`OUTPUT_VARIABLES`] order.
    pub fn to_values(&self) -> Vec<Value> {
        vec![
            Value::Double(self.timestamp_s),
            Value::Vector6d(self.actual_q_rad),
            Value::Vector6d(self.actual_qd_rad_s),
            Value::Vector6d(self.target_q_rad),
            Value::Int32(self.robot_mode),
            Value::Int32(self.safety_mode),
            Value::Uint32(self.runtime_state),
            Value::Uint32(self.robot_status_bits),
        ]
    }

    /// Whether a program is loaded and not stopped (running, pausing, paused, resuming,
    /// stopping) or the status bit says one runs.
    pub fn program_active(&self) -> bool {
        self.runtime_state != RUNTIME_STOPPED
            || self.robot_status_bits & STATUS_BIT_PROGRAM_RUNNING != 0
    }

    /// Whether the controller shows a program running right now (the evidence that a sent
    /// program was accepted).
    pub fn program_running(&self) -> bool {
        self.runtime_state == RUNTIME_PLAYING
            || self.robot_status_bits & STATUS_BIT_PROGRAM_RUNNING != 0
    }

    pub fn actual_q_deg(&self) -> Vec<f64> {
        self.actual_q_rad.iter().map(|q| q.to_degrees()).collect()
    }

    /// The fastest joint, deg/s (NaN counts as fast).
    pub fn max_speed_deg_s(&self) -> f64 {
        self.actual_qd_rad_s
            .iter()
            .map(|v| {
                if v.is_finite() {
                    v.abs().to_degrees()
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max)
    }

    pub fn emergency_stopped(&self) -> bool {
        matches!(
            self.safety_mode,
            SAFETY_SYSTEM_EMERGENCY_STOP | SAFETY_ROBOT_EMERGENCY_STOP
        ) || SAFETY_OTHER_EMERGENCY_STOPS.contains(&self.safety_mode)
    }

    /// What the engine understands: servo on = robot mode RUNNING; e-stop = any emergency
    /// safety mode; fault = `1000 + safety mode` for every other mode but normal and reduced
    /// (protective stop 1003, safeguard stop 1005, fault 1009...); in motion = a program is
    /// active or a joint moves faster than `standstill_deg_s`.
    pub fn controller_state(&self, standstill_deg_s: f64) -> ControllerState {
        let estop = self.emergency_stopped();
        let fault_code = if estop || matches!(self.safety_mode, SAFETY_NORMAL | SAFETY_REDUCED) {
            0
        } else {
            // A mode outside the documented range is still a fault: 1000.
            u32::try_from(self.safety_mode)
                .ok()
                .and_then(|m| SAFETY_FAULT_BASE.checked_add(m))
                .unwrap_or(SAFETY_FAULT_BASE)
        };
        ControllerState {
            servo_on: self.robot_mode == ROBOT_MODE_RUNNING,
            estop,
            mode: ControllerMode::Auto,
            fault_code,
            in_motion: self.program_active() || self.max_speed_deg_s() > standstill_deg_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resting() -> UrState {
        UrState {
            timestamp_s: 1.0,
            actual_q_rad: [0.0; 6],
            actual_qd_rad_s: [0.0; 6],
            target_q_rad: [0.0; 6],
            robot_mode: ROBOT_MODE_RUNNING,
            safety_mode: SAFETY_NORMAL,
            runtime_state: RUNTIME_STOPPED,
            robot_status_bits: STATUS_BIT_POWER_ON,
        }
    }

    #[test]
    fn safety_modes_map_to_the_engines_state() {
        let s = resting().controller_state(0.05);
        assert!(s.ready_for_motion() && !s.in_motion);
        let protective = UrState {
            safety_mode: SAFETY_PROTECTIVE_STOP,
            ..resting()
        }
        .controller_state(0.05);
        assert_eq!(protective.fault_code, 1003);
        assert!(!protective.estop);
        let estop = UrState {
            safety_mode: SAFETY_ROBOT_EMERGENCY_STOP,
            robot_mode: ROBOT_MODE_IDLE,
            ..resting()
        }
        .controller_state(0.05);
        assert!(estop.estop && !estop.servo_on && estop.fault_code == 0);
        let reduced = UrState {
            safety_mode: SAFETY_REDUCED,
            ..resting()
        };
        assert!(reduced.controller_state(0.05).ready_for_motion());
        let mut moving = resting();
        moving.actual_qd_rad_s[2] = 0.01;
        assert!(moving.controller_state(0.05).in_motion);
        moving.actual_qd_rad_s[2] = f64::NAN;
        assert!(moving.controller_state(0.05).in_motion);
        let playing = UrState {
            runtime_state: RUNTIME_PLAYING,
            ..resting()
        };
        assert!(playing.controller_state(0.05).in_motion);
        let odd = UrState {
            safety_mode: i32::MIN,
            ..resting()
        };
        assert_eq!(odd.controller_state(0.05).fault_code, 1000);
    }

    #[test]
    fn values_round_trip_through_the_recipe() {
        let recipe = UrState::recipe(1);
        assert_eq!(recipe.body_len(), 8 + 3 * 48 + 4 * 4);
        let s = resting();
        let body = recipe.encode(&s.to_values()).unwrap();
        let back = UrState::from_values(&recipe.decode(1, &body).unwrap()).unwrap();
        assert_eq!(back, s);
        assert!(recipe.decode(2, &body).is_err());
        assert!(recipe.decode(1, &body[1..]).is_err());
    }
}
