//! `scpcal mock-cell`: a simulated cell on real sockets, with a control port
//! (`protocol/mock-cell.md`) to move the jig, script faults and read the ground truth.

use super::{EXIT_CONFIG, EXIT_FAILURE};
use crate::core::jig::StringId;
use crate::mock::cell::{MockCell, MockCellConfig, RobotProtocol};
use std::io::Write;
use std::path::PathBuf;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};

#[derive(Debug, clap::Args)]
pub struct MockCellArgs {
    /// The cell as TOML with the fields of `MockCellConfig` (`[sim]`, `max_joint_speed_deg_s`,
    /// `settle_error_deg`, `serve_pty`, `[sensor]`); default: the seed paper's experiment.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Also serve the robot protocol on a pseudo-terminal.
    #[arg(long)]
    pub pty: bool,
    /// Address of the control port.
    #[arg(long, default_value = "127.0.0.1:0")]
    pub control: String,
    /// Also serve this controller program's protocol (the line protocol is always served):
    /// a vendor's ROS-Industrial simple_message server, or `ur` (a Universal Robots
    /// controller: RTDE and the secondary interface, `protocol/ur.md`), all moving the same
    /// simulated arm.
    #[arg(long, value_enum)]
    pub robot_protocol: Option<RobotProtocol>,
}

#[derive(Debug, thiserror::Error)]
pub enum MockCellCliError {
    #[error("{path}: {message}")]
    Config { path: PathBuf, message: String },
    #[error("mock cell: {0}")]
    Start(String),
}

impl MockCellCliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            MockCellCliError::Config { .. } => EXIT_CONFIG,
            MockCellCliError::Start(_) => EXIT_FAILURE,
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
        let cell = MockCell::start(&config).await.map_err(|e| start(&e))?;
        let control = tokio::net::TcpListener::bind(&args.control)
            .await
            .map_err(|e| start(&e))?;
        let mut endpoints = serde_json::json!({
            "robot": cell.robot_addr().to_string(),
            "robot_pty": cell.robot_pty_path(),
            "sensor": cell.sensor_addr().to_string(),
            "control": control.local_addr().map_err(|e| start(&e))?.to_string(),
        });
        if let Some((motion, state)) = cell.robot_simple_message_addrs() {
            endpoints["robot_motion"] = motion.to_string().into();
            endpoints["robot_state"] = state.to_string().into();
        }
        // Kept for as long as the cell runs.
        let _ur_server = match config.robot_protocol {
            RobotProtocol::Ur => {
                let ur = crate::mock::ur::MockUr::new(cell.robot.clone(), Default::default());
                let server = ur.serve().await.map_err(|e| start(&e))?;
                endpoints["ur_rtde"] = server.rtde_addr().to_string().into();
                endpoints["ur_script"] = server.script_addr().to_string().into();
                Some((ur, server))
            }
            _ => None,
        };
        let _ = writeln!(out, "{endpoints}");
        let _ = out.flush();
        let cell = std::sync::Arc::new(cell);
        loop {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => break,
                accepted = control.accept() => {
                    if let Ok((stream, _)) = accepted {
                        tokio::spawn(control_connection(stream, cell.clone()));
                    }
                }
            }
        }
        Ok(())
    })
}

/// Longest control line; longer ones close the connection.
const MAX_CONTROL_LINE: u64 = 1024;

async fn control_connection(stream: tokio::net::TcpStream, cell: std::sync::Arc<MockCell>) {
    let (read, mut write) = stream.into_split();
    let mut lines = BufReader::new(read);
    loop {
        let mut line = Vec::new();
        let mut limited = (&mut lines).take(MAX_CONTROL_LINE);
        match limited.read_until(b'\n', &mut line).await {
            Ok(0) | Err(_) => return,
            Ok(_) if !line.ends_with(b"\n") && line.len() as u64 >= MAX_CONTROL_LINE => {
                let _ = write.write_all(b"err line too long\n").await;
                return;
            }
            Ok(_) => {}
        }
        let reply = control_command(&String::from_utf8_lossy(&line), &cell);
        if write
            .write_all(format!("{reply}\n").as_bytes())
            .await
            .is_err()
        {
            return;
        }
    }
}

/// One control command (see `protocol/mock-cell.md`); the reply line without its newline.
pub fn control_command(line: &str, cell: &MockCell) -> String {
    let words: Vec<&str> = line.split_whitespace().collect();
    let on_off = |w: Option<&&str>| match w.copied() {
        Some("on") => Some(true),
        Some("off") => Some(false),
        _ => None,
    };
    let placement = |p: usize| format!("placement {p} {}", cell.world.truth.placements[p].name);
    match words.as_slice() {
        [] => "err empty command".into(),
        ["truth"] => match serde_json::to_string(&cell.truth()) {
            Ok(t) => format!("ok {t}"),
            Err(e) => format!("err {e}"),
        },
        ["placement"] => format!("ok {}", placement(cell.placement())),
        ["next-placement"] => match cell.next_placement() {
            Some(p) => format!("ok {}", placement(p)),
            None => "err the jig is at the last placement".into(),
        },
        ["joints"] => format!("ok {:?}", cell.robot.actual_joints_deg()),
        ["estop", w] | ["servo", w] | ["robot-silent", w] | ["never-settle", w] | ["sensor-silent", w] => {
            let Some(v) = on_off(Some(w)) else {
                return format!("err `{}` takes on or off", words[0]);
            };
            match words[0] {
                "estop" => cell.robot.with_state(|s| s.estop = v),
                "servo" => cell.robot.with_state(|s| s.servo_on = v),
                "robot-silent" => cell.robot.faults(|f| f.silent = v),
                "never-settle" => cell.robot.faults(|f| f.never_settle = v),
                _ => cell.sensor.faults().set_silent(v),
            }
            "ok".into()
        }
        ["fault", code] => match code.parse::<u32>() {
            Ok(c) => {
                cell.robot.with_state(|s| s.fault_code = c);
                "ok".into()
            }
            Err(_) => "err fault takes a number (0 clears)".into(),
        },
        ["miss-triggers", n] => match n.parse::<u32>() {
            Ok(n) => {
                cell.sensor.faults().miss_triggers(n);
                "ok".into()
            }
            Err(_) => "err miss-triggers takes a count".into(),
        },
        ["missing-string", s] => {
            let id = if *s == "none" { None } else { StringId::from_key(s) };
            if id.is_none() && *s != "none" {
                return "err missing-string takes A, Bp, B, Cp, C or none".into();
            }
            cell.sensor.faults().missing_string(id);
            "ok".into()
        }
        ["drop-links"] => {
            cell.robot.drop_links();
            cell.sensor.faults().drop_link();
            "ok".into()
        }
        ["help"] => "ok truth placement next-placement joints estop|servo|robot-silent|never-settle|sensor-silent on|off fault N miss-triggers N missing-string ID|none drop-links".into(),
        _ => format!("err unknown command `{}` (try help)", words[0]),
    }
}
