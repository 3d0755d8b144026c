//! Mock KUKA KR C4: the other end of `protocol/kuka.md`, one server per path, both running
//! the command semantics of the shipped KRL programs ([`program`]) on the same simulated arm
//! the other robot mocks move ([`MockRobot`]), so the mock sensor sees what this controller
//! does.
//!
//! - [`MockKuka::serve_eki`]: the EthernetKRL channel of `deploy/kuka/eki/ScpCal.xml` with
//!   `scpcal_eki.src` running: one client at a time (the channel is one connection), a state
//!   document every 20 ms (the program's timer interrupt; the ~50 Hz of
//!   `ros-industrial/kuka_experimental:kuka_eki_hw_interface/krl/kuka_eki_hw_interface.src`),
//!   commands queued in the channel's buffer and read one at a time after the previous motion
//!   ended, `<ScpStop/>` acted on at once (the Set_Flag interrupt), a lost connection braking
//!   the arm and clearing the buffer.
//! - [`MockKuka::serve_kvp`]: KUKAVARPROXY (`ImtsSrl/KUKAVARPROXY:src/basMain.bas`,
//!   `src/frmMain.frm`) in front of `scpcal_kvp.src`: reads and writes by name, `PING`
//!   answered `PONG`, an unknown variable read as an empty value with a success tail (its
//!   `ShowVar` returns True when CrossComm fails), a failed write answered with the value
//!   echoed and a failure tail, at most 10 clients, idle clients dropped after 30 s
//!   (`lTimeOutRequest`); the program's 100 ms watchdog brakes a target when `SCP_ALIVE`
//!   stops changing.
//!
//! Quirks assumed, not verified on a controller (`docs/kuka.md`, "Not checked without a
//! KR C4"): what EthernetKRL does with a malformed document and with more elements than
//! `BUFFERING Limit` (modelled: an EKI message and the connection closed); that the state
//! interrupt keeps running while an e-stop has stopped the program (modelled: it does).
//!
//! Fault hooks: the shared [`MockRobot`]'s (`estop`, `servo_on = false` for drives off,
//! `fault_code` for a KSS stop message, `silent`, `drop_links`, `garbage_before_next_reply`,
//! `corrupt_next_reply`, `never_settle`, `estop_during_next_move`, `refuse_links`,
//! `ignore_stops`, `hold_next_move`, `drop_link_on` with "MOVE", "STOP" or "STATE") and the
//! KUKA ones here: the mode (T1 caps the joint speed), the override.

mod accept;
mod eki_server;
mod kvp_server;
pub mod program;
mod thread;

pub use accept::MockKukaServer;
/// The EthernetKRL channel's server (one accept loop for both paths: [`accept`]).
pub type MockEkiServer = MockKukaServer;
/// The KUKAVARPROXY server.
pub type MockKvpServer = MockKukaServer;
pub use thread::{KukaPath, MockKukaThread};

use super::robot::MockRobot;
use crate::devices::robot::kuka::state::{KukaMode, KukaState};
use program::{KrlProgram, KrlSettings};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::time::Instant;

/// How the mock KUKA controller is built.
#[derive(Debug, Clone, PartialEq)]
pub struct MockKukaConfig {
    pub krl: KrlSettings,
    /// EKI: time between state documents (`scpcal_eki.src`: 20 ms).
    pub eki_state_period: Duration,
    /// EKI: `BUFFERING Limit` of `ScpCal.xml` (elements waiting per tag).
    pub eki_buffer_limit: usize,
    /// KVP: time the proxy takes per request (tens of ms on a real cell, through CrossComm).
    pub kvp_latency: Duration,
    /// KVP: the proxy drops a client idle this long (`lTimeOutRequest = 30000`).
    pub kvp_idle_timeout: Duration,
    /// KVP: the initial `SCP_WATCHDOG_MS`.
    pub kvp_watchdog_ms: i32,
    /// `$MODEL_NAME[]`.
    pub model_name: String,
}

impl Default for MockKukaConfig {
    fn default() -> Self {
        MockKukaConfig {
            krl: KrlSettings::default(),
            eki_state_period: program::EKI_STATE_PERIOD,
            eki_buffer_limit: 16,
            kvp_latency: Duration::from_millis(1),
            kvp_idle_timeout: Duration::from_secs(30),
            kvp_watchdog_ms: 1000,
            model_name: "KR6 R900-2 (scpcal mock)".into(),
        }
    }
}

/// What the mock saw.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct KukaCounters {
    pub connections: u64,
    /// EKI: documents received (any root); KVP: requests.
    pub received: u64,
    /// EKI: state documents sent; KVP: answers sent.
    pub sent: u64,
    /// EKI: links closed for a malformed document or a buffer overflow; KVP: bad frames.
    pub faults: u64,
    /// The last EKI/KVP error message the mock raised (what the pendant would show).
    pub last_message: Option<String>,
}

/// The KUKAVARPROXY path's globals (`config_dat_globals.dat`).
#[derive(Debug, Clone)]
struct KvpGlobals {
    target_deg: [f64; 6],
    vel_pct: f64,
    seq: i32,
    alive: i32,
    watchdog_ms: i32,
    /// `scp_seen` of `scpcal_kvp.dat`.
    seen: i32,
    alive_seen: i32,
    /// Since when `SCP_ALIVE` has not changed (reset at every acceptance, as
    /// `scp_silent_ms = 0` in `scp_cycle()`).
    silent_since: Instant,
}

#[derive(Debug)]
struct KukaSide {
    config: MockKukaConfig,
    program: KrlProgram,
    globals: KvpGlobals,
    counters: KukaCounters,
}

/// Shared handle to the mock KUKA controller (cheap to clone).
#[derive(Clone)]
pub struct MockKuka {
    robot: MockRobot,
    side: Arc<Mutex<KukaSide>>,
}

impl MockKuka {
    pub fn new(robot: MockRobot, config: MockKukaConfig) -> Self {
        let program = KrlProgram::new(config.krl.clone());
        let globals = KvpGlobals {
            target_deg: [0.0; 6],
            vel_pct: 10.0,
            seq: 0,
            alive: 0,
            watchdog_ms: config.kvp_watchdog_ms,
            seen: 0,
            alive_seen: 0,
            silent_since: Instant::now(),
        };
        MockKuka {
            robot,
            side: Arc::new(Mutex::new(KukaSide {
                config,
                program,
                globals,
                counters: KukaCounters::default(),
            })),
        }
    }

    fn lock(&self) -> MutexGuard<'_, KukaSide> {
        self.side.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn robot(&self) -> &MockRobot {
        &self.robot
    }

    pub fn config(&self) -> MockKukaConfig {
        self.lock().config.clone()
    }

    pub fn counters(&self) -> KukaCounters {
        self.lock().counters.clone()
    }

    /// The operator turns the mode selector (T1 caps the joint speed).
    pub fn set_mode(&self, mode: KukaMode) {
        let mut side = self.lock();
        self.robot.with_state(|s| side.program.set_mode(mode, s));
    }

    /// The operator sets the program override `$OV_PRO`, percent.
    pub fn set_override(&self, percent: i32) {
        self.lock().program.override_pct = percent.clamp(0, 100);
    }

    /// Runs `f` on the program's variables (for tests).
    pub fn with_program<R>(&self, f: impl FnOnce(&mut KrlProgram) -> R) -> R {
        f(&mut self.lock().program)
    }

    /// The state the program reports now (after acting on what is due).
    pub fn report(&self) -> KukaState {
        let now = Instant::now();
        let mut side = self.lock();
        self.robot.with_state(|s| {
            side.program.step(s, now);
            side.program.report(s, now)
        })
    }

    fn note_fault(side: &mut KukaSide, message: String) {
        tracing::info!("mock KUKA: {message}");
        side.counters.faults += 1;
        side.counters.last_message = Some(message);
    }
}
