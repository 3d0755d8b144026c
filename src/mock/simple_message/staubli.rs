//! Stäubli CS8/CS9 running `ros-industrial/staubli_val3_driver` (VAL3 ros_server): streaming.
//!
//! Quirks modelled, each from the server program:
//! - the acknowledgement is a JOINT_TRAJ_PT SERVICE_REPLY of the request's size (length 64)
//!   with the sequence echoed and the rest zero (`val3/ros_server/encTrajPtAck.pgx`,
//!   `setupRosMsgs.pgx`); reply_code FAILURE when the point was not queued;
//! - velocity x 100 is the percentage of nominal speed for `movej`, limited to [0, 100];
//!   duration is stored, not used (`pushMotion.pgx`);
//! - a point out of range or with velocity 0 is not queued (`pushMotion.pgx` isInRange
//!   and `mDesc.vel > 0`);
//! - STOP_TRAJECTORY (-4) sets bStopNow: stop and empty the queue (`pushMotion.pgx`,
//!   `motionControl.pgx`);
//! - the feedback socket sends JOINT_POSITION every cycle and STATUS every fifth
//!   (`dataStreamer.pgx` l_nThrottle == 5); motion_possible needs power, no e-stop and the
//!   tasks running (`fetchStatus.pgx`).

use super::{joint_position, reply, status_of, topic, Ctx, Outgoing, Pace, QueuedPoint};
use crate::devices::robot::simple_message::frame::{CommType, MAX_JOINTS};
use crate::devices::robot::simple_message::message::{msg_type, seq, Body, JointTrajPt, Message};
use crate::mock::robot::MockRobot;

fn ack(sequence: i32, success: bool) -> Outgoing {
    reply(
        msg_type::JOINT_TRAJ_PT,
        success,
        Body::JointTrajPt(JointTrajPt {
            sequence,
            joints_rad: [0.0; MAX_JOINTS],
            velocity: 0.0,
            duration_s: 0.0,
        }),
    )
}

pub(super) fn handle(ctx: &mut Ctx, message: &Message) -> Vec<Outgoing> {
    let Body::JointTrajPt(point) = &message.body else {
        return vec![];
    };
    let ok = if point.sequence == seq::STOP_TRAJECTORY {
        ctx.stop_now();
        true
    } else {
        let joints_deg = ctx.degrees(&point.joints_rad);
        let speed_pct = (point.velocity * 100.0).clamp(0.0, 100.0);
        let accepted = ctx.in_range(&joints_deg) && speed_pct > 0.0;
        if accepted {
            ctx.enqueue(QueuedPoint {
                joints_deg,
                pace: Pace::SpeedPct(speed_pct),
            });
        }
        accepted
    };
    if message.comm_type == CommType::ServiceRequest {
        vec![ack(point.sequence, ok)]
    } else {
        vec![]
    }
}

pub(super) fn state_messages(
    robot: &MockRobot,
    joints_rad: [f64; MAX_JOINTS],
    count: u64,
) -> Vec<Message> {
    let mut out = vec![joint_position(joints_rad)];
    if count.is_multiple_of(5) {
        out.push(topic(
            msg_type::STATUS,
            Body::Status(status_of(robot, true)),
        ));
    }
    out
}
