//! A mock laser line profiler: a TCP server speaking `protocol/sensor.md`.
//!
//! What it sees comes from a [`CrossingSource`] the caller supplies (the combined mock cell
//! plugs in the true crossings at the robot's current true pose); it renders them with
//! [`render_strings`] into a profile, or reports the five points itself in five-points mode.
//! Faults are scripted at run time through [`MockSensorFaults`]; each is documented in
//! `protocol/sensor.md` ("Faults the mock can play") together with the link's answer to it.

use crate::core::jig::{Crossing, StringId};
use crate::core::profile::{render_strings, ProfileStyle, ReportedPoints, StyleError};
use crate::core::sim::gaussian;
use crate::devices::sensor::codec::{
    Message, ReplyKind, SensorCodec, WireFivePoints, WireProfile, MAGIC, MAX_UNIT_NM, VERSION,
};
use bytes::BytesMut;
use futures::StreamExt;
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::{JoinHandle, JoinSet};
use tokio::time::Instant;
use tokio_util::codec::{Encoder, FramedRead};

/// What the sensor sees now: the five crossings, or `None` when not all five are in view.
pub type CrossingSource = Arc<dyn Fn() -> Option<[Crossing; 5]> + Send + Sync>;

/// Awaited when a trigger arrives, before the profile is rendered: a sensor that follows a
/// robot it does not drive waits here for a joint reading taken after the trigger
/// (`mock::follow`), so it renders where the arm is, not where it was. Bounded by the gate.
pub type RenderGate =
    Arc<dyn Fn() -> std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send>> + Send + Sync>;

/// How the mock sensor behaves when nothing is scripted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MockSensorConfig {
    /// The synthetic profiler.
    pub style: ProfileStyle,
    /// Seed of the sensor's noise.
    pub seed: u64,
    /// Size of one count on the wire, nanometres.
    pub unit_nm: u32,
}

impl Default for MockSensorConfig {
    fn default() -> Self {
        MockSensorConfig {
            style: ProfileStyle::default(),
            seed: 1,
            unit_nm: 1000,
        }
    }
}

/// Why the mock sensor did not start.
#[derive(Debug, thiserror::Error)]
pub enum MockSensorError {
    #[error("mock sensor: cannot listen on {address}: {source}")]
    Bind {
        address: String,
        source: std::io::Error,
    },
    #[error("mock sensor: {0}")]
    Io(#[from] std::io::Error),
    #[error("mock sensor: {0}")]
    Style(#[from] StyleError),
    #[error("mock sensor: unit_nm must be in 1..={MAX_UNIT_NM}, got {0}")]
    BadUnit(u32),
}

/// What the mock has seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MockSensorStats {
    pub connections: u64,
    pub triggers: u64,
    pub pings: u64,
    /// Frames acquired (each advances the frame counter).
    pub frames: u64,
    /// Trigger answers put on the wire (including corrupt, repeated and late ones).
    pub replies: u64,
    /// Connections that ended (closed by either side, or refused at once).
    pub closed: u64,
}

/// Faults waiting to be played; counts are consumed one per trigger.
#[derive(Debug, Default)]
struct Faults {
    silent: bool,
    miss: u32,
    corrupt: u32,
    repeat: u32,
    hold: u32,
    garbage_bytes: usize,
    missing: Option<StringId>,
    refuse: bool,
}

/// Called with the running trigger count (1-based) when a trigger arrives, before any
/// scripted fault is applied, so a test can switch faults on at an exact trigger.
pub type TriggerHook = Box<dyn FnMut(u64) + Send>;

/// The sensor's own state.
struct Acquisition {
    rng: StdRng,
    next_frame: u64,
    last_profile: Option<WireProfile>,
    last_five: Option<WireFivePoints>,
}

struct Shared {
    source: CrossingSource,
    gate: Option<RenderGate>,
    config: MockSensorConfig,
    start: Instant,
    faults: Mutex<Faults>,
    acquisition: Mutex<Acquisition>,
    stats: Mutex<MockSensorStats>,
    trigger_hook: Mutex<Option<TriggerHook>>,
    /// Bumped to make every open connection close.
    drop_links: watch::Sender<u64>,
    /// Connections that ended so far ([`MockSensorStats::closed`]), for tests to wait on.
    closed: watch::Sender<u64>,
}

impl Shared {
    fn connection_ended(&self) {
        lock(&self.stats).closed += 1;
        self.closed.send_modify(|n| *n += 1);
    }
}

/// Lock a mutex; a panicked holder (a bug in a test) leaves usable plain data behind.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A running mock sensor; stops (and closes its connections) when dropped.
pub struct MockSensor {
    addr: SocketAddr,
    shared: Arc<Shared>,
    task: JoinHandle<()>,
}

/// The run-time handle to script faults (cheap to clone).
#[derive(Clone)]
pub struct MockSensorFaults(Arc<Shared>);

/// The longest garbage burst the mock will send (1 MiB).
pub const MAX_GARBAGE_BYTES: usize = 1 << 20;

impl MockSensor {
    /// Bind `127.0.0.1:0` and serve.
    pub async fn spawn(
        source: CrossingSource,
        config: MockSensorConfig,
    ) -> Result<Self, MockSensorError> {
        Self::spawn_on(source, config, "127.0.0.1:0").await
    }

    /// [`MockSensor::spawn`] on a given `host:port` (port 0: a free one).
    pub async fn spawn_on(
        source: CrossingSource,
        config: MockSensorConfig,
        address: &str,
    ) -> Result<Self, MockSensorError> {
        Self::spawn_gated_on(source, None, config, address).await
    }

    /// [`MockSensor::spawn_on`], awaiting `gate` on every trigger before rendering.
    pub async fn spawn_gated_on(
        source: CrossingSource,
        gate: Option<RenderGate>,
        config: MockSensorConfig,
        address: &str,
    ) -> Result<Self, MockSensorError> {
        config.style.validate()?;
        if !(1..=MAX_UNIT_NM).contains(&config.unit_nm) {
            return Err(MockSensorError::BadUnit(config.unit_nm));
        }
        let listener =
            TcpListener::bind(address)
                .await
                .map_err(|source| MockSensorError::Bind {
                    address: address.to_string(),
                    source,
                })?;
        let addr = listener.local_addr()?;
        let (drop_links, _) = watch::channel(0);
        let shared = Arc::new(Shared {
            source,
            gate,
            start: Instant::now(),
            faults: Mutex::new(Faults::default()),
            acquisition: Mutex::new(Acquisition {
                rng: StdRng::seed_from_u64(config.seed),
                next_frame: 1,
                last_profile: None,
                last_five: None,
            }),
            stats: Mutex::new(MockSensorStats::default()),
            trigger_hook: Mutex::new(None),
            drop_links,
            closed: watch::channel(0).0,
            config,
        });
        let task = tokio::spawn(accept_loop(listener, shared.clone()));
        Ok(MockSensor { addr, shared, task })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    pub fn faults(&self) -> MockSensorFaults {
        MockSensorFaults(self.shared.clone())
    }

    pub fn stats(&self) -> MockSensorStats {
        *lock(&self.shared.stats)
    }

    /// Wait until `n` connections have ended (a test's event to wait on, instead of a pause).
    pub async fn wait_closed(&self, n: u64) {
        let mut closed = self.shared.closed.subscribe();
        let _ = closed.wait_for(|c| *c >= n).await;
    }

    /// Stop serving: returns once the listener is closed (its connections are aborted).
    pub async fn stop(mut self) {
        self.task.abort();
        let _ = (&mut self.task).await;
    }
}

impl Drop for MockSensor {
    fn drop(&mut self) {
        // Aborting the accept loop drops its JoinSet, which aborts every connection task.
        self.task.abort();
    }
}

impl MockSensorFaults {
    /// Close every open connection now (clients see the link end). New ones are accepted.
    pub fn drop_link(&self) {
        self.0.drop_links.send_modify(|g| *g = g.wrapping_add(1));
    }

    /// Stop answering anything (triggers and pings), keeping connections open; or resume.
    pub fn set_silent(&self, silent: bool) {
        lock(&self.0.faults).silent = silent;
    }

    /// Ignore the next `n` triggers: no frame, no answer.
    pub fn miss_triggers(&self, n: u32) {
        lock(&self.0.faults).miss = n;
    }

    /// Flip one byte in each of the next `n` answers.
    pub fn corrupt_replies(&self, n: u32) {
        lock(&self.0.faults).corrupt = n;
    }

    /// Answer the next `n` triggers with the previous frame again (same frame counter and
    /// points, the new trigger's id): a bridge that serves its cache.
    pub fn repeat_frames(&self, n: u32) {
        lock(&self.0.faults).repeat = n;
    }

    /// Hold back the answers to the next `n` triggers and send each one just before the
    /// answer to the trigger after it: late answers.
    pub fn delay_replies(&self, n: u32) {
        lock(&self.0.faults).hold = n;
    }

    /// Send `bytes` of garbage (starting with a header that announces an impossible length)
    /// before the next answer.
    pub fn send_garbage(&self, bytes: usize) {
        lock(&self.0.faults).garbage_bytes = bytes.min(MAX_GARBAGE_BYTES);
    }

    /// Close every new connection at once (a bridge whose sensor is unplugged), or accept
    /// them again. Call [`Self::drop_link`] as well to cut the open ones.
    pub fn refuse_connections(&self, refuse: bool) {
        lock(&self.0.faults).refuse = refuse;
    }

    /// Calls `hook` on every trigger before the faults are applied; `None` removes it. The
    /// hook may script faults through a clone of this handle (they apply to that trigger).
    pub fn on_trigger(&self, hook: Option<TriggerHook>) {
        *lock(&self.0.trigger_hook) = hook;
    }

    /// Leave string `id` out of every profile and five-point report (`None`: all strings).
    pub fn missing_string(&self, id: Option<StringId>) {
        lock(&self.0.faults).missing = id;
    }
}

async fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    let mut connections = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) if lock(&shared.faults).refuse => {
                    lock(&shared.stats).connections += 1;
                    drop(stream);
                    shared.connection_ended();
                }
                Ok((stream, _)) => {
                    lock(&shared.stats).connections += 1;
                    let drop_rx = shared.drop_links.subscribe();
                    let shared = shared.clone();
                    connections.spawn(async move {
                        serve(stream, shared.clone(), drop_rx).await;
                        shared.connection_ended();
                    });
                }
                // Out of descriptors or a reset before accept: try again shortly.
                Err(_) => tokio::time::sleep(std::time::Duration::from_millis(10)).await,
            },
            Some(_) = connections.join_next(), if !connections.is_empty() => {}
        }
    }
}

/// What to do with the answer to one trigger.
enum Outgoing {
    Nothing,
    Send(BytesMut),
    Hold(BytesMut),
}

async fn serve(stream: TcpStream, shared: Arc<Shared>, mut drop_rx: watch::Receiver<u64>) {
    let _ = stream.set_nodelay(true);
    let (read, mut write) = stream.into_split();
    let mut reader = FramedRead::new(read, SensorCodec::new());
    let mut held: Vec<BytesMut> = Vec::new();
    loop {
        let message = tokio::select! {
            _ = drop_rx.changed() => return,
            m = reader.next() => match m {
                Some(Ok(m)) => m,
                _ => return,
            },
        };
        let outgoing = match message {
            Message::Trigger { trigger_id, reply } => {
                if let Some(gate) = &shared.gate {
                    gate().await;
                }
                shared.answer_trigger(trigger_id, reply)
            }
            Message::Ping { nonce } => shared.answer_ping(nonce),
            _ => Outgoing::Nothing,
        };
        let mut bytes = match outgoing {
            Outgoing::Nothing => continue,
            Outgoing::Hold(b) => {
                held.push(b);
                continue;
            }
            Outgoing::Send(b) => b,
        };
        for late in held.drain(..).rev() {
            let mut b = late;
            b.extend_from_slice(&bytes);
            bytes = b;
        }
        if write.write_all(&bytes).await.is_err() {
            return;
        }
    }
}

impl Shared {
    fn timestamp_us(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    fn answer_ping(&self, nonce: u32) -> Outgoing {
        lock(&self.stats).pings += 1;
        if lock(&self.faults).silent {
            return Outgoing::Nothing;
        }
        let pong = Message::Pong {
            nonce,
            timestamp_us: self.timestamp_us(),
        };
        encode(&pong).map_or(Outgoing::Nothing, Outgoing::Send)
    }

    fn answer_trigger(&self, trigger_id: u32, reply: ReplyKind) -> Outgoing {
        let count = {
            let mut stats = lock(&self.stats);
            stats.triggers += 1;
            stats.triggers
        };
        // Taken out while it runs: the hook scripts faults through the same locks.
        let hook = lock(&self.trigger_hook).take();
        if let Some(mut hook) = hook {
            hook(count);
            let mut slot = lock(&self.trigger_hook);
            if slot.is_none() {
                *slot = Some(hook);
            }
        }
        let (repeat, corrupt, hold, garbage, missing) = {
            let mut f = lock(&self.faults);
            if f.silent {
                return Outgoing::Nothing;
            }
            if f.miss > 0 {
                f.miss -= 1;
                return Outgoing::Nothing;
            }
            let take = |n: &mut u32| {
                let on = *n > 0;
                *n = n.saturating_sub(1);
                on
            };
            (
                take(&mut f.repeat),
                take(&mut f.corrupt),
                take(&mut f.hold),
                std::mem::take(&mut f.garbage_bytes),
                f.missing,
            )
        };
        let mut acq = lock(&self.acquisition);
        let message = match reply {
            ReplyKind::Profile => {
                let profile = match (repeat, &acq.last_profile) {
                    (true, Some(last)) => WireProfile {
                        trigger_id,
                        ..last.clone()
                    },
                    _ => {
                        let p = self.acquire_profile(&mut acq, trigger_id, missing);
                        acq.last_profile = Some(p.clone());
                        p
                    }
                };
                Message::Profile(profile)
            }
            ReplyKind::FivePoints => {
                let five = match (repeat, &acq.last_five) {
                    (true, Some(last)) => WireFivePoints {
                        trigger_id,
                        ..last.clone()
                    },
                    _ => {
                        let p = self.acquire_five(&mut acq, trigger_id, missing);
                        acq.last_five = Some(p.clone());
                        p
                    }
                };
                Message::FivePoints(five)
            }
        };
        let Some(mut bytes) = encode(&message) else {
            return Outgoing::Nothing;
        };
        if corrupt {
            let at = acq.rng.random_range(0..bytes.len());
            let flip = acq.rng.random_range(1..=255u8);
            bytes[at] ^= flip;
        }
        if garbage > 0 {
            let mut junk = BytesMut::with_capacity(garbage + bytes.len());
            // A header announcing a profile of 4 GiB, then noise.
            let fake = [
                MAGIC.as_slice(),
                &[VERSION, 0x02, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF],
            ]
            .concat();
            junk.extend_from_slice(&fake[..fake.len().min(garbage)]);
            while junk.len() < garbage {
                junk.extend_from_slice(&[acq.rng.random::<u8>()]);
            }
            junk.extend_from_slice(&bytes);
            bytes = junk;
        }
        drop(acq);
        lock(&self.stats).replies += 1;
        if hold {
            Outgoing::Hold(bytes)
        } else {
            Outgoing::Send(bytes)
        }
    }

    /// The strings' centres in view now, without the missing one.
    fn centres(&self, missing: Option<StringId>) -> Vec<Vector2<f64>> {
        (self.source)()
            .map(|crossings| {
                StringId::ALL
                    .into_iter()
                    .filter(|id| Some(*id) != missing)
                    .map(|id| crossings[id.index()].yz_sensor)
                    .collect()
            })
            .unwrap_or_default()
    }

    fn next_frame(&self, acq: &mut Acquisition) -> u64 {
        lock(&self.stats).frames += 1;
        let frame = acq.next_frame;
        acq.next_frame += 1;
        frame
    }

    fn acquire_profile(
        &self,
        acq: &mut Acquisition,
        trigger_id: u32,
        missing: Option<StringId>,
    ) -> WireProfile {
        let centres = self.centres(missing);
        // The style was validated at spawn: rendering cannot fail; an empty line if it did.
        let mut profile =
            render_strings(&centres, &self.config.style, &mut acq.rng).unwrap_or_default();
        profile.frame_counter = self.next_frame(acq);
        profile.timestamp_us = self.timestamp_us();
        WireProfile::from_profile(trigger_id, self.config.unit_nm, &profile)
    }

    fn acquire_five(
        &self,
        acq: &mut Acquisition,
        trigger_id: u32,
        missing: Option<StringId>,
    ) -> WireFivePoints {
        let sigma = self.config.style.depth_noise_mm;
        let mut points = self.centres(missing);
        for p in points.iter_mut() {
            *p += Vector2::new(gaussian(&mut acq.rng), gaussian(&mut acq.rng)) * sigma;
        }
        let reported = ReportedPoints {
            frame_counter: self.next_frame(acq),
            timestamp_us: self.timestamp_us(),
            points_sensor: points,
        };
        WireFivePoints::from_reported(trigger_id, self.config.unit_nm, &reported)
    }
}

fn encode(message: &Message) -> Option<BytesMut> {
    let mut bytes = BytesMut::new();
    SensorCodec::new().encode(message, &mut bytes).ok()?;
    Some(bytes)
}
