//! `scpcal plan`: the poses a configured campaign will measure and the accuracy they predict,
//! before the robot moves. The same code the daemon runs (`daemon::plan`).

use super::{EXIT_CONFIG, EXIT_FAILURE};
use crate::daemon::config::{self, ConfigError};
use crate::daemon::plan::{plan_campaign, PlanSetupError};
use crate::format::plan::{JigPoseSource, PlanFile, PlanFileError};
use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct PlanArgs {
    /// The daemon's configuration file (see config/scpcal.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// The campaign to plan (default: the configured default campaign).
    #[arg(long)]
    pub campaign: Option<String>,
    /// Plan this placement alone (its poses, and the accuracy it would give by itself).
    #[arg(long)]
    pub placement: Option<String>,
    /// Print the plan file (protocol/plan.md) instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanCliError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("cannot plan: {0}")]
    Plan(#[from] PlanSetupError),
    #[error(transparent)]
    File(#[from] PlanFileError),
    #[error("writing the plan: {0}")]
    Output(#[from] std::io::Error),
}

impl PlanCliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            // Everything the planner refuses comes from the configuration.
            PlanCliError::Config(_) | PlanCliError::Plan(_) => EXIT_CONFIG,
            PlanCliError::File(_) | PlanCliError::Output(_) => EXIT_FAILURE,
        }
    }
}

pub fn run(args: &PlanArgs, out: &mut dyn Write) -> Result<(), PlanCliError> {
    let settings = config::load(&args.config)?;
    let campaign = args
        .campaign
        .clone()
        .unwrap_or_else(|| settings.campaign.default.clone());
    let planned = plan_campaign(
        &settings,
        &campaign,
        None,
        args.placement.as_deref(),
        "offline",
    )?;
    if args.json {
        let mut json = planned.file.to_json_string()?;
        json.push('\n');
        out.write_all(json.as_bytes())?;
    } else {
        out.write_all(to_text(&planned.file).as_bytes())?;
        writeln!(out, "\n{}", verify_power_line(&settings, &planned.file))?;
    }
    Ok(())
}

/// What `ctl verify` will detect after this campaign: its first poses at the last placement
/// (where the campaign leaves the jig), the jig standing still, the plan's predicted SCP stds
/// as the calibration's uncertainty.
pub fn verify_power_line(settings: &crate::daemon::config::Settings, f: &PlanFile) -> String {
    use crate::core::verify::{covariance_from_std, pose6, power, CalibratedCell, VERIFY_POSES};
    let Some(last) = f.placements.last() else {
        return "verify: no placement planned".into();
    };
    let poses: Vec<Vec<f64>> = last
        .poses_deg
        .iter()
        .take(VERIFY_POSES)
        .map(|q| q.iter().map(|v| v.to_radians()).collect())
        .collect();
    let std = |name: &str, fallback: f64| {
        f.prediction
            .params
            .iter()
            .find(|p| p.name == format!("sensor.{name}"))
            .map_or(fallback, |p| p.std)
    };
    let names = crate::core::pose::Pose6::NAMES;
    let prior = covariance_from_std(&pose6(std::array::from_fn(|i| {
        std(names[i], if i < 3 { 1.0 } else { 0.1 })
    })));
    let cell = CalibratedCell {
        robot: settings.robot_nominal.clone(),
        t_flange_sensor: settings.t_flange_sensor_nominal,
        jig: settings.jig.clone(),
        noise: settings.noise_model(),
    };
    let t_base_jig = last.t_base_jig.to_isometry();
    match power::fixed_jig_power(&cell, &prior, &poses, &t_base_jig, &settings.verify) {
        Ok(p) => format!(
            "verify ({} poses at placement {}, the jig left there): {}",
            poses.len(),
            last.name,
            power::describe(&p)
        ),
        Err(e) => format!("verify at placement {}: no power figure ({e})", last.name),
    }
}

fn source_name(s: JigPoseSource) -> &'static str {
    match s {
        JigPoseSource::Configured => "configured t_sensor_jig_at_taught",
        JigPoseSource::SimulatedCell => "assumed from the simulated cell",
        JigPoseSource::Default => "assumed: centred in the field of view",
        JigPoseSource::Measured => "measured",
    }
}

/// The plan as tables for people.
pub fn to_text(f: &PlanFile) -> String {
    let mut s = String::new();
    let criterion = match f.criterion {
        crate::core::plan::Criterion::A => "A-optimal",
        crate::core::plan::Criterion::Ds => "D_s-optimal",
    };
    let objective = match f.objective {
        crate::core::plan::Objective::Scp => "the SCP",
        crate::core::plan::Objective::ScpAndKinematics => {
            "the predicted point error over the workspace (SCP and every DH parameter, MAP)"
        }
    };
    let _ = writeln!(
        s,
        "plan for campaign `{}` ({}): {criterion} on {objective}, angles at a {:.0} mm lever arm; \
         noise {} mm, {} deg",
        f.campaign, f.stage, f.lever_arm_mm, f.noise.sensor_sigma_mm, f.noise.joint_sigma_deg
    );
    for p in &f.placements {
        let j = &p.t_base_jig;
        let _ = writeln!(
            s,
            "\nplacement {}: {} poses ({} given, {} chosen from {} candidates), travel {:.1} deg",
            p.name,
            p.poses_deg.len(),
            p.fixed,
            p.poses_deg.len() - p.fixed,
            p.candidates,
            p.travel_deg
        );
        let _ = writeln!(
            s,
            "  jig ({}): t_base_jig x {:.1} y {:.1} z {:.1} mm, rx {:.1} ry {:.1} rz {:.1} deg \
             (trans-rz-ry-rx)",
            source_name(p.jig_pose_source),
            j.x,
            j.y,
            j.z,
            j.rx,
            j.ry,
            j.rz
        );
        let joints = p.poses_deg.first().map_or(0, Vec::len);
        let mut header = String::from("     #");
        for k in 0..joints {
            let _ = write!(header, " {:>9}", format!("j{}/deg", k + 1));
        }
        let _ = writeln!(s, "{header}");
        for (k, q) in p.poses_deg.iter().enumerate() {
            let mut line = format!("  {:>4}", k + 1);
            for v in q {
                let _ = write!(line, " {v:>9.3}");
            }
            let mut notes = Vec::new();
            if k == 0 {
                notes.push("taught");
            } else if k < p.fixed {
                notes.push("given");
            }
            if !p.visible.get(k).copied().unwrap_or(false) {
                notes.push("NOT predicted to see the jig");
            }
            if !notes.is_empty() {
                let _ = write!(line, "  {}", notes.join(", "));
            }
            let _ = writeln!(s, "{line}");
        }
    }
    let pr = &f.prediction;
    let _ = writeln!(s, "\nprediction from {} poses:", pr.poses);
    let _ = writeln!(s, "  {:<14} {:>10}", "parameter", "std");
    for p in &pr.params {
        let _ = writeln!(s, "  {:<14} {:>10.4} {}", p.name, p.std, p.unit);
    }
    let mm = |v: Option<f64>| v.map_or("not determined".to_string(), |v| format!("{v:.4} mm"));
    let _ = writeln!(
        s,
        "  SCP origin std {}; all six at the lever arm {}",
        mm(pr.sensor_origin_std_mm),
        mm(pr.sensor_combined_std_mm)
    );
    let _ = writeln!(
        s,
        "  condition number {}",
        pr.condition_number
            .map_or("infinite".to_string(), |c| format!("{c:.1}"))
    );
    for h in &pr.held {
        let _ = writeln!(s, "  held: {}: {}", h.name, h.reason);
    }
    for h in &pr.undeterminable {
        let _ = writeln!(s, "  no candidate can determine {}: {}", h.name, h.reason);
    }
    if let Some(t) = pr.target_sensor_std_mm {
        let _ = writeln!(s, "  target SCP origin std {t} mm");
    }
    if let Some(w) = &pr.warning {
        let _ = writeln!(s, "warning: {w}");
    }
    if let Some(e) = &f.point_error {
        let _ = writeln!(
            s,
            "\npredicted point error over the workspace ({} poses x {} sheet points, RMS after \
             the best rigid alignment): {:.3} mm with the SCP and every DH parameter (MAP) \
             on average over cells{}, {:.3} mm with the SCP only",
            e.workspace_poses,
            e.workspace_points_per_pose,
            e.predicted_mm,
            e.p90_mm.map_or(String::new(), |q| format!(
                ", {q:.3} mm or better on 90 % of cells"
            )),
            e.scp_only_mm
        );
        match (e.target_point_error_mm, &e.needed) {
            (Some(t), Some(n)) => {
                let _ = writeln!(
                    s,
                    "  target {t} mm at 90 % confidence: reached with {} placements x {} poses \
                     ({:.3} mm or better on 90 % of cells, {:.3} mm on average)",
                    n.placements,
                    n.poses_per_placement,
                    n.p90_mm.unwrap_or(n.predicted_mm),
                    n.predicted_mm
                );
            }
            (Some(t), None) => {
                let _ = writeln!(
                    s,
                    "  target {t} mm: not reached at 90 % confidence by this plan's placements and poses"
                );
            }
            (None, _) => {}
        }
    }
    s
}
