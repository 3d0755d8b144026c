//! `watch` and `--follow`: the event stream behind one progress line, and when following
//! ends (the campaign needs the operator; it paused or failed, with its exit code).

use super::output::Output;
use super::print::{or_dash, phase_name};
use super::CtlError;
use crate::daemon::api::{CampaignStatus, Event, Phase, Status};
use crate::daemon::operator::protocol::StreamLine;
use crate::daemon::operator::Subscription;
use std::future::Future;
use std::io::Write;

/// When `follow` returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Until {
    /// `watch`: Ctrl-C, or the campaign paused or failed.
    Interrupted,
    /// `--follow`: the campaign needs the operator (or paused or failed).
    NeedsOperator,
}

/// Prints the stream's progress until `until`. A campaign that moved on into `paused` or
/// `interrupted` ends it with [`CtlError::CampaignPaused`], into `failed` or `aborted` with
/// [`CtlError::CampaignFailed`], so scripts can tell from the exit code.
pub(super) async fn follow<W: Write>(
    mut subscription: Subscription,
    mut progress: Progress,
    until: Until,
    json: bool,
    out: &mut Output<W>,
    interrupted: impl Future,
) -> Result<(), CtlError> {
    tokio::pin!(interrupted);
    if !json {
        out.progress(&progress.line())?;
    }
    loop {
        let line = tokio::select! {
            _ = &mut interrupted => break,
            line = subscription.next() => line?,
        };
        let Some(line) = line else {
            out.finish()?;
            return Err(CtlError::StreamEnded);
        };
        let notices = progress.apply(&line);
        if json {
            out.raw(&line.to_line())?;
        } else {
            for notice in notices {
                out.notice(&notice)?;
            }
            out.progress(&progress.line())?;
        }
        if line == StreamLine::Shutdown {
            out.finish()?;
            return Err(CtlError::StreamEnded);
        }
        if let Some(stopped) = progress.stopped() {
            out.finish()?;
            return Err(stopped);
        }
        if until == Until::NeedsOperator && progress.needs_operator() {
            break;
        }
    }
    out.finish()
}

/// What a campaign is doing, as far as the stream has told.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Mark {
    campaign: String,
    phase: Phase,
    placement: usize,
}

/// The state behind the live display, fed by stream lines.
#[derive(Debug, Default, Clone)]
pub struct Progress {
    status: Status,
    /// The last (campaign, phase, placement) reported, to tell each change once.
    last: Option<Mark>,
    /// The state before the followed command; `None` when not following.
    baseline: Option<Option<Mark>>,
    moved_on: bool,
}

impl Progress {
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// Applies one stream line; returns the notices worth a line of their own.
    pub fn apply(&mut self, line: &StreamLine) -> Vec<String> {
        let mut notices = Vec::new();
        match line {
            StreamLine::Status(status) => self.status = (**status).clone(),
            StreamLine::Lagged { missed } => notices.push(format!(
                "({missed} events missed; the display catches up with the next status)"
            )),
            StreamLine::Shutdown => notices.push("the daemon is shutting down".to_owned()),
            StreamLine::Engine(event) => self.apply_event(event, &mut notices),
        }
        self.note_change(&mut notices);
        notices
    }

    fn current(&mut self, campaign: &str) -> Option<&mut CampaignStatus> {
        self.status
            .campaign
            .as_mut()
            .filter(|current| current.id == campaign)
    }

    fn apply_event(&mut self, event: &Event, notices: &mut Vec<String>) {
        match event {
            Event::Phase {
                campaign,
                phase,
                reason,
            } => {
                if let Some(current) = self.current(campaign) {
                    current.phase = *phase;
                    current.reason = reason.clone();
                }
            }
            Event::Sample {
                campaign,
                samples,
                planned,
                ..
            } => {
                if let Some(current) = self.current(campaign) {
                    current.samples = *samples;
                    current.planned = *planned;
                }
            }
            Event::Skipped { pose, reason, .. } => {
                notices.push(format!("skipped pose {pose}: {reason}"))
            }
            Event::Device { robot, sensor } => {
                self.status.robot = robot.clone();
                self.status.sensor = sensor.clone();
            }
            Event::Result { summary, .. } => notices.push(format!("result: {summary}")),
            Event::Retake {
                pose,
                retake,
                retakes,
                message,
                ..
            } => notices.push(format!(
                "retake {retake}/{retakes} at pose {pose}: {message}"
            )),
            Event::Prediction { prediction, .. } => notices.push(format!(
                "predicted SCP origin std {} ({}, {})",
                prediction
                    .sensor_origin_std_mm
                    .map(|v| format!("{v:.3} mm"))
                    .unwrap_or_else(|| "undetermined".into()),
                prediction.stage,
                prediction.basis
            )),
            Event::StopNotDelivered { error, retrying_ms } => notices.push(format!(
                "STOP did not get through ({error}); retrying for {} s",
                retrying_ms / 1000
            )),
            Event::StopRetried {
                delivered,
                attempts,
                error,
            } => notices.push(match (delivered, error) {
                (true, _) => format!("STOP got through at attempt {attempts}"),
                (false, e) => format!(
                    "STOP could not be delivered after {attempts} attempts ({}): stop the robot at the pendant",
                    e.as_deref().unwrap_or("no reason")
                ),
            }),
        }
    }

    fn mark(&self) -> Option<Mark> {
        self.status.campaign.as_ref().map(|c| Mark {
            campaign: c.id.clone(),
            phase: c.phase,
            placement: c.placement,
        })
    }

    fn note_change(&mut self, notices: &mut Vec<String>) {
        let mark = self.mark();
        if mark == self.last {
            return;
        }
        if let Some(campaign) = &self.status.campaign {
            notices.extend(phase_notice(campaign));
        }
        // Moving on means a new phase or campaign. A placement change alone does not count:
        // status updates may show the next placement a moment before its phase.
        if let Some(baseline) = &self.baseline {
            let key = |m: &Option<Mark>| m.as_ref().map(|m| (m.campaign.clone(), m.phase));
            if key(baseline) != key(&mark) {
                self.moved_on = true;
            }
        }
        self.last = mark;
    }

    /// From now on, `needs_operator` waits for the campaign to move past the current state.
    pub fn mark_baseline(&mut self) {
        self.baseline = Some(self.mark());
        self.moved_on = false;
    }

    /// The campaign moved on since the baseline into a pause or a failure: the error that
    /// ends `watch` and `--follow` with its exit code.
    pub fn stopped(&self) -> Option<CtlError> {
        if !self.moved_on {
            return None;
        }
        let c = self.status.campaign.as_ref()?;
        let reason = c.reason.clone().unwrap_or_else(|| "no reason given".into());
        match c.phase {
            Phase::Paused | Phase::Interrupted => Some(CtlError::CampaignPaused {
                campaign: c.id.clone(),
                phase: phase_name(c.phase),
                reason,
            }),
            Phase::Failed | Phase::Aborted => Some(CtlError::CampaignFailed {
                campaign: c.id.clone(),
                phase: phase_name(c.phase),
                reason,
            }),
            _ => None,
        }
    }

    /// The campaign moved on since the baseline and now waits for the operator (or ended).
    pub fn needs_operator(&self) -> bool {
        self.moved_on
            && self.status.campaign.as_ref().is_some_and(|c| {
                c.phase.is_terminal()
                    || matches!(
                        c.phase,
                        Phase::WaitingForJig
                            | Phase::Paused
                            | Phase::Interrupted
                            | Phase::AwaitingDecision
                    )
            })
    }

    /// The one-line progress display.
    pub fn line(&self) -> String {
        let Some(c) = &self.status.campaign else {
            return format!(
                "no campaign | robot {} | sensor {}",
                or_dash(&self.status.robot),
                or_dash(&self.status.sensor)
            );
        };
        let mut line = format!(
            "{} {} | {} | placement {}/{} {} | samples {}/{}",
            c.name,
            c.id,
            phase_name(c.phase),
            c.placement.saturating_add(1).min(c.placements.max(1)),
            c.placements,
            c.placement_name,
            c.samples,
            c.planned
        );
        if c.planned > 0 {
            let done = c.samples.min(c.planned);
            let percent = done * 100 / c.planned;
            let filled = done * 20 / c.planned;
            line.push_str(&format!(
                " [{}{}] {percent:>3}%",
                "#".repeat(filled),
                "-".repeat(20 - filled)
            ));
        }
        if let Some(reason) = &c.reason {
            line.push_str(&format!(" | {reason}"));
        }
        line
    }
}

fn phase_notice(c: &CampaignStatus) -> Option<String> {
    let reason = c.reason.as_deref().unwrap_or("no reason given");
    Some(match c.phase {
        Phase::Preflight | Phase::Measuring | Phase::Identifying => return None,
        Phase::WaitingForJig => format!(
            "move the jig to placement {}, then `scpcal ctl continue`",
            c.placement_name
        ),
        Phase::Paused => format!("paused: {reason}; `scpcal ctl resume` once it is cleared"),
        Phase::Interrupted => format!("interrupted: {reason}; `scpcal ctl resume` to go on"),
        Phase::AwaitingDecision => {
            "result ready: `scpcal ctl result`, then `accept` or `reject`".to_owned()
        }
        Phase::Failed => format!("campaign {} failed: {reason}", c.id),
        Phase::Accepted | Phase::Rejected | Phase::Aborted => {
            format!("campaign {} {}", c.id, phase_name(c.phase))
        }
    })
}
