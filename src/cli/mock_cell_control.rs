//! The control port of `scpcal mock-cell` (`protocol/mock-cell.md`): one text command a line,
//! acting on the cell and on the peers it serves besides (a mock Gocator, a mock KUKA
//! controller). The robot commands reach every robot peer through the shared simulated arm;
//! the sensor commands act on the line-protocol sensor and, when served, on the Gocator.

use crate::core::jig::StringId;
use crate::devices::robot::kuka::state::KukaMode;
use crate::mock::cell::MockCell;
use crate::mock::gocator::MockGocatorFaults;
use crate::mock::kuka::MockKuka;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};

/// What the cell serves besides its own robot and sensor, for the commands that reach them.
#[derive(Clone, Default)]
pub struct CellPeers {
    /// `--sensor-protocol gocator`.
    pub gocator: Option<MockGocatorFaults>,
    /// `--robot-protocol kuka-eki|kuka-kvp`.
    pub kuka: Option<MockKuka>,
}

/// Longest control line; longer ones close the connection.
const MAX_CONTROL_LINE: u64 = 1024;

pub(super) async fn control_connection(
    stream: tokio::net::TcpStream,
    cell: std::sync::Arc<MockCell>,
    peers: CellPeers,
) {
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
        let reply = control_command_with(&String::from_utf8_lossy(&line), &cell, &peers);
        if write
            .write_all(format!("{reply}\n").as_bytes())
            .await
            .is_err()
        {
            return;
        }
    }
}

/// Six finite numbers, as a pose's components (mm, degrees).
fn six_numbers(words: &[&str]) -> Option<crate::core::pose::Pose6> {
    let v: Vec<f64> = words
        .iter()
        .map(|w| w.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect::<Option<_>>()?;
    let c: [f64; 6] = v.try_into().ok()?;
    Some(crate::core::verify::pose6(c))
}

/// One control command on a cell that serves nothing besides; the reply line without its
/// newline.
pub fn control_command(line: &str, cell: &MockCell) -> String {
    control_command_with(line, cell, &CellPeers::default())
}

/// One control command (see `protocol/mock-cell.md`); the reply line without its newline.
pub fn control_command_with(line: &str, cell: &MockCell, peers: &CellPeers) -> String {
    let words: Vec<&str> = line.split_whitespace().collect();
    let on_off = |w: Option<&&str>| match w.copied() {
        Some("on") => Some(true),
        Some("off") => Some(false),
        _ => None,
    };
    let count = |w: &str| w.parse::<u32>().ok();
    // The sensor faults act on every sensor the cell serves.
    let sensors = |f: &dyn Fn(&crate::mock::sensor::MockSensorFaults)| f(&cell.sensor.faults());
    let gocator = |f: &dyn Fn(&MockGocatorFaults)| {
        if let Some(g) = &peers.gocator {
            f(g)
        }
    };
    let placement = |p: usize| format!("placement {p} {}", cell.world.truth.placements[p].name);
    let robot_command = matches!(
        words.first().copied(),
        Some("estop" | "servo" | "fault" | "robot-silent" | "never-settle")
    );
    if robot_command && cell.follower().is_some() {
        return format!(
            "err `{}`: this cell serves the sensor only; the robot it follows is not simulated here",
            words[0]
        );
    }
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
        ["first-placement"] => {
            cell.move_jig_to(0);
            format!("ok {}", placement(0))
        }
        ["joints"] => format!("ok {:?}", cell.robot.actual_joints_deg()),
        ["estop", w] | ["servo", w] | ["robot-silent", w] | ["never-settle", w]
        | ["sensor-silent", w] | ["sensor-refuse", w] | ["aligned", w] => {
            let Some(v) = on_off(Some(w)) else {
                return format!("err `{}` takes on or off", words[0]);
            };
            match words[0] {
                "estop" => cell.robot.with_state(|s| s.estop = v),
                "servo" => cell.robot.with_state(|s| s.servo_on = v),
                "robot-silent" => cell.robot.faults(|f| f.silent = v),
                "never-settle" => cell.robot.faults(|f| f.never_settle = v),
                "sensor-silent" => {
                    sensors(&|s| s.set_silent(v));
                    gocator(&|g| g.set_silent(v));
                }
                "sensor-refuse" => {
                    sensors(&|s| s.refuse_connections(v));
                    gocator(&|g| g.refuse_connections(v));
                }
                _ => match &peers.gocator {
                    Some(g) => g.set_aligned(v),
                    None => return "err `aligned` needs --sensor-protocol gocator".into(),
                },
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
        ["miss-triggers", n] | ["stale-frames", n] | ["sensor-garbage", n] => {
            let Some(n) = count(n) else {
                return format!("err `{}` takes a count", words[0]);
            };
            match words[0] {
                "miss-triggers" => {
                    sensors(&|s| s.miss_triggers(n));
                    gocator(&|g| g.miss_triggers(n));
                }
                "stale-frames" => {
                    sensors(&|s| s.repeat_frames(n));
                    gocator(&|g| g.repeat_frames(n));
                }
                _ => {
                    sensors(&|s| s.send_garbage(n as usize));
                    gocator(&|g| g.send_garbage(n as usize));
                }
            }
            "ok".into()
        }
        ["missing-string", s] => {
            let id = if *s == "none" { None } else { StringId::from_key(s) };
            if id.is_none() && *s != "none" {
                return "err missing-string takes A, Bp, B, Cp, C or none".into();
            }
            sensors(&|f| f.missing_string(id));
            gocator(&|g| g.missing_string(id));
            "ok".into()
        }
        ["kuka-mode", m] => {
            let Some(kuka) = &peers.kuka else {
                return "err `kuka-mode` needs --robot-protocol kuka-eki or kuka-kvp".into();
            };
            let mode = KukaMode::from_krl(m);
            if mode == KukaMode::Unknown {
                return "err kuka-mode takes T1, T2, AUT or EX".into();
            }
            kuka.set_mode(mode);
            "ok".into()
        }
        ["kuka-override", pct] => {
            let Some(kuka) = &peers.kuka else {
                return "err `kuka-override` needs --robot-protocol kuka-eki or kuka-kvp".into();
            };
            match pct.parse::<i32>() {
                Ok(p) if (0..=100).contains(&p) => {
                    kuka.set_override(p);
                    "ok".into()
                }
                _ => "err kuka-override takes a percentage 0..100".into(),
            }
        }
        ["bump-sensor", rest @ ..] | ["creep-sensor", rest @ ..] => {
            let Some(offset) = six_numbers(rest) else {
                return format!(
                    "err `{}` takes six numbers: DX DY DZ mm, DRX DRY DRZ degrees{}",
                    words[0],
                    if words[0] == "creep-sensor" { " (per hour)" } else { "" }
                );
            };
            if words[0] == "bump-sensor" {
                cell.mount.bump(&offset);
            } else {
                cell.mount.creep(&offset);
            }
            match serde_json::to_string(&cell.truth().sensor) {
                Ok(t) => format!("ok sensor {t}"),
                Err(e) => format!("err {e}"),
            }
        }
        ["drop-links"] => {
            cell.robot.drop_links();
            cell.sensor.faults().drop_link();
            gocator(&|g| g.drop_link());
            "ok".into()
        }
        ["help"] => "ok truth placement next-placement first-placement joints estop|servo|robot-silent|never-settle|sensor-silent|sensor-refuse|aligned on|off fault N miss-triggers|stale-frames|sensor-garbage N missing-string ID|none kuka-mode T1|T2|AUT|EX kuka-override PCT bump-sensor|creep-sensor DX DY DZ DRX DRY DRZ drop-links".into(),
        _ => format!("err unknown command `{}` (try help)", words[0]),
    }
}
