//! [`SensorWire`]: what one sensor protocol implements, and nothing more.
//!
//! A wire moves bytes and says what a received frame *is*; the link skeleton
//! ([`super::SensorLink`]) decides what to do with it. Adding a profiler protocol (the LMI
//! Gocator is next) is a wire and its mock; the rules below hold for it unchanged.
//!
//! The skeleton owns, once for every protocol:
//! - connecting: one [`SensorWire::connect`] per attempt, each bounded by `connect_timeout_ms`,
//!   retried with the configured backoff while the wire says [`WireError::Unreachable`]; a
//!   [`WireError::Refused`] device is reported by name and not retried;
//! - timeouts: every wire future runs under a deadline (`trigger_timeout_ms` per trigger
//!   attempt, `ping_timeout_ms` per ping), and is passed that deadline so a wire that blocks
//!   (libaravis) can bound its own waits by it;
//! - re-triggering: an attempt that ends without a new measurement is repeated with a new
//!   trigger, up to `trigger_retries` more times (acquiring a frame is idempotent);
//! - freshness: a frame is taken only when its [`Provenance`] ties it to a trigger of the
//!   current call *and* its [`FrameIndex`] is after the last accepted one on this connection
//!   (the check restarts on a new connection: a restarted sensor counts from zero again);
//!   a stale frame is never a measurement, whatever it contains;
//! - bad frames: every [`Received::Bad`] is counted (`rejected_buffers`) and the attempt goes on
//!   waiting; a [`WireError::Lost`] closes the connection (`link_losses`) and the next attempt
//!   reconnects;
//! - the statistics ([`crate::devices::sensor::LinkStats`]), with one meaning for every wire.
//!
//! A wire owns: its sockets or device handle, its byte format, its mode check, turning a
//! device frame into a [`crate::devices::sensor::Measurement`] (e.g. the median of several
//! free-running profiles), and the evidence of freshness it can honestly give.
//!
//! Every method is one step; none retries, sleeps for backoff, or judges freshness.

use crate::devices::sensor::codec::CodecStats;
use crate::devices::sensor::{Measurement, SensorError, SensorMode};
use std::future::Future;
use std::io;
use tokio::time::Instant;

/// The link's request to acquire one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TriggerRequest {
    /// Handed out by the skeleton, never reused within 2³² requests; a wire whose protocol
    /// echoes an id sends this one (`protocol/sensor.md`'s trigger id).
    pub id: u32,
    /// What the link is configured to receive.
    pub mode: SensorMode,
}

/// What a wire did on [`SensorWire::trigger`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Triggered {
    /// Frames the wire held from before this trigger and threw away unread because it cannot
    /// tie them to a trigger (GenICam buffers queued between calls). Counted as stale.
    pub discarded: u64,
}

/// The sensor's index of a frame, as the wire read it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameIndex {
    /// A counter that only grows (the TCP protocol's and the Gocator stamp's u64 frame index).
    Monotonic(u64),
    /// A GigE Vision frame id: 16 bits on GEV 1.x devices, wrapping from 65535 to 1 (0 is
    /// invalid); an id far below the last one after one near 65535 is the next lap.
    GigeVision(u64),
}

/// What ties a received frame to a trigger: the wire states what its protocol can prove.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Provenance {
    /// The frame carries the id of the trigger it answers (`protocol/sensor.md`). Fresh when
    /// the id is one of the current call's triggers.
    Answers(u32),
    /// When the frame reached the host (tokio clock; a wire with another clock converts).
    /// Fresh when not before the current call's first trigger was sent.
    ReceivedAt(Instant),
    /// Nothing ties it to a trigger: never fresh (counted as stale). A free-running device's
    /// first frame after a trigger, which may have been exposed before it, is one.
    Unproven,
}

/// Temperatures a sensor reports with (or close to) a frame, °C; the Gocator's health channel
/// reports both.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorTemperatures {
    /// The sensor body / electronics.
    pub internal_c: Option<f64>,
    /// The laser (projector) module.
    pub laser_c: Option<f64>,
}

/// What the wire read about a frame, before the skeleton judged it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameStamp {
    pub index: FrameIndex,
    /// The sensor's clock at acquisition, microseconds since an arbitrary epoch.
    pub timestamp_us: u64,
    pub provenance: Provenance,
    /// `None` when the sensor reports none.
    pub temperatures: Option<SensorTemperatures>,
}

/// An accepted frame as the link reports it: the counter is the skeleton's (a wrapping
/// GigE Vision id extended to 64 bits), the rest the wire's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// Increases by at least one per frame on one connection; see
    /// [`crate::core::profile::Profile::frame_counter`].
    pub frame_counter: u64,
    pub timestamp_us: u64,
    pub temperatures: Option<SensorTemperatures>,
}

/// One thing the sensor sent, as the wire understood it.
#[derive(Debug)]
pub enum Received<F> {
    /// A complete frame: its stamp (judged by the skeleton) and its content (given back to
    /// the wire by [`SensorWire::assemble`] only if it is fresh and new).
    Frame { stamp: FrameStamp, frame: F },
    /// A frame that is no measurement: incomplete (lost packets), wrong size or format,
    /// undecodable. The reason names what is wrong; the attempt goes on waiting.
    Bad(String),
    /// The answer to [`SensorWire::send_ping`].
    Pong {
        nonce: u32,
        sensor_timestamp_us: u64,
    },
    /// Something that concerns no request (a message only a host sends, a late pong).
    Unrelated,
    /// The deadline passed before anything arrived.
    Nothing,
}

/// What [`SensorWire::assemble`] made of one fresh, new frame.
#[derive(Debug)]
pub enum Assembled {
    /// The measurement this call returns.
    Done(Measurement),
    /// The wire needs further fresh frames for one measurement (a median of several
    /// free-running profiles); the attempt goes on waiting.
    NeedMore,
    /// The frame is another kind of measurement than the link's `mode` asks for (five points
    /// for a profile): a configuration mismatch, reported at once as
    /// [`SensorError::WrongReply`].
    WrongKind { got: &'static str },
}

/// Why a wire step failed.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The connection ended or failed (EOF, an I/O error, a stream that cannot be decoded):
    /// the skeleton closes it and reconnects before the next attempt.
    #[error("link lost: {0}")]
    Lost(String),
    /// Connecting: nobody answered; worth another attempt after the backoff.
    #[error("unreachable: {0}")]
    Unreachable(io::Error),
    /// Connecting: the device answered but cannot be used as configured (a feature that reads
    /// back another value, uncalibrated output). Not retried; the reason names the setting.
    #[error("{0}")]
    Refused(String),
}

/// How one call that ended without a measurement went, for the error the wire names it with.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FailedCall {
    /// `1 + trigger_retries`.
    pub attempts: u32,
    pub timeout_ms: u64,
    /// Attempts whose deadline passed.
    pub missed: u32,
    /// Attempts that ended with the connection lost.
    pub lost: u32,
    /// Bad frames received during the call.
    pub rejected: u32,
    /// Frames whose index was not after the last accepted one.
    pub repeated: u32,
    /// Frames acquired before the call's first trigger (late, held back, sent again with
    /// their old stamp), taken while waiting for an answer.
    pub stale: u32,
    /// The reason of the last bad frame.
    pub last_rejection: Option<String>,
}

/// One sensor protocol: the wire under [`super::SensorLink`].
///
/// Futures must be `Send` (the daemon's engine runs on a multi-threaded runtime). Each may be
/// dropped at the skeleton's deadline; a wire left in an unknown state by that is closed by
/// the skeleton before its next use ([`SensorWire::close`]).
pub trait SensorWire: Send {
    /// A device frame before it becomes a measurement (a decoded message, a buffer's rows).
    type Frame: Send;

    /// Who the wire talks to, for errors: `host:port` or the device selector.
    fn peer(&self) -> String;

    /// Open one connection: one attempt, no retry. Called only when closed. Configuration the
    /// device must accept (and read back) is set here.
    fn connect(&mut self) -> impl Future<Output = Result<(), WireError>> + Send;

    /// Acquire one frame: send the trigger (or, free-running, mark where the call's frames
    /// begin). Returns what it discarded unread.
    fn trigger(
        &mut self,
        request: TriggerRequest,
        deadline: Instant,
    ) -> impl Future<Output = Result<Triggered, WireError>> + Send;

    /// Wait for the next thing the sensor sends, until `deadline` ([`Received::Nothing`]).
    fn receive(
        &mut self,
        deadline: Instant,
    ) -> impl Future<Output = Result<Received<Self::Frame>, WireError>> + Send;

    /// Make a measurement of a frame the skeleton accepted as fresh and new. `accepted`
    /// carries the skeleton's frame counter, which the measurement must carry.
    fn assemble(&mut self, frame: Self::Frame, accepted: &SensorFrame) -> Assembled;

    /// Ask the sensor for a sign of life; the answer comes as [`Received::Pong`] with this
    /// nonce from [`SensorWire::receive`].
    fn send_ping(
        &mut self,
        nonce: u32,
        deadline: Instant,
    ) -> impl Future<Output = Result<(), WireError>> + Send;

    /// Close the connection (if any). The next use connects again.
    fn close(&mut self);

    /// The decoder's counters over all connections so far.
    fn codec_stats(&self) -> CodecStats {
        CodecStats::default()
    }

    /// The error for a call that ended without a measurement; the words are the wire's (a
    /// GenICam device says "buffers"), the counts the skeleton's.
    fn no_measurement(&self, call: FailedCall) -> SensorError {
        SensorError::NoMeasurement {
            address: self.peer(),
            attempts: call.attempts,
            timeout_ms: call.timeout_ms,
            missed: call.missed,
            lost: call.lost,
            repeated: call.repeated,
            stale: call.stale,
        }
    }
}
