//! Laser line profiles and the five string points in them.
//!
//! A line profiler reports one depth per lateral position along its laser line: points `(y, z)`
//! in the sheet `x_P = 0` of the sensor frame `{P}` (mm, `z` the depth away from the sensor),
//! some of them invalid (no return). Seen through the jig, the fine strings show up as five short
//! clusters of valid points in front of an empty or distant background.
//!
//! - [`extract_five_points`] finds those clusters, takes a robust centre for each and labels
//!   them `B, B', A, C', C` from their order along `y`.
//! - [`label_reported_points`] does the checks and the labelling for a sensor (or vendor bridge)
//!   that reports the five points itself, as the seed's Perceptron did.
//! - [`render_profile`] synthesizes what a real profiler would return for known crossings: the
//!   mock sensor and the tests use it.
//!
//! Everything here is pure: no I/O, no clock; randomness comes from the caller's rng.

mod extract;
mod render;

pub use extract::{
    extract_five_points, label_reported_points, Cluster, ClusterKind, Extraction, ExtractionError,
    ExtractionQuality, ExtractionSettings, LineEnd, LineOrientation,
};
pub use render::{render_profile, render_strings, Background, ProfileStyle, StyleError};

use nalgebra::Vector2;

/// The largest number of points a profile may hold. Real profilers report at most a few
/// thousand points per line; the wire format and the renderer refuse more than this, so no
/// input can make us allocate without bound.
pub const MAX_PROFILE_POINTS: usize = 16_384;

/// One laser line profile as the sensor reported it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Profile {
    /// The sensor's acquisition counter: increases by at least one per acquired frame, so a
    /// repeated counter is a repeated (not new) measurement.
    pub frame_counter: u64,
    /// The sensor's own clock at acquisition, microseconds since an arbitrary epoch.
    pub timestamp_us: u64,
    /// The points `(y, z)` in the sheet of `{P}`, mm, in the sensor's column order; `None`
    /// where the sensor saw no return.
    pub points_sensor: Vec<Option<Vector2<f64>>>,
}

impl Profile {
    /// Number of valid (present and finite) points.
    pub fn valid_points(&self) -> usize {
        self.points_sensor
            .iter()
            .flatten()
            .filter(|p| p.x.is_finite() && p.y.is_finite())
            .count()
    }
}

/// The string points a five-point sensor reported, unlabelled (it cannot know which end of the
/// line is `B`), in any order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportedPoints {
    /// The sensor's acquisition counter (see [`Profile::frame_counter`]).
    pub frame_counter: u64,
    /// The sensor's clock at acquisition, microseconds.
    pub timestamp_us: u64,
    /// The points `(y, z)` in the sheet of `{P}`, mm: up to five, fewer when the sensor
    /// did not find every string.
    pub points_sensor: Vec<Vector2<f64>>,
}
