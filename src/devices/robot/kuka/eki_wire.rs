//! [`KukaEkiWire`]: the EthernetKRL path as a [`RobotWire`] (`protocol/kuka.md`).
//!
//! One TCP connection to the channel of `deploy/kuka/eki/ScpCal.xml`. A reader task cuts the
//! stream into documents ([`XmlStreamCodec`], bounded) and publishes every `<ScpState>`; a
//! document that cannot be read ends the link (the stream cannot be resynchronised). A read
//! waits for a state that arrived after the call. A move is one `<ScpCmd>` numbered the last
//! `Ack` plus one, accepted when a state shows `Ack` at that number with `Result` 1; a STOP is
//! `<ScpStop/>`, acknowledged when `Stops` grows.
//!
//! What the program guarantees, and so what this wire declares: a STOP is acknowledged
//! (`scp_on_stop` counts it); the answer comes after the program's checks; the program brakes
//! when the connection drops (`scp_on_lost`, the channel's ALIVE flag); the state is streamed.

use super::answer::{fault_name, move_answer, reading};
use super::config::KukaEkiLink;
use super::eki::{self, EkiCommand, PROGRAM_VERSION};
use super::state::{KukaState, KUKA_AXES};
use super::wire_common::{self, six_axes};
use super::xml::{Element, XmlStreamCodec};
use crate::devices::robot::error::RobotError;
use crate::devices::robot::guard::{Capabilities, MoveError, Reading, RobotWire, WireCounters};
use crate::devices::robot::limits::{MotionLimits, MoveTarget};
use crate::devices::robot::message::{as_sent, Identity, JOINT_DECIMALS};
use crate::devices::robot::seam::SetupError;
use crate::devices::robot::settings::ClientSettings;
use futures::StreamExt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::tcp::OwnedWriteHalf;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::{timeout, timeout_at, Instant};
use tokio_util::codec::FramedRead;

#[derive(Debug, Clone)]
enum Feed {
    Waiting,
    State { seq: u64, state: Arc<KukaState> },
    Lost(String),
}

struct Link {
    write: OwnedWriteHalf,
    feed: watch::Receiver<Feed>,
    reader: JoinHandle<()>,
}

impl Drop for Link {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

/// The EthernetKRL wire; connects on the guard's first request.
pub struct KukaEkiWire {
    link_config: KukaEkiLink,
    request_timeout: Duration,
    connect_timeout: Duration,
    link: Option<Link>,
    /// The newest state and its number (numbering goes on across connections).
    latest: Option<(u64, Arc<KukaState>)>,
    counters: WireCounters,
    rejected: Arc<AtomicU64>,
}

impl KukaEkiWire {
    pub fn new(link_config: KukaEkiLink, settings: &ClientSettings) -> Self {
        KukaEkiWire {
            link_config,
            request_timeout: settings.request_timeout,
            connect_timeout: settings.connect_timeout,
            link: None,
            latest: None,
            counters: WireCounters::default(),
            rejected: Arc::new(AtomicU64::new(0)),
        }
    }

    fn disconnected(&self, reason: impl Into<String>) -> RobotError {
        RobotError::Disconnected {
            endpoint: self.endpoint(),
            reason: reason.into(),
        }
    }

    fn timeout_error(&mut self, verb: &'static str) -> RobotError {
        self.counters.timeouts += 1;
        RobotError::Timeout {
            verb,
            timeout_ms: self.request_timeout.as_millis() as u64,
            attempts: 1,
        }
    }

    /// The first state numbered above `after`, waiting at most until `deadline`.
    async fn state_after(
        &mut self,
        after: u64,
        deadline: Instant,
        verb: &'static str,
    ) -> Result<Arc<KukaState>, RobotError> {
        loop {
            let Some(link) = self.link.as_mut() else {
                return Err(self.disconnected("not connected"));
            };
            let feed = link.feed.borrow_and_update().clone();
            match feed {
                Feed::State { seq, state } if seq > after => {
                    self.latest = Some((seq, state.clone()));
                    return Ok(state);
                }
                Feed::Lost(reason) => return Err(self.disconnected(reason)),
                _ => {}
            }
            match timeout_at(deadline, link.feed.changed()).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return Err(self.disconnected("the EKI reader ended")),
                Err(_) => return Err(self.timeout_error(verb)),
            }
        }
    }

    fn latest_seq(&self) -> u64 {
        self.latest.as_ref().map_or(0, |(seq, _)| *seq)
    }

    /// A state newer than the call.
    async fn fresh(&mut self, verb: &'static str) -> Result<Arc<KukaState>, RobotError> {
        let deadline = Instant::now() + self.request_timeout;
        self.state_after(self.latest_seq(), deadline, verb).await
    }

    async fn write_document(&mut self, doc: &Element) -> Result<(), RobotError> {
        let mut text = doc.to_xml().into_bytes();
        text.extend_from_slice(b"\r\n");
        let limit = self.request_timeout;
        let endpoint = self.endpoint();
        let Some(link) = self.link.as_mut() else {
            return Err(self.disconnected("not connected"));
        };
        self.counters.requests += 1;
        match timeout(limit, link.write.write_all(&text)).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(RobotError::Disconnected {
                endpoint,
                reason: format!("write failed: {e}"),
            }),
            Err(_) => Err(self.timeout_error("EKI write")),
        }
    }
}

/// Reads documents until the stream ends or cannot be read.
async fn read_feed(
    mut documents: FramedRead<tokio::net::tcp::OwnedReadHalf, XmlStreamCodec>,
    tx: watch::Sender<Feed>,
    mut seq: u64,
    rejected: Arc<AtomicU64>,
) {
    loop {
        match documents.next().await {
            None => {
                tx.send_replace(Feed::Lost("the controller closed the EKI channel".into()));
                return;
            }
            Some(Err(e)) => {
                rejected.fetch_add(1, Ordering::Relaxed);
                tx.send_replace(Feed::Lost(format!("EKI stream unusable: {e}")));
                return;
            }
            Some(Ok(doc)) => match eki::parse_state(&doc) {
                Ok(state) => {
                    seq += 1;
                    tx.send_replace(Feed::State {
                        seq,
                        state: Arc::new(state),
                    });
                }
                Err(e) => {
                    rejected.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(error = %e, "EKI document dropped");
                }
            },
        }
    }
}

impl RobotWire for KukaEkiWire {
    fn protocol(&self) -> &'static str {
        "kuka-eki"
    }

    fn endpoint(&self) -> String {
        format!("kuka-eki://{}", self.link_config.address())
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            stop_acknowledged: true,
            move_reply_before_motion: false,
            busy_resend: false,
            sequenced_replies: false,
            stops_on_link_loss: true,
            state_streamed: true,
        }
    }

    fn check_limits(&self, limits: &MotionLimits) -> Result<(), SetupError> {
        six_axes(limits)
    }

    fn is_connected(&self) -> bool {
        self.link.is_some()
    }

    async fn connect(&mut self) -> Result<Identity, RobotError> {
        self.link = None;
        let address = self.link_config.address();
        let stream =
            wire_common::connect(&address, self.connect_timeout, || self.endpoint()).await?;
        let (read, write) = stream.into_split();
        let (tx, feed) = watch::channel(Feed::Waiting);
        let reader = tokio::spawn(read_feed(
            FramedRead::new(read, XmlStreamCodec),
            tx,
            self.latest_seq(),
            self.rejected.clone(),
        ));
        self.link = Some(Link {
            write,
            feed,
            reader,
        });
        // The program sends a state every 20 ms: the first one proves it runs.
        let first = match self.fresh("EKI first state").await {
            Ok(state) => state,
            Err(e) => {
                self.link = None;
                return Err(e);
            }
        };
        if first.version != PROGRAM_VERSION {
            self.link = None;
            return Err(RobotError::ProtocolVersion {
                got: first.version.max(0) as u32,
                supported: PROGRAM_VERSION as u32,
            });
        }
        Ok(Identity {
            protocol_version: PROGRAM_VERSION as u32,
            axis_count: KUKA_AXES,
            controller_name: "KUKA-EKI-scpcal_eki".into(),
        })
    }

    fn disconnect(&mut self) {
        self.link = None;
    }

    async fn identify(&mut self) -> Result<Identity, RobotError> {
        self.fresh("EKI state").await?;
        Ok(Identity {
            protocol_version: PROGRAM_VERSION as u32,
            axis_count: KUKA_AXES,
            controller_name: "KUKA-EKI-scpcal_eki".into(),
        })
    }

    async fn read(&mut self) -> Result<Reading, RobotError> {
        let state = self.fresh("EKI state").await?;
        Ok(reading(&state))
    }

    fn as_sent(&self, target: &MoveTarget) -> MoveTarget {
        // Axes with four decimals; the program's velocity is an INT ($VEL_AXIS).
        MoveTarget {
            joints_deg: target
                .joints_deg
                .iter()
                .map(|j| as_sent(*j, JOINT_DECIMALS))
                .collect(),
            speed_pct: target.speed_pct.round(),
        }
    }

    async fn send_move(
        &mut self,
        target: &MoveTarget,
        _from: &Reading,
        _give_up: Instant,
    ) -> Result<(), MoveError> {
        let sent = self.as_sent(target);
        let before = match &self.latest {
            Some((_, state)) if self.link.is_some() => state.clone(),
            _ => return Err(MoveError::NotSent(self.disconnected("not connected"))),
        };
        let seq = before.ack.saturating_add(1);
        let mut axes_deg = [0.0; KUKA_AXES];
        for (slot, j) in axes_deg.iter_mut().zip(&sent.joints_deg) {
            *slot = *j;
        }
        let doc = EkiCommand::Move {
            seq,
            vel_pct: sent.speed_pct,
            axes_deg,
        }
        .to_document();
        let after = self.latest_seq();
        self.write_document(&doc)
            .await
            .map_err(MoveError::Unconfirmed)?;
        let deadline = Instant::now() + self.request_timeout;
        let mut seen = after;
        loop {
            let state = self
                .state_after(seen, deadline, "MOVE")
                .await
                .map_err(MoveError::Unconfirmed)?;
            seen = self.latest_seq();
            if let Some(answer) = move_answer(seq, &before, &state) {
                return answer;
            }
        }
    }

    async fn send_stop(&mut self) -> Result<(), RobotError> {
        if self.link.is_none() {
            self.connect().await?;
        }
        let before = self.latest.as_ref().map_or(i32::MIN, |(_, s)| s.stops);
        self.write_document(&EkiCommand::Stop.to_document()).await?;
        let deadline = Instant::now() + self.request_timeout;
        loop {
            let state = self
                .state_after(self.latest_seq(), deadline, "STOP")
                .await?;
            if state.stops > before {
                return Ok(());
            }
        }
    }

    async fn watch(&mut self) -> Result<(), RobotError> {
        let lost = match self.link.as_ref().map(|l| l.feed.borrow().clone()) {
            Some(Feed::Lost(reason)) => Some(reason),
            None => Some("not connected".to_string()),
            _ => None,
        };
        match lost {
            Some(reason) => Err(self.disconnected(reason)),
            None => Ok(()),
        }
    }

    fn fault_name(&self, code: u32) -> Option<&'static str> {
        fault_name(code)
    }

    fn counters(&self) -> WireCounters {
        WireCounters {
            frames_rejected: self.rejected.load(Ordering::Relaxed),
            ..self.counters
        }
    }
}
