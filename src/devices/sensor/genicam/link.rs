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
//!
//! This file is the async side; the worker thread is in [`worker`], opening the device in
//! [`open`], judging a buffer in [`judge`].

mod judge;
mod open;
mod worker;

use crate::devices::sensor::{
    LineSensor, LinkStats, Measurement, PingReply, SensorError, SensorLinkConfig,
};
use futures::future::BoxFuture;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use tokio::sync::oneshot;
use worker::Worker;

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
