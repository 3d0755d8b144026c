//! [`SimpleMessageWire`]: the host side of a ROS-Industrial simple_message server as a
//! [`RobotWire`]: two sockets (motion requests, streamed state), one profile's way of turning
//! a point-to-point move into messages. [`SimpleMessageClient`] is it behind the guard.
//!
//! What this wire owns (limits, readiness, settling, the STOP policy, backoff: the guard's):
//! - connecting: both sockets, then the first joint state and STATUS within `state_timeout`
//!   plus the profile's stream start delay (Stäubli: 1 s, `recvHeartbeat.pgx`); the link is up
//!   only while both sockets are;
//! - a reading: the joints and the first STATUS newer than the call; no state message within
//!   `state_timeout` is a lost link. The STATUS adds what forbids motion beyond the
//!   [`ControllerState`]: `motion_possible` off (not for Motoman: MotoROS reports it only in
//!   trajectory mode, so it is asked with CHECK_MOTION_READY), not AUTO where the profile needs
//!   it;
//! - replies matched to their request by sequence number where the server echoes it (Fanuc,
//!   Stäubli, MotoROS); a reply that matches nothing, or one that arrives unasked, is a
//!   desynchronised link ([`RobotError::Desynchronised`]); a length prefix that cannot be
//!   right (no sync bytes: the stream cannot be re-entered) is a lost link;
//! - while settling, [`RobotWire::watch`] reads the motion socket without waiting: Fanuc's
//!   late FAILURE for a point out of range (`ros_relay.kl` send_err_) is a refusal, EOF a lost
//!   motion link;
//! - the moves ([`motion`]) and the requests ([`requests`]).
//!
//! Declared ([`Capabilities`]): STOP acknowledged; Fanuc replies before moving; MotoROS BUSY is
//! the one re-send; sequence numbers per [`Profile::echoes_sequence`]; Motoman and Stäubli
//! stop the arm when a socket drops ([`Profile::stops_on_link_loss`]); state streamed.

mod motion;
mod requests;

use super::config::{SimpleMessageLink, SimpleMessageSettings};
use super::frame::{FrameCodec, MAX_JOINTS};
use super::message::{RobotMode, Status, TriState};
use super::profile::Profile;
use super::state::StateLink;
use crate::devices::robot::error::{Fault, NotReady, RobotError};
use crate::devices::robot::guard::{
    Capabilities, Guarded, MoveError, Reading, RobotWire, WireCounters, WireTimeouts,
};
use crate::devices::robot::limits::{LimitError, MotionLimits, MoveTarget};
use crate::devices::robot::message::{ControllerMode, ControllerState, Identity, PROTOCOL_VERSION};
use crate::devices::robot::seam::SetupError;
use crate::devices::robot::settings::{ClientSettings, ConfigError};
use tokio::net::TcpStream;
use tokio::time::{timeout, Instant};
use tokio_util::codec::Framed;

/// A simple_message controller behind the guard.
pub type SimpleMessageClient = Guarded<SimpleMessageWire>;

impl SimpleMessageClient {
    pub fn new(
        link: &SimpleMessageLink,
        settings: ClientSettings,
        limits: MotionLimits,
    ) -> Result<Self, SetupError> {
        let sm = link.validate()?;
        let wire = SimpleMessageWire::new(sm, WireTimeouts::of(&settings), limits.axis_count());
        Guarded::with_wire(wire, settings, limits)
    }

    pub fn profile(&self) -> Profile {
        self.wire().profile()
    }
}

/// One simple_message server pair.
pub struct SimpleMessageWire {
    sm: SimpleMessageSettings,
    timeouts: WireTimeouts,
    axes: usize,
    motion: Option<Framed<TcpStream, FrameCodec>>,
    state: Option<StateLink>,
    next_seq: i32,
    /// Fanuc: the sequence number of the point last accepted, whose late FAILURE `watch` looks
    /// for.
    awaiting_late_reply: Option<i32>,
    counters: WireCounters,
}

impl SimpleMessageWire {
    /// `axes` is the number of joints the limits describe (the rest of the ten slots are 0).
    pub fn new(sm: SimpleMessageSettings, timeouts: WireTimeouts, axes: usize) -> Self {
        SimpleMessageWire {
            sm,
            timeouts,
            axes,
            motion: None,
            state: None,
            next_seq: 0,
            awaiting_late_reply: None,
            counters: WireCounters::default(),
        }
    }

    pub fn profile(&self) -> Profile {
        self.sm.profile
    }

    fn disconnected(&self, reason: impl Into<String>) -> RobotError {
        RobotError::Disconnected {
            endpoint: self.endpoint(),
            reason: reason.into(),
        }
    }

    async fn open_sockets(&mut self) -> Result<(), std::io::Error> {
        let connect = |address: String| async move {
            let stream = TcpStream::connect(address.as_str()).await?;
            stream.set_nodelay(true)?;
            Ok::<_, std::io::Error>(stream)
        };
        let timed_out = || std::io::Error::new(std::io::ErrorKind::TimedOut, "connect timed out");
        let motion = timeout(
            self.timeouts.connect,
            connect(self.sm.motion_address.clone()),
        )
        .await
        .map_err(|_| timed_out())??;
        let state = timeout(
            self.timeouts.connect,
            connect(self.sm.state_address.clone()),
        )
        .await
        .map_err(|_| timed_out())??;
        let link = StateLink::spawn(state, self.sm.format);
        let mut rx = link.rx.clone();
        let first_state_within = self.sm.state_timeout + self.sm.profile.stream_start_delay();
        let first = timeout(
            first_state_within,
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
                        first_state_within.as_millis()
                    ),
                ))
            }
        }
        self.motion = Some(Framed::new(motion, FrameCodec::new(self.sm.format)));
        self.state = Some(link);
        self.awaiting_late_reply = None;
        Ok(())
    }

    /// The latest joints (radians) and STATUS, if the stream is alive and recent.
    fn fresh(&self) -> Result<([f64; MAX_JOINTS], Status), RobotError> {
        let Some(link) = &self.state else {
            return Err(self.disconnected("not connected"));
        };
        let s = link.snapshot();
        if let Some(why) = s.ended {
            return Err(self.disconnected(why));
        }
        let stale = s
            .last_message_at
            .is_none_or(|t| t.elapsed() > self.sm.state_timeout);
        match (s.joints_rad, s.status) {
            (Some(j), Some(st)) if !stale => Ok((j, st)),
            _ => Err(self.disconnected(format!(
                "no state message within {} ms (the servers stream at about 10 Hz)",
                self.sm.state_timeout.as_millis()
            ))),
        }
    }

    fn joints_deg(&self, joints_rad: &[f64; MAX_JOINTS]) -> Vec<f64> {
        joints_rad[..self.axes.min(MAX_JOINTS)]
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

    /// What in `status` forbids motion beyond the [`ControllerState`].
    fn blocked(&self, status: &Status) -> Option<NotReady> {
        // MotoROS reports motion_possible only once its INIT_ROS job runs, i.e. after
        // START_TRAJ_MODE (`Controller.c` Ros_Controller_IsMotionReady needs
        // bRobotJobReady), so for Motoman it is asked with CHECK_MOTION_READY instead.
        (status.motion_possible == TriState::Off && self.sm.profile != Profile::Motoman)
            .then_some(NotReady::MotionNotPossible(0))
            .or(
                (self.sm.profile.needs_auto_mode() && status.mode != RobotMode::Auto)
                    .then_some(NotReady::NotAuto),
            )
    }

    fn reading(&self, joints_rad: &[f64; MAX_JOINTS], status: &Status) -> Reading {
        Reading {
            state: Self::controller_state(status),
            joints_deg: self.joints_deg(joints_rad),
            blocked: self.blocked(status),
        }
    }
}

impl RobotWire for SimpleMessageWire {
    fn protocol(&self) -> &'static str {
        "simple-message"
    }

    fn endpoint(&self) -> String {
        format!(
            "simple-message://{} (state {})",
            self.sm.motion_address, self.sm.state_address
        )
    }

    fn capabilities(&self) -> Capabilities {
        let p = self.sm.profile;
        Capabilities {
            stop_acknowledged: true,
            move_reply_before_motion: p == Profile::Fanuc,
            busy_resend: p == Profile::Motoman,
            sequenced_replies: p.echoes_sequence(),
            stops_on_link_loss: p.stops_on_link_loss(),
            state_streamed: true,
        }
    }

    fn check_limits(&self, limits: &MotionLimits) -> Result<(), SetupError> {
        if limits.axis_count() > MAX_JOINTS {
            return Err(LimitError::LimitsShape {
                min: limits.axis_count(),
                max: limits.axis_count(),
            }
            .into());
        }
        if let Some(register) = self.sm.speed_register_pct {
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
        Ok(())
    }

    fn is_connected(&self) -> bool {
        self.motion.is_some() && self.state.is_some()
    }

    async fn connect(&mut self) -> Result<Identity, RobotError> {
        match self.open_sockets().await {
            Ok(()) => Ok(self.identity()),
            Err(source) => {
                self.disconnect();
                Err(RobotError::Connect {
                    endpoint: self.endpoint(),
                    attempts: 1,
                    source,
                })
            }
        }
    }

    fn disconnect(&mut self) {
        self.motion = None;
        self.state = None;
        self.awaiting_late_reply = None;
    }

    async fn identify(&mut self) -> Result<Identity, RobotError> {
        self.read().await?;
        Ok(self.identity())
    }

    /// Waits for a STATUS newer than the call (the state "now", not the last one heard, which
    /// can be a stream period old: an e-stop just cleared must read as cleared).
    async fn read(&mut self) -> Result<Reading, RobotError> {
        if let Some(link) = &self.state {
            let mut rx = link.rx.clone();
            let seen = rx.borrow().status_count;
            let _ = timeout(
                self.sm.state_timeout,
                rx.wait_for(|s| s.status_count > seen || s.ended.is_some()),
            )
            .await;
        }
        let (joints, status) = self.fresh()?;
        Ok(self.reading(&joints, &status))
    }

    fn as_sent(&self, target: &MoveTarget) -> MoveTarget {
        MoveTarget {
            joints_deg: self
                .target_rad(target)
                .iter()
                .map(|r| r.to_degrees())
                .collect(),
            speed_pct: target.speed_pct,
        }
    }

    async fn send_move(
        &mut self,
        target: &MoveTarget,
        from: &Reading,
        give_up: Instant,
    ) -> Result<(), MoveError> {
        self.move_profile(target, from, give_up).await
    }

    async fn send_stop(&mut self) -> Result<(), RobotError> {
        self.stop_profile().await
    }

    async fn watch(&mut self) -> Result<(), RobotError> {
        if let Some(why) = self.state.as_ref().and_then(|l| l.snapshot().ended) {
            return Err(self.disconnected(format!("state socket: {why}")));
        }
        self.watch_motion_socket()
    }

    async fn after_settled(&mut self) {
        if self.sm.profile == Profile::Motoman {
            // Leave trajectory mode between moves (MotoROS STOP_TRAJ_MODE ends the INIT_ROS
            // job's streaming); failure here does not undo the arrival.
            if let Err(e) = self
                .moto_command(
                    "STOP_TRAJ_MODE",
                    super::message::moto_command::STOP_TRAJ_MODE,
                )
                .await
            {
                tracing::warn!("STOP_TRAJ_MODE after the move: {e}");
            }
        }
    }

    fn fault_name(&self, code: u32) -> Option<&'static str> {
        match self.sm.profile {
            Profile::Motoman => moto_not_ready_name(code),
            _ => None,
        }
    }

    fn counters(&self) -> WireCounters {
        self.counters
    }
}

impl SimpleMessageWire {
    fn identity(&self) -> Identity {
        Identity {
            protocol_version: PROTOCOL_VERSION,
            axis_count: self.axes,
            controller_name: format!("simple-message-{}", self.sm.profile.name()),
        }
    }
}

/// MotoROS `SmNotReadySubcode` names (`motoman_driver/MotoPlus/SimpleMessage.h`,
/// ROS_RESULT_NOT_READY_*), for the subcodes the link reports as faults.
pub fn moto_not_ready_name(code: u32) -> Option<&'static str> {
    Some(match code {
        5000 => "not ready, unspecified",
        5001 => "alarm",
        5002 => "error",
        5003 => "emergency stop",
        5004 => "not in PLAY mode",
        5005 => "not in REMOTE mode",
        5006 => "servo off",
        5007 => "hold",
        5008 => "INIT_ROS job not started",
        5009 => "waiting for ROS",
        5010 => "SkillSend",
        5011 => "PFL active",
        5012 => "increment move error",
        _ => return None,
    })
}

/// A MotoROS subcode as the fault it is.
pub(super) fn moto_fault(subcode: i32) -> NotReady {
    let code = u32::try_from(subcode).unwrap_or(0);
    NotReady::Fault(Fault {
        code,
        name: moto_not_ready_name(code),
    })
}
