//! Stage two: the cross-field checks of a parsed file ([`Settings::from_raw`]), section by
//! section; the campaigns' own checks are in [`super::campaigns`].

use super::campaigns::campaign_from_raw;
use super::field_path::{finite, key, FieldPath, PathSeg, Problem};
use super::raw::{RawConfig, RawEstimator, RawJig};
use super::settings::{PlacementSettings, PoseSource, Settings};
use super::{KinematicsMode, Method};
use crate::core::fov::SensorFov;
use crate::core::identify::ml::RobustLoss;
use crate::core::identify::prior::{PriorError, PriorOptions};
use crate::core::identify::ParamId;
use crate::core::jig::{Jig, JigError};
use crate::core::plan::workspace::{box_poses, BoxContext, WorkspaceBox, WorkspaceBoxError};
use crate::core::pose::PoseParams;
use crate::core::pose::POSE_CONVENTION;
use crate::core::robot::{DhJoint, RobotModel};
use crate::devices::robot::{AnyRobot, MotionLimits};
use crate::devices::sensor;
use std::collections::BTreeMap;

impl RawEstimator {
    /// The kinematics mode and the priors the identification uses (`None`: maximum
    /// likelihood), checked against the parameter list and the robot.
    fn kinematic_model(
        &self,
        params: &[ParamId],
        robot: &RobotModel,
    ) -> Result<(KinematicsMode, Option<PriorOptions>), Problem> {
        let at = |field: &str| FieldPath::at(&[key("estimator"), key(field)]);
        if self.kinematics == KinematicsMode::None {
            if let Some(k) = params.iter().find(|p| matches!(p, ParamId::Kin(_))) {
                return Err((
                    at("params"),
                    format!("kinematics = \"none\" but `{k}` is a kinematic parameter"),
                ));
            }
        }
        let map = self.use_priors || self.kinematics.is_select();
        if map && self.method != Method::Ml {
            let field = if self.use_priors {
                "use_priors"
            } else {
                "kinematics"
            };
            return Err((at(field), "applies to method = \"ml\" only".into()));
        }
        self.priors.validate(robot).map_err(|e| {
            let field = match &e {
                PriorError::NotPositive { name, .. } | PriorError::UnknownParam { name, .. }
                    if !["angle_std_deg", "length_std_mm", "jig_hole_std_mm"]
                        .contains(&name.as_str()) =>
                {
                    FieldPath::at(&[key("estimator"), key("priors"), key("per_param"), key(name)])
                }
                PriorError::NotPositive { name, .. } | PriorError::UnknownParam { name, .. } => {
                    FieldPath::at(&[key("estimator"), key("priors"), key(name)])
                }
            };
            (field, e.to_string())
        })?;
        Ok((self.kinematics, map.then(|| self.priors.clone())))
    }
}

impl Settings {
    /// Cross-field validation of a parsed file.
    pub fn from_raw(raw: RawConfig) -> Result<Settings, Problem> {
        let n = raw.robot.joints.len();
        let robot_path = [key("robot")];
        if n == 0 {
            return Err((
                FieldPath::at(&[key("robot"), key("joints")]),
                "at least one joint is needed".into(),
            ));
        }
        for (i, j) in raw.robot.joints.iter().enumerate() {
            for (name, v) in [
                ("theta_offset", j.theta_offset),
                ("d", j.d),
                ("a", j.a),
                ("alpha", j.alpha),
            ] {
                finite(
                    &[key("robot"), key("joints"), PathSeg::Index(i), key(name)],
                    name,
                    v,
                )?;
            }
        }
        for (field, limits) in [
            ("joint_min_deg", &raw.robot.joint_min_deg),
            ("joint_max_deg", &raw.robot.joint_max_deg),
        ] {
            if limits.len() != n {
                return Err((
                    FieldPath::at(&[key("robot"), key(field)]),
                    format!("has {} entries, the robot has {n} joints", limits.len()),
                ));
            }
        }
        for (i, (lo, hi)) in raw
            .robot
            .joint_min_deg
            .iter()
            .zip(&raw.robot.joint_max_deg)
            .enumerate()
        {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err((
                    FieldPath::at(&[key("robot"), key("joint_min_deg"), PathSeg::Index(i)]),
                    format!(
                        "joint {}: limits [{lo}, {hi}] are not a finite, non-empty range",
                        i + 1
                    ),
                ));
            }
        }
        let speed_ok = |v: f64| v.is_finite() && v > 0.0 && v <= 100.0;
        if !speed_ok(raw.robot.max_speed_percent) {
            return Err((
                FieldPath::at(&[key("robot"), key("max_speed_percent")]),
                "must be in (0, 100]".into(),
            ));
        }
        if !speed_ok(raw.robot.speed_percent)
            || raw.robot.speed_percent > raw.robot.max_speed_percent
        {
            return Err((
                FieldPath::at(&[key("robot"), key("speed_percent")]),
                format!(
                    "must be in (0, max_speed_percent = {}]",
                    raw.robot.max_speed_percent
                ),
            ));
        }
        let _ = robot_path;
        let robot_nominal = RobotModel {
            convention: raw.robot.convention,
            joints: raw.robot.joints.iter().map(|j| DhJoint::from(*j)).collect(),
        };
        let limits = MotionLimits {
            joint_min_deg: raw.robot.joint_min_deg.clone(),
            joint_max_deg: raw.robot.joint_max_deg.clone(),
            max_speed_pct: raw.robot.max_speed_percent,
        };
        limits.validate().map_err(|e| {
            (
                FieldPath::at(&[key("robot"), key("joint_min_deg")]),
                e.to_string(),
            )
        })?;

        let jig = jig_from_raw(&raw.jig)?;

        if raw.sensor.pose_convention != POSE_CONVENTION {
            return Err((
                FieldPath::at(&[key("sensor"), key("pose_convention")]),
                format!("must be \"{POSE_CONVENTION}\" (Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx), mm and degrees)"),
            ));
        }
        if !raw.sensor.nominal.is_finite() {
            return Err((
                FieldPath::at(&[key("sensor"), key("nominal")]),
                "all six numbers must be finite".into(),
            ));
        }
        raw.links
            .robot
            .validate()
            .map_err(|e| (FieldPath::at(&[key("links"), key("robot")]), e.to_string()))?;
        raw.links
            .sensor
            .validate()
            .map_err(|e| (FieldPath::at(&[key("links"), key("sensor")]), e.to_string()))?;
        // The seams build their clients from the link sections: built once here (nothing
        // connects yet), so a file `check-config` accepts is one `serve` can start with.
        AnyRobot::from_config(&raw.links.robot, limits.clone())
            .map_err(|e| (FieldPath::at(&[key("links"), key("robot")]), e.to_string()))?;
        sensor::open(&raw.links.sensor)
            .map_err(|e| (FieldPath::at(&[key("links"), key("sensor")]), e.to_string()))?;
        let operator = raw
            .operator
            .validate()
            .map_err(|e| (FieldPath::at(&[key("operator")]), e.to_string()))?;
        let modbus = raw
            .modbus
            .validate()
            .map_err(|e| (FieldPath::at(&[key("modbus")]), e.to_string()))?;
        let opcua = raw
            .opcua
            .validate(cfg!(feature = "opcua"))
            .map_err(|e| (FieldPath::at(&[key("opcua")]), e.to_string()))?;
        raw.sensor.extraction.validate().map_err(|e| {
            (
                FieldPath::at(&[key("sensor"), key("extraction")]),
                e.to_string(),
            )
        })?;
        raw.sensor
            .fov
            .validate()
            .map_err(|e| (FieldPath::at(&[key("sensor"), key("fov")]), e.to_string()))?;

        let noise_ok = |v: f64| v.is_finite() && v > 0.0;
        if !noise_ok(raw.noise.sensor_sigma_mm) {
            return Err((
                FieldPath::at(&[key("noise"), key("sensor_sigma_mm")]),
                "must be a positive number".into(),
            ));
        }
        if !(raw.noise.joint_sigma_deg.is_finite() && raw.noise.joint_sigma_deg >= 0.0) {
            return Err((
                FieldPath::at(&[key("noise"), key("joint_sigma_deg")]),
                "must be zero or positive".into(),
            ));
        }

        let mut params = Vec::new();
        for (i, p) in raw.estimator.params.iter().enumerate() {
            let id = ParamId::parse(p, &robot_nominal).map_err(|m| {
                (
                    FieldPath::at(&[key("estimator"), key("params"), PathSeg::Index(i)]),
                    m,
                )
            })?;
            if params.contains(&id) {
                return Err((
                    FieldPath::at(&[key("estimator"), key("params"), PathSeg::Index(i)]),
                    format!("`{p}` is listed twice"),
                ));
            }
            params.push(id);
        }
        if params.is_empty() {
            return Err((
                FieldPath::at(&[key("estimator"), key("params")]),
                "name at least one parameter".into(),
            ));
        }
        let (kinematics, priors) = raw.estimator.kinematic_model(&params, &robot_nominal)?;
        let robust = crate::solve::parse_robust(&raw.estimator.robust)
            .map_err(|m| (FieldPath::at(&[key("estimator"), key("robust")]), m))?;
        if raw.estimator.method != Method::Ml {
            let ml_only = if robust != RobustLoss::None {
                Some("robust")
            } else if raw.estimator.estimate_jig {
                Some("estimate_jig")
            } else {
                None
            };
            if let Some(field) = ml_only {
                return Err((
                    FieldPath::at(&[key("estimator"), key(field)]),
                    "applies to method = \"ml\" only".into(),
                ));
            }
        }
        if let Some(t) = raw.estimator.target_sensor_std_mm {
            if !noise_ok(t) {
                return Err((
                    FieldPath::at(&[key("estimator"), key("target_sensor_std_mm")]),
                    "must be a positive number".into(),
                ));
            }
        }
        raw.plan.validate().map_err(|e| {
            let mut path = vec![key("plan")];
            path.extend(e.field.split('.').map(key));
            (FieldPath(path), e.message)
        })?;
        if !(raw.campaign.max_h1_disagreement_mm.is_finite()
            && raw.campaign.max_h1_disagreement_mm > 0.0)
        {
            return Err((
                FieldPath::at(&[key("campaign"), key("max_h1_disagreement_mm")]),
                "must be a positive number".into(),
            ));
        }

        raw.acceptance.validate().map_err(|e| {
            let message = e.to_string();
            let field = match e {
                crate::report::verdict::AcceptanceError::NotPositive(k) => k,
                crate::report::verdict::AcceptanceError::BadRange => "variance_factor_range",
            };
            (FieldPath::at(&[key("acceptance"), key(field)]), message)
        })?;
        let verify_at = |(field, message): (&str, String)| {
            (FieldPath::at(&[key("verify"), key(field)]), message)
        };
        raw.verify.options().validate().map_err(verify_at)?;
        let verify_schedule = raw.verify.schedule().map_err(verify_at)?;
        // `serve` opens (and creates) the directory: a path that is already a file, or
        // cannot be looked at, is refused here so `check-config` refuses it too.
        match std::fs::metadata(&raw.state.directory) {
            Ok(m) if !m.is_dir() => {
                return Err((
                    FieldPath::at(&[key("state"), key("directory")]),
                    format!(
                        "{} exists and is not a directory",
                        raw.state.directory.display()
                    ),
                ))
            }
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err((
                    FieldPath::at(&[key("state"), key("directory")]),
                    format!("{}: {e}", raw.state.directory.display()),
                ))
            }
            _ => {}
        }

        let mut campaigns = BTreeMap::new();
        for (name, c) in &raw.campaigns {
            let base = [key("campaigns"), key(name)];
            campaigns.insert(
                name.clone(),
                campaign_from_raw(&base, c, &limits, raw.robot.speed_percent)?,
            );
        }
        if !campaigns.contains_key(&raw.campaign.default) {
            return Err((
                FieldPath::at(&[key("campaign"), key("default")]),
                format!(
                    "no campaign named `{}` under [campaigns]",
                    raw.campaign.default
                ),
            ));
        }

        if let Some(b) = &raw.plan.workspace_box {
            let taught = default_campaign_taught_rad(&campaigns[&raw.campaign.default]);
            check_workspace_box(
                b,
                &robot_nominal,
                &raw.sensor.nominal.to_params(),
                &raw.sensor.fov,
                &taught,
                &limits,
            )?;
        }

        Ok(Settings {
            robot_nominal,
            limits,
            speed_percent: raw.robot.speed_percent,
            jig,
            t_flange_sensor_nominal: raw.sensor.nominal.to_params(),
            fov: raw.sensor.fov,
            extraction: raw.sensor.extraction.clone(),
            links: raw.links,
            operator,
            modbus,
            opcua,
            state_dir: raw.state.directory,
            noise: raw.noise,
            method: raw.estimator.method,
            params,
            robust,
            estimate_jig: raw.estimator.estimate_jig,
            target_sensor_std_mm: raw.estimator.target_sensor_std_mm,
            allow_poor_plan: raw.estimator.allow_poor_plan,
            kinematics,
            priors,
            campaign: raw.campaign,
            campaigns,
            plan: raw.plan,
            sim: raw.sim.unwrap_or_default(),
            acceptance: raw.acceptance,
            verify: raw.verify.options(),
            verify_schedule,
        })
    }
}

fn jig_from_raw(raw: &RawJig) -> Result<Jig, Problem> {
    let path = |k: &str| FieldPath::at(&[key("jig"), key(k)]);
    raw.core_jig().map_err(|e| {
        let field = match e {
            JigError::BadSide(_) => path("side"),
            JigError::BadHeight(_) => path("height"),
            JigError::BadString(id) => FieldPath::at(&[key("jig"), key("strings"), key(id.key())]),
        };
        (field, e.to_string())
    })
}

/// The taught pose of every placement of a campaign (an explicit list's first pose), radians.
fn default_campaign_taught_rad(placements: &[PlacementSettings]) -> Vec<Vec<f64>> {
    placements
        .iter()
        .filter_map(|p| match &p.poses {
            PoseSource::Explicit(poses) => poses.first().cloned(),
            PoseSource::Generated(g) => Some(g.taught_deg.clone()),
        })
        .map(|q| q.iter().map(|v| v.to_radians()).collect())
        .collect()
}

/// `[plan.workspace_box]` must be mostly reachable from the default campaign's taught poses
/// (the planner draws it again from the planned campaign's, and refuses it the same way).
fn check_workspace_box(
    b: &WorkspaceBox,
    robot: &RobotModel,
    t_flange_sensor: &PoseParams,
    fov: &SensorFov,
    taught_rad: &[Vec<f64>],
    limits: &MotionLimits,
) -> Result<(), Problem> {
    let rad = |v: &[f64]| v.iter().map(|d| d.to_radians()).collect::<Vec<f64>>();
    let ctx = BoxContext {
        robot,
        t_flange_sensor: &t_flange_sensor.to_isometry(),
        fov,
        starts_rad: taught_rad,
        joint_min_rad: &rad(&limits.joint_min_deg),
        joint_max_rad: &rad(&limits.joint_max_deg),
    };
    box_poses(&ctx, b).map(|_| ()).map_err(|e| {
        let path = match &e {
            WorkspaceBoxError::Invalid { field, .. } => {
                vec![key("plan"), key("workspace_box"), key(field)]
            }
            WorkspaceBoxError::Unreachable { .. } => vec![key("plan"), key("workspace_box")],
        };
        let message = match e {
            WorkspaceBoxError::Invalid { message, .. } => message,
            other => other.to_string(),
        };
        (FieldPath(path), message)
    })
}
