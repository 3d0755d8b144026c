//! `scpcal mock-cell`: a simulated cell on real sockets, with a control port
//! (`protocol/mock-cell.md`) to move the jig, script faults and read the ground truth; with
//! `--sensor-only --follow FILE`, the sensor alone, rendering at the joints of a robot it
//! follows read-only (`mock::follow`).

pub use super::mock_cell_control::{control_command, control_command_with, CellPeers};
use super::{EXIT_CONFIG, EXIT_FAILURE};
use crate::daemon::config::{RawConfig, Settings};
use crate::devices::robot::kuka::{KukaEkiLink, KukaKvpLink};
use crate::devices::robot::{LinkConfig, RobotLinkConfig, UrLinkConfig};
use crate::mock::cell::{MockCell, MockCellConfig, MockCellEndpoints, RobotProtocol};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct MockCellArgs {
    /// The cell as a TOML file: `[sim]` (the world, same keys as the daemon's `[sim]`),
    /// `max_joint_speed_deg_s`, `settle_error_deg`, `serve_pty`, `robot_protocol`,
    /// `state_period_ms` and `[sensor]` (protocol/mock-cell.md); default: the seed paper's
    /// experiment.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Also serve the robot protocol on a pseudo-terminal.
    #[arg(long)]
    pub pty: bool,
    /// Address of the robot endpoint (protocol/robot.md), host:port; port 0 picks a free one.
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:0")]
    pub robot: String,
    /// Address of the sensor endpoint (protocol/sensor.md), host:port; port 0 picks a free one.
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:0")]
    pub sensor: String,
    /// Address of the control port (protocol/mock-cell.md), host:port; port 0 picks a free one.
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:0")]
    pub control: String,
    /// Also serve this controller program's protocol (the line protocol is always served):
    /// a vendor's ROS-Industrial simple_message server, `ur` (a Universal Robots controller:
    /// RTDE and the secondary interface, `protocol/ur.md`), or `kuka-eki` / `kuka-kvp` (a KUKA
    /// KR C4 running the shipped KRL program, `protocol/kuka.md`), all moving the same
    /// simulated arm.
    #[arg(long, value_enum)]
    pub robot_protocol: Option<RobotProtocol>,
    /// Also serve the sensor as an LMI Gocator (the Gocator Protocol, protocol/gocator.md) on
    /// 127.0.0.1, free ports, seeing the same cell; `--write-config` then points the daemon's
    /// sensor link at it. (`--sensor` stays the address of the line-protocol sensor.)
    #[arg(long, value_enum)]
    pub sensor_protocol: Option<MockSensorProtocol>,
    /// Write a configuration for `scpcal serve` whose robot and sensor links point at this
    /// cell (`scpcal serve --config FILE`), once the endpoints listen.
    #[arg(long, value_name = "FILE")]
    pub write_config: Option<PathBuf>,
    /// The state directory written into that configuration (relative: to the current
    /// directory).
    #[arg(
        long,
        value_name = "DIR",
        default_value = "scpcal-state",
        requires = "write_config"
    )]
    pub state_dir: PathBuf,
    /// Serve the sensor only, no robot: the jig is rendered at the joints of the robot
    /// `--follow` names, a real controller or a vendor's offline simulator that the daemon
    /// drives (protocol/mock-cell.md, "Sensor only").
    #[arg(long, requires = "follow", conflicts_with_all = ["pty", "robot_protocol"])]
    pub sensor_only: bool,
    /// With `--sensor-only`: the robot to follow, read through the daemon's own robot wire and
    /// never moved: a TOML file, the daemon's configuration (its `[links.robot]`) or that
    /// section alone (`link = { kind = ... }` and its keys).
    #[arg(long, value_name = "FILE", requires = "sensor_only")]
    pub follow: Option<PathBuf>,
}

/// The robot link a `--follow` file names: the daemon's `[links.robot]`, or the file itself
/// as that section.
pub fn follow_link(text: &str) -> Result<RobotLinkConfig, String> {
    let table: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
    let section = match table.get("links").and_then(|l| l.get("robot")) {
        Some(robot) => robot.clone(),
        None if table.contains_key("link") => toml::Value::Table(table),
        None => {
            return Err(
                "names no robot link: give the daemon's configuration (with [links.robot]) or a file with its `link = { kind = ... }`".into(),
            )
        }
    };
    let link: RobotLinkConfig = section
        .try_into()
        .map_err(|e| format!("[links.robot]: {e}"))?;
    link.validate().map_err(|e| format!("[links.robot] {e}"))?;
    Ok(link)
}

/// Which sensor protocol the cell serves besides protocol/sensor.md.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MockSensorProtocol {
    /// protocol/sensor.md only (always served).
    Line,
    /// Also an LMI Gocator (protocol/gocator.md).
    Gocator,
}

#[derive(Debug, thiserror::Error)]
pub enum MockCellCliError {
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
    #[error("mock cell: {0}")]
    Start(String),
    #[error("mock cell: cannot write the configuration {path}: {message}")]
    WriteConfig { path: PathBuf, message: String },
}

impl MockCellCliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            MockCellCliError::Config { .. } => EXIT_CONFIG,
            MockCellCliError::Start(_) | MockCellCliError::WriteConfig { .. } => EXIT_FAILURE,
        }
    }
}

pub fn run(args: &MockCellArgs, out: &mut dyn Write) -> Result<(), MockCellCliError> {
    let mut config = match &args.config {
        Some(path) => {
            let config_err = |message: String| MockCellCliError::Config {
                path: path.clone(),
                message,
            };
            let text = std::fs::read_to_string(path).map_err(|e| config_err(e.to_string()))?;
            toml::from_str::<MockCellConfig>(&text).map_err(|e| config_err(e.to_string()))?
        }
        None => MockCellConfig::default(),
    };
    let followed = match &args.follow {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| MockCellCliError::Config {
                path: path.clone(),
                message: e.to_string(),
            })?;
            Some(
                follow_link(&text).map_err(|message| MockCellCliError::Config {
                    path: path.clone(),
                    message,
                })?,
            )
        }
        None => None,
    };
    config.serve_pty |= args.pty;
    if let Some(protocol) = args.robot_protocol {
        config.robot_protocol = protocol;
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| MockCellCliError::Start(e.to_string()))?;
    runtime.block_on(async {
        let start = |e: &dyn std::fmt::Display| MockCellCliError::Start(e.to_string());
        let endpoints = MockCellEndpoints {
            robot: args.robot.clone(),
            sensor: args.sensor.clone(),
        };
        let cell = match &followed {
            Some(link) => MockCell::start_following(&config, &args.sensor, link).await,
            None => MockCell::start_at(&config, &endpoints).await,
        }
        .map_err(|e| start(&e))?;
        let control = tokio::net::TcpListener::bind(&args.control)
            .await
            .map_err(|e| start(&e))?;
        let mut endpoints = serde_json::json!({
            "robot": cell.served_robot_addr().map(|a| a.to_string()),
            "robot_pty": cell.robot_pty_path(),
            "sensor": cell.sensor_addr().to_string(),
            "control": control.local_addr().map_err(|e| start(&e))?.to_string(),
        });
        if let Some(link) = &followed {
            endpoints["follow"] = describe_link(link).into();
        }
        if let Some((motion, state)) = cell.robot_simple_message_addrs() {
            endpoints["robot_motion"] = motion.to_string().into();
            endpoints["robot_state"] = state.to_string().into();
        }
        // Kept for as long as the cell runs: the robot peer and the link that reaches it.
        let mut robot_link = None;
        let mut peers = CellPeers::default();
        let _ur_server = match config.robot_protocol {
            RobotProtocol::Ur => {
                let ur = crate::mock::ur::MockUr::new(cell.robot.clone(), Default::default());
                let server = ur.serve().await.map_err(|e| start(&e))?;
                endpoints["ur_rtde"] = server.rtde_addr().to_string().into();
                endpoints["ur_script"] = server.script_addr().to_string().into();
                robot_link = Some(LinkConfig::Ur(UrLinkConfig {
                    rtde_port: server.rtde_addr().port(),
                    script_port: server.script_addr().port(),
                    // The simulated arm's maximum, so the campaign's percentages mean the same.
                    max_joint_speed_deg_s: config.max_joint_speed_deg_s,
                    max_joint_accel_deg_s2: (20.0 * config.max_joint_speed_deg_s).min(100_000.0),
                    ..UrLinkConfig::new(server.rtde_addr().ip().to_string())
                }));
                Some((ur, server))
            }
            _ => None,
        };
        // Kept for as long as the cell runs.
        let _kuka_server = match config.robot_protocol {
            RobotProtocol::KukaEki | RobotProtocol::KukaKvp => {
                let host = cell.robot_addr().ip().to_string();
                let kuka = crate::mock::kuka::MockKuka::new(cell.robot.clone(), Default::default());
                let (addr, server): (std::net::SocketAddr, Box<dyn Send>) =
                    if config.robot_protocol == RobotProtocol::KukaEki {
                        let s = kuka
                            .serve_eki_on(&format!("{host}:0"))
                            .await
                            .map_err(|e| start(&e))?;
                        (s.addr(), Box::new(s))
                    } else {
                        let s = kuka
                            .serve_kvp_on(&format!("{host}:0"))
                            .await
                            .map_err(|e| start(&e))?;
                        (s.addr(), Box::new(s))
                    };
                robot_link = Some(if config.robot_protocol == RobotProtocol::KukaEki {
                    endpoints["kuka_eki"] = addr.to_string().into();
                    LinkConfig::KukaEki(KukaEkiLink {
                        port: addr.port(),
                        ..KukaEkiLink::new(host)
                    })
                } else {
                    endpoints["kuka_kvp"] = addr.to_string().into();
                    LinkConfig::KukaKvp(KukaKvpLink {
                        port: addr.port(),
                        ..KukaKvpLink::new(host)
                    })
                });
                peers.kuka = Some(kuka);
                Some(server)
            }
            _ => None,
        };
        // Kept for as long as the cell runs.
        let mut sensor_link = None;
        let _gocator = match args.sensor_protocol {
            Some(MockSensorProtocol::Gocator) => {
                let g = super::gocator_peer::start(cell.crossing_source(), &config)
                    .await
                    .map_err(|e| start(&e))?;
                endpoints["gocator_control"] = g.addrs().control.to_string().into();
                endpoints["gocator_data"] = g.addrs().data.to_string().into();
                endpoints["gocator_health"] = g.addrs().health.to_string().into();
                let mut link = crate::devices::sensor::SensorLinkConfig::new("");
                super::gocator_peer::point_link_at(
                    &g,
                    super::gocator_peer::standoff_mm(&config),
                    &mut link,
                );
                sensor_link = Some(link);
                peers.gocator = Some(g.faults());
                Some(g)
            }
            _ => None,
        };
        if let Some(path) = &args.write_config {
            let text = serve_config(
                &cell,
                &config,
                robot_link.clone(),
                &args.state_dir,
                sensor_link.as_ref(),
                followed.as_ref(),
            )
            .map_err(|message| MockCellCliError::WriteConfig {
                path: path.clone(),
                message,
            })?;
            std::fs::write(path, text).map_err(|e| MockCellCliError::WriteConfig {
                path: path.clone(),
                message: e.to_string(),
            })?;
            endpoints["config"] = path.display().to_string().into();
        }
        let _ = writeln!(out, "{endpoints}");
        let _ = out.flush();
        let cell = std::sync::Arc::new(cell);
        loop {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => break,
                accepted = control.accept() => {
                    if let Ok((stream, _)) = accepted {
                        tokio::spawn(super::mock_cell_control::control_connection(
                            stream,
                            cell.clone(),
                            peers.clone(),
                        ));
                    }
                }
            }
        }
        Ok(())
    })
}

/// The documented example configuration, the base of the one `--write-config` writes.
const EXAMPLE_CONFIG: &str = include_str!("../../config/scpcal.toml");

/// What a `--follow` link reaches, for the start line (`"follow"`).
fn describe_link(link: &RobotLinkConfig) -> String {
    match &link.link {
        LinkConfig::Tcp { address } => format!("tcp {address}"),
        LinkConfig::Serial { port, .. } => format!("serial {port}"),
        LinkConfig::SimpleMessage(sm) => {
            format!("simple-message {} {}", sm.profile.name(), sm.host)
        }
        LinkConfig::Ur(ur) => format!("ur {}", ur.host),
        LinkConfig::KukaEki(k) => format!("kuka-eki {}", k.address()),
        LinkConfig::KukaKvp(k) => format!("kuka-kvp {}", k.address()),
    }
}

/// The daemon configuration for this cell: the example configuration with the robot and
/// sensor links at the cell's endpoints (the robot at `robot_link` where a peer other than the
/// cell's own servers serves it: UR, KUKA; in a sensor-only cell: the robot link it follows),
/// the cell's world as `[sim]` and `state_dir` (made absolute). Checked as `serve` checks it
/// before it is returned.
pub fn serve_config(
    cell: &MockCell,
    config: &MockCellConfig,
    robot_link: Option<LinkConfig>,
    state_dir: &std::path::Path,
    gocator_link: Option<&crate::devices::sensor::SensorLinkConfig>,
    followed: Option<&RobotLinkConfig>,
) -> Result<String, String> {
    let mut raw: RawConfig = toml::from_str(EXAMPLE_CONFIG).map_err(|e| e.to_string())?;
    raw.links.robot.link = match (cell.simple_message_link(), robot_link) {
        (Some(link), _) => LinkConfig::SimpleMessage(link),
        (None, Some(link)) => link,
        (None, None) => LinkConfig::Tcp {
            address: cell.robot_addr().to_string(),
        },
    };
    if let Some(link) = followed {
        raw.links.robot = link.clone();
    }
    raw.links.sensor.address = cell.sensor_addr().to_string();
    if let Some(link) = gocator_link {
        raw.links.sensor.kind = link.kind;
        raw.links.sensor.address = link.address.clone();
        raw.links.sensor.gocator = link.gocator.clone();
    }
    raw.state.directory = if state_dir.is_absolute() {
        state_dir.to_path_buf()
    } else {
        std::env::current_dir()
            .map_err(|e| format!("the current directory: {e}"))?
            .join(state_dir)
    };
    raw.sim = Some(config.sim.clone());
    let body = toml::to_string(&raw).map_err(|e| e.to_string())?;
    Settings::from_raw(raw).map_err(|(path, message)| format!("{path}: {message}"))?;
    Ok(format!(
        "# scpcal daemon configuration for the simulated cell that `scpcal mock-cell` serves\n\
         # (written by `scpcal mock-cell --write-config`; run `scpcal serve --config FILE`).\n\
         # Every key: config/reference.toml (`scpcal config --defaults`).\n\
         # Units: millimetres and degrees. Poses use the convention \"trans-rz-ry-rx\":\n\
         # T = Trans(x, y, z) · Rz(rz) · Ry(ry) · Rx(rx).\n\n{body}"
    ))
}
