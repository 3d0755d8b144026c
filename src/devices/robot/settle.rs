//! The bookkeeping of `wait_settled` that every link shares: the joint count checked against
//! the limits, the deadline, the run of consecutive reads at the target and not in motion,
//! the figures the report or the deadline error carries.
//!
//! How a link reads its state (polling requests, a state stream, RTDE packages), what it
//! counts as a fault and how it stops stay with the link; each reading is handed to
//! [`Settling::arrived`] and the link acts on the answer.

use super::client::SettleReport;
use super::config::Settle;
use super::error::{RobotError, StopOutcome};
use super::limits::LimitError;
use tokio::time::Instant;

/// One `wait_settled` in progress.
#[derive(Debug)]
pub struct Settling<'a> {
    target_deg: &'a [f64],
    settle: Settle,
    start: Instant,
    deadline: Instant,
    connects_before: u64,
    consecutive: u32,
    polls: u32,
    last_error_deg: f64,
    last_in_motion: bool,
}

impl<'a> Settling<'a> {
    /// Starts the clock; `connects` is the link's connection count now (the report gives
    /// the reconnections since). A target with the wrong number of joints is refused.
    pub fn start(
        target_deg: &'a [f64],
        axis_count: usize,
        settle: &Settle,
        connects: u64,
    ) -> Result<Self, RobotError> {
        if target_deg.len() != axis_count {
            return Err(LimitError::JointCount {
                expected: axis_count,
                got: target_deg.len(),
            }
            .into());
        }
        let start = Instant::now();
        Ok(Settling {
            target_deg,
            settle: settle.clone(),
            start,
            deadline: start + settle.deadline,
            connects_before: connects,
            consecutive: 0,
            polls: 0,
            last_error_deg: f64::INFINITY,
            last_in_motion: true,
        })
    }

    pub fn deadline(&self) -> Instant {
        self.deadline
    }

    pub fn settle(&self) -> &Settle {
        &self.settle
    }

    pub fn past_deadline(&self) -> bool {
        Instant::now() >= self.deadline
    }

    /// Takes one reading (a poll the report counts); `true` once the robot has been at the
    /// target (every joint within tolerance) and not in motion on `consecutive_reads`
    /// readings in a row.
    pub fn arrived(&mut self, joints_deg: &[f64], in_motion: bool) -> bool {
        self.polls += 1;
        let max_error_deg = joints_deg
            .iter()
            .zip(self.target_deg)
            .map(|(j, t)| (j - t).abs())
            .fold(0.0, f64::max);
        self.last_error_deg = max_error_deg;
        self.last_in_motion = in_motion;
        if !in_motion && max_error_deg <= self.settle.tolerance_deg {
            self.consecutive += 1;
            self.consecutive >= self.settle.consecutive_reads
        } else {
            self.consecutive = 0;
            false
        }
    }

    /// The report after [`Settling::arrived`] said so; `joints_deg` is the last reading and
    /// `connects` the link's connection count now.
    pub fn report(&self, joints_deg: Vec<f64>, connects: u64) -> SettleReport {
        SettleReport {
            polls: self.polls,
            elapsed: self.start.elapsed(),
            max_error_deg: self.last_error_deg,
            joints_deg,
            reconnects: connects.saturating_sub(self.connects_before),
        }
    }

    /// The error once the deadline passed, with the outcome of the STOP the link sent.
    pub fn deadline_error(&self, stop: StopOutcome) -> RobotError {
        RobotError::SettleDeadline {
            deadline_ms: self.settle.deadline.as_millis() as u64,
            max_error_deg: self.last_error_deg,
            in_motion: self.last_in_motion,
            stop,
        }
    }
}
