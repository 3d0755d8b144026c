//! The standard cell that unit tests, integration tests, benches and examples share, so that
//! a figure in one is a figure about the same cell as in the others: the simulated cell of
//! [`SimConfig::default`] (the seed's experiment, 3 placements x 7 wrist poses, a robot of the
//! Hyundai 7602 AP's size class, a 60 mm x 80 mm prism jig), its robot and jig, and the view
//! of its first placement.
//!
//! Pure and deterministic. It is a public module, not `cfg(test)`, because integration tests,
//! benches and examples are crates of their own; nothing in the product calls it.
//!
//! Poses: `t_a_b` maps coordinates in frame `{b}` to frame `{a}`, in mm and degrees,
//! `trans-rz-ry-rx` (see `protocol/geometry.md`).

use crate::core::jig::{FivePoints, Jig, JigString};
use crate::core::pose::Pose6;
use crate::core::robot::{DhJointDeg, RobotModel};
use crate::core::sim::{SimCell, SimConfig};
use nalgebra::{Point3, Vector3};

/// The simulated cell's configuration, with its noise and errors (sensor 0.05 mm, joints
/// 0.002 degrees, jig holes 0.03 mm, DH errors in the first three joints).
pub fn standard_config() -> SimConfig {
    SimConfig::default()
}

/// The same cell without noise, jig error or robot error: every estimator must then find
/// the true SCP.
pub fn exact_config() -> SimConfig {
    let zero = DhJointDeg {
        theta_offset: 0.0,
        d: 0.0,
        a: 0.0,
        alpha: 0.0,
    };
    let standard = standard_config();
    SimConfig {
        sensor_sigma_mm: 0.0,
        joint_sigma_deg: 0.0,
        jig_manufacturing_sigma_mm: 0.0,
        robot_errors: vec![zero; standard.robot_nominal.len()],
        ..standard
    }
}

/// [`standard_config`] built.
pub fn standard_cell() -> SimCell {
    SimCell::new(&standard_config()).expect("the standard cell is valid")
}

/// [`exact_config`] built.
pub fn exact_cell() -> SimCell {
    SimCell::new(&exact_config()).expect("the exact cell is valid")
}

/// The standard cell's nominal robot (what the controller believes).
pub fn standard_robot() -> RobotModel {
    standard_cell().robot_nominal
}

/// The standard cell's jig as designed (an ideal prism).
pub fn standard_jig() -> Jig {
    let c = standard_config();
    Jig::ideal(c.jig_side_mm, c.jig_height_mm).expect("the standard jig is valid")
}

/// The standard jig as a measuring machine would report it: every string end off by up to
/// 0.1 mm, the same offsets every time.
pub fn measured_jig() -> Jig {
    let c = standard_config();
    let ideal = standard_jig();
    let mut k = 0.0_f64;
    let mut wiggle = |p: Point3<f64>| {
        k += 1.0;
        p + Vector3::new((k * 0.7).sin(), (k * 1.3).cos(), (k * 2.1).sin()) * 0.1
    };
    let strings = ideal.strings.map(|s| JigString {
        from_jig: wiggle(s.from_jig),
        to_jig: wiggle(s.to_jig),
    });
    Jig::measured(c.jig_side_mm, c.jig_height_mm, strings).expect("the measured jig is valid")
}

/// `t_sensor_jig` at the standard cell's first taught pose: every string crosses the sheet
/// inside the field of view, tilted well away from the ambiguous square-on views.
pub fn standard_view() -> Pose6 {
    standard_config().placements[0].t_sensor_jig_at_taught
}

/// The exact five points that [`standard_view`] gives on `jig`, in the sheet `(y, z)`, mm.
pub fn five_points_of(jig: &Jig, t_sensor_jig: &Pose6) -> FivePoints {
    let crossings = jig
        .crossings(&t_sensor_jig.to_isometry())
        .expect("the sheet crosses every string");
    std::array::from_fn(|i| crossings[i].yz_sensor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};

    #[test]
    fn the_standard_view_gives_back_its_own_pose() {
        let jig = standard_jig();
        let view = standard_view();
        let points = five_points_of(&jig, &view);
        let found = jig_pose_from_five_points(
            &jig,
            &points,
            Labelling::Known,
            &FivePointTolerances::default(),
        )
        .expect("the standard view is unambiguous");
        let error =
            (found.t_sensor_jig.translation.vector - view.to_isometry().translation.vector).norm();
        assert!(error < 1e-6, "{error} mm");
    }

    #[test]
    fn the_exact_cell_has_no_noise_and_the_standard_one_has() {
        assert_eq!(exact_config().sensor_sigma_mm, 0.0);
        assert!(standard_config().sensor_sigma_mm > 0.0);
        assert_eq!(standard_robot().joints.len(), 6);
        let (ideal, measured) = (standard_jig(), measured_jig());
        let moved = (ideal.strings[0].from_jig - measured.strings[0].from_jig).norm();
        assert!(moved > 0.0 && moved <= 0.1 * 3f64.sqrt(), "{moved}");
    }
}
