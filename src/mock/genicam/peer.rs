//! [`GenicamPeer`]: a GenICam 3D line profiler on 127.0.0.1 that is aravis's own GigE Vision
//! device emulator, `ArvGvFakeCamera` (real GVCP and GVSP, written by the aravis project, not
//! by us), given the SFNC 3D features through our GenICam XML (`fake-3d-profiler.xml` beside
//! this file) and a fill callback that renders what the simulated cell's sensor sees now.
//!
//! Quirks of the emulator, all from `AravisProject/aravis` 0.8.26 and kept as they are:
//! - it serves one address per process and needs it configured on an interface: 127.0.0.1
//!   works, 127.0.0.2 does not (`src/arvgvfakecamera.c`, socket setup), so tests over it run
//!   one at a time;
//! - its register space is a plain 64 KiB memory (`src/arvfakecamera.c`,
//!   `arv_fake_camera_write_memory` is a memcpy): the Scan3d features of our XML are storage
//!   the peer fills with its calibration;
//! - inside the fill callback the buffer reports size 0 (`received_size` is set after it,
//!   `arv_fake_camera_fill_buffer`), so the callback writes width × height × bytes per point
//!   itself; `arv_fake_camera_fill_buffer` has already refused (SIZE_MISMATCH) a buffer
//!   smaller than that payload before calling us;
//! - single-part IMAGE payloads only, no chunks, no multipart (`fill_buffer` sets one part);
//! - it answers no PACKETRESEND command (`_handle_control_packet` handles discovery and
//!   register/memory access only), so a GVSP packet it drops (`gvsp-lost-ratio`) stays lost
//!   and the client sees an incomplete buffer;
//! - in software-trigger mode it looks at the trigger register once per period of its
//!   trigger frequency (25 Hz unless set: `arv_fake_camera_get_sleep_time_for_next_frame`);
//!   the peer sets 500 Hz;
//! - frame ids are 16 bits and skip 0 (`arv_fake_camera_fill_buffer`); the timestamp is the
//!   host's wall clock (`g_get_real_time`).

use super::encode::{calibration, encode_rows};
use crate::core::profile::{render_strings, ProfileStyle};
use crate::devices::sensor::genicam::payload::{PixelFormat, Scan3dParams};
use crate::devices::sensor::genicam::profile::AxisMapping;
use crate::mock::sensor::CrossingSource;
use aravis::glib::translate::ToGlibPtr;
use aravis::{FakeCamera, GvFakeCamera};
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::ffi::c_void;
use std::sync::Mutex;

/// The XML the emulator serves.
pub const FAKE_3D_XML: &str = include_str!("fake-3d-profiler.xml");

// Register addresses of our XML's additions (see the XML).
const REG_DEVICE_SCAN_TYPE: u32 = 0x4000;
const REG_DISTANCE_UNIT: u32 = 0x4004;
const REG_OUTPUT_MODE: u32 = 0x4008;
const REG_SCALE: u32 = 0x4100;
const REG_OFFSET: u32 = 0x4108;
const REG_INVALID_FLAG: u32 = 0x4200;
const REG_INVALID_VALUE: u32 = 0x4208;
const REG_USER_ID: u32 = 0xE8;
// `AravisProject/aravis:src/arvfakecamera.h`.
const REG_WIDTH: u32 = 0x100;
const REG_HEIGHT: u32 = 0x104;
const REG_PIXEL_FORMAT: u32 = 0x128;
const LINESCAN_3D: u32 = 3;
const RECTIFIED_C_LINESCAN: u32 = 2;
const CALIBRATED_AC_LINESCAN: u32 = 1;

/// The distance unit the peer reports (`Scan3dDistanceUnit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PeerUnit {
    Millimeter,
    Inch,
    /// Uncalibrated output: the link must refuse it.
    Pixel,
}

/// How the peer is built.
#[derive(Debug, Clone)]
pub struct GenicamPeerConfig {
    pub serial: String,
    pub user_id: String,
    /// The profile style of the simulated profiler (its column grid becomes `Width`).
    pub style: ProfileStyle,
    pub seed: u64,
    /// The pixel format the device is calibrated for (its Scan3d registers).
    pub pixel_format: PixelFormat,
    pub unit: PeerUnit,
    /// How the device's axes relate to `{P}`: the mapping the link must be configured with.
    pub axes: AxisMapping,
    /// Also `DeviceScanType`: a device that is not Linescan3D says so (the link refuses it).
    pub linescan_3d: bool,
}

impl Default for GenicamPeerConfig {
    fn default() -> Self {
        GenicamPeerConfig {
            serial: "SCPCAL3D01".into(),
            user_id: "scpcal-profiler".into(),
            style: ProfileStyle::default(),
            seed: 1,
            pixel_format: PixelFormat::Coord3dC16,
            unit: PeerUnit::Millimeter,
            axes: AxisMapping::default(),
            linescan_3d: true,
        }
    }
}

/// Why the peer did not start.
#[derive(Debug, thiserror::Error)]
pub enum GenicamPeerError {
    #[error("genicam peer: {0}")]
    Config(String),
    #[error("genicam peer: cannot write its GenICam XML: {0}")]
    Xml(#[from] std::io::Error),
    #[error(
        "genicam peer: aravis's fake camera did not start on 127.0.0.1 (is another one running?)"
    )]
    NotRunning,
}

/// What the fill callback needs; lives (boxed, at a fixed address) as long as the emulator.
struct FillState {
    source: CrossingSource,
    style: ProfileStyle,
    params: Scan3dParams,
    axes: AxisMapping,
    rng: Mutex<StdRng>,
    fake: FakeCamera,
}

/// A running emulator. Dropping it stops the device (clients see it go away).
pub struct GenicamPeer {
    gv: Option<GvFakeCamera>,
    fill: Option<Box<FillState>>,
    xml: std::path::PathBuf,
    serial: String,
}

fn write_double(fake: &FakeCamera, address: u32, value: f64) {
    let bits = value.to_bits();
    fake.write_register(address, (bits >> 32) as u32);
    fake.write_register(address + 4, bits as u32);
}

fn write_string(fake: &FakeCamera, address: u32, value: &str, len: usize) {
    let mut bytes = value.as_bytes().to_vec();
    bytes.resize(len, 0);
    for (i, word) in bytes.chunks(4).enumerate() {
        let w = [word[0], word[1], word[2], word[3]];
        fake.write_register(address + 4 * i as u32, u32::from_be_bytes(w));
    }
}

impl GenicamPeer {
    /// Start the emulator on 127.0.0.1 with our XML.
    pub fn start(
        source: CrossingSource,
        config: &GenicamPeerConfig,
    ) -> Result<Self, GenicamPeerError> {
        let columns = config
            .style
            .validate()
            .map_err(|e| GenicamPeerError::Config(e.to_string()))?;
        if config.serial.is_empty() || config.serial.len() > 15 || config.user_id.len() > 15 {
            return Err(GenicamPeerError::Config(
                "serial must be 1..=15 bytes, user id at most 15".into(),
            ));
        }
        let unit_mm = match config.unit {
            PeerUnit::Inch => 25.4,
            _ => 1.0,
        };
        let params = calibration(
            config.pixel_format,
            &config.axes,
            config.style.y_range_mm[0],
            config.style.pitch_mm,
            unit_mm,
        )
        .ok_or_else(|| {
            GenicamPeerError::Config(format!(
                "{} needs axes that put y on A",
                config.pixel_format.name()
            ))
        })?;
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let xml =
            std::env::temp_dir().join(format!("scpcal-fake-3d-{}-{n}.xml", std::process::id()));
        std::fs::write(&xml, FAKE_3D_XML)?;
        let gv = GvFakeCamera::new_full(
            Some("127.0.0.1"),
            Some(&config.serial),
            Some(&xml.to_string_lossy()),
        );
        if !gv.is_running() {
            let _ = std::fs::remove_file(&xml);
            return Err(GenicamPeerError::NotRunning);
        }
        let fake = gv.fake_camera().ok_or(GenicamPeerError::NotRunning)?;
        fake.set_trigger_frequency(500.0);
        fake.write_register(REG_WIDTH, columns as u32);
        fake.write_register(REG_HEIGHT, 1);
        fake.write_register(REG_PIXEL_FORMAT, config.pixel_format.pfnc());
        fake.write_register(
            REG_DEVICE_SCAN_TYPE,
            if config.linescan_3d { LINESCAN_3D } else { 0 },
        );
        let unit = match config.unit {
            PeerUnit::Millimeter => 0,
            PeerUnit::Inch => 1,
            PeerUnit::Pixel => 2,
        };
        fake.write_register(REG_DISTANCE_UNIT, unit);
        let mode = match config.pixel_format {
            PixelFormat::Coord3dC16 | PixelFormat::Coord3dC32f => RECTIFIED_C_LINESCAN,
            _ => CALIBRATED_AC_LINESCAN,
        };
        fake.write_register(REG_OUTPUT_MODE, mode);
        for (i, c) in [params.a, params.b, params.c].iter().enumerate() {
            let at = 0x10 * i as u32;
            write_double(&fake, REG_SCALE + at, c.scale);
            write_double(&fake, REG_OFFSET + at, c.offset);
            fake.write_register(REG_INVALID_FLAG + at, u32::from(c.invalid_raw.is_some()));
            write_double(&fake, REG_INVALID_VALUE + at, c.invalid_raw.unwrap_or(0.0));
        }
        write_string(&fake, REG_USER_ID, &config.user_id, 16);
        let fill = Box::new(FillState {
            source,
            style: config.style.clone(),
            params,
            axes: config.axes,
            rng: Mutex::new(StdRng::seed_from_u64(config.seed)),
            fake: fake.clone(),
        });
        let fake_ptr: *mut aravis_sys::ArvFakeCamera = fake.to_glib_none().0;
        // SAFETY: `fill` is boxed (a fixed address) and outlives the emulator: Drop removes
        // the callback and stops the emulator before it frees `fill`.
        unsafe {
            aravis_sys::arv_fake_camera_set_fill_pattern(
                fake_ptr,
                Some(fill_callback),
                &*fill as *const FillState as *mut c_void,
            );
        }
        Ok(GenicamPeer {
            gv: Some(gv),
            fill: Some(fill),
            xml,
            serial: config.serial.clone(),
        })
    }

    pub fn serial(&self) -> &str {
        &self.serial
    }

    /// Drop this share of GVSP packets (0..=1), as the emulator's `-r` option does.
    pub fn set_packet_loss(&self, ratio: f64) {
        if let Some(gv) = &self.gv {
            gv.set_gvsp_lost_ratio(ratio.clamp(0.0, 1.0));
        }
    }
}

impl Drop for GenicamPeer {
    fn drop(&mut self) {
        if let Some(fill) = &self.fill {
            let ptr: *mut aravis_sys::ArvFakeCamera = fill.fake.to_glib_none().0;
            // SAFETY: resetting the callback takes the emulator's fill mutex, so no callback
            // runs on `fill` after this returns.
            unsafe {
                aravis_sys::arv_fake_camera_set_fill_pattern(ptr, None, std::ptr::null_mut())
            };
        }
        // Stops the emulator's thread and closes its sockets.
        self.gv = None;
        self.fill = None;
        let _ = std::fs::remove_file(&self.xml);
    }
}

unsafe extern "C" fn fill_callback(
    buffer: *mut aravis_sys::ArvBuffer,
    data: *mut c_void,
    _exposure_time_us: u32,
    _gain: u32,
    pixel_format: aravis_sys::ArvPixelFormat,
) {
    if buffer.is_null() || data.is_null() {
        return;
    }
    // SAFETY: `data` is the `FillState` registered with this callback (see `start`).
    let state = unsafe { &*(data as *const FillState) };
    // A panic must not unwind into C.
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let width = state.fake.read_register(REG_WIDTH).unwrap_or(0) as usize;
        let height = state.fake.read_register(REG_HEIGHT).unwrap_or(0) as usize;
        let Ok(format) = PixelFormat::from_pfnc(pixel_format) else {
            return;
        };
        let payload = render(state, format, width, height);
        // SAFETY: the emulator refused buffers smaller than width × height × bytes per point
        // before calling (`arv_fake_camera_fill_buffer`); `payload` is exactly that size.
        unsafe {
            let out = aravis_sys::arv_buffer_get_data(buffer, std::ptr::null_mut());
            if !out.is_null() {
                std::ptr::copy_nonoverlapping(payload.as_ptr(), out, payload.len());
            }
        }
    }));
}

/// `height` profiles of what the sensor sees now, encoded.
fn render(state: &FillState, format: PixelFormat, width: usize, height: usize) -> Vec<u8> {
    let mut rng = state.rng.lock().unwrap_or_else(|e| e.into_inner());
    let rows: Vec<Vec<Option<Vector2<f64>>>> = (0..height)
        .map(|_| {
            let centres: Vec<Vector2<f64>> = (state.source)()
                .map(|c| c.iter().map(|c| c.yz_sensor).collect())
                .unwrap_or_default();
            let mut points = render_strings(&centres, &state.style, &mut *rng)
                .map(|p| p.points_sensor)
                .unwrap_or_default();
            points.resize(width, None);
            points
        })
        .collect();
    encode_rows(format, &rows, &state.params, &state.axes)
}
