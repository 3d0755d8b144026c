//! [`GocatorWire`]: the Gocator Protocol as a [`SensorWire`] under the sensor link skeleton.
//!
//! Connecting opens the control channel, checks the sensor (`connect.rs`: protocol version,
//! system info, states, scan mode, start), then opens the data and health channels. A trigger
//! reads the sensor's clock (Get Time Stamp) and, with a software trigger, sends one. The
//! evidence of freshness this protocol can give is the stamp of each group: the frame index
//! ([`FrameIndex::Monotonic`]) and the sensor's clock at acquisition, which the wire converts
//! to the host clock with the reading taken at the trigger — conservatively (the sensor's
//! reading is taken as if at the moment the request left), so a frame acquired before the
//! trigger maps before it and the skeleton calls it stale. Health messages, read between
//! frames, give the temperatures each frame is reported with.
//!
//! Control commands are request/reply and not cancel-safe: a step cut by the skeleton's
//! deadline leaves the connection to be closed, which the skeleton does.

use super::config::{GocatorAcquisition, GocatorConfig};
use super::control::{
    decode_frame, parse_timestamp, Command, ControlFault, Reply, CONTINUE_ID, MAX_CONTROL_FRAME_LEN,
};
use super::frame::GocatorFrame;
use super::health::indicator;
use super::stream::{DataFault, DataMessage, GdpDecoder, GdpStats, Group, GroupAssembler};
use crate::core::profile::Profile;
use crate::devices::sensor::codec::CodecStats;
use crate::devices::sensor::link::{
    Assembled, FrameIndex, FrameStamp, Provenance, Received, SensorFrame, SensorTemperatures,
    SensorWire, TriggerRequest, Triggered, WireError,
};
use crate::devices::sensor::Measurement;
use bytes::BytesMut;
use futures::StreamExt;
use nalgebra::Vector2;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::time::{timeout_at, Instant};
use tokio_util::codec::FramedRead;

mod connect;

/// The control channel of one connection.
pub(super) struct Control {
    stream: TcpStream,
    buf: BytesMut,
}

impl Control {
    fn new(stream: TcpStream) -> Self {
        Control {
            stream,
            buf: BytesMut::with_capacity(512),
        }
    }

    /// Send `command` and read its reply (continue replies of progressive commands, which
    /// scpcal never sends, are skipped). The payload of an OK reply.
    pub(super) async fn command(&mut self, command: Command) -> Result<Vec<u8>, CommandError> {
        self.stream
            .write_all(&command.encode())
            .await
            .map_err(|e| CommandError::Io(e.to_string()))?;
        loop {
            let frame = loop {
                match decode_frame(&mut self.buf, MAX_CONTROL_FRAME_LEN) {
                    Ok(Some(frame)) => break frame,
                    Ok(None) => {}
                    Err(fault) => return Err(CommandError::Fault(fault)),
                }
                match self.stream.read_buf(&mut self.buf).await {
                    Ok(0) => {
                        return Err(CommandError::Io(
                            "the sensor closed the control channel".into(),
                        ))
                    }
                    Ok(_) => {}
                    Err(e) => return Err(CommandError::Io(e.to_string())),
                }
            };
            if frame.id == CONTINUE_ID {
                continue;
            }
            let reply = Reply::from_frame(frame).map_err(CommandError::Reply)?;
            return reply
                .answer(command)
                .map(<[u8]>::to_vec)
                .map_err(CommandError::Reply);
        }
    }
}

/// Why a control command gave no answer.
#[derive(Debug)]
pub(super) enum CommandError {
    Io(String),
    Fault(ControlFault),
    Reply(super::control::ReplyError),
}

impl std::fmt::Display for CommandError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CommandError::Io(e) => write!(f, "Gocator control channel: {e}"),
            CommandError::Fault(e) => write!(f, "{e}"),
            CommandError::Reply(e) => write!(f, "{e}"),
        }
    }
}

/// One open connection: the three channels.
struct Connection {
    control: Control,
    data: FramedRead<TcpStream, GdpDecoder>,
    groups: GroupAssembler,
    /// `None` when the sensor's health channel could not be opened or has closed.
    health: Option<FramedRead<TcpStream, GdpDecoder>>,
    /// The clock reading of the last trigger: (host instant the request left, sensor µs).
    clock: Option<(Instant, u64)>,
    /// The answer to the last ping, waiting to be received.
    pong: Option<(u32, u64)>,
}

/// A profile of a group, before the skeleton judged it.
pub struct GocatorFrameData {
    points_sensor: Vec<Option<Vector2<f64>>>,
}

/// The Gocator Protocol's wire.
pub struct GocatorWire {
    /// `host` or `host:port` of the control channel.
    address: String,
    gocator: GocatorConfig,
    frame: GocatorFrame,
    connection: Option<Connection>,
    temperatures: Option<SensorTemperatures>,
    /// What the sensor said about itself on the last connect (model, firmware, serial).
    identity: Option<String>,
    closed: GdpStats,
}

impl GocatorWire {
    pub fn new(address: impl Into<String>, gocator: GocatorConfig) -> Self {
        let frame = gocator.frame();
        GocatorWire {
            address: address.into(),
            gocator,
            frame,
            connection: None,
            temperatures: None,
            identity: None,
            closed: GdpStats::default(),
        }
    }

    /// "model 2340, firmware 4.8.2.29, serial 12345" of the sensor last connected to.
    pub fn identity(&self) -> Option<&str> {
        self.identity.as_deref()
    }

    /// The temperatures of the last health message.
    pub fn temperatures(&self) -> Option<SensorTemperatures> {
        self.temperatures
    }

    fn connected(&mut self) -> Result<&mut Connection, WireError> {
        self.connection
            .as_mut()
            .ok_or_else(|| WireError::Lost("not connected".into()))
    }

    fn lost(e: impl std::fmt::Display) -> WireError {
        WireError::Lost(e.to_string())
    }

    fn note_health(&mut self, message: DataMessage) {
        let DataMessage::Health(h) = message else {
            return;
        };
        let mut t = self.temperatures.unwrap_or_default();
        let mut any = false;
        for i in &h.indicators {
            let c = i.value as f64 / 100.0;
            match i.id {
                indicator::TEMPERATURE => t.internal_c = Some(c),
                indicator::LASER_TEMPERATURE => t.laser_c = Some(c),
                indicator::PROJECTOR_TEMPERATURE if t.laser_c.is_none() => t.laser_c = Some(c),
                _ => continue,
            }
            any = true;
        }
        if any {
            self.temperatures = Some(t);
        }
    }

    /// What a complete group is.
    fn judge_group(
        &self,
        group: Group,
        clock: Option<(Instant, u64)>,
    ) -> Received<GocatorFrameData> {
        if let Some(why) = group.bad {
            return Received::Bad(why);
        }
        let Some(stamp) = group.stamp else {
            return Received::Bad("a data group without a stamp message".into());
        };
        let Some(profile) = group.profile else {
            let kinds: Vec<_> = group
                .other_kinds
                .iter()
                .map(|k| super::gdp::kind::name(*k))
                .collect();
            return Received::Bad(format!(
                "a data group without a profile message (it carried: {}); set the job's output to a profile",
                if kinds.is_empty() { "nothing else".to_string() } else { kinds.join(", ") }
            ));
        };
        let provenance = match clock {
            Some((sent, sensor_us)) if stamp.timestamp_us >= sensor_us => {
                Provenance::ReceivedAt(sent + Duration::from_micros(stamp.timestamp_us - sensor_us))
            }
            Some((sent, sensor_us)) => sent
                .checked_sub(Duration::from_micros(sensor_us - stamp.timestamp_us))
                .map_or(Provenance::Unproven, Provenance::ReceivedAt),
            None => Provenance::Unproven,
        };
        Received::Frame {
            stamp: FrameStamp {
                index: FrameIndex::Monotonic(stamp.frame_index),
                timestamp_us: stamp.timestamp_us,
                provenance,
                temperatures: self.temperatures,
            },
            frame: GocatorFrameData {
                points_sensor: self.frame.profile(&profile.points_mm()),
            },
        }
    }

    async fn next(&mut self, deadline: Instant) -> Result<Received<GocatorFrameData>, WireError> {
        loop {
            let connection = self.connected()?;
            if let Some((nonce, sensor_timestamp_us)) = connection.pong.take() {
                return Ok(Received::Pong {
                    nonce,
                    sensor_timestamp_us,
                });
            }
            let health = async {
                match connection.health.as_mut() {
                    Some(h) => h.next().await,
                    None => std::future::pending().await,
                }
            };
            enum Got {
                Data(Option<Result<super::stream::Framed, DataFault>>),
                Health(Option<Result<super::stream::Framed, DataFault>>),
                Timeout,
            }
            let got = tokio::select! {
                d = connection.data.next() => Got::Data(d),
                h = health => Got::Health(h),
                _ = tokio::time::sleep_until(deadline) => Got::Timeout,
            };
            match got {
                Got::Timeout => return Ok(Received::Nothing),
                Got::Data(None) => return Err(Self::lost("the sensor closed the data channel")),
                Got::Data(Some(Err(fault))) => return Err(Self::lost(fault)),
                Got::Data(Some(Ok(framed))) => {
                    let clock = connection.clock;
                    match connection.groups.push("data", framed) {
                        Err(fault) => return Err(Self::lost(fault)),
                        Ok(None) => {}
                        Ok(Some(group)) => return Ok(self.judge_group(group, clock)),
                    }
                }
                Got::Health(Some(Ok(framed))) => self.note_health(framed.message),
                // A health channel that fails costs the temperatures, not the measurement.
                Got::Health(_) => {
                    tracing::warn!(sensor = %self.address, "Gocator health channel closed; temperatures no longer recorded");
                    if let Some(c) = self.connection.as_mut() {
                        c.health = None;
                    }
                }
            }
        }
    }
}

impl SensorWire for GocatorWire {
    type Frame = GocatorFrameData;

    fn peer(&self) -> String {
        format!("Gocator {}", self.address)
    }

    async fn connect(&mut self) -> Result<(), WireError> {
        let opened = connect::open(&self.address, &self.gocator).await?;
        self.identity = Some(opened.identity);
        self.connection = Some(Connection {
            control: opened.control,
            data: FramedRead::new(opened.data, GdpDecoder::new("data")),
            groups: GroupAssembler::new(),
            health: opened
                .health
                .map(|h| FramedRead::new(h, GdpDecoder::new("health"))),
            clock: None,
            pong: None,
        });
        Ok(())
    }

    async fn trigger(
        &mut self,
        _request: TriggerRequest,
        _deadline: Instant,
    ) -> Result<Triggered, WireError> {
        let software = self.gocator.acquisition == GocatorAcquisition::SoftwareTrigger;
        let connection = self.connected()?;
        let sent = Instant::now();
        let sensor_us = parse_timestamp(
            &connection
                .control
                .command(Command::GetTimeStamp)
                .await
                .map_err(Self::lost)?,
        )
        .map_err(Self::lost)?;
        connection.clock = Some((sent, sensor_us));
        if software {
            connection
                .control
                .command(Command::Trigger)
                .await
                .map_err(Self::lost)?;
        }
        Ok(Triggered::default())
    }

    async fn receive(
        &mut self,
        deadline: Instant,
    ) -> Result<Received<GocatorFrameData>, WireError> {
        self.next(deadline).await
    }

    fn assemble(&mut self, frame: GocatorFrameData, accepted: &SensorFrame) -> Assembled {
        Assembled::Done(Measurement::Profile(Profile {
            frame_counter: accepted.frame_counter,
            timestamp_us: accepted.timestamp_us,
            points_sensor: frame.points_sensor,
        }))
    }

    async fn send_ping(&mut self, nonce: u32, deadline: Instant) -> Result<(), WireError> {
        let connection = self.connected()?;
        let answer = timeout_at(deadline, connection.control.command(Command::GetTimeStamp))
            .await
            .map_err(|_| Self::lost("no answer to Get Time Stamp"))?
            .map_err(Self::lost)?;
        connection.pong = Some((nonce, parse_timestamp(&answer).map_err(Self::lost)?));
        Ok(())
    }

    fn close(&mut self) {
        if let Some(c) = self.connection.take() {
            add(&mut self.closed, &c.data.decoder().stats());
        }
    }

    fn codec_stats(&self) -> CodecStats {
        let mut s = self.closed;
        if let Some(c) = &self.connection {
            add(&mut s, &c.data.decoder().stats());
        }
        CodecStats {
            frames: s.messages,
            sync_losses: 0,
            skipped_bytes: s.skipped_bytes,
            crc_failures: 0,
            malformed: s.bad,
        }
    }
}

fn add(total: &mut GdpStats, more: &GdpStats) {
    total.messages += more.messages;
    total.skipped += more.skipped;
    total.skipped_bytes += more.skipped_bytes;
    total.bad += more.bad;
}
