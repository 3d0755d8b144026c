//! The messages of `protocol/sensor.md` as values: a trigger, a profile, five points, a ping
//! and its pong, with the conversion between millimetres and the frame's counts. How they are
//! framed on the wire (header, body layout, CRC, resynchronisation) is [`super::codec`]'s.

use crate::core::profile::{Profile, ReportedPoints};
use nalgebra::Vector2;

/// The coordinate value that marks an invalid point.
pub const INVALID: i32 = i32::MIN;
/// The largest unit a frame may declare (1 mm per count).
pub const MAX_UNIT_NM: u32 = 1_000_000;

/// What a trigger asks the sensor to answer with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyKind {
    /// The whole profile ([`Message::Profile`]).
    Profile = 0,
    /// The five string points the sensor found itself ([`Message::FivePoints`]).
    FivePoints = 1,
}

/// One point on the wire: `(y, z)` in counts of the frame's unit, `None` for invalid (sent as
/// `i32::MIN` in both coordinates; a point with either coordinate `i32::MIN` is invalid).
pub type WirePoint = Option<[i32; 2]>;

/// A profile as it travels.
#[derive(Debug, Clone, PartialEq)]
pub struct WireProfile {
    /// The trigger this answers.
    pub trigger_id: u32,
    pub frame_counter: u64,
    pub timestamp_us: u64,
    /// Size of one count, nanometres (1000: counts are micrometres).
    pub unit_nm: u32,
    pub points: Vec<WirePoint>,
}

/// Five string points as they travel, in increasing `y`, unfound ones invalid and last.
#[derive(Debug, Clone, PartialEq)]
pub struct WireFivePoints {
    pub trigger_id: u32,
    pub frame_counter: u64,
    pub timestamp_us: u64,
    pub unit_nm: u32,
    pub points: [WirePoint; 5],
}

/// Every message of the protocol.
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// Host → sensor: acquire one new frame and answer with `reply`.
    Trigger { trigger_id: u32, reply: ReplyKind },
    /// Sensor → host: the answer to a profile trigger.
    Profile(WireProfile),
    /// Sensor → host: the answer to a five-points trigger.
    FivePoints(WireFivePoints),
    /// Host → sensor: are you there?
    Ping { nonce: u32 },
    /// Sensor → host: the answer to a ping, with the sensor's clock.
    Pong { nonce: u32, timestamp_us: u64 },
}

impl Message {
    /// A short name for logs and errors.
    pub fn name(&self) -> &'static str {
        match self {
            Message::Trigger { .. } => "trigger",
            Message::Profile(_) => "profile",
            Message::FivePoints(_) => "five-points",
            Message::Ping { .. } => "ping",
            Message::Pong { .. } => "pong",
        }
    }
}

/// Millimetres to counts of `unit_nm`; `None` when not finite or out of the `i32` range
/// (such a point is sent as invalid).
pub fn mm_to_counts(mm: f64, unit_nm: u32) -> Option<i32> {
    let counts = (mm * 1e6 / f64::from(unit_nm)).round();
    (counts.is_finite() && counts > f64::from(INVALID) && counts <= f64::from(i32::MAX))
        .then_some(counts as i32)
}

/// Counts of `unit_nm` to millimetres.
pub fn counts_to_mm(counts: i32, unit_nm: u32) -> f64 {
    f64::from(counts) * f64::from(unit_nm) * 1e-6
}

fn point_to_mm(p: &WirePoint, unit_nm: u32) -> Option<Vector2<f64>> {
    p.map(|[y, z]| Vector2::new(counts_to_mm(y, unit_nm), counts_to_mm(z, unit_nm)))
}

fn point_from_mm(p: &Option<Vector2<f64>>, unit_nm: u32) -> WirePoint {
    let p = (*p)?;
    Some([mm_to_counts(p.x, unit_nm)?, mm_to_counts(p.y, unit_nm)?])
}

impl WireProfile {
    /// The profile in millimetres.
    pub fn to_profile(&self) -> Profile {
        Profile {
            frame_counter: self.frame_counter,
            timestamp_us: self.timestamp_us,
            points_sensor: self
                .points
                .iter()
                .map(|p| point_to_mm(p, self.unit_nm))
                .collect(),
        }
    }

    /// `profile` in counts of `unit_nm`; points that do not fit become invalid.
    pub fn from_profile(trigger_id: u32, unit_nm: u32, profile: &Profile) -> Self {
        WireProfile {
            trigger_id,
            frame_counter: profile.frame_counter,
            timestamp_us: profile.timestamp_us,
            unit_nm,
            points: profile
                .points_sensor
                .iter()
                .map(|p| point_from_mm(p, unit_nm))
                .collect(),
        }
    }
}

impl WireFivePoints {
    /// The valid points in millimetres.
    pub fn to_reported(&self) -> ReportedPoints {
        ReportedPoints {
            frame_counter: self.frame_counter,
            timestamp_us: self.timestamp_us,
            points_sensor: self
                .points
                .iter()
                .filter_map(|p| point_to_mm(p, self.unit_nm))
                .collect(),
        }
    }

    /// Up to five points in counts of `unit_nm`, sorted by `y`, invalid slots last; points
    /// beyond the fifth or that do not fit are dropped.
    pub fn from_reported(trigger_id: u32, unit_nm: u32, reported: &ReportedPoints) -> Self {
        let mut valid: Vec<[i32; 2]> = reported
            .points_sensor
            .iter()
            .filter_map(|p| point_from_mm(&Some(*p), unit_nm))
            .collect();
        valid.sort_by_key(|p| p[0]);
        let mut points = [None; 5];
        for (slot, p) in points.iter_mut().zip(valid) {
            *slot = Some(p);
        }
        WireFivePoints {
            trigger_id,
            frame_counter: reported.frame_counter,
            timestamp_us: reported.timestamp_us,
            unit_nm,
            points,
        }
    }
}
