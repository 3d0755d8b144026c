//! Why a unit of campaign work stops, typed. The text of each is what the campaign record's
//! `reason` says (the operator edge), so an operator reads the cause and where it happened.

use super::motion::{Outstanding, StandstillError, StopReport};
use super::persist::PersistError;
use crate::core::five_point::FivePointError;
use crate::core::profile::ExtractionError;
use crate::daemon::api::RefusalKind;
use crate::devices::robot::RobotError;
use crate::devices::sensor::SensorError;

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
    /// A move failed in a way that may leave the robot moving: a STOP was tried (and retried
    /// while it did not get through).
    #[error("robot: {fault}; {stop}")]
    Stopped {
        fault: Box<RobotError>,
        stop: StopReport,
    },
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
    /// The controller reports motion that the daemon did not command (nothing of its own is
    /// outstanding): it is never stopped behind anyone's back.
    #[error("preflight: the robot is moving, and not on the daemon's command (a jog at the pendant?); the daemon does not stop a motion it did not start: finish or stop that motion (`scpcal ctl stop` sends STOP), then resume")]
    MovingNotOurs,
    /// The daemon's own motion kept going and could not be stopped.
    #[error("preflight: the robot is still moving after {was}, and the daemon could not stop it: {error}; stop the robot at the pendant or with `scpcal ctl stop`, make sure it stands still, then resume")]
    OwnMotionNotStopped {
        was: Outstanding,
        error: StandstillError,
    },
    #[error("pose {pose}: {fault}")]
    AtPose { pose: String, fault: Fault },
    #[error("sample {id}: {message}")]
    Encode { id: String, message: String },
    #[error("cannot {what}: {source}")]
    Persist { what: String, source: PersistError },
    /// A sample's journal line that did not reach the disk (`pending`).
    #[error("cannot save {what} to the journal: {error}")]
    Flush { what: String, error: String },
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
