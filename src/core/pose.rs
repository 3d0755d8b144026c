//! Rigid transforms and the project's one pose convention.
//!
//! A pose `t_a_b` is the pose of frame `{b}` expressed in frame `{a}`: it maps coordinates in
//! `{b}` to coordinates in `{a}` (`p_a = t_a_b * p_b`). Composition reads left to right:
//! `t_base_sensor = t_base_flange * t_flange_sensor`.
//!
//! Six-number poses use the convention named [`POSE_CONVENTION`]:
//! `T = Trans(x, y, z) · Rz(rz) · Ry(ry) · Rx(rx)`, millimetres and degrees at every edge.
//! Inside the core the same six numbers are kept in [`PoseParams`] with radians.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// A rigid transform in millimetres.
pub type Iso3 = Isometry3<f64>;

/// The name every file and interface that stores a six-number pose states.
pub const POSE_CONVENTION: &str = "trans-rz-ry-rx";

/// A pose at the edge of the system: millimetres and degrees, `Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose6 {
    /// Translation along x, mm.
    pub x: f64,
    /// Translation along y, mm.
    pub y: f64,
    /// Translation along z, mm.
    pub z: f64,
    /// Rotation about x (applied first to a vector), degrees.
    pub rx: f64,
    /// Rotation about y, degrees.
    pub ry: f64,
    /// Rotation about z (applied last), degrees.
    pub rz: f64,
}

impl Pose6 {
    /// The six numbers in the order `x y z rx ry rz`, as reports list them.
    pub const NAMES: [&'static str; 6] = ["x", "y", "z", "rx", "ry", "rz"];

    pub fn to_params(&self) -> PoseParams {
        PoseParams([
            self.x,
            self.y,
            self.z,
            self.rx.to_radians(),
            self.ry.to_radians(),
            self.rz.to_radians(),
        ])
    }

    pub fn from_params(p: &PoseParams) -> Self {
        let v = p.0;
        Pose6 {
            x: v[0],
            y: v[1],
            z: v[2],
            rx: v[3].to_degrees(),
            ry: v[4].to_degrees(),
            rz: v[5].to_degrees(),
        }
    }

    pub fn to_isometry(&self) -> Iso3 {
        self.to_params().to_isometry()
    }

    pub fn from_isometry(t: &Iso3) -> Self {
        Self::from_params(&PoseParams::from_isometry(t))
    }

    /// All six numbers finite.
    pub fn is_finite(&self) -> bool {
        [self.x, self.y, self.z, self.rx, self.ry, self.rz]
            .iter()
            .all(|v| v.is_finite())
    }

    /// The value of one component by index in [`Pose6::NAMES`] order.
    pub fn component(&self, i: usize) -> f64 {
        [self.x, self.y, self.z, self.rx, self.ry, self.rz][i]
    }
}

/// The six pose numbers inside the core: `[x, y, z, rx, ry, rz]`, mm and **radians**,
/// `Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseParams(pub [f64; 6]);

impl PoseParams {
    pub fn translation(&self) -> Vector3<f64> {
        Vector3::new(self.0[0], self.0[1], self.0[2])
    }

    pub fn rotation(&self) -> UnitQuaternion<f64> {
        let [_, _, _, rx, ry, rz] = self.0;
        // Rz·Ry·Rx is exactly nalgebra's roll-pitch-yaw (roll about x applied first).
        UnitQuaternion::from_euler_angles(rx, ry, rz)
    }

    pub fn to_isometry(&self) -> Iso3 {
        Iso3::from_parts(Translation3::from(self.translation()), self.rotation())
    }

    /// The inverse of [`PoseParams::to_isometry`]. At `ry = ±90°` (gimbal lock) `rx` and `rz`
    /// are not separable; the split returned there is nalgebra's.
    pub fn from_isometry(t: &Iso3) -> Self {
        let (rx, ry, rz) = t.rotation.euler_angles();
        let p = t.translation.vector;
        PoseParams([p.x, p.y, p.z, rx, ry, rz])
    }

    /// The derivative of `t_parent_child = t_parent_frame · T(self)` with respect to each of the
    /// six numbers, as spatial derivatives in the parent frame (see [`SpatialDerivative`]).
    /// `t_parent_frame` is the frame the six numbers are expressed in.
    pub fn derivatives(&self, t_parent_frame: &Iso3) -> [SpatialDerivative; 6] {
        let [_, _, _, rx, ry, rz] = self.0;
        let r0 = t_parent_frame.rotation.to_rotation_matrix();
        let r0 = r0.matrix();
        let origin = t_parent_frame * nalgebra::Point3::from(self.translation());
        let rz_m = Matrix3::from(nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), rz));
        let ry_m = Matrix3::from(nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), ry));
        let _ = rx;
        let axis_z = r0 * Vector3::z();
        let axis_y = r0 * rz_m * Vector3::y();
        let axis_x = r0 * rz_m * ry_m * Vector3::x();
        [
            SpatialDerivative::translation(r0 * Vector3::x()),
            SpatialDerivative::translation(r0 * Vector3::y()),
            SpatialDerivative::translation(r0 * Vector3::z()),
            SpatialDerivative::rotation_about(axis_x, &origin.coords),
            SpatialDerivative::rotation_about(axis_y, &origin.coords),
            SpatialDerivative::rotation_about(axis_z, &origin.coords),
        ]
    }
}

/// The derivative of a moving rigid transform `T` (expressed in some fixed frame) with respect
/// to one scalar parameter: for any point `p` rigidly attached to the moving frame,
/// `d(T·p)/dparam = omega × (T·p) + v`.
///
/// `omega` is the angular rate and `v` the velocity of the (moving) point currently at the fixed
/// frame's origin; both are expressed in the fixed frame. Derivatives of a chain add linearly.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SpatialDerivative {
    pub omega: Vector3<f64>,
    pub v: Vector3<f64>,
}

impl SpatialDerivative {
    pub fn translation(direction: Vector3<f64>) -> Self {
        SpatialDerivative {
            omega: Vector3::zeros(),
            v: direction,
        }
    }

    /// A unit-rate rotation about `axis` through the point `through`.
    pub fn rotation_about(axis: Vector3<f64>, through: &Vector3<f64>) -> Self {
        SpatialDerivative {
            omega: axis,
            v: -axis.cross(through),
        }
    }

    /// The velocity of the point currently at `p` (fixed-frame coordinates).
    pub fn point_velocity(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.omega.cross(p) + self.v
    }

    pub fn scaled(&self, k: f64) -> Self {
        SpatialDerivative {
            omega: self.omega * k,
            v: self.v * k,
        }
    }
}

impl std::ops::Add for SpatialDerivative {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        SpatialDerivative {
            omega: self.omega + o.omega,
            v: self.v + o.v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn convention_is_trans_rz_ry_rx() {
        let p = Pose6 {
            x: 1.0,
            y: 2.0,
            z: 3.0,
            rx: 10.0,
            ry: 20.0,
            rz: 30.0,
        };
        let t = p.to_isometry();
        let r = |axis: Vector3<f64>, deg: f64| {
            nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                deg.to_radians(),
            )
        };
        let expected = r(Vector3::z(), 30.0) * r(Vector3::y(), 20.0) * r(Vector3::x(), 10.0);
        let v = Vector3::new(0.3, -0.7, 1.1);
        let got = t.rotation * v;
        assert!((got - expected * v).norm() < 1e-12);
        assert!((t.translation.vector - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
        let back = Pose6::from_isometry(&t);
        for i in 0..6 {
            assert!((back.component(i) - p.component(i)).abs() < 1e-9, "{i}");
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let frame = PoseParams([10.0, -20.0, 5.0, 0.3, -0.2, 1.0]).to_isometry();
        let p = PoseParams([-17.0, -76.0, 117.0, 0.05, -0.1, 0.35]);
        let point_child = Point3::new(3.0, 40.0, 200.0);
        let d = p.derivatives(&frame);
        for (i, di) in d.iter().enumerate() {
            let h = 1e-6;
            let mut plus = p;
            plus.0[i] += h;
            let mut minus = p;
            minus.0[i] -= h;
            let fd = ((frame * plus.to_isometry()) * point_child
                - (frame * minus.to_isometry()) * point_child)
                / (2.0 * h);
            let current = (frame * p.to_isometry()) * point_child;
            let analytic = di.point_velocity(&current.coords);
            assert!(
                (fd - analytic).norm() < 1e-5,
                "param {i}: {fd} vs {analytic}"
            );
        }
    }
}
