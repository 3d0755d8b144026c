//! The bench cell both kinematics examples measure (`kinematics_bench`, `kinematics_choice`):
//! issue 15's realistic simulated cell, every DH parameter off by a uniform draw of up to 0.05
//! degrees / 0.5 mm, the jig's holes by 0.05 mm (std per axis), six calibration placements and
//! three validation places; where the validation poses are drawn; where the daemon believes a
//! jig stands.
//!
//! Poses: `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and degrees.

use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use scpcal::core::plan::viewpoints::ViewpointRanges;
use scpcal::core::pose::Iso3;
use scpcal::core::robot::DhJointDeg;
use scpcal::core::sim::{PlacementConfig, SimCell, SimConfig};

pub(crate) const CALIBRATION: usize = 6;
pub(crate) const VALIDATION_POSES: usize = 20;
pub(crate) const JIG_SIGMA_MM: f64 = 0.05;
pub(crate) const MAX_ANGLE_ERROR_DEG: f64 = 0.05;
pub(crate) const MAX_LENGTH_ERROR_MM: f64 = 0.5;

pub(crate) fn taught(name: &str, q: [f64; 6]) -> PlacementConfig {
    PlacementConfig {
        name: name.to_string(),
        taught_joints_deg: q.to_vec(),
        t_sensor_jig_at_taught: scpcal::core::testkit::standard_view(),
    }
}

/// Which error sources a bench cell has (all of them for the bench's figures; the
/// `--decompose` check switches them on one at a time).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sources {
    pub(crate) robot_errors: bool,
    pub(crate) jig_errors: bool,
    pub(crate) noise: bool,
    /// The sensor's true noise over the stated (`--misspec`'s 1.5).
    pub(crate) noise_factor: f64,
}

pub(crate) const ALL_SOURCES: Sources = Sources {
    robot_errors: true,
    jig_errors: true,
    noise: true,
    noise_factor: 1.0,
};

pub(crate) fn cell_with(seed: u64, sources: Sources) -> SimCell {
    let mut rng = StdRng::seed_from_u64(seed ^ 0xd11e);
    let mut config = SimConfig {
        seed,
        jig_manufacturing_sigma_mm: if sources.jig_errors {
            JIG_SIGMA_MM
        } else {
            0.0
        },
        ..SimConfig::default()
    };
    config.sensor_sigma_mm *= sources.noise_factor;
    if !sources.noise {
        config.sensor_sigma_mm = 0.0;
        config.joint_sigma_deg = 0.0;
    }
    let mut u = |max: f64| rng.random_range(-max..=max);
    config.robot_errors = (0..6)
        .map(|_| DhJointDeg {
            theta_offset: u(MAX_ANGLE_ERROR_DEG),
            d: u(MAX_LENGTH_ERROR_MM),
            a: u(MAX_LENGTH_ERROR_MM),
            alpha: u(MAX_ANGLE_ERROR_DEG),
        })
        .collect();
    if !sources.robot_errors {
        for e in &mut config.robot_errors {
            *e = DhJointDeg {
                theta_offset: 0.0,
                d: 0.0,
                a: 0.0,
                alpha: 0.0,
            };
        }
    }
    config.placements = vec![
        taught("C1", [-45.0, 5.0, -5.0, 0.0, -60.0, 0.0]),
        taught("C2", [-15.0, 20.0, 5.0, 10.0, -70.0, 30.0]),
        taught("C3", [15.0, 0.0, 10.0, -15.0, -50.0, -20.0]),
        taught("C4", [45.0, 15.0, -10.0, 5.0, -65.0, 10.0]),
        taught("C5", [-30.0, 30.0, 15.0, -10.0, -55.0, -30.0]),
        taught("C6", [30.0, -5.0, 0.0, 15.0, -75.0, 20.0]),
        taught("V1", [-60.0, 10.0, 0.0, 0.0, -60.0, 0.0]),
        taught("V2", [0.0, 25.0, -10.0, 5.0, -60.0, 15.0]),
        taught("V3", [60.0, 5.0, 10.0, -5.0, -65.0, -10.0]),
    ];
    SimCell::new(&config).expect("the bench cell is valid")
}

/// Where the cell scans: the validation places' poses are drawn from these ranges (the
/// narrower viewpoint ranges of the first whole-arm planner, kept fixed so that the measure
/// does not move when the calibration's viewpoint defaults do).
pub(crate) fn scan_ranges() -> ViewpointRanges {
    ViewpointRanges {
        standoff_mm: None,
        height_fraction: [0.25, 0.75],
        lateral_mm: 20.0,
        tilt_deg: 20.0,
        roll_deg: 20.0,
        yaw_deg: 25.0,
        ..ViewpointRanges::default()
    }
}

/// Where the planner believes placement `p`'s jig stands, as the daemon does: the jig's pose
/// measured in the sensor frame at the taught pose, carried into the base by the NOMINAL robot
/// and SCP (`engine/predict.rs`). It is off the truth by what the calibration is for, so the
/// taught view itself is predicted exactly and the views around it less so.
pub(crate) fn assumed_t_base_jig(cell: &SimCell, p: usize) -> Iso3 {
    let pl = &cell.truth.placements[p];
    let t_base_sensor = cell
        .robot_nominal
        .t_base_flange(&pl.taught_joints_rad)
        .expect("taught joints fit the robot")
        * cell.t_flange_sensor_nominal.to_isometry();
    t_base_sensor
        * cell.config.placements[p]
            .t_sensor_jig_at_taught
            .to_isometry()
}
