//! The Modbus TCP register map (`protocol/modbus.md`) against a daemon on the mock cell: a
//! whole campaign driven as a PLC drives it, a PLC dropping its connection mid-campaign, STOP
//! honoured at once, refusals, and the document's example replayed on the live server.
//! (`modbus_python.rs` checks the same map with an independent client, pymodbus.)

use crate::harness::{config, start_cell, until, RobotLink, PATIENCE, QUICK};
use scpcal::daemon::api::{Command, Status};
use scpcal::daemon::config::{RawConfig, Settings};
use scpcal::daemon::job::{JobCommand, JobState, ResultCode};
use scpcal::daemon::operator::OperatorClient;
use scpcal::daemon::plc::modbus::client::{Inputs, JobClient, ModbusClientError};
use scpcal::daemon::plc::modbus::map::{ir, CommandStatus};
use scpcal::daemon::plc::modbus::ModbusConfig;
use scpcal::daemon::service::{self, ServeError};
use scpcal::daemon::store::Store;
use scpcal::mock::cell::MockCell;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// A daemon in this process with its operator port and its Modbus server, both on free
/// loopback ports.
pub struct PlcDaemon {
    pub operator: SocketAddr,
    pub modbus: SocketAddr,
    pub state_dir: PathBuf,
    stop: watch::Sender<bool>,
    task: JoinHandle<Result<(), ServeError>>,
}

impl PlcDaemon {
    pub async fn start(mut raw: RawConfig) -> PlcDaemon {
        let modbus_listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let modbus = modbus_listener.local_addr().unwrap();
        raw.modbus = ModbusConfig {
            enabled: true,
            listen: modbus,
            ..ModbusConfig::default()
        };
        let text = toml::to_string(&raw).unwrap();
        let state_dir = raw.state.directory.clone();
        let settings =
            Arc::new(Settings::from_raw(raw).unwrap_or_else(|(p, m)| panic!("config: {p}: {m}")));
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let operator = listener.local_addr().unwrap();
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(service::run_with(
            settings,
            text,
            listener,
            Some(modbus_listener),
            stop_rx,
        ));
        PlcDaemon {
            operator,
            modbus,
            state_dir,
            stop,
            task,
        }
    }

    pub async fn stop(self) {
        let _ = self.stop.send(true);
        tokio::time::timeout(PATIENCE, self.task)
            .await
            .expect("the daemon stops in time")
            .expect("no panic")
            .expect("clean end");
    }

    pub async fn status(&self) -> serde_json::Value {
        let mut c = OperatorClient::connect(self.operator).await.unwrap();
        c.call(Command::Status).await.unwrap()
    }
}

/// Reads the registers every 20 ms until `want` holds (a PLC's cycle).
pub async fn wait_for(plc: &mut JobClient, what: &str, want: impl Fn(&Inputs) -> bool) -> Inputs {
    let deadline = tokio::time::Instant::now() + PATIENCE;
    loop {
        let inputs = plc.read().await.expect("registers");
        if want(&inputs) {
            return inputs;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{what}: still {:?}",
            &inputs.0[..16]
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

const LIMIT: Duration = Duration::from_secs(30);

fn state(s: JobState) -> impl Fn(&Inputs) -> bool {
    move |i| i.state() == s.code()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plc_runs_a_campaign_and_a_dropped_connection_pauses_nothing() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = PlcDaemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    let idle = plc.read().await.unwrap();
    assert_eq!(idle.state(), JobState::Idle.code());
    assert_eq!(idle.result_code(), ResultCode::None.code());
    let heartbeat = idle.get(ir::HEARTBEAT);

    // Accept before there is a result: refused with exception 06, nothing changes.
    match plc.send(JobCommand::Accept, None).await {
        Err(ModbusClientError::Exception(0x06, _)) => {}
        other => panic!("accept while idle: {other:?}"),
    }
    // The default campaign (the quick one is too short for its result to pass).
    let started = plc
        .command(JobCommand::Start, None, LIMIT)
        .await
        .expect("start");
    let job = started.job_id();
    assert!(job.ends_with("-default"), "{job}");
    // The PLC drops its connection (a cable pulled): the campaign goes on by itself.
    drop(plc);
    let store = Store::open(&daemon.state_dir).unwrap();
    // Samples are appended to the campaign journal (protocol/journal.md) as they are taken.
    let journal = store.journal_path(&job);
    until("a sample saved with no PLC connected", || {
        std::fs::read_to_string(&journal).is_ok_and(|t| t.contains("\"A-01\""))
    })
    .await;
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    loop {
        let inputs = wait_for(&mut plc, "a jig request or a result", |i| {
            i.state() == JobState::WaitingForJig.code() || i.state() == JobState::Deciding.code()
        })
        .await;
        assert_eq!(inputs.job_id(), job);
        if inputs.state() == JobState::Deciding.code() {
            break;
        }
        assert_ne!(inputs.flags() & 1, 0, "jig_move_requested");
        cell.next_placement().expect("a further placement");
        plc.command(JobCommand::JigMoved, None, LIMIT)
            .await
            .expect("jig moved");
    }
    let deciding = plc.read().await.unwrap();
    assert_eq!(deciding.result_code(), ResultCode::ResultPass.code());
    assert_eq!(deciding.result_job_id(), job);
    plc.command(JobCommand::Accept, None, LIMIT)
        .await
        .expect("accept");
    let done = wait_for(&mut plc, "done", state(JobState::Done)).await;
    assert_eq!(done.result_code(), ResultCode::Accepted.code());
    assert_ne!(done.get(ir::HEARTBEAT), heartbeat, "the heartbeat moves");

    // The figures are the stored result's, to float precision.
    let result = store.load_result(&job).unwrap().expect("result.json");
    let active = store.active().unwrap().expect("an active calibration");
    assert_eq!(done.calibration_id(), active.id);
    let scp = done.t_flange_sensor().expect("figures");
    let want = result.report.sensor;
    for (got, want) in [
        (scp.x, want.x),
        (scp.y, want.y),
        (scp.z, want.z),
        (scp.rx, want.rx),
        (scp.ry, want.ry),
        (scp.rz, want.rz),
    ] {
        assert!(
            (got - want).abs() <= 1e-4 * want.abs().max(1.0),
            "{got} vs {want}"
        );
    }
    assert_eq!(
        done.t_flange_sensor_std().is_some(),
        result.report.sensor_std().is_some()
    );
    let age = ((done.get(ir::CALIBRATION_AGE_S) as u32) << 16)
        | done.get(ir::CALIBRATION_AGE_S + 1) as u32;
    assert!(age < 60, "calibration age {age} s");

    // The operator port shows the same job.
    let status = daemon.status().await;
    assert_eq!(status["job"]["state"], "done", "{status}");
    assert_eq!(status["job"]["result_code"], "accepted");
    assert_eq!(status["job"]["calibration"]["id"], active.id.as_str());
    let _: Status = serde_json::from_value(status).expect("old members kept");
    // One campaign in all: no write started a second.
    assert_eq!(store.campaign_ids().unwrap(), vec![job]);
    daemon.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_over_modbus_is_honoured_at_once_and_a_left_register_starts_nothing() {
    // Slow motion, so that the STOP lands in the middle of a move.
    let cell: MockCell = start_cell(100.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = PlcDaemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    plc.command(JobCommand::Start, Some(QUICK), LIMIT)
        .await
        .expect("start");
    let robot = cell.robot.clone();
    until("a move under way", || robot.with_state(|s| s.in_motion())).await;
    let stops = cell.robot.counters().stops;
    plc.command(JobCommand::Stop, None, LIMIT)
        .await
        .expect("stop");
    assert!(
        cell.robot.counters().stops > stops,
        "a STOP reached the controller"
    );
    let paused = wait_for(&mut plc, "paused", state(JobState::Error)).await;
    assert_eq!(paused.result_code(), ResultCode::Paused.code());
    assert_ne!(paused.flags() & 4, 0, "resumable");
    let moves = cell.robot.counters().moves_received;
    // Another connection (the PLC after a reconnect): a STOP with nothing running is
    // carried out and leaves the paused job as it is.
    let mut again = JobClient::connect(daemon.modbus).await.unwrap();
    let inputs = again
        .command(JobCommand::Stop, None, LIMIT)
        .await
        .expect("stop again");
    assert_eq!(inputs.get(ir::COMMAND_STATUS), CommandStatus::Done as u16);
    assert_eq!(again.read().await.unwrap().state(), JobState::Error.code());
    // Abort ends the job; a second abort is the engine's wrong_phase, shown in the status.
    again
        .command(JobCommand::Abort, None, LIMIT)
        .await
        .expect("abort");
    wait_for(&mut again, "aborted", state(JobState::Aborted)).await;
    match again.command(JobCommand::Resume, None, LIMIT).await {
        Err(ModbusClientError::Exception(0x06, _)) => {}
        other => panic!("resume an aborted job: {other:?}"),
    }
    assert_eq!(
        cell.robot.counters().moves_received,
        moves,
        "nothing moved after the stop"
    );
    daemon.stop().await;
}

/// The transcript of `protocol/modbus.md`, replayed on a live daemon (idle, on the mock
/// cell): every request is sent as written, every reply compared (`*` matches any register).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_documented_example_holds_on_the_live_server() {
    use tokio_modbus::client::{Reader, Writer};
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/modbus.md"))
        .unwrap();
    let block = doc
        .split("```modbus-transcript\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("a modbus-transcript block in protocol/modbus.md");
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = PlcDaemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut ctx = tokio_modbus::client::tcp::connect(daemon.modbus)
        .await
        .unwrap();
    let mut lines = block.lines().filter(|l| !l.trim().is_empty());
    let mut checked = 0;
    while let Some(request) = lines.next() {
        let reply = lines.next().expect("a reply line after each request");
        let words: Vec<&str> = request
            .strip_prefix("> ")
            .expect("a request line starts with `> `")
            .split_whitespace()
            .collect();
        let expected = reply.strip_prefix("< ").expect("`< ` reply");
        let num = |s: &str| s.parse::<u16>().unwrap_or_else(|_| panic!("number: {s}"));
        let answer: Result<Vec<u16>, u8> = match words[0] {
            "read_input" => ctx
                .read_input_registers(num(words[1]), num(words[2]))
                .await
                .unwrap()
                .map_err(u8::from),
            "read_holding" => ctx
                .read_holding_registers(num(words[1]), num(words[2]))
                .await
                .unwrap()
                .map_err(u8::from),
            "write" => {
                let values: Vec<u16> = words[2..].iter().map(|w| num(w)).collect();
                ctx.write_multiple_registers(num(words[1]), &values)
                    .await
                    .unwrap()
                    .map(|()| Vec::new())
                    .map_err(u8::from)
            }
            other => panic!("unknown request `{other}`"),
        };
        let got = match &answer {
            Ok(v) if v.is_empty() => "ok".to_string(),
            Ok(v) => v.iter().map(u16::to_string).collect::<Vec<_>>().join(" "),
            Err(code) => format!("exception {code:02}"),
        };
        let matches = expected.split_whitespace().count() == got.split_whitespace().count()
            && expected
                .split_whitespace()
                .zip(got.split_whitespace())
                .all(|(e, g)| e == "*" || e == g);
        assert!(
            matches,
            "{request}\n  documented: {expected}\n  live: {got}"
        );
        checked += 1;
        // A command goes to the engine on its own task: let it answer before the next line
        // reads its status.
        if words[0] == "write" && words[1] == "0" {
            let deadline = tokio::time::Instant::now() + PATIENCE;
            loop {
                let r = ctx
                    .read_input_registers(ir::COMMAND_STATUS, 1)
                    .await
                    .unwrap()
                    .unwrap();
                if r[0] != CommandStatus::Pending as u16 {
                    break;
                }
                assert!(
                    tokio::time::Instant::now() < deadline,
                    "{request}: still pending"
                );
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }
    assert!(checked >= 10, "the example has {checked} exchanges");
    daemon.stop().await;
}

/// `scpcal demo --via modbus` runs the demo campaign through the register map and ends with
/// the operator demo's last line: the same campaign, the same result (read back as f32).
#[test]
fn the_demo_via_modbus_ends_as_the_operator_demo_does() {
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
            .args(args)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "{args:?}: {out:?}");
        stdout
    };
    let modbus = run(&["demo", "--via", "modbus"]);
    let operator = run(&["demo"]);
    assert!(modbus.contains("PLC: jig moved to placement B"), "{modbus}");
    assert!(
        modbus.contains("job: deciding (result code 10)"),
        "{modbus}"
    );
    assert!(
        modbus.contains("accepted calibration cal-000001"),
        "{modbus}"
    );
    let position = |text: &str| -> f64 {
        let last = text.lines().last().unwrap_or_default();
        let rest = last
            .strip_prefix("error against the simulated truth: position ")
            .unwrap_or_else(|| panic!("last line: {last}"));
        rest.split_whitespace().next().unwrap().parse().unwrap()
    };
    let (over_modbus, over_operator) = (position(&modbus), position(&operator));
    assert!(
        (over_modbus - over_operator).abs() < 1e-3,
        "modbus {over_modbus} mm, operator {over_operator} mm"
    );
}
