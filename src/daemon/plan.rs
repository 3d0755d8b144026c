//! From the configuration (and what a campaign has measured) to the core planner, and back to
//! the plan file: the one code path behind `scpcal plan`, the preflight's accuracy check and the
//! poses the daemon generates after each placement's taught pose.
//!
//! Where the planner assumes each jig to be:
//! - before anything is measured: `t_sensor_jig_at_taught` of the placement's `generate`
//!   table; else the built-in simulated cell's placement of the same name (else the same
//!   index); else [`default_t_sensor_jig`]; turned into `t_base_jig` by the nominal robot and
//!   SCP at the taught pose;
//! - once a placement's first sample is saved: nominal robot · nominal SCP · the five-point
//!   pose of that sample (what `core::identify::ml::start_state` starts from).
//!
//! Sequential design: the poses of placement `p` are chosen after its taught pose has been
//! measured, given the samples of the placements before it and the a-priori plan of the ones
//! after it (so the prediction is always of the whole campaign). Only placement `p`'s poses
//! are committed; the later ones are planned again when their turn comes.

use super::config::{PlacementSettings, PoseSource, Settings};
use crate::core::data::CalibrationData;
use crate::core::fov::SensorFov;
use crate::core::identify::ml::{start_state, MlError, NoiseModel};
use crate::core::identify::observability::IdentifiabilityOptions;
use crate::core::plan::{PlacementRequest, Plan, PlanError, PlanRequest};
use crate::core::pose::Pose6;
use crate::format::plan::{JigPoseSource, PlanContext, PlanFile, PlanNoise};

/// Why a configured campaign cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanSetupError {
    #[error("no campaign `{0}` in the configuration")]
    NoCampaign(String),
    #[error("campaign `{campaign}` has no placement `{placement}`")]
    NoPlacement { campaign: String, placement: String },
    #[error("placement {placement}: {message}")]
    Placement { placement: String, message: String },
    #[error("the jig poses cannot be estimated from the samples: {0}")]
    Start(#[from] MlError),
    #[error(transparent)]
    Plan(#[from] PlanError),
}

/// A plan with the file that describes it.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignPlan {
    pub plan: Plan,
    pub file: PlanFile,
}

impl CampaignPlan {
    /// The preflight verdict: a reason to refuse the campaign, unless overridden. It names
    /// the jig poses it assumed when they were not all measured on this cell.
    pub fn refusal(&self, settings: &Settings) -> Option<String> {
        let warning = self.file.prediction.warning.clone()?;
        let assumed: Vec<&str> = self
            .file
            .placements
            .iter()
            .filter(|p| p.jig_pose_source != JigPoseSource::Measured)
            .map(|p| p.name.as_str())
            .collect();
        let basis = if assumed.is_empty() {
            String::new()
        } else {
            format!(
                "; predicted from assumed jig poses (placements {}: see plan.json's \
                 jig_pose_source), not measured on this cell",
                assumed.join(", ")
            )
        };
        (!settings.allow_poor_plan).then(|| {
            format!("{warning} (set estimator.allow_poor_plan = true to measure anyway{basis})")
        })
    }
}

/// The jig pose assumed when nothing is known: the sheet across the strings at mid height,
/// the prism centred across the field of view, halfway between string A and the B-C face at
/// the middle of the stand-off range, strings perpendicular to the sheet.
pub fn default_t_sensor_jig(side_mm: f64, height_mm: f64, fov: &SensorFov) -> Pose6 {
    let mid = 0.5 * (fov.z_min_mm + fov.z_max_mm);
    Pose6 {
        x: -0.5 * height_mm,
        y: 0.0,
        z: mid - 3f64.sqrt() / 4.0 * side_mm,
        rx: 0.0,
        ry: 0.0,
        rz: 0.0,
    }
}

fn rad(q: &[f64]) -> Vec<f64> {
    q.iter().map(|v| v.to_radians()).collect()
}

/// Degrees, rounded to 1e-9 as the plan file writes them (so `30` stays `30` after the radian
/// round trip, and the record's poses are the plan file's).
fn deg(q: &[f64]) -> Vec<f64> {
    q.iter()
        .map(|v| (v.to_degrees() * 1e9).round() / 1e9)
        .collect()
}

/// The request without placements.
fn base_request(settings: &Settings) -> PlanRequest {
    PlanRequest {
        robot: settings.robot_nominal.clone(),
        t_flange_sensor: settings.t_flange_sensor_nominal,
        jig: settings.jig.clone(),
        fov: settings.fov,
        joint_min_rad: rad(&settings.limits.joint_min_deg),
        joint_max_rad: rad(&settings.limits.joint_max_deg),
        noise: NoiseModel {
            sensor_sigma_mm: settings.noise.sensor_sigma_mm,
            joint_sigma_rad: settings.noise.joint_sigma_deg.to_radians(),
        },
        params: settings.params.clone(),
        options: settings.plan.clone(),
        identifiability: IdentifiabilityOptions::default(),
        placements: Vec::new(),
        // The MAP estimate whose point error `scp-and-kinematics` predicts.
        priors: settings.priors.clone().unwrap_or_default(),
        estimate_jig: settings.estimate_jig,
    }
}

/// Where the jig of placement `index` is assumed to be, seen from the sensor at its taught pose.
fn assumed_t_sensor_jig(
    settings: &Settings,
    index: usize,
    placement: &PlacementSettings,
) -> (Pose6, JigPoseSource) {
    if let PoseSource::Generated(g) = &placement.poses {
        if let Some(p) = g.t_sensor_jig_at_taught {
            return (p, JigPoseSource::Configured);
        }
    }
    let sim = &settings.sim.placements;
    let same = sim
        .iter()
        .find(|s| s.name == placement.name)
        .or_else(|| sim.get(index));
    match same {
        Some(s) => (s.t_sensor_jig_at_taught, JigPoseSource::SimulatedCell),
        None => (
            default_t_sensor_jig(settings.jig.side_mm, settings.jig.height_mm, &settings.fov),
            JigPoseSource::Default,
        ),
    }
}

/// The a-priori request of one placement: `poses_deg` are the poses it has so far (the
/// taught pose alone for a generated placement, every pose for an explicit one).
fn a_priori_placement(
    settings: &Settings,
    index: usize,
    placement: &PlacementSettings,
    poses_deg: &[Vec<f64>],
) -> Result<(PlacementRequest, JigPoseSource), PlanSetupError> {
    let bad = |message: String| PlanSetupError::Placement {
        placement: placement.name.clone(),
        message,
    };
    let taught_deg = poses_deg.first().ok_or_else(|| bad("has no pose".into()))?;
    let taught_rad = rad(taught_deg);
    let (t_sensor_jig, source) = assumed_t_sensor_jig(settings, index, placement);
    let t_base_flange = settings
        .robot_nominal
        .t_base_flange(&taught_rad)
        .map_err(|e| bad(format!("taught pose: {e}")))?;
    let t_base_jig =
        t_base_flange * settings.t_flange_sensor_nominal.to_isometry() * t_sensor_jig.to_isometry();
    let mut request = PlacementRequest {
        name: placement.name.clone(),
        t_base_jig,
        taught_rad,
        fixed_rad: poses_deg.iter().map(|q| rad(q)).collect(),
        add: 0,
        moved_joints: Vec::new(),
        range_rad: Vec::new(),
        candidates: 0,
        seed: 0,
        whole_arm: false,
    };
    if let PoseSource::Generated(g) = &placement.poses {
        request.add = g.count.saturating_sub(poses_deg.len());
        request.moved_joints = g.moved_joints.iter().map(|j| j.saturating_sub(1)).collect();
        request.whole_arm = g.whole_arm;
        request.range_rad = rad(&g.range_deg);
        request.candidates = g.candidates;
        request.seed = g.seed;
    }
    Ok((request, source))
}

/// The poses each configured placement starts with: its explicit poses, or its taught pose.
fn configured_poses(placement: &PlacementSettings) -> Vec<Vec<f64>> {
    match &placement.poses {
        PoseSource::Explicit(poses) => poses.clone(),
        PoseSource::Generated(g) => vec![g.taught_deg.clone()],
    }
}

fn finish(
    settings: &Settings,
    request: &PlanRequest,
    campaign: &str,
    stage: String,
    sources: Vec<JigPoseSource>,
) -> Result<CampaignPlan, PlanSetupError> {
    let plan = crate::core::plan::plan(request)?;
    let file = PlanFile::new(
        &plan,
        &PlanContext {
            campaign: campaign.into(),
            stage,
            noise: PlanNoise {
                sensor_sigma_mm: settings.noise.sensor_sigma_mm,
                joint_sigma_deg: settings.noise.joint_sigma_deg,
            },
            sources,
            target_sensor_std_mm: settings.target_sensor_std_mm,
        },
    );
    Ok(CampaignPlan { plan, file })
}

/// Plans a configured campaign before anything is measured. `poses_deg` overrides the poses
/// each placement starts with (the daemon passes its record's, which carry taught poses
/// recorded with `teach`); `only` restricts the plan to one placement.
pub fn plan_campaign(
    settings: &Settings,
    campaign: &str,
    poses_deg: Option<&[Vec<Vec<f64>>]>,
    only: Option<&str>,
    stage: &str,
) -> Result<CampaignPlan, PlanSetupError> {
    let (request, sources) = campaign_request(settings, campaign, poses_deg, only)?;
    finish(settings, &request, campaign, stage.into(), sources)
}

/// The core request [`plan_campaign`] plans, with where each jig pose came from.
pub fn campaign_request(
    settings: &Settings,
    campaign: &str,
    poses_deg: Option<&[Vec<Vec<f64>>]>,
    only: Option<&str>,
) -> Result<(PlanRequest, Vec<JigPoseSource>), PlanSetupError> {
    let placements = settings
        .campaigns
        .get(campaign)
        .ok_or_else(|| PlanSetupError::NoCampaign(campaign.into()))?;
    if let Some(name) = only {
        if !placements.iter().any(|p| p.name == name) {
            return Err(PlanSetupError::NoPlacement {
                campaign: campaign.into(),
                placement: name.into(),
            });
        }
    }
    let mut request = base_request(settings);
    let mut sources = Vec::new();
    for (i, p) in placements.iter().enumerate() {
        if only.is_some_and(|n| n != p.name) {
            continue;
        }
        let poses = match poses_deg.and_then(|all| all.get(i)) {
            Some(poses) => poses.clone(),
            None => configured_poses(p),
        };
        let (r, source) = a_priori_placement(settings, i, p, &poses)?;
        request.placements.push(r);
        sources.push(source);
    }
    Ok((request, sources))
}

/// The prediction of a campaign as the daemon knows it: each placement with a sample in
/// `data` has its jig where that sample located it (`measured`), the others are assumed a
/// priori (and their generated poses chosen) as in [`plan_campaign`]. `poses_deg` are the
/// campaign record's poses per placement; listed poses are predicted as they are. With no
/// sample this is [`plan_campaign`]'s plan. A later placement whose a-priori choice fails is
/// left out, and the stage says so.
pub fn predict_campaign(
    settings: &Settings,
    campaign: &str,
    poses_deg: &[Vec<Vec<f64>>],
    data: &CalibrationData,
    stage: &str,
) -> Result<CampaignPlan, PlanSetupError> {
    let (mut request, mut sources) = campaign_request(settings, campaign, Some(poses_deg), None)?;
    let measured: Vec<usize> = (0..request.placements.len())
        .filter(|p| data.samples_of(*p).next().is_some())
        .collect();
    if !measured.is_empty() {
        let start = start_state(data)?;
        for &p in &measured {
            if let Some(t) = start.t_base_jig_start.get(p) {
                request.placements[p].t_base_jig = *t;
                sources[p] = JigPoseSource::Measured;
            }
        }
    }
    match finish(settings, &request, campaign, stage.into(), sources.clone()) {
        Err(PlanSetupError::Plan(PlanError::Candidates { placement, source }))
            if !measured.is_empty()
                && request
                    .placements
                    .iter()
                    .enumerate()
                    .any(|(i, p)| p.name == placement && !measured.contains(&i)) =>
        {
            let keep = |i: &usize| measured.contains(i);
            let mut only = request.clone();
            only.placements = (0..request.placements.len())
                .filter(keep)
                .map(|i| request.placements[i].clone())
                .collect();
            let kept = (0..sources.len())
                .filter(keep)
                .map(|i| sources[i])
                .collect();
            let stage =
                format!("{stage} (later placements left out: placement {placement}: {source})");
            finish(settings, &only, campaign, stage, kept)
        }
        planned => planned,
    }
}

/// Chooses the remaining poses of placement `current` once its first sample is in `data`.
/// `poses_deg` are the campaign record's poses per placement. Returns the plan (whose
/// placement `current` holds the new poses after its fixed ones) and the new poses in degrees.
pub fn plan_after_first_sample(
    settings: &Settings,
    campaign: &str,
    poses_deg: &[Vec<Vec<f64>>],
    data: &CalibrationData,
    current: usize,
) -> Result<(CampaignPlan, Vec<Vec<f64>>), PlanSetupError> {
    let placements = settings
        .campaigns
        .get(campaign)
        .ok_or_else(|| PlanSetupError::NoCampaign(campaign.into()))?;
    let setting = placements
        .get(current)
        .ok_or_else(|| PlanSetupError::NoPlacement {
            campaign: campaign.into(),
            placement: format!("#{}", current + 1),
        })?;
    let start = start_state(data)?;
    let mut request = base_request(settings);
    let mut sources = Vec::new();
    let mut current_index = None;
    let mut first_sample = String::new();
    // Measured placements: their samples, nothing added (the current one gets its quota).
    for p in 0..=current {
        let samples: Vec<_> = data.samples_of(p).collect();
        let Some(first) = samples.first() else {
            continue;
        };
        let name = data.placements.get(p).cloned().unwrap_or_default();
        let mut r = PlacementRequest {
            name,
            t_base_jig: start.t_base_jig_start[p],
            taught_rad: first.joints_rad.clone(),
            fixed_rad: samples.iter().map(|s| s.joints_rad.clone()).collect(),
            add: 0,
            moved_joints: Vec::new(),
            range_rad: Vec::new(),
            candidates: 0,
            seed: 0,
            whole_arm: false,
        };
        if p == current {
            current_index = Some(request.placements.len());
            first_sample = first.id.clone();
            let PoseSource::Generated(g) = &setting.poses else {
                return Err(PlanSetupError::Placement {
                    placement: setting.name.clone(),
                    message: "its poses are listed, not generated".into(),
                });
            };
            let planned = poses_deg.get(p).map_or(0, Vec::len);
            if let Some(taught) = poses_deg.get(p).and_then(|v| v.first()) {
                r.taught_rad = rad(taught);
            }
            r.add = g.count.saturating_sub(planned.max(1));
            r.moved_joints = g.moved_joints.iter().map(|j| j.saturating_sub(1)).collect();
            r.whole_arm = g.whole_arm;
            r.range_rad = rad(&g.range_deg);
            r.candidates = g.candidates;
            r.seed = g.seed;
        }
        request.placements.push(r);
        sources.push(JigPoseSource::Measured);
    }
    let Some(index) = current_index else {
        return Err(PlanSetupError::Placement {
            placement: setting.name.clone(),
            message: "has no sample to locate the jig from".into(),
        });
    };
    let fixed = request.placements[index].fixed_rad.len();
    // The placements still to come, as planned a priori.
    let measured = request.clone();
    let mut later = Vec::new();
    for (q, p) in placements.iter().enumerate().skip(current + 1) {
        let poses = poses_deg
            .get(q)
            .cloned()
            .unwrap_or_else(|| configured_poses(p));
        later.push(a_priori_placement(settings, q, p, &poses)?);
    }
    let stage = format!("after {first_sample}");
    let with_later = {
        let mut r = measured.clone();
        let mut s = sources.clone();
        for (p, source) in &later {
            r.placements.push(p.clone());
            s.push(*source);
        }
        finish(settings, &r, campaign, stage.clone(), s)
    };
    // A later placement whose a-priori plan fails (its jig pose is only a guess) must not stop
    // this one: plan without the later placements, and say so.
    let planned = match with_later {
        Ok(p) => p,
        Err(PlanSetupError::Plan(PlanError::Candidates { placement, source }))
            if later.iter().any(|(p, _)| p.name == placement) =>
        {
            let stage =
                format!("{stage} (later placements left out: placement {placement}: {source})");
            finish(settings, &measured, campaign, stage, sources)?
        }
        Err(e) => return Err(e),
    };
    let new_poses = planned.plan.placements[index].poses_rad[fixed..]
        .iter()
        .map(|q| deg(q))
        .collect();
    Ok((planned, new_poses))
}
