//! A simulated cell with known ground truth.
//!
//! The world every test, the `simulate` command and the mock devices run on: a true robot
//! (nominal DH plus configurable errors), a true SCP, a jig with manufacturing error placed in
//! the workspace, sensor noise on `(y, z)` and joint-reading noise. The default [`SimConfig`] is
//! the seed's experiment: three jig placements, seven poses each, only joints 4-6 moved, true
//! SCP = the seed's Table 1 calibrated values, nominal SCP = its design values.
//!
//! Joint values: the controller commands and reads *readings*; the true link angle is
//! `reading + theta_offset` of the true robot. The simulator moves the robot to an exact
//! reading (`joints_actual_rad`) and reports it with encoder noise.

use super::data::{CalibrationData, Sample};
use super::fov::{SensorFov, ViewProblem};
use super::jig::{Crossing, FivePoints, Jig, JigError, JigString, StringId};
use super::measurement::predict_all;
use super::pose::{Iso3, Pose6, PoseParams};
use super::robot::{DhConvention, DhJoint, DhJointDeg, RobotModel};
use nalgebra::Vector3;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// A standard normal deviate (Box-Muller), so the core needs no distribution crate.
pub fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1], keeps ln finite
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// One jig placement of the simulated campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementConfig {
    pub name: String,
    /// The taught pose for this placement (joint readings, degrees).
    pub taught_joints_deg: Vec<f64>,
    /// Where the jig sits as seen by the TRUE sensor at the taught pose (`t_sensor_jig`,
    /// trans-rz-ry-rx, mm/deg). The jig's pose in the base follows from the true robot.
    pub t_sensor_jig_at_taught: Pose6,
}

/// Everything that defines a simulated cell. Deserialised from the `[sim]` part of configs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Seed of every random draw (jig error, poses, noise).
    pub seed: u64,
    pub robot_convention: DhConvention,
    /// The nominal robot (what the controller believes), mm/deg.
    pub robot_nominal: Vec<DhJointDeg>,
    /// True robot = nominal + these errors, one entry per joint, mm/deg.
    pub robot_errors: Vec<DhJointDeg>,
    pub sensor_nominal: Pose6,
    pub sensor_true: Pose6,
    pub jig_side_mm: f64,
    pub jig_height_mm: f64,
    /// Standard deviation of each string end point's manufacturing error, mm per axis.
    pub jig_manufacturing_sigma_mm: f64,
    pub fov: SensorFov,
    /// Sensor noise, mm per coordinate.
    pub sensor_sigma_mm: f64,
    /// Joint-reading noise, degrees.
    pub joint_sigma_deg: f64,
    pub placements: Vec<PlacementConfig>,
    pub poses_per_placement: usize,
    /// Joints (1-based) moved around each taught pose.
    pub moved_joints: Vec<usize>,
    /// Half-range of the uniform move of each joint in `moved_joints`, degrees.
    pub move_range_deg: Vec<f64>,
}

impl Default for SimConfig {
    fn default() -> Self {
        let j = |theta_offset, d, a, alpha| DhJointDeg {
            theta_offset,
            d,
            a,
            alpha,
        };
        let zero = j(0.0, 0.0, 0.0, 0.0);
        let placement = |name: &str, q: [f64; 6], p: [f64; 6]| PlacementConfig {
            name: name.to_string(),
            taught_joints_deg: q.to_vec(),
            t_sensor_jig_at_taught: Pose6 {
                x: p[0],
                y: p[1],
                z: p[2],
                rx: p[3],
                ry: p[4],
                rz: p[5],
            },
        };
        SimConfig {
            seed: 1,
            robot_convention: DhConvention::StandardDh,
            // A 6-axis arm of the Hyundai 7602 AP's size class.
            robot_nominal: vec![
                j(0.0, 650.0, 200.0, -90.0),
                j(-90.0, 0.0, 770.0, 0.0),
                j(0.0, 0.0, 150.0, -90.0),
                j(0.0, 850.0, 0.0, 90.0),
                j(0.0, 0.0, 0.0, -90.0),
                j(0.0, 130.0, 0.0, 0.0),
            ],
            // Errors in the first three joints: realistic, and invisible to wrist-only motion.
            robot_errors: vec![
                j(0.05, 0.8, -0.5, 0.03),
                j(-0.04, 0.0, 0.6, -0.02),
                j(0.03, 0.0, 0.4, 0.02),
                zero,
                zero,
                zero,
            ],
            sensor_nominal: Pose6 {
                x: -17.0,
                y: -76.0,
                z: 117.0,
                rx: 0.0,
                ry: 0.0,
                rz: 20.0,
            },
            sensor_true: Pose6 {
                x: -16.8786,
                y: -75.5423,
                z: 116.5369,
                rx: -1.5241,
                ry: 1.5871,
                rz: 22.5287,
            },
            jig_side_mm: 60.0,
            jig_height_mm: 80.0,
            jig_manufacturing_sigma_mm: 0.03,
            fov: SensorFov::default(),
            sensor_sigma_mm: 0.05,
            joint_sigma_deg: 0.002,
            placements: vec![
                placement(
                    "A",
                    [-30.0, 10.0, -5.0, 0.0, -60.0, 0.0],
                    [-40.0, 0.0, 200.0, 3.0, 12.0, -8.0],
                ),
                placement(
                    "B",
                    [0.0, 20.0, 5.0, 10.0, -70.0, 30.0],
                    [-35.0, 5.0, 215.0, -4.0, -10.0, 10.0],
                ),
                placement(
                    "C",
                    [30.0, 0.0, 10.0, -15.0, -50.0, -20.0],
                    [-45.0, -5.0, 190.0, 5.0, 8.0, 15.0],
                ),
            ],
            poses_per_placement: 7,
            moved_joints: vec![4, 5, 6],
            move_range_deg: vec![6.0, 6.0, 20.0],
        }
    }
}

/// The world as it really is.
#[derive(Debug, Clone, PartialEq)]
pub struct CellTruth {
    pub robot: RobotModel,
    pub t_flange_sensor: PoseParams,
    pub jig: Jig,
    pub placements: Vec<PlacementTruth>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PlacementTruth {
    pub name: String,
    pub t_base_jig: Iso3,
    pub taught_joints_rad: Vec<f64>,
}

/// A simulated cell: the truth, what the cell believes (nominal), and how it measures.
#[derive(Debug, Clone)]
pub struct SimCell {
    pub config: SimConfig,
    pub truth: CellTruth,
    pub robot_nominal: RobotModel,
    pub t_flange_sensor_nominal: PoseParams,
    /// The jig as designed (what the dataset states).
    pub jig_nominal: Jig,
    pub fov: SensorFov,
}

/// A configuration that cannot make a cell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("robot_errors has {errors} entries but the robot has {joints} joints")]
    ErrorCount { joints: usize, errors: usize },
    #[error("placement {placement}: taught pose has {got} joints, the robot has {expected}")]
    TaughtJointCount {
        placement: String,
        expected: usize,
        got: usize,
    },
    #[error("moved_joints and move_range_deg must have the same length and name existing joints")]
    BadMoves,
    #[error("no placements configured")]
    NoPlacements,
    #[error("a noise figure or the jig error is negative or not finite")]
    BadNoise,
    #[error(transparent)]
    Jig(#[from] JigError),
    #[error("sensor field of view: {0}")]
    Fov(ViewProblem),
    #[error("placement {placement}: the taught pose does not see the jig: {problem}")]
    TaughtNotVisible {
        placement: String,
        problem: ViewProblem,
    },
    #[error("placement {placement}: only {found} of {wanted} random poses see all five strings")]
    TooFewVisiblePoses {
        placement: String,
        found: usize,
        wanted: usize,
    },
}

/// Ground truth for one generated dataset, as the `simulate --truth` file stores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthFile {
    pub format: String,
    pub pose_convention: String,
    /// The true `t_flange_sensor` (the SCP a calibration should find).
    pub sensor: Pose6,
    pub robot_convention: DhConvention,
    /// The true robot, mm/deg.
    pub robot: Vec<DhJointDeg>,
    /// The true string end points in `{J}`, mm, by string key.
    pub jig_strings: std::collections::BTreeMap<String, [[f64; 3]; 2]>,
    /// Each placement's true `t_base_jig`.
    pub placements: Vec<TruthPlacement>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthPlacement {
    pub name: String,
    pub t_base_jig: Pose6,
}

impl TruthFile {
    pub const FORMAT: &'static str = "scpcal.truth/1";
}

fn robot_from(convention: DhConvention, joints: &[DhJointDeg]) -> RobotModel {
    RobotModel {
        convention,
        joints: joints.iter().map(|j| DhJoint::from(*j)).collect(),
    }
}

fn deg_to_rad(q: &[f64]) -> Vec<f64> {
    q.iter().map(|v| v.to_radians()).collect()
}

impl SimCell {
    pub fn new(config: &SimConfig) -> Result<SimCell, SimError> {
        let n = config.robot_nominal.len();
        if config.robot_errors.len() != n {
            return Err(SimError::ErrorCount {
                joints: n,
                errors: config.robot_errors.len(),
            });
        }
        if config.placements.is_empty() {
            return Err(SimError::NoPlacements);
        }
        if config.moved_joints.len() != config.move_range_deg.len()
            || config.moved_joints.iter().any(|j| *j == 0 || *j > n)
            || config
                .move_range_deg
                .iter()
                .any(|r| !r.is_finite() || *r < 0.0)
        {
            return Err(SimError::BadMoves);
        }
        let noise_ok = [
            config.sensor_sigma_mm,
            config.joint_sigma_deg,
            config.jig_manufacturing_sigma_mm,
        ]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0);
        if !noise_ok {
            return Err(SimError::BadNoise);
        }
        config.fov.validate().map_err(SimError::Fov)?;

        let robot_nominal = robot_from(config.robot_convention, &config.robot_nominal);
        let true_joints: Vec<DhJointDeg> = config
            .robot_nominal
            .iter()
            .zip(&config.robot_errors)
            .map(|(j, e)| DhJointDeg {
                theta_offset: j.theta_offset + e.theta_offset,
                d: j.d + e.d,
                a: j.a + e.a,
                alpha: j.alpha + e.alpha,
            })
            .collect();
        let robot_true = robot_from(config.robot_convention, &true_joints);
        let jig_nominal = Jig::ideal(config.jig_side_mm, config.jig_height_mm)?;

        // The jig error is drawn from its own stream so that changing the pose count does not
        // change the jig.
        let mut rng = rand::rngs::StdRng::seed_from_u64(config.seed ^ 0x6a19_5eed);
        let mut strings = jig_nominal.strings;
        let sigma = config.jig_manufacturing_sigma_mm;
        // B' and C' share end points with A, B, C: perturb the six drilled holes, not the ends.
        let mut hole =
            || Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng)) * sigma;
        let holes: Vec<Vector3<f64>> = (0..6).map(|_| hole()).collect();
        let moved = |p: nalgebra::Point3<f64>, k: usize| p + holes[k];
        let s = |f, t| JigString {
            from_jig: f,
            to_jig: t,
        };
        let [a, _, b, _, c] = jig_nominal.strings;
        // holes: 0 A bottom, 1 A top, 2 B bottom, 3 B top, 4 C bottom, 5 C top
        strings[StringId::A.index()] = s(moved(a.from_jig, 0), moved(a.to_jig, 1));
        strings[StringId::B.index()] = s(moved(b.from_jig, 2), moved(b.to_jig, 3));
        strings[StringId::C.index()] = s(moved(c.from_jig, 4), moved(c.to_jig, 5));
        strings[StringId::Bp.index()] = s(moved(a.to_jig, 1), moved(b.from_jig, 2));
        strings[StringId::Cp.index()] = s(moved(a.from_jig, 0), moved(c.to_jig, 5));
        let jig_true = Jig::measured(config.jig_side_mm, config.jig_height_mm, strings)?;

        let t_flange_sensor_true = config.sensor_true.to_params();
        let mut placements = Vec::new();
        for p in &config.placements {
            if p.taught_joints_deg.len() != n {
                return Err(SimError::TaughtJointCount {
                    placement: p.name.clone(),
                    expected: n,
                    got: p.taught_joints_deg.len(),
                });
            }
            let q = deg_to_rad(&p.taught_joints_deg);
            let t_base_sensor = robot_true
                .t_base_flange(&q)
                .map_err(|_| SimError::BadMoves)?
                * t_flange_sensor_true.to_isometry();
            placements.push(PlacementTruth {
                name: p.name.clone(),
                t_base_jig: t_base_sensor * p.t_sensor_jig_at_taught.to_isometry(),
                taught_joints_rad: q,
            });
        }
        let cell = SimCell {
            config: config.clone(),
            truth: CellTruth {
                robot: robot_true,
                t_flange_sensor: t_flange_sensor_true,
                jig: jig_true,
                placements,
            },
            robot_nominal,
            t_flange_sensor_nominal: config.sensor_nominal.to_params(),
            jig_nominal,
            fov: config.fov,
        };
        for (i, p) in cell.truth.placements.iter().enumerate() {
            cell.view(i, &p.taught_joints_rad)
                .map_err(|problem| SimError::TaughtNotVisible {
                    placement: p.name.clone(),
                    problem,
                })?;
        }
        Ok(cell)
    }

    /// The true sensor pose in the base for exact joint readings.
    pub fn t_base_sensor_true(&self, joints_actual_rad: &[f64]) -> Option<Iso3> {
        let t = self.truth.robot.t_base_flange(joints_actual_rad).ok()?;
        Some(t * self.truth.t_flange_sensor.to_isometry())
    }

    /// What the true sensor sees of placement `placement`'s jig, or why it sees nothing usable.
    pub fn view(
        &self,
        placement: usize,
        joints_actual_rad: &[f64],
    ) -> Result<[Crossing; 5], ViewProblem> {
        self.view_with_sensor(placement, joints_actual_rad, &self.truth.t_flange_sensor)
    }

    /// [`SimCell::view`] with the sensor mounted at `t_flange_sensor` instead of the truth
    /// (a bumped sensor: the jig and the robot stay where they are).
    pub fn view_with_sensor(
        &self,
        placement: usize,
        joints_actual_rad: &[f64],
        t_flange_sensor: &PoseParams,
    ) -> Result<[Crossing; 5], ViewProblem> {
        let t_base_sensor = self
            .truth
            .robot
            .t_base_flange(joints_actual_rad)
            .ok()
            .map(|t| t * t_flange_sensor.to_isometry())
            .ok_or(ViewProblem::BadFov("joint readings do not fit the robot"))?;
        let t_base_jig = &self.truth.placements[placement].t_base_jig;
        let crossings = predict_all(&self.truth.jig, &t_base_sensor, t_base_jig)
            .map_err(ViewProblem::Parallel)?;
        self.fov.check(&crossings)?;
        Ok(crossings)
    }

    /// The noise-free crossings when all five are measurable.
    pub fn true_crossings(
        &self,
        placement: usize,
        joints_actual_rad: &[f64],
    ) -> Option<[Crossing; 5]> {
        self.view(placement, joints_actual_rad).ok()
    }

    /// A noisy measurement of the five points, when visible.
    pub fn measure<R: Rng + ?Sized>(
        &self,
        placement: usize,
        joints_actual_rad: &[f64],
        rng: &mut R,
    ) -> Option<FivePoints> {
        let c = self.true_crossings(placement, joints_actual_rad)?;
        let sigma = self.config.sensor_sigma_mm;
        Some(c.map(|c| c.yz_sensor + nalgebra::Vector2::new(gaussian(rng), gaussian(rng)) * sigma))
    }

    /// The joint readings the controller reports (exact readings plus encoder noise).
    pub fn read_joints<R: Rng + ?Sized>(&self, joints_actual_rad: &[f64], rng: &mut R) -> Vec<f64> {
        let sigma = self.config.joint_sigma_deg.to_radians();
        joints_actual_rad
            .iter()
            .map(|q| q + gaussian(rng) * sigma)
            .collect()
    }

    /// Random poses around placement `placement`'s taught pose that see all five strings: the
    /// taught pose first, then uniform moves of the configured joints (rejection sampling).
    pub fn poses_around<R: Rng + ?Sized>(
        &self,
        placement: usize,
        count: usize,
        rng: &mut R,
    ) -> Result<Vec<Vec<f64>>, SimError> {
        let taught = &self.truth.placements[placement].taught_joints_rad;
        let mut poses = vec![taught.clone()];
        let max_attempts = 2000 * count.max(1);
        let mut attempts = 0;
        while poses.len() < count && attempts < max_attempts {
            attempts += 1;
            let mut q = taught.clone();
            for (j, range) in self
                .config
                .moved_joints
                .iter()
                .zip(&self.config.move_range_deg)
            {
                q[j - 1] += rng.random_range(-1.0..=1.0) * range.to_radians();
            }
            if self.true_crossings(placement, &q).is_some() {
                poses.push(q);
            }
        }
        poses.truncate(count);
        if poses.len() < count {
            return Err(SimError::TooFewVisiblePoses {
                placement: self.truth.placements[placement].name.clone(),
                found: poses.len(),
                wanted: count,
            });
        }
        Ok(poses)
    }

    /// The default campaign of this cell as a dataset: for each placement
    /// `poses_per_placement` poses, each measured once with sensor and joint noise.
    pub fn dataset<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<CalibrationData, SimError> {
        let mut samples = Vec::new();
        for (p, placement) in self.truth.placements.iter().enumerate() {
            let poses = self.poses_around(p, self.config.poses_per_placement, rng)?;
            for (k, q) in poses.iter().enumerate() {
                let points = self
                    .measure(p, q, rng)
                    .expect("poses_around returns visible poses only");
                samples.push(Sample {
                    id: format!("{}-{:02}", placement.name, k + 1),
                    placement: p,
                    joints_rad: self.read_joints(q, rng),
                    points,
                });
            }
        }
        Ok(CalibrationData {
            robot_nominal: self.robot_nominal.clone(),
            jig: self.jig_nominal.clone(),
            t_flange_sensor_nominal: self.t_flange_sensor_nominal,
            placements: self
                .truth
                .placements
                .iter()
                .map(|p| p.name.clone())
                .collect(),
            samples,
        })
    }

    /// The dataset of the configured seed: `SimCell::dataset` with `StdRng::seed_from_u64(seed)`.
    pub fn seeded_dataset(&self) -> Result<CalibrationData, SimError> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.config.seed);
        self.dataset(&mut rng)
    }

    /// The ground truth in its file form.
    pub fn truth_file(&self) -> TruthFile {
        TruthFile {
            format: TruthFile::FORMAT.to_string(),
            pose_convention: super::pose::POSE_CONVENTION.to_string(),
            sensor: Pose6::from_params(&self.truth.t_flange_sensor),
            robot_convention: self.truth.robot.convention,
            robot: self
                .truth
                .robot
                .joints
                .iter()
                .map(|j| DhJointDeg::from(*j))
                .collect(),
            jig_strings: StringId::ALL
                .iter()
                .map(|id| {
                    let s = self.truth.jig.string(*id);
                    (
                        id.key().to_string(),
                        [
                            [s.from_jig.x, s.from_jig.y, s.from_jig.z],
                            [s.to_jig.x, s.to_jig.y, s.to_jig.z],
                        ],
                    )
                })
                .collect(),
            placements: self
                .truth
                .placements
                .iter()
                .map(|p| TruthPlacement {
                    name: p.name.clone(),
                    t_base_jig: Pose6::from_isometry(&p.t_base_jig),
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests;
