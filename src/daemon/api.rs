//! The campaign engine's interface: the commands it takes, the status it shows and the events
//! it streams. The operator server translates its wire protocol (`protocol/operator.md`) into
//! these; the engine never sees a socket.

/// The campaign's phase is a record's field (`campaign.json`); named here as the engine's too.
pub use crate::daemon::records::Phase;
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
    /// Send STOP now without ending the campaign: a running step is dropped and the campaign
    /// paused; otherwise the campaign stays as it is.
    Stop,
    /// Continue a paused or interrupted campaign from its next pose. Moves the robot.
    Resume,
    /// The last identification result of the current (or named) campaign.
    Result {
        #[serde(default)]
        campaign: Option<String>,
    },
    /// Make the current result the active calibration. Changes the active calibration.
    /// A result whose verdict is `fail` is refused unless `force` (the history records it).
    Accept {
        #[serde(default)]
        force: bool,
    },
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
    /// The step before the first `start`: identify the controller, read its state and
    /// joints, trigger the sensor once where the robot stands and say whether the jig is
    /// seen. Never moves the robot.
    Check,
    /// Allow (`allow: true`) or revoke unattended verification motion: whether a scheduled
    /// check (`[verify] every` / `at`) may move the robot with nobody at the cell. Held in
    /// memory only: a restarted daemon is back at `[verify] unattended` (false by default).
    /// Allowing needs the token; revoking never does.
    Unattended { allow: bool },
}

impl Command {
    /// The name used on the wire.
    pub fn name(&self) -> &'static str {
        match self {
            Command::Status => "status",
            Command::Start { .. } => "start",
            Command::Continue => "continue",
            Command::Abort => "abort",
            Command::Stop => "stop",
            Command::Resume => "resume",
            Command::Result { .. } => "result",
            Command::Accept { .. } => "accept",
            Command::Reject => "reject",
            Command::History => "history",
            Command::Rollback { .. } => "rollback",
            Command::Teach { .. } => "teach",
            Command::Verify => "verify",
            Command::Check => "check",
            Command::Unattended { .. } => "unattended",
        }
    }

    /// Whether the command needs the operator token when one is configured: everything that
    /// moves the robot, changes the active calibration or decides a campaign's outcome.
    /// `abort` and `stop` are deliberately exempt: stopping the robot must never wait for a
    /// password; `check` only reads the devices.
    pub fn needs_token(&self) -> bool {
        !matches!(
            self,
            Command::Status
                | Command::Result { .. }
                | Command::History
                | Command::Abort
                | Command::Stop
                | Command::Check
                | Command::Unattended { allow: false }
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
    /// What the job state (`daemon::job`) shows beyond the campaign: not on the wire as
    /// such (the operator port sends the derived `job` instead), so old clients see nothing new.
    /// Boxed: `status` is also a [`Reply`] variant, kept small.
    #[serde(skip)]
    pub outcomes: Box<Outcomes>,
}

/// The figures the last identification, acceptance and verify left behind, kept by the
/// engine as they happen (so publishing the status reads no file).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outcomes {
    /// The newest identification result (of the current campaign, or the latest one that
    /// has a result).
    pub result: Option<ResultFigures>,
    /// When the active calibration was accepted, Unix seconds.
    pub calibration_accepted_unix_s: Option<u64>,
    /// A `verify` is running now.
    pub verifying: bool,
    /// How the last `verify` since the daemon started ended.
    pub verify: Option<Verified>,
    /// The last scheduled check (`[verify] every` / `at`) since the daemon started.
    pub scheduled_check: Option<ScheduledCheck>,
    /// Whether scheduled checks may move the robot now, and why.
    pub unattended: UnattendedVerification,
}

/// Whether unattended verification motion is allowed: a scheduled check that comes due moves
/// the robot only while `allowed` (and the robot is idle, no campaign under way). The
/// `unattended` reply and the job's `unattended_verification`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnattendedVerification {
    pub allowed: bool,
    /// `config`: as `[verify] unattended` set it at the daemon's start; `command`: the
    /// `unattended` command (operator port or PLC) set it since.
    pub source: UnattendedSource,
    /// When the command set it, Unix seconds; `null` as configured.
    pub since_unix_s: Option<u64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UnattendedSource {
    #[default]
    Config,
    Command,
}

/// A scheduled check: when it came due, whether it ran, and why not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduledCheck {
    /// When it came due, Unix seconds.
    pub unix_s: u64,
    /// It moved the robot and measured (its reply is `verify`).
    pub ran: bool,
    /// Why it was skipped, or why the verification it ran failed; `null` when it ran and
    /// gave a reply.
    pub reason: Option<String>,
}

/// A result's key figures: the identified `t_flange_sensor` (mm, degrees, `trans-rz-ry-rx`),
/// its standard deviations and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResultFigures {
    pub campaign: String,
    pub t_flange_sensor: crate::core::pose::Pose6,
    pub t_flange_sensor_std: Option<crate::core::pose::Pose6>,
    pub verdict: Option<crate::report::verdict::Outcome>,
}

impl ResultFigures {
    pub fn of(result: &crate::daemon::records::ResultFile) -> Self {
        ResultFigures {
            campaign: result.campaign.clone(),
            t_flange_sensor: result.report.sensor,
            t_flange_sensor_std: result.report.sensor_std(),
            verdict: result.report.verdict.as_ref().map(|v| v.verdict),
        }
    }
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
    /// A STOP the daemon sent did not get through; it keeps trying for `retrying_ms`.
    StopNotDelivered {
        error: String,
        retrying_ms: u64,
    },
    /// How the retries after a STOP that did not get through ended.
    StopRetried {
        delivered: bool,
        attempts: u32,
        error: Option<String>,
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
    Stopped(Stopped),
    Result(Box<CampaignResult>),
    Accepted(Activated),
    Rejected(Rejected),
    History(History),
    RolledBack(RolledBack),
    Taught(Taught),
    Verified(Verified),
    Checked(Box<CheckReport>),
    Unattended(UnattendedVerification),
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

/// What became of the STOP sent for `abort` or `stop` (the fields both replies carry).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StopDelivery {
    pub stop_sent: bool,
    pub stop_attempts: u32,
    pub first_stop_error: Option<String>,
    pub stop_error: Option<String>,
}

fn one() -> u32 {
    1
}

fn is_one(n: &u32) -> bool {
    *n == 1
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aborted {
    pub aborted: bool,
    /// Whether a STOP reached the controller.
    pub stop_sent: bool,
    /// STOPs sent; more than one when the first did not get through and the daemon kept
    /// trying (absent: one).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub stop_attempts: u32,
    /// Why the first STOP did not get through.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_stop_error: Option<String>,
    /// Why the last STOP did not get through (only when none did).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_error: Option<String>,
}

/// `stop`: the STOP's fate, and whether a running step was dropped and the campaign paused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stopped {
    pub stop_sent: bool,
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub stop_attempts: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_stop_error: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_error: Option<String>,
    /// The campaign was busy and is now paused (`resume` goes on).
    pub campaign_paused: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignResult {
    pub campaign: String,
    /// The campaign's `result.json`.
    pub result: crate::daemon::records::ResultFile,
    /// The campaign's `report.txt`, the human report (`null` when the file is missing).
    #[serde(default)]
    pub report_text: Option<String>,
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
    /// The active calibration's stored verifications, oldest first (the newest
    /// [`HISTORY_VERIFICATIONS`]); absent when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub verifications: Vec<crate::daemon::verifications::VerificationRecord>,
    /// The trend over all of them (absent with fewer than 3 tested).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verification_trend: Option<crate::core::verify::trend::Trend>,
}

/// The most verifications a `history` reply lists (the trend uses them all).
pub const HISTORY_VERIFICATIONS: usize = 100;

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

/// `verify`: how far the jig origin moved between the poses with the active calibration,
/// against `[acceptance] max_verify_deviation_mm`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Verified {
    pub calibration: String,
    /// Poses measured (those left out not counted).
    pub poses: usize,
    /// Poses left out because every reading of them was refused by the quality gate, one
    /// line each (`pose K: why`); absent when none was.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<String>,
    /// Largest jig-origin deviation from the poses' mean, mm.
    pub max_deviation_mm: f64,
    /// The threshold it was judged against, mm.
    pub threshold_mm: f64,
    /// The spread against the threshold alone.
    pub verdict: crate::report::verdict::Outcome,
    /// The statistical test (`core::verify`): `ok`, `drift` or `recalibrate`, the estimated
    /// SCP change with its std, statistic and p-value. Absent when it could not be made.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test: Option<crate::core::verify::VerifyTest>,
    /// Why there is no `test`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub test_error: Option<String>,
    /// The trend over every stored verification of this calibration, this one included
    /// (`core::verify::trend`): the creep rate per component and which are significant.
    /// Absent with fewer than 3 tested verifications.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trend: Option<Box<crate::core::verify::trend::Trend>>,
    /// The sensor's internal temperature with its last frame, °C (absent when the sensor
    /// reports none: only the Gocator link does).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_temperature_c: Option<f64>,
}

/// `check`: what the devices say where the robot stands; nothing moved. Each item is `null`
/// when it could not be had, and `problems` says why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckReport {
    /// The controller as it identifies itself.
    pub controller: Option<ControllerIdentity>,
    /// Servo, e-stop, mode, fault and motion, in words.
    pub state: Option<String>,
    /// Whether the state allows a campaign to move the robot.
    pub ready_for_motion: bool,
    /// The joints, degrees.
    pub joints_deg: Option<Vec<f64>>,
    /// The frame counter of the one trigger.
    pub sensor_frame: Option<u64>,
    /// The five string points were found in the profile.
    pub five_points: bool,
    /// The jig's pose computed from them, `{J}` in `{P}` (mm, degrees, `trans-rz-ry-rx`).
    pub t_sensor_jig: Option<crate::core::pose::Pose6>,
    /// The sheet's tilt against the strings on faces AB and AC, degrees (0: square).
    pub face_tilts_deg: Option<[f64; 2]>,
    /// Five points found and the jig's pose computed.
    pub jig_seen: bool,
    /// What keeps `ok` false, one sentence each.
    pub problems: Vec<String>,
    /// What the operator should know although nothing failed (an ambiguous view).
    pub warnings: Vec<String>,
    /// Controller identified, ready for motion, joints read, jig seen.
    pub ok: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerIdentity {
    pub name: String,
    pub protocol_version: u32,
    pub axes: usize,
}

impl Reply {
    /// The answer to `abort`: whether the STOP reached the controller.
    pub fn aborted(stop: StopDelivery) -> Self {
        Reply::Aborted(Aborted {
            aborted: true,
            stop_sent: stop.stop_sent,
            stop_attempts: stop.stop_attempts,
            first_stop_error: stop.first_stop_error,
            stop_error: stop.stop_error,
        })
    }

    /// The answer to `stop`.
    pub fn stopped(stop: StopDelivery, campaign_paused: bool) -> Self {
        Reply::Stopped(Stopped {
            stop_sent: stop.stop_sent,
            stop_attempts: stop.stop_attempts,
            first_stop_error: stop.first_stop_error,
            stop_error: stop.stop_error,
            campaign_paused,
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
            Command::Stop => Reply::Stopped(read(result)?),
            Command::Result { .. } => Reply::Result(Box::new(read(result)?)),
            Command::Accept { .. } => Reply::Accepted(read(result)?),
            Command::Reject => Reply::Rejected(read(result)?),
            Command::History => Reply::History(read(result)?),
            Command::Rollback { .. } => Reply::RolledBack(read(result)?),
            Command::Teach { .. } => Reply::Taught(read(result)?),
            Command::Verify => Reply::Verified(read(result)?),
            Command::Check => Reply::Checked(Box::new(read(result)?)),
            Command::Unattended { .. } => Reply::Unattended(read(result)?),
        })
    }
}
