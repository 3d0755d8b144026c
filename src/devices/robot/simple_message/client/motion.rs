//! Moves and STOP: the checks before the wire, then each profile's way of sending a
//! point-to-point move (streamed point, ABB download, MotoROS trajectory mode).

use super::SimpleMessageClient;
use crate::devices::robot::error::{NotReady, RobotError, StopOutcome};
use crate::devices::robot::limits::MoveTarget;
use crate::devices::robot::simple_message::frame::MAX_JOINTS;
use crate::devices::robot::simple_message::message::{
    joint_array, moto_command, moto_result, seq, valid, JointTrajPt, JointTrajPtFull, TriState,
};
use crate::devices::robot::simple_message::profile::{MotionStyle, Profile};
use tokio::time::Instant;

/// Shortest segment time sent for a move (s): a download server given ~0 s would ask the
/// controller for an impossible speed.
const MIN_SEGMENT_S: f64 = 0.05;

impl SimpleMessageClient {
    /// Segment time for a move at `speed_pct` (profiles that move by time).
    pub(super) fn segment_time_s(&self, from_deg: &[f64], to_deg: &[f64], speed_pct: f64) -> f64 {
        let distance = from_deg
            .iter()
            .zip(to_deg)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let speed_deg_s = self.sm.max_joint_speed_deg_s.unwrap_or(1.0) * speed_pct / 100.0;
        (distance / speed_deg_s).max(MIN_SEGMENT_S)
    }

    /// Checks, then sends the move as the profile's server wants it; see the module doc.
    pub async fn move_to(&mut self, target: &MoveTarget) -> Result<(), RobotError> {
        self.limits.check(target)?;
        let format = self.sm.format;
        let target_rad: Vec<f64> = target
            .joints_deg
            .iter()
            .map(|d| format.as_sent(d.to_radians()))
            .collect();
        let sent = MoveTarget {
            joints_deg: target_rad.iter().map(|r| r.to_degrees()).collect(),
            speed_pct: target.speed_pct,
        };
        self.limits.check(&sent)?;
        let (current_rad, status) = self.read_fresh().await?;
        if let Some(reason) = self.not_ready(&status) {
            return Err(RobotError::NotReady(reason));
        }
        if status.in_motion != TriState::Off {
            return Err(RobotError::NotReady(NotReady::InMotion));
        }
        let current_deg = self.joints_deg(&current_rad);
        // Rounded down, and stepped down again if x100 on the far side still lands above
        // the requested percentage.
        let mut velocity = format.as_sent_down(target.speed_pct / 100.0);
        while velocity > 0.0 && velocity * 100.0 > target.speed_pct {
            velocity = format.as_sent_down(velocity - velocity * f64::EPSILON);
        }
        let result = match self.sm.profile.style() {
            MotionStyle::Streaming => {
                // One point, sequence 0: a new trajectory every move (REP-I0006: seq 0 starts
                // a trajectory). Fanuc ignores velocity and duration (ros_movesm moves at
                // R[1]%); Stäubli moves at velocity x 100 % of nominal (`pushMotion.pgx`).
                let point = JointTrajPt {
                    sequence: 0,
                    joints_rad: joint_array(&target_rad),
                    velocity,
                    duration_s: 0.0,
                };
                self.send_point("JOINT_TRAJ_PT", point).await
            }
            MotionStyle::Download => {
                // ABB: [current, START_TRAJECTORY_DOWNLOAD] + [target, END_TRAJECTORY,
                // duration]; the server ignores velocity and runs MoveAbsJ \T:=duration
                // (`ROS_motion.mod`), skipping a first point within 0.1 deg of where it is.
                let duration_s =
                    self.segment_time_s(&current_deg, &sent.joints_deg, target.speed_pct);
                let start = JointTrajPt {
                    sequence: seq::START_TRAJECTORY_DOWNLOAD,
                    joints_rad: current_rad_slots(&current_rad, self.limits.axis_count()),
                    velocity,
                    duration_s: 0.0,
                };
                let end = JointTrajPt {
                    sequence: seq::END_TRAJECTORY,
                    joints_rad: joint_array(&target_rad),
                    velocity,
                    duration_s: format.as_sent_up(duration_s),
                };
                match self.send_point("JOINT_TRAJ_PT", start).await {
                    Ok(()) => self.send_point("JOINT_TRAJ_PT", end).await,
                    Err(e) => Err(e),
                }
            }
            MotionStyle::MotoRos => {
                self.moto_move(&current_rad, &current_deg, &target_rad, &sent)
                    .await
            }
        };
        self.status_count_at_move = self.state.as_ref().map(|l| l.rx.borrow().status_count);
        match result {
            Ok(()) => Ok(()),
            Err(cause @ (RobotError::Timeout { .. } | RobotError::Disconnected { .. })) => {
                Err(RobotError::MoveUnconfirmed {
                    cause: Box::new(cause),
                })
            }
            Err(e) => {
                // A refused point may leave a half-sent trajectory: make sure nothing runs.
                let _ = self.stop_outcome().await;
                Err(e)
            }
        }
    }

    pub(super) async fn moto_move(
        &mut self,
        current_rad: &[f64; MAX_JOINTS],
        current_deg: &[f64],
        target_rad: &[f64],
        sent: &MoveTarget,
    ) -> Result<(), RobotError> {
        // As motoman_driver's streamer does: CHECK_MOTION_READY, and START_TRAJ_MODE when
        // the answer is FALSE; START_TRAJ_MODE answers NOT_READY with the reason.
        let (ready, _) = self
            .moto_command("CHECK_MOTION_READY", moto_command::CHECK_MOTION_READY)
            .await?;
        if ready != moto_result::SUCCESS {
            let started = self
                .moto_command("START_TRAJ_MODE", moto_command::START_TRAJ_MODE)
                .await?;
            Self::moto_check("START_TRAJ_MODE", started)?;
        }
        let time_s = self.segment_time_s(current_deg, &sent.joints_deg, sent.speed_pct);
        let give_up = Instant::now() + self.settings.settle.deadline;
        // Point 0 is where the robot is, at time 0 (MotoROS refuses a start more than
        // START_MAX_PULSE_DEVIATION = 30 pulses away, `MotionServer.c`); time, position and
        // velocity must be valid (`Ros_MotionServer_JointTrajDataProcess`).
        let first = JointTrajPtFull {
            robot_id: 0,
            sequence: 0,
            valid_fields: valid::TIME | valid::POSITION | valid::VELOCITY,
            time_s: 0.0,
            positions_rad: current_rad_slots(current_rad, self.limits.axis_count()),
            velocities_rad_s: [0.0; MAX_JOINTS],
            accelerations_rad_s2: [0.0; MAX_JOINTS],
        };
        self.moto_point(first, give_up).await?;
        let second = JointTrajPtFull {
            sequence: 1,
            time_s: self.sm.format.as_sent_up(time_s),
            positions_rad: joint_array(target_rad),
            ..first
        };
        self.moto_point(second, give_up).await
    }

    pub(super) async fn send_stop(&mut self) -> Result<(), RobotError> {
        self.ensure_connected(1).await?;
        if self.sm.profile == Profile::Motoman {
            let r = self
                .moto_command("STOP_MOTION", moto_command::STOP_MOTION)
                .await?;
            Self::moto_check("STOP_MOTION", r)
        } else {
            let point = JointTrajPt {
                sequence: seq::STOP_TRAJECTORY,
                joints_rad: [0.0; MAX_JOINTS],
                velocity: 0.0,
                duration_s: 0.0,
            };
            self.send_point("STOP", point).await
        }
    }

    /// STOP, repeated up to `read_retries` times (stopping twice is harmless).
    pub async fn stop(&mut self) -> Result<(), RobotError> {
        let mut tries = 0;
        loop {
            match self.send_stop().await {
                Ok(()) => return Ok(()),
                Err(e) if tries >= self.settings.read_retries => return Err(e),
                Err(_) => tries += 1,
            }
        }
    }

    pub(super) async fn stop_outcome(&mut self) -> StopOutcome {
        match self.stop().await {
            Ok(()) => StopOutcome::Acknowledged,
            Err(e) => StopOutcome::Failed(e.to_string()),
        }
    }
}

/// The current joints as a point: the axes in use, the unused slots zero.
fn current_rad_slots(current: &[f64; MAX_JOINTS], axes: usize) -> [f64; MAX_JOINTS] {
    joint_array(&current[..axes.min(MAX_JOINTS)])
}
