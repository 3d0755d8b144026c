//! The dataset file as serde sees it (mm, degrees; poses `trans-rz-ry-rx`, `Trans(x, y, z) ·
//! Rz(rz) · Ry(ry) · Rx(rx)`): `deny_unknown_fields` everywhere so typos surface, and a
//! visitor for the fixed-length arrays (`[y, z]`, `[x, y, z]`) that names what it expected.

use super::PriorOptions;
use crate::core::pose::Pose6;
use crate::core::robot::{DhConvention, DhJointDeg};
use serde::de::{self, Deserializer, Expected, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The whole file, as written (mm, degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetFile {
    /// Always [`FORMAT_TAG`].
    pub format: String,
    /// Always written as [`POSE_CONVENTION`]; optional when read, but if present must equal it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_convention: Option<String>,
    pub robot: RobotFile,
    pub jig: JigFile,
    /// Nominal `t_flange_sensor` (the design values), the estimators' starting point.
    pub sensor_nominal: Pose6,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseFigures>,
    /// The priors a MAP identification weights the kinematic parameters (and the jig's holes)
    /// with, stored so a replay uses the same ones: degrees for angles, mm for lengths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub priors: Option<PriorOptions>,
    pub samples: Vec<SampleFile>,
}

/// The nominal robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotFile {
    pub convention: DhConvention,
    pub joints: Vec<DhJointDeg>,
}

/// The jig: the nominal prism, and optionally its measured strings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JigFile {
    /// Side `a` of the nominal triangle, mm.
    pub side: f64,
    /// Height `h` of the nominal prism, mm.
    pub height: f64,
    /// Measured string end points in `{J}`; absent means the ideal prism.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strings: Option<JigStringsFile>,
}

/// The five strings' end points, each `[from, to]` in `{J}`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JigStringsFile {
    #[serde(rename = "A")]
    pub a: StringEnds,
    #[serde(rename = "Bp")]
    pub bp: StringEnds,
    #[serde(rename = "B")]
    pub b: StringEnds,
    #[serde(rename = "Cp")]
    pub cp: StringEnds,
    #[serde(rename = "C")]
    pub c: StringEnds,
}

/// The estimator's noise figures, stored so a replay uses the same weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseFigures {
    /// Standard deviation of each sensor coordinate (`y` and `z`), mm.
    pub sensor_sigma_mm: f64,
    /// Standard deviation of each joint reading, degrees.
    pub joint_sigma_deg: f64,
}

/// One sample as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleFile {
    pub id: String,
    /// Name of the jig placement this sample belongs to.
    pub placement: String,
    /// Joint readings, degrees.
    pub joints: Vec<f64>,
    pub points: PointsFile,
    /// When the profile was taken: Unix time in seconds (UTC, fractions allowed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timestamp: Option<f64>,
    /// The sensor's frame counter for the profile.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_frame: Option<u64>,
    /// The temperatures the sensor reported with (or just before) the profile, °C; absent
    /// when the sensor reports none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_temperatures: Option<SensorTemperaturesFile>,
    /// The flange pose the controller reported, `t_base_flange` (mm, degrees).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flange_pose_reported: Option<Pose6>,
    /// The whole profile, `(y, z)` per point, `null` for points the sensor marked invalid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw_profile: Option<Vec<Option<Yz>>>,
}

impl SampleFile {
    /// The optional fields, as kept beside the core sample.
    pub fn extras(&self) -> SampleExtras {
        SampleExtras {
            timestamp: self.timestamp,
            sensor_frame: self.sensor_frame,
            sensor_temperatures: self.sensor_temperatures,
            flange_pose_reported: self.flange_pose_reported,
            raw_profile: self.raw_profile.clone(),
        }
    }
}

/// A sensor's temperatures, °C (the Gocator's health channel reports both; each is absent when
/// the sensor does not report it).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorTemperaturesFile {
    /// The sensor body / electronics.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub internal_c: Option<f64>,
    /// The laser (projector) module.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub laser_c: Option<f64>,
}

/// The five crossings `(y, z)` in `{P}`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointsFile {
    #[serde(rename = "A")]
    pub a: Yz,
    #[serde(rename = "Bp")]
    pub bp: Yz,
    #[serde(rename = "B")]
    pub b: Yz,
    #[serde(rename = "Cp")]
    pub cp: Yz,
    #[serde(rename = "C")]
    pub c: Yz,
}

/// Optional per-sample fields the estimators do not need but a replay or an audit may
/// (the same fields as in [`SampleFile`], same units).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SampleExtras {
    /// Unix time in seconds (UTC).
    pub timestamp: Option<f64>,
    pub sensor_frame: Option<u64>,
    /// The sensor's temperatures around the profile, °C.
    pub sensor_temperatures: Option<SensorTemperaturesFile>,
    /// `t_base_flange` as the controller reported it (mm, degrees).
    pub flange_pose_reported: Option<Pose6>,
    /// `(y, z)` per profile point, `None` for invalid points.
    pub raw_profile: Option<Vec<Option<Yz>>>,
}

/// A sheet point `[y, z]`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Yz(pub [f64; 2]);

/// A point `[x, y, z]`, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Xyz(pub [f64; 3]);

/// One string's ends `[[x, y, z], [x, y, z]]` (from, to), mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct StringEnds(pub [Xyz; 2]);

/// Reads exactly `N` elements, refusing fewer or more with `expected` in the message.
fn visit_exact<'de, A, T, const N: usize>(
    mut seq: A,
    expected: &dyn Expected,
) -> Result<[T; N], A::Error>
where
    A: SeqAccess<'de>,
    T: Deserialize<'de> + Copy + Default,
{
    let mut out = [T::default(); N];
    for (i, slot) in out.iter_mut().enumerate() {
        *slot = seq
            .next_element()?
            .ok_or_else(|| de::Error::invalid_length(i, expected))?;
    }
    if seq.next_element::<de::IgnoredAny>()?.is_some() {
        return Err(de::Error::invalid_length(N + 1, expected));
    }
    Ok(out)
}

macro_rules! fixed_seq_deserialize {
    ($ty:ident, $elem:ty, $n:literal, $expecting:literal) => {
        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                struct V;
                impl<'de> Visitor<'de> for V {
                    type Value = $ty;
                    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                        f.write_str($expecting)
                    }
                    fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<$ty, A::Error> {
                        visit_exact::<A, $elem, $n>(seq, &self).map($ty)
                    }
                }
                d.deserialize_seq(V)
            }
        }
    };
}

fixed_seq_deserialize!(Yz, f64, 2, "[y, z]");
fixed_seq_deserialize!(Xyz, f64, 3, "[x, y, z]");
fixed_seq_deserialize!(
    StringEnds,
    Xyz,
    2,
    "[[x, y, z], [x, y, z]] (from end, to end)"
);

impl Default for Xyz {
    fn default() -> Self {
        Xyz([0.0; 3])
    }
}
