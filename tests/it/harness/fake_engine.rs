//! The engine's end of the operator channel, emulated: a small test engine behind an
//! `EngineHandle` that answers commands and publishes status and events, and the operator
//! server (`daemon::operator::serve`) on 127.0.0.1:0 in front of it. The operator tests
//! (`tests/it/operator/`) run the real server against it, without a mock cell.

use scpcal::daemon::api::{CampaignStatus, Command, EngineError, Event, Phase, Status};
use scpcal::daemon::handle::{EngineHandle, EngineInbox, Request as EngineRequest};
use scpcal::daemon::operator::protocol::ErrorCode;
use scpcal::daemon::operator::{serve, ClientError, OperatorSettings, ServeError, Token};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{broadcast, oneshot, watch};
use tokio::time::timeout;

pub const TOKEN: &str = "5f0c3e9a1b7d42c8a6e0f1d2c3b4a596";
/// A bound for what should happen soon; only a failing test waits this long.
pub const PATIENCE: Duration = Duration::from_secs(10);

// ---------------------------------------------------------------------------------------------
// The engine's end of the channel.

/// How the test engine behaves.
#[derive(Debug, Clone, Copy)]
pub struct Behaviour {
    /// Answer commands (or keep them unanswered, like a hung engine).
    pub answers: bool,
    /// Started campaigns take their samples on their own, like a real campaign would.
    pub runs_campaigns: bool,
    /// How long each answer takes.
    pub answer_delay: Duration,
}

pub const ANSWERS: Behaviour = Behaviour {
    answers: true,
    runs_campaigns: false,
    answer_delay: Duration::ZERO,
};
pub const RUNS_CAMPAIGNS: Behaviour = Behaviour {
    runs_campaigns: true,
    ..ANSWERS
};
pub const HUNG: Behaviour = Behaviour {
    answers: false,
    ..ANSWERS
};
pub const SLOW: Behaviour = Behaviour {
    answer_delay: Duration::from_millis(600),
    ..ANSWERS
};

pub const SAMPLES_PER_PLACEMENT: usize = 2;
pub const PLACEMENTS: usize = 2;

#[derive(Clone)]
pub struct EngineSide {
    pub events: broadcast::Sender<Event>,
    pub status: Arc<watch::Sender<Status>>,
    pub received: Arc<Mutex<Vec<Command>>>,
    pub behaviour: Behaviour,
}

pub fn idle_status() -> Status {
    Status {
        robot: "ready".into(),
        sensor: "ready".into(),
        campaign: None,
        active_calibration: Some("cal-0002".into()),
        ..Status::default()
    }
}

pub fn sensor_pose() -> Value {
    json!({"x": 1.52, "y": -2.31, "z": 150.04, "rx": 0.12, "ry": -0.45, "rz": 90.02})
}

/// The shapes the campaign engine answers `result` and `history` with: a real solve report
/// (of the simulated cell's dataset) with the sensor pose set to [`sensor_pose`].
pub fn sample_result() -> Value {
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

pub fn calibration(id: &str, campaign: &str) -> Value {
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

pub fn spawn_engine(behaviour: Behaviour) -> (EngineHandle, EngineSide) {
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
    pub fn received(&self) -> Vec<Command> {
        self.received.lock().expect("lock").clone()
    }

    pub fn emit(&self, event: Event) {
        // No subscriber is not an error for an engine.
        let _ = self.events.send(event);
    }

    pub fn campaign(&self) -> Option<CampaignStatus> {
        self.status.borrow().campaign.clone()
    }

    pub fn set_phase(&self, phase: Phase) {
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
    pub fn answer(&self, command: Command) -> Result<scpcal::daemon::api::Reply, EngineError> {
        let wire = self.answer_json(command.clone())?;
        Ok(scpcal::daemon::api::Reply::from_wire(&command, wire)
            .unwrap_or_else(|e| panic!("the fake engine's answer to {command:?}: {e}")))
    }

    pub fn answer_json(&self, command: Command) -> Result<Value, EngineError> {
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
            Command::Unattended { allow } => Ok(json!({
                "allowed": allow,
                "source": "command",
                "since_unix_s": 1_797_603_100u64,
            })),
        }
    }

    /// Takes this placement's samples in the background, then waits for the jig (or for a
    /// decision after the last placement).
    pub fn run_placement(&self) {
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

pub struct Server {
    pub addr: SocketAddr,
    pub engine: EngineSide,
    pub stop: Option<oneshot::Sender<()>>,
    pub task: tokio::task::JoinHandle<Result<(), ServeError>>,
}

pub async fn start_server(
    behaviour: Behaviour,
    tweak: impl FnOnce(&mut OperatorSettings),
) -> Server {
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
    pub async fn shutdown(mut self) -> Result<(), ServeError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        timeout(PATIENCE, self.task)
            .await
            .expect("serve ends after shutdown")
            .expect("serve task")
    }
}

pub fn with_token(settings: &mut OperatorSettings) {
    settings.token = Some(Token::new(TOKEN).expect("valid token"));
}

pub fn refused_code(result: Result<Value, ClientError>) -> ErrorCode {
    match result {
        Err(ClientError::Refused(error)) => error.code,
        other => panic!("expected a refusal, got {other:?}"),
    }
}
