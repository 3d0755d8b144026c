//! The sensor link skeleton: [`SensorLink`], one [`LineSensor`] over any [`SensorWire`].
//!
//! The rules every sensor protocol follows are written here once (the list is in [`wire`]'s
//! header): connecting with backoff ([`SensorLink::ensure_connected`]), re-triggering and
//! timeouts ([`SensorLink::acquire`]), freshness ([`freshness`]), bad-frame and link-loss
//! counting, the ping, the statistics. A protocol is only a wire: `tcp` (`protocol/sensor.md`)
//! and `genicam` (`protocol/genicam.md`) are the two so far.
//!
//! All waiting uses the tokio clock, so the tests run it on paused time.

pub mod freshness;
pub mod wire;

use crate::devices::backoff::Backoff;
use crate::devices::sensor::{
    LineSensor, LinkStats, Measurement, PingReply, SensorError, SensorLinkConfig, SensorMode,
};
use freshness::{judge, CallWindow, FrameCounter, Freshness};
use futures::future::BoxFuture;
use std::io;
use std::time::Duration;
use tokio::time::{sleep, timeout, timeout_at, Instant};
pub use wire::{
    Assembled, FailedCall, FrameIndex, FrameStamp, Provenance, Received, SensorFrame,
    SensorTemperatures, SensorWire, TriggerRequest, Triggered, WireError,
};

/// The waits and retries of a link, from `[links.sensor]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSettings {
    pub mode: SensorMode,
    pub connect_timeout: Duration,
    pub trigger_timeout: Duration,
    pub trigger_retries: u32,
    pub ping_timeout: Duration,
    pub backoff: Backoff,
}

impl LinkSettings {
    pub fn from_config(config: &SensorLinkConfig) -> Self {
        LinkSettings {
            mode: config.mode,
            connect_timeout: Duration::from_millis(config.connect_timeout_ms),
            trigger_timeout: Duration::from_millis(config.trigger_timeout_ms),
            trigger_retries: config.trigger_retries,
            ping_timeout: Duration::from_millis(config.ping_timeout_ms),
            backoff: config.effective_backoff(),
        }
    }
}

/// A line sensor: the skeleton's rules over one protocol's wire. Connects on first use.
pub struct SensorLink<W: SensorWire> {
    wire: W,
    settings: LinkSettings,
    connected: bool,
    connected_before: bool,
    /// The next trigger id or ping nonce (never reused within 2³² requests).
    next_id: u32,
    frames: FrameCounter,
    last_frame: Option<SensorFrame>,
    stats: LinkStats,
}

/// How one attempt of a call ended.
enum Attempt {
    Measured(Measurement),
    Failed,
}

impl<W: SensorWire> SensorLink<W> {
    pub fn with_wire(wire: W, settings: LinkSettings) -> Self {
        SensorLink {
            wire,
            settings,
            connected: false,
            connected_before: false,
            next_id: 1,
            frames: FrameCounter::default(),
            last_frame: None,
            stats: LinkStats::default(),
        }
    }

    pub fn settings(&self) -> &LinkSettings {
        &self.settings
    }

    /// The mode this link asks for.
    pub fn mode(&self) -> SensorMode {
        self.settings.mode
    }

    pub fn wire(&self) -> &W {
        &self.wire
    }

    /// Open the connection now (requests do it on demand).
    pub async fn connect(&mut self) -> Result<(), SensorError> {
        self.ensure_connected().await
    }

    pub fn is_connected(&self) -> bool {
        self.connected
    }

    fn take_id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    /// Close the connection (if any); `true` if one was open.
    fn close_link(&mut self) -> bool {
        let was = self.connected;
        if was {
            self.wire.close();
            self.connected = false;
        }
        was
    }

    /// The connection ended or failed under us.
    fn lose_link(&mut self) {
        if self.close_link() {
            self.stats.link_losses += 1;
        }
    }

    fn lost(&self) -> SensorError {
        SensorError::LinkLost {
            address: self.wire.peer(),
        }
    }

    /// Connect if not connected: up to `backoff.max_attempts()` attempts of `connect_timeout`
    /// each, waiting `backoff.delay_after(k)` after the k-th failure; a refusing device ends it
    /// at once.
    async fn ensure_connected(&mut self) -> Result<(), SensorError> {
        if self.connected {
            return Ok(());
        }
        let backoff = self.settings.backoff;
        let mut last_error = None;
        for attempt in 1..=backoff.max_attempts() {
            if attempt > 1 {
                sleep(backoff.delay_after(attempt - 1)).await;
            }
            match timeout(self.settings.connect_timeout, self.wire.connect()).await {
                Ok(Ok(())) => {
                    self.connected = true;
                    if self.connected_before {
                        self.stats.reconnects += 1;
                    }
                    self.connected_before = true;
                    self.frames.reset();
                    return Ok(());
                }
                Ok(Err(WireError::Refused(reason))) => {
                    self.wire.close();
                    return Err(SensorError::Device {
                        device: self.wire.peer(),
                        reason,
                    });
                }
                Ok(Err(WireError::Unreachable(e))) => last_error = Some(e),
                Ok(Err(e @ WireError::Lost(_))) => last_error = Some(io::Error::other(e)),
                Err(_) => {
                    self.wire.close();
                    last_error = Some(io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!(
                            "no connection within {} ms",
                            self.settings.connect_timeout.as_millis()
                        ),
                    ));
                }
            }
        }
        Err(SensorError::Connect {
            address: self.wire.peer(),
            attempts: backoff.max_attempts(),
            source: last_error.unwrap_or_else(|| io::Error::other("no attempt made")),
        })
    }

    /// One measurement: `1 + trigger_retries` attempts, each a new trigger with
    /// `trigger_timeout` for its answer, reconnecting before an attempt when the link is down.
    /// A call that ends without a measurement drops its connection, so a sensor that stopped
    /// answering gets a fresh one.
    async fn acquire(&mut self) -> Result<Measurement, SensorError> {
        let attempts = self.settings.trigger_retries + 1;
        let mut call = FailedCall {
            attempts,
            timeout_ms: self.settings.trigger_timeout.as_millis() as u64,
            ..FailedCall::default()
        };
        let mut window: Option<CallWindow> = None;
        for _ in 0..attempts {
            self.ensure_connected().await?;
            let id = self.take_id();
            let window = match window.as_mut() {
                Some(w) => {
                    w.last_id = id;
                    *w
                }
                None => *window.insert(CallWindow::new(id, Instant::now())),
            };
            self.stats.triggers_sent += 1;
            let deadline = Instant::now() + self.settings.trigger_timeout;
            let request = TriggerRequest {
                id,
                mode: self.settings.mode,
            };
            match timeout_at(deadline, self.wire.trigger(request, deadline)).await {
                Ok(Ok(triggered)) => self.stats.stale_replies += triggered.discarded,
                Ok(Err(_)) | Err(_) => {
                    call.lost += 1;
                    self.lose_link();
                    continue;
                }
            }
            if let Attempt::Measured(m) = self.await_answer(deadline, &window, &mut call).await? {
                return Ok(m);
            }
        }
        self.close_link();
        Err(self.wire.no_measurement(call))
    }

    /// Take what arrives until a fresh, new frame makes a measurement or `deadline` passes.
    async fn await_answer(
        &mut self,
        deadline: Instant,
        window: &CallWindow,
        call: &mut FailedCall,
    ) -> Result<Attempt, SensorError> {
        loop {
            let received = match timeout_at(deadline, self.wire.receive(deadline)).await {
                Err(_) => Received::Nothing,
                Ok(Ok(received)) => received,
                Ok(Err(_)) => {
                    call.lost += 1;
                    self.lose_link();
                    return Ok(Attempt::Failed);
                }
            };
            match received {
                Received::Nothing => {
                    call.missed += 1;
                    self.stats.missed_replies += 1;
                    return Ok(Attempt::Failed);
                }
                Received::Bad(why) => {
                    call.rejected += 1;
                    call.last_rejection = Some(why);
                    self.stats.rejected_buffers += 1;
                }
                Received::Pong { .. } | Received::Unrelated => {}
                Received::Frame { stamp, frame } => match judge(&stamp, window, &mut self.frames) {
                    Freshness::Stale => {
                        call.stale += 1;
                        self.stats.stale_replies += 1;
                    }
                    Freshness::Repeated => {
                        call.repeated += 1;
                        self.stats.repeated_frames += 1;
                    }
                    Freshness::New(accepted) => match self.wire.assemble(frame, &accepted) {
                        Assembled::Done(m) => {
                            self.stats.measurements += 1;
                            self.last_frame = Some(accepted);
                            return Ok(Attempt::Measured(m));
                        }
                        Assembled::NeedMore => {}
                        Assembled::WrongKind { got } => {
                            return Err(SensorError::WrongReply {
                                address: self.wire.peer(),
                                expected: self.settings.mode.name(),
                                got,
                            })
                        }
                    },
                },
            }
        }
    }

    /// A ping: its answer within `ping_timeout`; any frame meanwhile is stale (no trigger call
    /// is running).
    async fn ping_once(&mut self) -> Result<PingReply, SensorError> {
        self.ensure_connected().await?;
        let nonce = self.take_id();
        let start = Instant::now();
        let deadline = start + self.settings.ping_timeout;
        if !matches!(
            timeout_at(deadline, self.wire.send_ping(nonce, deadline)).await,
            Ok(Ok(()))
        ) {
            self.lose_link();
            return Err(self.lost());
        }
        loop {
            match timeout_at(deadline, self.wire.receive(deadline)).await {
                Err(_) | Ok(Ok(Received::Nothing)) => {
                    return Err(SensorError::PingTimeout {
                        address: self.wire.peer(),
                        timeout_ms: self.settings.ping_timeout.as_millis() as u64,
                    })
                }
                Ok(Err(_)) => {
                    self.lose_link();
                    return Err(self.lost());
                }
                Ok(Ok(Received::Pong {
                    nonce: n,
                    sensor_timestamp_us,
                })) if n == nonce => {
                    return Ok(PingReply {
                        round_trip: start.elapsed(),
                        sensor_timestamp_us,
                    })
                }
                Ok(Ok(Received::Frame { .. })) => self.stats.stale_replies += 1,
                Ok(Ok(Received::Bad(_))) => self.stats.rejected_buffers += 1,
                Ok(Ok(Received::Pong { .. } | Received::Unrelated)) => {}
            }
        }
    }

    fn current_stats(&self) -> LinkStats {
        LinkStats {
            codec: self.wire.codec_stats(),
            ..self.stats
        }
    }
}

impl<W: SensorWire> LineSensor for SensorLink<W> {
    fn trigger(&mut self) -> BoxFuture<'_, Result<Measurement, SensorError>> {
        Box::pin(self.acquire())
    }

    fn ping(&mut self) -> BoxFuture<'_, Result<PingReply, SensorError>> {
        Box::pin(self.ping_once())
    }

    fn stats(&self) -> LinkStats {
        self.current_stats()
    }

    fn last_frame(&self) -> Option<SensorFrame> {
        self.last_frame
    }
}

#[cfg(test)]
mod tests;
