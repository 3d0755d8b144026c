//! Test support for the identification unit tests: a seed-like cell built from exact geometry,
//! with the ground truth beside it and every sample's exact `t_sensor_jig`. Unlike `core::sim`
//! it ignores the field of view (the estimators do not care whether a pose was measurable) and
//! has no noise or jig error unless a test adds them. Everything outside these unit tests uses
//! the standard cell of [`crate::core::testkit`].

use crate::core::data::{CalibrationData, Sample};
use crate::core::jig::{FivePoints, Jig};
use crate::core::pose::{Iso3, Pose6, PoseParams};
use crate::core::robot::{DhConvention, DhJoint, DhJointDeg, RobotModel};
use crate::core::sim::gaussian;
use nalgebra::{Translation3, UnitQuaternion, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// A 6-axis robot like the one in `core::robot`'s tests (standard DH).
pub fn test_robot() -> RobotModel {
    let deg = |t: f64, d: f64, a: f64, al: f64| {
        DhJoint::from(DhJointDeg {
            theta_offset: t,
            d,
            a,
            alpha: al,
        })
    };
    RobotModel {
        convention: DhConvention::StandardDh,
        joints: vec![
            deg(0.0, 650.0, 200.0, -90.0),
            deg(-90.0, 0.0, 770.0, 0.0),
            deg(0.0, 0.0, 150.0, -90.0),
            deg(0.0, 1000.0, 0.0, 90.0),
            deg(0.0, 0.0, 0.0, -90.0),
            deg(0.0, 100.0, 0.0, 0.0),
        ],
    }
}

/// The seed's calibrated SCP (Table 1), used as the truth.
pub fn seed_true_scp() -> Pose6 {
    Pose6 {
        x: -16.8786,
        y: -75.5423,
        z: 116.5369,
        rx: -1.5241,
        ry: 1.5871,
        rz: 22.5287,
    }
}

/// The seed's design values (Table 1), used as the nominal SCP.
pub fn seed_nominal_scp() -> Pose6 {
    Pose6 {
        x: -17.0,
        y: -76.0,
        z: 117.0,
        rx: 0.0,
        ry: 0.0,
        rz: 20.0,
    }
}

/// Where each placement's jig sits relative to the sensor at the taught pose: 200 mm in front,
/// the sheet across the strings at mid height (as in `core::jig`'s tests), slightly turned.
pub fn taught_t_sensor_jig(height_mm: f64) -> Iso3 {
    Pose6 {
        x: -height_mm / 2.0,
        y: 2.0,
        z: 200.0,
        rx: 3.0,
        ry: 0.0,
        rz: 0.0,
    }
    .to_isometry()
}

/// A seed-like cell: its truth and a dataset with exact (noise-free) measurements.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub robot_true: RobotModel,
    pub t_flange_sensor_true: PoseParams,
    /// Jig pose in `{B}` per placement.
    pub t_base_jig: Vec<Iso3>,
    /// Nominal robot = `robot_true`, nominal SCP = the seed's design values; points are the
    /// exact crossings of the sheet with the strings (zeros where a string is parallel).
    pub data: CalibrationData,
    /// The exact jig pose in `{P}`, one per sample.
    pub t_sensor_jig: Vec<Iso3>,
}

/// Joint offsets (deg) of the wrist moves: `0`, then `±max` on joints 4, 5, 6 (the seed's seven),
/// then seeded uniform moves within `±max` on all three.
pub fn wrist_moves_deg(count: usize, max_deg: f64, rng: &mut StdRng) -> Vec<[f64; 3]> {
    let mut moves = vec![[0.0; 3]];
    for j in 0..3 {
        for sign in [1.0, -1.0] {
            let mut m = [0.0; 3];
            m[j] = sign * max_deg;
            moves.push(m);
        }
    }
    moves.truncate(count);
    while moves.len() < count {
        let mut u = || (rng.random::<f64>() * 2.0 - 1.0) * max_deg;
        moves.push([u(), u(), u()]);
    }
    moves
}

/// The taught (arm) pose of placement `p`, degrees.
fn taught_joints_deg(p: usize) -> [f64; 6] {
    let k = p as f64;
    [
        -30.0 + 25.0 * k,
        10.0 + 4.0 * (k % 3.0),
        -10.0 - 3.0 * (k % 2.0),
        5.0 * k,
        -60.0 + 5.0 * (k % 2.0),
        10.0 * k,
    ]
}

/// `placements` placements (named `A`, `B`, ... then `P10`, `P11`, ...), `per_placement`
/// samples each, wrist-only moves of up to `max_move_deg`, seeded.
pub fn scenario(placements: usize, per_placement: usize, max_move_deg: f64, seed: u64) -> Scenario {
    let mut rng = StdRng::seed_from_u64(seed);
    let robot = test_robot();
    let truth = seed_true_scp().to_isometry();
    let jig = Jig::ideal(60.0, 80.0).expect("valid jig");
    let mut names = Vec::new();
    let mut t_base_jig = Vec::new();
    let mut samples = Vec::new();
    let mut poses = Vec::new();
    for p in 0..placements {
        let name = if p < 10 {
            ((b'A' + p as u8) as char).to_string()
        } else {
            format!("P{p}")
        };
        let q0: Vec<f64> = taught_joints_deg(p)
            .iter()
            .map(|d| d.to_radians())
            .collect();
        let t_base_sensor = robot.t_base_flange(&q0).expect("6 finite joints") * truth;
        let jig_pose = t_base_sensor * taught_t_sensor_jig(jig.height_mm);
        for (i, m) in wrist_moves_deg(per_placement, max_move_deg, &mut rng)
            .iter()
            .enumerate()
        {
            let mut q = q0.clone();
            for j in 0..3 {
                q[3 + j] += m[j].to_radians();
            }
            let t_base_sensor = robot.t_base_flange(&q).expect("6 finite joints") * truth;
            let t_sensor_jig = t_base_sensor.inverse() * jig_pose;
            samples.push(Sample {
                id: format!("{name}-{:02}", i + 1),
                placement: p,
                joints_rad: q,
                points: exact_points(&jig, &t_sensor_jig),
            });
            poses.push(t_sensor_jig);
        }
        names.push(name);
        t_base_jig.push(jig_pose);
    }
    Scenario {
        robot_true: robot.clone(),
        t_flange_sensor_true: seed_true_scp().to_params(),
        t_base_jig,
        data: CalibrationData {
            robot_nominal: robot,
            jig,
            t_flange_sensor_nominal: seed_nominal_scp().to_params(),
            placements: names,
            samples,
        },
        t_sensor_jig: poses,
    }
}

fn exact_points(jig: &Jig, t_sensor_jig: &Iso3) -> FivePoints {
    match jig.crossings(t_sensor_jig) {
        Ok(c) => c.map(|c| c.yz_sensor),
        Err(_) => [Vector2::zeros(); 5],
    }
}

/// Each pose moved by a random translation (σ per axis, mm) and a random rotation (σ per axis,
/// radians), both in the moved frame's own axes and about its own origin.
pub fn perturb_poses(poses: &[Iso3], sigma_mm: f64, sigma_rad: f64, rng: &mut StdRng) -> Vec<Iso3> {
    poses
        .iter()
        .map(|t| {
            let mut g = || gaussian(rng);
            let dt = Vector3::new(g(), g(), g()) * sigma_mm;
            let dr = Vector3::new(g(), g(), g()) * sigma_rad;
            t * Iso3::from_parts(Translation3::from(dt), UnitQuaternion::from_scaled_axis(dr))
        })
        .collect()
}
