//! The mock Gocator's sockets: the control channel's command loop, the data channel's
//! broadcast of measurement groups, the health channel's periodic messages, and the
//! acquisition (software trigger or free run) that renders the simulated cell.

use super::{
    profile_message, GocatorTriggerHook, MockGocatorConfig, MockGocatorError, MockGocatorStats,
    MockTrigger,
};
use crate::core::jig::StringId;
use crate::core::profile::render_strings;
use crate::devices::sensor::gocator::control::{
    decode_frame, encode_reply, sensor_state, status, Command, ProtocolVersion, SensorInfo, States,
    SystemInfo, MAX_CONTROL_FRAME_LEN,
};
use crate::devices::sensor::gocator::data::{Stamp, StampMsg};
use crate::devices::sensor::gocator::gdp::{kind, MESSAGE_HEAD_LEN};
use crate::devices::sensor::gocator::health::{indicator, HealthMsg, Indicator};
use crate::mock::sensor::CrossingSource;
use bytes::BytesMut;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, watch};
use tokio::task::{JoinHandle, JoinSet};
use tokio::time::Instant;

/// Faults waiting to be played.
#[derive(Debug, Default)]
pub(super) struct Faults {
    pub silent: bool,
    pub refuse: bool,
    pub miss: u32,
    pub repeat: u32,
    pub hold: u32,
    pub garbage: usize,
    pub missing: Option<StringId>,
    pub aligned: Option<bool>,
    pub temperature_shift_c: f64,
}

struct Acquisition {
    running: bool,
    rng: StdRng,
    next_frame: u64,
    last_group: Option<Vec<u8>>,
    held: Vec<Vec<u8>>,
    trigger_drops: u64,
}

pub(super) struct Shared {
    source: CrossingSource,
    config: MockGocatorConfig,
    start: Instant,
    faults: Mutex<Faults>,
    acquisition: Mutex<Acquisition>,
    stats: Mutex<MockGocatorStats>,
    trigger_hook: Mutex<Option<GocatorTriggerHook>>,
    groups: broadcast::Sender<Arc<Vec<u8>>>,
    drop_links: watch::Sender<u64>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    pub(super) fn stats(&self) -> MockGocatorStats {
        *lock(&self.stats)
    }
    pub(super) fn faults(&self) -> MutexGuard<'_, Faults> {
        lock(&self.faults)
    }
    pub(super) fn trigger_hook(&self) -> MutexGuard<'_, Option<GocatorTriggerHook>> {
        lock(&self.trigger_hook)
    }
    pub(super) fn drop_links(&self) {
        self.drop_links.send_modify(|g| *g = g.wrapping_add(1));
    }

    fn silent(&self) -> bool {
        self.faults().silent
    }

    /// The sensor's clock, microseconds since the mock started (stamps and Get Time Stamp).
    fn now_us(&self) -> u64 {
        u64::try_from(self.start.elapsed().as_micros()).unwrap_or(u64::MAX)
    }

    pub(super) fn temperature_c(&self) -> f64 {
        let minutes = self.start.elapsed().as_secs_f64() / 60.0;
        self.config.temperature_c
            + self.config.temperature_drift_c_per_min * minutes
            + self.faults().temperature_shift_c
    }

    fn aligned(&self) -> bool {
        self.faults().aligned.unwrap_or(self.config.aligned)
    }

    fn running(&self) -> bool {
        lock(&self.acquisition).running
    }

    /// Acquire one frame and put its group on the data channel (faults applied).
    fn acquire_and_send(&self) {
        let (repeat, hold, garbage, missing) = {
            let mut f = self.faults();
            if f.silent {
                return;
            }
            let take = |n: &mut u32| {
                let on = *n > 0;
                *n = n.saturating_sub(1);
                on
            };
            (
                take(&mut f.repeat),
                take(&mut f.hold),
                std::mem::take(&mut f.garbage),
                f.missing,
            )
        };
        let mut acq = lock(&self.acquisition);
        let group = match (repeat, &acq.last_group) {
            (true, Some(last)) => last.clone(),
            _ => {
                let g = self.render_group(&mut acq, missing);
                acq.last_group = Some(g.clone());
                g
            }
        };
        if hold {
            acq.held.push(group);
            return;
        }
        let mut bytes = Vec::new();
        if garbage > 0 {
            // A header claiming a 4 GiB point cloud, then noise.
            bytes.extend_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
            bytes.extend_from_slice(&(0x8000 | kind::PROFILE_POINT_CLOUD).to_le_bytes());
            while bytes.len() < garbage.max(MESSAGE_HEAD_LEN) {
                bytes.push(acq.rng.random::<u8>());
            }
        }
        for late in acq.held.drain(..) {
            bytes.extend_from_slice(&late);
        }
        bytes.extend_from_slice(&group);
        drop(acq);
        lock(&self.stats).groups_sent += 1;
        // No data connection: the group is lost, as on a sensor nobody listens to.
        let _ = self.groups.send(Arc::new(bytes));
    }

    fn render_group(&self, acq: &mut Acquisition, missing: Option<StringId>) -> Vec<u8> {
        let centres: Vec<_> = (self.source)()
            .map(|c| {
                StringId::ALL
                    .into_iter()
                    .filter(|id| Some(*id) != missing)
                    .map(|id| c[id.index()].yz_sensor)
                    .collect()
            })
            .unwrap_or_default();
        // The style was validated at spawn; an empty line if rendering failed anyway.
        let profile =
            render_strings(&centres, &self.config.style, &mut acq.rng).unwrap_or_default();
        let frame_index = acq.next_frame;
        acq.next_frame += 1;
        lock(&self.stats).frames += 1;
        let stamp = StampMsg {
            source: 0,
            count: 1,
            first: Stamp {
                frame_index,
                timestamp_us: self.now_us(),
                encoder: 0,
                encoder_at_z: 0,
                status: 0,
                serial: self.config.serial,
            },
        };
        let message = profile_message(
            &profile,
            &self.config.frame,
            &self.config.quantisation(),
            self.config.style.y_range_mm[0],
            self.config.style.pitch_mm,
        );
        let mut group = stamp.encode(false);
        group.extend(message.encode(true));
        group
    }

    fn health_message(&self) -> Vec<u8> {
        let acq = lock(&self.acquisition);
        let state = if acq.running {
            sensor_state::RUNNING
        } else {
            sensor_state::READY
        };
        let drops = acq.trigger_drops;
        drop(acq);
        let indicators = [
            (
                indicator::TEMPERATURE,
                (self.temperature_c() * 100.0).round() as i64,
            ),
            (indicator::UPTIME, self.start.elapsed().as_secs() as i64),
            (indicator::STATE, i64::from(state)),
            (indicator::TRIGGER_DROPS, drops as i64),
        ];
        HealthMsg {
            source: 0,
            indicators: indicators
                .into_iter()
                .map(|(id, value)| Indicator {
                    id,
                    instance: 0,
                    value,
                })
                .collect(),
        }
        .encode(true)
    }

    /// The reply to one command (`None`: say nothing).
    fn answer(&self, id: u16) -> Vec<u8> {
        lock(&self.stats).commands += 1;
        let ok = |payload: &[u8]| encode_reply(id, status::OK, payload);
        let refuse = |code: i32| encode_reply(id, code, &[]);
        let Some(command) = Command::from_id(id) else {
            return refuse(status::INVALID_COMMAND);
        };
        match command {
            Command::ProtocolVersion => ok(&ProtocolVersion {
                major: self.config.protocol_version[0],
                minor: self.config.protocol_version[1],
            }
            .encode()),
            Command::GetSystemInfo => ok(&SystemInfo {
                local: SensorInfo {
                    device_id: self.config.serial,
                    address: [127, 0, 0, 1],
                    model: self.config.model.clone(),
                    firmware: self.config.firmware,
                    state: self.state(),
                    role: 0,
                    buddy_id: 0,
                },
                remote_count: 0,
            }
            .encode()),
            Command::GetStates => ok(&States {
                sensor_state: self.state(),
                login: 0,
                alignment_reference: 0,
                alignment_state: i32::from(self.aligned()),
            }
            .encode(self.start.elapsed().as_secs() as u32)),
            Command::GetScanMode => ok(&self.config.scan_mode.to_le_bytes()),
            Command::GetAlignmentReference => ok(&0i32.to_le_bytes()),
            Command::GetTimeStamp => ok(&self.now_us().to_le_bytes()),
            Command::Start => {
                let mut acq = lock(&self.acquisition);
                if acq.running {
                    refuse(status::INVALID_STATE)
                } else {
                    acq.running = true;
                    ok(&[])
                }
            }
            Command::Stop => {
                lock(&self.acquisition).running = false;
                ok(&[])
            }
            Command::Trigger => self.answer_trigger(id),
        }
    }

    fn state(&self) -> i32 {
        if self.running() {
            sensor_state::RUNNING
        } else {
            sensor_state::READY
        }
    }

    fn answer_trigger(&self, id: u16) -> Vec<u8> {
        if !self.running() || self.config.trigger != MockTrigger::Software {
            return encode_reply(id, status::INVALID_STATE, &[]);
        }
        let count = {
            let mut s = lock(&self.stats);
            s.triggers += 1;
            s.triggers
        };
        let hook = self.trigger_hook().take();
        if let Some(mut hook) = hook {
            hook(count);
            let mut slot = self.trigger_hook();
            if slot.is_none() {
                *slot = Some(hook);
            }
        }
        let missed = {
            let mut f = self.faults();
            let m = f.miss > 0;
            f.miss = f.miss.saturating_sub(1);
            m
        };
        if missed {
            lock(&self.acquisition).trigger_drops += 1;
        } else {
            self.acquire_and_send();
        }
        encode_reply(id, status::OK, &[])
    }
}

pub(super) async fn bind(
    source: CrossingSource,
    config: MockGocatorConfig,
    host: &str,
    ports: [u16; 3],
) -> Result<(Arc<Shared>, Vec<TcpListener>), MockGocatorError> {
    let mut listeners = Vec::with_capacity(3);
    for port in ports {
        let address = format!("{host}:{port}");
        let l = TcpListener::bind(&address)
            .await
            .map_err(|source| MockGocatorError::Bind { address, source })?;
        listeners.push(l);
    }
    let (groups, _) = broadcast::channel(64);
    let (drop_links, _) = watch::channel(0);
    let shared = Arc::new(Shared {
        source,
        start: Instant::now(),
        faults: Mutex::new(Faults::default()),
        acquisition: Mutex::new(Acquisition {
            running: config.running_at_start,
            rng: StdRng::seed_from_u64(config.seed),
            next_frame: 0,
            last_group: None,
            held: Vec::new(),
            trigger_drops: 0,
        }),
        stats: Mutex::new(MockGocatorStats::default()),
        trigger_hook: Mutex::new(None),
        groups,
        drop_links,
        config,
    });
    Ok((shared, listeners))
}

#[derive(Clone, Copy)]
enum Channel {
    Control,
    Data,
    Health,
}

pub(super) fn start(shared: Arc<Shared>, listeners: Vec<TcpListener>) -> Vec<JoinHandle<()>> {
    let mut tasks: Vec<JoinHandle<()>> = listeners
        .into_iter()
        .zip([Channel::Control, Channel::Data, Channel::Health])
        .map(|(l, ch)| tokio::spawn(accept_loop(l, shared.clone(), ch)))
        .collect();
    if shared.config.trigger == MockTrigger::Time {
        tasks.push(tokio::spawn(free_run(shared)));
    }
    tasks
}

async fn free_run(shared: Arc<Shared>) {
    let mut tick = tokio::time::interval(Duration::from_millis(shared.config.frame_period_ms));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        if shared.running() {
            shared.acquire_and_send();
        }
    }
}

async fn accept_loop(listener: TcpListener, shared: Arc<Shared>, channel: Channel) {
    let mut connections = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => {
                    {
                        let mut s = lock(&shared.stats);
                        match channel {
                            Channel::Control => s.control_connections += 1,
                            Channel::Data => s.data_connections += 1,
                            Channel::Health => s.health_connections += 1,
                        }
                    }
                    if shared.faults().refuse {
                        drop(stream);
                        continue;
                    }
                    let _ = stream.set_nodelay(true);
                    let drop_rx = shared.drop_links.subscribe();
                    let shared = shared.clone();
                    match channel {
                        Channel::Control => connections.spawn(serve_control(stream, shared, drop_rx)),
                        Channel::Data => connections.spawn(serve_data(stream, shared, drop_rx)),
                        Channel::Health => connections.spawn(serve_health(stream, shared, drop_rx)),
                    };
                }
                Err(_) => tokio::time::sleep(Duration::from_millis(10)).await,
            },
            Some(_) = connections.join_next(), if !connections.is_empty() => {}
        }
    }
}

async fn serve_control(
    mut stream: TcpStream,
    shared: Arc<Shared>,
    mut drop_rx: watch::Receiver<u64>,
) {
    let mut buf = BytesMut::with_capacity(256);
    loop {
        // Whole commands first: several may arrive in one read.
        loop {
            match decode_frame(&mut buf, MAX_CONTROL_FRAME_LEN) {
                Ok(Some(frame)) => {
                    let reply = shared.answer(frame.id);
                    if shared.silent() {
                        continue;
                    }
                    if stream.write_all(&reply).await.is_err() {
                        return;
                    }
                }
                Ok(None) => break,
                // A real sensor closes a control connection it cannot read.
                Err(_) => return,
            }
        }
        tokio::select! {
            _ = drop_rx.changed() => return,
            read = stream.read_buf(&mut buf) => match read {
                Ok(0) | Err(_) => return,
                Ok(_) => {}
            },
        }
    }
}

async fn serve_data(stream: TcpStream, shared: Arc<Shared>, mut drop_rx: watch::Receiver<u64>) {
    let mut groups = shared.groups.subscribe();
    let (mut read, mut write) = stream.into_split();
    let mut sink = [0u8; 256];
    loop {
        tokio::select! {
            _ = drop_rx.changed() => return,
            // The client never sends on the data channel; a read of 0 is its close.
            r = read.read(&mut sink) => if matches!(r, Ok(0) | Err(_)) { return },
            g = groups.recv() => match g {
                Ok(bytes) => if write.write_all(&bytes).await.is_err() { return },
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            },
        }
    }
}

async fn serve_health(stream: TcpStream, shared: Arc<Shared>, mut drop_rx: watch::Receiver<u64>) {
    let (mut read, mut write) = stream.into_split();
    let mut tick = tokio::time::interval(Duration::from_millis(shared.config.health_period_ms));
    let mut sink = [0u8; 256];
    loop {
        tokio::select! {
            _ = drop_rx.changed() => return,
            r = read.read(&mut sink) => if matches!(r, Ok(0) | Err(_)) { return },
            _ = tick.tick() => {
                if shared.silent() {
                    continue;
                }
                let message = shared.health_message();
                lock(&shared.stats).health_sent += 1;
                if write.write_all(&message).await.is_err() {
                    return;
                }
            }
        }
    }
}
