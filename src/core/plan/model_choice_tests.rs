use super::*;
use crate::core::data::Sample;
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::selection::default_candidates;
use crate::core::plan::viewpoints::{draw_viewpoints, ViewpointContext, ViewpointRanges};
use crate::core::robot::DhJointDeg;
use crate::core::sim::{SimCell, SimConfig};
use rand::SeedableRng;

/// A campaign of `poses` whole-arm viewpoints at each of the default cell's three placements,
/// measured with the cell's noise (seeded).
fn whole_arm_data(config: &SimConfig, poses: usize, seed: u64) -> CalibrationData {
    let cell = SimCell::new(config).unwrap();
    let t_fs = cell.t_flange_sensor_nominal.to_isometry();
    let (lo, hi) = (vec![-3.0; 6], vec![3.0; 6]);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut samples = Vec::new();
    for (p, pl) in cell.truth.placements.iter().enumerate() {
        let ctx = ViewpointContext {
            robot: &cell.robot_nominal,
            t_flange_sensor: &t_fs,
            jig: &cell.jig_nominal,
            t_base_jig: &pl.t_base_jig,
            fov: &cell.fov,
            taught_rad: &pl.taught_joints_rad,
            joint_min_rad: &lo,
            joint_max_rad: &hi,
            extraction: &crate::core::profile::ExtractionSettings::default(),
            gate: &crate::core::five_point::FivePointTolerances::default(),
            sensor_sigma_mm: 0.05,
        };
        let views = draw_viewpoints(
            &ctx,
            &ViewpointRanges::default(),
            poses,
            1,
            100 * poses,
            &mut rng,
        )
        .unwrap();
        for (k, v) in views.iter().enumerate() {
            if let Some(points) = cell.measure(p, &v.joints_rad, &mut rng) {
                samples.push(Sample {
                    id: format!("{}-{k:02}", pl.name),
                    placement: p,
                    joints_rad: cell.read_joints(&v.joints_rad, &mut rng),
                    points,
                });
            }
        }
    }
    CalibrationData {
        robot_nominal: cell.robot_nominal.clone(),
        jig: cell.jig_nominal.clone(),
        t_flange_sensor_nominal: cell.t_flange_sensor_nominal,
        placements: cell
            .truth
            .placements
            .iter()
            .map(|p| p.name.clone())
            .collect(),
        samples,
    }
}

fn base() -> MlOptions {
    MlOptions {
        priors: Some(PriorOptions::default()),
        estimate_jig_geometry: true,
        ..MlOptions::default()
    }
}

fn choice(data: &CalibrationData) -> PredictedChoice {
    choose_by_predicted_error(
        data,
        &base(),
        &default_candidates(&data.robot_nominal),
        DEFAULT_PREDICTED_GAIN,
    )
    .unwrap()
    .0
}

/// The default cell's arm is off by up to 0.8 mm / 0.05 degrees in its first three joints:
/// whole-arm data see it, the evidence puts the priors' scale near what they state, and a
/// kinematic model is chosen; the same campaign on an arm built exactly to its drawing shows
/// no kinematic error beyond the noise, and SCP only is chosen.
#[test]
fn an_arm_off_its_drawing_gets_kinematics_and_an_exact_one_does_not() {
    let off = whole_arm_data(&SimConfig::default(), 12, 3);
    let c = choice(&off);
    assert_eq!(c.scores.len(), 4);
    assert_ne!(c.chosen().name, "scp", "{c:?}");
    let s = c.spread;
    assert!(s.kin_prior_scale > 0.3 && s.kin_prior_scale < 5.0, "{s:?}");
    assert!(
        s.determined_kin_directions > 3.0 && s.determined_kin_directions < s.kin_params as f64,
        "{s:?}"
    );
    let scp = c.scores[0].predicted_mm.unwrap();
    assert!(c.chosen().predicted_mm.unwrap() < scp * (1.0 - DEFAULT_PREDICTED_GAIN));
    // The largest model's own risk on this cell is its prediction (its distance to itself is
    // 0); SCP only, whose held kinematics are off by up to 0.8 mm, is estimated worse on it.
    let all = &c.scores[3];
    let (risk, predicted) = (all.cell_risk_mm.unwrap(), all.predicted_mm.unwrap());
    assert!(
        (risk - predicted).abs() < 1e-6 * predicted,
        "{risk} vs {predicted}"
    );
    assert!(c.scores[0].cell_risk_mm.unwrap() > risk, "{:?}", c.scores);

    let exact = SimConfig {
        robot_errors: vec![
            DhJointDeg {
                theta_offset: 0.0,
                d: 0.0,
                a: 0.0,
                alpha: 0.0
            };
            6
        ],
        ..SimConfig::default()
    };
    let c = choice(&whole_arm_data(&exact, 12, 3));
    assert_eq!(c.chosen().name, "scp", "{c:?}");
    assert!(c.spread.kin_prior_scale < 0.5, "{:?}", c.spread);
}

/// Noise 1.5 times the stated: the variance scale the choice works with is about 2.25.
#[test]
fn the_noise_scale_follows_the_residuals() {
    let noisy = SimConfig {
        sensor_sigma_mm: 0.075,
        ..SimConfig::default()
    };
    let c = choice(&whole_arm_data(&noisy, 12, 5));
    let v = c.spread.noise_variance_scale;
    assert!(v > 1.8 && v < 2.8, "{v}");
}

#[test]
fn without_priors_there_is_no_choice() {
    let data = whole_arm_data(&SimConfig::default(), 4, 7);
    let e = choose_by_predicted_error(
        &data,
        &MlOptions::default(),
        &default_candidates(&data.robot_nominal),
        DEFAULT_PREDICTED_GAIN,
    )
    .unwrap_err();
    assert_eq!(e, ChoiceError::NoPriors);
}

#[test]
fn scp_only_wins_ties_and_failed_predictions() {
    let s = |name: &str, v: Option<f64>| PredictedScore {
        name: name.into(),
        kinematics: vec![],
        predicted_mm: v,
        cell_risk_mm: None,
        error: None,
    };
    let scores = vec![s("scp", Some(1.0)), s("a", Some(0.96)), s("b", None)];
    assert_eq!(choose(&scores, 0.05), 0);
    assert_eq!(choose(&scores, 0.0), 1);
    let scores = vec![s("scp", Some(1.0)), s("a", Some(0.9)), s("b", Some(0.5))];
    assert_eq!(choose(&scores, 0.05), 2);
    assert_eq!(choose(&[s("scp", None), s("a", Some(0.1))], 0.05), 0);
}
