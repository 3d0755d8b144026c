//! `scpcal plan` and the demo agree on which of the documented default poses see the jig.
//!
//! The demo measures all 21 (the simulated truth sees them); the plan used to mark three of
//! placement C's "not predicted to see the jig" because it judged them against the real field
//! of view with the nominal SCP, which is 2.5 degrees off the true one: those poses are within
//! 1.4 mm of the edge, inside for the truth and just outside for the nominal model. The plan
//! now says "not predicted" only beyond the planning margins it already allows for that error.

use scpcal::core::plan::candidates::{grown_fov, predicted_view};
use scpcal::core::sim::SimCell;
use scpcal::daemon::config::{self, PoseSource, Settings};
use scpcal::daemon::plan::plan_campaign;

const EXAMPLE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"));

fn settings(text: &str) -> Settings {
    config::parse(text, "config/scpcal.toml").unwrap()
}

fn documented_poses(s: &Settings) -> Vec<(String, Vec<Vec<f64>>)> {
    s.campaigns["default"]
        .iter()
        .map(|p| match &p.poses {
            PoseSource::Explicit(v) => (p.name.clone(), v.clone()),
            PoseSource::Generated(_) => panic!("the default campaign lists its poses"),
        })
        .collect()
}

fn rad(deg: &[f64]) -> Vec<f64> {
    deg.iter().map(|d| d.to_radians()).collect()
}

#[test]
fn the_plan_predicts_every_pose_the_simulated_truth_sees() {
    let s = settings(EXAMPLE);
    let cell = SimCell::new(&s.sim).unwrap();
    let poses = documented_poses(&s);
    for (p, (name, list)) in poses.iter().enumerate() {
        for (k, q) in list.iter().enumerate() {
            assert!(
                cell.view(p, &rad(q)).is_ok(),
                "the truth does not see {name}-{:02}",
                k + 1
            );
        }
    }
    let planned = plan_campaign(&s, "default", None, None, "offline").unwrap();
    for p in &planned.file.placements {
        assert_eq!(p.visible.len(), 7);
        assert!(
            p.visible.iter().all(|v| *v),
            "placement {}: {:?}",
            p.name,
            p.visible
        );
    }
}

#[test]
fn the_near_edge_poses_are_outside_for_the_nominal_model_but_within_the_margins() {
    // The three poses of placement C that the old check flagged really are outside the real
    // field of view for the nominal model: the margins, not a changed prediction, decide.
    let s = settings(EXAMPLE);
    let c = &documented_poses(&s)[2].1;
    let t_flange_sensor = s.t_flange_sensor_nominal.to_isometry();
    let taught = rad(&c[0]);
    let t_base_jig = s.robot_nominal.t_base_flange(&taught).unwrap()
        * t_flange_sensor
        * s.sim.placements[2].t_sensor_jig_at_taught.to_isometry();
    let grown = grown_fov(&s.fov, s.plan.fov_margin_mm, s.plan.string_margin);
    let outside_real: Vec<usize> = (0..7)
        .filter(|&k| {
            predicted_view(
                &s.robot_nominal,
                &t_flange_sensor,
                &s.jig,
                &t_base_jig,
                &s.fov,
                &rad(&c[k]),
            )
            .is_err()
        })
        .collect();
    assert_eq!(outside_real, vec![1, 3, 4]);
    for (k, q) in c.iter().enumerate() {
        predicted_view(
            &s.robot_nominal,
            &t_flange_sensor,
            &s.jig,
            &t_base_jig,
            &grown,
            &rad(q),
        )
        .unwrap_or_else(|e| panic!("C-{:02}: {e}", k + 1));
    }
}

#[test]
fn a_pose_far_outside_is_still_flagged_by_plan_and_unseen_by_the_truth() {
    let far = EXAMPLE.replacen(
        "[30.0, 0.0, 10.0, -20.7, -48.1, -0.4]",
        "[30.0, 0.0, 10.0, -20.7, -48.1, 70.0]",
        1,
    );
    assert_ne!(far, EXAMPLE);
    let s = settings(&far);
    let cell = SimCell::new(&s.sim).unwrap();
    assert!(cell
        .view(2, &rad(&[30.0, 0.0, 10.0, -20.7, -48.1, 70.0]))
        .is_err());
    let planned = plan_campaign(&s, "default", None, None, "offline").unwrap();
    let c = &planned.file.placements[2];
    assert_eq!(c.visible, vec![true, false, true, true, true, true, true]);
}
