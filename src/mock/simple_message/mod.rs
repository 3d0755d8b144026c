//! Mock ROS-Industrial simple_message servers: the controller side of
//! `protocol/simple-message.md`, one behaviour per vendor server program, serving the same
//! simulated controller ([`MockRobot`]) the line-protocol mock serves, with its fault script.
//!
//! Two sockets per server, as on the real controllers: motion requests on one, a state
//! stream (joints + STATUS) on the other. Points that start motion go to a queue that a
//! small task feeds to the simulated mechanism one at a time, so "reply before motion"
//! (Fanuc) and "buffer, then run" (ABB) behave as their programs do.
//!
//! Fault hooks (from [`crate::mock::robot::FaultScript`]): `silent` (no replies, no state
//! stream), `drop_link_on` ("MOVE", "STOP", "STATE"), `garbage_before_next_reply`,
//! `corrupt_next_reply` (a length prefix no message has: the client must lose sync),
//! `refuse_links`, `estop_during_next_move`, `never_settle`, and `MockRobot::drop_links`.

mod abb;
mod fanuc;
mod motoman;
mod state_link;
mod staubli;

use state_link::serve_state;

use super::robot::MockRobot;
use crate::devices::robot::message::Request;
use crate::devices::robot::simple_message::frame::{FrameCodec, WireFormat, MAX_JOINTS};
use crate::devices::robot::simple_message::message::{
    msg_type, seq, Body, Message, RobotMode, Status, TriState,
};
use crate::devices::robot::simple_message::Profile;
use bytes::BytesMut;
use futures::StreamExt;
use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::{JoinHandle, JoinSet};
use tokio::time::Instant;
use tokio_util::codec::FramedRead;

/// How a mock server is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct MockSimpleMessageConfig {
    pub profile: Profile,
    /// Default: the profile's.
    pub format: WireFormat,
    /// Time between joint-state messages on the state socket. The real servers: ABB 0.1 s
    /// (`ROS_stateServer.mod` update_rate), Fanuc 1/42 s (`ros_state.kl` LOOP_HZ), Stäubli
    /// as fast as the scheduler runs (`dataStreamer.pgx` delay(0)); tests use less.
    pub state_period: Duration,
    /// Fanuc: the value of register R[1], the speed of every move (`ros_relay.kl`
    /// MOVE_SPEED default 20).
    pub fanuc_register_speed_pct: f64,
    /// Motoman: how many BUSY replies each point after the first gets before it is taken
    /// (MotoROS answers BUSY while the previous point is still being processed,
    /// `MotionServer.c` Ros_MotionServer_AddTrajPointFull).
    pub motoman_busy_per_point: u32,
    /// Stäubli: how long after the feedback socket connects streaming starts. The heartbeat
    /// task waits `delay(1.0)` "to avoid sync issues with client" before it flags the
    /// feedback connection up, and `dataStreamer.pgx` sends only while it is
    /// (`val3/ros_server/recvHeartbeat.pgx`): 1 s. Tests that reconnect often may set 0.
    pub staubli_stream_start_delay: Duration,
}

impl MockSimpleMessageConfig {
    pub fn new(profile: Profile) -> Self {
        MockSimpleMessageConfig {
            profile,
            format: profile.default_format(),
            state_period: Duration::from_millis(100),
            fanuc_register_speed_pct: 20.0,
            motoman_busy_per_point: 1,
            staubli_stream_start_delay: Duration::from_secs(1),
        }
    }
}

/// A point waiting for the mechanism.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct QueuedPoint {
    pub joints_deg: Vec<f64>,
    pub pace: Pace,
}

/// How fast a queued point is run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Pace {
    /// Percent of the controller's joint speed.
    SpeedPct(f64),
    /// Segment time, s (the speed follows from the distance).
    Seconds(f64),
}

/// What the vendor behaviours share: the world, the motion queue, per-server state.
pub(crate) struct Ctx {
    pub robot: MockRobot,
    pub config: MockSimpleMessageConfig,
    pub queue: Arc<Mutex<VecDeque<QueuedPoint>>>,
    /// ABB: points between START_TRAJECTORY_DOWNLOAD and END_TRAJECTORY.
    pub download: Vec<Vec<f64>>,
    pub download_durations: Vec<f64>,
    /// Motoman: trajectory mode (INIT_ROS job running), shared by both sockets.
    pub traj_mode: Arc<Mutex<bool>>,
    /// Motoman: last accepted point (sequence, time from start).
    pub last_point: Option<(i32, f64)>,
    pub busy_left: u32,
    /// Open (motion, state) connections, shared by both sockets.
    pub links: Arc<Mutex<(u32, u32)>>,
}

impl Ctx {
    pub fn axis_count(&self) -> usize {
        self.robot.with_state(|s| s.axis_count()).min(MAX_JOINTS)
    }

    pub fn degrees(&self, joints_rad: &[f64; MAX_JOINTS]) -> Vec<f64> {
        joints_rad[..self.axis_count()]
            .iter()
            .map(|r| r.to_degrees())
            .collect()
    }

    /// Queues a point; an idle mechanism starts it at once (the controller's motion task
    /// picks it up), so STATUS says in motion from the next message on.
    pub fn enqueue(&self, point: QueuedPoint) {
        let mut queue = lock(&self.queue);
        queue.push_back(point);
        self.robot
            .with_state(|s| start_next(s, &mut queue, Instant::now()));
    }

    /// Clears the queue and freezes the mechanism where it is (counted as a STOP).
    pub fn stop_now(&self) {
        lock(&self.queue).clear();
        self.robot.with_state(|s| {
            s.execute(&Request::Stop, Instant::now());
        });
    }

    /// Whether `joints_deg` is inside the controller's own limits.
    pub fn in_range(&self, joints_deg: &[f64]) -> bool {
        self.robot.with_state(|s| {
            let c = s.config();
            joints_deg.len() == s.axis_count()
                && joints_deg
                    .iter()
                    .zip(c.joint_min_deg.iter().zip(&c.joint_max_deg))
                    .all(|(v, (lo, hi))| v >= lo && v <= hi)
        })
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// One answer to one request.
// Short-lived, a few per request: the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Outgoing {
    Reply(Message),
    /// Close the motion connection after the replies (the server waits for a new one).
    CloseLink,
}

/// A reply header around `body`.
pub(crate) fn reply(msg_type: i32, success: bool, body: Body) -> Outgoing {
    use crate::devices::robot::simple_message::frame::{CommType, ReplyCode};
    Outgoing::Reply(Message::new(
        msg_type,
        CommType::ServiceReply,
        if success {
            ReplyCode::Success
        } else {
            ReplyCode::Failure
        },
        body,
    ))
}

/// A topic message.
pub(crate) fn topic(msg_type: i32, body: Body) -> Message {
    use crate::devices::robot::simple_message::frame::{CommType, ReplyCode};
    Message::new(msg_type, CommType::Topic, ReplyCode::Invalid, body)
}

/// The STATUS the world is in, `motion_possible` as the profile's server derives it.
pub(crate) fn status_of(robot: &MockRobot, motion_possible_extra: bool) -> Status {
    robot.with_state(|s| {
        let st = s.state(Instant::now());
        let ready = st.servo_on && !st.estop && st.fault_code == 0;
        Status {
            drives_powered: TriState::from_bool(st.servo_on),
            e_stopped: TriState::from_bool(st.estop),
            error_code: st.fault_code as i32,
            in_error: TriState::from_bool(st.fault_code != 0),
            in_motion: TriState::from_bool(st.in_motion),
            mode: match st.mode {
                crate::devices::robot::message::ControllerMode::Auto => RobotMode::Auto,
                crate::devices::robot::message::ControllerMode::Manual => RobotMode::Manual,
            },
            motion_possible: TriState::from_bool(ready && motion_possible_extra),
        }
    })
}

/// The joints now as ten radians.
pub(crate) fn joints_rad_now(robot: &MockRobot) -> [f64; MAX_JOINTS] {
    let deg = robot.actual_joints_deg();
    let mut out = [0.0; MAX_JOINTS];
    for (o, d) in out.iter_mut().zip(deg) {
        *o = d.to_radians();
    }
    out
}

/// A running mock server (motion and state sockets on 127.0.0.1); stops when dropped.
pub struct MockSimpleMessageServer {
    motion_addr: SocketAddr,
    state_addr: SocketAddr,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for MockSimpleMessageServer {
    fn drop(&mut self) {
        for t in &self.tasks {
            t.abort();
        }
    }
}

impl MockSimpleMessageServer {
    pub fn motion_addr(&self) -> SocketAddr {
        self.motion_addr
    }

    pub fn state_addr(&self) -> SocketAddr {
        self.state_addr
    }

    /// Binds both sockets on free loopback ports and serves `robot`.
    pub async fn start(
        robot: MockRobot,
        config: MockSimpleMessageConfig,
    ) -> io::Result<MockSimpleMessageServer> {
        let motion = TcpListener::bind("127.0.0.1:0").await?;
        let state = TcpListener::bind("127.0.0.1:0").await?;
        let motion_addr = motion.local_addr()?;
        let state_addr = state.local_addr()?;
        let queue = Arc::new(Mutex::new(VecDeque::new()));
        let traj_mode = Arc::new(Mutex::new(false));
        let links = Arc::new(Mutex::new((0u32, 0u32)));
        let state_links = links.clone();
        let state_queue = queue.clone();
        let tasks = vec![
            tokio::spawn(run_queue(robot.clone(), queue.clone())),
            tokio::spawn(accept_loop(
                motion,
                {
                    let (robot, config, queue, traj_mode) = (
                        robot.clone(),
                        config.clone(),
                        queue.clone(),
                        traj_mode.clone(),
                    );
                    move |stream| {
                        let ctx = Ctx {
                            robot: robot.clone(),
                            config: config.clone(),
                            queue: queue.clone(),
                            download: Vec::new(),
                            download_durations: Vec::new(),
                            traj_mode: traj_mode.clone(),
                            last_point: None,
                            busy_left: 0,
                            links: links.clone(),
                        };
                        Box::pin(serve_motion(ctx, stream))
                    }
                },
                robot.clone(),
            )),
            tokio::spawn(accept_loop(
                state,
                {
                    let (robot, config, traj_mode) =
                        (robot.clone(), config.clone(), traj_mode.clone());
                    move |stream| {
                        Box::pin(serve_state(
                            robot.clone(),
                            config.clone(),
                            traj_mode.clone(),
                            (state_links.clone(), state_queue.clone()),
                            stream,
                        ))
                    }
                },
                robot.clone(),
            )),
        ];
        Ok(MockSimpleMessageServer {
            motion_addr,
            state_addr,
            tasks,
        })
    }
}

type LinkFuture = std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send>>;

async fn accept_loop(
    listener: TcpListener,
    serve: impl Fn(TcpStream) -> LinkFuture + Send + 'static,
    robot: MockRobot,
) {
    // Owned here so that aborting the accept loop also ends every link.
    let mut links = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => {
                let Ok((stream, _)) = accepted else { continue };
                let _ = stream.set_nodelay(true);
                let refused = robot.with_state(|s| {
                    s.counters.connections += 1;
                    s.script.refuse_links
                });
                if refused {
                    drop(stream);
                    continue;
                }
                links.spawn(serve(stream));
            }
            Some(_) = links.join_next(), if !links.is_empty() => {}
        }
    }
}

/// Feeds queued points to the mechanism one at a time, each once the previous has ended.
async fn run_queue(robot: MockRobot, queue: Arc<Mutex<VecDeque<QueuedPoint>>>) {
    loop {
        tokio::time::sleep(Duration::from_millis(2)).await;
        let now = Instant::now();
        // Queue before world, as in `Ctx::enqueue`.
        let mut queue = lock(&queue);
        robot.with_state(|s| start_next(s, &mut queue, now));
    }
}

/// Starts the next queued point if the mechanism is idle.
fn start_next(
    s: &mut crate::mock::robot::MockRobotState,
    queue: &mut VecDeque<QueuedPoint>,
    now: Instant,
) {
    s.advance(now);
    if s.in_motion() {
        return;
    }
    let Some(point) = queue.pop_front() else {
        return;
    };
    let here = s.actual_joints_deg_at(now);
    let max_speed = s.config().max_joint_speed_deg_s;
    let speed_pct = match point.pace {
        Pace::SpeedPct(p) => p,
        Pace::Seconds(t) => {
            // The mechanism lands within settle_error of the target: count that in, so a
            // tiny move still ends within its segment time.
            let distance = here
                .iter()
                .zip(&point.joints_deg)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                + s.config().settle_error_deg;
            if t > 0.0 {
                (distance / t / max_speed * 100.0).clamp(1e-6, 100.0)
            } else {
                100.0
            }
        }
    };
    let reply = s.execute(
        &Request::MoveTo {
            speed_pct,
            joints_deg: point.joints_deg,
        },
        now,
    );
    if reply != crate::devices::robot::message::Reply::Ok {
        // A refused motion aborts the rest, as a motion error aborts a RAPID/KAREL
        // program's trajectory.
        queue.clear();
    }
}

/// The fault-script name of what a message asks for.
fn verb_of(message: &Message) -> &'static str {
    match &message.body {
        Body::JointTrajPt(p) if p.sequence == seq::STOP_TRAJECTORY => "STOP",
        Body::JointTrajPt(_) | Body::JointTrajPtFull(_) => "MOVE",
        Body::MotoMotionCtrl(c)
            if c.command
                == crate::devices::robot::simple_message::message::moto_command::STOP_MOTION =>
        {
            "STOP"
        }
        _ => "OTHER",
    }
}

/// The line-protocol request a message amounts to, for the world's hook and records.
fn as_request(ctx: &Ctx, message: &Message) -> Option<Request> {
    match (&message.body, verb_of(message)) {
        (_, "STOP") => Some(Request::Stop),
        (Body::JointTrajPt(p), "MOVE") => Some(Request::MoveTo {
            speed_pct: p.velocity * 100.0,
            joints_deg: ctx.degrees(&p.joints_rad),
        }),
        (Body::JointTrajPtFull(p), "MOVE") => Some(Request::MoveTo {
            speed_pct: 0.0,
            joints_deg: ctx.degrees(&p.positions_rad),
        }),
        _ => None,
    }
}

/// A socket closed: the controllers that stop the arm when it does, stop it. Stäubli moves
/// only while both the motion and the feedback connection are up, else `resetMotion()` and
/// clears its queues (`val3/ros_server/motionControl.pgx`); MotoROS deletes its increment-move
/// task when the last motion connection closes (`MotionServer.c`
/// Ros_MotionServer_StopConnection). ABB and Fanuc finish what they have.
fn link_closed(
    robot: &MockRobot,
    profile: Profile,
    links: &Mutex<(u32, u32)>,
    queue: &Mutex<VecDeque<QueuedPoint>>,
    motion_socket: bool,
) {
    let (motion, state) = {
        let mut l = lock(links);
        if motion_socket {
            l.0 = l.0.saturating_sub(1);
        } else {
            l.1 = l.1.saturating_sub(1);
        }
        *l
    };
    let halts = match profile {
        Profile::Staubli => motion == 0 || state == 0,
        Profile::Motoman => motion_socket && motion == 0,
        Profile::Abb | Profile::Fanuc => false,
    };
    if halts {
        lock(queue).clear();
        robot.with_state(|s| s.halt(Instant::now()));
    }
}

async fn serve_motion(ctx: Ctx, stream: TcpStream) {
    lock(&ctx.links).0 += 1;
    let (robot, profile, links, queue) = (
        ctx.robot.clone(),
        ctx.config.profile,
        ctx.links.clone(),
        ctx.queue.clone(),
    );
    serve_motion_link(ctx, stream).await;
    link_closed(&robot, profile, &links, &queue, true);
}

async fn serve_motion_link(mut ctx: Ctx, stream: TcpStream) {
    let mut drop_signal = ctx.robot.drop_signal();
    drop_signal.mark_unchanged();
    let format = ctx.config.format;
    let (read, mut write) = stream.into_split();
    let mut frames = FramedRead::new(read, FrameCodec::new(format));
    loop {
        let frame = tokio::select! {
            _ = drop_signal.changed() => return,
            f = frames.next() => f,
        };
        // A frame error ends the link: the server cannot find the next frame either.
        let Some(Ok(frame)) = frame else { return };
        let message = match Message::decode(&frame, format) {
            Ok(m) => m,
            Err(_) => {
                ctx.robot.with_state(|s| s.counters.lines_rejected += 1);
                continue;
            }
        };
        let request = as_request(&ctx, &message);
        let silent = ctx.robot.with_state(|s| {
            s.counters.requests += 1;
            if let Some(r) = &request {
                if let Some(mut hook) = s.hook.0.take() {
                    hook(r, s);
                    // The hook may have installed another one; keep that.
                    if s.hook.0.is_none() {
                        s.hook.0 = Some(hook);
                    }
                }
            }
            s.script.silent
        });
        if silent {
            if let Some(Request::MoveTo {
                speed_pct,
                joints_deg,
            }) = &request
            {
                ctx.robot
                    .with_state(|s| s.record_move(*speed_pct, joints_deg, Instant::now()));
            }
            continue;
        }
        let outgoing = match ctx.config.profile {
            Profile::Abb => abb::handle(&mut ctx, &message),
            Profile::Fanuc => fanuc::handle(&mut ctx, &message).await,
            Profile::Motoman => motoman::handle(&mut ctx, &message),
            Profile::Staubli => staubli::handle(&mut ctx, &message),
        };
        let verb = verb_of(&message);
        let (drop_now, garbage, corrupt) = ctx.robot.with_state(|s| {
            let drop_now = s.script.drop_link_on == Some(verb);
            if drop_now {
                s.script.drop_link_on = None;
            }
            (
                drop_now,
                s.script.garbage_before_next_reply.take(),
                std::mem::take(&mut s.script.corrupt_next_reply),
            )
        });
        if drop_now {
            return;
        }
        let mut out = BytesMut::new();
        if let Some(g) = garbage {
            out.extend_from_slice(&g);
        }
        let mut close_after = false;
        for item in outgoing {
            let m = match item {
                Outgoing::Reply(m) => m,
                Outgoing::CloseLink => {
                    close_after = true;
                    continue;
                }
            };
            let start = out.len();
            if m.encode(format).encode(format, &mut out).is_err() {
                continue;
            }
            if corrupt {
                // A length prefix no message has: the client cannot resynchronise.
                let bad: [u8; 4] = match format.byte_order {
                    crate::devices::robot::simple_message::ByteOrder::Little => {
                        0x7fff_0000i32.to_le_bytes()
                    }
                    crate::devices::robot::simple_message::ByteOrder::Big => {
                        0x7fff_0000i32.to_be_bytes()
                    }
                };
                out[start..start + 4].copy_from_slice(&bad);
            }
        }
        if write.write_all(&out).await.is_err() || write.flush().await.is_err() || close_after {
            return;
        }
    }
}

/// JOINT_POSITION with the joints now (sequence 0, as the state servers send it).
pub(crate) fn joint_position(joints_rad: [f64; MAX_JOINTS]) -> Message {
    topic(
        msg_type::JOINT_POSITION,
        Body::JointPosition {
            sequence: 0,
            joints_rad,
        },
    )
}
