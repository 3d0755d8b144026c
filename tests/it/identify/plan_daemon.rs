//! The daemon's generated placements: planned after each taught pose, stored with the
//! campaign; the preflight refuses a plan that misses the target unless allowed.

use scpcal::daemon::api::{Command, Event, Phase};
use scpcal::daemon::config::{RawConfig, Settings};
use scpcal::daemon::operator::protocol::StreamLine;
use scpcal::daemon::operator::{OperatorClient, OperatorConfig};
use scpcal::daemon::service;
use scpcal::daemon::store::Store;
use scpcal::devices::robot::LinkConfig;
use scpcal::format::plan::JigPoseSource;
use scpcal::mock::cell::{MockCell, MockCellConfig};
use std::sync::Arc;
use std::time::Duration;

struct Running {
    cell: MockCell,
    addr: String,
    state: tempfile::TempDir,
    stop: tokio::sync::watch::Sender<bool>,
    daemon: tokio::task::JoinHandle<Result<(), service::ServeError>>,
}

async fn start(tweak: impl FnOnce(&mut RawConfig)) -> Running {
    start_from(crate::identify::plan::EXAMPLE, tweak).await
}

async fn start_from(example: &str, tweak: impl FnOnce(&mut RawConfig)) -> Running {
    let cell_config = MockCellConfig {
        max_joint_speed_deg_s: 5000.0,
        ..MockCellConfig::default()
    };
    let cell = MockCell::start(&cell_config).await.unwrap();
    let state = tempfile::tempdir().unwrap();
    let mut raw: RawConfig = toml::from_str(example).unwrap();
    raw.links.robot.link = LinkConfig::Tcp {
        address: cell.robot_addr().to_string(),
    };
    raw.links.sensor.address = cell.sensor_addr().to_string();
    raw.state.directory = state.path().to_path_buf();
    raw.operator = OperatorConfig::default();
    raw.sim = Some(cell_config.sim.clone());
    raw.campaign.default = "planned".into();
    tweak(&mut raw);
    let text = toml::to_string(&raw).unwrap();
    let settings = Arc::new(Settings::from_raw(raw).unwrap());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (stop, stop_rx) = tokio::sync::watch::channel(false);
    let daemon = tokio::spawn(service::run_on(settings, text, listener, stop_rx));
    Running {
        cell,
        addr,
        state,
        stop,
        daemon,
    }
}

impl Running {
    /// Starts the default campaign and acts as the operator until it needs a decision or
    /// stops; returns the last phase and its reason.
    async fn run_campaign(&self) -> (Phase, Option<String>, String) {
        let mut control = OperatorClient::connect(&self.addr).await.unwrap();
        let mut events = OperatorClient::connect(&self.addr)
            .await
            .unwrap()
            .subscribe()
            .await
            .unwrap();
        let started = control
            .call(Command::Start { campaign: None })
            .await
            .unwrap();
        let id = started["campaign"].as_str().unwrap().to_string();
        loop {
            let line = tokio::time::timeout(Duration::from_secs(120), events.next())
                .await
                .expect("the campaign goes on")
                .unwrap()
                .expect("the stream stays open");
            if let StreamLine::Engine(Event::Phase { phase, reason, .. }) = line {
                match phase {
                    Phase::WaitingForJig => {
                        self.cell.next_placement().unwrap();
                        control.call(Command::Continue).await.unwrap();
                    }
                    Phase::Measuring | Phase::Preflight | Phase::Identifying => {}
                    _ => return (phase, reason, id),
                }
            }
        }
    }

    async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = tokio::time::timeout(Duration::from_secs(15), self.daemon).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn generated_placements_are_planned_after_their_taught_pose_and_stored() {
    let running = start(|_| {}).await;
    let (phase, reason, id) = running.run_campaign().await;
    assert_eq!(phase, Phase::AwaitingDecision, "{reason:?}");
    let store = Store::open(running.state.path()).unwrap();
    let record = store.load_record(&id).unwrap();
    for p in &record.plan {
        assert_eq!(p.poses_deg.len(), 7, "placement {}", p.name);
    }
    let plan = store.load_plan(&id).unwrap().expect("plan.json is stored");
    assert_eq!(plan.stage, "after C-01");
    assert!(plan
        .placements
        .iter()
        .all(|p| p.jig_pose_source == JigPoseSource::Measured));
    // The stored plan of the last placement is the one the record measured.
    let last = &plan.placements[2];
    assert_eq!(last.poses_deg[1..], record.plan[2].poses_deg[1..]);
    assert!(plan.prediction.sensor_origin_std_mm.unwrap() < 0.5);
    let text = store.load_dataset_text(&id).unwrap().unwrap();
    let data = scpcal::format::dataset::Dataset::from_json_str(&text)
        .unwrap()
        .data;
    assert_eq!(
        data.samples.len() + record.skipped.len(),
        21,
        "skipped: {:?}",
        record.skipped
    );
    assert!(record.skipped.len() <= 1, "{:?}", record.skipped);

    // Verify where the jig was left measures that placement's planned poses, not its
    // taught pose alone (which made a spread of exactly 0).
    let mut control = OperatorClient::connect(&running.addr).await.unwrap();
    control.call(Command::Accept { force: true }).await.unwrap();
    let checked = control.call(Command::Verify).await.unwrap();
    assert_eq!(checked["poses"], 3, "{checked}");
    let spread = checked["max_deviation_mm"].as_f64().unwrap();
    assert!(spread > 0.0 && spread < 1.0, "spread {spread} mm");
    running.stop().await;
}

/// Whole-arm viewpoints (wide tilts and rolls of the sheet) are measured by the mock's
/// rendered profiles and the campaign's own extraction and gate as planned: no pause, at
/// most a pose skipped.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn whole_arm_placements_are_measured_as_planned_without_a_pause() {
    let joint_range =
        "moved_joints = [4, 5, 6], range_deg = [6.0, 6.0, 20.0], count = 7, candidates = 500";
    assert_eq!(
        crate::identify::plan::EXAMPLE.matches(joint_range).count(),
        3
    );
    let example = crate::identify::plan::EXAMPLE.replace(
        joint_range,
        "moved_joints = \"all\", count = 15, candidates = 200",
    );
    let running = start_from(&example, |_| {}).await;
    let (phase, reason, id) = running.run_campaign().await;
    assert_eq!(phase, Phase::AwaitingDecision, "{reason:?}");
    let store = Store::open(running.state.path()).unwrap();
    let record = store.load_record(&id).unwrap();
    for p in &record.plan {
        assert_eq!(p.poses_deg.len(), 15, "placement {}", p.name);
        // Every joint moved somewhere in the placement.
        for j in 0..6 {
            let moved = p
                .poses_deg
                .iter()
                .map(|q| (q[j] - p.poses_deg[0][j]).abs())
                .fold(0.0, f64::max);
            assert!(
                moved > 1.0,
                "placement {}: joint {} moved {moved}",
                p.name,
                j + 1
            );
        }
    }
    assert!(record.skipped.len() <= 2, "{:?}", record.skipped);
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_preflight_refuses_a_plan_that_misses_the_target_unless_allowed() {
    let running = start(|raw| raw.estimator.target_sensor_std_mm = Some(0.05)).await;
    let (phase, reason, id) = running.run_campaign().await;
    assert_eq!(phase, Phase::Failed);
    let reason = reason.unwrap();
    assert!(
        reason.starts_with("preflight: the plan cannot reach the target accuracy"),
        "{reason}"
    );
    assert!(reason.contains("allow_poor_plan"), "{reason}");
    let store = Store::open(running.state.path()).unwrap();
    let plan = store.load_plan(&id).unwrap().unwrap();
    assert_eq!(plan.stage, "preflight");
    assert!(plan.prediction.warning.is_some());
    assert!(
        store.load_dataset_text(&id).unwrap().is_none(),
        "nothing was measured"
    );
    running.stop().await;

    let running = start(|raw| {
        raw.estimator.target_sensor_std_mm = Some(0.05);
        raw.estimator.allow_poor_plan = true;
    })
    .await;
    let (phase, reason, _) = running.run_campaign().await;
    assert_eq!(phase, Phase::AwaitingDecision, "{reason:?}");
    running.stop().await;
}
