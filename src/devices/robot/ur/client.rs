//! [`UrClient`]: a Universal Robots controller behind the [`RobotController`] seam, with
//! nothing installed on the robot.
//!
//! - State: one RTDE session (`host:rtde_port`) negotiates protocol version 2, reads the
//!   controller version, sets up the output recipe of [`OUTPUT_VARIABLES`] at `frequency_hz`
//!   and starts the stream; a reader task keeps the newest package. Every read waits for a
//!   package that arrived after the read began (at most `request_timeout`), so a silent stream
//!   is a timeout, never stale data; the session is then dropped and reopened (spaced by the
//!   backoff), and a read is repeated `read_retries` times.
//! - Moves: one `def scpcal_move(): movej(...) end` program per move on a fresh connection to
//!   the secondary interface (`host:script_port`). The secondary interface acknowledges
//!   nothing, so "accepted" means RTDE showed the program running (or the controller's target
//!   moving) within `accept_timeout_ms`; otherwise the move is reported unconfirmed and never
//!   sent again. Speed and acceleration are `speed_pct` of the configured maxima.
//! - Completion: on `consecutive_reads` packages in a row, no program active, every joint
//!   within tolerance, every joint slower than `standstill_deg_s`. Past the deadline, or on
//!   e-stop, protective stop or another safety stop, `stopj` is sent and the failure reported.
//! - Stop: `def scpcal_stop(): stopj(a) end` at the configured maximum acceleration. It
//!   replaces whatever program runs (the controller aborts the running program when a new one
//!   arrives) and decelerates the joints; the secondary interface does not acknowledge it.

use super::recipe::Recipe;
use super::rtde::{kind, ClientPackage, ControllerPackage, RtdeCodec, UrcontrolVersion};
use super::script::{move_program, stop_program, JointMove};
use super::state::{UrState, OUTPUT_VARIABLES};
use crate::devices::robot::client::{SettleReport, SetupError};
use crate::devices::robot::config::{ClientSettings, ConfigError, RobotLinkConfig, UrLinkConfig};
use crate::devices::robot::error::{NotReady, RobotError, StopOutcome};
use crate::devices::robot::limits::{LimitError, MotionLimits, MoveTarget};
use crate::devices::robot::message::{ControllerState, Identity};
use crate::devices::robot::settle::Settling;
use crate::devices::robot::LinkConfig;
use futures::{SinkExt, StreamExt};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::{sleep, timeout, timeout_at, Instant};
use tokio_util::codec::Framed;

/// A UR arm has six joints.
pub const UR_AXES: usize = 6;
/// The highest RTDE rate a CB3 controller (major version 3) serves.
pub const CB3_MAX_FREQUENCY_HZ: f64 = 125.0;

/// Counters for what the link went through; they only grow.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UrLinkStats {
    /// RTDE sessions opened (handshake started).
    pub connects: u64,
    pub connect_failures: u64,
    /// Sessions dropped (lost stream, silence).
    pub disconnects: u64,
    /// Reads that saw no fresh package in time.
    pub timeouts: u64,
    pub retries: u64,
    /// Programs written to the secondary interface (moves and stops).
    pub programs_sent: u64,
    /// Packages received and dropped (bad size, wrong recipe, unknown type).
    pub packages_rejected: u64,
}

/// What the reader task publishes.
#[derive(Debug, Clone)]
enum Feed {
    Waiting,
    State { seq: u64, state: Arc<UrState> },
    Lost(String),
}

/// One open RTDE session; the reader task ends with it.
struct Session {
    feed: watch::Receiver<Feed>,
    reader: JoinHandle<()>,
}

impl Drop for Session {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

/// The UR link; does not connect until the first request.
pub struct UrClient {
    config: UrLinkConfig,
    settings: ClientSettings,
    limits: MotionLimits,
    session: Option<Session>,
    identity: Option<Identity>,
    version: Option<UrcontrolVersion>,
    /// Highest package number seen; numbering goes on across sessions.
    last_seq: u64,
    stats: UrLinkStats,
    rejected: Arc<AtomicU64>,
}

impl UrClient {
    /// The client for a `kind = "ur"` link; other kinds are refused.
    pub fn from_config(config: &RobotLinkConfig, limits: MotionLimits) -> Result<Self, SetupError> {
        let settings = config.validate()?;
        let LinkConfig::Ur(ur) = &config.link else {
            return Err(SetupError::Config(ConfigError::Invalid {
                field: "link.kind",
                reason: "the UR client needs kind = \"ur\"".into(),
            }));
        };
        Ok(UrClient::new(ur.clone(), settings, limits)?)
    }

    /// `config` must be valid ([`UrLinkConfig::validate`]).
    pub fn new(
        config: UrLinkConfig,
        settings: ClientSettings,
        limits: MotionLimits,
    ) -> Result<Self, LimitError> {
        limits.validate()?;
        if limits.axis_count() != UR_AXES {
            return Err(LimitError::LimitsShape {
                min: limits.joint_min_deg.len(),
                max: limits.joint_max_deg.len(),
            });
        }
        Ok(UrClient {
            config,
            settings,
            limits,
            session: None,
            identity: None,
            version: None,
            last_seq: 0,
            stats: UrLinkStats::default(),
            rejected: Arc::new(AtomicU64::new(0)),
        })
    }

    pub fn stats(&self) -> UrLinkStats {
        UrLinkStats {
            packages_rejected: self.rejected.load(Ordering::Relaxed),
            ..self.stats.clone()
        }
    }

    /// The controller version from the last handshake.
    pub fn controller_version(&self) -> Option<UrcontrolVersion> {
        self.version
    }

    pub fn is_connected(&self) -> bool {
        self.session.is_some()
    }

    pub fn endpoint(&self) -> String {
        format!(
            "ur://{} (rtde {}, script {})",
            self.config.host, self.config.rtde_port, self.config.script_port
        )
    }

    /// Closes the RTDE session; the next request reopens it.
    pub fn disconnect(&mut self) {
        self.session = None;
    }

    fn drop_session(&mut self, why: &str) {
        if self.session.take().is_some() {
            self.stats.disconnects += 1;
            tracing::warn!(endpoint = %self.endpoint(), "RTDE session dropped: {why}");
        }
    }

    fn disconnected(&self, reason: impl Into<String>) -> RobotError {
        RobotError::Disconnected {
            endpoint: self.endpoint(),
            reason: reason.into(),
        }
    }

    fn timeout_ms(&self) -> u64 {
        self.settings.request_timeout.as_millis() as u64
    }

    /// Opens the session if needed, up to `max_attempts` tries spaced by the backoff.
    async fn ensure_connected(&mut self, max_attempts: u32) -> Result<(), RobotError> {
        if self.session.is_some() {
            return Ok(());
        }
        let mut attempt = 0;
        loop {
            attempt += 1;
            self.stats.connects += 1;
            let failure = match self.open_session().await {
                Ok(session) => {
                    self.session = Some(session);
                    return Ok(());
                }
                Err(e @ (RobotError::Handshake { .. } | RobotError::AxisCount { .. })) => {
                    self.stats.connect_failures += 1;
                    return Err(e);
                }
                Err(RobotError::Connect { source, .. }) => RobotError::Connect {
                    endpoint: self.endpoint(),
                    attempts: attempt,
                    source,
                },
                Err(e) => e,
            };
            self.stats.connect_failures += 1;
            if attempt >= max_attempts {
                return Err(failure);
            }
            sleep(self.settings.backoff.delay_after(attempt)).await;
        }
    }

    /// Connects, negotiates and starts the stream.
    async fn open_session(&mut self) -> Result<Session, RobotError> {
        let address = self.config.rtde_address();
        let stream =
            match timeout(self.settings.connect_timeout, TcpStream::connect(&address)).await {
                Ok(Ok(stream)) => stream,
                Ok(Err(source)) => return Err(self.connect_error(source)),
                Err(_) => {
                    return Err(self.connect_error(std::io::Error::new(
                        std::io::ErrorKind::TimedOut,
                        "connect timed out",
                    )))
                }
            };
        let _ = stream.set_nodelay(true);
        let mut framed = Framed::new(stream, RtdeCodec);
        let step = |step: &'static str, detail: String| RobotError::Handshake { step, detail };

        match self
            .ask(
                &mut framed,
                ClientPackage::RequestProtocolVersion(2),
                "RTDE protocol version",
            )
            .await?
        {
            ControllerPackage::ProtocolVersionAccepted(true) => {}
            _ => {
                return Err(step(
                    "RTDE protocol version",
                    "refused RTDE protocol version 2 (needs PolyScope 3.4 or 5.0 and later)".into(),
                ))
            }
        }
        let version = match self
            .ask(
                &mut framed,
                ClientPackage::GetUrcontrolVersion,
                "RTDE controller version",
            )
            .await?
        {
            ControllerPackage::UrcontrolVersion(v) => v,
            other => {
                return Err(step(
                    "RTDE controller version",
                    format!("unexpected {other:?}"),
                ))
            }
        };
        if version.major < 5 && self.config.frequency_hz > CB3_MAX_FREQUENCY_HZ {
            return Err(step(
                "RTDE output setup",
                format!(
                    "a CB3 controller ({}.{}) serves at most {CB3_MAX_FREQUENCY_HZ} Hz, link.frequency_hz is {}",
                    version.major, version.minor, self.config.frequency_hz
                ),
            ));
        }
        let variables: Vec<String> = OUTPUT_VARIABLES.iter().map(|v| v.to_string()).collect();
        let setup = ClientPackage::SetupOutputs {
            frequency_hz: self.config.frequency_hz,
            variables: variables.clone(),
        };
        let recipe = match self.ask(&mut framed, setup, "RTDE output setup").await? {
            ControllerPackage::SetupOutputs { recipe_id, types } => {
                Recipe::from_setup_reply(&variables, recipe_id, &types)
                    .map_err(|e| step("RTDE output setup", e.to_string()))?
            }
            other => return Err(step("RTDE output setup", format!("unexpected {other:?}"))),
        };
        if recipe.fields != UrState::recipe(recipe.id).fields {
            return Err(step(
                "RTDE output setup",
                format!("unexpected variable types {:?}", recipe.fields),
            ));
        }
        match self
            .ask(&mut framed, ClientPackage::Start, "RTDE start")
            .await?
        {
            ControllerPackage::Started(true) => {}
            _ => {
                return Err(step(
                    "RTDE start",
                    "the controller refused to start the stream".into(),
                ))
            }
        }
        let identity = Identity {
            protocol_version: 2,
            axis_count: UR_AXES,
            controller_name: format!(
                "UR-{}.{}.{}.{}",
                version.major, version.minor, version.bugfix, version.build
            ),
        };
        if self
            .identity
            .as_ref()
            .is_some_and(|previous| previous != &identity)
        {
            tracing::warn!(?identity, "UR controller version changed across reconnect");
        }
        self.identity = Some(identity);
        self.version = Some(version);
        let (tx, feed) = watch::channel(Feed::Waiting);
        let reader = tokio::spawn(read_feed(
            framed,
            recipe,
            tx,
            self.last_seq,
            self.rejected.clone(),
        ));
        Ok(Session { feed, reader })
    }

    fn connect_error(&self, source: std::io::Error) -> RobotError {
        RobotError::Connect {
            endpoint: self.endpoint(),
            attempts: 1,
            source,
        }
    }

    /// Sends one control package and waits for the reply of the same type (text messages in
    /// between are logged, anything else skipped).
    async fn ask(
        &mut self,
        framed: &mut Framed<TcpStream, RtdeCodec>,
        request: ClientPackage,
        what: &'static str,
    ) -> Result<ControllerPackage, RobotError> {
        let raw = request.encode().map_err(|e| RobotError::Handshake {
            step: what,
            detail: e.to_string(),
        })?;
        let expected = raw.kind;
        let deadline = Instant::now() + self.settings.request_timeout;
        let timed_out = || RobotError::Timeout {
            verb: what,
            timeout_ms: self.settings.request_timeout.as_millis() as u64,
            attempts: 1,
        };
        match timeout_at(deadline, framed.send(raw)).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.disconnected(format!("write failed: {e}"))),
            Err(_) => return Err(timed_out()),
        }
        loop {
            let raw = match timeout_at(deadline, framed.next()).await {
                Err(_) => return Err(timed_out()),
                Ok(None) => return Err(self.disconnected("connection closed during the handshake")),
                Ok(Some(Err(e))) => return Err(self.disconnected(format!("read failed: {e}"))),
                Ok(Some(Ok(raw))) => raw,
            };
            match ControllerPackage::decode(&raw) {
                Ok(reply) if raw.kind == expected => return Ok(reply),
                Ok(ControllerPackage::Text {
                    message,
                    source,
                    level,
                }) => {
                    tracing::info!(%source, level, "UR controller says: {message}");
                }
                Ok(_) => {}
                Err(e) if raw.kind == expected => {
                    return Err(RobotError::Handshake {
                        step: what,
                        detail: e.to_string(),
                    })
                }
                Err(e) => {
                    self.rejected.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(error = %e, "RTDE package dropped");
                }
            }
        }
    }

    /// The first package numbered above `after`, waiting at most until `deadline`.
    async fn package_after(
        &mut self,
        after: u64,
        deadline: Instant,
    ) -> Result<(u64, Arc<UrState>), RobotError> {
        let Some(session) = self.session.as_mut() else {
            return Err(self.disconnected("not connected"));
        };
        loop {
            let feed = session.feed.borrow_and_update().clone();
            match feed {
                Feed::State { seq, state } if seq > after => {
                    self.last_seq = self.last_seq.max(seq);
                    return Ok((seq, state));
                }
                Feed::Lost(reason) => {
                    self.drop_session(&reason);
                    return Err(self.disconnected(reason));
                }
                _ => {}
            }
            match timeout_at(deadline, session.feed.changed()).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => {
                    self.drop_session("reader ended");
                    return Err(self.disconnected("the RTDE reader ended"));
                }
                Err(_) => {
                    self.stats.timeouts += 1;
                    let ms = self.timeout_ms();
                    self.drop_session("no data package in time");
                    return Err(RobotError::Timeout {
                        verb: "RTDE data",
                        timeout_ms: ms,
                        attempts: 1,
                    });
                }
            }
        }
    }

    /// A package newer than the call, repeated over a reconnect on silence or link loss.
    async fn fresh_state(&mut self) -> Result<(u64, Arc<UrState>), RobotError> {
        let attempts = 1 + self.settings.read_retries;
        let mut attempt = 0;
        loop {
            attempt += 1;
            self.ensure_connected(self.settings.backoff.max_attempts())
                .await?;
            let after = self.last_seq;
            let deadline = Instant::now() + self.settings.request_timeout;
            match self.package_after(after, deadline).await {
                Ok(found) => return Ok(found),
                Err(e @ (RobotError::Timeout { .. } | RobotError::Disconnected { .. }))
                    if attempt < attempts =>
                {
                    tracing::info!(error = %e, attempt, "UR link: reading the state again");
                    self.stats.retries += 1;
                }
                Err(RobotError::Timeout {
                    verb, timeout_ms, ..
                }) => {
                    return Err(RobotError::Timeout {
                        verb,
                        timeout_ms,
                        attempts: attempt,
                    })
                }
                Err(e) => return Err(e),
            }
        }
    }

    pub async fn identify(&mut self) -> Result<Identity, RobotError> {
        self.fresh_state().await?;
        self.identity
            .clone()
            .ok_or_else(|| self.disconnected("no handshake"))
    }

    pub async fn state(&mut self) -> Result<ControllerState, RobotError> {
        let (_, s) = self.fresh_state().await?;
        Ok(s.controller_state(self.config.standstill_deg_s))
    }

    pub async fn read_joints(&mut self) -> Result<Vec<f64>, RobotError> {
        let (_, s) = self.fresh_state().await?;
        Ok(s.actual_q_deg())
    }

    /// The `movej` a target asks for: `speed_pct` of the configured speed and acceleration.
    pub fn joint_move(&self, target: &MoveTarget) -> JointMove {
        let fraction = target.speed_pct / 100.0;
        JointMove {
            q_rad: target.joints_deg.iter().map(|q| q.to_radians()).collect(),
            v_rad_s: (fraction * self.config.max_joint_speed_deg_s).to_radians(),
            a_rad_s2: (fraction * self.config.max_joint_accel_deg_s2).to_radians(),
        }
        .as_written()
    }

    /// Opens the secondary interface and writes one program. `Ok` means written, nothing more.
    async fn send_program(&mut self, program: &str) -> Result<TcpStream, RobotError> {
        let address = self.config.script_address();
        let mut stream =
            match timeout(self.settings.connect_timeout, TcpStream::connect(&address)).await {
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
        self.stats.programs_sent += 1;
        let written = timeout(self.settings.request_timeout, async {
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

    /// Checks limits (no I/O) on the target and on the target as the program text rounds it,
    /// then the controller state, then sends the move program once and waits for RTDE to show
    /// it running.
    pub async fn move_to(&mut self, target: &MoveTarget) -> Result<(), RobotError> {
        self.limits.check(target)?;
        let joint_move = self.joint_move(target);
        self.limits.check(&MoveTarget {
            joints_deg: joint_move.q_rad.iter().map(|q| q.to_degrees()).collect(),
            speed_pct: target.speed_pct,
        })?;
        let (seq_before, before) = self.fresh_state().await?;
        if let Some(reason) = NotReady::of(&before.controller_state(self.config.standstill_deg_s)) {
            return Err(RobotError::NotReady(reason));
        }
        let program = move_program(&joint_move);
        let script = match self.send_program(&program).await {
            Ok(stream) => stream,
            // Not connected: nothing was written.
            Err(e @ RobotError::Connect { .. }) => return Err(e),
            Err(cause) => {
                return Err(RobotError::MoveUnconfirmed {
                    cause: Box::new(cause),
                })
            }
        };
        let accepted = self.await_acceptance(seq_before, &before).await;
        // Kept open until now: a controller may read the program after the client is gone,
        // but nothing is gained by closing before the program was seen.
        drop(script);
        accepted.map_err(|cause| RobotError::MoveUnconfirmed {
            cause: Box::new(cause),
        })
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

    /// Polls RTDE packages until settled at `target_deg`; see the module doc.
    pub async fn wait_settled(&mut self, target_deg: &[f64]) -> Result<SettleReport, RobotError> {
        let mut settling = Settling::start(
            target_deg,
            self.limits.axis_count(),
            &self.settings.settle,
            self.stats.connects,
        )?;
        loop {
            if settling.past_deadline() {
                let stop = self.stop_outcome().await;
                return Err(settling.deadline_error(stop));
            }
            let (_, state) = self.fresh_state().await?;
            let controller = state.controller_state(self.config.standstill_deg_s);
            if let Some(reason) = NotReady::of_controller(&controller) {
                let stop = self.stop_outcome().await;
                return Err(RobotError::FaultDuringMove {
                    reason,
                    state: controller,
                    stop,
                });
            }
            let joints_deg = state.actual_q_deg();
            if settling.arrived(&joints_deg, controller.in_motion) {
                return Ok(settling.report(joints_deg, self.stats.connects));
            }
        }
    }

    /// Sends the stop program. `Ok` means it was written to the secondary interface.
    pub async fn stop(&mut self) -> Result<(), RobotError> {
        let program = stop_program(self.config.max_joint_accel_deg_s2.to_radians());
        self.send_program(&program).await.map(drop)
    }

    /// The secondary interface answers nothing, so a STOP that went out is only `Written`.
    async fn stop_outcome(&mut self) -> StopOutcome {
        match self.stop().await {
            Ok(()) => StopOutcome::Written,
            Err(e) => StopOutcome::Failed(e.to_string()),
        }
    }
}

/// Reads packages until the stream ends, publishing each decoded state.
async fn read_feed(
    mut framed: Framed<TcpStream, RtdeCodec>,
    recipe: Recipe,
    tx: watch::Sender<Feed>,
    mut seq: u64,
    rejected: Arc<AtomicU64>,
) {
    loop {
        let raw = match framed.next().await {
            None => {
                tx.send_replace(Feed::Lost("the controller closed RTDE".into()));
                return;
            }
            Some(Err(e)) => {
                tx.send_replace(Feed::Lost(format!("RTDE stream unusable: {e}")));
                return;
            }
            Some(Ok(raw)) => raw,
        };
        if raw.kind != kind::DATA_PACKAGE {
            if let Ok(ControllerPackage::Text {
                message,
                source,
                level,
            }) = ControllerPackage::decode(&raw)
            {
                tracing::info!(%source, level, "UR controller says: {message}");
            } else {
                rejected.fetch_add(1, Ordering::Relaxed);
            }
            continue;
        }
        let state = ControllerPackage::decode(&raw).and_then(|p| match p {
            ControllerPackage::Data { recipe_id, body } => recipe
                .decode(recipe_id, &body)
                .and_then(|values| UrState::from_values(&values)),
            _ => Err(super::rtde::RtdeError::UnknownType(raw.kind)),
        });
        match state {
            Ok(state) => {
                seq += 1;
                tx.send_replace(Feed::State {
                    seq,
                    state: Arc::new(state),
                });
            }
            Err(e) => {
                rejected.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(error = %e, "RTDE data package dropped");
            }
        }
    }
}

crate::devices::robot::robot_controller_by_inherent_methods!(UrClient);
