//! Synthesize the profile a real line profiler would return for known string crossings.
//!
//! The sensor is modelled as columns at a fixed lateral pitch across its field of view, each
//! reporting the nearest surface along `z` (or nothing):
//! - a string is a circle of the string's radius around its crossing; a column inside the
//!   visible central part of its width sees the near surface `z_c − sqrt(r² − Δy²)` (the flanks
//!   are too oblique to return light). An oblique string's elliptical cut is drawn as a circle:
//!   the difference is a fraction of a tenth of a millimetre at the incidences the jig shows.
//! - where no string is hit, the optional background (a plane behind the jig) is seen;
//! - each return gets Gaussian depth noise; a return drops out with a fixed probability;
//!   returns outside the measuring range are invalid;
//! - finally a few spurious returns (dust, stray reflections) replace random columns.

use super::{Profile, MAX_PROFILE_POINTS};
use crate::core::jig::Crossing;
use crate::core::sim::gaussian;
use nalgebra::Vector2;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// What the synthetic profiler looks like. Lengths in mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProfileStyle {
    /// Lateral field of view: `y` of the first and of the last column.
    pub y_range_mm: [f64; 2],
    /// Lateral spacing of the columns (the sensor's lateral resolution).
    pub pitch_mm: f64,
    /// Measuring range: returns outside `[near, far]` depth are invalid.
    pub depth_range_mm: [f64; 2],
    pub string_diameter_mm: f64,
    /// The central fraction of a string's width that returns light.
    pub visible_width_fraction: f64,
    /// Standard deviation of the depth noise of each return.
    pub depth_noise_mm: f64,
    /// Probability that a return is lost.
    pub dropout_probability: f64,
    /// Number of spurious returns at random depth in random columns.
    pub spurious_points: usize,
    /// A plane behind the jig (back plate, wall), or `None` for an empty background.
    pub background: Option<Background>,
}

/// A background plane seen where no string is: depth `depth_at_y0_mm + slope · y`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Background {
    pub depth_at_y0_mm: f64,
    /// Depth change per mm along `y` (dimensionless).
    pub slope: f64,
}

impl Default for ProfileStyle {
    /// A profiler of the Gocator 2340 class: 150 mm wide at 0.075 mm pitch (2001 columns),
    /// 100..450 mm range, 0.03 mm depth noise; a 0.5 mm string; a wall at 400 mm, behind
    /// every string the default [`crate::core::fov::SensorFov`] calls measurable (<= 350 mm).
    fn default() -> Self {
        ProfileStyle {
            y_range_mm: [-75.0, 75.0],
            pitch_mm: 0.075,
            depth_range_mm: [100.0, 450.0],
            string_diameter_mm: 0.5,
            visible_width_fraction: 0.8,
            depth_noise_mm: 0.03,
            dropout_probability: 0.02,
            spurious_points: 3,
            background: Some(Background {
                depth_at_y0_mm: 400.0,
                slope: 0.05,
            }),
        }
    }
}

/// A style that cannot be rendered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StyleError {
    #[error("profile style: {0}")]
    Invalid(&'static str),
    #[error("profile style: {columns} columns across the field of view, at most {max} allowed")]
    TooManyColumns { columns: f64, max: usize },
}

impl ProfileStyle {
    /// Check every field; returns the number of columns.
    pub fn validate(&self) -> Result<usize, StyleError> {
        let [y0, y1] = self.y_range_mm;
        let [near, far] = self.depth_range_mm;
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let bad = |what| Err(StyleError::Invalid(what));
        if !(y0.is_finite() && y1.is_finite() && y0 <= y1) {
            return bad("y_range_mm must be two finite values, first <= last");
        }
        if !positive(self.pitch_mm) {
            return bad("pitch_mm must be positive");
        }
        if !(near.is_finite() && far.is_finite() && near < far) {
            return bad("depth_range_mm must be two finite depths, near < far");
        }
        if !positive(self.string_diameter_mm) {
            return bad("string_diameter_mm must be positive");
        }
        if !(self.visible_width_fraction > 0.0 && self.visible_width_fraction <= 1.0) {
            return bad("visible_width_fraction must be in (0, 1]");
        }
        if !(self.depth_noise_mm.is_finite() && self.depth_noise_mm >= 0.0) {
            return bad("depth_noise_mm must be zero or positive");
        }
        if !(0.0..=1.0).contains(&self.dropout_probability) {
            return bad("dropout_probability must be in [0, 1]");
        }
        if self.spurious_points > MAX_PROFILE_POINTS {
            return bad("spurious_points must not exceed the largest profile");
        }
        if let Some(b) = self.background {
            if !(b.depth_at_y0_mm.is_finite() && b.slope.is_finite()) {
                return bad("background depth and slope must be finite");
            }
        }
        let columns = ((y1 - y0) / self.pitch_mm).floor() + 1.0;
        if columns.is_nan() || columns > MAX_PROFILE_POINTS as f64 {
            return Err(StyleError::TooManyColumns {
                columns,
                max: MAX_PROFILE_POINTS,
            });
        }
        Ok(columns as usize)
    }
}

/// The profile a sensor would return for the five crossings (frame counter and timestamp 0:
/// the sensor sets them).
pub fn render_profile<R: Rng + ?Sized>(
    crossings: &[Crossing; 5],
    style: &ProfileStyle,
    rng: &mut R,
) -> Result<Profile, StyleError> {
    render_strings(&crossings.map(|c| c.yz_sensor), style, rng)
}

/// The profile for strings crossing the sheet at `centres_sensor` (`(y, z)` in `{P}`, mm): any
/// number of them, so a test can leave a string out or add one.
pub fn render_strings<R: Rng + ?Sized>(
    centres_sensor: &[Vector2<f64>],
    style: &ProfileStyle,
    rng: &mut R,
) -> Result<Profile, StyleError> {
    let columns = style.validate()?;
    let [y0, _] = style.y_range_mm;
    let [near, far] = style.depth_range_mm;
    let radius = style.string_diameter_mm / 2.0;
    let half_visible = radius * style.visible_width_fraction;
    let mut points = Vec::with_capacity(columns);
    for k in 0..columns {
        let y = y0 + k as f64 * style.pitch_mm;
        let string_hit = centres_sensor
            .iter()
            .filter(|c| (y - c.x).abs() <= half_visible)
            .map(|c| c.y - (radius * radius - (y - c.x).powi(2)).max(0.0).sqrt())
            .fold(None, |nearest: Option<f64>, z| {
                Some(nearest.map_or(z, |n| n.min(z)))
            });
        let surface = string_hit.or(style.background.map(|b| b.depth_at_y0_mm + b.slope * y));
        let point = surface
            .filter(|_| !rng.random_bool(style.dropout_probability))
            .map(|z| z + style.depth_noise_mm * gaussian(rng))
            .filter(|z| (near..=far).contains(z))
            .map(|z| Vector2::new(y, z));
        points.push(point);
    }
    for _ in 0..style.spurious_points {
        let k = rng.random_range(0..columns);
        let z = rng.random_range(near..far);
        points[k] = Some(Vector2::new(y0 + k as f64 * style.pitch_mm, z));
    }
    Ok(Profile {
        frame_counter: 0,
        timestamp_us: 0,
        points_sensor: points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::StdRng, SeedableRng};

    fn clean() -> ProfileStyle {
        ProfileStyle {
            depth_noise_mm: 0.0,
            dropout_probability: 0.0,
            spurious_points: 0,
            background: None,
            ..ProfileStyle::default()
        }
    }

    #[test]
    fn clean_string_lies_on_its_near_surface() {
        let style = clean();
        let centre = Vector2::new(1.23, 250.0);
        let mut rng = StdRng::seed_from_u64(1);
        let p = render_strings(&[centre], &style, &mut rng).unwrap();
        assert_eq!(p.points_sensor.len(), 2001);
        let hits: Vec<Vector2<f64>> = p.points_sensor.iter().flatten().copied().collect();
        // 0.4 mm visible width at 0.075 mm pitch: 5 or 6 columns.
        assert!((5..=6).contains(&hits.len()), "{}", hits.len());
        for h in &hits {
            let r = (h - centre).norm();
            assert!((r - 0.25).abs() < 1e-9 && h.y < centre.y, "{h:?}");
        }
    }

    #[test]
    fn background_noise_dropouts_and_spurious_points_appear() {
        let style = ProfileStyle::default();
        let mut rng = StdRng::seed_from_u64(2);
        let p = render_strings(&[Vector2::new(0.0, 250.0)], &style, &mut rng).unwrap();
        let valid = p.valid_points();
        // About 2 % dropouts out of 2001 columns, all of them on the wall or the string.
        assert!((1900..2001).contains(&valid), "{valid}");
        let far = p
            .points_sensor
            .iter()
            .flatten()
            .filter(|q| q.y > 390.0)
            .count();
        assert!(far > 1800, "{far}");
        let wall_residual: f64 = p
            .points_sensor
            .iter()
            .flatten()
            .filter(|q| (q.y - (400.0 + 0.05 * q.x)).abs() < 1.0)
            .map(|q| (q.y - (400.0 + 0.05 * q.x)).powi(2))
            .sum::<f64>();
        let rms = (wall_residual / far as f64).sqrt();
        assert!((rms - 0.03).abs() < 0.005, "{rms}");
    }

    #[test]
    fn bad_styles_are_refused_before_allocating() {
        let mut rng = StdRng::seed_from_u64(3);
        let huge = ProfileStyle {
            pitch_mm: 1e-9,
            ..ProfileStyle::default()
        };
        assert!(matches!(
            render_strings(&[], &huge, &mut rng),
            Err(StyleError::TooManyColumns { .. })
        ));
        for bad in [
            ProfileStyle {
                dropout_probability: 1.5,
                ..ProfileStyle::default()
            },
            ProfileStyle {
                depth_range_mm: [5.0, f64::NAN],
                ..ProfileStyle::default()
            },
            ProfileStyle {
                y_range_mm: [10.0, -10.0],
                ..ProfileStyle::default()
            },
        ] {
            assert!(matches!(
                render_strings(&[], &bad, &mut rng),
                Err(StyleError::Invalid(_))
            ));
        }
    }

    #[test]
    fn style_has_serde_defaults_and_refuses_unknown_fields() {
        let s: ProfileStyle =
            toml::from_str("pitch_mm = 0.1\nbackground = { depth_at_y0_mm = 300.0, slope = 0.0 }")
                .unwrap();
        assert_eq!(s.pitch_mm, 0.1);
        assert_eq!(s.string_diameter_mm, 0.5);
        assert!(toml::from_str::<ProfileStyle>("pitch = 0.1").is_err());
    }
}
