//! Shared by the daemon's end-to-end tests: a mock cell on real sockets, a configuration that
//! points the daemon at it, and the daemon itself in this process (`service::run_on`; the
//! child process `scpcal serve` is in `child.rs`).
//!
//! Timeouts are short so that fault tests are quick: a silent device is given up on in a few
//! hundred milliseconds rather than seconds.

use scpcal::daemon::api::{Command, Event, Phase, Status};
use scpcal::daemon::clock::Clock;
use scpcal::daemon::config::{RawCampaign, RawConfig, RawPlacement, Settings};
use scpcal::daemon::operator::protocol::StreamLine;
use scpcal::daemon::operator::{OperatorClient, OperatorConfig, Subscription};
use scpcal::daemon::service::{self, ServeError};
use scpcal::daemon::store::CampaignRecord;
use scpcal::devices::robot::config::SettleConfig;
use scpcal::devices::robot::{Backoff, LinkConfig};
use scpcal::format::dataset::{Dataset, DatasetFile, SampleFile};
use scpcal::format::journal::{self, JOURNAL_FILE};
use scpcal::mock::cell::{MockCell, MockCellConfig};
use serde_json::Value;
use std::collections::BTreeSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// The documented example configuration; every test configuration starts from it.
pub const EXAMPLE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"));
/// A bound for what should happen soon; only a failing test waits this long.
pub const PATIENCE: Duration = Duration::from_secs(30);
/// The short campaign the fault and power-loss tests run: the first poses of each placement
/// of the default campaign.
pub const QUICK: &str = "quick";
pub const QUICK_POSES: usize = 3;

/// How the robot is reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotLink {
    Tcp,
    Pty,
    /// The cell's simple_message server (`start_cell_speaking`).
    SimpleMessage,
}

/// A mock cell whose controller moves at `joint_speed_deg_s` at 100 % (the daemon moves at
/// 10 %).
pub async fn start_cell(joint_speed_deg_s: f64, pty: bool) -> MockCell {
    let config = MockCellConfig {
        max_joint_speed_deg_s: joint_speed_deg_s,
        serve_pty: pty,
        ..MockCellConfig::default()
    };
    MockCell::start(&config).await.expect("mock cell starts")
}

/// A mock cell that also serves `protocol` (a simple_message profile), its state stream
/// at 100 Hz so that settling on consecutive STATUS messages stays quick.
pub async fn start_cell_speaking(
    joint_speed_deg_s: f64,
    protocol: scpcal::mock::cell::RobotProtocol,
) -> MockCell {
    let config = MockCellConfig {
        max_joint_speed_deg_s: joint_speed_deg_s,
        robot_protocol: protocol,
        state_period_ms: 10,
        ..MockCellConfig::default()
    };
    MockCell::start(&config).await.expect("mock cell starts")
}

/// The example configuration pointed at `cell`, with short device timeouts, the state in
/// `state_dir`, the operator port on a free loopback port, and the `quick` campaign added.
pub fn config(cell: &MockCell, state_dir: &Path, link: RobotLink) -> RawConfig {
    let mut raw: RawConfig = toml::from_str(EXAMPLE).expect("the example parses");
    raw.links.robot.link = match link {
        RobotLink::Tcp => LinkConfig::Tcp {
            address: cell.robot_addr().to_string(),
        },
        RobotLink::Pty => LinkConfig::Serial {
            port: cell.robot_pty_path().expect("the cell serves a pty").into(),
            baud: 115_200,
            data_bits: Default::default(),
            parity: Default::default(),
            stop_bits: Default::default(),
            flow_control: Default::default(),
        },
        RobotLink::SimpleMessage => LinkConfig::SimpleMessage(
            cell.simple_message_link()
                .expect("the cell serves simple_message"),
        ),
    };
    let robot = &mut raw.links.robot;
    robot.request_timeout_ms = 200;
    robot.connect_timeout_ms = 300;
    robot.read_retries = 1;
    robot.backoff = Backoff::new(Duration::from_millis(10), Duration::from_millis(40), 2.0, 3)
        .expect("valid backoff");
    robot.settle = SettleConfig {
        tolerance_deg: 0.01,
        consecutive_reads: 2,
        poll_interval_ms: 5,
        deadline_ms: 5000,
    };
    let sensor = &mut raw.links.sensor;
    sensor.address = cell.sensor_addr().to_string();
    sensor.connect_timeout_ms = 300;
    sensor.trigger_timeout_ms = 300;
    sensor.trigger_retries = 1;
    sensor.ping_timeout_ms = 250;
    sensor.backoff = Backoff::new(Duration::from_millis(10), Duration::from_millis(40), 2.0, 3)
        .expect("valid backoff");
    raw.state.directory = state_dir.to_path_buf();
    raw.operator = OperatorConfig {
        listen: "127.0.0.1:0".parse().expect("address"),
        ..OperatorConfig::default()
    };
    raw.sim = Some(MockCellConfig::default().sim);
    let quick = RawCampaign {
        placements: raw.campaigns["default"]
            .placements
            .iter()
            .map(|p| RawPlacement {
                name: p.name.clone(),
                poses: p
                    .poses
                    .as_ref()
                    .map(|v| v.iter().take(QUICK_POSES).cloned().collect()),
                generate: None,
            })
            .collect(),
    };
    raw.campaigns.insert(QUICK.into(), quick);
    raw
}

/// What most daemon tests start from: a mock cell at 3000 deg/s reached over TCP, a fresh
/// state directory (removed when the returned guard drops: keep it bound) and a daemon on
/// both, with the test configuration as `adjust` leaves it.
pub async fn cell_and_daemon(
    adjust: impl FnOnce(&mut RawConfig),
) -> (MockCell, tempfile::TempDir, Daemon) {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    adjust(&mut raw);
    let daemon = Daemon::start(raw).await;
    (cell, dir, daemon)
}

/// A daemon running in this process on its own operator port.
pub struct Daemon {
    pub addr: SocketAddr,
    pub state_dir: PathBuf,
    stop: watch::Sender<bool>,
    task: JoinHandle<Result<(), ServeError>>,
}

impl Daemon {
    pub async fn start(raw: RawConfig) -> Daemon {
        let text = toml::to_string(&raw).expect("config serialises");
        let state_dir = raw.state.directory.clone();
        let settings = Arc::new(
            Settings::from_raw(raw).unwrap_or_else(|(path, m)| panic!("config: {path}: {m}")),
        );
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(service::run_on(settings, text, listener, stop_rx));
        Daemon {
            addr,
            state_dir,
            stop,
            task,
        }
    }

    /// [`Daemon::start`] with the engine on `clock` (a [`Clock::manual`] the test moves: the
    /// scheduled checks come due by it, the verifications are dated by it). No PLC listener.
    pub async fn start_with_clock(raw: RawConfig, clock: Clock) -> Daemon {
        let text = toml::to_string(&raw).expect("config serialises");
        let state_dir = raw.state.directory.clone();
        let settings = Arc::new(
            Settings::from_raw(raw).unwrap_or_else(|(path, m)| panic!("config: {path}: {m}")),
        );
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(service::run_with_clock(
            settings,
            text,
            listener,
            service::PlcListeners::default(),
            clock,
            stop_rx,
        ));
        Daemon {
            addr,
            state_dir,
            stop,
            task,
        }
    }

    pub async fn client(&self) -> OperatorClient {
        client(self.addr).await
    }

    pub async fn events(&self) -> Events {
        Events::subscribe(self.addr).await
    }

    /// Shuts down as SIGTERM would and waits for the service to end.
    pub async fn stop(self) {
        let _ = self.stop.send(true);
        tokio::time::timeout(PATIENCE, self.task)
            .await
            .expect("the daemon stops in time")
            .expect("the daemon task did not panic")
            .expect("the daemon ends cleanly");
    }
}

pub async fn client(addr: SocketAddr) -> OperatorClient {
    OperatorClient::connect(addr).await.expect("operator port")
}

/// A subscription that remembers what it saw.
pub struct Events {
    sub: Subscription,
    /// Sample ids reported saved, in order.
    pub saved: Vec<String>,
    pub last_status: Option<Status>,
}

impl Events {
    pub async fn subscribe(addr: SocketAddr) -> Events {
        let sub = client(addr).await.subscribe().await.expect("subscribe");
        Events {
            sub,
            saved: Vec::new(),
            last_status: None,
        }
    }

    /// The next engine event (status lines are noted, not returned); `None` at the end.
    pub async fn next(&mut self) -> Option<Event> {
        loop {
            let line = tokio::time::timeout(PATIENCE, self.sub.next())
                .await
                .expect("an event in time")
                .ok()??;
            match line {
                StreamLine::Engine(e) => {
                    if let Event::Sample { id, .. } = &e {
                        self.saved.push(id.clone());
                    }
                    return Some(e);
                }
                StreamLine::Status(s) => self.last_status = Some(*s),
                StreamLine::Lagged { missed } => panic!("the test subscriber lagged {missed}"),
                StreamLine::Shutdown => return None,
            }
        }
    }

    /// Waits for a phase event matching `want`; returns its reason.
    pub async fn phase(&mut self, want: impl Fn(Phase) -> bool) -> (Phase, Option<String>) {
        loop {
            match self.next().await {
                Some(Event::Phase { phase, reason, .. }) if want(phase) => return (phase, reason),
                Some(_) => {}
                None => panic!("the event stream ended"),
            }
        }
    }

    /// Waits until `n` samples have been reported saved in all.
    pub async fn samples(&mut self, n: usize) {
        while self.saved.len() < n {
            match self.next().await {
                Some(Event::Phase {
                    phase: phase @ (Phase::Paused | Phase::Failed | Phase::Aborted),
                    reason,
                    ..
                }) => panic!("the campaign stopped ({phase:?}: {reason:?}) before {n} samples"),
                Some(_) => {}
                None => panic!("the event stream ended"),
            }
        }
    }
}

/// What a campaign run ended in.
#[derive(Debug, Clone, PartialEq)]
pub enum End {
    /// The result waits for the operator's decision.
    Decision,
    /// Stopped by a fault (or failed, or aborted) with this reason.
    Stopped(Phase, Option<String>),
}

/// Drives the current campaign as an operator would: moves the jig and continues when asked,
/// until it waits for a decision or stops.
pub async fn drive(events: &mut Events, control: &mut OperatorClient, cell: &MockCell) -> End {
    loop {
        match events.next().await {
            Some(Event::Phase { phase, reason, .. }) => match phase {
                Phase::WaitingForJig => {
                    cell.next_placement().expect("a further placement");
                    control.call(Command::Continue).await.expect("continue");
                }
                Phase::AwaitingDecision => return End::Decision,
                Phase::Paused | Phase::Failed | Phase::Aborted | Phase::Interrupted => {
                    return End::Stopped(phase, reason)
                }
                _ => {}
            },
            Some(_) => {}
            None => panic!("the event stream ended"),
        }
    }
}

/// The joint targets of every MOVE the mock controller received, in order, degrees.
pub fn move_targets(cell: &MockCell) -> Vec<Vec<f64>> {
    cell.robot
        .received_moves()
        .iter()
        .map(|m| m.joints_deg.clone())
        .collect()
}

/// Starts the campaign named `name`, as `scpcal ctl start NAME` does, and returns its id.
pub async fn start_named(control: &mut OperatorClient, name: &str) -> String {
    let reply = control
        .call(Command::Start {
            campaign: Some(name.into()),
        })
        .await
        .unwrap_or_else(|e| panic!("start {name}: {e}"));
    reply["campaign"]
        .as_str()
        .unwrap_or_else(|| panic!("start {name}: no campaign id in {reply}"))
        .to_string()
}

pub async fn status(control: &mut OperatorClient) -> Status {
    serde_json::from_value(control.call(Command::Status).await.expect("status")).expect("shape")
}

/// A campaign's samples as the disk holds them now.
#[derive(Debug)]
pub struct OnDisk {
    /// Every sample saved: the journal's lines (`protocol/journal.md`; a torn last line is
    /// not a sample), or `dataset.json`'s for a campaign without a journal.
    pub samples: Vec<SampleFile>,
    /// `dataset.json`, written once the campaign's data are complete (its identification).
    pub dataset: Option<Dataset>,
}

/// The campaign's record and samples as they are on disk now (read only: a torn journal line
/// is left for the daemon to cut).
pub fn on_disk(state_dir: &Path, campaign: &str) -> (CampaignRecord, OnDisk) {
    let dir = state_dir.join("campaigns").join(campaign);
    let record: CampaignRecord = serde_json::from_slice(
        &std::fs::read(dir.join("campaign.json")).expect("campaign.json is there"),
    )
    .expect("campaign.json parses");
    let dataset = match std::fs::read_to_string(dir.join("dataset.json")) {
        Ok(text) => Some(Dataset::from_json_str(&text).expect("dataset.json is a valid dataset")),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => panic!("dataset.json: {e}"),
    };
    let samples = match std::fs::read(dir.join(JOURNAL_FILE)) {
        Ok(bytes) => {
            let journal = journal::decode(&bytes).expect("samples.jsonl is a valid journal");
            assert_eq!(journal.header.campaign, campaign, "the journal's campaign");
            journal.samples
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => dataset
            .as_ref()
            .map(|d| DatasetFile::from_dataset(d).samples)
            .unwrap_or_default(),
        Err(e) => panic!("samples.jsonl: {e}"),
    };
    (record, OnDisk { samples, dataset })
}

/// Sample ids on disk.
pub fn sample_ids(on_disk: &OnDisk) -> BTreeSet<String> {
    on_disk.samples.iter().map(|s| s.id.clone()).collect()
}

/// The pose a campaign continues at: the first of its placement neither measured nor
/// skipped, with its planned joints.
pub fn next_pose(record: &CampaignRecord, dataset: &OnDisk) -> Option<(String, Vec<f64>)> {
    let done = sample_ids(dataset);
    let p = record.placement;
    (0..record.plan.get(p)?.poses_deg.len())
        .map(|k| (record.sample_id(p, k), k))
        .find(|(id, _)| !done.contains(id) && !record.skipped.iter().any(|s| &s.id == id))
        .map(|(id, k)| (id, record.plan[p].poses_deg[k].clone()))
}

/// Largest absolute difference of two joint vectors.
pub fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// "Nothing moves without an operator's command", observed on the wire for the whole window
/// the guarantee covers: opened when the daemon is left to itself (a restart, an abort),
/// closed just before the operator's next command (or at the end of the test). Every MOVE the
/// mock controller received in between fails the test, however late in the window it came;
/// no fixed wait decides how long to look.
pub struct NoMotionWindow {
    moves: u64,
    opened: tokio::time::Instant,
    what: String,
}

impl NoMotionWindow {
    pub fn open(cell: &MockCell, what: impl Into<String>) -> Self {
        NoMotionWindow {
            moves: cell.robot.counters().moves_received,
            opened: tokio::time::Instant::now(),
            what: what.into(),
        }
    }

    /// Asserts that no MOVE reached the controller since [`NoMotionWindow::open`].
    pub fn close(self, cell: &MockCell) {
        let moves = cell.robot.counters().moves_received;
        if moves != self.moves {
            let late: Vec<String> = cell
                .robot
                .received_moves()
                .iter()
                .filter(|m| m.at >= self.opened)
                .map(|m| format!("{:?} after {:?}", m.joints_deg, m.at - self.opened))
                .collect();
            panic!(
                "{}: {} MOVE(s) reached the controller with no operator command: {late:?}",
                self.what,
                moves - self.moves
            );
        }
    }
}

/// Probes until `probe` gives a value, and returns it: for a state only a request can read
/// (the robot client's view of the controller, a reconnected link). Each probe is a real
/// request; between probes a 2 ms pause keeps a loaded machine's cores free. Fails after
/// [`PATIENCE`], naming `what`.
pub async fn eventually<T>(what: &str, mut probe: impl AsyncFnMut() -> Option<T>) -> T {
    let deadline = tokio::time::Instant::now() + PATIENCE;
    loop {
        if let Some(v) = probe().await {
            return v;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "waited too long for {what}"
        );
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

/// Polls `f` every 2 ms until it is true.
pub async fn until(what: &str, mut f: impl FnMut() -> bool) {
    let deadline = tokio::time::Instant::now() + PATIENCE;
    while !f() {
        assert!(
            tokio::time::Instant::now() < deadline,
            "waited too long for {what}"
        );
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
}

/// The result's sensor pose, from a `result` reply.
pub fn result_sensor(result: &Value) -> scpcal::core::pose::Pose6 {
    serde_json::from_value(result["result"]["report"]["sensor"].clone())
        .expect("result has a sensor pose")
}

/// Writes a figure the robustness tests measured to `target/<name>` (next to Cargo's test
/// scratch directory), so it survives without `--nocapture`.
pub fn write_figure(name: &str, text: &str) {
    let target = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(std::env::temp_dir);
    let _ = std::fs::write(target.join(name), text);
}

/// The demo's closing "error against the simulated truth: position X mm, ..." line of its
/// stdout, and X; panics naming the output when the line is missing.
pub fn demo_position_error(stdout: &str) -> (String, f64) {
    const PREFIX: &str = "error against the simulated truth: position ";
    let line = stdout
        .lines()
        .find(|l| l.starts_with(PREFIX))
        .unwrap_or_else(|| panic!("no error line: {stdout}"));
    let mm: f64 = line[PREFIX.len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    (line.to_string(), mm)
}
