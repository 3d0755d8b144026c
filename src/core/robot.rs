//! Serial-chain robot models: forward kinematics and its derivatives.
//!
//! Two Denavit-Hartenberg conventions are supported, both with the seed's constant joint offset
//! (true angle = reading + `theta_offset`):
//! - standard DH: link i is `Rz(q_i + theta_offset_i) · Tz(d_i) · Tx(a_i) · Rx(alpha_i)`;
//! - modified DH (Craig): link i is `Rx(alpha_i) · Tx(a_i) · Rz(q_i + theta_offset_i) · Tz(d_i)`,
//!   the form that stays well conditioned for parallel consecutive axes.
//!
//! Both are evaluated as a chain of elementary motions, so one routine gives the flange pose
//! and the derivative with respect to every parameter: each elementary motion's derivative is
//! a unit twist about (or along) the axis of the frame just before it.

use super::pose::{Iso3, SpatialDerivative};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Which DH convention a [`RobotModel`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DhConvention {
    StandardDh,
    ModifiedDh,
}

impl DhConvention {
    pub fn name(self) -> &'static str {
        match self {
            DhConvention::StandardDh => "standard-dh",
            DhConvention::ModifiedDh => "modified-dh",
        }
    }
}

/// One joint's DH parameters inside the core (mm, **radians**).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DhJoint {
    pub theta_offset_rad: f64,
    pub d_mm: f64,
    pub a_mm: f64,
    pub alpha_rad: f64,
}

/// One joint's DH parameters at the edge (files, config): mm and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhJointDeg {
    pub theta_offset: f64,
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
}

impl From<DhJointDeg> for DhJoint {
    fn from(j: DhJointDeg) -> Self {
        DhJoint {
            theta_offset_rad: j.theta_offset.to_radians(),
            d_mm: j.d,
            a_mm: j.a,
            alpha_rad: j.alpha.to_radians(),
        }
    }
}

impl From<DhJoint> for DhJointDeg {
    fn from(j: DhJoint) -> Self {
        DhJointDeg {
            theta_offset: j.theta_offset_rad.to_degrees(),
            d: j.d_mm,
            a: j.a_mm,
            alpha: j.alpha_rad.to_degrees(),
        }
    }
}

/// The four kinematic parameters of one joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KinParamKind {
    ThetaOffset,
    D,
    A,
    Alpha,
}

impl KinParamKind {
    pub const ALL: [KinParamKind; 4] = [
        KinParamKind::ThetaOffset,
        KinParamKind::D,
        KinParamKind::A,
        KinParamKind::Alpha,
    ];

    /// Short name as used in reports and on the command line (`theta`, `d`, `a`, `alpha`).
    pub fn short(self) -> &'static str {
        match self {
            KinParamKind::ThetaOffset => "theta",
            KinParamKind::D => "d",
            KinParamKind::A => "a",
            KinParamKind::Alpha => "alpha",
        }
    }

    /// Angles are reported in degrees, lengths in mm.
    pub fn is_angle(self) -> bool {
        matches!(self, KinParamKind::ThetaOffset | KinParamKind::Alpha)
    }
}

/// One kinematic parameter: `joint` is 0-based inside the code and printed 1-based (`d1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct KinParam {
    pub joint: usize,
    pub kind: KinParamKind,
}

impl fmt::Display for KinParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.kind.short(), self.joint + 1)
    }
}

impl KinParam {
    /// Parses `theta4`, `d1`, `a2`, `alpha3` (1-based joint numbers).
    pub fn parse(s: &str, joint_count: usize) -> Result<Self, String> {
        let (kind, rest) = if let Some(r) = s.strip_prefix("theta") {
            (KinParamKind::ThetaOffset, r)
        } else if let Some(r) = s.strip_prefix("alpha") {
            (KinParamKind::Alpha, r)
        } else if let Some(r) = s.strip_prefix('d') {
            (KinParamKind::D, r)
        } else if let Some(r) = s.strip_prefix('a') {
            (KinParamKind::A, r)
        } else {
            return Err(format!(
                "unknown kinematic parameter `{s}` (expected theta<N>, d<N>, a<N> or alpha<N>)"
            ));
        };
        let n: usize = rest
            .parse()
            .map_err(|_| format!("`{s}`: expected a joint number after `{}`", kind.short()))?;
        if n == 0 || n > joint_count {
            return Err(format!(
                "`{s}`: joint {n} does not exist (the robot has {joint_count} joints)"
            ));
        }
        Ok(KinParam { joint: n - 1, kind })
    }
}

/// A serial robot: its convention and one [`DhJoint`] per axis, base to flange.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    pub convention: DhConvention,
    pub joints: Vec<DhJoint>,
}

/// Forward kinematics together with its derivatives.
#[derive(Debug, Clone)]
pub struct FlangeKinematics {
    /// Pose of the flange `{6}` in the base `{B}`.
    pub t_base_flange: Iso3,
    /// `d_param[j][k]`: derivative of `t_base_flange` with respect to joint j's parameter
    /// `KinParamKind::ALL[k]`, as a spatial derivative in `{B}`. The derivative with respect to
    /// the joint reading `q_j` equals the one for its `theta_offset`.
    pub d_param: Vec<[SpatialDerivative; 4]>,
}

impl FlangeKinematics {
    pub fn derivative(&self, p: KinParam) -> SpatialDerivative {
        self.d_param[p.joint][p.kind as usize]
    }

    /// Derivative with respect to the reading of joint `j` (radians).
    pub fn d_joint(&self, j: usize) -> SpatialDerivative {
        self.d_param[j][KinParamKind::ThetaOffset as usize]
    }
}

/// Elementary motions a DH link is made of.
#[derive(Clone, Copy)]
enum Elementary {
    Rz(f64),
    Tz(f64),
    Tx(f64),
    Rx(f64),
}

impl Elementary {
    fn transform(self) -> Iso3 {
        match self {
            Elementary::Rz(t) => Iso3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), t),
            ),
            Elementary::Rx(t) => Iso3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), t),
            ),
            Elementary::Tz(d) => Iso3::translation(0.0, 0.0, d),
            Elementary::Tx(d) => Iso3::translation(d, 0.0, 0.0),
        }
    }

    /// Unit-rate derivative of this motion placed after `before` (a frame in `{B}`).
    fn derivative(self, before: &Iso3) -> SpatialDerivative {
        let origin = before.translation.vector;
        match self {
            Elementary::Rz(_) => {
                SpatialDerivative::rotation_about(before.rotation * Vector3::z(), &origin)
            }
            Elementary::Rx(_) => {
                SpatialDerivative::rotation_about(before.rotation * Vector3::x(), &origin)
            }
            Elementary::Tz(_) => SpatialDerivative::translation(before.rotation * Vector3::z()),
            Elementary::Tx(_) => SpatialDerivative::translation(before.rotation * Vector3::x()),
        }
    }
}

/// Errors in the inputs of forward kinematics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    #[error("expected {expected} joint readings, got {got}")]
    JointCount { expected: usize, got: usize },
    #[error("joint {joint} reading is not a finite number")]
    NotFinite { joint: usize },
}

impl RobotModel {
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// Value of one kinematic parameter (mm or radians).
    pub fn param(&self, p: KinParam) -> f64 {
        let j = &self.joints[p.joint];
        match p.kind {
            KinParamKind::ThetaOffset => j.theta_offset_rad,
            KinParamKind::D => j.d_mm,
            KinParamKind::A => j.a_mm,
            KinParamKind::Alpha => j.alpha_rad,
        }
    }

    pub fn param_mut(&mut self, p: KinParam) -> &mut f64 {
        let j = &mut self.joints[p.joint];
        match p.kind {
            KinParamKind::ThetaOffset => &mut j.theta_offset_rad,
            KinParamKind::D => &mut j.d_mm,
            KinParamKind::A => &mut j.a_mm,
            KinParamKind::Alpha => &mut j.alpha_rad,
        }
    }

    fn check(&self, q_rad: &[f64]) -> Result<(), KinematicsError> {
        if q_rad.len() != self.joints.len() {
            return Err(KinematicsError::JointCount {
                expected: self.joints.len(),
                got: q_rad.len(),
            });
        }
        if let Some(j) = q_rad.iter().position(|q| !q.is_finite()) {
            return Err(KinematicsError::NotFinite { joint: j + 1 });
        }
        Ok(())
    }

    /// The elementary motions of link `i` and, for each, which of the link's four parameters
    /// (index into [`KinParamKind::ALL`]) it carries.
    fn link(&self, i: usize, q: f64) -> [(Elementary, usize); 4] {
        let j = &self.joints[i];
        let theta = q + j.theta_offset_rad;
        match self.convention {
            DhConvention::StandardDh => [
                (Elementary::Rz(theta), 0),
                (Elementary::Tz(j.d_mm), 1),
                (Elementary::Tx(j.a_mm), 2),
                (Elementary::Rx(j.alpha_rad), 3),
            ],
            DhConvention::ModifiedDh => [
                (Elementary::Rx(j.alpha_rad), 3),
                (Elementary::Tx(j.a_mm), 2),
                (Elementary::Rz(theta), 0),
                (Elementary::Tz(j.d_mm), 1),
            ],
        }
    }

    /// Pose of the flange in the base for joint readings `q_rad` (radians).
    pub fn t_base_flange(&self, q_rad: &[f64]) -> Result<Iso3, KinematicsError> {
        self.check(q_rad)?;
        let mut t = Iso3::identity();
        for (i, q) in q_rad.iter().enumerate() {
            for (e, _) in self.link(i, *q) {
                t *= e.transform();
            }
        }
        Ok(t)
    }

    /// Flange pose and its derivative with respect to every kinematic parameter.
    pub fn kinematics(&self, q_rad: &[f64]) -> Result<FlangeKinematics, KinematicsError> {
        self.check(q_rad)?;
        let mut t = Iso3::identity();
        let mut d_param = Vec::with_capacity(self.joints.len());
        for (i, q) in q_rad.iter().enumerate() {
            let mut d = [SpatialDerivative::default(); 4];
            for (e, k) in self.link(i, *q) {
                d[k] = e.derivative(&t);
                t *= e.transform();
            }
            d_param.push(d);
        }
        Ok(FlangeKinematics {
            t_base_flange: t,
            d_param,
        })
    }

    /// Every parameter of this robot, joint by joint, in [`KinParamKind::ALL`] order.
    pub fn all_params(&self) -> Vec<KinParam> {
        (0..self.joints.len())
            .flat_map(|joint| KinParamKind::ALL.map(|kind| KinParam { joint, kind }))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    fn robot(convention: DhConvention) -> RobotModel {
        let deg = |t: f64, d: f64, a: f64, al: f64| {
            DhJoint::from(DhJointDeg {
                theta_offset: t,
                d,
                a,
                alpha: al,
            })
        };
        RobotModel {
            convention,
            joints: vec![
                deg(1.0, 650.0, 200.0, -90.0),
                deg(-90.0, 0.0, 770.0, 0.5),
                deg(0.3, 0.0, 150.0, -90.0),
                deg(0.0, 1000.0, 0.0, 90.0),
                deg(0.0, 0.0, 0.0, -90.0),
                deg(0.0, 100.0, 0.0, 0.0),
            ],
        }
    }

    #[test]
    fn one_link_standard_dh_by_hand() {
        // Rz(90°)·Tz(10)·Tx(5)·Rx(90°): x_new = y, z_new = -x... computed by hand.
        let r = RobotModel {
            convention: DhConvention::StandardDh,
            joints: vec![DhJoint {
                theta_offset_rad: 0.0,
                d_mm: 10.0,
                a_mm: 5.0,
                alpha_rad: std::f64::consts::FRAC_PI_2,
            }],
        };
        let t = r.t_base_flange(&[std::f64::consts::FRAC_PI_2]).unwrap();
        // Origin: Rz(90) maps Tx(5) to +y: (0, 5, 10).
        assert!((t.translation.vector - Vector3::new(0.0, 5.0, 10.0)).norm() < 1e-12);
        // Axes: x_flange = Rz(90)·x = y; z_flange = Rz(90)·Rx(90)·z = Rz(90)·(-y) = x.
        assert!((t.rotation * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert!((t.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn one_link_modified_dh_by_hand() {
        // Rx(90°)·Tx(5)·Rz(90°)·Tz(10): origin = (5, 0, 0) + Rx(90)·(0,0,10) = (5, -10, 0).
        let r = RobotModel {
            convention: DhConvention::ModifiedDh,
            joints: vec![DhJoint {
                theta_offset_rad: 0.0,
                d_mm: 10.0,
                a_mm: 5.0,
                alpha_rad: std::f64::consts::FRAC_PI_2,
            }],
        };
        let t = r.t_base_flange(&[std::f64::consts::FRAC_PI_2]).unwrap();
        assert!((t.translation.vector - Vector3::new(5.0, -10.0, 0.0)).norm() < 1e-12);
        // x_flange = Rx(90)·Rz(90)·x = Rx(90)·y = z.
        assert!((t.rotation * Vector3::x() - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn every_parameter_derivative_matches_finite_differences() {
        for convention in [DhConvention::StandardDh, DhConvention::ModifiedDh] {
            let r = robot(convention);
            let q: Vec<f64> = [10.0, -20.0, 35.0, 40.0, -60.0, 15.0]
                .iter()
                .map(|d: &f64| d.to_radians())
                .collect();
            let k = r.kinematics(&q).unwrap();
            let point = Point3::new(-17.0, -76.0, 317.0); // a point on the tool
            let at = k.t_base_flange * point;
            for p in r.all_params() {
                let h = if p.kind.is_angle() { 1e-7 } else { 1e-5 };
                let mut plus = r.clone();
                *plus.param_mut(p) += h;
                let mut minus = r.clone();
                *minus.param_mut(p) -= h;
                let fd = (plus.t_base_flange(&q).unwrap() * point
                    - minus.t_base_flange(&q).unwrap() * point)
                    / (2.0 * h);
                let an = k.derivative(p).point_velocity(&at.coords);
                assert!(
                    (fd - an).norm() < 1e-4 * (1.0 + an.norm()),
                    "{convention:?} {p}: fd {fd} analytic {an}"
                );
                // The orientation derivative, from the difference of two flange axes.
                let e = Vector3::new(0.2, 0.3, 0.9);
                let fd_rot = (plus.t_base_flange(&q).unwrap().rotation * e
                    - minus.t_base_flange(&q).unwrap().rotation * e)
                    / (2.0 * h);
                let an_rot = k.derivative(p).omega.cross(&(k.t_base_flange.rotation * e));
                assert!(
                    (fd_rot - an_rot).norm() < 1e-6,
                    "{convention:?} {p} rotation"
                );
            }
            // Joint readings act like theta offsets.
            for j in 0..6 {
                let h = 1e-7;
                let mut qp = q.clone();
                qp[j] += h;
                let mut qm = q.clone();
                qm[j] -= h;
                let fd = (r.t_base_flange(&qp).unwrap() * point
                    - r.t_base_flange(&qm).unwrap() * point)
                    / (2.0 * h);
                let an = k.d_joint(j).point_velocity(&at.coords);
                assert!((fd - an).norm() < 1e-4 * (1.0 + an.norm()), "q{j}");
            }
        }
    }

    #[test]
    fn bad_joint_input_is_refused() {
        let r = robot(DhConvention::StandardDh);
        assert_eq!(
            r.t_base_flange(&[0.0; 5]),
            Err(KinematicsError::JointCount {
                expected: 6,
                got: 5
            })
        );
        assert_eq!(
            r.t_base_flange(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
            Err(KinematicsError::NotFinite { joint: 3 })
        );
    }

    #[test]
    fn parameter_names_parse() {
        assert_eq!(
            KinParam::parse("theta4", 6),
            Ok(KinParam {
                joint: 3,
                kind: KinParamKind::ThetaOffset
            })
        );
        assert_eq!(KinParam::parse("alpha2", 6).unwrap().to_string(), "alpha2");
        assert!(KinParam::parse("d7", 6).is_err());
        assert!(KinParam::parse("x1", 6).is_err());
        assert!(KinParam::parse("a", 6).is_err());
    }
}
