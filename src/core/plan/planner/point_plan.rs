//! The `scp-and-kinematics` objective inside the planner: the poses are chosen to minimise the
//! predicted point error over the workspace the configuration names ([`super::super::point_error`],
//! greedy as in [`super::super::whole_arm`]) of a MAP estimate of the SCP and every DH parameter (and
//! the jig's holes when the jig is estimated), not a sum of variances of unlike parameters;
//! and the plan says how many placements and poses reach `target_point_error_mm` at 90 %
//! confidence over cells drawn from the priors ([`super::super::point_error_quantile`]).
//!
//! The workspace is a list of joint readings where the cell scans: `[plan]
//! workspace_poses_deg`, and the reachable scan poses drawn in `[plan.workspace_box]`
//! ([`super::super::workspace`]), both when both are given; neither: every placement's fixed poses,
//! the taught ones. Points of the sheet are measured at each (`workspace_points_yz_mm`; absent: three across the middle of the
//! field of view at mid stand-off).

use super::super::point_error::{ModelSpec, PointErrorError, PointErrorModel, Workspace};
use super::super::whole_arm::{curve, design_with_totals, full_model, CampaignSize};
use super::super::workspace::{box_poses, BoxContext, WorkspaceBoxError};
use super::request::PlanRequest;
use crate::core::identify::ml::MlState;
use crate::core::identify::ParamId;

/// What a plan predicts for the point error, mm.
#[derive(Debug, Clone, PartialEq)]
pub struct PointErrorPlan {
    /// Configurations and sheet points per configuration of the workspace.
    pub workspace_poses: usize,
    pub workspace_points: usize,
    /// How many of `workspace_poses` were drawn in `[plan.workspace_box]` and reached, of how
    /// many drawn (both 0 without a box).
    pub workspace_from_box: usize,
    pub workspace_box_drawn: usize,
    /// Predicted RMS point error over the workspace after the best rigid alignment, the whole
    /// plan, SCP and every DH parameter (MAP) identified.
    pub predicted_mm: f64,
    /// Its 90 % quantile over cells drawn from the priors (and noise draws).
    pub p90_mm: f64,
    /// The same with only the SCP identified.
    pub scp_only_mm: f64,
    pub target_mm: Option<f64>,
    /// The smallest campaign (fewest poses, then placements) of the curve predicted to reach
    /// the target at 90 % confidence (its `p90_mm`); `None` without a target or when the plan's size does not reach it.
    pub needed: Option<CampaignSize>,
    /// The first `p` placements with the first `k` poses each (fixed ones, then the chosen
    /// ones in the order they were chosen).
    pub curve: Vec<CampaignSize>,
}

/// The prediction model of a request, built once.
#[derive(Debug, Clone)]
pub struct PointErrorSetup {
    model: PointErrorModel,
    spec: ModelSpec,
    workspace: PlanWorkspace,
}

fn radians(q: &[f64]) -> Vec<f64> {
    q.iter().map(|v| v.to_radians()).collect()
}

/// The workspace of a request, and how much of it the box gave.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanWorkspace {
    pub workspace: Workspace,
    /// Configurations drawn in `[plan.workspace_box]` and reached (0 without a box).
    pub from_box: usize,
    /// Scan poses drawn in the box (0 without a box).
    pub box_drawn: usize,
}

/// The workspace of a request: `workspace_poses_deg`, then the box's reachable scan poses;
/// neither given, every placement's fixed poses.
pub fn plan_workspace(req: &PlanRequest) -> Result<PlanWorkspace, WorkspaceBoxError> {
    let o = &req.options;
    let mut configs_rad: Vec<Vec<f64>> = o.workspace_poses_deg.iter().map(|q| radians(q)).collect();
    let (mut from_box, mut box_drawn) = (0, 0);
    if let Some(b) = &o.workspace_box {
        let starts: Vec<Vec<f64>> = req
            .placements
            .iter()
            .map(|p| p.taught_rad.clone())
            .collect();
        let ctx = BoxContext {
            robot: &req.robot,
            t_flange_sensor: &req.t_flange_sensor.to_isometry(),
            fov: &req.fov,
            starts_rad: &starts,
            joint_min_rad: &req.joint_min_rad,
            joint_max_rad: &req.joint_max_rad,
        };
        let drawn = box_poses(&ctx, b)?;
        from_box = drawn.configs_rad.len();
        box_drawn = drawn.drawn;
        configs_rad.extend(drawn.configs_rad);
    }
    if configs_rad.is_empty() {
        configs_rad = req
            .placements
            .iter()
            .flat_map(|p| p.fixed_rad.iter().cloned())
            .collect();
    }
    let points_in_sensor = if o.workspace_points_yz_mm.is_empty() {
        let z = 0.5 * (req.fov.z_min_mm + req.fov.z_max_mm);
        let y = 0.5 * req.fov.y_half_width_mm;
        vec![[0.0, -y, z], [0.0, 0.0, z], [0.0, y, z]]
    } else {
        o.workspace_points_yz_mm
            .iter()
            .map(|[y, z]| [0.0, *y, *z])
            .collect()
    };
    Ok(PlanWorkspace {
        workspace: Workspace {
            configs_rad,
            points_in_sensor,
        },
        from_box,
        box_drawn,
    })
}

fn fixed_of(req: &PlanRequest) -> Vec<Vec<Vec<f64>>> {
    req.placements.iter().map(|p| p.fixed_rad.clone()).collect()
}

impl PointErrorSetup {
    /// `state`: the nominal robot, SCP and jig, and the placements' jig poses.
    /// `workspace`: [`plan_workspace`] of `req`.
    pub fn new(
        req: &PlanRequest,
        state: &MlState,
        names: &[String],
        workspace: PlanWorkspace,
    ) -> Result<PointErrorSetup, PointErrorError> {
        let model =
            PointErrorModel::new(state, names, req.noise, &req.priors, &workspace.workspace)?;
        let spec = full_model(&model, req.estimate_jig);
        Ok(PointErrorSetup {
            model,
            spec,
            workspace,
        })
    }

    /// The chosen candidates per placement (indices into `candidates[p]`, in the order chosen).
    pub fn select(
        &self,
        req: &PlanRequest,
        candidates: &[Vec<Vec<f64>>],
    ) -> Result<Vec<Vec<usize>>, PointErrorError> {
        let totals: Vec<usize> = req
            .placements
            .iter()
            .map(|p| p.fixed_rad.len() + p.add)
            .collect();
        Ok(
            design_with_totals(&self.model, &self.spec, &fixed_of(req), candidates, &totals)?
                .chosen,
        )
    }

    /// The prediction of a selection.
    pub fn summarise(
        &self,
        req: &PlanRequest,
        candidates: &[Vec<Vec<f64>>],
        selection: &[Vec<usize>],
    ) -> Result<PointErrorPlan, PointErrorError> {
        let fixed = fixed_of(req);
        let mut configs = Vec::new();
        for (p, f) in fixed.iter().enumerate() {
            configs.extend(f.iter().map(|q| (p, q.clone())));
            if let (Some(s), Some(c)) = (selection.get(p), candidates.get(p)) {
                configs.extend(s.iter().filter_map(|&i| c.get(i)).map(|q| (p, q.clone())));
            }
        }
        let a = self.model.information(&configs)?;
        let used = vec![true; fixed.len()];
        let predicted_mm = self.model.predicted_rms_mm(&a, &self.spec, &used)?;
        let p90_mm = self.model.predicted_p90_mm(&a, &self.spec, &used)?;
        let scp_only = ModelSpec {
            params: ParamId::SENSOR_ALL.to_vec(),
            estimate_jig_geometry: self.spec.estimate_jig_geometry,
        };
        let scp_only_mm = self.model.predicted_rms_mm(&a, &scp_only, &used)?;
        let mut padded: Vec<Vec<usize>> = selection.to_vec();
        padded.resize(fixed.len(), Vec::new());
        let curve = curve(&self.model, &self.spec, &fixed, candidates, &padded)?;
        let target_mm = req.options.target_point_error_mm;
        let needed = target_mm.and_then(|t| {
            curve
                .iter()
                .filter(|c| c.p90_mm <= t)
                .min_by_key(|c| (c.placements * c.poses_per_placement, c.placements))
                .copied()
        });
        let w = &self.workspace;
        Ok(PointErrorPlan {
            workspace_poses: w.workspace.configs_rad.len(),
            workspace_points: w.workspace.points_in_sensor.len(),
            workspace_from_box: w.from_box,
            workspace_box_drawn: w.box_drawn,
            predicted_mm,
            p90_mm,
            scp_only_mm,
            target_mm,
            needed,
            curve,
        })
    }
}
