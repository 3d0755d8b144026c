//! [`KukaKvpWire`]: the KUKAVARPROXY path as a [`RobotWire`] (`protocol/kuka.md`).
//!
//! One TCP connection to the proxy, one request in flight at a time (the proxy answers in
//! order and echoes the request's id; an answer with another id or mode is a desynchronised
//! link and is never taken as the answer). A reading writes the heartbeat `SCP_ALIVE`, then
//! reads [`vars::POLLED`]: the program's `SCP_STATE` and the system variables, one round trip
//! each (tens of ms each on a real cell). A move writes `SCP_TGT`, `SCP_VEL`, then `SCP_SEQ`
//! (the command) and polls `SCP_STATE` for the answer; a STOP writes `SCP_STOP=TRUE` and is
//! acknowledged when `SCP_STATE.STOPS` grows.
//!
//! Declared: STOP acknowledged; answers after the program's checks; replies sequenced (the
//! echoed id); the arm is NOT stopped at once when the link drops (the program's watchdog
//! brakes a target only after `SCP_WATCHDOG_MS` without a new `SCP_ALIVE`); state polled.

use super::answer::{fault_name, move_answer, reading};
use super::config::KukaKvpLink;
use super::krl_value::{axes_of, axis_aggregate, format_real, KrlValue, KrlValueError};
use super::kvp::{KvpAnswer, KvpClientCodec, KvpOp, KvpRequest};
use super::state::{CommandResult, KukaMode, KukaState, KUKA_AXES};
use super::vars;
use super::wire_common::{self, six_axes};
use crate::devices::robot::error::RobotError;
use crate::devices::robot::guard::{Capabilities, MoveError, Reading, RobotWire, WireCounters};
use crate::devices::robot::limits::{MotionLimits, MoveTarget};
use crate::devices::robot::message::{as_sent, Identity, JOINT_DECIMALS};
use crate::devices::robot::seam::SetupError;
use crate::devices::robot::settings::ClientSettings;
use futures::{SinkExt, StreamExt};
use std::time::Duration;
use tokio::net::TcpStream;
use tokio::time::{sleep, timeout_at, Instant};
use tokio_util::codec::Framed;

/// Pause between polls of `SCP_STATE` while waiting for an answer (the program's loop looks
/// every 12 ms).
const ANSWER_POLL: Duration = Duration::from_millis(10);

/// The KUKAVARPROXY wire; connects on the guard's first request.
pub struct KukaKvpWire {
    link_config: KukaKvpLink,
    request_timeout: Duration,
    connect_timeout: Duration,
    framed: Option<Framed<TcpStream, KvpClientCodec>>,
    next_id: u16,
    alive: i32,
    latest: Option<KukaState>,
    identity: Option<Identity>,
    counters: WireCounters,
}

impl KukaKvpWire {
    pub fn new(link_config: KukaKvpLink, settings: &ClientSettings) -> Self {
        KukaKvpWire {
            link_config,
            request_timeout: settings.request_timeout,
            connect_timeout: settings.connect_timeout,
            framed: None,
            next_id: 1,
            alive: 0,
            latest: None,
            identity: None,
            counters: WireCounters::default(),
        }
    }

    fn disconnected(&self, reason: impl Into<String>) -> RobotError {
        RobotError::Disconnected {
            endpoint: self.endpoint(),
            reason: reason.into(),
        }
    }

    /// One request and its answer.
    async fn ask(&mut self, op: KvpOp) -> Result<KvpAnswer, RobotError> {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1).max(1);
        let endpoint = self.endpoint();
        let deadline = Instant::now() + self.request_timeout;
        let timeout_ms = self.request_timeout.as_millis() as u64;
        let name = op.name().to_string();
        let mode = op.mode();
        let Some(framed) = self.framed.as_mut() else {
            return Err(self.disconnected("not connected"));
        };
        self.counters.requests += 1;
        let request = KvpRequest { id, op };
        match timeout_at(deadline, framed.send(&request)).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                return Err(RobotError::Disconnected {
                    endpoint,
                    reason: format!("writing {name}: {e}"),
                })
            }
            Err(_) => {
                self.counters.timeouts += 1;
                return Err(RobotError::Timeout {
                    verb: "KUKAVARPROXY request",
                    timeout_ms,
                    attempts: 1,
                });
            }
        }
        let answer = match timeout_at(deadline, framed.next()).await {
            Err(_) => {
                self.counters.timeouts += 1;
                return Err(RobotError::Timeout {
                    verb: "KUKAVARPROXY answer",
                    timeout_ms,
                    attempts: 1,
                });
            }
            Ok(None) => {
                return Err(RobotError::Disconnected {
                    endpoint,
                    reason: "the proxy closed the connection".into(),
                })
            }
            Ok(Some(Err(e))) => {
                self.counters.frames_rejected += 1;
                return Err(RobotError::Desynchronised {
                    endpoint,
                    detail: format!("answer to {name}: {e}"),
                });
            }
            Ok(Some(Ok(answer))) => answer,
        };
        if answer.id != id || answer.mode != mode {
            self.counters.desyncs += 1;
            return Err(RobotError::Desynchronised {
                endpoint,
                detail: format!(
                    "answer id {} mode {} to request id {id} mode {mode} ({name})",
                    answer.id, answer.mode
                ),
            });
        }
        Ok(answer)
    }

    /// Reads `name` and parses it; an empty value (unknown variable) is refused by name.
    async fn read_var(&mut self, name: &'static str) -> Result<KrlValue, RobotError> {
        let answer = self.ask(KvpOp::Read { name: name.into() }).await?;
        let bad = |detail: String| RobotError::Handshake {
            step: "KUKAVARPROXY read",
            detail,
        };
        if !answer.ok {
            return Err(bad(format!("{name}: the proxy could not read it")));
        }
        KrlValue::parse(&answer.value).map_err(|e| match e {
            KrlValueError::Empty => bad(format!(
                "{name}: empty (not declared on the controller? see deploy/kuka/kvp/config_dat_globals.dat)"
            )),
            e => bad(format!("{name}: {e}")),
        })
    }

    async fn write_var(&mut self, name: &'static str, value: String) -> Result<(), RobotError> {
        let answer = self
            .ask(KvpOp::Write {
                name: name.into(),
                value: value.clone(),
            })
            .await?;
        if answer.ok {
            Ok(())
        } else {
            Err(RobotError::Refused {
                verb: "KUKAVARPROXY write",
                code: crate::devices::robot::message::ErrorCode::Other("SetVar".into()),
                message: format!("{name} := {value} was refused by the controller"),
            })
        }
    }

    /// `SCP_STATE` alone (while waiting for an answer).
    async fn program_state(&mut self) -> Result<KukaState, RobotError> {
        let value = self.read_var(vars::STATE).await?;
        let mut state = self.latest.clone().unwrap_or_else(empty_state);
        apply_program_state(&mut state, &value).map_err(|e| RobotError::Handshake {
            step: "KUKAVARPROXY read",
            detail: format!("{}: {e}", vars::STATE),
        })?;
        Ok(state)
    }

    /// The heartbeat, then every polled variable.
    async fn poll(&mut self) -> Result<KukaState, RobotError> {
        self.alive = self.alive.wrapping_add(1);
        self.write_var(vars::ALIVE, self.alive.to_string()).await?;
        let mut state = self.program_state().await?;
        let named = |name: &str, e: KrlValueError| RobotError::Handshake {
            step: "KUKAVARPROXY read",
            detail: format!("{name}: {e}"),
        };
        let axes = self.read_var(vars::AXIS_ACT_MEAS).await?;
        let axes = axes_of(&axes, KUKA_AXES).map_err(|e| named(vars::AXIS_ACT_MEAS, e))?;
        state.axes_deg.copy_from_slice(&axes);
        state.moving = self.read_bool(vars::PRO_MOVE).await?;
        let mode = self.read_var(vars::MODE_OP).await?;
        state.mode = KukaMode::from_krl(mode.as_enum().map_err(|e| named(vars::MODE_OP, e))?);
        let ov = self.read_var(vars::OV_PRO).await?;
        state.override_pct = ov.as_int().map_err(|e| named(vars::OV_PRO, e))?;
        state.drives = self.read_bool(vars::PERI_RDY).await?;
        state.estop = !self.read_bool(vars::ALARM_STOP).await?;
        state.stop_message = self.read_bool(vars::STOPMESS).await?;
        self.latest = Some(state.clone());
        Ok(state)
    }

    async fn read_bool(&mut self, name: &'static str) -> Result<bool, RobotError> {
        self.read_var(name)
            .await?
            .as_bool()
            .map_err(|e| RobotError::Handshake {
                step: "KUKAVARPROXY read",
                detail: format!("{name}: {e}"),
            })
    }
}

fn empty_state() -> KukaState {
    KukaState {
        version: vars::GLOBALS_VERSION,
        tick: 0,
        ack: 0,
        result: CommandResult::None,
        done: 0,
        busy: false,
        stops: 0,
        dropped: 0,
        moving: false,
        mode: KukaMode::Unknown,
        drives: false,
        estop: false,
        stop_message: false,
        override_pct: 0,
        axes_deg: [0.0; KUKA_AXES],
    }
}

/// `{SCP_STATE_T: ACK .., RESULT .., ...}` into `state`; every field must be there.
pub fn apply_program_state(state: &mut KukaState, value: &KrlValue) -> Result<(), KrlValueError> {
    let int = |name: &str| value.field(name).and_then(KrlValue::as_int);
    state.ack = int("ACK")?;
    state.result = CommandResult::from_codes(int("RESULT")?, int("REASON")?);
    state.done = int("DONE")?;
    state.stops = int("STOPS")?;
    state.dropped = int("DROPPED")?;
    int("LOSTS")?;
    state.tick = int("BEAT")?;
    state.busy = value.field("BUSY")?.as_bool()?;
    Ok(())
}

/// A name `Identity` accepts (`[A-Za-z0-9._-]`, at most 32 characters).
fn identity_name(model: &str) -> String {
    let cleaned: String = format!("KUKA-{}", model.trim())
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .take(32)
        .collect();
    cleaned
}

impl RobotWire for KukaKvpWire {
    fn protocol(&self) -> &'static str {
        "kuka-kvp"
    }

    fn endpoint(&self) -> String {
        format!("kuka-kvp://{}", self.link_config.address())
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            stop_acknowledged: true,
            move_reply_before_motion: false,
            busy_resend: false,
            sequenced_replies: true,
            stops_on_link_loss: false,
            state_streamed: false,
        }
    }

    fn check_limits(&self, limits: &MotionLimits) -> Result<(), SetupError> {
        six_axes(limits)
    }

    fn is_connected(&self) -> bool {
        self.framed.is_some()
    }

    async fn connect(&mut self) -> Result<Identity, RobotError> {
        self.framed = None;
        let address = self.link_config.address();
        let stream =
            wire_common::connect(&address, self.connect_timeout, || self.endpoint()).await?;
        self.framed = Some(Framed::new(stream, KvpClientCodec));
        let outcome = async {
            let pong = self
                .ask(KvpOp::Read {
                    name: vars::PING.into(),
                })
                .await?;
            if pong.value != vars::PONG {
                return Err(RobotError::Handshake {
                    step: "KUKAVARPROXY PING",
                    detail: format!("answered {:?}, not PONG: not KUKAVARPROXY?", pong.value),
                });
            }
            let version = self.read_var(vars::VERSION).await?;
            let version = version.as_int().map_err(|e| RobotError::Handshake {
                step: "KUKAVARPROXY read",
                detail: format!("{}: {e}", vars::VERSION),
            })?;
            if version != vars::GLOBALS_VERSION {
                return Err(RobotError::ProtocolVersion {
                    got: version.max(0) as u32,
                    supported: vars::GLOBALS_VERSION as u32,
                });
            }
            let model = match self.read_var(vars::MODEL_NAME).await {
                Ok(KrlValue::Str(model)) => model,
                _ => "KRC".to_string(),
            };
            self.poll().await?;
            Ok(Identity {
                protocol_version: version as u32,
                axis_count: KUKA_AXES,
                controller_name: identity_name(&model),
            })
        }
        .await;
        match outcome {
            Ok(identity) => {
                self.identity = Some(identity.clone());
                Ok(identity)
            }
            Err(e) => {
                self.framed = None;
                Err(e)
            }
        }
    }

    fn disconnect(&mut self) {
        self.framed = None;
    }

    async fn identify(&mut self) -> Result<Identity, RobotError> {
        self.poll().await?;
        self.identity
            .clone()
            .ok_or_else(|| self.disconnected("no handshake"))
    }

    async fn read(&mut self) -> Result<Reading, RobotError> {
        Ok(reading(&self.poll().await?))
    }

    fn as_sent(&self, target: &MoveTarget) -> MoveTarget {
        MoveTarget {
            joints_deg: target
                .joints_deg
                .iter()
                .map(|j| as_sent(*j, JOINT_DECIMALS))
                .collect(),
            speed_pct: target.speed_pct.round(),
        }
    }

    async fn send_move(
        &mut self,
        target: &MoveTarget,
        _from: &Reading,
        _give_up: Instant,
    ) -> Result<(), MoveError> {
        let sent = self.as_sent(target);
        if self.framed.is_none() {
            return Err(MoveError::NotSent(self.disconnected("not connected")));
        }
        let before = self.program_state().await.map_err(MoveError::NotSent)?;
        let seq = before.ack.saturating_add(1);
        // Until SCP_SEQ is written nothing can move.
        self.write_var(
            vars::TARGET,
            axis_aggregate(&sent.joints_deg, JOINT_DECIMALS),
        )
        .await
        .map_err(MoveError::NotSent)?;
        self.write_var(vars::VELOCITY, format_real(sent.speed_pct))
            .await
            .map_err(MoveError::NotSent)?;
        match self.write_var(vars::SEQUENCE, seq.to_string()).await {
            Ok(()) => {}
            Err(e @ RobotError::Refused { .. }) => return Err(MoveError::NotSent(e)),
            Err(e) => return Err(MoveError::Unconfirmed(e)),
        }
        let deadline = Instant::now() + self.request_timeout;
        loop {
            let state = self.program_state().await.map_err(MoveError::Unconfirmed)?;
            if let Some(answer) = move_answer(seq, &before, &state) {
                self.latest = Some(state);
                return answer;
            }
            if Instant::now() >= deadline {
                self.counters.timeouts += 1;
                return Err(MoveError::Unconfirmed(RobotError::Timeout {
                    verb: "MOVE (SCP_STATE.ACK)",
                    timeout_ms: self.request_timeout.as_millis() as u64,
                    attempts: 1,
                }));
            }
            sleep(ANSWER_POLL).await;
        }
    }

    async fn send_stop(&mut self) -> Result<(), RobotError> {
        if self.framed.is_none() {
            self.connect().await?;
        }
        let before = self.program_state().await?.stops;
        self.write_var(vars::STOP, "TRUE".into()).await?;
        let deadline = Instant::now() + self.request_timeout;
        loop {
            if self.program_state().await?.stops > before {
                return Ok(());
            }
            if Instant::now() >= deadline {
                self.counters.timeouts += 1;
                return Err(RobotError::Timeout {
                    verb: "STOP (SCP_STATE.STOPS)",
                    timeout_ms: self.request_timeout.as_millis() as u64,
                    attempts: 1,
                });
            }
            sleep(ANSWER_POLL).await;
        }
    }

    fn fault_name(&self, code: u32) -> Option<&'static str> {
        fault_name(code)
    }

    fn counters(&self) -> WireCounters {
        self.counters
    }
}
