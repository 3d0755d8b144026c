//! The job state machine every interface shows (`protocol/operator.md`'s `job`, the Modbus
//! register map of `protocol/modbus.md`): one calibration campaign seen as a PLC sees a job.
//!
//! It is not a second bookkeeping: [`Job::of`] is a pure function of the engine's published
//! [`Status`] (the campaign's phase and progress, and the key figures the engine keeps in
//! [`Outcomes`](crate::daemon::api::Outcomes)), so every interface shows the same state at the
//! same moment, and the state can never disagree with what the engine does.
//!
//! ```text
//!            start                                   (all poses)        result saved
//!   Idle ──────────▶ Preparing ──▶ Running ────────────────────────▶ ... ──▶ Deciding
//!   Done ─┘             ▲            │  ▲                                       │
//!   Aborted ┘           │   placement│  │ jig_moved                 accept/reject│
//!   Error(final) ┘      │       done ▼  │                                       ▼
//!                       │        WaitingForJig                               Done
//!                resume │
//!                     Error(resumable) ◀── a fault, a stop, a daemon restart
//!   abort from any busy state ──▶ Aborted
//! ```
//!
//! The shape follows the OPC UA Machine Vision companion specification (OPC 40100-1) where
//! it fits: recipe = the `[campaigns.NAME]` section, job = one campaign run (its id is the
//! job id), result = the identified `t_flange_sensor` with its std and verdict. The
//! departures (a state for the jig handshake, a decision state, no Preoperational/Halted) are
//! listed in `protocol/modbus.md` (section "The job state machine").
//!
//! Every pose here is `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and
//! degrees.

use crate::core::pose::Pose6;
use crate::daemon::api::{Command, Phase, Status, Verified};
use crate::report::verdict::Outcome;
use serde::{Deserialize, Serialize};

#[cfg(test)]
mod tests;

/// The job's state, with the number every register map and variable carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// No campaign, or none since the daemon started that is still open.
    Idle,
    /// The preflight: devices, limits, the plan and that the first pose sees the jig.
    Preparing,
    /// Measuring poses, identifying, or a `verify` moving the robot.
    Running,
    /// A placement is done: the jig must be moved to the next one, then `jig_moved`.
    WaitingForJig,
    /// A result is ready and waits for `accept` or `reject`.
    Deciding,
    /// The job ended with a decision: accepted (the calibration is active) or rejected.
    Done,
    /// A fault paused the job (resumable), the daemon was restarted during it (resumable), or
    /// the identification failed (final).
    Error,
    /// Aborted by a command; the samples are kept.
    Aborted,
}

impl JobState {
    pub const ALL: [JobState; 8] = [
        JobState::Idle,
        JobState::Preparing,
        JobState::Running,
        JobState::WaitingForJig,
        JobState::Deciding,
        JobState::Done,
        JobState::Error,
        JobState::Aborted,
    ];

    /// The state's number (Modbus input register `state`).
    pub fn code(self) -> u16 {
        match self {
            JobState::Idle => 0,
            JobState::Preparing => 1,
            JobState::Running => 2,
            JobState::WaitingForJig => 3,
            JobState::Deciding => 4,
            JobState::Done => 5,
            JobState::Error => 6,
            JobState::Aborted => 7,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            JobState::Idle => "idle",
            JobState::Preparing => "preparing",
            JobState::Running => "running",
            JobState::WaitingForJig => "waiting_for_jig",
            JobState::Deciding => "deciding",
            JobState::Done => "done",
            JobState::Error => "error",
            JobState::Aborted => "aborted",
        }
    }
}

/// What the job is doing while `running`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Step {
    Measuring,
    Identifying,
    Verifying,
}

/// The outcome so far of the current (or last) job, as a number for programs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResultCode {
    /// No job yet.
    None,
    /// A job is under way (preparing, running, waiting for the jig).
    InProgress,
    /// A result is ready and passes every `[acceptance]` criterion.
    ResultPass,
    /// A result is ready and fails its verdict: `accept` is refused (the operator port's
    /// `accept --force` can still take it).
    ResultFail,
    /// A result is ready without a verdict (stored by a version that kept none).
    ResultUnjudged,
    /// Accepted: the result is the active calibration.
    Accepted,
    /// Rejected: the result was discarded.
    Rejected,
    /// Aborted by a command.
    Aborted,
    /// Paused by a fault or a stop; `resume` once the cause is cleared.
    Paused,
    /// The daemon was stopped during the job; `resume` goes on.
    Interrupted,
    /// The identification failed; the job is over.
    IdentificationFailed,
}

impl ResultCode {
    pub const ALL: [ResultCode; 11] = [
        ResultCode::None,
        ResultCode::InProgress,
        ResultCode::ResultPass,
        ResultCode::ResultFail,
        ResultCode::ResultUnjudged,
        ResultCode::Accepted,
        ResultCode::Rejected,
        ResultCode::Aborted,
        ResultCode::Paused,
        ResultCode::Interrupted,
        ResultCode::IdentificationFailed,
    ];

    /// The number (Modbus input register `result_code`).
    pub fn code(self) -> u16 {
        match self {
            ResultCode::None => 0,
            ResultCode::InProgress => 1,
            ResultCode::ResultPass => 10,
            ResultCode::ResultFail => 11,
            ResultCode::ResultUnjudged => 12,
            ResultCode::Accepted => 20,
            ResultCode::Rejected => 21,
            ResultCode::Aborted => 30,
            ResultCode::Paused => 40,
            ResultCode::Interrupted => 41,
            ResultCode::IdentificationFailed => 50,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ResultCode::None => "none",
            ResultCode::InProgress => "in_progress",
            ResultCode::ResultPass => "result_pass",
            ResultCode::ResultFail => "result_fail",
            ResultCode::ResultUnjudged => "result_unjudged",
            ResultCode::Accepted => "accepted",
            ResultCode::Rejected => "rejected",
            ResultCode::Aborted => "aborted",
            ResultCode::Paused => "paused",
            ResultCode::Interrupted => "interrupted",
            ResultCode::IdentificationFailed => "identification_failed",
        }
    }
}

/// The commands a PLC interface offers, each one engine [`Command`] (the operator port's
/// names in brackets where they differ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobCommand {
    Start,
    /// The jig stands at the requested placement (`continue`).
    JigMoved,
    Accept,
    Reject,
    Abort,
    Stop,
    Resume,
    Verify,
    /// Scheduled checks may move the robot unattended (`unattended` with `allow: true`).
    AllowUnattended,
    /// They may not (`unattended` with `allow: false`).
    RevokeUnattended,
}

impl JobCommand {
    pub const ALL: [JobCommand; 10] = [
        JobCommand::Start,
        JobCommand::JigMoved,
        JobCommand::Accept,
        JobCommand::Reject,
        JobCommand::Abort,
        JobCommand::Stop,
        JobCommand::Resume,
        JobCommand::Verify,
        JobCommand::AllowUnattended,
        JobCommand::RevokeUnattended,
    ];

    pub fn name(self) -> &'static str {
        match self {
            JobCommand::Start => "start",
            JobCommand::JigMoved => "jig_moved",
            JobCommand::Accept => "accept",
            JobCommand::Reject => "reject",
            JobCommand::Abort => "abort",
            JobCommand::Stop => "stop",
            JobCommand::Resume => "resume",
            JobCommand::Verify => "verify",
            JobCommand::AllowUnattended => "allow_unattended",
            JobCommand::RevokeUnattended => "revoke_unattended",
        }
    }

    /// The engine command it is; `campaign` for `start` (`None`: the default campaign).
    /// `accept` never forces: a result that fails its verdict is for a person to take.
    pub fn to_command(self, campaign: Option<String>) -> Command {
        match self {
            JobCommand::Start => Command::Start { campaign },
            JobCommand::JigMoved => Command::Continue,
            JobCommand::Accept => Command::Accept { force: false },
            JobCommand::Reject => Command::Reject,
            JobCommand::Abort => Command::Abort,
            JobCommand::Stop => Command::Stop,
            JobCommand::Resume => Command::Resume,
            JobCommand::Verify => Command::Verify,
            JobCommand::AllowUnattended => Command::Unattended { allow: true },
            JobCommand::RevokeUnattended => Command::Unattended { allow: false },
        }
    }
}

/// The last result's key figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobResult {
    /// The campaign (job id) it came from.
    pub campaign: String,
    /// Identified `t_flange_sensor`, mm and degrees, `trans-rz-ry-rx`.
    pub t_flange_sensor: Pose6,
    /// Its standard deviations (`null` where the estimator gives none).
    pub t_flange_sensor_std: Option<Pose6>,
    pub verdict: Option<Outcome>,
}

/// The active calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobCalibration {
    pub id: String,
    /// When it was accepted, Unix seconds (`null` when unknown); its age is now minus this.
    pub accepted_unix_s: Option<u64>,
}

/// The job as every interface shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    pub state: JobState,
    /// [`JobState::code`].
    pub state_code: u16,
    /// While `running`: measuring, identifying or verifying.
    pub step: Option<Step>,
    pub result_code: ResultCode,
    /// [`ResultCode::code`].
    pub result_code_number: u16,
    /// The job id (the campaign id) and its recipe (the campaign's name); `null` when idle.
    pub job_id: Option<String>,
    pub recipe: Option<String>,
    /// The placement being measured, 0-based; while `waiting_for_jig`, the one the jig must
    /// be moved to.
    pub placement: Option<usize>,
    pub placement_name: Option<String>,
    pub placements: usize,
    /// Samples saved and planned.
    pub poses_done: usize,
    pub poses_planned: usize,
    /// `poses_done / poses_planned`, per mille.
    pub progress_permille: u16,
    /// `waiting_for_jig`: the PLC moves the jig, then answers `jig_moved`.
    pub jig_move_requested: bool,
    /// `error` from which `resume` goes on.
    pub resumable: bool,
    /// Why the job paused, failed or was aborted, for people.
    pub reason: Option<String>,
    /// The newest identification result.
    pub result: Option<JobResult>,
    /// The active calibration.
    pub calibration: Option<JobCalibration>,
    /// The last `verify` since the daemon started.
    pub verify: Option<Verified>,
    /// The last scheduled check since the daemon started (`[verify] every` / `at`): ran,
    /// or skipped and why. Absent before the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scheduled_check: Option<crate::daemon::api::ScheduledCheck>,
    /// Whether a scheduled check may move the robot with nobody at the cell, and who said
    /// so (`[verify] unattended`, or the `unattended` command since the start).
    #[serde(default)]
    pub unattended_verification: crate::daemon::api::UnattendedVerification,
}

impl Job {
    /// The job the engine's status shows.
    pub fn of(status: &Status) -> Job {
        let outcomes = &status.outcomes;
        let campaign = status.campaign.as_ref();
        let phase = campaign.map(|c| c.phase);
        let (state, result_code) = match phase {
            None => (JobState::Idle, ResultCode::None),
            Some(Phase::Preflight) => (JobState::Preparing, ResultCode::InProgress),
            Some(Phase::Measuring | Phase::Identifying) => {
                (JobState::Running, ResultCode::InProgress)
            }
            Some(Phase::WaitingForJig) => (JobState::WaitingForJig, ResultCode::InProgress),
            Some(Phase::AwaitingDecision) => {
                let verdict = outcomes
                    .result
                    .as_ref()
                    .filter(|r| campaign.is_some_and(|c| c.id == r.campaign))
                    .and_then(|r| r.verdict);
                let code = match verdict {
                    Some(Outcome::Pass) => ResultCode::ResultPass,
                    Some(Outcome::Fail) => ResultCode::ResultFail,
                    None => ResultCode::ResultUnjudged,
                };
                (JobState::Deciding, code)
            }
            Some(Phase::Accepted) => (JobState::Done, ResultCode::Accepted),
            Some(Phase::Rejected) => (JobState::Done, ResultCode::Rejected),
            Some(Phase::Aborted) => (JobState::Aborted, ResultCode::Aborted),
            Some(Phase::Paused) => (JobState::Error, ResultCode::Paused),
            Some(Phase::Interrupted) => (JobState::Error, ResultCode::Interrupted),
            Some(Phase::Failed) => (JobState::Error, ResultCode::IdentificationFailed),
        };
        // A verify moves the robot between jobs: shown as running, the job's own outcome
        // kept.
        let (state, step) = if outcomes.verifying {
            (JobState::Running, Some(Step::Verifying))
        } else {
            let step = match phase {
                Some(Phase::Measuring) => Some(Step::Measuring),
                Some(Phase::Identifying) => Some(Step::Identifying),
                _ => None,
            };
            (state, step)
        };
        let (done, planned) = campaign.map_or((0, 0), |c| (c.samples, c.planned));
        let progress_permille = (done.min(planned) * 1000).checked_div(planned).unwrap_or(0) as u16;
        Job {
            state,
            state_code: state.code(),
            step,
            result_code,
            result_code_number: result_code.code(),
            job_id: campaign.map(|c| c.id.clone()),
            recipe: campaign.map(|c| c.name.clone()),
            placement: campaign.map(|c| c.placement),
            placement_name: campaign.map(|c| c.placement_name.clone()),
            placements: campaign.map_or(0, |c| c.placements),
            poses_done: done,
            poses_planned: planned,
            progress_permille,
            jig_move_requested: phase == Some(Phase::WaitingForJig) && !outcomes.verifying,
            resumable: matches!(phase, Some(Phase::Paused | Phase::Interrupted)),
            reason: campaign.and_then(|c| c.reason.clone()),
            result: outcomes.result.as_ref().map(|r| JobResult {
                campaign: r.campaign.clone(),
                t_flange_sensor: r.t_flange_sensor,
                t_flange_sensor_std: r.t_flange_sensor_std,
                verdict: r.verdict,
            }),
            calibration: status.active_calibration.as_ref().map(|id| JobCalibration {
                id: id.clone(),
                accepted_unix_s: outcomes.calibration_accepted_unix_s,
            }),
            verify: outcomes.verify.clone(),
            scheduled_check: outcomes.scheduled_check.clone(),
            unattended_verification: outcomes.unattended.clone(),
        }
    }

    /// Whether `command` fits this state. The engine checks again (and is the authority);
    /// this is what a PLC interface refuses at once, with its own error, rather than queue.
    /// `abort` and `stop` always pass: stopping must never wait on a state.
    pub fn allows(&self, command: JobCommand) -> bool {
        let idle_like = matches!(
            self.state,
            JobState::Idle | JobState::Done | JobState::Aborted
        ) || (self.state == JobState::Error && !self.resumable);
        match command {
            // A permission, not a motion: it may change in any state (it only matters when
            // a scheduled check comes due).
            JobCommand::Abort
            | JobCommand::Stop
            | JobCommand::AllowUnattended
            | JobCommand::RevokeUnattended => true,
            JobCommand::Start | JobCommand::Verify => idle_like,
            JobCommand::JigMoved => self.state == JobState::WaitingForJig,
            // A failing result is refused here as the engine refuses it: forcing it is for a
            // person at the operator port.
            JobCommand::Accept => {
                self.state == JobState::Deciding
                    && matches!(
                        self.result_code,
                        ResultCode::ResultPass | ResultCode::ResultUnjudged
                    )
            }
            JobCommand::Reject => self.state == JobState::Deciding,
            JobCommand::Resume => self.state == JobState::Error && self.resumable,
        }
    }
}

/// The status as the operator port sends it: every member of [`Status`] as before, and the
/// derived `job`.
#[derive(Serialize)]
pub struct StatusWithJob<'a> {
    #[serde(flatten)]
    pub status: &'a Status,
    pub job: Job,
}

impl<'a> StatusWithJob<'a> {
    pub fn new(status: &'a Status) -> Self {
        StatusWithJob {
            status,
            job: Job::of(status),
        }
    }
}
