//! The planner end to end on the default simulated cell.

use super::*;
use crate::core::identify::ml::{NoiseModel, Unknown};
use crate::core::identify::observability::IdentifiabilityOptions;
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::ParamId;
use crate::core::plan::candidates::CandidateError;
use crate::core::plan::point_plan::PointErrorPlan;
use crate::core::sim::{SimCell, SimConfig};
use rand::seq::SliceRandom;
use rand::SeedableRng;

/// The planning request of the default simulated cell: its taught poses, the jig where the
/// nominal model puts it from the cell's `t_sensor_jig_at_taught`, wrist moves.
fn request(cell: &SimCell, add: usize, candidates: usize) -> PlanRequest {
    let n = cell.robot_nominal.joint_count();
    let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
    PlanRequest {
        robot: cell.robot_nominal.clone(),
        t_flange_sensor: cell.t_flange_sensor_nominal,
        jig: cell.jig_nominal.clone(),
        fov: cell.fov,
        joint_min_rad: vec![-3.0; n],
        joint_max_rad: vec![3.0; n],
        noise: NoiseModel::default(),
        params: ParamId::SENSOR_ALL.to_vec(),
        options: PlanOptions::default(),
        identifiability: IdentifiabilityOptions::default(),
        priors: PriorOptions::default(),
        estimate_jig: false,
        placements: cell
            .config
            .placements
            .iter()
            .zip(&cell.truth.placements)
            .enumerate()
            .map(|(i, (c, t))| {
                let taught = t.taught_joints_rad.clone();
                let t_base_jig = cell.robot_nominal.t_base_flange(&taught).unwrap()
                    * t_flange_sensor
                    * c.t_sensor_jig_at_taught.to_isometry();
                PlacementRequest {
                    name: c.name.clone(),
                    t_base_jig,
                    fixed_rad: vec![taught.clone()],
                    taught_rad: taught,
                    add,
                    moved_joints: vec![3, 4, 5],
                    range_rad: [6.0f64, 6.0, 20.0].map(f64::to_radians).to_vec(),
                    candidates,
                    seed: 10 + i as u64,
                    whole_arm: false,
                }
            })
            .collect(),
    }
}

#[test]
fn a_plan_has_the_taught_pose_first_and_only_visible_poses_within_limits() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let req = request(&cell, 6, 120);
    let plan = plan(&req).unwrap();
    assert_eq!(plan.placements.len(), 3);
    for (p, r) in plan.placements.iter().zip(&req.placements) {
        assert_eq!(p.poses_rad.len(), 7);
        assert_eq!(p.poses_rad[0], r.taught_rad);
        assert!(p.visible.iter().all(|v| *v), "{:?}", p.visible);
        for q in &p.poses_rad {
            for (j, v) in q.iter().enumerate() {
                assert!(*v >= req.joint_min_rad[j] && *v <= req.joint_max_rad[j]);
            }
            // Only the wrist moves.
            assert_eq!(q[..3], r.taught_rad[..3]);
        }
    }
    let pred = &plan.prediction;
    assert_eq!(pred.poses, 21);
    assert!(pred.sensor_std.iter().all(|s| s.is_some()));
    assert!(pred.condition_number.is_finite() && pred.condition_number > 1.0);
    let design = plan.design.as_ref().unwrap();
    assert!(design.value <= design.greedy_value);
}

#[test]
fn the_plan_beats_random_selections_from_the_same_candidates() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let prepared = Prepared::new(&request(&cell, 6, 200)).unwrap();
    let (selection, _) = prepared.select().unwrap();
    let planned = prepared.criterion_value(&selection).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut random: Vec<f64> = (0..40)
        .map(|_| {
            let s: Vec<Vec<usize>> = (0..prepared.placements())
                .map(|p| {
                    let mut idx: Vec<usize> = (0..prepared.candidates(p).len()).collect();
                    idx.shuffle(&mut rng);
                    idx.truncate(prepared.quota(p));
                    idx
                })
                .collect();
            prepared.criterion_value(&s).unwrap()
        })
        .collect();
    random.sort_by(f64::total_cmp);
    assert!(
        planned < random[0],
        "planned {planned} vs best random {}",
        random[0]
    );
}

#[test]
fn bad_inputs_get_named_errors() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    // A taught pose that does not see the jig.
    let mut req = request(&cell, 6, 50);
    req.placements[1].t_base_jig.translation.vector.z += 2000.0;
    match plan(&req) {
        Err(PlanError::Candidates {
            placement,
            source: CandidateError::TaughtNotVisible(_),
        }) => assert_eq!(placement, "B"),
        other => panic!("{other:?}"),
    }
    // No feasible candidate: moves so large that none keeps the jig in view.
    let mut req = request(&cell, 6, 20);
    req.placements[0].range_rad = vec![3.0; 3];
    req.options.draws_per_candidate = 1;
    req.options.fov_margin_mm = 60.0;
    assert!(matches!(
        plan(&req),
        Err(PlanError::Candidates {
            source: CandidateError::NoFeasibleCandidate { .. },
            ..
        })
    ));
    // The taught pose outside the limits.
    let mut req = request(&cell, 6, 20);
    req.joint_max_rad[4] = req.placements[2].taught_rad[4] - 0.1;
    assert!(matches!(
        plan(&req),
        Err(PlanError::Candidates {
            source: CandidateError::TaughtOutsideLimits { joint: 5 },
            ..
        })
    ));
    let mut req = request(&cell, 6, 20);
    req.placements.clear();
    assert_eq!(plan(&req), Err(PlanError::NoPlacements));
    let mut req = request(&cell, 6, 20);
    req.placements[0].fixed_rad.clear();
    assert!(matches!(plan(&req), Err(PlanError::Placement { .. })));
}

/// `moved_joints = "all"` with the `scp-and-kinematics` objective: whole-arm candidates,
/// the selection minimising the predicted point error, whose curve falls with the poses,
/// and the campaign size that reaches a target the plan itself reached.
#[test]
fn whole_arm_plan_predicts_the_point_error_and_the_campaign_it_takes() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let mut req = request(&cell, 5, 40);
    for p in &mut req.placements {
        p.whole_arm = true;
    }
    req.options.objective = Objective::ScpAndKinematics;
    let plan = plan(&req).unwrap();
    let pe = plan.point_error.clone().expect("a point-error prediction");
    assert_eq!(pe.workspace_poses, 3, "the taught poses");
    assert!(pe.predicted_mm > 0.0 && pe.predicted_mm <= pe.scp_only_mm * (1.0 + 1e-9));
    let last = pe.curve.last().unwrap();
    assert_eq!((last.placements, last.poses_per_placement), (3, 6));
    assert!((last.predicted_mm - pe.predicted_mm).abs() < 1e-9 * pe.predicted_mm);
    let first_full = pe.curve.iter().find(|c| c.placements == 3).unwrap();
    assert!(last.predicted_mm <= first_full.predicted_mm);
    assert!(pe.needed.is_none(), "no target, no answer");
    for (p, r) in plan.placements.iter().zip(&req.placements) {
        assert_eq!(p.poses_rad.len(), 6);
        assert_eq!(p.poses_rad[0], r.taught_rad);
        // Whole-arm: some pose moves a base or shoulder joint.
        assert!(p.poses_rad[1..].iter().any(
            |q| (q[0] - r.taught_rad[0]).abs() > 1e-3 || (q[1] - r.taught_rad[1]).abs() > 1e-3
        ));
    }
    assert!(pe.p90_mm > pe.predicted_mm, "a quantile above the mean");
    req.options.target_point_error_mm = Some(last.p90_mm);
    let again = plan_again(&req);
    let needed = again
        .needed
        .expect("the plan's own 90 % figure is reachable");
    assert!(needed.p90_mm <= last.p90_mm);
    // The mean is not a promise: a target at the plan's mean is not reached at 90 %.
    req.options.target_point_error_mm = Some(last.predicted_mm);
    assert!(plan_again(&req)
        .needed
        .is_none_or(|n| n.p90_mm <= last.predicted_mm));
    req.options.target_point_error_mm = Some(-1.0);
    assert!(matches!(super::plan(&req), Err(PlanError::Options(_))));
}

fn plan_again(req: &PlanRequest) -> PointErrorPlan {
    plan(req).unwrap().point_error.unwrap()
}

#[test]
fn wrist_moves_cannot_determine_upper_arm_errors_and_the_plan_says_so() {
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let mut req = request(&cell, 4, 60);
    let a2 = crate::core::robot::KinParam::parse("a2", 6).unwrap();
    req.params.push(ParamId::Kin(a2));
    req.options.objective = Objective::ScpAndKinematics;
    let plan = plan(&req).unwrap();
    assert!(plan
        .undeterminable
        .iter()
        .any(|h| h.unknown == Unknown::Param(ParamId::Kin(a2))));
    assert!(plan
        .prediction
        .held
        .iter()
        .any(|h| h.unknown == Unknown::Param(ParamId::Kin(a2))));
    assert!(plan.prediction.sensor_std.iter().all(|s| s.is_some()));
}

/// `[plan.workspace_box]` around where the simulated cell's taught poses put the sheet: the
/// workspace is the box's reachable scan poses (with the listed ones too), each putting the
/// sheet's middle inside the box, and the plan reports their point error.
#[test]
fn a_workspace_box_around_the_cell_is_drawn_reached_and_predicted() {
    use crate::core::plan::point_plan::plan_workspace;
    use crate::core::plan::workspace::{sheet_middle_in_base, WorkspaceBox};
    use crate::core::pose::Pose6;
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let mut req = request(&cell, 3, 30);
    for p in &mut req.placements {
        p.whole_arm = true;
    }
    req.options.objective = Objective::ScpAndKinematics;
    let t_flange_sensor = req.t_flange_sensor.to_isometry();
    let middles: Vec<_> = req
        .placements
        .iter()
        .map(|p| sheet_middle_in_base(&req.robot, &t_flange_sensor, &req.fov, &p.taught_rad))
        .collect::<Option<_>>()
        .unwrap();
    let lo = [0, 1, 2].map(|k| middles.iter().map(|m| m[k]).fold(f64::INFINITY, f64::min) - 30.0);
    let hi = [0, 1, 2].map(|k| {
        middles
            .iter()
            .map(|m| m[k])
            .fold(f64::NEG_INFINITY, f64::max)
            + 30.0
    });
    let t0 = req
        .robot
        .t_base_flange(&req.placements[0].taught_rad)
        .unwrap()
        * t_flange_sensor;
    let r = Pose6::from_isometry(&t0);
    let b = WorkspaceBox {
        min_mm: lo,
        max_mm: hi,
        sensor_rxyz_deg: [r.rx, r.ry, r.rz],
        tilt_deg: 10.0,
        poses: 24,
        seed: 1,
    };
    req.options.workspace_box = Some(b.clone());
    let w = plan_workspace(&req).unwrap();
    assert_eq!(w.box_drawn, 24);
    assert!(w.from_box >= 12, "{} of 24 reached", w.from_box);
    assert_eq!(w.workspace.configs_rad.len(), w.from_box, "no listed poses");
    for q in &w.workspace.configs_rad {
        let m = sheet_middle_in_base(&req.robot, &t_flange_sensor, &req.fov, q).unwrap();
        assert!(
            (0..3).all(|k| m[k] >= lo[k] - 1e-3 && m[k] <= hi[k] + 1e-3),
            "{m:?}"
        );
    }
    let pe = plan(&req)
        .unwrap()
        .point_error
        .expect("a point-error prediction");
    assert_eq!(
        (
            pe.workspace_poses,
            pe.workspace_from_box,
            pe.workspace_box_drawn
        ),
        (w.from_box, w.from_box, 24)
    );
    assert!(
        pe.predicted_mm > 0.0 && pe.predicted_mm.is_finite(),
        "{pe:?}"
    );
    assert!(pe.predicted_mm <= pe.scp_only_mm * (1.0 + 1e-9));

    // Listed poses and the box: both.
    req.options.workspace_poses_deg = vec![req.placements[1]
        .taught_rad
        .iter()
        .map(|v| v.to_degrees())
        .collect()];
    let both = plan_workspace(&req).unwrap();
    assert_eq!(both.workspace.configs_rad.len(), w.from_box + 1);

    // Far out of reach: the plan refuses it by name.
    req.options.workspace_box = Some(WorkspaceBox {
        min_mm: [9000.0; 3],
        max_mm: [9100.0; 3],
        ..b
    });
    let e = plan(&req).unwrap_err().to_string();
    assert!(e.contains("workspace_box: only 0 of 24 scan poses"), "{e}");
}
