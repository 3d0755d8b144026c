//! The simple_message messages a calibration needs, typed, with their body layouts
//! (REP-I0006 "Message Definitions"; Motoman's from `ros-industrial/motoman:
//! motoman_driver/MotoPlus/SimpleMessage.h`). Joint values are radians here, as on the
//! wire; the client converts to degrees at its edge.

use super::frame::{BodyReader, CommType, RawFrame, ReplyCode, WireFormat, MAX_JOINTS};
use bytes::BytesMut;
use thiserror::Error;

/// Assigned message identifiers (REP-I0004).
pub mod msg_type {
    pub const PING: i32 = 1;
    pub const JOINT_POSITION: i32 = 10;
    pub const JOINT_TRAJ_PT: i32 = 11;
    pub const STATUS: i32 = 13;
    pub const JOINT_TRAJ_PT_FULL: i32 = 14;
    pub const JOINT_FEEDBACK: i32 = 15;
    pub const MOTO_MOTION_CTRL: i32 = 2001;
    pub const MOTO_MOTION_REPLY: i32 = 2002;
}

/// Special sequence numbers of JOINT_TRAJ_PT (REP-I0006 "Special Sequence Numbers").
pub mod seq {
    pub const START_TRAJECTORY_DOWNLOAD: i32 = -1;
    pub const START_TRAJECTORY_STREAMING: i32 = -2;
    pub const END_TRAJECTORY: i32 = -3;
    pub const STOP_TRAJECTORY: i32 = -4;
}

/// `valid_fields` bits of JOINT_TRAJ_PT_FULL / JOINT_FEEDBACK.
pub mod valid {
    pub const TIME: i32 = 1;
    pub const POSITION: i32 = 2;
    pub const VELOCITY: i32 = 4;
    pub const ACCELERATION: i32 = 8;
}

/// MOTO_MOTION_CTRL commands (`SmCommandType` in MotoPlus `SimpleMessage.h`).
pub mod moto_command {
    pub const CHECK_MOTION_READY: i32 = 200101;
    pub const CHECK_QUEUE_CNT: i32 = 200102;
    pub const STOP_MOTION: i32 = 200111;
    pub const START_SERVOS: i32 = 200112;
    pub const STOP_SERVOS: i32 = 200113;
    pub const RESET_ALARM: i32 = 200114;
    pub const START_TRAJ_MODE: i32 = 200121;
    pub const STOP_TRAJ_MODE: i32 = 200122;
    pub const DISCONNECT: i32 = 200130;
}

/// MOTO_MOTION_REPLY results (`SmResultType` in MotoPlus `SimpleMessage.h`).
pub mod moto_result {
    /// Also TRUE for CHECK_MOTION_READY.
    pub const SUCCESS: i32 = 0;
    pub const BUSY: i32 = 1;
    /// Also FALSE.
    pub const FAILURE: i32 = 2;
    pub const INVALID: i32 = 3;
    pub const ALARM: i32 = 4;
    pub const NOT_READY: i32 = 5;
    pub const MP_FAILURE: i32 = 6;
}

/// A tri-state field of STATUS: -1 unknown, 0 off, 1 on. Other values are read as unknown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriState {
    Unknown,
    Off,
    On,
}

impl TriState {
    pub fn from_code(v: i32) -> Self {
        match v {
            0 => TriState::Off,
            1 => TriState::On,
            _ => TriState::Unknown,
        }
    }

    pub fn code(self) -> i32 {
        match self {
            TriState::Unknown => -1,
            TriState::Off => 0,
            TriState::On => 1,
        }
    }

    pub fn from_bool(b: bool) -> Self {
        if b {
            TriState::On
        } else {
            TriState::Off
        }
    }
}

/// STATUS `mode`: -1 unknown, 1 manual, 2 auto.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotMode {
    Unknown,
    Manual,
    Auto,
}

impl RobotMode {
    pub fn from_code(v: i32) -> Self {
        match v {
            1 => RobotMode::Manual,
            2 => RobotMode::Auto,
            _ => RobotMode::Unknown,
        }
    }

    pub fn code(self) -> i32 {
        match self {
            RobotMode::Unknown => -1,
            RobotMode::Manual => 1,
            RobotMode::Auto => 2,
        }
    }
}

/// STATUS (13).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    pub drives_powered: TriState,
    pub e_stopped: TriState,
    pub error_code: i32,
    pub in_error: TriState,
    pub in_motion: TriState,
    pub mode: RobotMode,
    pub motion_possible: TriState,
}

/// JOINT_TRAJ_PT (11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrajPt {
    pub sequence: i32,
    pub joints_rad: [f64; MAX_JOINTS],
    /// Fraction of the maximum joint speed, (0, 1].
    pub velocity: f64,
    /// Segment duration, s.
    pub duration_s: f64,
}

/// JOINT_TRAJ_PT_FULL (14).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrajPtFull {
    pub robot_id: i32,
    pub sequence: i32,
    pub valid_fields: i32,
    /// Time from the start of the trajectory, s.
    pub time_s: f64,
    pub positions_rad: [f64; MAX_JOINTS],
    pub velocities_rad_s: [f64; MAX_JOINTS],
    pub accelerations_rad_s2: [f64; MAX_JOINTS],
}

/// JOINT_FEEDBACK (15).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFeedback {
    pub robot_id: i32,
    pub valid_fields: i32,
    pub time_s: f64,
    pub positions_rad: [f64; MAX_JOINTS],
    pub velocities_rad_s: [f64; MAX_JOINTS],
    pub accelerations_rad_s2: [f64; MAX_JOINTS],
}

/// MOTO_MOTION_CTRL (2001).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotoMotionCtrl {
    pub robot_id: i32,
    pub sequence: i32,
    pub command: i32,
}

/// MOTO_MOTION_REPLY (2002).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MotoMotionReply {
    pub robot_id: i32,
    pub sequence: i32,
    /// The command answered, or the msg_type of the message answered (14 for a point).
    pub command: i32,
    pub result: i32,
    pub subcode: i32,
}

/// A message body, by type.
#[derive(Debug, Clone, PartialEq)]
pub enum Body {
    /// No body at all: ABB's acknowledgement is header-only (`ROS_socket.sys`
    /// `ROS_send_msg` packs `12 + RawBytesLen(data)` with empty data).
    Empty,
    /// JOINT_POSITION (10): a sequence and ten joints. Fanuc also replies to JOINT_TRAJ_PT
    /// with it (`ros_relay.kl`: "we reply with JOINT_POSITION packets").
    JointPosition {
        sequence: i32,
        joints_rad: [f64; MAX_JOINTS],
    },
    /// Also Stäubli's acknowledgement of JOINT_TRAJ_PT: the request's size, the sequence
    /// echoed in the first field, the rest zero (`staubli_val3_driver:
    /// val3/ros_server/encTrajPtAck.pgx`, `setupRosMsgs.pgx` length 64).
    JointTrajPt(JointTrajPt),
    Status(Status),
    JointTrajPtFull(JointTrajPtFull),
    JointFeedback(JointFeedback),
    MotoMotionCtrl(MotoMotionCtrl),
    MotoMotionReply(MotoMotionReply),
    /// A type this crate does not use (receivers ignore unsupported topics, REP-I0006).
    Other {
        len: usize,
    },
}

/// One decoded message.
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub msg_type: i32,
    pub comm_type: CommType,
    pub reply_code: ReplyCode,
    pub body: Body,
}

/// Why a well-framed message could not be read.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    #[error(
        "msg_type {msg_type}: comm_type {comm_type} is not 1 (topic), 2 (request) or 3 (reply)"
    )]
    CommType { msg_type: i32, comm_type: i32 },
    #[error("msg_type {msg_type}: reply_code {reply_code} is not 0, 1 or 2")]
    ReplyCode { msg_type: i32, reply_code: i32 },
    #[error("msg_type {msg_type}: body of {got} bytes, expected {expected}")]
    BodyLength {
        msg_type: i32,
        got: usize,
        expected: String,
    },
}

fn joint_position_len(f: WireFormat) -> usize {
    4 + MAX_JOINTS * f.real_bytes.bytes()
}
fn traj_pt_len(f: WireFormat) -> usize {
    4 + (MAX_JOINTS + 2) * f.real_bytes.bytes()
}
fn traj_pt_full_len(f: WireFormat) -> usize {
    12 + (1 + 3 * MAX_JOINTS) * f.real_bytes.bytes()
}
fn feedback_len(f: WireFormat) -> usize {
    8 + (1 + 3 * MAX_JOINTS) * f.real_bytes.bytes()
}
const STATUS_LEN: usize = 28;
fn moto_ctrl_len(f: WireFormat) -> usize {
    12 + MAX_JOINTS * f.real_bytes.bytes()
}
fn moto_reply_len(f: WireFormat) -> usize {
    20 + MAX_JOINTS * f.real_bytes.bytes()
}

impl Message {
    pub fn new(msg_type: i32, comm_type: CommType, reply_code: ReplyCode, body: Body) -> Self {
        Message {
            msg_type,
            comm_type,
            reply_code,
            body,
        }
    }

    /// Reads a frame. A body too short for its type is an error; a longer one is accepted
    /// when the type allows a variable tail (none here), otherwise refused too, so a
    /// mismatch of `real_bytes` shows up as a named error instead of garbage numbers.
    pub fn decode(frame: &RawFrame, format: WireFormat) -> Result<Message, DecodeError> {
        let msg_type = frame.msg_type;
        let comm_type = CommType::from_code(frame.comm_type).ok_or(DecodeError::CommType {
            msg_type,
            comm_type: frame.comm_type,
        })?;
        let reply_code = ReplyCode::from_code(frame.reply_code).ok_or(DecodeError::ReplyCode {
            msg_type,
            reply_code: frame.reply_code,
        })?;
        let got = frame.body.len();
        let expect = |expected: &[usize]| -> Result<(), DecodeError> {
            if expected.contains(&got) {
                Ok(())
            } else {
                Err(DecodeError::BodyLength {
                    msg_type,
                    got,
                    expected: expected
                        .iter()
                        .map(|n| n.to_string())
                        .collect::<Vec<_>>()
                        .join(" or "),
                })
            }
        };
        let mut r = BodyReader::new(format, &frame.body);
        let short = || DecodeError::BodyLength {
            msg_type,
            got,
            expected: "more".into(),
        };
        let body = if got == 0 {
            Body::Empty
        } else {
            match msg_type {
                msg_type::JOINT_POSITION => {
                    expect(&[joint_position_len(format)])?;
                    Body::JointPosition {
                        sequence: r.int().ok_or_else(short)?,
                        joints_rad: r.reals().ok_or_else(short)?,
                    }
                }
                msg_type::JOINT_TRAJ_PT => {
                    expect(&[traj_pt_len(format)])?;
                    Body::JointTrajPt(JointTrajPt {
                        sequence: r.int().ok_or_else(short)?,
                        joints_rad: r.reals().ok_or_else(short)?,
                        velocity: r.real().ok_or_else(short)?,
                        duration_s: r.real().ok_or_else(short)?,
                    })
                }
                msg_type::STATUS => {
                    expect(&[STATUS_LEN])?;
                    let mut int = || r.int().ok_or_else(short);
                    Body::Status(Status {
                        drives_powered: TriState::from_code(int()?),
                        e_stopped: TriState::from_code(int()?),
                        error_code: int()?,
                        in_error: TriState::from_code(int()?),
                        in_motion: TriState::from_code(int()?),
                        mode: RobotMode::from_code(int()?),
                        motion_possible: TriState::from_code(int()?),
                    })
                }
                msg_type::JOINT_TRAJ_PT_FULL => {
                    expect(&[traj_pt_full_len(format)])?;
                    Body::JointTrajPtFull(JointTrajPtFull {
                        robot_id: r.int().ok_or_else(short)?,
                        sequence: r.int().ok_or_else(short)?,
                        valid_fields: r.int().ok_or_else(short)?,
                        time_s: r.real().ok_or_else(short)?,
                        positions_rad: r.reals().ok_or_else(short)?,
                        velocities_rad_s: r.reals().ok_or_else(short)?,
                        accelerations_rad_s2: r.reals().ok_or_else(short)?,
                    })
                }
                msg_type::JOINT_FEEDBACK => {
                    expect(&[feedback_len(format)])?;
                    Body::JointFeedback(JointFeedback {
                        robot_id: r.int().ok_or_else(short)?,
                        valid_fields: r.int().ok_or_else(short)?,
                        time_s: r.real().ok_or_else(short)?,
                        positions_rad: r.reals().ok_or_else(short)?,
                        velocities_rad_s: r.reals().ok_or_else(short)?,
                        accelerations_rad_s2: r.reals().ok_or_else(short)?,
                    })
                }
                msg_type::MOTO_MOTION_CTRL => {
                    expect(&[moto_ctrl_len(format)])?;
                    Body::MotoMotionCtrl(MotoMotionCtrl {
                        robot_id: r.int().ok_or_else(short)?,
                        sequence: r.int().ok_or_else(short)?,
                        command: r.int().ok_or_else(short)?,
                    })
                }
                msg_type::MOTO_MOTION_REPLY => {
                    expect(&[moto_reply_len(format)])?;
                    Body::MotoMotionReply(MotoMotionReply {
                        robot_id: r.int().ok_or_else(short)?,
                        sequence: r.int().ok_or_else(short)?,
                        command: r.int().ok_or_else(short)?,
                        result: r.int().ok_or_else(short)?,
                        subcode: r.int().ok_or_else(short)?,
                    })
                }
                _ => Body::Other { len: got },
            }
        };
        Ok(Message {
            msg_type,
            comm_type,
            reply_code,
            body,
        })
    }

    /// The frame for this message in `format`.
    pub fn encode(&self, format: WireFormat) -> RawFrame {
        let mut b = BytesMut::new();
        let f = format;
        let reals = |b: &mut BytesMut, v: &[f64; MAX_JOINTS]| {
            for x in v {
                f.put_real(b, *x);
            }
        };
        match &self.body {
            Body::Empty => {}
            Body::JointPosition {
                sequence,
                joints_rad,
            } => {
                f.put_int(&mut b, *sequence);
                reals(&mut b, joints_rad);
            }
            Body::JointTrajPt(p) => {
                f.put_int(&mut b, p.sequence);
                reals(&mut b, &p.joints_rad);
                f.put_real(&mut b, p.velocity);
                f.put_real(&mut b, p.duration_s);
            }
            Body::Status(s) => {
                for v in [
                    s.drives_powered.code(),
                    s.e_stopped.code(),
                    s.error_code,
                    s.in_error.code(),
                    s.in_motion.code(),
                    s.mode.code(),
                    s.motion_possible.code(),
                ] {
                    f.put_int(&mut b, v);
                }
            }
            Body::JointTrajPtFull(p) => {
                f.put_int(&mut b, p.robot_id);
                f.put_int(&mut b, p.sequence);
                f.put_int(&mut b, p.valid_fields);
                f.put_real(&mut b, p.time_s);
                reals(&mut b, &p.positions_rad);
                reals(&mut b, &p.velocities_rad_s);
                reals(&mut b, &p.accelerations_rad_s2);
            }
            Body::JointFeedback(p) => {
                f.put_int(&mut b, p.robot_id);
                f.put_int(&mut b, p.valid_fields);
                f.put_real(&mut b, p.time_s);
                reals(&mut b, &p.positions_rad);
                reals(&mut b, &p.velocities_rad_s);
                reals(&mut b, &p.accelerations_rad_s2);
            }
            Body::MotoMotionCtrl(c) => {
                f.put_int(&mut b, c.robot_id);
                f.put_int(&mut b, c.sequence);
                f.put_int(&mut b, c.command);
                reals(&mut b, &[0.0; MAX_JOINTS]);
            }
            Body::MotoMotionReply(c) => {
                f.put_int(&mut b, c.robot_id);
                f.put_int(&mut b, c.sequence);
                f.put_int(&mut b, c.command);
                f.put_int(&mut b, c.result);
                f.put_int(&mut b, c.subcode);
                reals(&mut b, &[0.0; MAX_JOINTS]);
            }
            Body::Other { len } => b.resize(*len, 0),
        }
        RawFrame {
            msg_type: self.msg_type,
            comm_type: self.comm_type.code(),
            reply_code: self.reply_code.code(),
            body: b.freeze(),
        }
    }
}

/// Ten joint slots from up to ten values (the rest zero, as REP-I0006 requires).
pub fn joint_array(values: &[f64]) -> [f64; MAX_JOINTS] {
    let mut out = [0.0; MAX_JOINTS];
    for (slot, v) in out.iter_mut().zip(values) {
        *slot = *v;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices::robot::simple_message::frame::{ByteOrder, RealBytes};

    fn every_message() -> Vec<Message> {
        let j = joint_array(&[0.125, -0.25, 0.375, -3.0, 1.5, 2.5]);
        vec![
            Message::new(
                msg_type::JOINT_TRAJ_PT,
                CommType::ServiceReply,
                ReplyCode::Success,
                Body::Empty,
            ),
            Message::new(
                msg_type::JOINT_POSITION,
                CommType::Topic,
                ReplyCode::Invalid,
                Body::JointPosition {
                    sequence: 0,
                    joints_rad: j,
                },
            ),
            Message::new(
                msg_type::JOINT_TRAJ_PT,
                CommType::ServiceRequest,
                ReplyCode::Invalid,
                Body::JointTrajPt(JointTrajPt {
                    sequence: -3,
                    joints_rad: j,
                    velocity: 0.25,
                    duration_s: 1.5,
                }),
            ),
            Message::new(
                msg_type::STATUS,
                CommType::Topic,
                ReplyCode::Invalid,
                Body::Status(Status {
                    drives_powered: TriState::On,
                    e_stopped: TriState::Unknown,
                    error_code: 7,
                    in_error: TriState::Off,
                    in_motion: TriState::On,
                    mode: RobotMode::Auto,
                    motion_possible: TriState::On,
                }),
            ),
            Message::new(
                msg_type::JOINT_TRAJ_PT_FULL,
                CommType::ServiceRequest,
                ReplyCode::Invalid,
                Body::JointTrajPtFull(JointTrajPtFull {
                    robot_id: 0,
                    sequence: 1,
                    valid_fields: 7,
                    time_s: 2.0,
                    positions_rad: j,
                    velocities_rad_s: [0.0; 10],
                    accelerations_rad_s2: [0.0; 10],
                }),
            ),
            Message::new(
                msg_type::JOINT_FEEDBACK,
                CommType::Topic,
                ReplyCode::Invalid,
                Body::JointFeedback(JointFeedback {
                    robot_id: 0,
                    valid_fields: 2,
                    time_s: 12.5,
                    positions_rad: j,
                    velocities_rad_s: [0.0; 10],
                    accelerations_rad_s2: [0.0; 10],
                }),
            ),
            Message::new(
                msg_type::MOTO_MOTION_CTRL,
                CommType::ServiceRequest,
                ReplyCode::Invalid,
                Body::MotoMotionCtrl(MotoMotionCtrl {
                    robot_id: 0,
                    sequence: 5,
                    command: moto_command::START_TRAJ_MODE,
                }),
            ),
            Message::new(
                msg_type::MOTO_MOTION_REPLY,
                CommType::ServiceReply,
                ReplyCode::Success,
                Body::MotoMotionReply(MotoMotionReply {
                    robot_id: 0,
                    sequence: 5,
                    command: moto_command::START_TRAJ_MODE,
                    result: moto_result::BUSY,
                    subcode: 0,
                }),
            ),
        ]
    }

    #[test]
    fn every_message_round_trips_in_every_format() {
        for byte_order in [ByteOrder::Little, ByteOrder::Big] {
            for real_bytes in [RealBytes::Four, RealBytes::Eight] {
                let f = WireFormat {
                    byte_order,
                    real_bytes,
                };
                for m in every_message() {
                    let frame = m.encode(f);
                    assert!(HEADER_LEN_CHECK + frame.body.len() <= f.max_length());
                    assert_eq!(Message::decode(&frame, f).unwrap(), m, "{f:?}");
                }
            }
        }
    }

    const HEADER_LEN_CHECK: usize = super::super::frame::HEADER_LEN;

    #[test]
    fn a_real_width_mismatch_is_named() {
        let m = &every_message()[1];
        let frame = m.encode(WireFormat {
            byte_order: ByteOrder::Little,
            real_bytes: RealBytes::Eight,
        });
        let err = Message::decode(&frame, WireFormat::LITTLE_F32).unwrap_err();
        assert!(
            matches!(
                err,
                DecodeError::BodyLength {
                    msg_type: 10,
                    got: 84,
                    ..
                }
            ),
            "{err}"
        );
    }
}
