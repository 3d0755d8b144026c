//! Mock robot controller: the robot side of `protocol/robot.md`, over TCP or a pseudo-terminal.
//!
//! [`MockRobot`] is the shared world handle (cheap to clone): the protocol servers, the tests
//! and the mock sensor all look at the same [`MockRobotState`]. The sensor renders from
//! [`MockRobot::actual_joints_deg`], the true joint positions, settling error included.
//!
//! ```no_run
//! # async fn demo() -> std::io::Result<()> {
//! use scpcal::mock::robot::{MockRobot, MockRobotConfig};
//! let robot = MockRobot::new(MockRobotConfig::default());
//! let server = robot.serve_tcp().await?;       // 127.0.0.1:<free port>
//! println!("robot listening on {}", server.addr());
//! robot.faults(|f| f.silent = true);            // scripted fault, flipped at runtime
//! # Ok(()) }
//! ```

mod server;
mod world;

pub use server::{MockPtyServer, MockTcpServer};
pub use world::{
    FaultScript, MockCounters, MockRobotConfig, MockRobotState, ReceivedMove, RequestHook,
    MAX_RECORDED_MOVES,
};

use std::sync::{Arc, Mutex, MutexGuard};
use tokio::sync::watch;
use tokio::time::Instant;

/// Shared handle to the simulated controller.
///
/// A std mutex, not a tokio one: every critical section is a few arithmetic operations and
/// never spans an `.await`, and the mock sensor may read joints from synchronous code.
#[derive(Clone)]
pub struct MockRobot {
    state: Arc<Mutex<MockRobotState>>,
    /// Bumped to make every server close its current links.
    drop_links: Arc<watch::Sender<u64>>,
}

impl MockRobot {
    pub fn new(config: MockRobotConfig) -> Self {
        MockRobot {
            state: Arc::new(Mutex::new(MockRobotState::new(config))),
            drop_links: Arc::new(watch::channel(0).0),
        }
    }

    fn lock(&self) -> MutexGuard<'_, MockRobotState> {
        // A panic while holding the lock cannot leave the state half-updated in a way that
        // matters to a mock; keep serving.
        self.state
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// The true joint positions now, degrees (what the mock sensor must render).
    pub fn actual_joints_deg(&self) -> Vec<f64> {
        let mut state = self.lock();
        let now = Instant::now();
        state.advance(now);
        state.actual_joints_deg_at(now)
    }

    /// Runs `f` on the state (set servo, e-stop, mode, fault code; read the commanded target).
    pub fn with_state<R>(&self, f: impl FnOnce(&mut MockRobotState) -> R) -> R {
        let mut state = self.lock();
        state.advance(Instant::now());
        f(&mut state)
    }

    /// Changes the fault script.
    pub fn faults(&self, f: impl FnOnce(&mut FaultScript)) {
        f(&mut self.lock().script);
    }

    /// Calls `hook` with every well-formed request before the mock acts on it; `None` removes it.
    pub fn on_request(&self, hook: Option<RequestHook>) {
        self.lock().hook.0 = hook;
    }

    /// Every `MOVE` received so far, oldest first.
    pub fn received_moves(&self) -> Vec<ReceivedMove> {
        self.lock().received_moves.clone()
    }

    pub fn counters(&self) -> MockCounters {
        self.lock().counters.clone()
    }

    /// Closes every open link now (TCP: the socket; pty: the terminal itself, like an
    /// unplugged USB adapter).
    pub fn drop_links(&self) {
        self.drop_links.send_modify(|generation| *generation += 1);
    }

    pub(crate) fn drop_signal(&self) -> watch::Receiver<u64> {
        self.drop_links.subscribe()
    }
}
