//! ABB IRC5 running `ros-industrial/abb_driver` RAPID: trajectory download.
//!
//! Quirks modelled, each from the server program:
//! - points are buffered from START_TRAJECTORY_DOWNLOAD (-1) and run only on
//!   END_TRAJECTORY (-3); STOP_TRAJECTORY (-4) empties the buffer and stops
//!   (`rapid/ROS_motionServer.mod` trajectory_pt_callback);
//! - velocity is ignored: each point is `MoveAbsJ ... \T:=duration` (`rapid/ROS_motion.mod`);
//! - the first point is skipped when within 0.1 deg of the current position
//!   (`ROS_motion.mod` `is_near(target, 0.1, 0.1)`);
//! - a new trajectory aborts the one running (`ROS_motion.mod` new_trajectory_handler);
//! - a request gets a header-only SUCCESS reply, a topic none (`ROS_motionServer.mod`,
//!   `ROS_socket.sys` ROS_send_msg);
//! - at most 100 points (`ROS_common.sys` MAX_TRAJ_LENGTH); more are dropped with a warning;
//! - the state server sends JOINT_POSITION then STATUS every 0.1 s
//!   (`ROS_stateServer.mod` update_rate).

use super::{joint_position, reply, status_of, topic, Ctx, Outgoing, Pace, QueuedPoint};
use crate::devices::robot::simple_message::frame::{CommType, MAX_JOINTS};
use crate::devices::robot::simple_message::message::{msg_type, seq, Body, Message};
use crate::mock::robot::MockRobot;

/// `ROS_common.sys` MAX_TRAJ_LENGTH.
const MAX_TRAJ_LENGTH: usize = 100;
/// `ROS_motion.mod` is_near tolerance, degrees.
const SKIP_NEAR_DEG: f64 = 0.1;

pub(super) fn handle(ctx: &mut Ctx, message: &Message) -> Vec<Outgoing> {
    let Body::JointTrajPt(point) = &message.body else {
        // ROS_receive_msg_joint_traj_pt raises on any other type; answer FAILURE instead of
        // leaving a client waiting.
        return if message.comm_type == CommType::ServiceRequest {
            vec![reply(message.msg_type, false, Body::Empty)]
        } else {
            vec![]
        };
    };
    let joints_deg = ctx.degrees(&point.joints_rad);
    match point.sequence {
        seq::START_TRAJECTORY_DOWNLOAD => {
            ctx.download.clear();
            ctx.download_durations.clear();
            add_point(ctx, joints_deg, point.duration_s);
        }
        seq::END_TRAJECTORY => {
            add_point(ctx, joints_deg, point.duration_s);
            activate(ctx);
        }
        seq::STOP_TRAJECTORY => {
            ctx.download.clear();
            ctx.download_durations.clear();
            ctx.stop_now();
        }
        _ => add_point(ctx, joints_deg, point.duration_s),
    }
    if message.comm_type == CommType::ServiceRequest {
        vec![reply(msg_type::JOINT_TRAJ_PT, true, Body::Empty)]
    } else {
        vec![]
    }
}

fn add_point(ctx: &mut Ctx, joints_deg: Vec<f64>, duration_s: f64) {
    if ctx.download.len() >= MAX_TRAJ_LENGTH {
        tracing::warn!("mock abb: trajectory already has {MAX_TRAJ_LENGTH} points");
        return;
    }
    ctx.download.push(joints_deg);
    ctx.download_durations.push(duration_s);
}

/// Hands the buffered trajectory to the motion task, replacing whatever ran.
fn activate(ctx: &mut Ctx) {
    ctx.stop_now();
    let here = ctx.robot.actual_joints_deg();
    let points = std::mem::take(&mut ctx.download);
    let durations = std::mem::take(&mut ctx.download_durations);
    for (i, (joints_deg, duration_s)) in points.into_iter().zip(durations).enumerate() {
        let near = joints_deg
            .iter()
            .zip(&here)
            .all(|(a, b)| (a - b).abs() < SKIP_NEAR_DEG);
        if i == 0 && near {
            continue;
        }
        ctx.enqueue(QueuedPoint {
            joints_deg,
            pace: Pace::Seconds(duration_s),
        });
    }
}

pub(super) fn state_messages(robot: &MockRobot, joints_rad: [f64; MAX_JOINTS]) -> Vec<Message> {
    // signalMotionPossible follows the ROS_Motion task; here: ready for motion.
    let status = status_of(robot, true);
    vec![
        joint_position(joints_rad),
        topic(msg_type::STATUS, Body::Status(status)),
    ]
}
