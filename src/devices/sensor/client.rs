//! [`TcpLineSensor`]: the host end of `protocol/sensor.md`.
//!
//! What makes an answer a new measurement:
//! - it answers a trigger of the current [`LineSensor::trigger`] call (its trigger id is one
//!   this call sent): an answer to an earlier call's trigger that arrives late is stale, and
//!   taking it would pair a frame with the wrong robot pose;
//! - its frame counter is above the last accepted one on this connection: a bridge that
//!   answers with its cached last frame has not measured anything. The check restarts on a new
//!   connection (a restarted sensor counts from zero again); the trigger ids, which the host
//!   hands out and never reuses within 2³² triggers, still rule out answers to old triggers.
//!
//! A trigger attempt that gets no such answer within `trigger_timeout_ms` is missed and resent
//! (acquiring a frame is idempotent), up to `trigger_retries` more times. A connection that
//! ends or fails is reopened with backoff before the next attempt; a call that ends without a
//! measurement also drops its connection, so a sensor that stopped answering gets a fresh one.
//! All waiting uses the tokio clock.

use super::codec::{Message, SensorCodec, WireFivePoints, WireProfile};
use super::{
    LineSensor, LinkStats, Measurement, PingReply, SensorError, SensorLinkConfig, SensorMode,
};
use crate::devices::sensor::codec::CodecStats;
use bytes::BytesMut;
use futures::future::BoxFuture;
use futures::StreamExt;
use std::io;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::TcpStream;
use tokio::time::{sleep, timeout, timeout_at, Instant};
use tokio_util::codec::{Encoder, FramedRead};

/// One open connection.
struct Link {
    reader: FramedRead<OwnedReadHalf, SensorCodec>,
    writer: OwnedWriteHalf,
}

/// A line sensor over TCP. Connects on first use.
pub struct TcpLineSensor {
    config: SensorLinkConfig,
    link: Option<Link>,
    /// The next trigger id or ping nonce (never reused within 2³² requests).
    next_id: u32,
    /// The frame counter of the last accepted measurement on this connection.
    last_frame: Option<u64>,
    connected_before: bool,
    stats: LinkStats,
}

/// What to do with one received message while waiting for a trigger's answer.
enum Verdict {
    Accept(Measurement),
    Repeated,
    Ignore,
    WrongKind(&'static str),
}

/// Why the attempts of one trigger call failed.
#[derive(Default)]
struct Tally {
    missed: u32,
    lost: u32,
    repeated: u32,
}

impl TcpLineSensor {
    /// A link with a checked configuration; it connects on the first request.
    pub fn new(config: SensorLinkConfig) -> Result<Self, SensorError> {
        config.validate()?;
        Ok(TcpLineSensor {
            config,
            link: None,
            next_id: 1,
            last_frame: None,
            connected_before: false,
            stats: LinkStats::default(),
        })
    }

    pub fn config(&self) -> &SensorLinkConfig {
        &self.config
    }

    /// Open the connection now (requests do it on demand).
    pub async fn connect(&mut self) -> Result<(), SensorError> {
        self.ensure_connected().await
    }

    pub fn is_connected(&self) -> bool {
        self.link.is_some()
    }

    fn ms(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }

    fn take_id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    /// The connection ended or failed under us.
    fn lose_link(&mut self) {
        if self.close_link() {
            self.stats.link_losses += 1;
        }
    }

    /// Close the connection (if any), keeping its decoder's counts; `true` if one was open.
    fn close_link(&mut self) -> bool {
        match self.link.take() {
            Some(link) => {
                self.stats.codec.add(&link.reader.decoder().stats());
                true
            }
            None => false,
        }
    }

    async fn ensure_connected(&mut self) -> Result<(), SensorError> {
        if self.link.is_some() {
            return Ok(());
        }
        let backoff = self.config.reconnect;
        let mut last_error = None;
        for attempt in 1..=backoff.attempts {
            if attempt > 1 {
                sleep(backoff.delay(attempt - 1)).await;
            }
            let connect = TcpStream::connect(self.config.address.as_str());
            match timeout(Self::ms(self.config.connect_timeout_ms), connect).await {
                Ok(Ok(stream)) => {
                    // Small request frames must not wait for Nagle.
                    let _ = stream.set_nodelay(true);
                    let (read, writer) = stream.into_split();
                    self.link = Some(Link {
                        reader: FramedRead::new(read, SensorCodec::new()),
                        writer,
                    });
                    if self.connected_before {
                        self.stats.reconnects += 1;
                    }
                    self.connected_before = true;
                    self.last_frame = None;
                    return Ok(());
                }
                Ok(Err(e)) => last_error = Some(e),
                Err(_) => {
                    last_error = Some(io::Error::new(
                        io::ErrorKind::TimedOut,
                        format!("no connection within {} ms", self.config.connect_timeout_ms),
                    ))
                }
            }
        }
        Err(SensorError::Connect {
            address: self.config.address.clone(),
            attempts: backoff.attempts,
            source: last_error.unwrap_or_else(|| io::Error::other("no attempt made")),
        })
    }

    /// Send one message; `false` (and the link dropped) when the connection failed.
    async fn send(&mut self, message: &Message) -> bool {
        let mut bytes = BytesMut::new();
        // Requests are fixed-size: encoding cannot fail.
        if SensorCodec::new().encode(message, &mut bytes).is_err() {
            return false;
        }
        let Some(link) = self.link.as_mut() else {
            return false;
        };
        let write = link.writer.write_all(&bytes);
        let ok = matches!(
            timeout(Self::ms(self.config.trigger_timeout_ms), write).await,
            Ok(Ok(()))
        );
        if !ok {
            self.lose_link();
        }
        ok
    }

    /// Judge a message received while the triggers `first_id..=current_id` are outstanding.
    fn judge(&mut self, message: Message, first_id: u32, current_id: u32) -> Verdict {
        let got = message.name();
        let (trigger_id, frame_counter, mode, measurement) = match message {
            Message::Profile(p) => (
                p.trigger_id,
                p.frame_counter,
                SensorMode::Profile,
                Measurement::Profile(WireProfile::to_profile(&p)),
            ),
            Message::FivePoints(p) => (
                p.trigger_id,
                p.frame_counter,
                SensorMode::FivePoints,
                Measurement::FivePoints(WireFivePoints::to_reported(&p)),
            ),
            // A late pong, or a message only a host sends: nothing to do with this trigger.
            _ => return Verdict::Ignore,
        };
        if trigger_id.wrapping_sub(first_id) > current_id.wrapping_sub(first_id) {
            self.stats.stale_replies += 1;
            return Verdict::Ignore;
        }
        if mode != self.config.mode {
            return Verdict::WrongKind(got);
        }
        if self.last_frame.is_some_and(|last| frame_counter <= last) {
            self.stats.repeated_frames += 1;
            return Verdict::Repeated;
        }
        self.last_frame = Some(frame_counter);
        self.stats.measurements += 1;
        Verdict::Accept(measurement)
    }

    async fn trigger_once(&mut self) -> Result<Measurement, SensorError> {
        let first_id = self.next_id;
        let attempts = self.config.trigger_retries + 1;
        let mut tally = Tally::default();
        for _ in 0..attempts {
            self.ensure_connected().await?;
            let trigger_id = self.take_id();
            self.stats.triggers_sent += 1;
            let reply = self.config.mode.reply_kind();
            if !self.send(&Message::Trigger { trigger_id, reply }).await {
                tally.lost += 1;
                continue;
            }
            let deadline = Instant::now() + Self::ms(self.config.trigger_timeout_ms);
            while let Some(link) = self.link.as_mut() {
                match timeout_at(deadline, link.reader.next()).await {
                    Err(_) => {
                        tally.missed += 1;
                        self.stats.missed_replies += 1;
                        break;
                    }
                    Ok(None) | Ok(Some(Err(_))) => {
                        tally.lost += 1;
                        self.lose_link();
                        break;
                    }
                    Ok(Some(Ok(message))) => match self.judge(message, first_id, trigger_id) {
                        Verdict::Accept(m) => return Ok(m),
                        Verdict::Repeated => tally.repeated += 1,
                        Verdict::Ignore => {}
                        Verdict::WrongKind(got) => {
                            return Err(SensorError::WrongReply {
                                address: self.config.address.clone(),
                                expected: self.config.mode.name(),
                                got,
                            })
                        }
                    },
                }
            }
        }
        // A sensor that stopped answering may answer a fresh connection.
        self.close_link();
        Err(SensorError::NoMeasurement {
            address: self.config.address.clone(),
            attempts,
            timeout_ms: self.config.trigger_timeout_ms,
            missed: tally.missed,
            lost: tally.lost,
            repeated: tally.repeated,
        })
    }

    async fn ping_once(&mut self) -> Result<PingReply, SensorError> {
        self.ensure_connected().await?;
        let nonce = self.take_id();
        let start = Instant::now();
        if !self.send(&Message::Ping { nonce }).await {
            return Err(self.lost());
        }
        let deadline = start + Self::ms(self.config.ping_timeout_ms);
        loop {
            let Some(link) = self.link.as_mut() else {
                return Err(self.lost());
            };
            match timeout_at(deadline, link.reader.next()).await {
                Err(_) => {
                    return Err(SensorError::PingTimeout {
                        address: self.config.address.clone(),
                        timeout_ms: self.config.ping_timeout_ms,
                    })
                }
                Ok(None) | Ok(Some(Err(_))) => {
                    self.lose_link();
                    return Err(self.lost());
                }
                Ok(Some(Ok(Message::Pong {
                    nonce: n,
                    timestamp_us,
                }))) if n == nonce => {
                    return Ok(PingReply {
                        round_trip: start.elapsed(),
                        sensor_timestamp_us: timestamp_us,
                    })
                }
                Ok(Some(Ok(Message::Profile(_) | Message::FivePoints(_)))) => {
                    // No trigger call is running: any answer to one is late.
                    self.stats.stale_replies += 1;
                }
                Ok(Some(Ok(_))) => {}
            }
        }
    }

    fn lost(&self) -> SensorError {
        SensorError::LinkLost {
            address: self.config.address.clone(),
        }
    }

    fn current_stats(&self) -> LinkStats {
        let mut stats = self.stats;
        let open: CodecStats = self
            .link
            .as_ref()
            .map(|l| l.reader.decoder().stats())
            .unwrap_or_default();
        stats.codec.add(&open);
        stats
    }

    /// The mode this link asks for.
    pub fn mode(&self) -> SensorMode {
        self.config.mode
    }
}

impl LineSensor for TcpLineSensor {
    fn trigger(&mut self) -> BoxFuture<'_, Result<Measurement, SensorError>> {
        Box::pin(self.trigger_once())
    }

    fn ping(&mut self) -> BoxFuture<'_, Result<PingReply, SensorError>> {
        Box::pin(self.ping_once())
    }

    fn stats(&self) -> LinkStats {
        self.current_stats()
    }
}
