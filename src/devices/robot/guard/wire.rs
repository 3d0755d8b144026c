//! [`RobotWire`]: what one robot protocol implements, and nothing more. Everything the
//! [`super::super::RobotController`] contract promises (joint limits on the target and on the
//! target as sent, readiness before a move, the speed cap, `MoveUnconfirmed`, settling, the
//! STOP policy, connection backoff, the link statistics) is the guard's (`Guarded<W>`), written
//! once. A new controller protocol is a wire (this trait) and its mock, nothing else.
//!
//! # What a wire implements
//! - [`RobotWire::connect`]: ONE connection attempt: open every socket/port the protocol needs,
//!   do its handshake (version, axis count, recipe...), wait for whatever the server must send
//!   before it is usable (e.g. a first state message), and return the controller's
//!   [`Identity`]. No retries and no backoff: the guard repeats `connect` on its schedule.
//! - [`RobotWire::disconnect`] / [`RobotWire::is_connected`]: close everything; whether every
//!   socket the protocol moves over is open (a protocol with two sockets is connected only
//!   while both are).
//! - [`RobotWire::read`]: ONE reading of the state and joints that is not older than the call
//!   (a polled protocol asks; a streamed one waits for the next message, at most its own state
//!   timeout). No retries. A wire whose link failed says so ([`RobotError::Disconnected`],
//!   [`RobotError::Timeout`], [`RobotError::Desynchronised`]) and leaves closing it to the
//!   guard, which counts the loss once, calls [`RobotWire::disconnect`] and reconnects.
//! - [`RobotWire::as_sent`]: the target exactly as the wire will carry it (rounded to the text
//!   decimals, to an `f32` in radians...): the guard checks the limits on this too.
//! - [`RobotWire::send_move`]: puts `as_sent(target)` on the wire ONCE (however many messages
//!   the protocol needs for one point-to-point move) and returns when the controller accepted
//!   it. The only repeat allowed is the one [`Capabilities::busy_resend`] declares. It never
//!   checks limits or readiness (the guard did) and says precisely how it failed
//!   ([`MoveError`]): nothing sent, sent but unconfirmed, or refused.
//! - [`RobotWire::send_stop`]: ONE stop request; `Ok` means acknowledged or written, as
//!   [`Capabilities::stop_acknowledged`] declares. The guard decides how often to try.
//! - [`RobotWire::watch`]: a look at the link while the guard settles, without waiting: a
//!   socket the motion depends on that has closed, or a late refusal of the move the server
//!   sent after accepting it, is returned as an error so the guard can name it at once.
//! - optionally [`RobotWire::identify`], [`RobotWire::after_settled`],
//!   [`RobotWire::fault_name`], [`RobotWire::check_limits`], [`RobotWire::counters`].
//!
//! # What a wire declares ([`Capabilities`])
//! What the protocol can and cannot confirm, so that the guard reports no more than the wire
//! knows: whether a STOP is acknowledged or only written (UR's secondary interface answers
//! nothing), whether the move's reply comes before the motion is checked (Fanuc's `ros_relay`
//! answers SUCCESS at once and may send FAILURE later), whether a BUSY re-send is part of the
//! protocol (MotoROS), whether replies carry the request's sequence number (then a reply that
//! matches no request is a desynchronised link: the wire closes it and never takes it as an
//! answer), whether the controller stops the arm when the link drops (MotoROS, Stäubli), and
//! whether the state is polled or streamed.

use crate::devices::robot::error::{NotReady, RobotError};
use crate::devices::robot::limits::{MotionLimits, MoveTarget};
use crate::devices::robot::message::{ControllerState, Identity};
use crate::devices::robot::seam::SetupError;
use crate::devices::robot::settings::ClientSettings;
use std::future::Future;
use std::time::Duration;
use tokio::time::Instant;

/// What a protocol can and cannot confirm. Every field is a fact about the controller's
/// server program, named in the wire's doc with its source.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capabilities {
    /// `true`: the controller answers a STOP, so `send_stop() == Ok` means it was taken
    /// (reported as `StopOutcome::Acknowledged`). `false`: the STOP is only written to a
    /// controller that acknowledges nothing (UR secondary interface; `StopOutcome::Written`).
    pub stop_acknowledged: bool,
    /// `true`: the reply to a move comes before the controller checked or started it (Fanuc
    /// `ros_relay.kl` answers SUCCESS, then FAILURE for a point out of range). A robot not yet
    /// in motion after such a reply is not a finished move, and the guard keeps
    /// [`RobotWire::watch`]ing for the late refusal while it settles.
    pub move_reply_before_motion: bool,
    /// `true`: the protocol has a reply that says "not taken, send it again" (MotoROS BUSY,
    /// `MotionServer.c`); only then may `send_move` send the same point again, and it counts
    /// each repeat in [`WireCounters::busy_resends`].
    pub busy_resend: bool,
    /// `true`: every reply carries the sequence number of its request (the line protocol,
    /// Fanuc, Stäubli, MotoROS). A reply with another number is a desynchronised link: the
    /// wire closes the link (counted in [`WireCounters::desyncs`]) and never takes it as the
    /// answer. `false` (ABB, UR): one request is in flight at a time and replies are taken
    /// in order; a reply the protocol cannot have sent (a wrong type) is still a desync.
    pub sequenced_replies: bool,
    /// `true`: the controller stops the arm when a link the motion depends on drops (MotoROS
    /// and Stäubli's VAL3 server: `motionControl.pgx` moves only while both sockets are
    /// connected). A link lost while settling then ends the wait at once with the cause named;
    /// `false` (ABB, Fanuc, UR, the line protocol): the motion goes on, the guard reconnects
    /// (never re-sending the move) and keeps watching it settle.
    pub stops_on_link_loss: bool,
    /// `true`: the controller streams its state (simple_message state socket, RTDE) and
    /// [`RobotWire::read`] waits for the next message; `false`: state is polled and the guard
    /// paces the reads while settling (`settle.poll_interval_ms`).
    pub state_streamed: bool,
}

/// One reading of the controller: its state and joints, not older than the request for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    pub state: ControllerState,
    /// Degrees, one per axis.
    pub joints_deg: Vec<f64>,
    /// A reason beyond [`ControllerState`] that this controller forbids motion now (e.g.
    /// simple_message STATUS `motion_possible` off, not in AUTO where the profile needs it).
    /// The guard adds it to [`NotReady::of`].
    pub blocked: Option<NotReady>,
}

/// How [`RobotWire::send_move`] failed; the guard's report depends on it.
#[derive(Debug)]
pub enum MoveError {
    /// Nothing of the move left the host (no link, connect refused): nothing can move.
    NotSent(RobotError),
    /// Something of the move was written and its acceptance was not confirmed (reply lost,
    /// link lost, desynchronised replies, UR program never seen running). The guard reports
    /// `MoveUnconfirmed` and never sends it again.
    Unconfirmed(RobotError),
    /// The controller answered and did not take the move. The guard sends STOP (a
    /// multi-message move may be half-queued) and reports the refusal.
    Refused(RobotError),
}

/// Wire-level counters the guard adds to its `LinkStats`; they only grow.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireCounters {
    /// Requests (messages, programs) written.
    pub requests: u64,
    /// Requests that got no reply in time.
    pub timeouts: u64,
    /// Received frames dropped as damaged, garbage, over-long or unparseable.
    pub frames_rejected: u64,
    /// Replies skipped as late answers to an earlier, timed-out request (the line protocol:
    /// its numbering tells a late reply from a wrong one).
    pub stale_replies: u64,
    /// Links closed because a reply matched no request in flight.
    pub desyncs: u64,
    /// MotoROS BUSY replies, each followed by the same point again.
    pub busy_resends: u64,
}

/// The timeouts a wire applies to its own waits (from the link's validated settings): one
/// connection attempt (per socket), one request's reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireTimeouts {
    pub connect: Duration,
    pub request: Duration,
}

impl WireTimeouts {
    pub fn of(settings: &ClientSettings) -> Self {
        WireTimeouts {
            connect: settings.connect_timeout,
            request: settings.request_timeout,
        }
    }
}

/// One robot protocol, as the guard drives it. See the module doc for the contract; every
/// method makes at most one attempt and never waits longer than the wire's own timeouts.
pub trait RobotWire: Send {
    /// The protocol's name as `link.kind` spells it (`"tcp"`/`"serial"` are `"line"`).
    fn protocol(&self) -> &'static str;

    /// Where the wire connects, for messages (`host:port`, a device path, both sockets).
    fn endpoint(&self) -> String;

    fn capabilities(&self) -> Capabilities;

    /// Refuses limits this protocol cannot carry (axis count, magnitudes the encoding cannot
    /// hold, a speed cap the controller cannot be held to). Called once, by the guard's
    /// constructor, after the limits themselves were validated.
    fn check_limits(&self, _limits: &MotionLimits) -> Result<(), SetupError> {
        Ok(())
    }

    fn is_connected(&self) -> bool;

    /// One connection attempt with its handshake; see the module doc.
    fn connect(&mut self) -> impl Future<Output = Result<Identity, RobotError>> + Send;

    /// Closes every socket; the next `connect` reopens them.
    fn disconnect(&mut self);

    /// Asks the controller who it is, once (a protocol without such a request returns the
    /// handshake's identity after proving the link alive with a read).
    fn identify(&mut self) -> impl Future<Output = Result<Identity, RobotError>> + Send;

    /// One reading not older than the call; see the module doc.
    fn read(&mut self) -> impl Future<Output = Result<Reading, RobotError>> + Send;

    /// The target exactly as [`RobotWire::send_move`] will carry it.
    fn as_sent(&self, target: &MoveTarget) -> MoveTarget;

    /// Sends `as_sent(target)` once. `from` is the reading the guard checked readiness on (the
    /// start of the move); `give_up` bounds a declared BUSY re-send.
    fn send_move(
        &mut self,
        target: &MoveTarget,
        from: &Reading,
        give_up: Instant,
    ) -> impl Future<Output = Result<(), MoveError>> + Send;

    /// One STOP request (opening the link first if it is closed, one attempt, no backoff).
    fn send_stop(&mut self) -> impl Future<Output = Result<(), RobotError>> + Send;

    /// Without waiting: `Err` when a link the motion depends on is gone or the server sent a
    /// late refusal; see the module doc. Default: nothing to watch beyond `read`.
    fn watch(&mut self) -> impl Future<Output = Result<(), RobotError>> + Send {
        async { Ok(()) }
    }

    /// After a move settled (MotoROS leaves trajectory mode). A failure is logged, not
    /// returned: it does not undo the arrival.
    fn after_settled(&mut self) -> impl Future<Output = ()> + Send {
        async {}
    }

    /// The controller's fault code in words, if this protocol defines it (UR safety mode 3:
    /// "protective stop"). The guard puts it beside the number in every message.
    fn fault_name(&self, _code: u32) -> Option<&'static str> {
        None
    }

    fn counters(&self) -> WireCounters {
        WireCounters::default()
    }
}
