//! The operator interface end to end: real sockets on 127.0.0.1:0, and on the other side of the
//! `EngineHandle` a small test engine (the engine's end of the channel, emulated here) that
//! answers commands and publishes status and events.

use scpcal::cli::ctl::{self, CtlArgs, CtlCommand, CtlError, Output};
use scpcal::daemon::api::{CampaignStatus, Command, EngineError, Event, Phase, Status};
use scpcal::daemon::handle::{EngineHandle, EngineInbox, Request as EngineRequest, EVENT_BUFFER};
use scpcal::daemon::operator::protocol::{parse_request, ErrorCode, Reply, StreamLine};
use scpcal::daemon::operator::{
    serve, ClientError, OperatorClient, OperatorConfig, OperatorSettings, ServeError, Token,
};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, oneshot, watch};
use tokio::time::timeout;

const TOKEN: &str = "5f0c3e9a1b7d42c8a6e0f1d2c3b4a596";
/// A bound for what should happen soon; only a failing test waits this long.
const PATIENCE: Duration = Duration::from_secs(10);

// ---------------------------------------------------------------------------------------------
// The engine's end of the channel.

/// How the test engine behaves.
#[derive(Debug, Clone, Copy)]
struct Behaviour {
    /// Answer commands (or keep them unanswered, like a hung engine).
    answers: bool,
    /// Started campaigns take their samples on their own, like a real campaign would.
    runs_campaigns: bool,
    /// How long each answer takes.
    answer_delay: Duration,
}

const ANSWERS: Behaviour = Behaviour {
    answers: true,
    runs_campaigns: false,
    answer_delay: Duration::ZERO,
};
const RUNS_CAMPAIGNS: Behaviour = Behaviour {
    runs_campaigns: true,
    ..ANSWERS
};
const HUNG: Behaviour = Behaviour {
    answers: false,
    ..ANSWERS
};
const SLOW: Behaviour = Behaviour {
    answer_delay: Duration::from_millis(600),
    ..ANSWERS
};

const SAMPLES_PER_PLACEMENT: usize = 2;
const PLACEMENTS: usize = 2;

#[derive(Clone)]
struct EngineSide {
    events: broadcast::Sender<Event>,
    status: Arc<watch::Sender<Status>>,
    received: Arc<Mutex<Vec<Command>>>,
    behaviour: Behaviour,
}

fn idle_status() -> Status {
    Status {
        robot: "ready".into(),
        sensor: "ready".into(),
        campaign: None,
        active_calibration: Some("cal-0002".into()),
        ..Status::default()
    }
}

fn sensor_pose() -> Value {
    json!({"x": 1.52, "y": -2.31, "z": 150.04, "rx": 0.12, "ry": -0.45, "rz": 90.02})
}

/// The shapes the campaign engine answers `result` and `history` with: a real solve report
/// (of the simulated cell's dataset) with the sensor pose set to [`sensor_pose`].
fn sample_result() -> Value {
    static REPORT: std::sync::OnceLock<scpcal::solve::SolveReport> = std::sync::OnceLock::new();
    let report = REPORT.get_or_init(|| {
        let cell = scpcal::core::sim::SimCell::new(&Default::default()).expect("default cell");
        let dataset = scpcal::format::dataset::Dataset::new(cell.seeded_dataset().expect("data"));
        let mut report = scpcal::solve::solve(&dataset, &Default::default())
            .expect("solves")
            .report;
        report.sensor = serde_json::from_value(sensor_pose()).expect("a pose");
        report
    });
    let result = scpcal::daemon::records::ResultFile::new("c-0001".into(), report.clone());
    json!({"campaign": "c-0001", "result": result})
}

fn calibration(id: &str, campaign: &str) -> Value {
    json!({
        "format": "scpcal.calibration/1",
        "id": id,
        "campaign": campaign,
        "accepted_unix_s": 1714644000u64,
        "pose_convention": "trans-rz-ry-rx",
        "t_flange_sensor": sensor_pose(),
        "t_flange_sensor_std": null,
        "robot": null,
        "method": "ml",
        "summary": null,
    })
}

fn spawn_engine(behaviour: Behaviour) -> (EngineHandle, EngineSide) {
    let (handle, inbox) = EngineHandle::channel(16);
    let EngineInbox {
        mut commands,
        events,
        status,
    } = inbox;
    status.send_replace(idle_status());
    let side = EngineSide {
        events,
        status: Arc::new(status),
        received: Arc::default(),
        behaviour,
    };
    let engine = side.clone();
    tokio::spawn(async move {
        // A hung engine keeps the reply senders, so callers wait instead of seeing an error.
        let mut unanswered = Vec::new();
        while let Some(EngineRequest { command, reply }) = commands.recv().await {
            engine.received.lock().expect("lock").push(command.clone());
            if engine.behaviour.answers {
                let answer = engine.answer(command);
                let delay = engine.behaviour.answer_delay;
                tokio::spawn(async move {
                    tokio::time::sleep(delay).await;
                    let _ = reply.send(answer);
                });
            } else {
                unanswered.push(reply);
            }
        }
    });
    (handle, side)
}

impl EngineSide {
    fn received(&self) -> Vec<Command> {
        self.received.lock().expect("lock").clone()
    }

    fn emit(&self, event: Event) {
        // No subscriber is not an error for an engine.
        let _ = self.events.send(event);
    }

    fn campaign(&self) -> Option<CampaignStatus> {
        self.status.borrow().campaign.clone()
    }

    fn set_phase(&self, phase: Phase) {
        let mut id = String::new();
        self.status.send_modify(|s| {
            if let Some(c) = s.campaign.as_mut() {
                c.phase = phase;
                id = c.id.clone();
            }
        });
        self.emit(Event::Phase {
            campaign: id,
            phase,
            reason: None,
        });
    }

    /// The answer in the engine's typed form, from the wire shape (so a shape the engine would
    /// not send fails here).
    fn answer(&self, command: Command) -> Result<scpcal::daemon::api::Reply, EngineError> {
        let wire = self.answer_json(command.clone())?;
        Ok(scpcal::daemon::api::Reply::from_wire(&command, wire)
            .unwrap_or_else(|e| panic!("the fake engine's answer to {command:?}: {e}")))
    }

    fn answer_json(&self, command: Command) -> Result<Value, EngineError> {
        let phase = self.campaign().map(|c| c.phase);
        match command {
            Command::Status => Err(EngineError::Invalid(
                "status is answered by the server".into(),
            )),
            Command::Start { campaign } => {
                if phase.is_some_and(|p| !p.is_terminal()) {
                    return Err(EngineError::WrongPhase("a campaign is running".into()));
                }
                let starts = self
                    .received()
                    .iter()
                    .filter(|c| matches!(c, Command::Start { .. }))
                    .count();
                let id = format!("c-{starts:04}");
                self.status.send_modify(|s| {
                    s.campaign = Some(CampaignStatus {
                        id: id.clone(),
                        name: campaign.unwrap_or_else(|| "default".into()),
                        phase: Phase::Measuring,
                        placement: 0,
                        placement_name: "P1".into(),
                        placements: PLACEMENTS,
                        samples: 0,
                        planned: PLACEMENTS * SAMPLES_PER_PLACEMENT,
                        reason: None,
                        prediction: None,
                    })
                });
                self.run_placement();
                Ok(json!({ "campaign": id }))
            }
            Command::Continue => match phase {
                Some(Phase::WaitingForJig) => {
                    self.status.send_modify(|s| {
                        if let Some(c) = s.campaign.as_mut() {
                            c.placement += 1;
                            c.placement_name = format!("P{}", c.placement + 1);
                            c.phase = Phase::Measuring;
                        }
                    });
                    self.set_phase(Phase::Measuring);
                    self.run_placement();
                    Ok(json!({ "placement": self.campaign().map(|c| c.placement_name) }))
                }
                other => Err(EngineError::WrongPhase(format!(
                    "continue: the campaign is {other:?}"
                ))),
            },
            Command::Abort => {
                self.set_phase(Phase::Aborted);
                Ok(json!({ "aborted": true, "stop_sent": true }))
            }
            Command::Stop => Ok(json!({ "stop_sent": true, "campaign_paused": false })),
            Command::Resume => match phase {
                Some(Phase::Paused | Phase::Interrupted) => {
                    self.set_phase(Phase::Measuring);
                    Ok(json!({ "phase": "preflight" }))
                }
                other => Err(EngineError::WrongPhase(format!(
                    "resume: the campaign is {other:?}"
                ))),
            },
            Command::Result { campaign } => match campaign.as_deref() {
                None | Some("c-0001") => Ok(sample_result()),
                Some(other) => Err(EngineError::NotFound(format!("campaign {other}"))),
            },
            Command::Accept { .. } => Ok(json!({
                "calibration": "cal-0003",
                "t_flange_sensor": sensor_pose(),
            })),
            Command::Reject => Ok(json!({ "rejected": true })),
            Command::History => Ok(json!({
                "active": "cal-0002",
                "calibrations": [calibration("cal-0002", "c-0002"), calibration("cal-0001", "c-0001")],
            })),
            Command::Rollback { calibration } if calibration == "cal-0001" => Ok(json!({
                "active": "cal-0001",
                "t_flange_sensor": sensor_pose(),
            })),
            Command::Rollback { calibration } => {
                Err(EngineError::NotFound(format!("calibration {calibration}")))
            }
            Command::Teach { placement } => Ok(json!({
                "placement": placement,
                "joints_deg": [0.0, -30.0, 60.0, 0.0, 45.0, 0.0],
            })),
            Command::Verify => Ok(json!({
                "calibration": "cal-0002",
                "poses": 3,
                "max_deviation_mm": 0.04,
                "threshold_mm": 1.0,
                "verdict": "pass",
            })),
            Command::Check => Ok(json!({
                "controller": {"name": "fake", "protocol_version": 1, "axes": 6},
                "state": "servos on, e-stop released, automatic mode, fault none, standing still",
                "ready_for_motion": true,
                "joints_deg": [0.0, -30.0, 60.0, 0.0, 45.0, 0.0],
                "sensor_frame": 1,
                "five_points": true,
                "t_sensor_jig": sensor_pose(),
                "face_tilts_deg": [12.0, 14.0],
                "jig_seen": true,
                "problems": [],
                "warnings": [],
                "ok": true,
            })),
        }
    }

    /// Takes this placement's samples in the background, then waits for the jig (or for a
    /// decision after the last placement).
    fn run_placement(&self) {
        if !self.behaviour.runs_campaigns {
            return;
        }
        let engine = self.clone();
        tokio::spawn(async move {
            for _ in 0..SAMPLES_PER_PLACEMENT {
                tokio::time::sleep(Duration::from_millis(20)).await;
                let Some(c) = engine.campaign() else { return };
                if c.phase != Phase::Measuring {
                    return;
                }
                engine.status.send_modify(|s| {
                    if let Some(c) = s.campaign.as_mut() {
                        c.samples += 1;
                    }
                });
                engine.emit(Event::Sample {
                    campaign: c.id.clone(),
                    id: format!("{}-s{:04}", c.id, c.samples + 1),
                    samples: c.samples + 1,
                    planned: c.planned,
                });
            }
            let Some(c) = engine.campaign() else { return };
            if c.placement + 1 < c.placements {
                engine.set_phase(Phase::WaitingForJig);
            } else {
                engine.set_phase(Phase::AwaitingDecision);
            }
        });
    }
}

// ---------------------------------------------------------------------------------------------
// The server and raw clients.

struct Server {
    addr: SocketAddr,
    engine: EngineSide,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), ServeError>>,
}

async fn start_server(behaviour: Behaviour, tweak: impl FnOnce(&mut OperatorSettings)) -> Server {
    let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("local addr");
    let mut settings = OperatorSettings::loopback(addr);
    tweak(&mut settings);
    let (handle, engine) = spawn_engine(behaviour);
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(serve(listener, settings, handle, async move {
        let _ = stopped.await;
    }));
    Server {
        addr,
        engine,
        stop: Some(stop),
        task,
    }
}

impl Server {
    async fn shutdown(mut self) -> Result<(), ServeError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        timeout(PATIENCE, self.task)
            .await
            .expect("serve ends after shutdown")
            .expect("serve task")
    }
}

fn with_token(settings: &mut OperatorSettings) {
    settings.token = Some(Token::new(TOKEN).expect("valid token"));
}

/// A client speaking raw lines.
struct Raw {
    reader: BufReader<OwnedReadHalf>,
    writer: OwnedWriteHalf,
}

impl Raw {
    async fn connect(addr: SocketAddr) -> Raw {
        let (reader, writer) = TcpStream::connect(addr)
            .await
            .expect("connect")
            .into_split();
        Raw {
            reader: BufReader::new(reader),
            writer,
        }
    }

    async fn send(&mut self, bytes: &[u8]) {
        self.writer.write_all(bytes).await.expect("send");
    }

    /// The next line as JSON, or `None` once the server closed the connection.
    async fn line(&mut self) -> Option<Value> {
        let mut line = String::new();
        let read = timeout(PATIENCE, self.reader.read_line(&mut line))
            .await
            .expect("a line or the end in time");
        match read {
            Ok(0) | Err(_) => None,
            Ok(_) => Some(serde_json::from_str(&line).expect("the server sends JSON lines")),
        }
    }

    async fn reply(&mut self, request: &str) -> Value {
        self.send(format!("{request}\n").as_bytes()).await;
        self.line().await.expect("a reply")
    }

    /// Whether the server closes the connection (reading whatever comes first).
    async fn closes(&mut self) -> bool {
        let mut scratch = vec![0u8; 64 * 1024];
        loop {
            match timeout(PATIENCE, self.reader.read(&mut scratch)).await {
                Err(_) => return false,
                Ok(Ok(0) | Err(_)) => return true,
                Ok(Ok(_)) => continue,
            }
        }
    }
}

fn code(reply: &Value) -> &str {
    reply["error"]["code"].as_str().unwrap_or("<no error code>")
}

fn refused_code(result: Result<Value, ClientError>) -> ErrorCode {
    match result {
        Err(ClientError::Refused(error)) => error.code,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Commands.

#[tokio::test]
async fn every_command_round_trips_through_the_engine() {
    let server = start_server(ANSWERS, |_| {}).await;
    let engine = server.engine.clone();
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");

    let status = client.call(Command::Status).await.expect("status");
    assert_eq!(status["active_calibration"], "cal-0002");
    assert_eq!(status["campaign"], Value::Null);
    let started = client
        .call(Command::Start {
            campaign: Some("night".into()),
        })
        .await
        .expect("start");
    assert_eq!(started["campaign"], "c-0001");
    let status = client.call(Command::Status).await.expect("status");
    assert_eq!(status["campaign"]["name"], "night");
    assert_eq!(status["campaign"]["phase"], "measuring");

    assert_eq!(
        refused_code(client.call(Command::Continue).await),
        ErrorCode::WrongPhase
    );
    engine.set_phase(Phase::WaitingForJig);
    assert_eq!(
        client.call(Command::Continue).await.expect("continue"),
        json!({"placement": "P2"})
    );
    assert_eq!(
        refused_code(client.call(Command::Resume).await),
        ErrorCode::WrongPhase
    );
    engine.set_phase(Phase::Paused);
    client.call(Command::Resume).await.expect("resume");
    let teach = client
        .call(Command::Teach {
            placement: "P2".into(),
        })
        .await
        .expect("teach");
    assert_eq!(teach["placement"], "P2");
    assert_eq!(
        client.call(Command::Verify).await.expect("verify")["max_deviation_mm"],
        0.04
    );
    let aborted = client.call(Command::Abort).await.expect("abort");
    assert_eq!(aborted["aborted"], true);
    let result = client
        .call(Command::Result { campaign: None })
        .await
        .expect("result");
    assert_eq!(result["result"]["report"]["sensor"]["z"], 150.04);
    assert_eq!(
        refused_code(
            client
                .call(Command::Result {
                    campaign: Some("c-0404".into())
                })
                .await
        ),
        ErrorCode::NotFound
    );
    assert_eq!(
        client
            .call(Command::Accept { force: true })
            .await
            .expect("accept")["calibration"],
        "cal-0003"
    );
    client.call(Command::Reject).await.expect("reject");
    let history = client.call(Command::History).await.expect("history");
    assert_eq!(history["active"], "cal-0002");
    client
        .call(Command::Rollback {
            calibration: "cal-0001".into(),
        })
        .await
        .expect("rollback");
    assert_eq!(
        refused_code(
            client
                .call(Command::Rollback {
                    calibration: "cal-0999".into()
                })
                .await
        ),
        ErrorCode::NotFound
    );

    // Everything but `status` reached the engine, once each, in order.
    let names: Vec<&str> = engine.received().iter().map(Command::name).collect();
    assert_eq!(
        names,
        [
            "start", "continue", "continue", "resume", "resume", "teach", "verify", "abort",
            "result", "result", "accept", "reject", "history", "rollback", "rollback"
        ]
    );
    server.shutdown().await.expect("clean shutdown");
}

#[tokio::test]
async fn ids_are_echoed_as_sent() {
    let server = start_server(ANSWERS, |_| {}).await;
    let mut raw = Raw::connect(server.addr).await;
    let reply = raw
        .reply(r#"{"id":7,"cmd":"start","campaign":"default"}"#)
        .await;
    assert_eq!(
        reply,
        json!({"id": 7, "ok": true, "result": {"campaign": "c-0001"}})
    );
    let reply = raw.reply(r#"{"id":"abc","cmd":"status"}"#).await;
    assert_eq!(reply["id"], "abc");
    assert_eq!(reply["ok"], true);
    let reply = raw.reply(r#"{"cmd":"status"}"#).await;
    assert!(reply.get("id").is_none(), "{reply}");
    // Requests may be pipelined; replies come in order.
    raw.send(b"{\"id\":1,\"cmd\":\"history\"}\r\n{\"id\":2,\"cmd\":\"verify\"}\n")
        .await;
    assert_eq!(raw.line().await.expect("reply")["id"], 1);
    assert_eq!(raw.line().await.expect("reply")["id"], 2);
}

#[tokio::test]
async fn a_hung_engine_gets_a_timeout_and_status_still_answers() {
    let server = start_server(HUNG, |s| s.engine_timeout = Duration::from_millis(200)).await;
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");
    assert_eq!(
        refused_code(client.call(Command::Verify).await),
        ErrorCode::EngineTimeout
    );
    let status = client.call(Command::Status).await.expect("status");
    assert_eq!(status["robot"], "ready");
}

#[tokio::test]
async fn a_slow_answer_does_not_count_as_the_client_idling() {
    let server = start_server(SLOW, |s| s.idle_timeout = Duration::from_millis(300)).await;
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");
    client.call(Command::Verify).await.expect("slow verify");
    client
        .call(Command::Verify)
        .await
        .expect("the connection is still open");
}

// ---------------------------------------------------------------------------------------------
// Token.

#[tokio::test]
async fn with_a_token_moving_commands_need_it_and_reading_ones_do_not() {
    let server = start_server(ANSWERS, with_token).await;
    let mut raw = Raw::connect(server.addr).await;

    let reply = raw.reply(r#"{"id":1,"cmd":"start"}"#).await;
    assert_eq!(code(&reply), "unauthorized", "{reply}");
    assert_eq!(reply["id"], 1);
    let reply = raw
        .reply(r#"{"cmd":"start","token":"5f0c3e9a1b7d42c8a6e0f1d2c3b4a597"}"#)
        .await;
    assert_eq!(code(&reply), "unauthorized", "{reply}");
    let reply = raw.reply(r#"{"cmd":"start","token":"short"}"#).await;
    assert_eq!(code(&reply), "unauthorized", "{reply}");
    let reply = raw
        .reply(&format!(r#"{{"cmd":"start","token":"{TOKEN}"}}"#))
        .await;
    assert_eq!(reply["ok"], true, "{reply}");

    for request in [
        r#"{"cmd":"continue"}"#,
        r#"{"cmd":"resume"}"#,
        r#"{"cmd":"accept"}"#,
        r#"{"cmd":"reject"}"#,
        r#"{"cmd":"rollback","calibration":"cal-0001"}"#,
        r#"{"cmd":"teach","placement":"P1"}"#,
        r#"{"cmd":"verify"}"#,
    ] {
        let reply = Raw::connect(server.addr).await.reply(request).await;
        assert_eq!(code(&reply), "unauthorized", "{request}: {reply}");
    }
    for request in [
        r#"{"cmd":"status"}"#,
        r#"{"cmd":"result"}"#,
        r#"{"cmd":"history"}"#,
        r#"{"cmd":"abort"}"#,
        r#"{"cmd":"subscribe"}"#,
    ] {
        let reply = Raw::connect(server.addr).await.reply(request).await;
        assert_eq!(reply["ok"], true, "{request}: {reply}");
    }
    // The refused commands never reached the engine.
    let names: Vec<&str> = server.engine.received().iter().map(Command::name).collect();
    assert_eq!(names, ["start", "result", "history", "abort"]);

    // The client library sends the token where it is needed.
    let token = Token::new(TOKEN).expect("token");
    let mut client = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .with_token(Some(token));
    client
        .call(Command::Verify)
        .await
        .expect("verify with token");
}

#[tokio::test]
async fn serving_beyond_loopback_without_a_token_is_refused() {
    let listener = TcpListener::bind("0.0.0.0:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (handle, _engine) = spawn_engine(ANSWERS);
    let result = serve(
        listener,
        OperatorSettings::loopback(addr),
        handle,
        std::future::pending::<()>(),
    )
    .await;
    assert!(
        matches!(result, Err(ServeError::NonLoopbackWithoutToken { .. })),
        "{result:?}"
    );
}

// ---------------------------------------------------------------------------------------------
// Hostile input.

#[tokio::test]
async fn malformed_requests_get_errors_and_the_connection_goes_on() {
    let server = start_server(ANSWERS, |_| {}).await;
    let mut raw = Raw::connect(server.addr).await;
    let cases: [(&[u8], &str); 9] = [
        (b"status\n", "bad_json"),
        (b"{\"cmd\":\"st\xff\xfeatus\"}\n", "invalid_utf8"),
        (b"\xc3\x28\n", "invalid_utf8"),
        (b"[\"status\"]\n", "bad_request"),
        (b"42\n", "bad_request"),
        (b"{\"cmd\":\"fly\"}\n", "unknown_command"),
        (b"{\"id\":3,\"cmd\":\"teach\"}\n", "bad_request"),
        (b"{\"cmd\":\"teach\",\"placement\":[1]}\n", "bad_request"),
        (b"{\"cmd\":\"status\",\"speed\":100}\n", "bad_request"),
    ];
    for (bytes, expected) in cases {
        raw.send(bytes).await;
        let reply = raw.line().await.expect("an error reply");
        assert_eq!(
            code(&reply),
            expected,
            "{:?}: {reply}",
            String::from_utf8_lossy(bytes)
        );
        assert!(
            reply["error"]["message"]
                .as_str()
                .is_some_and(|m| !m.is_empty()),
            "{reply}"
        );
    }
    // Blank lines are ignored, and the connection still serves.
    raw.send(b"\n\r\n   \n").await;
    let reply = raw.reply(r#"{"id":99,"cmd":"status"}"#).await;
    assert_eq!(reply["id"], 99);
    assert_eq!(reply["ok"], true);
    assert!(server.engine.received().is_empty());
}

#[tokio::test]
async fn repeated_bad_requests_close_the_connection() {
    let server = start_server(ANSWERS, |s| s.max_bad_requests = 3).await;
    let mut raw = Raw::connect(server.addr).await;
    for _ in 0..3 {
        assert_eq!(code(&raw.reply("nonsense").await), "bad_json");
    }
    assert_eq!(code(&raw.reply("nonsense").await), "too_many_errors");
    assert!(raw.closes().await);
    // Others are not affected.
    let reply = Raw::connect(server.addr)
        .await
        .reply(r#"{"cmd":"status"}"#)
        .await;
    assert_eq!(reply["ok"], true);
}

#[tokio::test]
async fn an_oversized_line_is_refused_and_closes_the_connection() {
    let server = start_server(ANSWERS, |s| s.max_line_bytes = 1024).await;
    // A request of exactly the cap is fine.
    let mut raw = Raw::connect(server.addr).await;
    let head = r#"{"cmd":"status","id":""#;
    let filler = "x".repeat(1024 - head.len() - 2);
    let request = format!("{head}{filler}\"}}");
    assert_eq!(request.len(), 1024);
    assert_eq!(raw.reply(&request).await["ok"], true);
    // One byte more is not, and the server says so before closing.
    let mut too_long = vec![b'x'; 5000];
    too_long.push(b'\n');
    raw.send(&too_long).await;
    let reply = raw.line().await.expect("an error line");
    assert_eq!(code(&reply), "too_long", "{reply}");
    assert!(raw.closes().await);
    // Also when the line never ends.
    let mut raw = Raw::connect(server.addr).await;
    raw.send(&vec![b'{'; 3000]).await;
    assert_eq!(code(&raw.line().await.expect("an error line")), "too_long");
    assert!(raw.closes().await);
}

#[tokio::test]
async fn a_silent_client_and_a_slowloris_are_dropped_while_others_are_served() {
    let server = start_server(ANSWERS, |s| s.idle_timeout = Duration::from_millis(300)).await;
    let mut silent = Raw::connect(server.addr).await;
    let slow = Raw::connect(server.addr).await;
    let mut blank = Raw::connect(server.addr).await;
    let (mut slow_reader, mut slow_writer) = (slow.reader, slow.writer);
    let trickle = tokio::spawn(async move {
        // One byte of a never-ending request every 50 ms, until the server hangs up.
        for byte in std::iter::repeat(b'{') {
            if slow_writer.write_all(&[byte]).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    });
    let blank_writer = tokio::spawn(async move {
        for _ in 0..200 {
            if blank.writer.write_all(b"\n").await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        blank
    });
    // A well-behaved client is answered meanwhile.
    let mut good = OperatorClient::connect(server.addr).await.expect("connect");
    good.call(Command::History).await.expect("history");

    assert_eq!(
        code(&silent.line().await.expect("error line")),
        "idle_timeout"
    );
    assert!(silent.closes().await);

    let mut line = String::new();
    timeout(PATIENCE, slow_reader.read_line(&mut line))
        .await
        .expect("dropped in time")
        .expect("read");
    let reply: Value = serde_json::from_str(&line).expect("json");
    assert_eq!(code(&reply), "idle_timeout");
    timeout(PATIENCE, trickle)
        .await
        .expect("the trickle notices the close")
        .expect("task");

    let mut blank = timeout(PATIENCE, blank_writer)
        .await
        .expect("blank lines do not keep a connection")
        .expect("task");
    assert_eq!(
        code(&blank.line().await.expect("error line")),
        "idle_timeout"
    );

    // The good client has idled too long itself by now; a new one is served as ever.
    drop(good);
    let mut fresh = OperatorClient::connect(server.addr).await.expect("connect");
    fresh.call(Command::History).await.expect("served");
}

/// Connects until the server takes the connection (a freed slot is noticed asynchronously).
async fn connect_when_free(addr: SocketAddr) -> Raw {
    timeout(PATIENCE, async {
        loop {
            let mut raw = Raw::connect(addr).await;
            raw.send(b"{\"cmd\":\"status\"}\n").await;
            match raw.line().await {
                Some(reply) if reply["ok"] == true => return raw,
                _ => tokio::time::sleep(Duration::from_millis(20)).await,
            }
        }
    })
    .await
    .expect("a slot frees up")
}

#[tokio::test]
async fn connections_beyond_the_limit_are_told_busy() {
    let server = start_server(ANSWERS, |s| s.max_connections = 2).await;
    let mut first = Raw::connect(server.addr).await;
    let mut second = Raw::connect(server.addr).await;
    assert_eq!(first.reply(r#"{"cmd":"status"}"#).await["ok"], true);
    assert_eq!(second.reply(r#"{"cmd":"status"}"#).await["ok"], true);
    let mut third = Raw::connect(server.addr).await;
    assert_eq!(code(&third.line().await.expect("busy line")), "busy");
    assert!(third.closes().await);
    drop(first);
    let mut fourth = connect_when_free(server.addr).await;
    assert_eq!(fourth.reply(r#"{"cmd":"history"}"#).await["ok"], true);
    assert_eq!(second.reply(r#"{"cmd":"history"}"#).await["ok"], true);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn hundreds_of_connections_leave_the_campaign_and_its_watchers_alone() {
    let server = start_server(ANSWERS, |s| s.max_connections = 4).await;
    let mut watcher = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .subscribe()
        .await
        .expect("subscribe");
    assert!(matches!(
        watcher.next().await.expect("status"),
        Some(StreamLine::Status(_))
    ));
    let mut operator = OperatorClient::connect(server.addr).await.expect("connect");
    operator
        .call(Command::Start { campaign: None })
        .await
        .expect("start");
    let mut held = Vec::new();
    for _ in 0..2 {
        let mut raw = Raw::connect(server.addr).await;
        assert_eq!(raw.reply(r#"{"cmd":"status"}"#).await["ok"], true);
        held.push(raw);
    }

    let mut flood = tokio::task::JoinSet::new();
    for _ in 0..200 {
        let addr = server.addr;
        flood.spawn(async move {
            let mut raw = Raw::connect(addr).await;
            let line = raw.line().await;
            line.map(|reply| code(&reply).to_owned())
        });
    }
    // The campaign goes on during the flood, and its watcher sees every sample.
    let engine = server.engine.clone();
    for n in 1..=50 {
        engine.emit(Event::Sample {
            campaign: "c-0001".into(),
            id: format!("s{n}"),
            samples: n,
            planned: 50,
        });
        tokio::task::yield_now().await;
    }
    let mut busy = 0;
    while let Some(outcome) = flood.join_next().await {
        assert_eq!(outcome.expect("task").as_deref(), Some("busy"));
        busy += 1;
    }
    assert_eq!(busy, 200);
    let mut samples = Vec::new();
    while samples.len() < 50 {
        match timeout(PATIENCE, watcher.next()).await.expect("events") {
            Ok(Some(StreamLine::Engine(Event::Sample { samples: n, .. }))) => samples.push(n),
            Ok(Some(StreamLine::Lagged { missed })) => panic!("watcher lagged by {missed}"),
            Ok(Some(_)) => {}
            other => panic!("stream ended: {other:?}"),
        }
    }
    assert_eq!(samples, (1..=50).collect::<Vec<_>>());
    operator
        .call(Command::Abort)
        .await
        .expect("abort still works");
}

// ---------------------------------------------------------------------------------------------
// Subscription.

#[tokio::test]
async fn subscribers_get_the_status_then_events_and_status_changes() {
    let server = start_server(ANSWERS, |_| {}).await;
    let engine = server.engine.clone();
    let mut raw = Raw::connect(server.addr).await;
    let ack = raw.reply(r#"{"id":5,"cmd":"subscribe"}"#).await;
    assert_eq!(
        ack,
        json!({"id": 5, "ok": true, "result": {"subscribed": true}})
    );
    let first = raw.line().await.expect("status line");
    assert_eq!(first["event"], "status");
    assert_eq!(first["status"]["active_calibration"], "cal-0002");
    let mut other = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .subscribe()
        .await
        .expect("subscribe");
    assert!(matches!(
        other.next().await.expect("line"),
        Some(StreamLine::Status(_))
    ));

    // What a subscriber sends is ignored.
    raw.send(b"{\"cmd\":\"abort\"}\ngarbage\xff\n").await;
    let sample = Event::Sample {
        campaign: "c-0001".into(),
        id: "c-0001-s0001".into(),
        samples: 1,
        planned: 4,
    };
    engine.emit(sample.clone());
    let line = raw.line().await.expect("event");
    assert_eq!(
        line,
        json!({"event": "sample", "campaign": "c-0001", "id": "c-0001-s0001", "samples": 1, "planned": 4})
    );
    assert_eq!(
        other.next().await.expect("line"),
        Some(StreamLine::Engine(sample))
    );
    engine.status.send_modify(|s| s.robot = "moving".into());
    let line = raw.line().await.expect("status change");
    assert_eq!(line["event"], "status");
    assert_eq!(line["status"]["robot"], "moving");
    assert!(
        server.engine.received().is_empty(),
        "abort was not executed"
    );

    // At shutdown, subscribers are told and the stream ends.
    let stopping = tokio::spawn(server.shutdown());
    let mut saw_shutdown = false;
    while let Some(line) = timeout(PATIENCE, other.next())
        .await
        .expect("stream ends")
        .expect("line")
    {
        saw_shutdown |= line == StreamLine::Shutdown;
    }
    assert!(saw_shutdown);
    stopping.await.expect("task").expect("clean shutdown");
}

fn sample(n: usize) -> Event {
    Event::Sample {
        campaign: "c-0001".into(),
        id: format!("c-0001-s{n:04}"),
        samples: n,
        planned: 10,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn routine_progress_is_paced_and_everything_else_goes_out_at_once() {
    const INTERVAL: Duration = Duration::from_millis(3000);
    let server = start_server(ANSWERS, |s| s.stream_interval = INTERVAL).await;
    let engine = server.engine.clone();
    let mut raw = Raw::connect(server.addr).await;
    assert_eq!(raw.reply(r#"{"cmd":"subscribe"}"#).await["ok"], true);
    assert_eq!(raw.line().await.expect("status")["event"], "status");

    // A quiet stream's first sample goes out at once...
    engine.emit(sample(1));
    assert_eq!(raw.line().await.expect("sample 1")["samples"], 1);
    // ... the next one, within the interval, waits: not there a second later ...
    let held_at = tokio::time::Instant::now();
    engine.emit(sample(2));
    assert!(
        timeout(Duration::from_millis(1000), raw.line())
            .await
            .is_err(),
        "routine progress within the interval was not held"
    );
    // ... until a phase change, which takes it along, in order, at once.
    engine.emit(Event::Phase {
        campaign: "c-0001".into(),
        phase: Phase::WaitingForJig,
        reason: None,
    });
    let held = raw.line().await.expect("sample 2");
    let phase = raw.line().await.expect("phase");
    assert!(
        held_at.elapsed() < INTERVAL,
        "the phase change waited for the interval"
    );
    assert_eq!(held["samples"], 2);
    assert_eq!(phase["phase"], "waiting_for_jig");

    // Held progress goes out when the interval is over, with only the latest status.
    engine.emit(sample(3));
    engine.status.send_modify(|s| s.robot = "moving".into());
    engine.status.send_modify(|s| s.robot = "connected".into());
    assert!(timeout(Duration::from_millis(1000), raw.line())
        .await
        .is_err());
    assert_eq!(raw.line().await.expect("sample 3")["samples"], 3);
    let status = raw.line().await.expect("status");
    assert_eq!(status["event"], "status");
    assert_eq!(status["status"]["robot"], "connected");
}

#[tokio::test]
async fn a_lagging_subscriber_is_told_what_it_missed() {
    // A single-threaded runtime: while this test sends, the server's connection task cannot
    // run, so the subscriber falls behind by construction.
    let server = start_server(ANSWERS, |_| {}).await;
    let mut subscriber = OperatorClient::connect(server.addr)
        .await
        .expect("connect")
        .subscribe()
        .await
        .expect("subscribe");
    assert!(matches!(
        subscriber.next().await.expect("line"),
        Some(StreamLine::Status(_))
    ));
    let total = 3 * EVENT_BUFFER as u64;
    for n in 0..total {
        server.engine.emit(Event::Sample {
            campaign: "c-0001".into(),
            id: format!("s{n}"),
            samples: n as usize,
            planned: total as usize,
        });
    }
    let (mut missed, mut seen) = (0u64, 0u64);
    while missed + seen < total {
        match timeout(PATIENCE, subscriber.next()).await.expect("lines") {
            Ok(Some(StreamLine::Lagged { missed: n })) => missed += n,
            Ok(Some(StreamLine::Engine(Event::Sample { .. }))) => seen += 1,
            other => panic!("unexpected {other:?}"),
        }
    }
    assert!(missed > 0, "the subscriber should have lagged");
    assert_eq!(missed + seen, total);
    let mut client = OperatorClient::connect(server.addr).await.expect("connect");
    client.call(Command::History).await.expect("served");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_stops_reading_is_dropped_and_nobody_waits_for_it() {
    let server = start_server(ANSWERS, |s| {
        s.max_connections = 2;
        s.write_timeout = Duration::from_millis(300);
    })
    .await;
    let mut stalled = Raw::connect(server.addr).await;
    assert_eq!(stalled.reply(r#"{"cmd":"subscribe"}"#).await["ok"], true);
    assert_eq!(stalled.line().await.expect("status")["event"], "status");
    let mut operator = OperatorClient::connect(server.addr).await.expect("connect");

    // Far more than socket buffers hold; the stalled subscriber reads none of it for now.
    let reason = "x".repeat(128 * 1024);
    let count = 400;
    for n in 0..count {
        server.engine.emit(Event::Skipped {
            campaign: "c-0001".into(),
            pose: format!("p{n}"),
            reason: reason.clone(),
        });
    }
    operator
        .call(Command::History)
        .await
        .expect("served meanwhile");
    // The slot of the stalled subscriber frees up once the server gives up on it.
    let mut next = connect_when_free(server.addr).await;
    assert_eq!(next.reply(r#"{"cmd":"history"}"#).await["ok"], true);

    let mut received = 0usize;
    let mut scratch = vec![0u8; 1 << 16];
    loop {
        match timeout(PATIENCE, stalled.reader.read(&mut scratch))
            .await
            .expect("the stream ends")
        {
            Ok(0) | Err(_) => break,
            Ok(n) => received += n,
        }
    }
    assert!(
        received < count * reason.len(),
        "received {received} bytes: the subscriber was not dropped"
    );
}

// ---------------------------------------------------------------------------------------------
// The document's examples.

/// `(direction, line)` pairs from the ```transcript blocks of `protocol/operator.md`.
fn transcript_lines() -> Vec<(char, String)> {
    let doc = include_str!("../../protocol/operator.md");
    let mut lines = Vec::new();
    let mut inside = false;
    for line in doc.lines() {
        if line.starts_with("```") {
            inside = line.trim() == "```transcript";
            continue;
        }
        if inside {
            if let Some(rest) = line.strip_prefix("> ") {
                lines.push(('>', rest.to_owned()));
            } else if let Some(rest) = line.strip_prefix("< ") {
                lines.push(('<', rest.to_owned()));
            } else {
                panic!("transcript line without direction: {line}");
            }
        }
    }
    lines
}

#[test]
fn the_documented_transcripts_parse_as_documented() {
    let lines = transcript_lines();
    assert!(lines.len() > 30, "found {} transcript lines", lines.len());
    let (mut requests, mut replies, mut events) = (0, 0, 0);
    for (i, (direction, line)) in lines.iter().enumerate() {
        if *direction == '<' {
            let value: Value = serde_json::from_str(line).expect(line);
            if value.get("event").is_some() {
                StreamLine::parse(line.as_bytes()).expect(line);
                events += 1;
            } else {
                let _: Reply = serde_json::from_str(line).expect(line);
                replies += 1;
            }
            continue;
        }
        requests += 1;
        let parsed = parse_request(line.as_bytes());
        let reply: Reply = match lines.get(i + 1) {
            Some(('<', next)) => serde_json::from_str(next).expect(next),
            _ => panic!("request without reply: {line}"),
        };
        let protocol_error = reply.error.as_ref().is_some_and(|e| {
            matches!(
                e.code,
                ErrorCode::BadJson
                    | ErrorCode::BadRequest
                    | ErrorCode::InvalidUtf8
                    | ErrorCode::UnknownCommand
            )
        });
        match parsed {
            // The server's own errors are documented word for word.
            Err(error) => {
                assert!(protocol_error, "{line} fails to parse: {error:?}");
                assert_eq!(error.into_reply(), reply, "{line}");
            }
            Ok(request) => {
                assert!(!protocol_error, "{line} parses but is documented as bad");
                assert_eq!(request.id, reply.id, "{line}");
            }
        }
    }
    assert!(requests >= 15 && replies >= 15 && events >= 8);
}

#[test]
fn the_documented_configuration_parses_and_is_the_default() {
    let doc = include_str!("../../protocol/operator.md");
    let start = doc.find("```toml\n").expect("a toml block") + "```toml\n".len();
    let end = start + doc[start..].find("```").expect("block end");
    #[derive(serde::Deserialize)]
    struct File {
        operator: OperatorConfig,
    }
    let file: File = toml::from_str(&doc[start..end]).expect("documented configuration");
    assert_eq!(file.operator, OperatorConfig::default());
}

// ---------------------------------------------------------------------------------------------
// `scpcal ctl`.

fn ctl_args(addr: SocketAddr, command: CtlCommand) -> CtlArgs {
    CtlArgs {
        connect: addr.to_string(),
        token_file: None,
        json: false,
        command,
    }
}

async fn run_ctl(args: CtlArgs) -> (Result<(), CtlError>, String) {
    let mut out = Output::new(Vec::new(), false);
    let result = timeout(
        PATIENCE,
        ctl::run_with(args, &mut out, std::future::pending::<()>()),
    )
    .await
    .expect("ctl finishes");
    let text = String::from_utf8(out.into_inner()).expect("utf-8 output");
    (result, text)
}

#[tokio::test]
async fn ctl_prints_status_and_results_for_people_and_json_for_scripts() {
    let server = start_server(ANSWERS, |_| {}).await;
    let (result, text) = run_ctl(ctl_args(server.addr, CtlCommand::Status)).await;
    result.expect("status");
    assert!(text.contains("calibration  cal-0002"), "{text}");
    assert!(text.contains("campaign     none"), "{text}");

    let (result, text) =
        run_ctl(ctl_args(server.addr, CtlCommand::Result { campaign: None })).await;
    result.expect("result");
    assert!(
        text.lines()
            .any(|l| l.starts_with("sensor") && l.contains("150.0400")),
        "{text}"
    );
    assert!(text.contains("± std"), "{text}");

    let mut args = ctl_args(
        server.addr,
        CtlCommand::History {
            verifications: false,
        },
    );
    args.json = true;
    let (result, text) = run_ctl(args).await;
    result.expect("history");
    let reply: Reply = serde_json::from_str(text.trim()).expect("one JSON reply");
    assert!(reply.ok);
    assert_eq!(
        reply.result.expect("result")["calibrations"][0]["id"],
        "cal-0002"
    );

    // A refusal: printed as JSON with --json, and exit code 1 either way.
    let mut args = ctl_args(server.addr, CtlCommand::Continue { follow: false });
    args.json = true;
    let (result, text) = run_ctl(args).await;
    let error = result.expect_err("wrong phase");
    assert_eq!(error.exit_code(), 1);
    assert!(error.to_string().contains("wrong_phase"), "{error}");
    let reply: Reply = serde_json::from_str(text.trim()).expect("one JSON reply");
    assert!(!reply.ok);

    // Nobody listening: exit code 3.
    let closed = {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        listener.local_addr().expect("addr")
    };
    let (result, _) = run_ctl(ctl_args(closed, CtlCommand::Status)).await;
    assert_eq!(result.expect_err("no daemon").exit_code(), 3);
}

#[tokio::test]
async fn ctl_sends_the_token_from_its_file() {
    let server = start_server(ANSWERS, with_token).await;
    let (result, _) = run_ctl(ctl_args(server.addr, CtlCommand::Verify)).await;
    let error = result.expect_err("no token");
    assert!(error.to_string().contains("unauthorized"), "{error}");

    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("operator.token");
    std::fs::write(&path, format!("{TOKEN}\n")).expect("write");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    let mut args = ctl_args(server.addr, CtlCommand::Verify);
    args.token_file = Some(path.clone());
    let (result, text) = run_ctl(args).await;
    result.expect("verify with token");
    assert!(text.starts_with("verify       pass\n"), "{text}");

    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let mut args = ctl_args(server.addr, CtlCommand::Verify);
        args.token_file = Some(path);
        let (result, _) = run_ctl(args).await;
        assert_eq!(result.expect_err("readable token file").exit_code(), 2);
    }
}

#[tokio::test]
async fn ctl_follows_a_campaign_until_it_needs_the_operator() {
    let server = start_server(RUNS_CAMPAIGNS, |_| {}).await;
    let args = ctl_args(
        server.addr,
        CtlCommand::Start {
            name: None,
            follow: true,
        },
    );
    let (result, text) = run_ctl(args).await;
    result.expect("start --follow");
    assert!(text.starts_with("start: ok"), "{text}");
    assert!(text.contains("samples 2/4"), "{text}");
    assert!(text.contains("move the jig"), "{text}");
    assert_eq!(
        server.engine.campaign().map(|c| c.phase),
        Some(Phase::WaitingForJig)
    );

    let args = ctl_args(server.addr, CtlCommand::Continue { follow: true });
    let (result, text) = run_ctl(args).await;
    result.expect("continue --follow");
    assert!(text.contains("samples 4/4"), "{text}");
    assert!(text.contains("result ready"), "{text}");
    let campaign = server.engine.campaign().expect("campaign");
    assert_eq!(campaign.phase, Phase::AwaitingDecision);
    assert_eq!(campaign.placement, 1);
}

#[tokio::test]
async fn ctl_watch_shows_progress_until_the_stream_ends() {
    let server = start_server(ANSWERS, |_| {}).await;
    let engine = server.engine.clone();
    let addr = server.addr;
    let emitter = tokio::spawn(async move {
        // Wait until the watcher is subscribed, show it something, then stop the server: the
        // server sends what was published before its `shutdown` line.
        while engine.events.receiver_count() == 0 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        engine.status.send_modify(|s| {
            s.campaign = Some(CampaignStatus {
                id: "c-0007".into(),
                name: "default".into(),
                phase: Phase::Measuring,
                placement: 0,
                placement_name: "P1".into(),
                placements: 3,
                samples: 5,
                planned: 21,
                reason: None,
                prediction: None,
            })
        });
        engine.emit(Event::Skipped {
            campaign: "c-0007".into(),
            pose: "P1-6".into(),
            reason: "string C outside the field of view".into(),
        });
        server.shutdown().await
    });
    let mut out = Output::new(Vec::new(), false);
    let watched = timeout(
        PATIENCE,
        ctl::run_with(
            ctl_args(addr, CtlCommand::Watch),
            &mut out,
            std::future::pending::<()>(),
        ),
    )
    .await
    .expect("watch ends with the stream");
    assert!(matches!(watched, Err(CtlError::StreamEnded)), "{watched:?}");
    emitter.await.expect("emitter").expect("clean shutdown");
    let text = String::from_utf8(out.into_inner()).expect("utf-8");
    assert!(
        text.lines()
            .next()
            .is_some_and(|l| l.starts_with("no campaign")),
        "{text}"
    );
    assert!(
        text.contains("default c-0007 | measuring | placement 1/3 P1 | samples 5/21"),
        "{text}"
    );
    assert!(text.contains("skipped pose P1-6"), "{text}");
    assert!(text.contains("the daemon is shutting down"), "{text}");
}

/// `ctl --connect` to something that is not the daemon: a listener that accepts and says
/// nothing, one that answers garbage, one that hangs up. Each fails with a message naming the
/// address as not the daemon's operator port, well within the bound (the handshake waits 5 s;
/// a command's own reply timeout is 45 s).
#[tokio::test]
async fn ctl_to_something_that_is_not_the_daemon_says_so() {
    async fn impostor(answer: Option<&'static [u8]>) -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        tokio::spawn(async move {
            let mut held = Vec::new();
            while let Ok((mut stream, _)) = listener.accept().await {
                match answer {
                    Some(bytes) => {
                        let mut line = Vec::new();
                        let mut reader = BufReader::new(&mut stream);
                        let _ = reader.read_until(b'\n', &mut line).await;
                        let _ = stream.write_all(bytes).await;
                        held.push(stream);
                    }
                    // Accept and say nothing, keeping the connection open.
                    None => held.push(stream),
                }
            }
        });
        addr
    }
    let silent = impostor(None).await;
    let garbage = impostor(Some(b"SSH-2.0-OpenSSH_9.2\r\n")).await;
    let json_but_not_ours = impostor(Some(b"{\"hello\": \"world\"}\n")).await;
    for (what, addr) in [
        ("silent", silent),
        ("garbage", garbage),
        ("other JSON", json_but_not_ours),
    ] {
        let started = std::time::Instant::now();
        let (result, _) = run_ctl(ctl_args(addr, CtlCommand::Status)).await;
        let error = result.expect_err(what);
        let message = error.to_string();
        assert!(
            message.contains(&addr.to_string())
                && message.contains("is not the scpcal daemon's operator port"),
            "{what}: {message}"
        );
        assert_eq!(error.exit_code(), 3, "{what}");
        // A bound, not a timing figure: far below the 45 s reply timeout of a command.
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "{what}: took {:?}",
            started.elapsed()
        );
    }
}
