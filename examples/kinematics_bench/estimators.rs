//! The estimators the bench compares (SCP only, MAP over every kinematic parameter, the
//! selected model) and the planned campaign they are run on.

use super::*;

/// The priors are the cell's tolerances: a uniform error of up to 0.05 degrees / 0.5 mm has a
/// standard deviation of that over the square root of three; the jig's holes are Gaussian.
pub(crate) fn priors() -> PriorOptions {
    PriorOptions {
        angle_std_deg: MAX_ANGLE_ERROR_DEG / 3f64.sqrt(),
        length_std_mm: MAX_LENGTH_ERROR_MM / 3f64.sqrt(),
        jig_hole_std_mm: Some(JIG_SIGMA_MM),
        ..PriorOptions::default()
    }
}

pub(crate) fn scp_only() -> MlOptions {
    MlOptions::default()
}

pub(crate) fn map_all(robot: &RobotModel, jig: bool) -> MlOptions {
    let mut opts = MlOptions {
        priors: Some(priors()),
        estimate_jig_geometry: jig,
        ..MlOptions::default()
    };
    opts.params
        .extend(robot.all_params().into_iter().map(ParamId::Kin));
    opts
}

/// SCP only, MAP with every DH parameter, and the model selection's choice: (scp, map, chosen,
/// chosen name).
pub(crate) fn three_ways(b: &Bench, data: &CalibrationData, jig: bool) -> (f64, f64, f64, String) {
    let robot = &b.cell.robot_nominal;
    let scp = b.solved_mm(
        data,
        &MlOptions {
            estimate_jig_geometry: jig,
            ..scp_only()
        },
    );
    let map = b.solved_mm(data, &map_all(robot, jig));
    let base = MlOptions {
        priors: Some(priors()),
        estimate_jig_geometry: jig,
        ..MlOptions::default()
    };
    let (chosen, name) = match select_kinematics(data, &base, &default_candidates(robot), MIN_GAIN)
    {
        Ok(sel) => {
            let scores: Vec<String> = sel
                .scores
                .iter()
                .map(|s| format!("{} {:.4}", s.name, s.held_out_rms_mm.unwrap_or(f64::NAN)))
                .collect();
            println!(
                "  held-out (leave one placement out) RMS, mm: {}",
                scores.join(", ")
            );
            let c = sel.chosen();
            let mut opts = base.clone();
            opts.params
                .extend(c.kinematics.iter().map(|k| ParamId::Kin(*k)));
            (b.solved_mm(data, &opts), c.name.clone())
        }
        Err(e) => {
            eprintln!("  model selection failed: {e}");
            (f64::NAN, "-".into())
        }
    };
    (scp, map, chosen, name)
}

/// The planned whole-arm campaign of a bench cell: 6 placements x 15 poses (the taught pose
/// and 14 chosen viewpoints each), designed on the nominal model, and its prediction.
pub(crate) struct Planned {
    pub(crate) model: PointErrorModel,
    pub(crate) spec: ModelSpec,
    pub(crate) fixed: Vec<Vec<Vec<f64>>>,
    pub(crate) poses: Vec<Vec<Vec<f64>>>,
    pub(crate) predicted: f64,
    pub(crate) design: scpcal::core::plan::whole_arm::WholeArmDesign,
}

pub(crate) fn plan_campaign(b: &Bench) -> Planned {
    let state = b.nominal_state(CALIBRATION);
    let names: Vec<String> = b.cell.truth.placements[..CALIBRATION]
        .iter()
        .map(|p| p.name.clone())
        .collect();
    let model = PointErrorModel::new(
        &state,
        &names,
        ml::NoiseModel::default(),
        &priors(),
        &b.workspace(),
    )
    .expect("prediction model");
    let spec = full_model(&model, true);
    let fixed: Vec<Vec<Vec<f64>>> = (0..CALIBRATION)
        .map(|p| vec![b.cell.truth.placements[p].taught_joints_rad.clone()])
        .collect();
    let d = design(&model, &spec, &fixed, &b.candidates, 15).expect("design");
    let poses: Vec<Vec<Vec<f64>>> = (0..CALIBRATION)
        .map(|p| {
            let mut v = fixed[p].clone();
            v.extend(d.chosen[p].iter().map(|&i| b.candidates[p][i].clone()));
            v
        })
        .collect();
    let predicted = d
        .curve
        .iter()
        .find(|c| c.placements == CALIBRATION && c.poses_per_placement == 15)
        .map(|c| c.predicted_mm)
        .unwrap_or(f64::NAN);
    Planned {
        model,
        spec,
        fixed,
        poses,
        predicted,
        design: d,
    }
}

pub(crate) fn configs_of(poses: &[Vec<Vec<f64>>]) -> Vec<(usize, Vec<f64>)> {
    poses
        .iter()
        .enumerate()
        .flat_map(|(p, qs)| qs.iter().map(move |q| (p, q.clone())))
        .collect()
}
