//! [`GenicamLineSensor`]: a [`LineSensor`] for GenICam 3D profilers over GigE Vision, through
//! the system library libaravis 0.8 (cargo feature `genicam`).
//!
//! libaravis blocks (GVCP register access, waiting for a buffer), so one worker thread owns
//! the camera and its stream and serves the link's requests one at a time; the async side
//! only sends a request and awaits its answer. Dropping the link ends the worker, which
//! releases the device (its control channel) before the drop returns.
//!
//! On connect every feature a profile needs is set from the configuration and read back
//! (`protocol/genicam.md`, "What is checked on connect"); a device that reads back something
//! else, or reports uncalibrated (Pixel) output, is refused by name and not retried.
//!
//! What makes a buffer a new measurement: status Success (all packets arrived, after resends),
//! received after this call's trigger (or, free-running, after the first buffer received
//! after the call started), the configured pixel format and size, decodable, and a frame id
//! after the last accepted one. Every other buffer is counted and the call waits on, within
//! `trigger_timeout_ms` per attempt and `trigger_retries` further attempts.

use super::config::{Acquisition, DeviceSelector, GenicamConfig, CALIBRATED_OUTPUT_MODES};
use super::payload::{
    decode, read_chunk_field, select_parts, split_chunks, ChunkField, Coordinate, Endianness,
    PartView, PixelFormat, Scan3dParams,
};
use super::profile::{median_profile, FrameCounter, FrameOrder};
use crate::core::profile::{Profile, MAX_PROFILE_POINTS};
use crate::devices::sensor::{
    LineSensor, LinkStats, Measurement, PingReply, SensorError, SensorLinkConfig,
};
use aravis::glib::object::ObjectExt;
use aravis::prelude::*;
use aravis::{Buffer, BufferPayloadType, BufferStatus, Camera, GvStreamPacketResend, Stream};
use futures::future::BoxFuture;
use nalgebra::Vector2;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tokio::sync::oneshot;

/// Buffers queued on the stream: enough for a free-running device between two calls.
const STREAM_BUFFERS: usize = 8;

enum Request {
    Trigger(oneshot::Sender<Result<Measurement, SensorError>>),
    Ping(oneshot::Sender<Result<PingReply, SensorError>>),
}

/// A GenICam 3D profiler. Connects on first use.
pub struct GenicamLineSensor {
    config: SensorLinkConfig,
    requests: Option<mpsc::Sender<Request>>,
    worker: Option<JoinHandle<()>>,
    stats: Arc<Mutex<LinkStats>>,
}

impl GenicamLineSensor {
    /// A link with a checked configuration; the device is opened on the first request.
    pub fn new(config: SensorLinkConfig) -> Result<Self, SensorError> {
        config.validate()?;
        Ok(GenicamLineSensor {
            config,
            requests: None,
            worker: None,
            stats: Arc::new(Mutex::new(LinkStats::default())),
        })
    }

    fn sender(&mut self) -> Result<&mpsc::Sender<Request>, SensorError> {
        if self.requests.is_none() {
            let (tx, rx) = mpsc::channel();
            let mut worker = Worker::new(self.config.clone(), self.stats.clone())?;
            let thread = std::thread::Builder::new()
                .name("genicam-link".into())
                .spawn(move || {
                    while let Ok(request) = rx.recv() {
                        worker.serve(request);
                    }
                    worker.close();
                })
                .map_err(|e| worker_gone(&self.config, &e.to_string()))?;
            self.requests = Some(tx);
            self.worker = Some(thread);
        }
        self.requests
            .as_ref()
            .ok_or_else(|| worker_gone(&self.config, "not started"))
    }

    async fn call<T>(
        &mut self,
        make: impl FnOnce(oneshot::Sender<Result<T, SensorError>>) -> Request,
    ) -> Result<T, SensorError> {
        let (tx, rx) = oneshot::channel();
        self.sender()?
            .send(make(tx))
            .map_err(|_| worker_gone(&self.config, "its thread ended"))?;
        rx.await
            .map_err(|_| worker_gone(&self.config, "its thread ended"))?
    }
}

fn worker_gone(config: &SensorLinkConfig, why: &str) -> SensorError {
    SensorError::Device {
        device: config.address.clone(),
        reason: format!("the link's worker: {why}"),
    }
}

impl Drop for GenicamLineSensor {
    fn drop(&mut self) {
        self.requests = None;
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

impl LineSensor for GenicamLineSensor {
    fn trigger(&mut self) -> BoxFuture<'_, Result<Measurement, SensorError>> {
        Box::pin(self.call(Request::Trigger))
    }

    fn ping(&mut self) -> BoxFuture<'_, Result<PingReply, SensorError>> {
        Box::pin(self.call(Request::Ping))
    }

    fn stats(&self) -> LinkStats {
        *self.stats.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The open device.
struct Open {
    camera: Camera,
    stream: Stream,
    width: u64,
    height: u64,
    params: Scan3dParams,
}

/// Why opening failed: worth another attempt, or not.
enum OpenError {
    Unreachable(String),
    Refused(String),
}

/// A buffer that is a measurement: its counter, device time and profiles (rows).
struct Accepted {
    frame_counter: u64,
    timestamp_us: u64,
    rows: Vec<Vec<Option<Vector2<f64>>>>,
}

enum Verdict {
    Accept(Accepted),
    Rejected(String),
    Stale,
    Repeated,
}

#[derive(Default)]
struct Tally {
    missed: u32,
    lost: u32,
    rejected: u32,
    repeated: u32,
    last_rejection: Option<String>,
}

struct Worker {
    config: SensorLinkConfig,
    genicam: GenicamConfig,
    selector: DeviceSelector,
    format: PixelFormat,
    chunk_frame: Option<ChunkField>,
    chunk_time: Option<ChunkField>,
    stats: Arc<Mutex<LinkStats>>,
    open: Option<Open>,
    connected_before: bool,
    frames: FrameCounter,
    last_device_time_us: u64,
}

/// libaravis's device list is global state without a lock of its own.
static DEVICE_LIST: Mutex<()> = Mutex::new(());

/// The aravis device id of the discovered device with this serial number.
fn device_id_for_serial(serial: &str) -> Option<String> {
    let _guard = DEVICE_LIST.lock().unwrap_or_else(|e| e.into_inner());
    let text = |p: *const std::ffi::c_char| {
        // SAFETY: aravis returns NUL-terminated strings it owns (or NULL), valid until the
        // next update of the list, which our lock keeps out.
        (!p.is_null()).then(|| {
            unsafe { std::ffi::CStr::from_ptr(p) }
                .to_string_lossy()
                .into_owned()
        })
    };
    // SAFETY: plain calls into libaravis; the index stays below the count it reported.
    unsafe {
        aravis_sys::arv_update_device_list();
        (0..aravis_sys::arv_get_n_devices())
            .find(|&i| text(aravis_sys::arv_get_device_serial_nbr(i)).as_deref() == Some(serial))
            .and_then(|i| text(aravis_sys::arv_get_device_id(i)))
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

fn refused(e: impl std::fmt::Display) -> OpenError {
    OpenError::Refused(e.to_string())
}

/// Set an enumeration or string feature and read it back.
fn set_checked(camera: &Camera, feature: &str, value: &str) -> Result<(), OpenError> {
    if !camera.is_feature_available(feature).unwrap_or(false) {
        return Err(refused(format!("has no feature {feature}")));
    }
    // A read-only feature that already holds the value is fine: the read-back decides.
    let set = camera.set_string(feature, value);
    let got = camera
        .string(feature)
        .map_err(|e| refused(format!("{feature} cannot be read: {e}")))?;
    if got.as_str() != value {
        let why = set.err().map(|e| format!(" ({e})")).unwrap_or_default();
        return Err(refused(format!(
            "{feature} reads back {got}, {value} was set{why}"
        )));
    }
    Ok(())
}

fn coordinate(camera: &Camera, selector: &str, required: bool) -> Result<Coordinate, OpenError> {
    if camera
        .set_string("Scan3dCoordinateSelector", selector)
        .is_err()
    {
        return if required {
            Err(refused(format!(
                "Scan3dCoordinateSelector has no {selector}"
            )))
        } else {
            Ok(Coordinate::IDENTITY)
        };
    }
    let float = |name: &str| {
        camera
            .float(name)
            .map_err(|e| refused(format!("{name} of {selector} cannot be read: {e}")))
    };
    let scale = float("Scan3dCoordinateScale")?;
    let offset = float("Scan3dCoordinateOffset")?;
    let invalid_raw = if camera.boolean("Scan3dInvalidDataFlag").unwrap_or(false) {
        Some(float("Scan3dInvalidDataValue")?)
    } else {
        None
    };
    Ok(Coordinate {
        scale,
        offset,
        invalid_raw,
    })
}

impl Worker {
    fn new(config: SensorLinkConfig, stats: Arc<Mutex<LinkStats>>) -> Result<Self, SensorError> {
        let genicam = config.genicam.clone().unwrap_or_default();
        let device = |reason: String| SensorError::Device {
            device: config.address.clone(),
            reason,
        };
        let selector = DeviceSelector::parse(&config.address).map_err(|e| device(e.into()))?;
        let format = genicam.format().map_err(|e| device(e.to_string()))?;
        let field = |f: &Option<super::config::ChunkFieldConfig>| {
            f.as_ref()
                .map(|f| f.field().map_err(|e| device(e.into())))
                .transpose()
        };
        let chunk_frame = field(&genicam.chunks.frame_counter)?;
        let chunk_time = field(&genicam.chunks.timestamp)?;
        Ok(Worker {
            config,
            genicam,
            selector,
            format,
            chunk_frame,
            chunk_time,
            stats,
            open: None,
            connected_before: false,
            frames: FrameCounter::default(),
            last_device_time_us: 0,
        })
    }

    fn stat(&self, f: impl FnOnce(&mut LinkStats)) {
        f(&mut self.stats.lock().unwrap_or_else(|e| e.into_inner()));
    }

    fn device_error(&self, reason: String) -> SensorError {
        SensorError::Device {
            device: self.selector.to_string(),
            reason,
        }
    }

    fn serve(&mut self, request: Request) {
        match request {
            Request::Trigger(reply) => {
                let _ = reply.send(self.trigger());
            }
            Request::Ping(reply) => {
                let _ = reply.send(self.ping());
            }
        }
    }

    /// Stop acquisition and release the device.
    fn close(&mut self) {
        if let Some(open) = self.open.take() {
            let _ = open.camera.stop_acquisition();
        }
    }

    fn lose_link(&mut self) {
        if self.open.is_some() {
            self.close();
            self.stat(|s| s.link_losses += 1);
        }
    }

    fn ensure_open(&mut self) -> Result<(), SensorError> {
        if self.open.is_some() {
            return Ok(());
        }
        let backoff = self.config.reconnect;
        let mut last = String::from("no attempt made");
        for attempt in 1..=backoff.attempts {
            if attempt > 1 {
                std::thread::sleep(backoff.delay(attempt - 1));
            }
            match self.open_device() {
                Ok(open) => {
                    self.open = Some(open);
                    if self.connected_before {
                        self.stat(|s| s.reconnects += 1);
                    }
                    self.connected_before = true;
                    self.frames.reset();
                    return Ok(());
                }
                Err(OpenError::Unreachable(e)) => last = e,
                Err(OpenError::Refused(e)) => return Err(self.device_error(e)),
            }
        }
        Err(SensorError::Connect {
            address: self.config.address.clone(),
            attempts: backoff.attempts,
            source: std::io::Error::other(last),
        })
    }

    fn open_device(&self) -> Result<Open, OpenError> {
        let name = match &self.selector {
            // aravis matches a name against "vendor-serial", not the bare serial
            // (`AravisProject/aravis:src/arvgvinterface.c`, `_open_device`): look it up.
            DeviceSelector::Serial(serial) => device_id_for_serial(serial).ok_or_else(|| {
                OpenError::Unreachable(format!("no device with serial {serial} is discovered"))
            })?,
            other => other.aravis_name(),
        };
        let camera = Camera::new(Some(&name))
            .map_err(|e| OpenError::Unreachable(format!("no such device answers: {e}")))?;
        match &self.selector {
            DeviceSelector::Serial(serial) => {
                let got = camera.device_serial_number().map_err(refused)?;
                if got.as_str() != serial {
                    return Err(refused(format!("the device found has serial {got}")));
                }
            }
            DeviceSelector::UserId(id) => {
                let got = camera.string("DeviceUserID").map_err(refused)?;
                if got.as_str() != id {
                    return Err(refused(format!("the device found has user id {got}")));
                }
            }
            DeviceSelector::Ip(_) => {}
        }
        let g = &self.genicam;
        set_checked(&camera, "DeviceScanType", "Linescan3D")?;
        set_checked(&camera, "PixelFormat", self.format.name())?;
        let height = i64::from(g.profiles_per_buffer);
        let _ = camera.set_integer("Height", height);
        let got = camera.integer("Height").map_err(refused)?;
        if got != height {
            return Err(refused(format!(
                "Height (profiles per buffer) reads back {got}, {height} was set"
            )));
        }
        let width = camera.integer("Width").map_err(refused)?;
        if !(1..=MAX_PROFILE_POINTS as i64).contains(&width) {
            return Err(refused(format!(
                "Width is {width}: a profile holds 1..={MAX_PROFILE_POINTS} points"
            )));
        }
        match &g.output_mode {
            Some(mode) => set_checked(&camera, "Scan3dOutputMode", mode)?,
            None => {
                if let Ok(mode) = camera.string("Scan3dOutputMode") {
                    if !CALIBRATED_OUTPUT_MODES.contains(&mode.as_str()) {
                        return Err(refused(format!(
                            "Scan3dOutputMode is {mode}: uncalibrated output cannot calibrate anything"
                        )));
                    }
                }
            }
        }
        let unit = camera
            .string("Scan3dDistanceUnit")
            .map_err(|e| refused(format!("Scan3dDistanceUnit cannot be read: {e}")))?;
        let unit_mm =
            match unit.as_str() {
                "Millimeter" => 1.0,
                "Inch" => 25.4,
                "Pixel" => return Err(refused(
                    "Scan3dDistanceUnit is Pixel: uncalibrated output cannot calibrate anything",
                )),
                other => {
                    return Err(refused(format!(
                        "Scan3dDistanceUnit {other} is not a length"
                    )))
                }
            };
        let params = Scan3dParams {
            a: coordinate(&camera, "CoordinateA", true)?,
            b: coordinate(&camera, "CoordinateB", false)?,
            c: coordinate(&camera, "CoordinateC", true)?,
            unit_mm,
        };
        set_checked(&camera, "TriggerSelector", &g.trigger_selector)?;
        match g.acquisition {
            Acquisition::SoftwareTrigger => {
                let sources = camera
                    .dup_available_enumerations_as_strings("TriggerSource")
                    .unwrap_or_default();
                if !sources.iter().any(|s| s.as_str() == "Software") {
                    return Err(refused(
                        "TriggerSource has no Software entry: configure acquisition = \"free-run\"",
                    ));
                }
                set_checked(&camera, "TriggerMode", "On")?;
                set_checked(&camera, "TriggerSource", "Software")?;
            }
            Acquisition::FreeRun => set_checked(&camera, "TriggerMode", "Off")?,
        }
        if camera
            .is_feature_available("AcquisitionMode")
            .unwrap_or(false)
        {
            set_checked(&camera, "AcquisitionMode", "Continuous")?;
        }
        if self.chunk_frame.is_some() || self.chunk_time.is_some() {
            camera
                .set_chunk_mode(true)
                .map_err(|e| refused(format!("ChunkModeActive cannot be set: {e}")))?;
        }
        if camera.is_gv_device() {
            match g.packet_size {
                Some(size) => camera
                    .gv_set_packet_size(size as i32)
                    .map_err(|e| refused(format!("packet size {size}: {e}")))?,
                // Negotiation fails on links that pass no large packet; the default stays.
                None => {
                    let _ = camera.gv_auto_packet_size();
                }
            }
        }
        let stream = camera
            .create_stream()
            .map_err(|e| OpenError::Unreachable(format!("no stream: {e}")))?;
        if stream.find_property("packet-resend").is_some() {
            let resend = if g.packet_resend {
                GvStreamPacketResend::Always
            } else {
                GvStreamPacketResend::Never
            };
            stream.set_property("packet-resend", resend);
        }
        let payload = camera.payload().map_err(refused)? as usize;
        for _ in 0..STREAM_BUFFERS {
            stream.push_buffer(Buffer::new_allocate(payload));
        }
        camera
            .start_acquisition()
            .map_err(|e| OpenError::Unreachable(format!("AcquisitionStart: {e}")))?;
        Ok(Open {
            camera,
            stream,
            width: width as u64,
            height: height as u64,
            params,
        })
    }

    /// Give back every buffer that arrived before this call: none of them is new.
    fn drain(&mut self) {
        let Some(open) = &self.open else { return };
        let mut stale = 0;
        while let Some(buffer) = open.stream.try_pop_buffer() {
            open.stream.push_buffer(buffer);
            stale += 1;
        }
        self.stat(|s| s.stale_replies += stale);
    }

    fn judge(&mut self, buffer: &Buffer, not_before_ns: u64) -> Verdict {
        let status = buffer.status();
        if status != BufferStatus::Success {
            return Verdict::Rejected(format!("incomplete buffer (status {status:?})"));
        }
        if buffer.system_timestamp() < not_before_ns {
            return Verdict::Stale;
        }
        let Some(open) = &self.open else {
            return Verdict::Rejected("no device".into());
        };
        let payload_type = buffer.payload_type();
        let raw = || {
            let (ptr, len) = buffer.data();
            if ptr.is_null() {
                Vec::new()
            } else {
                // SAFETY: aravis owns `len` readable bytes at `ptr` while we hold the buffer.
                unsafe { std::slice::from_raw_parts(ptr, len) }.to_vec()
            }
        };
        let selected = match payload_type {
            BufferPayloadType::Multipart => {
                let parts: Vec<(u32, u64, u64, Vec<u8>)> = (0..buffer.n_parts())
                    .map(|i| {
                        (
                            buffer.part_pixel_format(i).raw(),
                            buffer.part_width(i).max(0) as u64,
                            buffer.part_height(i).max(0) as u64,
                            buffer.part_data(i),
                        )
                    })
                    .collect();
                let views: Vec<PartView<'_>> = parts
                    .iter()
                    .map(|(f, w, h, d)| PartView {
                        pixel_format: *f,
                        width: *w,
                        height: *h,
                        data: d,
                    })
                    .collect();
                match select_parts(&views) {
                    Ok(s) => (s.format.pfnc(), s.width, s.height, s.data),
                    Err(e) => return Verdict::Rejected(e.to_string()),
                }
            }
            BufferPayloadType::Image | BufferPayloadType::ExtendedChunkData => (
                buffer.image_pixel_format().raw(),
                buffer.image_width().max(0) as u64,
                buffer.image_height().max(0) as u64,
                buffer.image_data(),
            ),
            other => {
                return Verdict::Rejected(format!("payload type {other:?} carries no profile"))
            }
        };
        let (pfnc, width, height, data) = selected;
        if pfnc != self.format.pfnc() {
            let got = PixelFormat::from_pfnc(pfnc)
                .map(|f| f.name().to_string())
                .unwrap_or_else(|e| e.to_string());
            return Verdict::Rejected(format!(
                "pixel format {got}, {} configured",
                self.format.name()
            ));
        }
        if (width, height) != (open.width, open.height) {
            return Verdict::Rejected(format!(
                "{width} x {height} points, {} x {} configured",
                open.width, open.height
            ));
        }
        let decoded = match decode(self.format, width, height, &data, &open.params) {
            Ok(d) => d,
            Err(e) => return Verdict::Rejected(e.to_string()),
        };
        let chunks = if buffer.has_chunks() {
            let bytes = raw();
            split_chunks(&bytes, Endianness::Big)
                .ok()
                .map(|c| (bytes, c))
        } else {
            None
        };
        let chunk_value = |field: &Option<ChunkField>| {
            let (bytes, chunks) = chunks.as_ref()?;
            read_chunk_field(bytes, chunks, field.as_ref()?).ok()
        };
        let frame_id = chunk_value(&self.chunk_frame).unwrap_or_else(|| buffer.frame_id());
        let timestamp_us = match chunk_value(&self.chunk_time) {
            Some(ticks) => ticks.saturating_mul(self.genicam.chunks.timestamp_tick_ns) / 1000,
            None => buffer.timestamp() / 1000,
        };
        let FrameOrder::New(frame_counter) = self.frames.observe(frame_id) else {
            return Verdict::Repeated;
        };
        self.last_device_time_us = timestamp_us;
        let rows = (0..decoded.rows)
            .map(|r| self.genicam.axes.profile(decoded.row(r)))
            .collect();
        Verdict::Accept(Accepted {
            frame_counter,
            timestamp_us,
            rows,
        })
    }

    fn trigger(&mut self) -> Result<Measurement, SensorError> {
        let attempts = self.config.trigger_retries + 1;
        let timeout = Duration::from_millis(self.config.trigger_timeout_ms);
        let mut tally = Tally::default();
        for _ in 0..attempts {
            self.ensure_open()?;
            self.drain();
            let outcome = match self.genicam.acquisition {
                Acquisition::SoftwareTrigger => self.software_trigger(timeout, &mut tally),
                Acquisition::FreeRun => self.free_run(timeout, &mut tally),
            };
            if let Some(accepted) = outcome {
                self.stat(|s| s.measurements += 1);
                return Ok(Measurement::Profile(accepted));
            }
        }
        // A device that stopped sending may answer a fresh connection.
        self.close();
        Err(SensorError::NoProfile {
            device: self.selector.to_string(),
            attempts,
            timeout_ms: self.config.trigger_timeout_ms,
            missed: tally.missed,
            lost: tally.lost,
            rejected: tally.rejected,
            repeated: tally.repeated,
            last_rejection: tally.last_rejection.unwrap_or_else(|| "none".to_string()),
        })
    }

    /// Wait for buffers until `deadline`, giving each to `take`; `true` from `take` ends it.
    fn receive(
        &mut self,
        deadline: Instant,
        not_before_ns: u64,
        tally: &mut Tally,
        mut take: impl FnMut(&mut Self, Accepted) -> bool,
    ) -> bool {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                tally.missed += 1;
                self.stat(|s| s.missed_replies += 1);
                return false;
            }
            let Some(open) = &self.open else { return false };
            let Some(buffer) = open
                .stream
                .timeout_pop_buffer(left.as_micros().max(1) as u64)
            else {
                continue;
            };
            self.stat(|s| s.codec.frames += 1);
            let verdict = self.judge(&buffer, not_before_ns);
            if let Some(open) = &self.open {
                open.stream.push_buffer(buffer);
            }
            match verdict {
                Verdict::Accept(a) => {
                    if take(self, a) {
                        return true;
                    }
                }
                Verdict::Rejected(why) => {
                    tally.rejected += 1;
                    tally.last_rejection = Some(why);
                    self.stat(|s| s.rejected_buffers += 1);
                }
                Verdict::Stale => self.stat(|s| s.stale_replies += 1),
                Verdict::Repeated => {
                    tally.repeated += 1;
                    self.stat(|s| s.repeated_frames += 1);
                }
            }
        }
    }

    fn software_trigger(&mut self, timeout: Duration, tally: &mut Tally) -> Option<Profile> {
        self.stat(|s| s.triggers_sent += 1);
        let sent_ns = now_ns();
        let fired = self
            .open
            .as_ref()
            .map(|o| o.camera.software_trigger().is_ok())
            .unwrap_or(false);
        if !fired {
            tally.lost += 1;
            self.lose_link();
            return None;
        }
        let mut got = None;
        self.receive(Instant::now() + timeout, sent_ns, tally, |_, a| {
            got = Some(Profile {
                frame_counter: a.frame_counter,
                timestamp_us: a.timestamp_us,
                points_sensor: a.rows.into_iter().last().unwrap_or_default(),
            });
            true
        });
        got
    }

    /// Free-running: the first buffer received after the call started may have been exposed
    /// before it (the robot still settling), so it is only a marker; the profiles of the
    /// buffers after it count, `median_of` of them make the measurement.
    fn free_run(&mut self, timeout: Duration, tally: &mut Tally) -> Option<Profile> {
        self.stat(|s| s.triggers_sent += 1);
        let start_ns = now_ns();
        let need = self.genicam.median_of as usize;
        let mut marker_seen = false;
        let mut rows: Vec<Vec<Option<Vector2<f64>>>> = Vec::new();
        let mut last = (0, 0);
        self.receive(Instant::now() + timeout, start_ns, tally, |w, a| {
            if !marker_seen {
                marker_seen = true;
                w.stat(|s| s.stale_replies += 1);
                return false;
            }
            last = (a.frame_counter, a.timestamp_us);
            rows.extend(a.rows);
            rows.len() >= need
        });
        if rows.len() < need {
            return None;
        }
        let newest = &rows[rows.len() - need..];
        Some(Profile {
            frame_counter: last.0,
            timestamp_us: last.1,
            points_sensor: median_profile(newest)?,
        })
    }

    fn ping(&mut self) -> Result<PingReply, SensorError> {
        self.ensure_open()?;
        let start = Instant::now();
        let answered = self
            .open
            .as_ref()
            .map(|o| o.camera.integer("Width").is_ok())
            .unwrap_or(false);
        if !answered {
            self.lose_link();
            return Err(SensorError::LinkLost {
                address: self.config.address.clone(),
            });
        }
        Ok(PingReply {
            round_trip: start.elapsed(),
            sensor_timestamp_us: self.last_device_time_us,
        })
    }
}
