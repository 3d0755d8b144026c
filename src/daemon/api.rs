//! The campaign engine's interface: the commands it takes, the status it shows and the events
//! it streams. The operator server translates its wire protocol (`protocol/operator.md`) into
//! these; the engine never sees a socket.

use crate::format::plan::{JigPoseSource, PlanFile};
use serde::{Deserialize, Serialize};

/// What an operator can ask the engine to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
pub enum Command {
    /// Current state of the engine, devices and campaign.
    Status,
    /// Start a new campaign from the named `[campaigns.NAME]` section of the configuration
    /// (the default campaign when absent). Moves the robot.
    Start {
        #[serde(default)]
        campaign: Option<String>,
    },
    /// The jig has been moved to the next placement: go on measuring. Moves the robot.
    Continue,
    /// Stop any motion now and end the campaign, keeping every sample taken.
    Abort,
    /// Continue a paused or interrupted campaign from its next pose. Moves the robot.
    Resume,
    /// The last identification result of the current (or named) campaign.
    Result {
        #[serde(default)]
        campaign: Option<String>,
    },
    /// Make the current result the active calibration. Changes the active calibration.
    Accept,
    /// Discard the current result.
    Reject,
    /// Accepted calibrations, newest first, with the active one marked.
    History,
    /// Make an earlier accepted calibration active again. Changes the active calibration.
    Rollback { calibration: String },
    /// Record the robot's current joints as the taught pose of a placement.
    Teach { placement: String },
    /// A short check of the active calibration against the jig. Moves the robot.
    Verify,
}

impl Command {
    /// The name used on the wire.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Status => "status",
            Command::Start { .. } => "start",
            Command::Continue => "continue",
            Command::Abort => "abort",
            Command::Resume => "resume",
            Command::Result { .. } => "result",
            Command::Accept => "accept",
            Command::Reject => "reject",
            Command::History => "history",
            Command::Rollback { .. } => "rollback",
            Command::Teach { .. } => "teach",
            Command::Verify => "verify",
        }
    }

    /// Whether the command needs the operator token when one is configured: everything that
    /// moves the robot, changes the active calibration or decides a campaign's outcome.
    /// `abort` is deliberately exempt: stopping the robot must never wait for a password.
    pub fn needs_token(&self) -> bool {
        !matches!(
            self,
            Command::Status | Command::Result { .. } | Command::History | Command::Abort
        )
    }
}

/// Where a campaign is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Checking devices, limits and that the first pose sees the jig.
    Preflight,
    /// Moving, settling, triggering, extracting: taking samples.
    Measuring,
    /// All poses of a placement are done; the operator must move the jig and `continue`.
    WaitingForJig,
    /// Stopped by a fault; `resume` after it clears.
    Paused,
    /// Found unfinished at start-up; `resume` to continue.
    Interrupted,
    /// Running the identification.
    Identifying,
    /// A result waits for `accept` or `reject`.
    AwaitingDecision,
    Accepted,
    Rejected,
    Aborted,
    Failed,
}

impl Phase {
    /// A finished campaign takes no more commands but `result`.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            Phase::Accepted | Phase::Rejected | Phase::Aborted | Phase::Failed
        )
    }
}

/// A snapshot of the engine, as `status` returns it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Status {
    /// How the engine's last call to the robot went: `not checked`, `connected`,
    /// `reconnecting` (resumed after an error) or `error: <why>`.
    pub robot: String,
    /// The same for the sensor.
    pub sensor: String,
    pub campaign: Option<CampaignStatus>,
    /// Id of the active calibration, if any.
    pub active_calibration: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignStatus {
    pub id: String,
    pub name: String,
    pub phase: Phase,
    /// Placement being measured (0-based) and its name; while the campaign waits for the
    /// jig, the placement the jig must be moved to.
    pub placement: usize,
    pub placement_name: String,
    pub placements: usize,
    /// Samples saved so far, and planned in all.
    pub samples: usize,
    pub planned: usize,
    /// Why the campaign is paused, failed or interrupted.
    pub reason: Option<String>,
    /// The latest accuracy prediction of the campaign's plan, and what it was made from.
    #[serde(default)]
    pub prediction: Option<Box<Prediction>>,
}

/// The predicted accuracy of a campaign's poses (the plan file's `prediction`, cut to what
/// an operator reads) and where the jig poses behind it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prediction {
    /// When it was made: `preflight`, or `after <sample id>` (that sample located its jig).
    pub stage: String,
    /// Where the planner put each placement's jig, in campaign order.
    pub jig_pose_source: Vec<JigPoseSource>,
    /// `this cell` when every jig pose was measured on it; otherwise what the prediction
    /// assumed instead, e.g. `simulated cell, not this cell (placements B, C)`.
    pub basis: String,
    /// Predicted standard deviation of the SCP origin, mm; `null` when not determined.
    pub sensor_origin_std_mm: Option<f64>,
    /// Set when the prediction misses `estimator.target_sensor_std_mm`.
    pub warning: Option<String>,
}

impl Prediction {
    /// The prediction a plan file holds, with its basis in words.
    pub fn of_plan(file: &PlanFile) -> Prediction {
        let sources: Vec<JigPoseSource> =
            file.placements.iter().map(|p| p.jig_pose_source).collect();
        let assumed: Vec<&str> = file
            .placements
            .iter()
            .filter(|p| p.jig_pose_source != JigPoseSource::Measured)
            .map(|p| p.name.as_str())
            .collect();
        let all_simulated = file
            .placements
            .iter()
            .filter(|p| p.jig_pose_source != JigPoseSource::Measured)
            .all(|p| p.jig_pose_source == JigPoseSource::SimulatedCell);
        let basis = if assumed.is_empty() {
            "this cell".to_string()
        } else if all_simulated {
            format!(
                "simulated cell, not this cell (placements {})",
                assumed.join(", ")
            )
        } else {
            format!(
                "assumed jig poses, not measured on this cell (placements {})",
                assumed.join(", ")
            )
        };
        Prediction {
            stage: file.stage.clone(),
            jig_pose_source: sources,
            basis,
            sensor_origin_std_mm: file.prediction.sensor_origin_std_mm,
            warning: file.prediction.warning.clone(),
        }
    }

    /// Whether every jig pose behind the prediction was measured on this cell.
    pub fn is_of_this_cell(&self) -> bool {
        self.jig_pose_source
            .iter()
            .all(|s| *s == JigPoseSource::Measured)
    }
}

/// Why a measurement failed the quality gate, as a code for programs (the event's `message`
/// has the details for people).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RefusalKind {
    /// Fewer than five strings in the profile (one outside the field of view, shadowed, too
    /// faint), or no valid point at all.
    PointsMissing,
    /// More than five string-like returns, or a cluster too wide for a string.
    ExtraPoints,
    /// Five returns, but not laid out as the jig's front view.
    NotTheJig,
    /// Two different jig poses fit the five points about equally well (a sheet too close to
    /// square to the strings).
    AmbiguousJigPose,
    /// The five points do not fit the jig (faces disagree, poor fit, off a string, ...).
    PointsDoNotFitJig,
    /// The extraction or gate settings themselves are invalid.
    InvalidSettings,
}

/// What subscribers are told as it happens.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    Phase {
        campaign: String,
        phase: Phase,
        reason: Option<String>,
    },
    /// A sample was saved to disk.
    Sample {
        campaign: String,
        id: String,
        samples: usize,
        planned: usize,
    },
    /// A pose was given up after its retakes.
    Skipped {
        campaign: String,
        pose: String,
        reason: String,
    },
    /// A measurement failed the quality gate and the pose is triggered again (before each
    /// retake; the last failure leads to `skipped` or a pause instead).
    Retake {
        campaign: String,
        pose: String,
        /// This retake's number, 1 to `retakes`.
        retake: u32,
        /// `[campaign] retakes`.
        retakes: u32,
        reason: RefusalKind,
        message: String,
    },
    /// A new accuracy prediction of the campaign's plan (at preflight, and once the first
    /// sample of a placement has located its jig).
    Prediction {
        campaign: String,
        prediction: Prediction,
    },
    Device {
        robot: String,
        sensor: String,
    },
    Result {
        campaign: String,
        summary: String,
    },
}

impl Event {
    /// Routine progress (a saved sample): a subscriber may receive it a moment late, together
    /// with the next ones. Everything else asks for the operator's attention and is never held.
    pub fn is_progress(&self) -> bool {
        matches!(self, Event::Sample { .. })
    }
}

/// Why the engine refused or failed a command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[serde(tag = "code", content = "message", rename_all = "snake_case")]
pub enum EngineError {
    /// The command does not fit the current phase (e.g. `continue` while measuring).
    #[error("not now: {0}")]
    WrongPhase(String),
    #[error("unknown: {0}")]
    NotFound(String),
    #[error("device: {0}")]
    Device(String),
    #[error("storage: {0}")]
    Storage(String),
    #[error("invalid: {0}")]
    Invalid(String),
    #[error("the engine is shutting down")]
    ShuttingDown,
}

/// The engine's answer to a command, typed. On the wire it is the reply's `result` object
/// (`protocol/operator.md`), each variant's fields at its top level; `scpcal ctl` reads it
/// back with [`Reply::from_wire`], knowing which command it sent.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Reply {
    Status(Status),
    Started(Started),
    Continued(Continued),
    Resumed(Resumed),
    Aborted(Aborted),
    Result(Box<CampaignResult>),
    Accepted(Activated),
    Rejected(Rejected),
    History(History),
    RolledBack(RolledBack),
    Taught(Taught),
    Verified {
        calibration: String,
        poses: usize,
        max_deviation_mm: f64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Started {
    /// The new campaign's id.
    pub campaign: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Continued {
    /// The placement now measured.
    pub placement: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resumed {
    /// Where the campaign went on: `preflight`, or `identifying` when nothing is left to
    /// measure.
    pub phase: Phase,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aborted {
    pub aborted: bool,
    /// Whether the STOP reached the controller.
    pub stop_sent: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_error: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignResult {
    pub campaign: String,
    /// The campaign's `result.json`.
    pub result: crate::daemon::records::ResultFile,
}

/// `accept`: the calibration now active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Activated {
    pub calibration: String,
    pub t_flange_sensor: crate::core::pose::Pose6,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rejected {
    pub rejected: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct History {
    /// The active calibration's id.
    pub active: Option<String>,
    /// Every accepted calibration, newest first.
    pub calibrations: Vec<crate::daemon::records::CalibrationRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RolledBack {
    /// The calibration active again.
    pub active: String,
    pub t_flange_sensor: crate::core::pose::Pose6,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Taught {
    pub placement: String,
    pub joints_deg: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct VerifiedWire {
    calibration: String,
    poses: usize,
    max_deviation_mm: f64,
}

impl Reply {
    /// The answer to `abort`: whether the STOP reached the controller.
    pub fn aborted(stop: &Result<(), crate::devices::robot::RobotError>) -> Self {
        Reply::Aborted(Aborted {
            aborted: true,
            stop_sent: stop.is_ok(),
            stop_error: stop.as_ref().err().map(|e| e.to_string()),
        })
    }

    /// Reads a reply's `result` as the answer to `command`; a reply of another shape is an
    /// error naming what is wrong (a daemon of another version, say).
    pub fn from_wire(command: &Command, result: serde_json::Value) -> serde_json::Result<Self> {
        use serde_json::from_value as read;
        Ok(match command {
            Command::Status => Reply::Status(read(result)?),
            Command::Start { .. } => Reply::Started(read(result)?),
            Command::Continue => Reply::Continued(read(result)?),
            Command::Resume => Reply::Resumed(read(result)?),
            Command::Abort => Reply::Aborted(read(result)?),
            Command::Result { .. } => Reply::Result(Box::new(read(result)?)),
            Command::Accept => Reply::Accepted(read(result)?),
            Command::Reject => Reply::Rejected(read(result)?),
            Command::History => Reply::History(read(result)?),
            Command::Rollback { .. } => Reply::RolledBack(read(result)?),
            Command::Teach { .. } => Reply::Taught(read(result)?),
            Command::Verify => {
                let v: VerifiedWire = read(result)?;
                Reply::Verified {
                    calibration: v.calibration,
                    poses: v.poses,
                    max_deviation_mm: v.max_deviation_mm,
                }
            }
        })
    }
}
