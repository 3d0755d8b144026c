//! Judging a received buffer: complete, new, of the configured format and size, decodable, a
//! frame after the last accepted one; its profiles when it is a measurement.

use super::worker::Worker;
use crate::devices::sensor::genicam::payload::{
    decode, read_chunk_field, select_parts, split_chunks, ChunkField, Endianness, PartView,
    PixelFormat,
};
use crate::devices::sensor::genicam::profile::FrameOrder;
use aravis::prelude::*;
use aravis::{Buffer, BufferPayloadType, BufferStatus};
use nalgebra::Vector2;

/// A buffer that is a measurement: its counter, device time and profiles (rows).
pub(super) struct Accepted {
    pub(super) frame_counter: u64,
    pub(super) timestamp_us: u64,
    pub(super) rows: Vec<Vec<Option<Vector2<f64>>>>,
}

pub(super) enum Verdict {
    Accept(Accepted),
    Rejected(String),
    Stale,
    Repeated,
}

impl Worker {
    /// Give back every buffer that arrived before this call: none of them is new.
    pub(super) fn drain(&mut self) {
        let Some(open) = &self.open else { return };
        let mut stale = 0;
        while let Some(buffer) = open.stream.try_pop_buffer() {
            open.stream.push_buffer(buffer);
            stale += 1;
        }
        self.stat(|s| s.stale_replies += stale);
    }

    pub(super) fn judge(&mut self, buffer: &Buffer, not_before_ns: u64) -> Verdict {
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
}
