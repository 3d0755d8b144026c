//! Maximum a posteriori: the priors of `identify::prior` inside the ML estimator.

use super::*;
use crate::core::identify::prior::PriorOptions;
use crate::core::sim::{SimCell, SimConfig};

fn seed_data() -> CalibrationData {
    SimCell::new(&SimConfig::default())
        .unwrap()
        .seeded_dataset()
        .unwrap()
}

fn with_all_kinematics(data: &CalibrationData, priors: Option<PriorOptions>) -> MlOptions {
    let mut opts = MlOptions {
        priors,
        ..MlOptions::default()
    };
    opts.params.extend(
        data.robot_nominal
            .all_params()
            .into_iter()
            .map(ParamId::Kin),
    );
    opts
}

/// Wrist-only data cannot see the first joints: without priors they are held; with priors
/// every parameter is estimated, the invisible ones keep (about) their prior spread and the
/// SCP comes out as without them.
#[test]
fn with_priors_nothing_is_held_and_what_the_data_cannot_see_keeps_its_prior() {
    let data = seed_data();
    let ml = solve(&data, &with_all_kinematics(&data, None)).unwrap();
    assert!(
        ml.held
            .iter()
            .any(|h| matches!(h.unknown, Unknown::Param(ParamId::Kin(_)))),
        "pure ML holds some kinematic parameters on wrist-only data"
    );
    let map = solve(
        &data,
        &with_all_kinematics(&data, Some(PriorOptions::default())),
    )
    .unwrap();
    assert!(
        map.held.iter().all(|h| h.reason == HeldReason::NotSelected),
        "{:?}",
        map.held
    );
    let ratios = map.prior_ratios();
    assert_eq!(ratios.len(), 24);
    let d1 = ratios.iter().find(|r| r.name == "d1").unwrap();
    assert!(d1.ratio > 0.9, "d1: {d1:?}");
    assert!((d1.prior_std - 0.5).abs() < 1e-12);
    // Some parameter is known far better than its prior (the wrist moves).
    assert!(ratios.iter().any(|r| r.ratio < 0.7), "{ratios:?}");
    assert!(ratios.iter().all(|r| r.ratio <= 1.0 + 1e-9), "{ratios:?}");
    // The SCP origin's spread is no larger than with the SCP alone by much.
    let scp_only = solve(&data, &MlOptions::default()).unwrap();
    assert!(map.variance_factor.is_finite());
    assert!(map.sensor_origin_error_mm() < 3.0 * scp_only.sensor_origin_error_mm() + 0.5);
}

/// A prior far tighter than any data pins the kinematics at nominal: the MAP estimate is the
/// SCP-only estimate.
#[test]
fn a_tight_prior_gives_the_scp_only_answer() {
    let data = seed_data();
    let tight = PriorOptions {
        angle_std_deg: 1e-9,
        length_std_mm: 1e-9,
        ..PriorOptions::default()
    };
    let map = solve(&data, &with_all_kinematics(&data, Some(tight))).unwrap();
    let scp_only = solve(&data, &MlOptions::default()).unwrap();
    let a = map.state.t_flange_sensor.0;
    let b = scp_only.state.t_flange_sensor.0;
    for i in 0..6 {
        assert!(
            (a[i] - b[i]).abs() < 1e-4,
            "component {i}: {} vs {}",
            a[i],
            b[i]
        );
    }
    for r in map.prior_ratios() {
        assert!(r.ratio > 0.99 && r.ratio <= 1.0 + 1e-9, "{r:?}");
    }
}

#[test]
fn a_bad_prior_is_refused_by_name() {
    let data = seed_data();
    let mut priors = PriorOptions::default();
    priors.per_param.insert("d7".into(), 1.0);
    let e = solve(&data, &with_all_kinematics(&data, Some(priors))).unwrap_err();
    assert!(matches!(e, MlError::Prior(_)), "{e}");
    assert!(e.to_string().contains("d7"), "{e}");
}
