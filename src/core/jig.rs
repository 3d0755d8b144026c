//! The calibration jig: a triangular prism strung with five fine strings, and the crossing of
//! the laser sheet with them.
//!
//! Frame `{J}` (geometry.md, "The jig"): origin at the bottom of the front string A, `x_J` up
//! the pillar, the triangle in the `y-z` plane with `z_J` pointing away from the viewer.
//!
//! | string | from (bottom end) | to (top end) |
//! |---|---|---|
//! | A  | (0, 0, 0)          | (h, 0, 0) |
//! | B  | (0, -a/2, √3/2·a)  | (h, -a/2, √3/2·a) |
//! | C  | (0, a/2, √3/2·a)   | (h, a/2, √3/2·a) |
//! | B' | top of A (h, 0, 0) | bottom of B |
//! | C' | bottom of A        | top of C |

use super::pose::Iso3;
use nalgebra::{Point3, Vector2, Vector3};
use std::fmt;

/// The five strings, in the order files list them (`A`, `Bp`, `B`, `Cp`, `C`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StringId {
    A = 0,
    Bp = 1,
    B = 2,
    Cp = 3,
    C = 4,
}

impl StringId {
    pub const ALL: [StringId; 5] = [
        StringId::A,
        StringId::Bp,
        StringId::B,
        StringId::Cp,
        StringId::C,
    ];

    /// The order in which the laser line meets the strings, seen from the front
    /// (`B, B', A, C', C`); a profile shows this order or its mirror.
    pub const ALONG_LINE: [StringId; 5] = [
        StringId::B,
        StringId::Bp,
        StringId::A,
        StringId::Cp,
        StringId::C,
    ];

    /// The key used in files (`A`, `Bp`, `B`, `Cp`, `C`).
    pub fn key(self) -> &'static str {
        match self {
            StringId::A => "A",
            StringId::Bp => "Bp",
            StringId::B => "B",
            StringId::Cp => "Cp",
            StringId::C => "C",
        }
    }

    pub fn from_key(s: &str) -> Option<Self> {
        StringId::ALL.into_iter().find(|id| id.key() == s)
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for StringId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            StringId::A => "A",
            StringId::Bp => "B'",
            StringId::B => "B",
            StringId::Cp => "C'",
            StringId::C => "C",
        })
    }
}

/// One string as a segment in `{J}`, from its `from` end to its `to` end (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JigString {
    pub from_jig: Point3<f64>,
    pub to_jig: Point3<f64>,
}

/// Five `(y, z)` sheet points, one per string, indexed by [`StringId::index`] (mm, `{P}`).
pub type FivePoints = [Vector2<f64>; 5];

/// Where the laser sheet meets one string.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// The crossing in the sensor's sheet, `(y, z)` in `{P}`, mm.
    pub yz_sensor: Vector2<f64>,
    /// Position along the string: 0 at `from`, 1 at `to`. Outside `[0, 1]` the sheet meets the
    /// string's line beyond the real string.
    pub fraction: f64,
    /// Sine of the angle between the string and the sheet (1 = perpendicular). Near 0 the
    /// crossing is ill-defined.
    pub incidence_sin: f64,
}

/// The jig's geometry: the five strings in `{J}`, plus the nominal prism they approximate.
#[derive(Debug, Clone, PartialEq)]
pub struct Jig {
    /// Side `a` of the nominal triangle, mm (the pose-from-five-points needs it).
    pub side_mm: f64,
    /// Height `h` of the nominal prism, mm.
    pub height_mm: f64,
    /// The strings, indexed by [`StringId::index`].
    pub strings: [JigString; 5],
}

/// Errors in a jig description.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JigError {
    #[error("jig side must be a positive finite length in mm, got {0}")]
    BadSide(f64),
    #[error("jig height must be a positive finite length in mm, got {0}")]
    BadHeight(f64),
    #[error("string {0}: end points must be finite and at least 1 mm apart")]
    BadString(StringId),
}

impl Jig {
    /// The ideal prism of side `a` and height `h` (mm).
    pub fn ideal(side_mm: f64, height_mm: f64) -> Result<Self, JigError> {
        if !(side_mm.is_finite() && side_mm > 0.0) {
            return Err(JigError::BadSide(side_mm));
        }
        if !(height_mm.is_finite() && height_mm > 0.0) {
            return Err(JigError::BadHeight(height_mm));
        }
        let (a, h) = (side_mm, height_mm);
        let back = 3f64.sqrt() / 2.0 * a;
        let bottom_a = Point3::new(0.0, 0.0, 0.0);
        let top_a = Point3::new(h, 0.0, 0.0);
        let bottom_b = Point3::new(0.0, -a / 2.0, back);
        let top_b = Point3::new(h, -a / 2.0, back);
        let bottom_c = Point3::new(0.0, a / 2.0, back);
        let top_c = Point3::new(h, a / 2.0, back);
        let s = |from_jig, to_jig| JigString { from_jig, to_jig };
        Ok(Jig {
            side_mm,
            height_mm,
            strings: [
                s(bottom_a, top_a),
                s(top_a, bottom_b),
                s(bottom_b, top_b),
                s(bottom_a, top_c),
                s(bottom_c, top_c),
            ],
        })
    }

    /// A measured jig: the nominal prism size plus the ten measured string end points in `{J}`.
    pub fn measured(
        side_mm: f64,
        height_mm: f64,
        strings: [JigString; 5],
    ) -> Result<Self, JigError> {
        let mut jig = Jig::ideal(side_mm, height_mm)?;
        for id in StringId::ALL {
            let s = &strings[id.index()];
            let ok = s
                .from_jig
                .iter()
                .chain(s.to_jig.iter())
                .all(|v| v.is_finite())
                && (s.to_jig - s.from_jig).norm() >= 1.0;
            if !ok {
                return Err(JigError::BadString(id));
            }
        }
        jig.strings = strings;
        Ok(jig)
    }

    pub fn string(&self, id: StringId) -> &JigString {
        &self.strings[id.index()]
    }

    /// Where the sheet `x_P = 0` of a sensor at `t_sensor_jig` meets string `id`, or `None`
    /// when the string is parallel to the sheet.
    pub fn crossing(&self, t_sensor_jig: &Iso3, id: StringId) -> Option<Crossing> {
        let s = self.string(id);
        crossing_of_segment(&(t_sensor_jig * s.from_jig), &(t_sensor_jig * s.to_jig))
    }

    /// All five crossings, or the first string the sheet does not meet at all.
    pub fn crossings(&self, t_sensor_jig: &Iso3) -> Result<[Crossing; 5], StringId> {
        let mut out = [Crossing {
            yz_sensor: Vector2::zeros(),
            fraction: 0.0,
            incidence_sin: 0.0,
        }; 5];
        for id in StringId::ALL {
            out[id.index()] = self.crossing(t_sensor_jig, id).ok_or(id)?;
        }
        Ok(out)
    }
}

/// Crossing of the plane `x = 0` with the line through `from` and `to` (both in `{P}`).
pub fn crossing_of_segment(from: &Point3<f64>, to: &Point3<f64>) -> Option<Crossing> {
    let dir: Vector3<f64> = to - from;
    let len = dir.norm();
    // A string within ~0.06° of the sheet has no usable crossing.
    if len == 0.0 || dir.x.abs() < 1e-9 * len.max(1.0) * 1e3 {
        return None;
    }
    let fraction = -from.x / dir.x;
    let p = from + dir * fraction;
    Some(Crossing {
        yz_sensor: Vector2::new(p.y, p.z),
        fraction,
        incidence_sin: dir.x.abs() / len,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::Pose6;

    #[test]
    fn ideal_jig_matches_geometry_md() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        let bp = jig.string(StringId::Bp);
        assert_eq!(bp.from_jig, jig.string(StringId::A).to_jig);
        assert_eq!(bp.to_jig, jig.string(StringId::B).from_jig);
        let cp = jig.string(StringId::Cp);
        assert_eq!(cp.from_jig, jig.string(StringId::A).from_jig);
        assert_eq!(cp.to_jig, jig.string(StringId::C).to_jig);
        // B and C sit a apart, both √3/2·a behind A.
        let b = jig.string(StringId::B).from_jig;
        let c = jig.string(StringId::C).from_jig;
        assert!(((c - b).norm() - 60.0).abs() < 1e-12);
        assert!((b.coords.norm() - 60.0).abs() < 1e-12);
        assert!(Jig::ideal(0.0, 80.0).is_err());
        assert!(Jig::ideal(60.0, f64::NAN).is_err());
    }

    #[test]
    fn sheet_across_the_middle_meets_strings_in_line_order() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        // Sheet perpendicular to the strings at mid height, jig 200 mm in front of the sensor.
        let t_sensor_jig = Pose6 {
            x: -40.0,
            y: 0.0,
            z: 200.0,
            rx: 0.0,
            ry: 0.0,
            rz: 0.0,
        }
        .to_isometry();
        let c = jig.crossings(&t_sensor_jig).unwrap();
        let ys: Vec<f64> = StringId::ALONG_LINE
            .iter()
            .map(|id| c[id.index()].yz_sensor.x)
            .collect();
        assert!(ys.windows(2).all(|w| w[0] < w[1]), "{ys:?}");
        assert!((c[StringId::A.index()].fraction - 0.5).abs() < 1e-12);
        assert!((c[StringId::A.index()].yz_sensor - Vector2::new(0.0, 200.0)).norm() < 1e-12);
        // The diagonals are met half way too, at half the side from A.
        assert!((c[StringId::Bp.index()].yz_sensor.x + 15.0).abs() < 1e-12);
    }

    #[test]
    fn parallel_string_has_no_crossing() {
        let from = Point3::new(5.0, 0.0, 0.0);
        let to = Point3::new(5.0, 10.0, 0.0);
        assert!(crossing_of_segment(&from, &to).is_none());
    }
}
