//! Settling, for every protocol: the one loop that waits for a move to end.
//!
//! A move is complete when the controller is not in motion and every joint is within
//! `settle.tolerance_deg` of the target on `settle.consecutive_reads` readings in a row. Before
//! every reading the link is watched ([`RobotWire::watch`]); a polled protocol is read every
//! `settle.poll_interval_ms`, a streamed one on each new state message. The wait ends with
//! STOP (the guard's policy, [`super::stop`]) and a named error:
//! - past `settle.deadline_ms`: [`RobotError::SettleDeadline`];
//! - e-stop, servo loss, a fault: [`RobotError::FaultDuringMove`];
//! - the controller refused the move after accepting it (Fanuc's late FAILURE), the link
//!   dropped on a controller that stops the arm when it does (MotoROS, Stäubli), or a lost
//!   link that could not be restored: [`RobotError::SettleInterrupted`], naming the cause;
//! - the arm standing still away from the target after it moved:
//!   [`RobotError::StoppedShort`].
//!
//! A link lost on a controller whose motion goes on without it (ABB, Fanuc, UR, the line
//! protocol) is reopened at once, with the backoff, and the wait goes on: the move is not
//! resent, and the next MOVE finds a live link.

use super::link::link_failed;
use super::wire::RobotWire;
use super::Guarded;
use crate::devices::robot::error::RobotError;
use crate::devices::robot::seam::SettleReport;
use crate::devices::robot::settings::Settle;
use tokio::time::{sleep_until, Instant};

/// The bookkeeping of one wait: deadline, the run of readings at the target, the figures.
#[derive(Debug)]
struct Settling<'a> {
    target_deg: &'a [f64],
    settle: Settle,
    start: Instant,
    deadline: Instant,
    connects_before: u64,
    consecutive: u32,
    standing_short: u32,
    polls: u32,
    last_error_deg: f64,
    last_in_motion: bool,
}

impl<'a> Settling<'a> {
    fn start(target_deg: &'a [f64], settle: &Settle, connects: u64) -> Self {
        let start = Instant::now();
        Settling {
            target_deg,
            settle: settle.clone(),
            start,
            deadline: start + settle.deadline,
            connects_before: connects,
            consecutive: 0,
            standing_short: 0,
            polls: 0,
            last_error_deg: f64::INFINITY,
            last_in_motion: true,
        }
    }

    fn past_deadline(&self) -> bool {
        Instant::now() >= self.deadline
    }

    /// Takes one reading; `true` once at the target and not in motion on
    /// `consecutive_reads` readings in a row.
    fn arrived(&mut self, joints_deg: &[f64], in_motion: bool) -> bool {
        self.polls += 1;
        let max_error_deg = joints_deg
            .iter()
            .zip(self.target_deg)
            .map(|(j, t)| (j - t).abs())
            .fold(0.0, f64::max);
        self.last_error_deg = max_error_deg;
        self.last_in_motion = in_motion;
        let at_target = max_error_deg <= self.settle.tolerance_deg;
        self.standing_short = if !in_motion && !at_target {
            self.standing_short + 1
        } else {
            0
        };
        if !in_motion && at_target {
            self.consecutive += 1;
            self.consecutive >= self.settle.consecutive_reads
        } else {
            self.consecutive = 0;
            false
        }
    }

    /// Standing still away from the target on enough readings in a row (at least two, so that
    /// one reading between a controller's reply and its start of motion cannot count).
    fn stopped_short(&self) -> bool {
        self.standing_short >= self.settle.consecutive_reads.max(2)
    }

    fn report(&self, joints_deg: Vec<f64>, connects: u64) -> SettleReport {
        SettleReport {
            polls: self.polls,
            elapsed: self.start.elapsed(),
            max_error_deg: self.last_error_deg,
            joints_deg,
            reconnects: connects.saturating_sub(self.connects_before),
        }
    }
}

impl<W: RobotWire> Guarded<W> {
    /// Waits until the robot has settled at `target_deg`; see the module doc.
    pub async fn wait_settled(&mut self, target_deg: &[f64]) -> Result<SettleReport, RobotError> {
        self.joint_count(target_deg)?;
        let caps = self.wire.capabilities();
        let settle = self.settings.settle.clone();
        let mut settling = Settling::start(target_deg, &settle, self.life.connects);
        let mut has_moved = false;
        let mut link_failures = 0u32;
        let mut first = true;
        let outcome = loop {
            if settling.past_deadline() {
                let stop = self.stop_outcome().await;
                break Err(RobotError::SettleDeadline {
                    deadline_ms: settle.deadline.as_millis() as u64,
                    max_error_deg: settling.last_error_deg,
                    in_motion: settling.last_in_motion,
                    stop,
                });
            }
            if let Err(cause) = self.wire.watch().await {
                if let Err(e) = self
                    .settle_link_trouble(cause, caps.stops_on_link_loss)
                    .await
                {
                    break Err(e);
                }
                continue;
            }
            if !caps.state_streamed && !first {
                sleep_until((Instant::now() + settle.poll_interval).min(settling.deadline)).await;
            }
            first = false;
            let reading = match self.read_once_connected().await {
                Ok(reading) => {
                    link_failures = 0;
                    reading
                }
                Err(cause)
                    if link_failed(&cause) || matches!(cause, RobotError::Connect { .. }) =>
                {
                    link_failures += 1;
                    let give_up =
                        caps.stops_on_link_loss || link_failures > self.settings.read_retries;
                    let trouble = if give_up {
                        self.settle_gave_up(cause).await
                    } else {
                        self.settle_link_trouble(cause, false).await
                    };
                    match trouble {
                        Ok(()) => continue,
                        Err(e) => break Err(e),
                    }
                }
                Err(e) => break Err(e),
            };
            if let Some(reason) = self.not_ready(&reading, true) {
                let stop = self.stop_outcome().await;
                break Err(RobotError::FaultDuringMove {
                    reason,
                    state: reading.state,
                    stop,
                });
            }
            has_moved |=
                reading.state.in_motion || self.has_left_start(&reading, settle.tolerance_deg);
            if settling.arrived(&reading.joints_deg, reading.state.in_motion) {
                self.wire.after_settled().await;
                break Ok(settling.report(reading.joints_deg, self.life.connects));
            }
            if has_moved && settling.stopped_short() {
                let stop = self.stop_outcome().await;
                break Err(RobotError::StoppedShort {
                    max_error_deg: settling.last_error_deg,
                    reads: settling.standing_short,
                    stop,
                });
            }
        };
        self.move_in_flight = None;
        outcome
    }

    /// Something went wrong with the link while settling: a controller that stops the arm on
    /// link loss, or an answer that is not a link failure (a late refusal), ends the wait; a
    /// lost link on a controller whose motion goes on is reopened and the wait goes on.
    async fn settle_link_trouble(
        &mut self,
        cause: RobotError,
        stops_on_link_loss: bool,
    ) -> Result<(), RobotError> {
        self.after_failure(&cause);
        if stops_on_link_loss || !link_failed(&cause) {
            return self.settle_gave_up(cause).await;
        }
        tracing::warn!(error = %cause, "robot link lost while settling; reconnecting (the move is not resent)");
        match self.ensure_connected(self.settings.backoff).await {
            Ok(()) => Ok(()),
            Err(reconnect) => {
                let cause = RobotError::Disconnected {
                    endpoint: self.wire.endpoint(),
                    reason: format!("{cause}; reconnecting failed: {reconnect}"),
                };
                self.settle_gave_up(cause).await
            }
        }
    }

    async fn settle_gave_up(&mut self, cause: RobotError) -> Result<(), RobotError> {
        self.after_failure(&cause);
        let stop = self.stop_outcome().await;
        Err(RobotError::SettleInterrupted {
            cause: Box::new(cause),
            stop,
        })
    }
}
