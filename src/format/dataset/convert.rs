//! The dataset file's edge form to the core's units and back: degrees to radians for the
//! joints, placements numbered in order of first appearance, the jig's strings, the five
//! points (poses stay `trans-rz-ry-rx`, mm and degrees, as [`Pose6`]).

use super::edge::{
    DatasetFile, JigFile, JigStringsFile, PointsFile, RobotFile, SampleExtras, SampleFile,
    StringEnds, Xyz, Yz,
};
use super::{Dataset, DatasetError, DatasetExtras, FORMAT_TAG};
use crate::core::data::{CalibrationData, Sample};
use crate::core::jig::{FivePoints, Jig, JigError, JigString, StringId};
use crate::core::pose::{Pose6, POSE_CONVENTION};
use crate::core::robot::{DhJoint, DhJointDeg, RobotModel};
use nalgebra::{Point3, Vector2};
use std::collections::HashMap;

impl DatasetFile {
    /// Validates the file and converts it to core units.
    pub fn into_dataset(self) -> Result<Dataset, DatasetError> {
        self.validate()?;
        let robot_nominal = RobotModel {
            convention: self.robot.convention,
            joints: self
                .robot
                .joints
                .iter()
                .map(|j| DhJoint::from(*j))
                .collect(),
        };
        let jig = self.jig.to_jig()?;
        let mut placements: Vec<String> = Vec::new();
        let mut placement_index: HashMap<String, usize> = HashMap::new();
        let mut samples = Vec::with_capacity(self.samples.len());
        let mut extras = Vec::with_capacity(self.samples.len());
        for s in self.samples {
            extras.push(s.extras());
            let placement = *placement_index
                .entry(s.placement.clone())
                .or_insert_with(|| {
                    placements.push(s.placement.clone());
                    placements.len() - 1
                });
            samples.push(Sample {
                id: s.id,
                placement,
                joints_rad: s.joints.iter().map(|q| q.to_radians()).collect(),
                points: s.points.to_five_points(),
            });
        }
        Ok(Dataset {
            data: CalibrationData {
                robot_nominal,
                jig,
                t_flange_sensor_nominal: self.sensor_nominal.to_params(),
                placements,
                samples,
            },
            extras: DatasetExtras {
                noise: self.noise,
                priors: self.priors,
                samples: extras,
            },
        })
    }

    /// The file form of a dataset (mm, degrees). Does not validate; see
    /// [`Dataset::to_json_string`].
    pub fn from_dataset(d: &Dataset) -> Self {
        let data = &d.data;
        let samples = data
            .samples
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let extras = d.extras.samples.get(i).cloned().unwrap_or_default();
                let placement = data
                    .placements
                    .get(s.placement)
                    .cloned()
                    .unwrap_or_else(|| format!("#{}", s.placement));
                SampleFile::from_sample(s, placement, extras)
            })
            .collect();
        DatasetFile {
            format: FORMAT_TAG.to_string(),
            pose_convention: Some(POSE_CONVENTION.to_string()),
            robot: RobotFile {
                convention: data.robot_nominal.convention,
                joints: data
                    .robot_nominal
                    .joints
                    .iter()
                    .map(|j| DhJointDeg::from(*j))
                    .collect(),
            },
            jig: JigFile::from_jig(&data.jig),
            sensor_nominal: Pose6::from_params(&data.t_flange_sensor_nominal),
            noise: d.extras.noise,
            priors: d.extras.priors.clone(),
            samples,
        }
    }
}

impl SampleFile {
    /// The file form of one sample (joints in degrees), its placement named.
    pub fn from_sample(s: &Sample, placement: String, extras: SampleExtras) -> Self {
        SampleFile {
            id: s.id.clone(),
            placement,
            joints: s.joints_rad.iter().map(|q| q.to_degrees()).collect(),
            points: PointsFile::from_five_points(&s.points),
            timestamp: extras.timestamp,
            sensor_frame: extras.sensor_frame,
            sensor_temperatures: extras.sensor_temperatures,
            flange_pose_reported: extras.flange_pose_reported,
            raw_profile: extras.raw_profile,
        }
    }
}

impl JigFile {
    /// The core jig: the ideal prism, or the measured strings when given.
    pub fn to_jig(&self) -> Result<Jig, DatasetError> {
        self.core_jig().map_err(|e| match e {
            JigError::BadSide(_) => DatasetError::field("jig.side", e.to_string()),
            JigError::BadHeight(_) => DatasetError::field("jig.height", e.to_string()),
            JigError::BadString(id) => {
                DatasetError::field(format!("jig.strings.{}", id.key()), e.to_string())
            }
        })
    }

    /// [`JigFile::to_jig`] with the core's error, for a reader that names fields its own way
    /// (the daemon configuration's `[jig]` is this type too).
    pub fn core_jig(&self) -> Result<Jig, JigError> {
        match &self.strings {
            None => Jig::ideal(self.side, self.height),
            Some(s) => {
                let strings = s.as_array().map(|ends| JigString {
                    from_jig: Point3::from(ends.0[0].0),
                    to_jig: Point3::from(ends.0[1].0),
                });
                Jig::measured(self.side, self.height, strings)
            }
        }
    }

    /// Writes only `side` and `height` for an ideal jig, the strings as well otherwise.
    pub fn from_jig(jig: &Jig) -> Self {
        let ideal = Jig::ideal(jig.side_mm, jig.height_mm).ok();
        let strings = if ideal.as_ref() == Some(jig) {
            None
        } else {
            let ends = |id: StringId| {
                let s = jig.string(id);
                StringEnds([
                    Xyz([s.from_jig.x, s.from_jig.y, s.from_jig.z]),
                    Xyz([s.to_jig.x, s.to_jig.y, s.to_jig.z]),
                ])
            };
            Some(JigStringsFile {
                a: ends(StringId::A),
                bp: ends(StringId::Bp),
                b: ends(StringId::B),
                cp: ends(StringId::Cp),
                c: ends(StringId::C),
            })
        };
        JigFile {
            side: jig.side_mm,
            height: jig.height_mm,
            strings,
        }
    }
}

impl JigStringsFile {
    /// By [`StringId::index`].
    pub fn as_array(&self) -> [StringEnds; 5] {
        [self.a, self.bp, self.b, self.cp, self.c]
    }
}

impl PointsFile {
    /// By [`StringId::index`].
    pub fn as_array(&self) -> [Yz; 5] {
        [self.a, self.bp, self.b, self.cp, self.c]
    }

    pub fn to_five_points(&self) -> FivePoints {
        self.as_array().map(|p| Vector2::new(p.0[0], p.0[1]))
    }

    pub fn from_five_points(p: &FivePoints) -> Self {
        let yz = |id: StringId| {
            let v = p[id.index()];
            Yz([v.x, v.y])
        };
        PointsFile {
            a: yz(StringId::A),
            bp: yz(StringId::Bp),
            b: yz(StringId::B),
            cp: yz(StringId::Cp),
            c: yz(StringId::C),
        }
    }
}
