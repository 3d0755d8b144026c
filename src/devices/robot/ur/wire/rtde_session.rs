//! The RTDE session of [`UrWire`]: connect, negotiate protocol version 2, read the
//! controller version, set up the output recipe and start the stream (`open_session`), then a
//! reader task that publishes the newest decoded package (`read_feed`), and the wait for a
//! package newer than a reading began (`package_after`). The protocol's codec and recipe are
//! `ur/rtde.rs` and `ur/recipe.rs`; what the wire does with the states is `ur/wire.rs`.

use super::super::recipe::Recipe;
use super::super::rtde::{kind, ClientPackage, ControllerPackage, RtdeCodec};
use super::super::state::{UrState, OUTPUT_VARIABLES};
use super::{UrWire, CB3_MAX_FREQUENCY_HZ, UR_AXES};
use crate::devices::robot::error::RobotError;
use crate::devices::robot::guard::RobotWire;
use crate::devices::robot::message::Identity;
use futures::{SinkExt, StreamExt};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use tokio::net::TcpStream;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::{timeout, timeout_at, Instant};
use tokio_util::codec::Framed;

/// What the reader task publishes.
#[derive(Debug, Clone)]
pub(super) enum Feed {
    Waiting,
    State { seq: u64, state: Arc<UrState> },
    Lost(String),
}

/// One open RTDE session; the reader task ends with it.
pub(super) struct Session {
    pub(super) feed: watch::Receiver<Feed>,
    reader: JoinHandle<()>,
}

impl Drop for Session {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

impl UrWire {
    /// Connects, negotiates and starts the stream.
    pub(super) async fn open_session(&mut self) -> Result<Session, RobotError> {
        let address = self.config.rtde_address();
        let stream = match timeout(self.timeouts.connect, TcpStream::connect(&address)).await {
            Ok(Ok(stream)) => stream,
            Ok(Err(source)) => return Err(self.connect_error(source)),
            Err(_) => {
                return Err(self.connect_error(std::io::Error::new(
                    std::io::ErrorKind::TimedOut,
                    "connect timed out",
                )))
            }
        };
        let _ = stream.set_nodelay(true);
        let mut framed = Framed::new(stream, RtdeCodec);
        let step = |step: &'static str, detail: String| RobotError::Handshake { step, detail };

        match self
            .ask(
                &mut framed,
                ClientPackage::RequestProtocolVersion(2),
                "RTDE protocol version",
            )
            .await?
        {
            ControllerPackage::ProtocolVersionAccepted(true) => {}
            _ => {
                return Err(step(
                    "RTDE protocol version",
                    "refused RTDE protocol version 2 (needs PolyScope 3.4 or 5.0 and later)".into(),
                ))
            }
        }
        let version = match self
            .ask(
                &mut framed,
                ClientPackage::GetUrcontrolVersion,
                "RTDE controller version",
            )
            .await?
        {
            ControllerPackage::UrcontrolVersion(v) => v,
            other => {
                return Err(step(
                    "RTDE controller version",
                    format!("unexpected {other:?}"),
                ))
            }
        };
        if version.major < 5 && self.config.frequency_hz > CB3_MAX_FREQUENCY_HZ {
            return Err(step(
                "RTDE output setup",
                format!(
                    "a CB3 controller ({}.{}) serves at most {CB3_MAX_FREQUENCY_HZ} Hz, link.frequency_hz is {}",
                    version.major, version.minor, self.config.frequency_hz
                ),
            ));
        }
        let variables: Vec<String> = OUTPUT_VARIABLES.iter().map(|v| v.to_string()).collect();
        let setup = ClientPackage::SetupOutputs {
            frequency_hz: self.config.frequency_hz,
            variables: variables.clone(),
        };
        let recipe = match self.ask(&mut framed, setup, "RTDE output setup").await? {
            ControllerPackage::SetupOutputs { recipe_id, types } => {
                Recipe::from_setup_reply(&variables, recipe_id, &types)
                    .map_err(|e| step("RTDE output setup", e.to_string()))?
            }
            other => return Err(step("RTDE output setup", format!("unexpected {other:?}"))),
        };
        if recipe.fields != UrState::recipe(recipe.id).fields {
            return Err(step(
                "RTDE output setup",
                format!("unexpected variable types {:?}", recipe.fields),
            ));
        }
        match self
            .ask(&mut framed, ClientPackage::Start, "RTDE start")
            .await?
        {
            ControllerPackage::Started(true) => {}
            _ => {
                return Err(step(
                    "RTDE start",
                    "the controller refused to start the stream".into(),
                ))
            }
        }
        let identity = Identity {
            protocol_version: 2,
            axis_count: UR_AXES,
            controller_name: format!(
                "UR-{}.{}.{}.{}",
                version.major, version.minor, version.bugfix, version.build
            ),
        };
        if self
            .identity
            .as_ref()
            .is_some_and(|previous| previous != &identity)
        {
            tracing::warn!(?identity, "UR controller version changed across reconnect");
        }
        self.identity = Some(identity);
        self.version = Some(version);
        let (tx, feed) = watch::channel(Feed::Waiting);
        let reader = tokio::spawn(read_feed(
            framed,
            recipe,
            tx,
            self.last_seq,
            self.rejected.clone(),
        ));
        Ok(Session { feed, reader })
    }

    pub(super) fn connect_error(&self, source: std::io::Error) -> RobotError {
        RobotError::Connect {
            endpoint: self.endpoint(),
            attempts: 1,
            source,
        }
    }

    /// Sends one control package and waits for the reply of the same type (text messages in
    /// between are logged, anything else skipped).
    async fn ask(
        &mut self,
        framed: &mut Framed<TcpStream, RtdeCodec>,
        request: ClientPackage,
        what: &'static str,
    ) -> Result<ControllerPackage, RobotError> {
        let raw = request.encode().map_err(|e| RobotError::Handshake {
            step: what,
            detail: e.to_string(),
        })?;
        let expected = raw.kind;
        let deadline = Instant::now() + self.timeouts.request;
        let timed_out = || RobotError::Timeout {
            verb: what,
            timeout_ms: self.timeouts.request.as_millis() as u64,
            attempts: 1,
        };
        match timeout_at(deadline, framed.send(raw)).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.disconnected(format!("write failed: {e}"))),
            Err(_) => return Err(timed_out()),
        }
        loop {
            let raw = match timeout_at(deadline, framed.next()).await {
                Err(_) => return Err(timed_out()),
                Ok(None) => return Err(self.disconnected("connection closed during the handshake")),
                Ok(Some(Err(e))) => return Err(self.disconnected(format!("read failed: {e}"))),
                Ok(Some(Ok(raw))) => raw,
            };
            match ControllerPackage::decode(&raw) {
                Ok(reply) if raw.kind == expected => return Ok(reply),
                Ok(ControllerPackage::Text {
                    message,
                    source,
                    level,
                }) => {
                    tracing::info!(%source, level, "UR controller says: {message}");
                }
                Ok(_) => {}
                Err(e) if raw.kind == expected => {
                    return Err(RobotError::Handshake {
                        step: what,
                        detail: e.to_string(),
                    })
                }
                Err(e) => {
                    self.rejected.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(error = %e, "RTDE package dropped");
                }
            }
        }
    }

    /// The first package numbered above `after`, waiting at most until `deadline`.
    pub(super) async fn package_after(
        &mut self,
        after: u64,
        deadline: Instant,
    ) -> Result<(u64, Arc<UrState>), RobotError> {
        let Some(session) = self.session.as_mut() else {
            return Err(self.disconnected("not connected"));
        };
        loop {
            let feed = session.feed.borrow_and_update().clone();
            match feed {
                Feed::State { seq, state } if seq > after => {
                    self.last_seq = self.last_seq.max(seq);
                    return Ok((seq, state));
                }
                Feed::Lost(reason) => return Err(self.disconnected(reason)),
                _ => {}
            }
            match timeout_at(deadline, session.feed.changed()).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return Err(self.disconnected("the RTDE reader ended")),
                Err(_) => {
                    self.counters.timeouts += 1;
                    let ms = self.timeout_ms();
                    return Err(RobotError::Timeout {
                        verb: "RTDE data",
                        timeout_ms: ms,
                        attempts: 1,
                    });
                }
            }
        }
    }
}

/// Reads packages until the stream ends, publishing each decoded state.
async fn read_feed(
    mut framed: Framed<TcpStream, RtdeCodec>,
    recipe: Recipe,
    tx: watch::Sender<Feed>,
    mut seq: u64,
    rejected: Arc<AtomicU64>,
) {
    loop {
        let raw = match framed.next().await {
            None => {
                tx.send_replace(Feed::Lost("the controller closed RTDE".into()));
                return;
            }
            Some(Err(e)) => {
                tx.send_replace(Feed::Lost(format!("RTDE stream unusable: {e}")));
                return;
            }
            Some(Ok(raw)) => raw,
        };
        if raw.kind != kind::DATA_PACKAGE {
            if let Ok(ControllerPackage::Text {
                message,
                source,
                level,
            }) = ControllerPackage::decode(&raw)
            {
                tracing::info!(%source, level, "UR controller says: {message}");
            } else {
                rejected.fetch_add(1, Ordering::Relaxed);
            }
            continue;
        }
        let state = ControllerPackage::decode(&raw).and_then(|p| match p {
            ControllerPackage::Data { recipe_id, body } => recipe
                .decode(recipe_id, &body)
                .and_then(|values| UrState::from_values(&values)),
            _ => Err(super::super::rtde::RtdeError::UnknownType(raw.kind)),
        });
        match state {
            Ok(state) => {
                seq += 1;
                tx.send_replace(Feed::State {
                    seq,
                    state: Arc::new(state),
                });
            }
            Err(e) => {
                rejected.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(error = %e, "RTDE data package dropped");
            }
        }
    }
}
