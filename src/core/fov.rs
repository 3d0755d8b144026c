//! The sensor's field of view: which sheet crossings a real line profiler can measure.
//!
//! Shared by the simulator (which poses produce data), the planner (which candidate poses to
//! keep) and the daemon's preflight (does the taught pose see the jig).

use super::jig::{Crossing, StringId};
use serde::{Deserialize, Serialize};

/// Where in its laser sheet the sensor measures, and how steeply it must meet a string.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFov {
    /// Half the width of the measuring range across the sheet (`|y| <=`), mm.
    pub y_half_width_mm: f64,
    /// Nearest measurable depth (stand-off), mm.
    pub z_min_mm: f64,
    /// Farthest measurable depth, mm.
    pub z_max_mm: f64,
    /// Smallest sine of the angle between a string and the sheet (1 = perpendicular); a string
    /// met at a grazing angle smears into a long streak that no profiler resolves.
    pub min_incidence_sin: f64,
    /// Margin kept from each end of every string, as a fraction of its length, so that the
    /// plates holding the strings are never what the sheet hits.
    pub string_end_margin: f64,
}

impl Default for SensorFov {
    /// A TriCam-class profiler: about 150 mm wide, 100-350 mm stand-off.
    fn default() -> Self {
        SensorFov {
            y_half_width_mm: 75.0,
            z_min_mm: 100.0,
            z_max_mm: 350.0,
            min_incidence_sin: 0.5,
            string_end_margin: 0.08,
        }
    }
}

/// Why a view of the jig is not measurable.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ViewProblem {
    #[error("the sheet does not meet string {0}")]
    Parallel(StringId),
    #[error("string {string} is met at {fraction:.2} of its length, outside the usable part")]
    OffString { string: StringId, fraction: f64 },
    #[error("string {string} is met at y = {y_mm:.1} mm, outside the field of view")]
    OutsideWidth { string: StringId, y_mm: f64 },
    #[error("string {string} is met at depth {z_mm:.1} mm, outside the stand-off range")]
    OutsideDepth { string: StringId, z_mm: f64 },
    #[error("string {string} is met at too grazing an angle (sin = {incidence_sin:.2})")]
    Grazing {
        string: StringId,
        incidence_sin: f64,
    },
    #[error("the field of view is not valid: {0}")]
    BadFov(&'static str),
}

impl SensorFov {
    /// Checks the field of view itself (used when it comes from a file).
    pub fn validate(&self) -> Result<(), ViewProblem> {
        let finite = [
            self.y_half_width_mm,
            self.z_min_mm,
            self.z_max_mm,
            self.min_incidence_sin,
            self.string_end_margin,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            return Err(ViewProblem::BadFov("all figures must be finite"));
        }
        if self.y_half_width_mm <= 0.0 || self.z_max_mm <= self.z_min_mm {
            return Err(ViewProblem::BadFov("empty measuring range"));
        }
        if !(0.0..1.0).contains(&self.min_incidence_sin)
            || !(0.0..0.5).contains(&self.string_end_margin)
        {
            return Err(ViewProblem::BadFov(
                "min_incidence_sin must be in [0, 1) and string_end_margin in [0, 0.5)",
            ));
        }
        Ok(())
    }

    /// Whether all five crossings are measurable.
    pub fn check(&self, crossings: &[Crossing; 5]) -> Result<(), ViewProblem> {
        for id in StringId::ALL {
            let c = &crossings[id.index()];
            let (y, z) = (c.yz_sensor.x, c.yz_sensor.y);
            if !(self.string_end_margin..=1.0 - self.string_end_margin).contains(&c.fraction) {
                return Err(ViewProblem::OffString {
                    string: id,
                    fraction: c.fraction,
                });
            }
            if y.abs() > self.y_half_width_mm {
                return Err(ViewProblem::OutsideWidth {
                    string: id,
                    y_mm: y,
                });
            }
            if !(self.z_min_mm..=self.z_max_mm).contains(&z) {
                return Err(ViewProblem::OutsideDepth {
                    string: id,
                    z_mm: z,
                });
            }
            if c.incidence_sin < self.min_incidence_sin {
                return Err(ViewProblem::Grazing {
                    string: id,
                    incidence_sin: c.incidence_sin,
                });
            }
        }
        Ok(())
    }
}
