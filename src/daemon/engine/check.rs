//! `check`: the operator's step before the first `start`. Identifies the controller, reads
//! its state and joints, triggers the sensor once where the robot stands and runs the
//! campaign's own extraction and quality gate on that profile. Never moves the robot: no
//! call here can send a motion.

use super::measure::{extract, gate};
use super::Engine;
use crate::core::five_point::FivePointError;
use crate::core::pose::Pose6;
use crate::core::visibility::{face_tilts_deg, square_on_both_faces, MIN_FACE_TILT_DEG};
use crate::daemon::api::{CheckReport, ControllerIdentity, EngineError, Reply};
use crate::daemon::engine::error::GateRefusal;
use crate::daemon::engine::health::state_problem;
use crate::devices::robot::{ControllerMode, ControllerState, RobotController};
use crate::devices::sensor::LineSensor;

/// The controller's state in words, for the operator.
fn state_words(s: &ControllerState) -> String {
    format!(
        "servos {}, e-stop {}, {} mode, fault {}, {}",
        if s.servo_on { "on" } else { "off" },
        if s.estop { "pressed" } else { "released" },
        match s.mode {
            ControllerMode::Auto => "automatic",
            ControllerMode::Manual => "manual",
        },
        if s.fault_code == 0 {
            "none".to_string()
        } else {
            s.fault_code.to_string()
        },
        if s.in_motion {
            "moving"
        } else {
            "standing still"
        }
    )
}

/// The warning for a view whose sheet meets the strings nearly square on both front faces
/// (`core::visibility`): the gate may find it ambiguous under noise, so a campaign taught
/// there pauses on its first pose now and then.
pub fn ambiguity_warning(tilts_deg: [f64; 2]) -> Option<String> {
    square_on_both_faces(tilts_deg).then(|| {
        format!(
            "the sheet is within {MIN_FACE_TILT_DEG} degrees of square to the strings on both front \
             faces (tilts {:.1} and {:.1} degrees): such a view is ambiguous under sensor noise; \
             tilt the sensor about the jig's vertical axis by 10 degrees or more and teach again",
            tilts_deg[0], tilts_deg[1]
        )
    })
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Runs `check`. Every device call is made whatever the one before gave, so the operator
    /// sees all that is wrong at once; device errors are answers here, not failures.
    pub(super) async fn check(&mut self) -> Result<Reply, EngineError> {
        let mut problems = Vec::new();
        let mut warnings = Vec::new();

        let controller = match self.health.robot(self.devices.robot.identify().await) {
            Ok(id) => {
                let axes = self.settings.robot_nominal.joint_count();
                if id.axis_count != axes {
                    problems.push(format!(
                        "the controller reports {} axes, the configuration has {axes} joints",
                        id.axis_count
                    ));
                }
                Some(ControllerIdentity {
                    name: id.controller_name,
                    protocol_version: id.protocol_version,
                    axes: id.axis_count,
                })
            }
            Err(e) => {
                problems.push(format!("controller: {e}"));
                None
            }
        };
        let (state, ready_for_motion) = match self.health.robot(self.devices.robot.state().await) {
            Ok(s) => {
                let problem = state_problem(&s);
                if let Some(p) = &problem {
                    problems.push(format!("controller not ready for motion: {p}"));
                }
                if s.in_motion {
                    warnings.push("the robot is moving; check reads where it happens to be".into());
                }
                (Some(state_words(&s)), problem.is_none())
            }
            Err(e) => {
                problems.push(format!("controller state: {e}"));
                (None, false)
            }
        };
        let joints_deg = match self.health.robot(self.devices.robot.read_joints().await) {
            Ok(q) => Some(q),
            Err(e) => {
                problems.push(format!("joints: {e}"));
                None
            }
        };

        let mut report = CheckReport {
            controller,
            state,
            ready_for_motion,
            joints_deg,
            sensor_frame: None,
            five_points: false,
            t_sensor_jig: None,
            face_tilts_deg: None,
            jig_seen: false,
            problems: Vec::new(),
            warnings: Vec::new(),
            ok: false,
        };
        match self.health.sensor(self.devices.sensor.trigger().await) {
            Err(fault) => problems.push(format!("sensor: {fault}")),
            Ok(reading) => {
                report.sensor_frame = Some(reading.frame_counter());
                let points = extract(&self.settings, &reading);
                if let Ok(p) = &points {
                    report.five_points = true;
                    let tilts = face_tilts_deg(p, self.settings.jig.side_mm);
                    report.face_tilts_deg = Some(tilts);
                    warnings.extend(ambiguity_warning(tilts));
                }
                match gate(&self.settings, &points) {
                    Ok((pose, _)) => {
                        report.t_sensor_jig = Some(Pose6::from_isometry(&pose.t_sensor_jig));
                        report.jig_seen = true;
                    }
                    Err(GateRefusal::FivePoint(
                        e
                        @ (FivePointError::Ambiguous { .. } | FivePointError::AmbiguousFit { .. }),
                    )) => {
                        problems.push(format!("the jig is not seen unambiguously: {e}"));
                        if report
                            .face_tilts_deg
                            .is_some_and(|t| ambiguity_warning(t).is_none())
                        {
                            warnings.push(
                                "this view is ambiguous although the sheet is tilted: move the \
                                 sensor a little and check again"
                                    .into(),
                            );
                        }
                    }
                    Err(e) => problems.push(format!("the jig is not seen: {e}")),
                }
            }
        }
        report.ok = problems.is_empty();
        report.problems = problems;
        report.warnings = warnings;
        Ok(Reply::Checked(Box::new(report)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_sheet_square_on_both_faces_is_warned_about() {
        let w = ambiguity_warning([2.0, 3.5]).expect("square on both faces");
        assert!(w.contains("2.0 and 3.5 degrees"), "{w}");
        assert!(ambiguity_warning([2.0, 12.0]).is_none());
        assert!(ambiguity_warning([15.0, 12.0]).is_none());
    }
}
