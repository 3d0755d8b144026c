//! The worker thread's side: it owns the camera and serves one request at a time (opening on
//! demand with the configured backoff, a measurement by software trigger or free-running, a
//! ping), counting what it went through in the link's statistics.

use super::judge::{Accepted, Verdict};
use super::open::{Open, OpenError};
use super::Request;
use crate::core::profile::Profile;
use crate::devices::sensor::genicam::config::{
    Acquisition, ChunkFieldConfig, DeviceSelector, GenicamConfig,
};
use crate::devices::sensor::genicam::payload::{ChunkField, PixelFormat};
use crate::devices::sensor::genicam::profile::{median_profile, FrameCounter};
use crate::devices::sensor::{LinkStats, Measurement, PingReply, SensorError, SensorLinkConfig};
use aravis::prelude::*;
use nalgebra::Vector2;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

#[derive(Default)]
pub(super) struct Tally {
    pub(super) missed: u32,
    pub(super) lost: u32,
    pub(super) rejected: u32,
    pub(super) repeated: u32,
    pub(super) last_rejection: Option<String>,
}

pub(super) struct Worker {
    pub(super) config: SensorLinkConfig,
    pub(super) genicam: GenicamConfig,
    pub(super) selector: DeviceSelector,
    pub(super) format: PixelFormat,
    pub(super) chunk_frame: Option<ChunkField>,
    pub(super) chunk_time: Option<ChunkField>,
    pub(super) stats: Arc<Mutex<LinkStats>>,
    pub(super) open: Option<Open>,
    pub(super) connected_before: bool,
    pub(super) frames: FrameCounter,
    pub(super) last_device_time_us: u64,
}

pub(super) fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

impl Worker {
    pub(super) fn new(
        config: SensorLinkConfig,
        stats: Arc<Mutex<LinkStats>>,
    ) -> Result<Self, SensorError> {
        let genicam = config.genicam.clone().unwrap_or_default();
        let device = |reason: String| SensorError::Device {
            device: config.address.clone(),
            reason,
        };
        let selector = DeviceSelector::parse(&config.address).map_err(|e| device(e.into()))?;
        let format = genicam.format().map_err(|e| device(e.to_string()))?;
        let field = |f: &Option<ChunkFieldConfig>| {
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

    pub(super) fn stat(&self, f: impl FnOnce(&mut LinkStats)) {
        f(&mut self.stats.lock().unwrap_or_else(|e| e.into_inner()));
    }

    pub(super) fn device_error(&self, reason: String) -> SensorError {
        SensorError::Device {
            device: self.selector.to_string(),
            reason,
        }
    }

    pub(super) fn serve(&mut self, request: Request) {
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
    pub(super) fn close(&mut self) {
        if let Some(open) = self.open.take() {
            let _ = open.camera.stop_acquisition();
        }
    }

    pub(super) fn lose_link(&mut self) {
        if self.open.is_some() {
            self.close();
            self.stat(|s| s.link_losses += 1);
        }
    }

    pub(super) fn ensure_open(&mut self) -> Result<(), SensorError> {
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

    pub(super) fn trigger(&mut self) -> Result<Measurement, SensorError> {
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
    pub(super) fn receive(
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

    pub(super) fn software_trigger(
        &mut self,
        timeout: Duration,
        tally: &mut Tally,
    ) -> Option<Profile> {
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
    pub(super) fn free_run(&mut self, timeout: Duration, tally: &mut Tally) -> Option<Profile> {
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

    pub(super) fn ping(&mut self) -> Result<PingReply, SensorError> {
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
