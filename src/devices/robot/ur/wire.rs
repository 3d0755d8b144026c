//! [`UrWire`]: a Universal Robots controller as a [`RobotWire`], with nothing installed on the
//! robot; [`UrClient`] is that wire behind the guard.
//!
//! What this wire owns (limits, readiness, settling, STOP policy and backoff are the guard's):
//! - State (`wire/rtde_session.rs`): one RTDE session (`host:rtde_port`) negotiates protocol
//!   version 2, reads the controller version, sets up the output recipe of
//!   [`OUTPUT_VARIABLES`](super::state::OUTPUT_VARIABLES) at `frequency_hz` and starts the
//!   stream; a reader task keeps the newest package. A reading waits for a
//!   package that arrived after the read began (at most `request_timeout`), so a silent stream
//!   is a timeout, never stale data.
//! - Moves: one `def scpcal_move(): movej(...) end` program per move on a fresh connection to
//!   the secondary interface (`host:script_port`). The secondary interface acknowledges
//!   nothing, so "accepted" means RTDE showed the program running (or the controller's target
//!   moving) within `accept_timeout_ms`; otherwise the move is unconfirmed. Speed and
//!   acceleration are `speed_pct` of the configured maxima.
//! - Stop: `def scpcal_stop(): stopj(a) end` at the configured maximum acceleration. It
//!   replaces whatever program runs (the controller aborts the running program when a new one
//!   arrives) and decelerates the joints; it is written, never acknowledged.
//! - Faults: a safety mode other than normal, reduced or an emergency stop is fault
//!   `1000 + mode`, named in words ([`safety_mode_name`], the RTDE guide's `SafetyMode` list).
//!
//! Declared ([`Capabilities`]): STOP only written, acceptance seen running (not a reply),
//! no re-send, no sequence numbers, motion goes on without the links, state streamed.

use super::config::UrLinkConfig;
use super::rtde::UrcontrolVersion;
use super::script::{as_written, move_program, stop_program, JointMove, RATE_DECIMALS};
use super::state::{UrState, SAFETY_FAULT_BASE};
use crate::devices::robot::error::RobotError;
use crate::devices::robot::guard::{
    Capabilities, Guarded, MoveError, Reading, RobotWire, WireCounters, WireTimeouts,
};
use crate::devices::robot::limits::{LimitError, MotionLimits, MoveTarget};
use crate::devices::robot::message::Identity;
use crate::devices::robot::seam::SetupError;
use crate::devices::robot::settings::ClientSettings;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::time::{timeout, Instant};

mod rtde_session;
use rtde_session::Session;

/// A UR arm has six joints.
pub const UR_AXES: usize = 6;
/// The highest RTDE rate a CB3 controller (major version 3) serves.
pub const CB3_MAX_FREQUENCY_HZ: f64 = 125.0;

/// The UR link behind the guard.
pub type UrClient = Guarded<UrWire>;

impl UrClient {
    /// `config` must be valid ([`UrLinkConfig::validate`]).
    pub fn new(
        config: UrLinkConfig,
        settings: ClientSettings,
        limits: MotionLimits,
    ) -> Result<Self, SetupError> {
        let wire = UrWire::new(config, WireTimeouts::of(&settings));
        Guarded::with_wire(wire, settings, limits)
    }
}

/// The UR protocol: one RTDE session, one secondary-interface connection per program.
pub struct UrWire {
    config: UrLinkConfig,
    timeouts: WireTimeouts,
    session: Option<Session>,
    identity: Option<Identity>,
    version: Option<UrcontrolVersion>,
    /// Highest package number seen; numbering goes on across sessions.
    last_seq: u64,
    /// The newest package a reading returned (the acceptance of a move is judged against it).
    last_state: Option<(u64, Arc<UrState>)>,
    counters: WireCounters,
    rejected: Arc<AtomicU64>,
}

impl UrWire {
    pub fn new(config: UrLinkConfig, timeouts: WireTimeouts) -> Self {
        UrWire {
            config,
            timeouts,
            session: None,
            identity: None,
            version: None,
            last_seq: 0,
            last_state: None,
            counters: WireCounters::default(),
            rejected: Arc::new(AtomicU64::new(0)),
        }
    }

    /// The controller version from the last handshake.
    pub fn controller_version(&self) -> Option<UrcontrolVersion> {
        self.version
    }

    fn disconnected(&self, reason: impl Into<String>) -> RobotError {
        RobotError::Disconnected {
            endpoint: self.endpoint(),
            reason: reason.into(),
        }
    }

    fn timeout_ms(&self) -> u64 {
        self.timeouts.request.as_millis() as u64
    }

    /// The `movej` a target asks for: `speed_pct` of the configured speed and acceleration,
    /// as the program text writes it. The speed is never written above the one asked for:
    /// the guard holds the cap on [`RobotWire::as_sent`], and a rate rounded up to the text's
    /// decimals would pass it by up to half a unit of the last one.
    pub fn joint_move(&self, target: &MoveTarget) -> JointMove {
        let fraction = target.speed_pct / 100.0;
        let mut m = JointMove {
            q_rad: target.joints_deg.iter().map(|q| q.to_radians()).collect(),
            v_rad_s: (fraction * self.config.max_joint_speed_deg_s).to_radians(),
            a_rad_s2: (fraction * self.config.max_joint_accel_deg_s2).to_radians(),
        }
        .as_written();
        let unit = 10f64.powi(-(RATE_DECIMALS as i32));
        while m.v_rad_s > 0.0 && self.speed_pct_of(m.v_rad_s) > target.speed_pct {
            m.v_rad_s = as_written(m.v_rad_s - unit, RATE_DECIMALS).max(0.0);
        }
        m
    }

    /// A `movej` speed as a percentage of the configured joint speed.
    fn speed_pct_of(&self, v_rad_s: f64) -> f64 {
        v_rad_s.to_degrees() / self.config.max_joint_speed_deg_s * 100.0
    }

    /// Opens the secondary interface and writes one program. `Ok` means written, nothing more.
    async fn send_program(&mut self, program: &str) -> Result<TcpStream, RobotError> {
        let address = self.config.script_address();
        let mut stream = match timeout(self.timeouts.connect, TcpStream::connect(&address)).await {
            Ok(Ok(s)) => s,
            Ok(Err(source)) => return Err(self.connect_error(source)),
            Err(_) => {
                return Err(self.connect_error(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    "connect to the secondary interface timed out",
                )))
            }
        };
        let _ = stream.set_nodelay(true);
        self.counters.requests += 1;
        let written = timeout(self.timeouts.request, async {
            stream.write_all(program.as_bytes()).await?;
            stream.flush().await
        })
        .await;
        match written {
            Ok(Ok(())) => Ok(stream),
            Ok(Err(e)) => Err(self.disconnected(format!("writing the program failed: {e}"))),
            Err(_) => Err(RobotError::Timeout {
                verb: "program write",
                timeout_ms: self.timeout_ms(),
                attempts: 1,
            }),
        }
    }

    /// Waits until a package after `seq_before` shows the program running or the controller's
    /// target position changed (a short move can start and end between two packages).
    async fn await_acceptance(
        &mut self,
        seq_before: u64,
        before: &UrState,
    ) -> Result<(), RobotError> {
        let accept = Duration::from_millis(self.config.accept_timeout_ms);
        let deadline = Instant::now() + accept;
        let mut after = seq_before;
        let mut packages = 0;
        loop {
            match self.package_after(after, deadline).await {
                Ok((seq, state)) => {
                    packages += 1;
                    let target_moved = state
                        .target_q_rad
                        .iter()
                        .zip(&before.target_q_rad)
                        .any(|(a, b)| (a - b).abs() > 1e-6);
                    if state.program_running() || target_moved {
                        return Ok(());
                    }
                    after = seq;
                }
                // Silence, not a refusal: say so.
                Err(e @ RobotError::Timeout { .. }) if packages == 0 => return Err(e),
                Err(RobotError::Timeout { .. }) if Instant::now() >= deadline => {
                    return Err(RobotError::Handshake {
                        step: "movej",
                        detail: format!(
                            "the program was not seen running within {} ms (remote control off, a safety stop, or the script refused)",
                            accept.as_millis()
                        ),
                    })
                }
                Err(e) => return Err(e),
            }
        }
    }
}

impl RobotWire for UrWire {
    fn protocol(&self) -> &'static str {
        "ur"
    }

    fn endpoint(&self) -> String {
        format!(
            "ur://{} (rtde {}, script {})",
            self.config.host, self.config.rtde_port, self.config.script_port
        )
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            // The secondary interface answers nothing (`protocol/ur.md`, "STOP").
            stop_acknowledged: false,
            // Accepted means seen running on RTDE, not a reply.
            move_reply_before_motion: false,
            busy_resend: false,
            sequenced_replies: false,
            // A program keeps running when the client's sockets close.
            stops_on_link_loss: false,
            state_streamed: true,
        }
    }

    fn check_limits(&self, limits: &MotionLimits) -> Result<(), SetupError> {
        if limits.axis_count() != UR_AXES {
            return Err(LimitError::LimitsShape {
                min: limits.joint_min_deg.len(),
                max: limits.joint_max_deg.len(),
            }
            .into());
        }
        Ok(())
    }

    fn is_connected(&self) -> bool {
        self.session.is_some()
    }

    async fn connect(&mut self) -> Result<Identity, RobotError> {
        let session = self.open_session().await?;
        self.session = Some(session);
        self.identity
            .clone()
            .ok_or_else(|| self.disconnected("no handshake"))
    }

    fn disconnect(&mut self) {
        self.session = None;
    }

    async fn identify(&mut self) -> Result<Identity, RobotError> {
        self.read().await?;
        self.identity
            .clone()
            .ok_or_else(|| self.disconnected("no handshake"))
    }

    async fn read(&mut self) -> Result<Reading, RobotError> {
        let deadline = Instant::now() + self.timeouts.request;
        let (seq, state) = self.package_after(self.last_seq, deadline).await?;
        self.last_state = Some((seq, state.clone()));
        Ok(Reading {
            state: state.controller_state(self.config.standstill_deg_s),
            joints_deg: state.actual_q_deg(),
            blocked: None,
        })
    }

    fn as_sent(&self, target: &MoveTarget) -> MoveTarget {
        let m = self.joint_move(target);
        MoveTarget {
            joints_deg: m.q_rad.iter().map(|q| q.to_degrees()).collect(),
            // The speed the controller reads (0 when the text rounds it away: refused).
            speed_pct: if target.speed_pct.is_nan() {
                target.speed_pct
            } else {
                self.speed_pct_of(m.v_rad_s)
            },
        }
    }

    async fn send_move(
        &mut self,
        target: &MoveTarget,
        _from: &Reading,
        _give_up: Instant,
    ) -> Result<(), MoveError> {
        let Some((seq_before, before)) = self.last_state.clone() else {
            return Err(MoveError::NotSent(
                self.disconnected("no state read before the move"),
            ));
        };
        let program = move_program(&self.joint_move(target));
        let script = match self.send_program(&program).await {
            Ok(stream) => stream,
            // Not connected: nothing was written.
            Err(e @ RobotError::Connect { .. }) => return Err(MoveError::NotSent(e)),
            Err(cause) => return Err(MoveError::Unconfirmed(cause)),
        };
        let accepted = self.await_acceptance(seq_before, &before).await;
        // Kept open until now: a controller may read the program after the client is gone,
        // but nothing is gained by closing before the program was seen.
        drop(script);
        accepted.map_err(MoveError::Unconfirmed)
    }

    async fn send_stop(&mut self) -> Result<(), RobotError> {
        let program = stop_program(self.config.max_joint_accel_deg_s2.to_radians());
        self.send_program(&program).await.map(drop)
    }

    fn fault_name(&self, code: u32) -> Option<&'static str> {
        code.checked_sub(SAFETY_FAULT_BASE)
            .and_then(|mode| i32::try_from(mode).ok())
            .and_then(safety_mode_name)
    }

    fn counters(&self) -> WireCounters {
        WireCounters {
            frames_rejected: self.rejected.load(Ordering::Relaxed),
            ..self.counters
        }
    }
}

/// A `SafetyMode` in words (the RTDE guide's list, `safety_mode` output: 1 normal ... 13
/// three-position enabling stop).
pub fn safety_mode_name(mode: i32) -> Option<&'static str> {
    Some(match mode {
        1 => "normal",
        2 => "reduced",
        3 => "protective stop",
        4 => "recovery",
        5 => "safeguard stop",
        6 => "system emergency stop",
        7 => "robot emergency stop",
        8 => "violation",
        9 => "safety fault",
        10 => "validate joint id",
        11 => "undefined safety mode",
        12 => "automatic mode safeguard stop",
        13 => "system three-position enabling stop",
        _ => return None,
    })
}
