//! Why a unit of campaign work stops, typed. The text of each is what the campaign record's
//! `reason` says (the operator edge), so an operator reads the cause and where it happened.

use super::persist::PersistError;
use crate::core::five_point::FivePointError;
use crate::core::profile::ExtractionError;
use crate::daemon::api::RefusalKind;
use crate::devices::robot::RobotError;
use crate::devices::sensor::SensorError;
use std::fmt;

/// A device failed, or refused to move.
#[derive(Debug, thiserror::Error)]
pub enum Fault {
    #[error("robot: {0}")]
    Robot(RobotError),
    #[error("sensor: {0}")]
    Sensor(SensorError),
    /// The controller answered but cannot move (e-stop, servos off, a fault code).
    #[error("{0}")]
    NotReady(String),
    /// A move failed in a way that may leave the robot moving: a STOP was tried.
    #[error("robot: {fault}; {stop}")]
    Stopped {
        fault: Box<RobotError>,
        stop: StopAttempt,
    },
}

/// The outcome of a STOP the engine sent on its own.
#[derive(Debug)]
pub enum StopAttempt {
    Sent,
    Failed(Box<RobotError>),
}

impl StopAttempt {
    pub fn of(outcome: Result<(), RobotError>) -> Self {
        match outcome {
            Ok(()) => StopAttempt::Sent,
            Err(e) => StopAttempt::Failed(Box::new(e)),
        }
    }
}

impl fmt::Display for StopAttempt {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopAttempt::Sent => f.write_str("STOP was sent"),
            StopAttempt::Failed(e) => write!(f, "STOP could not be delivered: {e}"),
        }
    }
}

/// Why a measurement fails the quality gate (the pose is retaken, then skipped or paused on).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GateRefusal {
    #[error("profile {frame}: {source}")]
    Extraction { frame: u64, source: ExtractionError },
    #[error("{0}")]
    FivePoint(#[from] FivePointError),
}

impl GateRefusal {
    /// The refusal as the `retake` event's `reason` code.
    pub fn kind(&self) -> RefusalKind {
        use ExtractionError as X;
        use FivePointError as F;
        match self {
            GateRefusal::Extraction { source, .. } => match source {
                X::NoValidPoints { .. } | X::TooFewStrings { .. } => RefusalKind::PointsMissing,
                X::TooManyStrings { .. } | X::ClusterTooWide { .. } => RefusalKind::ExtraPoints,
                X::DepthOrderImplausible { .. }
                | X::SpacingImplausible { .. }
                | X::NotCollinear { .. } => RefusalKind::NotTheJig,
                X::BadSettings(_) => RefusalKind::InvalidSettings,
            },
            GateRefusal::FivePoint(e) => match e {
                F::Ambiguous { .. } | F::AmbiguousFit { .. } => RefusalKind::AmbiguousJigPose,
                F::BadTolerance { .. } | F::BadJig { .. } => RefusalKind::InvalidSettings,
                F::NotFinite { .. }
                | F::OutOfRange { .. }
                | F::Degenerate { .. }
                | F::Collinear
                | F::TooShort { .. }
                | F::OffString { .. }
                | F::Inconsistent { .. }
                | F::PoorFit { .. }
                | F::ParallelString { .. }
                | F::NotConverged { .. } => RefusalKind::PointsDoNotFitJig,
            },
        }
    }
}

/// Why a unit of work paused the campaign.
#[derive(Debug, thiserror::Error)]
pub enum StepError {
    #[error("preflight: {0}")]
    Preflight(Fault),
    #[error("preflight: the robot is still moving (wait until it stops, then resume)")]
    StillMoving,
    #[error("pose {pose}: {fault}")]
    AtPose { pose: String, fault: Fault },
    #[error("sample {id}: {message}")]
    Encode { id: String, message: String },
    #[error("cannot {what}: {source}")]
    Persist { what: String, source: PersistError },
    /// A pause whose record could not be written either.
    #[error("{pause}; cannot persist the campaign: {source}")]
    PauseNotPersisted { pause: String, source: PersistError },
    #[error("the planner crashed: {0}")]
    PlannerCrashed(String),
}

impl StepError {
    /// A failed write, naming what was being written.
    pub fn persist(what: impl Into<String>) -> impl FnOnce(PersistError) -> StepError {
        let what = what.into();
        move |source| StepError::Persist { what, source }
    }
}
