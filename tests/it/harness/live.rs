//! The whole daemon in-process against a mock cell, as `scpcal demo` runs it: the mock serves
//! the robot and sensor protocols on 127.0.0.1, `service::run_on` drives them over those real
//! sockets, and an operator client runs the default campaign through the operator port.
//!
//! Shared by `tests/it/operator/hostile.rs` and the load bench (`benches/load.rs`, `#[path]`-included),
//! so both measure and attack exactly the same daemon.

use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::config::{RawConfig, Settings};
use scpcal::daemon::operator::protocol::StreamLine;
use scpcal::daemon::operator::{OperatorClient, OperatorConfig, Token};
use scpcal::daemon::service;
use scpcal::devices::robot::LinkConfig;
use scpcal::mock::cell::{MockCell, MockCellConfig};
use serde_json::Value;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// The documented example configuration: its default campaign is the seed's 3 x 7 poses.
pub const EXAMPLE_CONFIG: &str =
    include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"));

/// How the cell and the daemon are set up.
#[derive(Debug, Clone)]
pub struct Options {
    pub seed: u64,
    /// Joint speed of the mock controller at 100 %, deg/s.
    pub joint_speed_deg_s: f64,
    pub settle_error_deg: f64,
    /// The robot link's settle criteria (`[links.robot.settle]`).
    pub consecutive_reads: u32,
    pub poll_interval_ms: u64,
    pub operator: OperatorConfig,
    /// Written to a 0600 file and configured as `operator.token_file`.
    pub token: Option<String>,
    /// Where the state directory is made (default: the system's temporary directory).
    pub state_parent: Option<std::path::PathBuf>,
    /// The default campaign stretched to this many poses in all (`None`: its 3 x 7): each
    /// placement's listed poses repeated in turn, spread evenly over the placements (the load
    /// bench's campaigns of 90 and 1,000 poses).
    pub poses: Option<usize>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            seed: 1,
            joint_speed_deg_s: 3000.0,
            settle_error_deg: 0.002,
            consecutive_reads: 3,
            poll_interval_ms: 20,
            operator: OperatorConfig {
                listen: "127.0.0.1:0".parse().expect("address"),
                ..OperatorConfig::default()
            },
            token: None,
            state_parent: None,
            poses: None,
        }
    }
}

/// A running cell and daemon. Dropping it stops the daemon's tasks with the runtime.
pub struct LiveDaemon {
    pub cell: MockCell,
    pub addr: SocketAddr,
    pub token: Option<Token>,
    pub state: tempfile::TempDir,
    stop: watch::Sender<bool>,
    task: JoinHandle<Result<(), service::ServeError>>,
}

impl LiveDaemon {
    pub async fn start(options: &Options) -> LiveDaemon {
        let cell = start_cell(options).await;
        let state = match &options.state_parent {
            Some(parent) => tempfile::tempdir_in(parent),
            None => tempfile::tempdir(),
        }
        .expect("state directory");
        let mut raw = raw_config(&cell, options, &state.path().join("state"));
        let mut token = None;
        if let Some(text) = &options.token {
            let path = state.path().join("operator.token");
            write_private(&path, text);
            raw.operator.token_file = Some(path.clone());
            token = Some(Token::load_file(&path).expect("token file"));
        }
        let config_text = toml::to_string(&raw).expect("config text");
        let settings = Arc::new(
            Settings::from_raw(raw).unwrap_or_else(|(path, m)| panic!("config {path}: {m}")),
        );
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("address");
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(service::run_on(settings, config_text, listener, stop_rx));
        LiveDaemon {
            cell,
            addr,
            token,
            state,
            stop,
            task,
        }
    }

    /// A client on the operator port, with the token when one is configured.
    pub async fn client(&self) -> OperatorClient {
        OperatorClient::connect(self.addr)
            .await
            .expect("operator connection")
            .with_token(self.token.clone())
    }

    /// Stops the daemon and waits for it (bounded).
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let outcome = tokio::time::timeout(Duration::from_secs(15), self.task).await;
        match outcome {
            Ok(Ok(Ok(()))) => {}
            Ok(Ok(Err(e))) => panic!("the daemon failed: {e}"),
            Ok(Err(e)) => panic!("the daemon task: {e}"),
            Err(_) => panic!("the daemon did not stop within 15 s"),
        }
    }
}

/// The mock cell of `options`, serving on free ports.
pub async fn start_cell(options: &Options) -> MockCell {
    let mut cell_config = MockCellConfig::default();
    cell_config.sim.seed = options.seed;
    cell_config.sensor.seed = options.seed;
    cell_config.max_joint_speed_deg_s = options.joint_speed_deg_s;
    cell_config.settle_error_deg = options.settle_error_deg;
    // On its own thread, like the devices it stands for: a loaded daemon's runtime does not
    // slow the mock's answers.
    MockCell::start_on_own_thread(&cell_config)
        .await
        .expect("mock cell")
}

/// The example configuration pointed at `cell`, with `options` applied (no token yet).
pub fn raw_config(cell: &MockCell, options: &Options, state_dir: &std::path::Path) -> RawConfig {
    let mut raw: RawConfig = toml::from_str(EXAMPLE_CONFIG).expect("example config");
    raw.links.robot.link = LinkConfig::Tcp {
        address: cell.robot_addr().to_string(),
    };
    raw.links.robot.settle.consecutive_reads = options.consecutive_reads;
    raw.links.robot.settle.poll_interval_ms = options.poll_interval_ms;
    raw.links.sensor.address = cell.sensor_addr().to_string();
    raw.state.directory = state_dir.to_path_buf();
    raw.operator = options.operator.clone();
    raw.sim = Some(cell.world.config.clone());
    if let Some(total) = options.poses {
        stretch_default_campaign(&mut raw, total);
    }
    raw
}

/// The default campaign with `total` poses: placement `i` of `n` gets `total / n` (the first
/// `total % n` one more), its listed poses repeated in turn.
fn stretch_default_campaign(raw: &mut RawConfig, total: usize) {
    let placements = &mut raw
        .campaigns
        .get_mut("default")
        .expect("the example's default campaign")
        .placements;
    let n = placements.len();
    for (i, placement) in placements.iter_mut().enumerate() {
        let listed = placement
            .poses
            .take()
            .expect("the default campaign lists its poses");
        let count = total / n + usize::from(i < total % n);
        placement.poses = Some(listed.iter().cycle().take(count).cloned().collect());
    }
}

#[cfg(unix)]
fn write_private(path: &std::path::Path, text: &str) {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .expect("token file");
    writeln!(file, "{text}").expect("write token");
}

#[cfg(not(unix))]
fn write_private(path: &std::path::Path, text: &str) {
    std::fs::write(path, format!("{text}\n")).expect("token file");
}

/// How a campaign ended, as the operator saw it.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub campaign: String,
    pub phase: Phase,
    pub samples: usize,
    pub planned: usize,
    /// `pose: reason` of every pose given up.
    pub skipped: Vec<String>,
    /// Times the quality gate paused the campaign (two poses in a row refused) and the
    /// operator resumed it: views repeated many times (`Options::poses`) meet the sensor's
    /// noise often enough for that.
    pub gate_pauses: usize,
    /// From `start` to the last sample saved.
    pub measuring: Duration,
    /// Per placement, from its `measuring` phase to its last sample: the time the daemon
    /// spends on the poses alone (no operator in the loop).
    pub placement_measuring: Vec<Duration>,
    /// From `identifying` to `awaiting_decision`.
    pub identifying: Duration,
    /// From `start` to `awaiting_decision` (or the end).
    pub total: Duration,
    /// The `result` command's answer, when the campaign got that far.
    pub result: Option<Value>,
}

/// Runs the default campaign to its decision point: start, move the jig in the mock cell when
/// asked and `continue`, `resume` after a quality-gate pause. `progress` follows the saved sample count as it happens.
///
/// Each command goes on a fresh connection, as `scpcal ctl` sends it: a connection kept open
/// while the campaign measures would meet the idle timeout.
pub async fn run_campaign(daemon: &LiveDaemon, progress: &AtomicUsize) -> Outcome {
    let mut events = daemon.client().await.subscribe().await.expect("subscribe");
    let started_at = Instant::now();
    let started = daemon
        .client()
        .await
        .call(Command::Start { campaign: None })
        .await
        .expect("start");
    let campaign = started["campaign"].as_str().unwrap_or_default().to_owned();
    let mut outcome = Outcome {
        campaign: campaign.clone(),
        phase: Phase::Preflight,
        samples: 0,
        planned: 0,
        skipped: Vec::new(),
        gate_pauses: 0,
        measuring: Duration::ZERO,
        placement_measuring: Vec::new(),
        identifying: Duration::ZERO,
        total: Duration::ZERO,
        result: None,
    };
    let mut measuring_since = None;
    let mut last_sample = started_at;
    let mut identifying_since = started_at;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(120);
    loop {
        let line = tokio::time::timeout_at(deadline, events.next())
            .await
            .expect("the campaign did not finish within 120 s")
            .expect("event stream")
            .expect("the daemon closed the event stream");
        let StreamLine::Engine(event) = line else {
            continue;
        };
        match event {
            Event::Sample {
                campaign: c,
                samples,
                planned,
                ..
            } if c == campaign => {
                outcome.samples = samples;
                outcome.planned = planned;
                last_sample = Instant::now();
                outcome.measuring = last_sample - started_at;
                progress.store(samples, Ordering::SeqCst);
            }
            Event::Skipped {
                campaign: c,
                pose,
                reason,
            } if c == campaign => outcome.skipped.push(format!("{pose}: {reason}")),
            Event::Phase {
                campaign: c,
                phase,
                reason,
            } if c == campaign => {
                outcome.phase = phase;
                let now = Instant::now();
                if phase == Phase::Measuring {
                    measuring_since = Some(now);
                } else if let Some(since) = measuring_since.take() {
                    outcome
                        .placement_measuring
                        .push(last_sample.saturating_duration_since(since));
                }
                match phase {
                    Phase::Identifying => identifying_since = now,
                    Phase::AwaitingDecision => outcome.identifying = now - identifying_since,
                    _ => {}
                }
                match phase {
                    Phase::WaitingForJig => {
                        daemon.cell.next_placement().expect("a next placement");
                        daemon
                            .client()
                            .await
                            .call(Command::Continue)
                            .await
                            .expect("continue");
                    }
                    Phase::AwaitingDecision => break,
                    Phase::Paused
                        if reason
                            .as_deref()
                            .is_some_and(|r| r.contains("quality gate")) =>
                    {
                        outcome.gate_pauses += 1;
                        daemon
                            .client()
                            .await
                            .call(Command::Resume)
                            .await
                            .expect("resume");
                    }
                    p if p.is_terminal() || p == Phase::Paused => break,
                    _ => {}
                }
            }
            _ => {}
        }
    }
    outcome.total = started_at.elapsed();
    if outcome.phase == Phase::AwaitingDecision {
        outcome.result = Some(
            daemon
                .client()
                .await
                .call(Command::Result { campaign: None })
                .await
                .expect("result"),
        );
    }
    outcome
}
