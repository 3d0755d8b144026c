//! Yaskawa Motoman running MotoROS1 (`ros-industrial/motoman: motoman_driver/MotoPlus`).
//!
//! Quirks modelled, each from the server program:
//! - every answer on the motion socket is a MOTO_MOTION_REPLY (2002) with header reply_code
//!   SUCCESS; the outcome is in `result` / `subcode` (`SimpleMessage.c` Ros_SimpleMsg_MotionReply);
//! - CHECK_MOTION_READY answers TRUE (0) only in trajectory mode with the controller ready,
//!   else FALSE with a NOT_READY subcode; START_TRAJ_MODE starts it or answers NOT_READY
//!   (`MotionServer.c` Ros_MotionServer_MotionCtrlProcess, `Controller.c`
//!   Ros_Controller_IsMotionReady / GetNotReadySubcode);
//! - JOINT_TRAJ_PT_FULL needs time, position and velocity valid (else INVALID
//!   DATA_INSUFFICIENT); point 0 must be the current position (else INVALID
//!   DATA_START_POS, START_MAX_PULSE_DEVIATION); later points answer BUSY while the previous
//!   one is processed (`Ros_MotionServer_AddTrajPointFull`), a sequence out of order is
//!   INVALID_SEQUENCE; `time` is time from start;
//! - STOP_MOTION stops and empties the queue;
//! - the state socket sends JOINT_FEEDBACK (15) and STATUS; `motion_possible` is true only
//!   while the INIT_ROS job runs (`Controller.c` Ros_Controller_StatusToMsg);
//! - motion needs PLAY (AUTO) mode (NOT_READY_NOT_PLAY).

use super::{lock, status_of, topic, Ctx, Outgoing, Pace, QueuedPoint};
use crate::devices::robot::message::ControllerMode;
use crate::devices::robot::simple_message::frame::{CommType, ReplyCode, MAX_JOINTS};
use crate::devices::robot::simple_message::message::{
    moto_command, moto_result, msg_type, valid, Body, JointFeedback, Message, MotoMotionReply,
};
use crate::mock::robot::MockRobot;

/// How close point 0 must be to where the robot is, degrees (30 pulses is a few
/// thousandths of a degree on a typical axis).
const START_TOLERANCE_DEG: f64 = 0.01;
const INVALID_DATA_START_POS: i32 = 3011;
const INVALID_DATA_INSUFFICIENT: i32 = 3015;
const INVALID_SEQUENCE: i32 = 3005;

fn motion_reply(sequence: i32, command: i32, result: i32, subcode: i32) -> Outgoing {
    Outgoing::Reply(Message::new(
        msg_type::MOTO_MOTION_REPLY,
        CommType::ServiceReply,
        ReplyCode::Success,
        Body::MotoMotionReply(MotoMotionReply {
            robot_id: 0,
            sequence,
            command,
            result,
            subcode,
        }),
    ))
}

/// `Ros_Controller_GetNotReadySubcode`, for what the world can be in.
fn not_ready_subcode(ctx: &Ctx) -> Option<i32> {
    ctx.robot.with_state(|s| {
        if s.fault_code != 0 {
            Some(5001)
        } else if s.estop {
            Some(5003)
        } else if s.mode != ControllerMode::Auto {
            Some(5004)
        } else if !s.servo_on {
            Some(5006)
        } else {
            None
        }
    })
}

pub(super) fn handle(ctx: &mut Ctx, message: &Message) -> Vec<Outgoing> {
    match &message.body {
        Body::MotoMotionCtrl(c) => {
            let (result, subcode) = match c.command {
                moto_command::CHECK_MOTION_READY => {
                    match (not_ready_subcode(ctx), *lock(&ctx.traj_mode)) {
                        (None, true) => (moto_result::SUCCESS, 0),
                        (Some(code), _) => (moto_result::FAILURE, code),
                        (None, false) => (moto_result::FAILURE, 5008),
                    }
                }
                moto_command::START_TRAJ_MODE => match not_ready_subcode(ctx) {
                    None => {
                        *lock(&ctx.traj_mode) = true;
                        ctx.last_point = None;
                        (moto_result::SUCCESS, 0)
                    }
                    Some(code) => (moto_result::NOT_READY, code),
                },
                moto_command::STOP_TRAJ_MODE | moto_command::DISCONNECT => {
                    *lock(&ctx.traj_mode) = false;
                    ctx.last_point = None;
                    (moto_result::SUCCESS, 0)
                }
                moto_command::STOP_MOTION => {
                    ctx.stop_now();
                    ctx.last_point = None;
                    (moto_result::SUCCESS, 0)
                }
                _ => (moto_result::INVALID, 3006),
            };
            vec![motion_reply(c.sequence, c.command, result, subcode)]
        }
        Body::JointTrajPtFull(p) => {
            let answer = |result, subcode| {
                vec![motion_reply(
                    p.sequence,
                    msg_type::JOINT_TRAJ_PT_FULL,
                    result,
                    subcode,
                )]
            };
            if !*lock(&ctx.traj_mode) {
                return answer(moto_result::NOT_READY, 5008);
            }
            if let Some(code) = not_ready_subcode(ctx) {
                return answer(moto_result::NOT_READY, code);
            }
            let needed = valid::TIME | valid::POSITION | valid::VELOCITY;
            if p.valid_fields & needed != needed {
                return answer(moto_result::INVALID, INVALID_DATA_INSUFFICIENT);
            }
            let joints_deg = ctx.degrees(&p.positions_rad);
            if p.sequence == 0 {
                let here = ctx.robot.actual_joints_deg();
                let at_start = joints_deg
                    .iter()
                    .zip(&here)
                    .all(|(a, b)| (a - b).abs() <= START_TOLERANCE_DEG);
                if !at_start {
                    return answer(moto_result::INVALID, INVALID_DATA_START_POS);
                }
                ctx.last_point = Some((0, p.time_s));
                ctx.busy_left = ctx.config.motoman_busy_per_point;
                return answer(moto_result::SUCCESS, 0);
            }
            match ctx.last_point {
                Some((prev, prev_time)) if p.sequence == prev + 1 => {
                    if ctx.busy_left > 0 {
                        ctx.busy_left -= 1;
                        return answer(moto_result::BUSY, 0);
                    }
                    if !ctx.in_range(&joints_deg) {
                        return answer(moto_result::INVALID, 3012);
                    }
                    ctx.enqueue(QueuedPoint {
                        joints_deg,
                        pace: Pace::Seconds(p.time_s - prev_time),
                    });
                    ctx.last_point = Some((p.sequence, p.time_s));
                    ctx.busy_left = ctx.config.motoman_busy_per_point;
                    answer(moto_result::SUCCESS, 0)
                }
                _ => answer(moto_result::INVALID, INVALID_SEQUENCE),
            }
        }
        _ if message.comm_type == CommType::ServiceRequest => {
            vec![motion_reply(
                0,
                message.msg_type,
                moto_result::INVALID,
                3003,
            )]
        }
        _ => vec![],
    }
}

pub(super) fn state_messages(
    robot: &MockRobot,
    joints_rad: [f64; MAX_JOINTS],
    traj_mode: bool,
) -> Vec<Message> {
    let auto = robot.with_state(|s| s.mode == ControllerMode::Auto);
    vec![
        topic(
            msg_type::JOINT_FEEDBACK,
            Body::JointFeedback(JointFeedback {
                robot_id: 0,
                valid_fields: valid::TIME | valid::POSITION,
                time_s: 0.0,
                positions_rad: joints_rad,
                velocities_rad_s: [0.0; MAX_JOINTS],
                accelerations_rad_s2: [0.0; MAX_JOINTS],
            }),
        ),
        topic(
            msg_type::STATUS,
            Body::Status(status_of(robot, traj_mode && auto)),
        ),
    ]
}
