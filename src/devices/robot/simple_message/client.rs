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
//!
//! This file holds the client, its sockets and its reading of the state stream; the motion
//! socket's requests are in [`requests`], moves and STOP in [`motion`], completion in
//! [`settle`].

mod motion;
mod requests;
mod settle;

use super::config::{SimpleMessageLink, SimpleMessageSettings};
use super::frame::{FrameCodec, MAX_JOINTS};
use super::message::{RobotMode, Status, TriState};
use super::profile::Profile;
use super::state::StateLink;
use crate::devices::robot::client::SetupError;
use crate::devices::robot::config::{ClientSettings, ConfigError, LinkConfig, RobotLinkConfig};
use crate::devices::robot::error::{NotReady, RobotError};
use crate::devices::robot::limits::{LimitError, MotionLimits};
use crate::devices::robot::message::{ControllerMode, ControllerState, Identity, PROTOCOL_VERSION};

use tokio::net::TcpStream;
use tokio::time::{sleep, timeout};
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
}

crate::devices::robot::robot_controller_by_inherent_methods!(SimpleMessageClient);
