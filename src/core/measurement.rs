//! The sensor's measurement model: where the laser sheet of a sensor at `t_base_sensor` meets
//! the strings of a jig at `t_base_jig`, and how that `(y, z)` moves when either frame moves.
//!
//! This is the model the maximum-likelihood estimator fits, the simulator samples and the pose
//! planner differentiates, so it lives in one place.

use super::jig::{crossing_of_segment, Crossing, Jig, StringId};
use super::pose::{Iso3, SpatialDerivative};
use nalgebra::{Matrix2x3, Point3, Rotation3, Vector2, Vector3};

/// One string's predicted crossing together with what its derivatives need.
#[derive(Debug, Clone)]
pub struct CrossingModel {
    pub crossing: Crossing,
    /// String end points in `{B}`.
    from_base: Vector3<f64>,
    to_base: Vector3<f64>,
    /// String end points in `{P}`.
    from_sensor: Point3<f64>,
    to_sensor: Point3<f64>,
    /// `R_PB`: rotates `{B}` vectors into `{P}`.
    r_sensor_base: Rotation3<f64>,
    /// `∂(y,z)/∂from_P` and `∂(y,z)/∂to_P`.
    d_yz_d_from: Matrix2x3<f64>,
    d_yz_d_to: Matrix2x3<f64>,
}

impl CrossingModel {
    /// Linearise string `id` of `jig` for a sensor at `t_base_sensor` and the jig at
    /// `t_base_jig`. `None` when the string is parallel to the sheet.
    pub fn new(jig: &Jig, id: StringId, t_base_sensor: &Iso3, t_base_jig: &Iso3) -> Option<Self> {
        let s = jig.string(id);
        let from_base = (t_base_jig * s.from_jig).coords;
        let to_base = (t_base_jig * s.to_jig).coords;
        let t_sensor_base = t_base_sensor.inverse();
        let from_sensor = t_sensor_base * Point3::from(from_base);
        let to_sensor = t_sensor_base * Point3::from(to_base);
        let crossing = crossing_of_segment(&from_sensor, &to_sensor)?;
        // c = p0 + s (p1 - p0), s = x0 / (x0 - x1).
        let (x0, x1) = (from_sensor.x, to_sensor.x);
        let s = crossing.fraction;
        let dir = to_sensor - from_sensor;
        let denom = (x0 - x1) * (x0 - x1);
        let ds_dx0 = -x1 / denom;
        let ds_dx1 = x0 / denom;
        // Only the y and z rows of dc are measured.
        let dir_yz = Vector2::new(dir.y, dir.z);
        let mut d_from = Matrix2x3::zeros();
        let mut d_to = Matrix2x3::zeros();
        d_from[(0, 1)] = 1.0 - s;
        d_from[(1, 2)] = 1.0 - s;
        d_to[(0, 1)] = s;
        d_to[(1, 2)] = s;
        for r in 0..2 {
            d_from[(r, 0)] += dir_yz[r] * ds_dx0;
            d_to[(r, 0)] += dir_yz[r] * ds_dx1;
        }
        Some(CrossingModel {
            crossing,
            from_base,
            to_base,
            from_sensor,
            to_sensor,
            r_sensor_base: t_sensor_base.rotation.to_rotation_matrix(),
            d_yz_d_from: d_from,
            d_yz_d_to: d_to,
        })
    }

    /// Predicted `(y, z)` in `{P}`, mm.
    pub fn yz(&self) -> Vector2<f64> {
        self.crossing.yz_sensor
    }

    /// The string's end points in `{P}`.
    pub fn ends_sensor(&self) -> (Point3<f64>, Point3<f64>) {
        (self.from_sensor, self.to_sensor)
    }

    /// Change of `(y, z)` when the sensor frame moves by `d` (a derivative in `{B}`).
    pub fn d_yz_sensor(&self, d: &SpatialDerivative) -> Vector2<f64> {
        -self.d_yz_world_motion(d)
    }

    /// Change of `(y, z)` when the jig frame moves by `d` (a derivative in `{B}`).
    pub fn d_yz_jig(&self, d: &SpatialDerivative) -> Vector2<f64> {
        self.d_yz_world_motion(d)
    }

    /// The two 2x3 blocks `∂(y,z)/∂from_J` and `∂(y,z)/∂to_J`: how `(y, z)` moves when one end
    /// of the string moves in `{J}` (for estimating the jig's string geometry).
    /// `r_base_jig` is the jig's rotation in `{B}`.
    pub fn d_yz_d_ends_jig(&self, r_base_jig: &Rotation3<f64>) -> (Matrix2x3<f64>, Matrix2x3<f64>) {
        let r_sensor_jig = (self.r_sensor_base * r_base_jig).into_inner();
        (
            self.d_yz_d_from * r_sensor_jig,
            self.d_yz_d_to * r_sensor_jig,
        )
    }

    /// Both string ends move with the rigid motion `d` of the world relative to the sensor.
    fn d_yz_world_motion(&self, d: &SpatialDerivative) -> Vector2<f64> {
        let d_from = self.r_sensor_base * d.point_velocity(&self.from_base);
        let d_to = self.r_sensor_base * d.point_velocity(&self.to_base);
        self.d_yz_d_from * d_from + self.d_yz_d_to * d_to
    }
}

/// Predicted crossings of all five strings (no derivatives), or the first string that is
/// parallel to the sheet.
pub fn predict_all(
    jig: &Jig,
    t_base_sensor: &Iso3,
    t_base_jig: &Iso3,
) -> Result<[Crossing; 5], StringId> {
    jig.crossings(&(t_base_sensor.inverse() * t_base_jig))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::pose::{Pose6, PoseParams};

    #[test]
    fn derivatives_match_finite_differences() {
        let jig = Jig::ideal(60.0, 80.0).unwrap();
        let t_base_sensor = PoseParams([800.0, 100.0, 900.0, 2.9, 0.3, -0.4]).to_isometry();
        let t_sensor_jig = Pose6 {
            x: -40.0,
            y: 5.0,
            z: 180.0,
            rx: 4.0,
            ry: 12.0,
            rz: -9.0,
        }
        .to_isometry();
        let t_base_jig = t_base_sensor * t_sensor_jig;
        let twists = [
            SpatialDerivative::rotation_about(
                Vector3::new(0.3, -0.5, 0.8).normalize(),
                &Vector3::new(100.0, 20.0, 700.0),
            ),
            SpatialDerivative::translation(Vector3::new(0.1, 0.9, -0.4)),
        ];
        let moved = |t: &Iso3, d: &SpatialDerivative, h: f64| {
            // exp of the twist, first order is enough for a central difference
            let rot = nalgebra::UnitQuaternion::from_scaled_axis(d.omega * h);
            let trans = nalgebra::Translation3::from(d.v * h);
            Iso3::from_parts(trans, rot) * t
        };
        for id in StringId::ALL {
            let m = CrossingModel::new(&jig, id, &t_base_sensor, &t_base_jig).unwrap();
            for d in &twists {
                let h = 1e-6;
                let yz = |ts: &Iso3, tj: &Iso3| CrossingModel::new(&jig, id, ts, tj).unwrap().yz();
                let fd_sensor = (yz(&moved(&t_base_sensor, d, h), &t_base_jig)
                    - yz(&moved(&t_base_sensor, d, -h), &t_base_jig))
                    / (2.0 * h);
                let fd_jig = (yz(&t_base_sensor, &moved(&t_base_jig, d, h))
                    - yz(&t_base_sensor, &moved(&t_base_jig, d, -h)))
                    / (2.0 * h);
                assert!((fd_sensor - m.d_yz_sensor(d)).norm() < 1e-5, "{id} sensor");
                assert!((fd_jig - m.d_yz_jig(d)).norm() < 1e-5, "{id} jig");
            }
            // moving one string end in {J}
            let r_bj = t_base_jig.rotation.to_rotation_matrix();
            let (d_from, d_to) = m.d_yz_d_ends_jig(&r_bj);
            for axis in 0..3 {
                let h = 1e-6;
                let mut e = Vector3::zeros();
                e[axis] = h;
                let shift = |from: bool, sign: f64| {
                    let mut j2 = jig.clone();
                    let s = &mut j2.strings[id.index()];
                    if from {
                        s.from_jig += e * sign;
                    } else {
                        s.to_jig += e * sign;
                    }
                    CrossingModel::new(&j2, id, &t_base_sensor, &t_base_jig)
                        .unwrap()
                        .yz()
                };
                let fd_from = (shift(true, 1.0) - shift(true, -1.0)) / (2.0 * h);
                let fd_to = (shift(false, 1.0) - shift(false, -1.0)) / (2.0 * h);
                assert!((fd_from - d_from.column(axis)).norm() < 1e-5);
                assert!((fd_to - d_to.column(axis)).norm() < 1e-5);
            }
        }
    }
}
