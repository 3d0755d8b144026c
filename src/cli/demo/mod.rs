//! `scpcal demo`: the whole product on the built-in simulated cell, in one process.
//!
//! The mock cell serves the robot and sensor protocols on 127.0.0.1; the daemon runs against
//! it over those real sockets, exactly as `scpcal serve` would; the demo then acts as the
//! operator over the operator port: start, move the jig when asked, accept. At the end it
//! prints the report and the error of the accepted SCP against the simulated ground truth.

mod modbus;
#[cfg(feature = "opcua")]
mod opcua;
mod outcome;
pub mod verify;

use crate::core::pose::Pose6;
use crate::daemon::api::{Command, Event, Phase};
use crate::daemon::config::{RawConfig, Settings};
use crate::daemon::operator::protocol::StreamLine;
use crate::daemon::operator::{OperatorClient, OperatorConfig};
use crate::daemon::service;
use crate::devices::robot::LinkConfig;
use crate::devices::robot::UrLinkConfig;
use crate::mock::cell::{MockCell, MockCellConfig, RobotProtocol};
use crate::mock::ur::MockUr;
pub use outcome::DemoError;
use outcome::{err, Finished};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// The documented example configuration: the demo runs its default campaign.
const EXAMPLE_CONFIG: &str = include_str!("../../../config/scpcal.toml");

#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// State directory for the demo's daemon (default: a fresh temporary directory).
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Seed of the simulated cell.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Joint speed of the simulated controller at 100 %, deg/s (lower it for realistic motion
    /// times).
    #[arg(long, default_value_t = 3000.0)]
    pub joint_speed_deg_s: f64,
    /// Print the final result as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// The controller program the simulated robot behaves as; the daemon speaks its protocol:
    /// `line` (`protocol/robot.md`), a vendor's simple_message server
    /// (`protocol/simple-message.md`), `ur` (URScript and RTDE, `protocol/ur.md`) or a KUKA
    /// controller, `kuka-eki` / `kuka-kvp` (`protocol/kuka.md`).
    #[arg(long, value_enum, default_value_t = RobotProtocol::Line)]
    pub robot_protocol: RobotProtocol,
    /// The sensor link: `tcp` (protocol/sensor.md to the built-in mock), `genicam` (GigE
    /// Vision on 127.0.0.1 to aravis's device emulator; needs the cargo feature `genicam`) or
    /// `gocator` (the Gocator Protocol to the mock Gocator, protocol/gocator.md).
    #[arg(long, value_enum, default_value_t = DemoSensor::Tcp)]
    pub sensor: DemoSensor,
    /// After accepting, knock the simulated sensor on the flange by DX,DY,DZ (mm),DRX,DRY,DRZ
    /// (degrees), run `verify` and print its verdict and estimated SCP change as the last
    /// lines (`--json`: the member `verify`). `0,0,0,0,0,0` verifies an untouched sensor.
    #[arg(long, value_name = "DX,DY,DZ,DRX,DRY,DRZ", value_parser = verify::parse_bump, allow_hyphen_values = true)]
    pub bump_sensor: Option<Pose6>,
    /// The interface the demo drives the campaign through: the operator port, or as a PLC
    /// would, the Modbus TCP register map (`protocol/modbus.md`) or, in a build with the
    /// feature `opcua`, the OPC UA server (`protocol/opcua.md`).
    #[arg(long, value_enum, default_value_t = DemoVia::Operator)]
    pub via: DemoVia,
}

/// Which interface starts the campaign, answers the jig handshake and accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DemoVia {
    Operator,
    Modbus,
    #[cfg(feature = "opcua")]
    Opcua,
}

/// Which sensor link the demo's daemon uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DemoSensor {
    Tcp,
    Genicam,
    Gocator,
}

/// The GenICam emulator for `--sensor genicam`, serving the cell's profiles; `None` for TCP.
#[cfg(feature = "genicam")]
fn genicam_peer(
    cell: &MockCell,
    cell_config: &MockCellConfig,
    args: &DemoArgs,
    raw: &mut RawConfig,
) -> Result<Option<crate::mock::genicam::GenicamPeer>, DemoError> {
    use crate::devices::sensor::SensorKind;
    use crate::mock::genicam::{GenicamPeer, GenicamPeerConfig};
    if args.sensor != DemoSensor::Genicam {
        return Ok(None);
    }
    let peer = GenicamPeer::start(
        cell.crossing_source(),
        &GenicamPeerConfig {
            style: cell_config.sensor.style.clone(),
            seed: cell_config.sensor.seed,
            ..GenicamPeerConfig::default()
        },
    )
    .map_err(err)?;
    raw.links.sensor.kind = SensorKind::Genicam;
    raw.links.sensor.address = "ip:127.0.0.1".into();
    raw.links.sensor.genicam = Some(Default::default());
    Ok(Some(peer))
}

#[cfg(not(feature = "genicam"))]
fn genicam_peer(
    _: &MockCell,
    _: &MockCellConfig,
    args: &DemoArgs,
    _: &mut RawConfig,
) -> Result<Option<()>, DemoError> {
    match args.sensor {
        DemoSensor::Tcp | DemoSensor::Gocator => Ok(None),
        DemoSensor::Genicam => Err(err(
            "--sensor genicam needs a build with the cargo feature `genicam` (install libaravis-dev libusb-1.0-0-dev pkg-config, then `cargo build --release --features genicam`)",
        )),
    }
}

pub fn run(args: &DemoArgs, out: &mut dyn Write) -> Result<(), DemoError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(err)?;
    runtime.block_on(demo(args, out))
}

async fn demo(args: &DemoArgs, out: &mut dyn Write) -> Result<(), DemoError> {
    let mut cell_config = MockCellConfig::default();
    cell_config.sim.seed = args.seed;
    cell_config.max_joint_speed_deg_s = args.joint_speed_deg_s;
    cell_config.robot_protocol = args.robot_protocol;
    // Faster than the real servers' ~10 Hz, so that settling on consecutive STATUS messages
    // does not dominate the demo's time.
    cell_config.state_period_ms = 20;
    // On its own thread, like the devices it stands for.
    let cell = MockCell::start_on_own_thread(&cell_config)
        .await
        .map_err(err)?;

    let temp = tempdir()?;
    let state_dir = args.state_dir.clone().unwrap_or_else(|| temp.clone());
    let mut raw: RawConfig = toml::from_str(EXAMPLE_CONFIG).map_err(err)?;
    raw.links.robot.link = match cell.simple_message_link() {
        Some(link) => LinkConfig::SimpleMessage(link),
        None => LinkConfig::Tcp {
            address: cell.robot_addr().to_string(),
        },
    };
    // Kept until the demo ends.
    let _ur = match args.robot_protocol {
        RobotProtocol::Ur => {
            let ur = MockUr::new(cell.robot.clone(), Default::default());
            let server = ur.serve_on_own_thread().map_err(err)?;
            raw.links.robot.link = LinkConfig::Ur(UrLinkConfig {
                rtde_port: server.rtde_addr.port(),
                script_port: server.script_addr.port(),
                // The simulated arm's maximum, so the campaign's percentages mean the same.
                max_joint_speed_deg_s: args.joint_speed_deg_s,
                max_joint_accel_deg_s2: (20.0 * args.joint_speed_deg_s).min(100_000.0),
                // The mock controller shares this machine's cores with the daemon: on a loaded
                // machine its RTDE may show the program running later than a real controller's
                // would (the 1 s default was missed once in five suite runs at load 13).
                accept_timeout_ms: 5_000,
                ..UrLinkConfig::new("127.0.0.1")
            });
            Some(server)
        }
        _ => None,
    };
    // Kept until the demo ends.
    let _kuka = kuka_peer(&cell, args.robot_protocol, &mut raw.links.robot.link)?;
    raw.links.sensor.address = cell.sensor_addr().to_string();
    // Dropped after the daemon, at the end of this function.
    let _genicam = genicam_peer(&cell, &cell_config, args, &mut raw)?;
    let gocator = match args.sensor {
        DemoSensor::Gocator => {
            let mock = crate::cli::gocator_peer::start(cell.crossing_source(), &cell_config)
                .await
                .map_err(err)?;
            let standoff = crate::cli::gocator_peer::standoff_mm(&cell_config);
            crate::cli::gocator_peer::point_link_at(&mock, standoff, &mut raw.links.sensor);
            Some(mock)
        }
        _ => None,
    };
    raw.state.directory = state_dir.clone();
    raw.operator = OperatorConfig::default();
    let modbus_listener = match args.via {
        DemoVia::Modbus => {
            let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
                .await
                .map_err(err)?;
            raw.modbus = crate::daemon::plc::modbus::ModbusConfig {
                enabled: true,
                listen: listener.local_addr().map_err(err)?,
                ..Default::default()
            };
            Some(listener)
        }
        _ => None,
    };
    let modbus_addr = modbus_listener.as_ref().and_then(|l| l.local_addr().ok());
    let opcua_listener = opcua_listener(args.via, &state_dir, &mut raw).await?;
    let opcua_url = opcua_listener
        .as_ref()
        .and_then(|l| l.local_addr().ok())
        .map(|a| format!("opc.tcp://{a}/"));
    raw.sim = Some(cell_config.sim.clone());
    let config_text = toml::to_string(&raw).map_err(err)?;
    let settings = Arc::new(
        Settings::from_raw(raw).map_err(|(path, message)| err(format!("{path}: {message}")))?,
    );

    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(err)?;
    let operator_addr = listener.local_addr().map_err(err)?;
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let daemon = tokio::spawn(service::run_with_plc(
        settings,
        config_text,
        listener,
        service::PlcListeners {
            modbus: modbus_listener,
            opcua: opcua_listener,
        },
        stop_rx,
    ));
    // With --json, stdout carries the JSON document only; the progress goes to stderr.
    let mut stderr = std::io::stderr();
    let outcome = {
        let progress: &mut dyn Write = if args.json { &mut stderr } else { &mut *out };
        match writeln!(
            progress,
            "simulated cell: robot {} sensor {}; daemon operator port {}; state {}",
            cell.robot_addr(),
            match args.sensor {
                DemoSensor::Tcp => cell.sensor_addr().to_string(),
                DemoSensor::Genicam => "GigE Vision 127.0.0.1 (aravis emulator)".to_string(),
                DemoSensor::Gocator => match &gocator {
                    Some(g) => format!("Gocator control {}", g.addrs().control),
                    None => String::new(),
                },
            },
            operator_addr,
            state_dir.display()
        ) {
            Ok(()) => match match (modbus_addr, &opcua_url) {
                (Some(modbus), _) => {
                    modbus::drive(&cell, modbus, &operator_addr.to_string(), progress).await
                }
                (None, Some(url)) => {
                    drive_opcua(&cell, url, &state_dir, &operator_addr.to_string(), progress).await
                }
                (None, None) => drive(&cell, &operator_addr.to_string(), progress).await,
            } {
                Ok(mut finished) => match &args.bump_sensor {
                    Some(bump) => {
                        verify::bump_and_verify(&cell, &operator_addr.to_string(), bump, progress)
                            .await
                            .map(|v| {
                                finished.verify = Some(v);
                                finished
                            })
                    }
                    None => Ok(finished),
                },
                Err(e) => Err(e),
            },
            Err(e) => Err(err(e)),
        }
    };
    let _ = stop_tx.send(true);
    let _ = tokio::time::timeout(Duration::from_secs(15), daemon).await;
    let printed = outcome.and_then(|finished| {
        let truth = cell.truth().sensor;
        if args.json {
            print_json(&finished, &truth, out)
        } else {
            print_text(&finished, &truth, &state_dir, out)
        }
    });
    if args.state_dir.is_none() {
        let _ = std::fs::remove_dir_all(&temp);
    }
    printed
}

/// `--via opcua`: the OPC UA listener on a free loopback port, `[opcua]` set for it
/// (security `None` on loopback, the demo's one user, anonymous refused).
#[cfg(feature = "opcua")]
async fn opcua_listener(
    via: DemoVia,
    state_dir: &Path,
    raw: &mut crate::daemon::config::RawConfig,
) -> Result<Option<tokio::net::TcpListener>, DemoError> {
    if via != DemoVia::Opcua {
        return Ok(None);
    }
    std::fs::create_dir_all(state_dir).map_err(err)?;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .map_err(err)?;
    raw.opcua = crate::daemon::plc::opcua::OpcuaConfig {
        enabled: true,
        listen: listener.local_addr().map_err(err)?,
        allow_security_none: true,
        anonymous: crate::daemon::plc::opcua::settings::AnonymousAccess::None,
        users_file: Some(opcua::users_file(state_dir)?),
        ..Default::default()
    };
    Ok(Some(listener))
}

#[cfg(not(feature = "opcua"))]
async fn opcua_listener(
    _via: DemoVia,
    _state_dir: &Path,
    _raw: &mut crate::daemon::config::RawConfig,
) -> Result<Option<tokio::net::TcpListener>, DemoError> {
    Ok(None)
}

#[cfg(feature = "opcua")]
async fn drive_opcua(
    cell: &MockCell,
    url: &str,
    state_dir: &Path,
    operator: &str,
    out: &mut dyn Write,
) -> Result<Finished, DemoError> {
    let pki = state_dir.join("opcua-client-pki");
    opcua::drive(cell, url, &pki, operator, out).await
}

#[cfg(not(feature = "opcua"))]
async fn drive_opcua(
    _cell: &MockCell,
    _url: &str,
    _state_dir: &Path,
    _operator: &str,
    _out: &mut dyn Write,
) -> Result<Finished, DemoError> {
    Err(err("this scpcal was built without the `opcua` feature"))
}

/// The mock KUKA controller for `--robot-protocol kuka-eki|kuka-kvp`, and the link to it.
fn kuka_peer(
    cell: &MockCell,
    protocol: RobotProtocol,
    link: &mut LinkConfig,
) -> Result<Option<crate::mock::kuka::MockKukaThread>, DemoError> {
    use crate::devices::robot::kuka::{KukaEkiLink, KukaKvpLink};
    use crate::mock::kuka::{KukaPath, MockKuka};
    let path = match protocol {
        RobotProtocol::KukaEki => KukaPath::Eki,
        RobotProtocol::KukaKvp => KukaPath::Kvp,
        _ => return Ok(None),
    };
    let kuka = MockKuka::new(cell.robot.clone(), Default::default());
    let server = kuka.serve_on_own_thread(path).map_err(err)?;
    let host = server.addr.ip().to_string();
    *link = match path {
        KukaPath::Eki => LinkConfig::KukaEki(KukaEkiLink {
            port: server.addr.port(),
            ..KukaEkiLink::new(host)
        }),
        KukaPath::Kvp => LinkConfig::KukaKvp(KukaKvpLink {
            port: server.addr.port(),
            ..KukaKvpLink::new(host)
        }),
    };
    Ok(Some(server))
}

/// The identified SCP's error against the simulated truth: position (mm) and rx, ry, rz (deg).
fn error_against(sensor: &Pose6, truth: &Pose6) -> (f64, [f64; 3]) {
    let d_pos = ((sensor.x - truth.x).powi(2)
        + (sensor.y - truth.y).powi(2)
        + (sensor.z - truth.z).powi(2))
    .sqrt();
    (
        d_pos,
        [
            sensor.rx - truth.rx,
            sensor.ry - truth.ry,
            sensor.rz - truth.rz,
        ],
    )
}

/// The result's verdict as text lines (`verdict: pass|fail` and one line per reason), when
/// the result carries one (as `{verdict, reasons}` or as a bare word).
pub fn verdict_lines(result: &serde_json::Value) -> Option<Vec<String>> {
    let v = [
        &result["result"]["report"]["verdict"],
        &result["result"]["verdict"],
        &result["verdict"],
    ]
    .into_iter()
    .find(|v| !v.is_null())?;
    let (word, reasons) = match v {
        serde_json::Value::String(word) => (word.as_str(), &serde_json::Value::Null),
        serde_json::Value::Object(o) => (o.get("verdict")?.as_str()?, &v["reasons"]),
        _ => return None,
    };
    let mut lines = vec![format!("verdict: {word}")];
    if let Some(reasons) = reasons.as_array() {
        lines.extend(
            reasons
                .iter()
                .filter_map(|r| r.as_str())
                .map(|r| format!("  - {r}")),
        );
    }
    Some(lines)
}

fn print_json(finished: &Finished, truth: &Pose6, out: &mut dyn Write) -> Result<(), DemoError> {
    let (d_pos, d_ang) = error_against(&finished.sensor, truth);
    let summary = serde_json::json!({
        "result": finished.result["result"],
        "accepted": finished.accepted,
        "truth": truth,
        "error": {"position_mm": d_pos, "rx_deg": d_ang[0], "ry_deg": d_ang[1], "rz_deg": d_ang[2]},
        "campaign_s": finished.campaign_s,
    });
    let summary = verify::with_verify_members(summary, finished.verify.as_ref());
    writeln!(
        out,
        "{}",
        serde_json::to_string_pretty(&summary).map_err(err)?
    )
    .map_err(err)
}

fn print_text(
    finished: &Finished,
    truth: &Pose6,
    state_dir: &std::path::Path,
    out: &mut dyn Write,
) -> Result<(), DemoError> {
    let Finished {
        result,
        accepted,
        sensor,
        verify,
        ..
    } = finished;
    let campaign = result["campaign"].as_str().unwrap_or_default();
    let report = crate::daemon::store::Store::open(state_dir)
        .ok()
        .and_then(|s| std::fs::read_to_string(s.campaign_dir(campaign).join("report.txt")).ok())
        .unwrap_or_default();
    writeln!(out, "\n{report}").map_err(err)?;
    writeln!(
        out,
        "accepted calibration {}",
        accepted["calibration"].as_str().unwrap_or("?")
    )
    .map_err(err)?;
    writeln!(
        out,
        "identified  (trans-rz-ry-rx): x {:9.4} y {:9.4} z {:9.4} mm  rx {:8.4} ry {:8.4} rz {:8.4} deg",
        sensor.x, sensor.y, sensor.z, sensor.rx, sensor.ry, sensor.rz
    )
    .map_err(err)?;
    writeln!(
        out,
        "ground truth (trans-rz-ry-rx): x {:9.4} y {:9.4} z {:9.4} mm  rx {:8.4} ry {:8.4} rz {:8.4} deg",
        truth.x, truth.y, truth.z, truth.rx, truth.ry, truth.rz
    )
    .map_err(err)?;
    for line in verdict_lines(result).unwrap_or_default() {
        writeln!(out, "{line}").map_err(err)?;
    }
    let (d_pos, d_ang) = error_against(sensor, truth);
    writeln!(
        out,
        "error against the simulated truth: position {d_pos:.4} mm, rx {:+.4} ry {:+.4} rz {:+.4} deg",
        d_ang[0], d_ang[1], d_ang[2]
    )
    .map_err(err)?;
    match verify {
        Some(v) => verify::print_text(v, finished.campaign_s, out),
        None => Ok(()),
    }
}

/// A phase as words (`waiting for jig`), not as the Rust name.
pub(super) fn phase_words(phase: Phase) -> String {
    serde_json::to_value(phase)
        .ok()
        .and_then(|v| v.as_str().map(|s| s.replace('_', " ")))
        .unwrap_or_else(|| format!("{phase:?}"))
}

/// Acts as the operator: start, follow, move the jig when asked, accept.
async fn drive(cell: &MockCell, addr: &str, out: &mut dyn Write) -> Result<Finished, DemoError> {
    let mut control = OperatorClient::connect(addr).await.map_err(err)?;
    let mut events = OperatorClient::connect(addr)
        .await
        .map_err(err)?
        .subscribe()
        .await
        .map_err(err)?;
    let campaign_started = std::time::Instant::now();
    let started = control
        .call(Command::Start { campaign: None })
        .await
        .map_err(err)?;
    writeln!(
        out,
        "started campaign {}",
        started["campaign"].as_str().unwrap_or("?")
    )
    .map_err(err)?;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(300);
    loop {
        let line = tokio::time::timeout_at(deadline, events.next())
            .await
            .map_err(|_| err("the campaign did not finish within 300 s"))?
            .map_err(err)?;
        let Some(line) = line else {
            return Err(err("the daemon closed the event stream"));
        };
        match line {
            StreamLine::Engine(Event::Sample {
                id,
                samples,
                planned,
                ..
            }) => {
                writeln!(out, "  sample {id:<6} saved  ({samples}/{planned})").map_err(err)?;
            }
            StreamLine::Engine(Event::Skipped { pose, reason, .. }) => {
                writeln!(out, "  pose   {pose:<6} skipped: {reason}").map_err(err)?;
            }
            StreamLine::Engine(Event::Phase { phase, reason, .. }) => {
                writeln!(
                    out,
                    "phase: {}{}",
                    phase_words(phase),
                    reason.map(|r| format!(" ({r})")).unwrap_or_default()
                )
                .map_err(err)?;
                match phase {
                    Phase::WaitingForJig => {
                        let p = cell
                            .next_placement()
                            .ok_or_else(|| err("no further jig placement in the simulated cell"))?;
                        writeln!(
                            out,
                            "operator: jig moved to placement {}",
                            cell.world.truth.placements[p].name
                        )
                        .map_err(err)?;
                        control.call(Command::Continue).await.map_err(err)?;
                    }
                    Phase::AwaitingDecision => break,
                    Phase::Paused | Phase::Failed | Phase::Aborted => {
                        return Err(err(format!("the campaign stopped: {}", phase_words(phase))));
                    }
                    _ => {}
                }
            }
            _ => {}
        }
    }
    let campaign_s = campaign_started.elapsed().as_secs_f64();
    let result = control
        .call(Command::Result { campaign: None })
        .await
        .map_err(err)?;
    // A result that fails its verdict is refused by `accept`: the demo says so and accepts
    // it anyway, as an operator would with `ctl accept --force`, so the walk-through ends.
    let accepted = match control.call(Command::Accept { force: false }).await {
        Ok(accepted) => accepted,
        Err(refused) => {
            writeln!(out, "accept refused ({refused}); accepting with --force").map_err(err)?;
            control
                .call(Command::Accept { force: true })
                .await
                .map_err(err)?
        }
    };
    let sensor: Pose6 =
        serde_json::from_value(result["result"]["report"]["sensor"].clone()).map_err(err)?;
    Ok(Finished {
        result,
        accepted,
        sensor,
        campaign_s,
        verify: None,
    })
}

/// A fresh private directory under the system temp dir.
fn tempdir() -> Result<PathBuf, DemoError> {
    let base = std::env::temp_dir();
    for attempt in 0..100u32 {
        let dir = base.join(format!("scpcal-demo-{}-{attempt}", std::process::id()));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(err(format!("cannot create {}: {e}", dir.display()))),
        }
    }
    Err(err("cannot create a temporary state directory"))
}
