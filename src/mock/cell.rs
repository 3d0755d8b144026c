//! The simulated cell behind both wires: one [`SimCell`] world, a mock robot controller that
//! moves in it, and a mock sensor whose profiles are what the TRUE sensor sees at the robot's
//! current TRUE pose. Calibrating against it must recover the world's ground truth.
//!
//! A sensor-only cell ([`MockCell::start_following`]) serves no robot: it follows one it does
//! not drive, read-only (`mock::follow`), and its sensor renders at that arm's joints.
//!
//! The robot's joint readings are exact here (the mock controller reports where it really
//! is, settling error included); the sensor's noise comes from its profile renderer.

use super::follow::FollowedArm;
use super::mount::SensorMount;
use super::robot::{MockPtyServer, MockRobot, MockRobotConfig, MockTcpServer};
use super::sensor::{CrossingSource, MockSensor, MockSensorConfig, MockSensorError};
use super::simple_message::{MockSimpleMessageConfig, MockSimpleMessageServer};
use crate::core::sim::{SimCell, SimConfig, SimError, TruthFile};
use crate::devices::robot::simple_message::{Profile, SimpleMessageLink};
use crate::devices::robot::RobotLinkConfig;
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// How the mock cell is built (the `[mock]` part of a mock-cell configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MockCellConfig {
    /// The world.
    pub sim: SimConfig,
    /// Joint speed of the mock controller at 100 %, deg/s (a high value makes a fast demo).
    pub max_joint_speed_deg_s: f64,
    /// Where a move really ends: target ± this (uniform), degrees.
    pub settle_error_deg: f64,
    /// Also serve the robot protocol on a pseudo-terminal.
    pub serve_pty: bool,
    pub sensor: MockSensorConfig,
    /// The robot protocol served besides the line protocol (which is always served).
    pub robot_protocol: RobotProtocol,
    /// simple_message profiles: time between state messages, ms (the real servers: ~100).
    pub state_period_ms: u64,
}

/// Which controller program the mock robot behaves as. A clap value too, so the CLI's
/// `--robot-protocol` lists exactly these; a new robot protocol adds a variant here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum RobotProtocol {
    /// `protocol/robot.md` (the calibration cell's own program).
    #[default]
    Line,
    /// ROS-Industrial simple_message, abb_driver RAPID.
    Abb,
    /// ROS-Industrial simple_message, fanuc_driver KAREL.
    Fanuc,
    /// ROS-Industrial simple_message, MotoROS1.
    Motoman,
    /// ROS-Industrial simple_message, staubli_val3_driver.
    Staubli,
    /// Universal Robots: RTDE state and URScript on the secondary interface (protocol/ur.md).
    Ur,
    /// KUKA over EthernetKRL, `deploy/kuka/eki/scpcal_eki.src` (protocol/kuka.md).
    KukaEki,
    /// KUKA over KUKAVARPROXY, `deploy/kuka/kvp/scpcal_kvp.src` (protocol/kuka.md).
    KukaKvp,
}

impl RobotProtocol {
    /// The simple_message profile, for the protocols that are one.
    pub fn simple_message_profile(self) -> Option<Profile> {
        match self {
            RobotProtocol::Line
            | RobotProtocol::Ur
            | RobotProtocol::KukaEki
            | RobotProtocol::KukaKvp => None,
            RobotProtocol::Abb => Some(Profile::Abb),
            RobotProtocol::Fanuc => Some(Profile::Fanuc),
            RobotProtocol::Motoman => Some(Profile::Motoman),
            RobotProtocol::Staubli => Some(Profile::Staubli),
        }
    }
}

impl Default for MockCellConfig {
    fn default() -> Self {
        MockCellConfig {
            sim: SimConfig::default(),
            max_joint_speed_deg_s: 250.0,
            settle_error_deg: 0.002,
            serve_pty: false,
            sensor: MockSensorConfig::default(),
            robot_protocol: RobotProtocol::Line,
            state_period_ms: 100,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MockCellError {
    #[error("simulated cell: {0}")]
    Sim(#[from] SimError),
    #[error(transparent)]
    Sensor(#[from] MockSensorError),
    #[error("mock robot: {0}")]
    Robot(#[from] std::io::Error),
    #[error("mock robot: cannot listen on {address}: {source}")]
    RobotBind {
        address: String,
        source: std::io::Error,
    },
    #[error("mock cell: {0}")]
    Config(String),
}

/// Where the cell's robot (line protocol) and sensor endpoints listen: `host:port`, port 0
/// for a free one (the default, so that tests never collide).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MockCellEndpoints {
    pub robot: String,
    pub sensor: String,
}

impl Default for MockCellEndpoints {
    fn default() -> Self {
        MockCellEndpoints {
            robot: "127.0.0.1:0".into(),
            sensor: "127.0.0.1:0".into(),
        }
    }
}

/// A running simulated cell. Dropping it stops every endpoint.
pub struct MockCell {
    pub world: Arc<SimCell>,
    pub robot: MockRobot,
    pub sensor: MockSensor,
    /// `None` in a sensor-only cell ([`MockCell::start_following`]), which serves no robot.
    robot_tcp: Option<MockTcpServer>,
    robot_pty: Option<MockPtyServer>,
    robot_simple_message: Option<MockSimpleMessageServer>,
    /// What the simple_message server was built with (for the client's link config).
    simple_message_setup: Option<(Profile, f64, f64)>,
    placement: Arc<AtomicUsize>,
    /// The true sensor mounting's offset and creep (`bump-sensor`, `creep-sensor`).
    pub mount: Arc<SensorMount>,
    /// A sensor-only cell: the robot followed read-only, mirrored onto [`MockCell::robot`].
    follower: Option<FollowedArm>,
    /// Set by [`MockCell::start_on_own_thread`]; last, so that the endpoints stop before
    /// their runtime does.
    own_thread: Option<OwnThread>,
}

/// A thread running the mock cell's single-threaded runtime until dropped.
struct OwnThread {
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for OwnThread {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl MockCell {
    /// Builds the world and starts the endpoints on 127.0.0.1 (free ports).
    pub async fn start(config: &MockCellConfig) -> Result<MockCell, MockCellError> {
        Self::start_at(config, &MockCellEndpoints::default()).await
    }

    /// [`MockCell::start`] with the robot and sensor endpoints at the given addresses.
    pub async fn start_at(
        config: &MockCellConfig,
        endpoints: &MockCellEndpoints,
    ) -> Result<MockCell, MockCellError> {
        let (world, robot) = world_and_arm(config)?;
        let placement = Arc::new(AtomicUsize::new(0));
        let mount = Arc::new(SensorMount::default());
        let source = crossings_seen(&world, &robot, &placement, &mount);
        let sensor = MockSensor::spawn_on(source, config.sensor.clone(), &endpoints.sensor).await?;
        let robot_tcp = robot
            .serve_tcp_on(&endpoints.robot)
            .await
            .map_err(|source| MockCellError::RobotBind {
                address: endpoints.robot.clone(),
                source,
            })?;
        let robot_pty = if config.serve_pty {
            Some(robot.serve_pty()?)
        } else {
            None
        };
        let robot_simple_message = match config.robot_protocol.simple_message_profile() {
            Some(profile) => {
                if !(1..=10_000).contains(&config.state_period_ms) {
                    return Err(MockCellError::Config(
                        "state_period_ms must be 1..=10000".into(),
                    ));
                }
                let sm = MockSimpleMessageConfig {
                    state_period: std::time::Duration::from_millis(config.state_period_ms),
                    ..MockSimpleMessageConfig::new(profile)
                };
                Some(MockSimpleMessageServer::start(robot.clone(), sm.clone()).await?)
            }
            None => None,
        };
        let simple_message_setup = config.robot_protocol.simple_message_profile().map(|p| {
            (
                p,
                config.max_joint_speed_deg_s,
                MockSimpleMessageConfig::new(p).fanuc_register_speed_pct,
            )
        });
        Ok(MockCell {
            world,
            robot,
            sensor,
            robot_tcp: Some(robot_tcp),
            robot_pty,
            robot_simple_message,
            simple_message_setup,
            placement,
            mount,
            follower: None,
            own_thread: None,
        })
    }

    /// A sensor-only cell (`scpcal mock-cell --sensor-only --follow`): the world and its
    /// sensor (at `sensor_address`), no robot served; the arm the sensor sees is the robot
    /// `follow` names, read-only through the daemon's own wire (`mock::follow`), and each
    /// trigger renders at a reading taken after it arrived. [`MockCell::robot`] is the shadow
    /// arm those readings are mirrored onto.
    pub async fn start_following(
        config: &MockCellConfig,
        sensor_address: &str,
        follow: &RobotLinkConfig,
    ) -> Result<MockCell, MockCellError> {
        let (world, robot) = world_and_arm(config)?;
        let follower = FollowedArm::start(follow, world.robot_nominal.joint_count(), robot.clone())
            .map_err(|e| MockCellError::Config(format!("the robot to follow: {e}")))?;
        let placement = Arc::new(AtomicUsize::new(0));
        let mount = Arc::new(SensorMount::default());
        let source = crossings_seen(&world, &robot, &placement, &mount);
        let sensor = MockSensor::spawn_gated_on(
            source,
            Some(follower.gate()),
            config.sensor.clone(),
            sensor_address,
        )
        .await?;
        Ok(MockCell {
            world,
            robot,
            sensor,
            robot_tcp: None,
            robot_pty: None,
            robot_simple_message: None,
            simple_message_setup: None,
            placement,
            mount,
            follower: Some(follower),
            own_thread: None,
        })
    }

    /// The robot followed, in a sensor-only cell.
    pub fn follower(&self) -> Option<&FollowedArm> {
        self.follower.as_ref()
    }

    /// [`MockCell::start`] on a thread of its own, with its own runtime: the endpoints then
    /// answer like devices of their own, not like tasks queued behind the work of whatever
    /// runtime calls this (a daemon under load, in the load bench and the demo).
    pub async fn start_on_own_thread(config: &MockCellConfig) -> Result<MockCell, MockCellError> {
        let config = config.clone();
        let (started_tx, started) = tokio::sync::oneshot::channel();
        let (stop, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("mock-cell".into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(runtime) => runtime,
                    Err(e) => {
                        let _ = started_tx.send(Err(MockCellError::Robot(e)));
                        return;
                    }
                };
                runtime.block_on(async move {
                    let _ = started_tx.send(MockCell::start(&config).await);
                    let _ = stop_rx.await;
                });
            })?;
        let own_thread = OwnThread {
            stop: Some(stop),
            thread: Some(thread),
        };
        match started.await {
            Ok(Ok(mut cell)) => {
                cell.own_thread = Some(own_thread);
                Ok(cell)
            }
            Ok(Err(e)) => Err(e),
            Err(_) => Err(MockCellError::Config("the mock cell's thread ended".into())),
        }
    }

    /// The line-protocol robot endpoint. A sensor-only cell serves none: `0.0.0.0:0` there
    /// (see [`MockCell::served_robot_addr`]).
    pub fn robot_addr(&self) -> SocketAddr {
        self.served_robot_addr()
            .unwrap_or_else(|| SocketAddr::from(([0, 0, 0, 0], 0)))
    }

    /// The line-protocol robot endpoint, `None` in a sensor-only cell.
    pub fn served_robot_addr(&self) -> Option<SocketAddr> {
        self.robot_tcp.as_ref().map(|t| t.addr())
    }

    /// The simple_message (motion, state) sockets, when a simple_message profile is served.
    pub fn robot_simple_message_addrs(&self) -> Option<(SocketAddr, SocketAddr)> {
        self.robot_simple_message
            .as_ref()
            .map(|s| (s.motion_addr(), s.state_addr()))
    }

    /// The `kind = "simple-message"` link a client needs to reach this cell's server, with
    /// what the profile requires (joint speed for abb/motoman, R[1] for fanuc).
    pub fn simple_message_link(&self) -> Option<SimpleMessageLink> {
        let (motion, state) = self.robot_simple_message_addrs()?;
        let (profile, joint_speed, register) = self.simple_message_setup?;
        let mut link = SimpleMessageLink::new(profile, motion.ip().to_string());
        link.motion_port = Some(motion.port());
        link.state_port = Some(state.port());
        if profile.needs_joint_speed() {
            link.max_joint_speed_deg_s = Some(joint_speed);
        }
        if profile == Profile::Fanuc {
            link.speed_register_pct = Some(register);
        }
        Some(link)
    }

    /// The pseudo-terminal a serial client opens, when served.
    pub fn robot_pty_path(&self) -> Option<&str> {
        self.robot_pty.as_ref().map(|p| p.path())
    }

    pub fn sensor_addr(&self) -> SocketAddr {
        self.sensor.addr()
    }

    /// The jig placement the sensor sees now (0-based).
    pub fn placement(&self) -> usize {
        self.placement.load(Ordering::SeqCst)
    }

    /// Moves the jig to the next placement (the operator's job in a real cell). Returns the
    /// new placement, or `None` when the jig is already at the last one.
    pub fn next_placement(&self) -> Option<usize> {
        let count = self.world.truth.placements.len();
        self.placement
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |p| {
                (p + 1 < count).then_some(p + 1)
            })
            .ok()
            .map(|p| p + 1)
    }

    /// Puts the jig at `placement` (0-based), e.g. back at the first one for a new campaign.
    /// `false` (and nothing changes) when there is no such placement.
    pub fn move_jig_to(&self, placement: usize) -> bool {
        let ok = placement < self.world.truth.placements.len();
        if ok {
            self.placement.store(placement, Ordering::SeqCst);
        }
        ok
    }

    /// What the sensor sees now (the jig's crossings at the robot's current true pose), for
    /// another sensor peer than the built-in one (the GenICam emulator).
    pub fn crossing_source(&self) -> CrossingSource {
        crossings_seen(&self.world, &self.robot, &self.placement, &self.mount)
    }

    /// The ground truth a calibration should find (the sensor as mounted now).
    pub fn truth(&self) -> TruthFile {
        let mut truth = self.world.truth_file();
        truth.sensor = crate::core::pose::Pose6::from_params(
            &self
                .mount
                .t_flange_sensor(&self.world.truth.t_flange_sensor),
        );
        truth
    }
}

/// The world and the arm that moves in it, checked.
fn world_and_arm(config: &MockCellConfig) -> Result<(Arc<SimCell>, MockRobot), MockCellError> {
    if !(config.max_joint_speed_deg_s.is_finite() && config.max_joint_speed_deg_s > 0.0) {
        return Err(MockCellError::Config(
            "max_joint_speed_deg_s must be positive".into(),
        ));
    }
    if !(config.settle_error_deg.is_finite() && config.settle_error_deg >= 0.0) {
        return Err(MockCellError::Config(
            "settle_error_deg must be zero or positive".into(),
        ));
    }
    let world = Arc::new(SimCell::new(&config.sim)?);
    let first = &world.truth.placements[0];
    let n = world.robot_nominal.joint_count();
    let robot = MockRobot::new(MockRobotConfig {
        controller_name: "scpcal-sim".into(),
        initial_joints_deg: first
            .taught_joints_rad
            .iter()
            .map(|q| q.to_degrees())
            .collect(),
        joint_min_deg: vec![-360.0; n],
        joint_max_deg: vec![360.0; n],
        max_joint_speed_deg_s: config.max_joint_speed_deg_s,
        settle_error_deg: config.settle_error_deg,
        seed: config.sim.seed,
        ..MockRobotConfig::default()
    });
    Ok((world, robot))
}

/// What the true sensor, as mounted now, sees at the robot's current true pose.
fn crossings_seen(
    world: &Arc<SimCell>,
    robot: &MockRobot,
    placement: &Arc<AtomicUsize>,
    mount: &Arc<SensorMount>,
) -> CrossingSource {
    let (world, robot, placement, mount) = (
        world.clone(),
        robot.clone(),
        placement.clone(),
        mount.clone(),
    );
    Arc::new(move || {
        let q: Vec<f64> = robot
            .actual_joints_deg()
            .iter()
            .map(|v| v.to_radians())
            .collect();
        let sensor = mount.t_flange_sensor(&world.truth.t_flange_sensor);
        world
            .view_with_sensor(placement.load(Ordering::SeqCst), &q, &sensor)
            .ok()
    })
}
