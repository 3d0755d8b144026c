//! The workspace of the `scp-and-kinematics` objective as a box: where the cell scans, given as
//! a box in the robot's base frame that the middle of the laser sheet (`y = 0` at mid
//! stand-off, `{P}`) lands in, with the sensor's usual scanning orientation and a spread about
//! it. Scan poses are drawn from a seeded generator and each is turned into joint readings by
//! inverse kinematics of the nominal model ([`crate::core::ik::solve_ik`]) from each
//! placement's taught pose in turn, within the joint limits; the unreachable ones are dropped.
//!
//! Poses: `t_base_sensor = Trans(p) · R · Trans(-m)` with `p` uniform in the box, `m = (0, 0,
//! mid stand-off)` the sheet's middle in `{P}`, and `R = Rz(rz)·Ry(ry)·Rx(rx)` (the
//! `trans-rz-ry-rx` convention of `t_base_sensor`, degrees) turned about the sensor's own axes
//! by `Rz(c)·Ry(b)·Rx(a)`, each of `a, b, c` uniform in `[-tilt_deg, tilt_deg]`.

use crate::core::fov::SensorFov;
use crate::core::ik::{solve_ik, IkSettings};
use crate::core::pose::{Iso3, Pose6};
use crate::core::robot::RobotModel;
use nalgebra::{Translation3, Vector3};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// Most scan poses a box may ask for.
pub const MAX_BOX_POSES: usize = 1000;

/// At least this fraction of the drawn scan poses must be reachable: a box mostly out of
/// reach is a mistake (another frame, metres for mm, the wrong orientation), not a workspace.
pub const MIN_REACHABLE_FRACTION: f64 = 0.5;

/// `[plan.workspace_box]`: where the middle of the sheet lands when the cell scans. Base
/// frame, mm; orientation `trans-rz-ry-rx`, degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceBox {
    /// Lower corner `[x, y, z]` in the base frame, mm.
    pub min_mm: [f64; 3],
    /// Upper corner, mm (each at least the lower one's).
    pub max_mm: [f64; 3],
    /// The sensor's usual scanning orientation in the base frame, `[rx, ry, rz]` of
    /// `t_base_sensor` (`trans-rz-ry-rx`), degrees.
    pub sensor_rxyz_deg: [f64; 3],
    /// Spread of the orientation about each of the sensor's axes, ± degrees.
    #[serde(default = "default_tilt_deg")]
    pub tilt_deg: f64,
    /// Scan poses drawn.
    #[serde(default = "default_poses")]
    pub poses: usize,
    /// Seed of the draw (the same seed, the same workspace).
    #[serde(default)]
    pub seed: u64,
}

fn default_tilt_deg() -> f64 {
    15.0
}

fn default_poses() -> usize {
    60
}

/// What is wrong with a box; `field` is relative to `[plan.workspace_box]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorkspaceBoxError {
    #[error("{field}: {message}")]
    Invalid {
        field: &'static str,
        message: String,
    },
    #[error(
        "only {reachable} of {drawn} scan poses drawn in the box are reachable by the nominal \
         model within the joint limits from the placements' taught poses (at least {needed} \
         are needed); the taught poses put the sheet's middle at {taught_points}: move the box \
         there or make it smaller, or change sensor_rxyz_deg or tilt_deg"
    )]
    Unreachable {
        reachable: usize,
        drawn: usize,
        needed: usize,
        taught_points: String,
    },
}

impl WorkspaceBox {
    /// The checks that need nothing but the box.
    pub fn validate(&self) -> Result<(), WorkspaceBoxError> {
        let invalid = |field, message: String| WorkspaceBoxError::Invalid { field, message };
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&self.min_mm) {
            return Err(invalid("min_mm", "must be three finite numbers".into()));
        }
        if !finite(&self.max_mm) {
            return Err(invalid("max_mm", "must be three finite numbers".into()));
        }
        if let Some(axis) = (0..3).find(|&k| self.min_mm[k] > self.max_mm[k]) {
            return Err(invalid(
                "max_mm",
                format!(
                    "the box is inverted: {} = {} is below min_mm's {}",
                    ["x", "y", "z"][axis],
                    self.max_mm[axis],
                    self.min_mm[axis]
                ),
            ));
        }
        if !finite(&self.sensor_rxyz_deg) {
            return Err(invalid(
                "sensor_rxyz_deg",
                "must be three finite numbers".into(),
            ));
        }
        if !(self.tilt_deg.is_finite() && (0.0..=90.0).contains(&self.tilt_deg)) {
            return Err(invalid("tilt_deg", "must be in [0, 90]".into()));
        }
        if !(1..=MAX_BOX_POSES).contains(&self.poses) {
            return Err(invalid("poses", format!("must be in 1..={MAX_BOX_POSES}")));
        }
        Ok(())
    }
}

/// The cell the box's poses are solved on.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxContext<'a> {
    pub robot: &'a RobotModel,
    pub t_flange_sensor: &'a Iso3,
    pub fov: &'a SensorFov,
    /// Start configurations of the inverse kinematics, tried in turn (the placements' taught
    /// poses), radians.
    pub starts_rad: &'a [Vec<f64>],
    pub joint_min_rad: &'a [f64],
    pub joint_max_rad: &'a [f64],
}

/// Scan poses drawn from a box, with how many were drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxPoses {
    /// The reachable ones, joint readings, radians.
    pub configs_rad: Vec<Vec<f64>>,
    pub drawn: usize,
}

/// The sheet's middle in `{P}`: `y = 0` at mid stand-off, mm.
pub fn sheet_middle_in_sensor(fov: &SensorFov) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 0.5 * (fov.z_min_mm + fov.z_max_mm))
}

/// Where the sheet's middle is in the base frame at joint readings `q` (nominal model), mm.
pub fn sheet_middle_in_base(
    robot: &RobotModel,
    t_flange_sensor: &Iso3,
    fov: &SensorFov,
    q: &[f64],
) -> Option<Vector3<f64>> {
    let t = robot.t_base_flange(q).ok()? * t_flange_sensor;
    Some(
        t.transform_point(&sheet_middle_in_sensor(fov).into())
            .coords,
    )
}

/// Draws `b.poses` scan poses from the box (seeded by `b.seed`) and keeps the reachable ones;
/// fewer than [`MIN_REACHABLE_FRACTION`] of them is an error naming where the taught poses put
/// the sheet.
pub fn box_poses(ctx: &BoxContext, b: &WorkspaceBox) -> Result<BoxPoses, WorkspaceBoxError> {
    b.validate()?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(b.seed);
    let mut uniform = |lo: f64, hi: f64| {
        if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        }
    };
    let [rx, ry, rz] = b.sensor_rxyz_deg;
    let r_base_sensor = Pose6 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        rx,
        ry,
        rz,
    }
    .to_isometry()
    .rotation;
    let middle = sheet_middle_in_sensor(ctx.fov);
    let settings = IkSettings::default();
    let mut configs_rad = Vec::new();
    for _ in 0..b.poses {
        let p = Vector3::from_fn(|k, _| uniform(b.min_mm[k], b.max_mm[k]));
        let t = b.tilt_deg;
        let spread = Pose6 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            rx: uniform(-t, t),
            ry: uniform(-t, t),
            rz: uniform(-t, t),
        }
        .to_isometry()
        .rotation;
        let rotation = r_base_sensor * spread;
        let t_base_sensor = Iso3::from_parts(Translation3::from(p - rotation * middle), rotation);
        let reached = ctx.starts_rad.iter().find_map(|start| {
            solve_ik(
                ctx.robot,
                ctx.t_flange_sensor,
                &t_base_sensor,
                start,
                ctx.joint_min_rad,
                ctx.joint_max_rad,
                &settings,
            )
            .ok()
        });
        configs_rad.extend(reached);
    }
    let needed = ((b.poses as f64) * MIN_REACHABLE_FRACTION).ceil() as usize;
    if configs_rad.len() < needed.max(1) {
        let taught_points: Vec<String> = ctx
            .starts_rad
            .iter()
            .filter_map(|q| sheet_middle_in_base(ctx.robot, ctx.t_flange_sensor, ctx.fov, q))
            .map(|v| format!("[{:.0}, {:.0}, {:.0}]", v.x, v.y, v.z))
            .collect();
        return Err(WorkspaceBoxError::Unreachable {
            reachable: configs_rad.len(),
            drawn: b.poses,
            needed: needed.max(1),
            taught_points: if taught_points.is_empty() {
                "nowhere (no taught pose)".into()
            } else {
                taught_points.join(", ")
            },
        });
    }
    Ok(BoxPoses {
        configs_rad,
        drawn: b.poses,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{SimCell, SimConfig};

    fn cell_box(cell: &SimCell, t_flange_sensor: &Iso3, half_mm: f64) -> WorkspaceBox {
        let q = &cell.truth.placements[0].taught_joints_rad;
        let c = sheet_middle_in_base(&cell.robot_nominal, t_flange_sensor, &cell.fov, q).unwrap();
        let t = cell.robot_nominal.t_base_flange(q).unwrap() * t_flange_sensor;
        let r = Pose6::from_isometry(&t);
        WorkspaceBox {
            min_mm: [c.x - half_mm, c.y - half_mm, c.z - half_mm],
            max_mm: [c.x + half_mm, c.y + half_mm, c.z + half_mm],
            sensor_rxyz_deg: [r.rx, r.ry, r.rz],
            tilt_deg: 10.0,
            poses: 20,
            seed: 7,
        }
    }

    #[test]
    fn reachable_box_poses_put_the_sheet_middle_in_the_box_and_repeat_with_the_seed() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
        let starts: Vec<Vec<f64>> = cell
            .truth
            .placements
            .iter()
            .map(|p| p.taught_joints_rad.clone())
            .collect();
        let lo = vec![-170f64.to_radians(); 6];
        let hi = vec![170f64.to_radians(); 6];
        let ctx = BoxContext {
            robot: &cell.robot_nominal,
            t_flange_sensor: &t_flange_sensor,
            fov: &cell.fov,
            starts_rad: &starts,
            joint_min_rad: &lo,
            joint_max_rad: &hi,
        };
        let b = cell_box(&cell, &t_flange_sensor, 50.0);
        let got = box_poses(&ctx, &b).unwrap();
        assert!(got.configs_rad.len() >= 10, "{}", got.configs_rad.len());
        for q in &got.configs_rad {
            let m =
                sheet_middle_in_base(&cell.robot_nominal, &t_flange_sensor, &cell.fov, q).unwrap();
            for k in 0..3 {
                assert!(
                    m[k] >= b.min_mm[k] - 1e-3 && m[k] <= b.max_mm[k] + 1e-3,
                    "{m:?} outside {b:?}"
                );
            }
            assert!(q
                .iter()
                .zip(&lo)
                .zip(&hi)
                .all(|((v, l), h)| v >= l && v <= h));
        }
        assert_eq!(box_poses(&ctx, &b).unwrap(), got, "seeded");

        // Far out of reach: refused with how many of how many.
        let mut far = b.clone();
        far.min_mm = [5000.0, 5000.0, 5000.0];
        far.max_mm = [5100.0, 5100.0, 5100.0];
        let e = box_poses(&ctx, &far).unwrap_err().to_string();
        assert!(e.contains("only 0 of 20 scan poses"), "{e}");
        assert!(e.contains("move the box"), "{e}");

        let mut inverted = b.clone();
        inverted.max_mm[1] = inverted.min_mm[1] - 1.0;
        let e = box_poses(&ctx, &inverted).unwrap_err().to_string();
        assert!(e.starts_with("max_mm: the box is inverted: y"), "{e}");
        let mut nan = b;
        nan.min_mm[2] = f64::NAN;
        let e = nan.validate().unwrap_err().to_string();
        assert!(e.starts_with("min_mm:"), "{e}");
    }
}
