//! The rotation of a tool frame in each parametrisation a controller or ROS takes.
//!
//! Every function here starts from the rotation matrix, so all formats are derived from one
//! source and agree by construction. Angle sets are `R = Rz(a) · Ry(b) · Rx(c)` (column
//! vectors), the same matrix for Fanuc W-P-R, KUKA A-B-C, Yaskawa Rx-Ry-Rz and URDF/ROS
//! roll-pitch-yaw: only the order in which each format prints the three angles differs.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Below this `cos(b)` the middle angle is taken as exactly ±90° (gimbal lock): `a` and `c`
/// then turn about the same axis and only their difference (or sum) is defined.
const GIMBAL_COS: f64 = 1e-12;

/// `R = Rz(z) · Ry(y) · Rx(x)`, radians, each in `(-π, π]` and `y` in `[-π/2, π/2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZyxAngles {
    /// About z, applied last to a vector (Fanuc R, KUKA A, Yaskawa Rz, ROS yaw).
    pub z: f64,
    /// About y (Fanuc P, KUKA B, Yaskawa Ry, ROS pitch).
    pub y: f64,
    /// About x, applied first (Fanuc W, KUKA C, Yaskawa Rx, ROS roll).
    pub x: f64,
}

impl ZyxAngles {
    /// The angles of a rotation matrix. At gimbal lock (`y = ±90°`) the whole rotation about
    /// the shared axis is put into `x` and `z` is 0, so the printed set still recomposes to the
    /// same matrix.
    ///
    /// `z` comes first, then `y` and `x` from `Rz(z)ᵀ · R = Ry(y) · Rx(x)`: near gimbal lock `z`
    /// is poorly determined, but taking the other two from the entries of the remainder (all of
    /// order 1) keeps the three consistent, so the recomposed matrix is exact to rounding.
    pub fn from_matrix(r: &Matrix3<f64>) -> ZyxAngles {
        let cos_y = r[(0, 0)].hypot(r[(1, 0)]);
        let z = if cos_y > GIMBAL_COS {
            r[(1, 0)].atan2(r[(0, 0)])
        } else {
            0.0
        };
        // Ry(y)·Rx(x) = [[cy, sy·sx, sy·cx], [0, cx, -sx], [-sy, cy·sx, cy·cx]].
        let rest = Rotation3::from_axis_angle(&Vector3::z_axis(), -z).matrix() * r;
        ZyxAngles {
            z,
            y: (-rest[(2, 0)]).atan2(rest[(0, 0)]),
            x: (-rest[(1, 2)]).atan2(rest[(1, 1)]),
        }
    }

    /// The three angles in degrees, `(z, y, x)`.
    pub fn degrees(&self) -> (f64, f64, f64) {
        (
            wrap_degrees(self.z.to_degrees()),
            wrap_degrees(self.y.to_degrees()),
            wrap_degrees(self.x.to_degrees()),
        )
    }
}

/// An angle in degrees brought into `(-180, 180]`.
pub fn wrap_degrees(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

/// The unit quaternion `(w, x, y, z)` of a rotation, with the scalar `w >= 0` (the
/// hemisphere every controller shows; `q` and `-q` are the same rotation).
pub fn quaternion_wxyz(r: &Matrix3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let q = if q.w < 0.0 {
        -q.into_inner()
    } else {
        q.into_inner()
    };
    [q.w, q.i, q.j, q.k]
}

/// The rotation vector (unit axis times angle, radians) with the angle in `[0, π]`, as
/// Universal Robots' `p[x, y, z, rx, ry, rz]` takes it.
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let [w, x, y, z] = quaternion_wxyz(r);
    let v = Vector3::new(x, y, z);
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    // atan2 keeps full precision both near 0 and near π, where acos(w) would not.
    let angle = 2.0 * s.atan2(w);
    v * (angle / s)
}
