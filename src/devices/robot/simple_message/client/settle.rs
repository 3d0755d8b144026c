//! Completion of a move, read from the state stream: at the target, not in motion, on
//! enough STATUS messages in a row; STOP on deadline, fault or a link that cannot be reopened.

use super::SimpleMessageClient;
use crate::devices::robot::client::SettleReport;
use crate::devices::robot::error::RobotError;
use crate::devices::robot::settle::Settling;
use crate::devices::robot::simple_message::frame::MAX_JOINTS;
use crate::devices::robot::simple_message::message::{moto_command, Status, TriState};
use crate::devices::robot::simple_message::profile::Profile;
use tokio::time::{timeout_at, Instant};

impl SimpleMessageClient {
    /// Waits on the state stream until settled at `target_deg`; see the module doc.
    pub async fn wait_settled(&mut self, target_deg: &[f64]) -> Result<SettleReport, RobotError> {
        let mut settling = Settling::start(
            target_deg,
            self.limits.axis_count(),
            &self.settings.settle,
            self.stats.connects,
        )?;
        let mut last_status_count = self.status_count_at_move.take();
        loop {
            if settling.past_deadline() {
                let stop = self.stop_outcome().await;
                return Err(settling.deadline_error(stop));
            }
            let (joints, status, count) = match self.next_status(settling.deadline()).await {
                Ok(Some(v)) => v,
                Ok(None) => continue,
                Err(lost) => {
                    // The stream went quiet or closed: reopen it (the move is not resent);
                    // if that fails, try STOP over whatever still works and report.
                    match self
                        .ensure_connected(self.settings.backoff.max_attempts())
                        .await
                    {
                        Ok(()) => {
                            last_status_count = None;
                            continue;
                        }
                        Err(_) => {
                            let stop = self.stop_outcome().await;
                            return Err(self.disconnected(format!("{lost}; {stop}")));
                        }
                    }
                }
            };
            if last_status_count.is_some_and(|seen| count <= seen) {
                continue;
            }
            last_status_count = Some(count);
            if let Some(reason) = self.not_ready(&status) {
                let state = Self::controller_state(&status);
                let stop = self.stop_outcome().await;
                return Err(RobotError::FaultDuringMove {
                    reason,
                    state,
                    stop,
                });
            }
            let joints_deg = self.joints_deg(&joints);
            if settling.arrived(&joints_deg, status.in_motion != TriState::Off) {
                if self.sm.profile == Profile::Motoman {
                    // Leave trajectory mode between moves (MotoROS STOP_TRAJ_MODE ends the
                    // INIT_ROS job's streaming); failure here does not undo the arrival.
                    if let Err(e) = self
                        .moto_command("STOP_TRAJ_MODE", moto_command::STOP_TRAJ_MODE)
                        .await
                    {
                        tracing::warn!("STOP_TRAJ_MODE after the move: {e}");
                    }
                }
                return Ok(settling.report(joints_deg, self.stats.connects));
            }
        }
    }

    /// Waits for the next state change (or the deadline); `Ok(None)` when the deadline came
    /// first, `Err` when the stream is dead or silent for `state_timeout`.
    pub(super) async fn next_status(
        &mut self,
        deadline: Instant,
    ) -> Result<Option<([f64; MAX_JOINTS], Status, u64)>, RobotError> {
        let Some(link) = &self.state else {
            return Err(self.disconnected("not connected"));
        };
        let mut rx = link.rx.clone();
        let wake = (Instant::now() + self.sm.state_timeout).min(deadline);
        let changed = timeout_at(wake, rx.changed()).await;
        if changed.is_err() && Instant::now() >= deadline {
            return Ok(None);
        }
        let (joints, status) = self.fresh()?;
        let count = self
            .state
            .as_ref()
            .map(|l| l.rx.borrow().status_count)
            .unwrap_or(0);
        Ok(Some((joints, status, count)))
    }
}
