//! Scheduled checks (`[verify] every`, `at`): when one comes due the engine runs `verify` on
//! its own, but only where unattended verification motion is allowed (`[verify] unattended =
//! true`, or the `unattended` command since the start; never by default), no campaign is
//! under way (a person may be at the jig) and the robot reads idle and ready. Otherwise the check is skipped: logged, shown in the job's
//! `scheduled_check`, and nothing moves (the robot's state is read, no motion is sent).

use super::{Engine, Reply};
use crate::daemon::api::{EngineError, ScheduledCheck, UnattendedSource, UnattendedVerification};
use crate::daemon::clock::Clock;
use crate::daemon::config::VerifySchedule;
use crate::devices::robot::RobotController;
use crate::devices::sensor::LineSensor;
use std::time::Duration;

/// When the next scheduled check is due, on the daemon's [`Clock`] (so a test's manual clock
/// drives it): fixed when the schedule starts and after each check, so the loop's other
/// wake-ups (the heartbeat) do not push it back.
pub(super) struct Due {
    schedule: VerifySchedule,
    clock: Clock,
    /// Unix ms.
    next: Option<u64>,
}

impl Due {
    /// The schedule of a daemon started at `started_unix_ms` (the period counts from then).
    pub(super) fn start(schedule: VerifySchedule, clock: Clock, started_unix_ms: u64) -> Self {
        let mut due = Due {
            schedule,
            clock,
            next: None,
        };
        due.plan_from(started_unix_ms);
        due
    }

    /// Resolves when the next check is due; never when none is scheduled.
    pub(super) async fn wait(&self) {
        match self.next {
            Some(at) => self.clock.sleep_until(at).await,
            None => std::future::pending().await,
        }
    }

    /// The check that came due is being handled (or the schedule starts): the period counts
    /// from now, and a time of day just reached is at least a second away.
    pub(super) fn ran(&mut self) {
        self.plan_from(self.clock.unix_ms());
    }

    fn plan_from(&mut self, now: u64) {
        self.next = self
            .schedule
            .wait(Duration::ZERO, now as f64 / 1000.0)
            .map(|w| now + w.max(Duration::from_secs(1)).as_millis() as u64);
    }
}

impl<R: RobotController, S: LineSensor> Engine<R, S> {
    /// Why the check that came due must not move the robot, or `None` when it may.
    pub(super) async fn scheduled_refusal(&mut self) -> Option<String> {
        let permission = &self.outcomes.unattended;
        if !permission.allowed {
            return Some(match permission.source {
                UnattendedSource::Config => "unattended verification motion is not allowed \
                     ([verify] unattended = false, and no `unattended` command allowed it)"
                    .into(),
                UnattendedSource::Command => {
                    "unattended verification motion was revoked (the `unattended` command)".into()
                }
            });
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

    /// The `unattended` command: allows or revokes unattended verification motion until the
    /// next command or the daemon's restart (never persisted: a restart is back at the
    /// configuration, so it never leaves motion allowed that the file does not allow).
    pub(super) fn set_unattended(&mut self, allow: bool) -> UnattendedVerification {
        tracing::warn!(
            "unattended verification motion {} by command",
            if allow { "allowed" } else { "revoked" }
        );
        self.outcomes.unattended = UnattendedVerification {
            allowed: allow,
            source: UnattendedSource::Command,
            since_unix_s: Some(self.clock.unix_ms() / 1000),
        };
        self.outcomes.unattended.clone()
    }

    pub(super) fn scheduled_skipped(&mut self, reason: String) {
        tracing::warn!("scheduled verify skipped: {reason}");
        self.outcomes.scheduled_check = Some(ScheduledCheck {
            unix_s: self.clock.unix_ms() / 1000,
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
            unix_s: self.clock.unix_ms() / 1000,
            ran: true,
            reason,
        });
    }
}
