//! Scheduled checks (`[verify] every`, `at`): when one comes due the engine runs `verify` on
//! its own, but only where unattended verification motion is allowed (`[verify] unattended =
//! true`, never by default), no campaign is under way (a person may be at the jig) and the
//! robot reads idle and ready. Otherwise the check is skipped: logged, shown in the job's
//! `scheduled_check`, and nothing moves (the robot's state is read, no motion is sent).

use super::{Engine, Reply};
use crate::daemon::api::{EngineError, ScheduledCheck};
use crate::daemon::config::VerifySchedule;
use crate::devices::robot::RobotController;
use crate::devices::sensor::LineSensor;
use tokio::time::{sleep_until, Instant};

/// Unix time as the daemon reckons it: the wall clock at its start plus tokio's monotonic
/// time since (a step of the wall clock does not reorder the verifications; paused-time
/// tests move it with the scheduled checks).
#[derive(Debug, Clone, Copy)]
pub(super) struct Clock {
    start_unix_ms: u64,
    start: Instant,
}

impl Clock {
    pub(super) fn start() -> Self {
        Clock {
            start_unix_ms: (now_unix_s() * 1000.0) as u64,
            start: Instant::now(),
        }
    }

    pub(super) fn unix_ms(&self) -> u64 {
        self.start_unix_ms + self.start.elapsed().as_millis() as u64
    }
}

/// When the next scheduled check is due (tokio time, so paused-time tests drive it): an
/// instant fixed when the schedule starts and after each check, so the loop's other wake-ups
/// (the heartbeat) do not push it back.
pub(super) struct Due {
    schedule: VerifySchedule,
    next: Option<Instant>,
}

fn now_unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl Due {
    pub(super) fn start(schedule: VerifySchedule) -> Self {
        let mut due = Due {
            schedule,
            next: None,
        };
        due.ran();
        due
    }

    /// Resolves when the next check is due; never when none is scheduled.
    pub(super) async fn wait(&self) {
        match self.next {
            Some(at) => sleep_until(at).await,
            None => std::future::pending().await,
        }
    }

    /// The check that came due is being handled (or the schedule starts): the period counts
    /// from now, and a time of day just reached is at least a second away.
    pub(super) fn ran(&mut self) {
        let now = Instant::now();
        self.next = self
            .schedule
            .wait(std::time::Duration::ZERO, now_unix_s())
            .map(|w| now + w.max(std::time::Duration::from_secs(1)));
    }
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Why the check that came due must not move the robot, or `None` when it may.
    pub(super) async fn scheduled_refusal(&mut self) -> Option<String> {
        if !self.settings.verify_schedule.unattended {
            return Some(
                "unattended verification motion is not allowed ([verify] unattended = false)"
                    .into(),
            );
        }
        if let Some(c) = self
            .current
            .as_ref()
            .filter(|c| !c.record.phase.is_terminal())
        {
            return Some(format!(
                "campaign {} is {} (someone may be at the jig)",
                c.record.id,
                super::phase_name(c.record.phase)
            ));
        }
        if self.own_motion.is_some() {
            return Some("a motion the daemon commanded may still be going on".into());
        }
        match self.health.robot_ready(self.devices.robot.state().await) {
            Ok(state) if state.in_motion => Some("the robot is moving".into()),
            Ok(_) => None,
            Err(e) => Some(format!("the robot is not idle and ready: {e}")),
        }
    }

    pub(super) fn scheduled_skipped(&mut self, reason: String) {
        tracing::warn!("scheduled verify skipped: {reason}");
        self.outcomes.scheduled_check = Some(ScheduledCheck {
            unix_s: now_unix_s() as u64,
            ran: false,
            reason: Some(reason),
        });
    }

    pub(super) fn scheduled_ran(&mut self, answer: &Result<Reply, EngineError>) {
        let reason = match answer {
            Ok(Reply::Verified(v)) => {
                let verdict = v.test.as_ref().map_or("no test", |t| t.verdict.name());
                tracing::info!(
                    calibration = %v.calibration,
                    "scheduled verify: {verdict}, jig-origin spread {:.3} mm",
                    v.max_deviation_mm
                );
                None
            }
            Ok(other) => Some(format!("verify answered {other:?}")),
            Err(e) => {
                tracing::warn!("scheduled verify failed: {e}");
                Some(e.to_string())
            }
        };
        self.outcomes.scheduled_check = Some(ScheduledCheck {
            unix_s: now_unix_s() as u64,
            ran: true,
            reason,
        });
    }
}
