//! The host side of a ROS-Industrial simple_message server: two sockets (motion requests,
//! streamed state), one profile's way of turning a point-to-point move into messages.
//!
//! Policy, in one place (the [`RobotController`] contract):
//! - a target is checked against [`MotionLimits`] before anything else, and again as the
//!   wire will carry it (radians rounded to the profile's real width);
//! - readiness comes from the latest STATUS: drives powered, not e-stopped, not in error,
//!   motion possible, not in motion, AUTO where the profile needs it;
//! - every request waits at most `request_timeout`; a timeout, EOF, or a length prefix that
//!   cannot be right (no sync bytes: the stream cannot be re-entered) drops both sockets, and
//!   the next call reopens them;
//! - a move is sent once; if its reply is lost the error says so
//!   ([`RobotError::MoveUnconfirmed`]). The one exception is MotoROS BUSY, which says the
//!   point was not taken: only then is the same point sent again;
//! - completion is read from the state socket: every joint within tolerance AND STATUS
//!   `in_motion` off on `consecutive_reads` STATUS messages in a row; past the deadline, or
//!   on e-stop / error / drive loss, STOP is sent (JOINT_TRAJ_PT sequence STOP_TRAJECTORY,
//!   Motoman STOP_MOTION) and the failure reported;
//! - no state message within `state_timeout` is a lost link.

use super::config::{SimpleMessageLink, SimpleMessageSettings};
use super::frame::{CommType, FrameCodec, ReplyCode, MAX_JOINTS};
use super::message::{
    joint_array, moto_command, moto_result, msg_type, seq, valid, Body, JointTrajPt,
    JointTrajPtFull, Message, MotoMotionCtrl, RobotMode, Status, TriState,
};
use super::profile::{MotionStyle, Profile};
use super::state::StateLink;
use crate::devices::robot::client::{SettleReport, SetupError};
use crate::devices::robot::config::{ClientSettings, ConfigError, LinkConfig, RobotLinkConfig};
use crate::devices::robot::error::{NotReady, RobotError, StopOutcome};
use crate::devices::robot::limits::{LimitError, MotionLimits, MoveTarget};
use crate::devices::robot::message::{
    ControllerMode, ControllerState, ErrorCode, Identity, PROTOCOL_VERSION,
};
use crate::devices::robot::RobotController;
use futures::{SinkExt, StreamExt};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::time::{sleep, timeout, timeout_at, Instant};
use tokio_util::codec::Framed;

/// Counters for what the link went through; they only grow.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SimpleMessageStats {
    /// Connections of the socket pair opened.
    pub connects: u64,
    pub connect_failures: u64,
    /// Links dropped (EOF, i/o error, loss of sync, silence).
    pub disconnects: u64,
    /// Requests written on the motion socket.
    pub requests: u64,
    pub timeouts: u64,
    /// Replies that answered another request (skipped).
    pub stale_replies: u64,
    /// MotoROS BUSY replies, each followed by the same point again.
    pub busy_resends: u64,
}

/// Shortest segment time sent for a move (s): a download server given ~0 s would ask the
/// controller for an impossible speed.
const MIN_SEGMENT_S: f64 = 0.05;
/// Pause before sending a point again after MotoROS said BUSY.
const BUSY_PAUSE: Duration = Duration::from_millis(10);

/// One simple_message controller.
pub struct SimpleMessageClient {
    sm: SimpleMessageSettings,
    settings: ClientSettings,
    limits: MotionLimits,
    motion: Option<Framed<TcpStream, FrameCodec>>,
    state: Option<StateLink>,
    next_seq: i32,
    /// STATUS messages seen when the last move was accepted: settling counts only later
    /// ones, so a STATUS sent before the server picked the move up cannot end the wait.
    status_count_at_move: Option<u64>,
    stats: SimpleMessageStats,
}

impl SimpleMessageClient {
    /// The client for a `kind = "simple-message"` link; does not connect yet.
    pub fn from_config(config: &RobotLinkConfig, limits: MotionLimits) -> Result<Self, SetupError> {
        let LinkConfig::SimpleMessage(link) = &config.link else {
            return Err(ConfigError::Invalid {
                field: "link.kind",
                reason: "this client speaks simple-message only".into(),
            }
            .into());
        };
        let settings = config.validate()?;
        SimpleMessageClient::new(link, settings, limits)
    }

    pub fn new(
        link: &SimpleMessageLink,
        settings: ClientSettings,
        limits: MotionLimits,
    ) -> Result<Self, SetupError> {
        let sm = link.validate()?;
        limits.validate()?;
        if limits.axis_count() > MAX_JOINTS {
            return Err(LimitError::LimitsShape {
                min: limits.axis_count(),
                max: limits.axis_count(),
            }
            .into());
        }
        if let Some(register) = sm.speed_register_pct {
            if register > limits.max_speed_pct {
                return Err(ConfigError::Invalid {
                    field: "link.speed_register_pct",
                    reason: format!(
                        "register R[1] holds {register} % but the speed cap is {} %: the fanuc server moves at R[1]% whatever scpcal asks, so scpcal cannot enforce the cap; lower R[1] on the pendant and state it here",
                        limits.max_speed_pct
                    ),
                }
                .into());
            }
        }
        Ok(SimpleMessageClient {
            sm,
            settings,
            limits,
            motion: None,
            state: None,
            next_seq: 0,
            status_count_at_move: None,
            stats: SimpleMessageStats::default(),
        })
    }

    pub fn profile(&self) -> Profile {
        self.sm.profile
    }

    pub fn stats(&self) -> &SimpleMessageStats {
        &self.stats
    }

    pub fn endpoint(&self) -> String {
        format!(
            "simple-message://{} (state {})",
            self.sm.motion_address, self.sm.state_address
        )
    }

    pub fn is_connected(&self) -> bool {
        self.motion.is_some() && self.state.is_some()
    }

    /// Closes both sockets; the next request reopens them.
    pub fn disconnect(&mut self) {
        self.motion = None;
        self.state = None;
    }

    fn drop_link(&mut self, why: &str) {
        if self.motion.is_some() || self.state.is_some() {
            tracing::warn!(endpoint = %self.endpoint(), "simple_message link dropped: {why}");
            self.stats.disconnects += 1;
        }
        self.disconnect();
    }

    fn disconnected(&self, reason: impl Into<String>) -> RobotError {
        RobotError::Disconnected {
            endpoint: self.endpoint(),
            reason: reason.into(),
        }
    }

    async fn connect_once(&mut self) -> Result<(), std::io::Error> {
        let connect = |address: String| async move {
            let stream = TcpStream::connect(address.as_str()).await?;
            stream.set_nodelay(true)?;
            Ok::<_, std::io::Error>(stream)
        };
        let timed_out = || std::io::Error::new(std::io::ErrorKind::TimedOut, "connect timed out");
        let motion = timeout(
            self.settings.connect_timeout,
            connect(self.sm.motion_address.clone()),
        )
        .await
        .map_err(|_| timed_out())??;
        let state = timeout(
            self.settings.connect_timeout,
            connect(self.sm.state_address.clone()),
        )
        .await
        .map_err(|_| timed_out())??;
        let link = StateLink::spawn(state, self.sm.format);
        let mut rx = link.rx.clone();
        let first = timeout(
            self.sm.state_timeout,
            rx.wait_for(|s| (s.joints_rad.is_some() && s.status.is_some()) || s.ended.is_some()),
        )
        .await;
        match first {
            Ok(Ok(s)) if s.ended.is_none() => {}
            Ok(Ok(s)) => return Err(std::io::Error::other(s.ended.clone().unwrap_or_default())),
            _ => {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    format!(
                        "no joint state and STATUS on the state socket within {} ms",
                        self.sm.state_timeout.as_millis()
                    ),
                ))
            }
        }
        self.motion = Some(Framed::new(motion, FrameCodec::new(self.sm.format)));
        self.state = Some(link);
        Ok(())
    }

    /// Opens both sockets if needed, spaced by the backoff.
    async fn ensure_connected(&mut self, max_attempts: u32) -> Result<(), RobotError> {
        if self.is_connected() {
            return Ok(());
        }
        self.disconnect();
        let mut attempt = 0;
        loop {
            attempt += 1;
            match self.connect_once().await {
                Ok(()) => {
                    self.stats.connects += 1;
                    return Ok(());
                }
                Err(source) => {
                    self.stats.connect_failures += 1;
                    if attempt >= max_attempts {
                        return Err(RobotError::Connect {
                            endpoint: self.endpoint(),
                            attempts: attempt,
                            source,
                        });
                    }
                }
            }
            sleep(self.settings.backoff.delay_after(attempt)).await;
        }
    }

    /// The latest joints (radians) and STATUS, if the stream is alive and recent.
    fn fresh(&mut self) -> Result<([f64; MAX_JOINTS], Status), RobotError> {
        let Some(link) = &self.state else {
            return Err(self.disconnected("not connected"));
        };
        let s = link.snapshot();
        if let Some(why) = s.ended {
            self.drop_link(&why);
            return Err(self.disconnected(why));
        }
        let stale = s
            .last_message_at
            .is_none_or(|t| t.elapsed() > self.sm.state_timeout);
        match (s.joints_rad, s.status) {
            (Some(j), Some(st)) if !stale => Ok((j, st)),
            _ => {
                let why = format!(
                    "no state message within {} ms (the servers stream at about 10 Hz)",
                    self.sm.state_timeout.as_millis()
                );
                self.drop_link(&why);
                Err(self.disconnected(why))
            }
        }
    }

    /// Waits for a STATUS newer than the call (the state "now", not the last one heard, which
    /// can be a stream period old: an e-stop just cleared must read as cleared).
    async fn next_fresh_status(&mut self) -> Result<([f64; MAX_JOINTS], Status), RobotError> {
        if let Some(link) = &self.state {
            let mut rx = link.rx.clone();
            let seen = rx.borrow().status_count;
            let _ = timeout(
                self.sm.state_timeout,
                rx.wait_for(|s| s.status_count > seen || s.ended.is_some()),
            )
            .await;
        }
        self.fresh()
    }

    /// Reads the state, reconnecting up to `read_retries` times (reading is safe to repeat).
    async fn read_fresh(&mut self) -> Result<([f64; MAX_JOINTS], Status), RobotError> {
        let attempts = self.settings.backoff.max_attempts();
        let mut tries = 0;
        loop {
            self.ensure_connected(attempts).await?;
            match self.next_fresh_status().await {
                Ok(v) => return Ok(v),
                Err(e) if tries >= self.settings.read_retries => return Err(e),
                Err(_) => tries += 1,
            }
        }
    }

    fn joints_deg(&self, joints_rad: &[f64; MAX_JOINTS]) -> Vec<f64> {
        joints_rad[..self.limits.axis_count()]
            .iter()
            .map(|q| q.to_degrees())
            .collect()
    }

    fn controller_state(status: &Status) -> ControllerState {
        ControllerState {
            servo_on: status.drives_powered == TriState::On,
            estop: status.e_stopped == TriState::On,
            mode: match status.mode {
                RobotMode::Auto => ControllerMode::Auto,
                _ => ControllerMode::Manual,
            },
            fault_code: if status.in_error == TriState::On {
                u32::try_from(status.error_code)
                    .ok()
                    .filter(|c| *c != 0)
                    .unwrap_or(1)
            } else {
                0
            },
            // Unknown counts as moving: settling needs the server to say it stopped.
            in_motion: status.in_motion != TriState::Off,
        }
    }

    /// What in `status` forbids motion at all (ignoring a move in progress).
    fn not_ready(&self, status: &Status) -> Option<NotReady> {
        let state = Self::controller_state(status);
        NotReady::of_controller(&state)
            // MotoROS reports motion_possible only once its INIT_ROS job runs, i.e. after
            // START_TRAJ_MODE (`Controller.c` Ros_Controller_IsMotionReady needs
            // bRobotJobReady), so for Motoman it is asked with CHECK_MOTION_READY instead.
            .or(
                (status.motion_possible == TriState::Off && self.sm.profile != Profile::Motoman)
                    .then_some(NotReady::MotionNotPossible(0)),
            )
            .or(
                (self.sm.profile.needs_auto_mode() && status.mode != RobotMode::Auto)
                    .then_some(NotReady::NotAuto),
            )
    }

    fn take_seq(&mut self) -> i32 {
        let s = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1) & 0x3fff_ffff;
        s
    }

    /// Sends one request and waits for its reply (topics and other requests' replies are
    /// skipped). Drops the link on timeout, EOF, i/o error or loss of sync.
    async fn exchange(
        &mut self,
        verb: &'static str,
        request: &Message,
    ) -> Result<Message, RobotError> {
        let deadline = Instant::now() + self.settings.request_timeout;
        let timeout_ms = self.settings.request_timeout.as_millis() as u64;
        let frame = request.encode(self.sm.format);
        let Some(link) = self.motion.as_mut() else {
            return Err(self.disconnected("not connected"));
        };
        self.stats.requests += 1;
        match timeout_at(deadline, link.send(&frame)).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                self.drop_link("write failed");
                return Err(self.disconnected(format!("write failed: {e}")));
            }
            Err(_) => {
                self.stats.timeouts += 1;
                self.drop_link("write timed out");
                return Err(RobotError::Timeout {
                    verb,
                    timeout_ms,
                    attempts: 1,
                });
            }
        }
        loop {
            let Some(link) = self.motion.as_mut() else {
                return Err(self.disconnected("not connected"));
            };
            let got = match timeout_at(deadline, link.next()).await {
                Err(_) => {
                    self.stats.timeouts += 1;
                    self.drop_link("request timed out");
                    return Err(RobotError::Timeout {
                        verb,
                        timeout_ms,
                        attempts: 1,
                    });
                }
                Ok(None) => {
                    self.drop_link("EOF");
                    return Err(self.disconnected("the motion server closed the connection"));
                }
                Ok(Some(Err(e))) => {
                    let why = e.to_string();
                    self.drop_link(&why);
                    return Err(self.disconnected(why));
                }
                Ok(Some(Ok(frame))) => frame,
            };
            let message = match Message::decode(&got, self.sm.format) {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!("motion reply skipped: {e}");
                    continue;
                }
            };
            if message.comm_type != CommType::ServiceReply {
                continue;
            }
            if self.answers(request, &message) {
                return Ok(message);
            }
            self.stats.stale_replies += 1;
        }
    }

    /// Whether `reply` answers `request` (Stäubli and MotoROS echo the sequence; ABB and
    /// Fanuc echo nothing, and one request is in flight at a time).
    fn answers(&self, request: &Message, reply: &Message) -> bool {
        let sent_seq = match &request.body {
            Body::JointTrajPt(p) => p.sequence,
            Body::JointTrajPtFull(p) => p.sequence,
            Body::MotoMotionCtrl(c) => c.sequence,
            _ => return true,
        };
        match (&self.sm.profile, &reply.body) {
            (Profile::Motoman, Body::MotoMotionReply(r)) => r.sequence == sent_seq,
            (Profile::Motoman, _) => false,
            (Profile::Staubli, Body::JointTrajPt(p)) => p.sequence == sent_seq,
            (Profile::Staubli, _) => false,
            _ => true,
        }
    }

    fn refused(verb: &'static str, code: &str, message: String) -> RobotError {
        RobotError::Refused {
            verb,
            code: ErrorCode::Other(code.into()),
            message,
        }
    }

    /// A JOINT_TRAJ_PT request; its reply must say SUCCESS.
    async fn send_point(
        &mut self,
        verb: &'static str,
        point: JointTrajPt,
    ) -> Result<(), RobotError> {
        let request = Message::new(
            msg_type::JOINT_TRAJ_PT,
            CommType::ServiceRequest,
            ReplyCode::Invalid,
            Body::JointTrajPt(point),
        );
        let reply = self.exchange(verb, &request).await?;
        match reply.reply_code {
            ReplyCode::Success => Ok(()),
            other => Err(Self::refused(
                verb,
                "FAILURE",
                format!(
                    "the server did not queue the point (reply_code {})",
                    other.code()
                ),
            )),
        }
    }

    /// A MOTO_MOTION_CTRL command and its MOTO_MOTION_REPLY.
    async fn moto_command(
        &mut self,
        verb: &'static str,
        command: i32,
    ) -> Result<(i32, i32), RobotError> {
        let sequence = self.take_seq();
        let request = Message::new(
            msg_type::MOTO_MOTION_CTRL,
            CommType::ServiceRequest,
            ReplyCode::Invalid,
            Body::MotoMotionCtrl(MotoMotionCtrl {
                robot_id: 0,
                sequence,
                command,
            }),
        );
        match self.exchange(verb, &request).await?.body {
            Body::MotoMotionReply(r) => Ok((r.result, r.subcode)),
            _ => Err(RobotError::UnexpectedReply {
                verb,
                reply: "not MOTO_MOTION_REPLY",
            }),
        }
    }

    fn moto_not_ready(subcode: i32) -> NotReady {
        // `SmNotReadySubcode` in MotoPlus `SimpleMessage.h`.
        match subcode {
            5003 => NotReady::EStop,
            5004 | 5005 => NotReady::NotAuto,
            5006 => NotReady::ServoOff,
            5001 | 5002 => NotReady::Fault(subcode as u32),
            other => NotReady::MotionNotPossible(other),
        }
    }

    fn moto_check(verb: &'static str, (result, subcode): (i32, i32)) -> Result<(), RobotError> {
        match result {
            moto_result::SUCCESS => Ok(()),
            moto_result::NOT_READY => Err(RobotError::NotReady(Self::moto_not_ready(subcode))),
            moto_result::ALARM => Err(RobotError::NotReady(NotReady::Fault(subcode as u32))),
            other => Err(Self::refused(
                verb,
                match other {
                    moto_result::BUSY => "BUSY",
                    moto_result::INVALID => "INVALID",
                    moto_result::MP_FAILURE => "MP_FAILURE",
                    _ => "FAILURE",
                },
                format!("MotoROS result {other}, subcode {subcode}"),
            )),
        }
    }

    /// A JOINT_TRAJ_PT_FULL point, sent again only while MotoROS answers BUSY (the server
    /// says it did not take it: `MotionServer.c` Ros_MotionServer_AddTrajPointFull returns
    /// ROS_RESULT_BUSY while the previous point is still being processed).
    async fn moto_point(
        &mut self,
        point: JointTrajPtFull,
        give_up: Instant,
    ) -> Result<(), RobotError> {
        let request = Message::new(
            msg_type::JOINT_TRAJ_PT_FULL,
            CommType::ServiceRequest,
            ReplyCode::Invalid,
            Body::JointTrajPtFull(point),
        );
        loop {
            let reply = self.exchange("JOINT_TRAJ_PT_FULL", &request).await?;
            let Body::MotoMotionReply(r) = reply.body else {
                return Err(RobotError::UnexpectedReply {
                    verb: "JOINT_TRAJ_PT_FULL",
                    reply: "not MOTO_MOTION_REPLY",
                });
            };
            if r.result != moto_result::BUSY {
                return Self::moto_check("JOINT_TRAJ_PT_FULL", (r.result, r.subcode));
            }
            if Instant::now() >= give_up {
                return Err(Self::refused(
                    "JOINT_TRAJ_PT_FULL",
                    "BUSY",
                    "MotoROS stayed BUSY until the settle deadline".into(),
                ));
            }
            self.stats.busy_resends += 1;
            sleep(BUSY_PAUSE).await;
        }
    }

    /// Segment time for a move at `speed_pct` (profiles that move by time).
    fn segment_time_s(&self, from_deg: &[f64], to_deg: &[f64], speed_pct: f64) -> f64 {
        let distance = from_deg
            .iter()
            .zip(to_deg)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let speed_deg_s = self.sm.max_joint_speed_deg_s.unwrap_or(1.0) * speed_pct / 100.0;
        (distance / speed_deg_s).max(MIN_SEGMENT_S)
    }

    pub async fn identify(&mut self) -> Result<Identity, RobotError> {
        self.read_fresh().await?;
        Ok(Identity {
            protocol_version: PROTOCOL_VERSION,
            axis_count: self.limits.axis_count(),
            controller_name: format!("simple-message-{}", self.sm.profile.name()),
        })
    }

    pub async fn state(&mut self) -> Result<ControllerState, RobotError> {
        let (_, status) = self.read_fresh().await?;
        Ok(Self::controller_state(&status))
    }

    pub async fn read_joints(&mut self) -> Result<Vec<f64>, RobotError> {
        let (joints, _) = self.read_fresh().await?;
        Ok(self.joints_deg(&joints))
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

    async fn moto_move(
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

    async fn send_stop(&mut self) -> Result<(), RobotError> {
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

    async fn stop_outcome(&mut self) -> StopOutcome {
        match self.stop().await {
            Ok(()) => StopOutcome::Acknowledged,
            Err(e) => StopOutcome::Failed(e.to_string()),
        }
    }

    /// Waits on the state stream until settled at `target_deg`; see the module doc.
    pub async fn wait_settled(&mut self, target_deg: &[f64]) -> Result<SettleReport, RobotError> {
        if target_deg.len() != self.limits.axis_count() {
            return Err(LimitError::JointCount {
                expected: self.limits.axis_count(),
                got: target_deg.len(),
            }
            .into());
        }
        let settle = self.settings.settle.clone();
        let start = Instant::now();
        let deadline = start + settle.deadline;
        let connects_before = self.stats.connects;
        let mut consecutive = 0;
        let mut polls = 0;
        let mut last_error_deg = f64::INFINITY;
        let mut last_in_motion = true;
        let mut last_status_count = self.status_count_at_move.take();
        loop {
            if Instant::now() >= deadline {
                let stop = self.stop_outcome().await;
                return Err(RobotError::SettleDeadline {
                    deadline_ms: settle.deadline.as_millis() as u64,
                    max_error_deg: last_error_deg,
                    in_motion: last_in_motion,
                    stop,
                });
            }
            let (joints, status, count) = match self.next_status(deadline).await {
                Ok(Some(v)) => v,
                Ok(None) => continue,
                Err(lost) => {
                    // The stream went quiet or closed: reopen it (the move is not resent);
                    // if that fails, try STOP over whatever still works and report.
                    match self
                        .ensure_connected(self.settings.backoff.max_attempts())
                        .await
                    {
                        Ok(()) => {
                            last_status_count = None;
                            continue;
                        }
                        Err(_) => {
                            let stop = self.stop_outcome().await;
                            return Err(self.disconnected(format!("{lost}; {stop}")));
                        }
                    }
                }
            };
            if last_status_count.is_some_and(|seen| count <= seen) {
                continue;
            }
            last_status_count = Some(count);
            polls += 1;
            if let Some(reason) = self.not_ready(&status) {
                let state = Self::controller_state(&status);
                let stop = self.stop_outcome().await;
                return Err(RobotError::FaultDuringMove {
                    reason,
                    state,
                    stop,
                });
            }
            let joints_deg = self.joints_deg(&joints);
            let max_error_deg = joints_deg
                .iter()
                .zip(target_deg)
                .map(|(j, t)| (j - t).abs())
                .fold(0.0, f64::max);
            last_error_deg = max_error_deg;
            last_in_motion = status.in_motion != TriState::Off;
            if !last_in_motion && max_error_deg <= settle.tolerance_deg {
                consecutive += 1;
                if consecutive >= settle.consecutive_reads {
                    if self.sm.profile == Profile::Motoman {
                        // Leave trajectory mode between moves (MotoROS STOP_TRAJ_MODE ends the
                        // INIT_ROS job's streaming); failure here does not undo the arrival.
                        if let Err(e) = self
                            .moto_command("STOP_TRAJ_MODE", moto_command::STOP_TRAJ_MODE)
                            .await
                        {
                            tracing::warn!("STOP_TRAJ_MODE after the move: {e}");
                        }
                    }
                    return Ok(SettleReport {
                        polls,
                        elapsed: start.elapsed(),
                        max_error_deg,
                        joints_deg,
                        reconnects: self.stats.connects.saturating_sub(connects_before),
                    });
                }
            } else {
                consecutive = 0;
            }
        }
    }

    /// Waits for the next state change (or the deadline); `Ok(None)` when the deadline came
    /// first, `Err` when the stream is dead or silent for `state_timeout`.
    async fn next_status(
        &mut self,
        deadline: Instant,
    ) -> Result<Option<([f64; MAX_JOINTS], Status, u64)>, RobotError> {
        let Some(link) = &self.state else {
            return Err(self.disconnected("not connected"));
        };
        let mut rx = link.rx.clone();
        let wake = (Instant::now() + self.sm.state_timeout).min(deadline);
        let changed = timeout_at(wake, rx.changed()).await;
        if changed.is_err() && Instant::now() >= deadline {
            return Ok(None);
        }
        let (joints, status) = self.fresh()?;
        let count = self
            .state
            .as_ref()
            .map(|l| l.rx.borrow().status_count)
            .unwrap_or(0);
        Ok(Some((joints, status, count)))
    }
}

/// The current joints as a point: the axes in use, the unused slots zero.
fn current_rad_slots(current: &[f64; MAX_JOINTS], axes: usize) -> [f64; MAX_JOINTS] {
    joint_array(&current[..axes.min(MAX_JOINTS)])
}

impl RobotController for SimpleMessageClient {
    async fn identify(&mut self) -> Result<Identity, RobotError> {
        SimpleMessageClient::identify(self).await
    }

    async fn state(&mut self) -> Result<ControllerState, RobotError> {
        SimpleMessageClient::state(self).await
    }

    async fn read_joints(&mut self) -> Result<Vec<f64>, RobotError> {
        SimpleMessageClient::read_joints(self).await
    }

    async fn move_to(&mut self, target: &MoveTarget) -> Result<(), RobotError> {
        SimpleMessageClient::move_to(self, target).await
    }

    async fn wait_settled(&mut self, target_deg: &[f64]) -> Result<SettleReport, RobotError> {
        SimpleMessageClient::wait_settled(self, target_deg).await
    }

    async fn stop(&mut self) -> Result<(), RobotError> {
        SimpleMessageClient::stop(self).await
    }
}
