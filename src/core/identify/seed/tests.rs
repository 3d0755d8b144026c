use super::*;
use crate::core::identify::testkit::{perturb_poses, scenario, Scenario};
use crate::core::pose::Pose6;
use crate::core::robot::{KinParam, KinParamKind};
use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::SeedableRng;

fn seed_cell() -> Scenario {
    scenario(3, 7, 15.0, 7)
}

fn kin(joint: usize, kind: KinParamKind) -> ParamId {
    ParamId::Kin(KinParam { joint, kind })
}

fn assert_scp_close(got: &PoseParams, want: &PoseParams, mm: f64, deg: f64) {
    let (g, w) = (Pose6::from_params(got), Pose6::from_params(want));
    for i in 0..6 {
        let tol = if i < 3 { mm } else { deg };
        assert!(
            (g.component(i) - w.component(i)).abs() < tol,
            "{}: got {} want {}",
            Pose6::NAMES[i],
            g.component(i),
            w.component(i)
        );
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let cell = seed_cell();
    let params = [
        ParamId::SENSOR_ALL.to_vec(),
        vec![
            kin(3, KinParamKind::ThetaOffset),
            kin(1, KinParamKind::A),
            kin(4, KinParamKind::Alpha),
            kin(5, KinParamKind::D),
        ],
    ]
    .concat();
    let problem = Problem {
        data: &cell.data,
        t_sensor_jig: &cell.t_sensor_jig,
        params: &params,
        pairs: vec![],
    };
    let e = Estimate {
        robot: cell.data.robot_nominal.clone(),
        sensor: cell.data.t_flange_sensor_nominal,
    };
    let analytic = problem.origins(&e, true).unwrap();
    for (c, p) in params.iter().enumerate() {
        let h = if p.is_angle() { 1e-7 } else { 1e-5 };
        let mut delta = DVector::zeros(params.len());
        delta[c] = h;
        let plus = problem.origins(&e.add(&params, &delta), false).unwrap();
        let minus = problem.origins(&e.add(&params, &(-delta)), false).unwrap();
        for (i, o) in analytic.iter().enumerate() {
            let fd = (plus[i].x - minus[i].x) / (2.0 * h);
            let an: Vector3<f64> = o.jacobian.column(c).into();
            assert!(
                (fd - an).norm() < 1e-5 * (1.0 + an.norm()),
                "{p} sample {i}: fd {fd} analytic {an}"
            );
            assert!((o.x - plus[i].x).norm() < 1.0);
        }
    }
}

#[test]
fn the_step_points_downhill() {
    // The sign convention: one undamped step from the nominal SCP lowers the cost by orders of
    // magnitude, and a step of the opposite sign raises it.
    let cell = seed_cell();
    let params = ParamId::SENSOR_ALL;
    let pairs = check_inputs(&cell.data, &cell.t_sensor_jig, &params).unwrap();
    let problem = Problem {
        data: &cell.data,
        t_sensor_jig: &cell.t_sensor_jig,
        params: &params,
        pairs,
    };
    let e = Estimate {
        robot: cell.data.robot_nominal.clone(),
        sensor: cell.data.t_flange_sensor_nominal,
    };
    let lin = problem.linearise(&e).unwrap();
    assert!(lin.cost > 1.0, "nominal must be visibly off: {}", lin.cost);
    let step = solve_step(&lin.ctc, &lin.ctdx, 0.0).unwrap().unwrap();
    let after = problem.cost(&e.add(&params, &step)).unwrap();
    let wrong_way = problem.cost(&e.add(&params, &(-&step))).unwrap();
    assert!(after < 1e-2 * lin.cost, "{} -> {after}", lin.cost);
    assert!(wrong_way > lin.cost);
    // And the cost function agrees with its definition.
    let t_fs = e.sensor.to_isometry();
    let x: Vec<Vector3<f64>> = cell
        .data
        .samples
        .iter()
        .zip(&cell.t_sensor_jig)
        .map(|(s, t)| jig_origin_base(&e.robot, &t_fs, &s.joints_rad, t).unwrap())
        .collect();
    let by_hand: f64 = (0..21)
        .filter(|i| i % 7 != 0)
        .map(|i| (x[i] - x[i / 7 * 7]).norm_squared())
        .sum();
    assert!((by_hand - lin.cost).abs() < 1e-9 * by_hand);
}

#[test]
fn noise_free_data_give_the_true_scp() {
    let cell = seed_cell();
    let r = identify(
        &cell.data,
        &cell.t_sensor_jig,
        &ParamId::SENSOR_ALL,
        &SeedOptions::default(),
    )
    .unwrap();
    assert!(r.converged(), "{:?}", r.stop);
    assert_scp_close(&r.t_flange_sensor, &cell.t_flange_sensor_true, 1e-6, 1e-6);
    assert!(r.final_cost_mm2 < 1e-12, "{}", r.final_cost_mm2);
    assert!(r.initial_cost_mm2 > 1.0);
    assert_eq!(r.equations, 3 * 18);
    assert_eq!(r.cost_history_mm2.len(), r.iterations + 1);
    assert!(r.iterations < 15, "{}", r.iterations);
    assert!(r
        .cost_history_mm2
        .windows(2)
        .all(|w| w[1] <= w[0] * (1.0 + 1e-12)));
    assert_eq!(r.robot, cell.data.robot_nominal, "kinematics not asked for");
}

#[test]
fn noise_free_data_give_a_joint_offset_with_the_scp() {
    // The true robot's joint 5 reads 0.3° off; the wrist moves make that visible.
    let mut cell = seed_cell();
    let offset = 0.3f64.to_radians();
    let truth = {
        let mut r = cell.robot_true.clone();
        r.joints[4].theta_offset_rad += offset;
        r
    };
    // Re-derive the observations with the true robot: t_sensor_jig = (t_base_sensor)⁻¹·t_base_jig.
    let t_fs = cell.t_flange_sensor_true.to_isometry();
    for (s, pose) in cell.data.samples.iter().zip(cell.t_sensor_jig.iter_mut()) {
        *pose = (truth.t_base_flange(&s.joints_rad).unwrap() * t_fs).inverse()
            * cell.t_base_jig[s.placement];
    }
    let theta5 = kin(4, KinParamKind::ThetaOffset);
    let params = [ParamId::SENSOR_ALL.to_vec(), vec![theta5]].concat();
    let r = identify(
        &cell.data,
        &cell.t_sensor_jig,
        &params,
        &SeedOptions::default(),
    )
    .unwrap();
    assert!(r.converged(), "{:?}", r.stop);
    assert!(r.final_cost_mm2 < 1e-12, "{}", r.final_cost_mm2);
    assert!((r.robot.joints[4].theta_offset_rad - offset).abs() < 1e-9);
    assert_scp_close(&r.t_flange_sensor, &cell.t_flange_sensor_true, 1e-6, 1e-6);
}

#[test]
fn unobservable_direction_needs_damping() {
    // Joint 6's offset and the SCP's rz are one and the same rotation about the flange axis.
    let cell = seed_cell();
    let params = [
        ParamId::SENSOR_ALL.to_vec(),
        vec![kin(5, KinParamKind::ThetaOffset)],
    ]
    .concat();
    let undamped = SeedOptions {
        lambda: 0.0,
        ..SeedOptions::default()
    };
    assert_eq!(
        identify(&cell.data, &cell.t_sensor_jig, &params, &undamped),
        Err(SeedError::Singular)
    );
    let r = identify(
        &cell.data,
        &cell.t_sensor_jig,
        &params,
        &SeedOptions::default(),
    )
    .unwrap();
    assert!(r.converged(), "{:?}", r.stop);
    assert!(r.final_cost_mm2 < 1e-12);
    // Only the combination is determined: turning the flange by theta6 and the SCP back by
    // the same rotation is the same sensor pose. The identified pair must be that pose.
    let theta6 = r.robot.joints[5].theta_offset_rad;
    assert!(theta6.abs() > 1e-6, "the damped step moves both: {theta6}");
    let equivalent = Iso3::rotation(Vector3::z() * theta6) * r.t_flange_sensor.to_isometry();
    assert_scp_close(
        &PoseParams::from_isometry(&equivalent),
        &cell.t_flange_sensor_true,
        1e-6,
        1e-6,
    );
}

/// An independent reference: Gauss-Newton on the stacked differences with a central-difference
/// Jacobian, its own residual code, SVD solves and step halving.
fn reference_minimum(
    data: &CalibrationData,
    poses: &[Iso3],
    start: PoseParams,
) -> (PoseParams, f64) {
    let residuals = |v: &[f64; 6]| -> Vec<f64> {
        let t_fs = PoseParams(*v).to_isometry();
        let x: Vec<Point3<f64>> = data
            .samples
            .iter()
            .zip(poses)
            .map(|(s, t)| {
                data.robot_nominal.t_base_flange(&s.joints_rad).unwrap()
                    * t_fs
                    * t
                    * Point3::origin()
            })
            .collect();
        let mut r = Vec::new();
        for p in 0..data.placements.len() {
            let idx: Vec<usize> = (0..data.samples.len())
                .filter(|i| data.samples[*i].placement == p)
                .collect();
            for i in &idx[1..] {
                r.extend((x[*i] - x[idx[0]]).iter());
            }
        }
        r
    };
    let cost = |v: &[f64; 6]| residuals(v).iter().map(|r| r * r).sum::<f64>();
    let mut v = start.0;
    for _ in 0..200 {
        let r0 = DVector::from_vec(residuals(&v));
        let mut jac = DMatrix::zeros(r0.len(), 6);
        for k in 0..6 {
            let h = if k < 3 { 1e-4 } else { 1e-6 };
            let (mut vp, mut vm) = (v, v);
            vp[k] += h;
            vm[k] -= h;
            let col =
                (DVector::from_vec(residuals(&vp)) - DVector::from_vec(residuals(&vm))) / (2.0 * h);
            jac.set_column(k, &col);
        }
        let step = jac.svd(true, true).solve(&(-&r0), 1e-14).unwrap();
        let c0 = cost(&v);
        let mut t = 1.0;
        let next = loop {
            let cand: [f64; 6] = std::array::from_fn(|k| v[k] + t * step[k]);
            if cost(&cand) <= c0 || t < 1e-6 {
                break cand;
            }
            t /= 2.0;
        };
        let moved = (0..6).map(|k| (next[k] - v[k]).abs()).fold(0.0, f64::max);
        v = next;
        if moved < 1e-13 {
            break;
        }
    }
    (PoseParams(v), cost(&v))
}

#[test]
fn noisy_data_reach_the_true_least_squares_minimum() {
    let cell = seed_cell();
    let mut rng = StdRng::seed_from_u64(42);
    let noisy = perturb_poses(&cell.t_sensor_jig, 0.05, 0.05f64.to_radians(), &mut rng);
    let r = identify(
        &cell.data,
        &noisy,
        &ParamId::SENSOR_ALL,
        &SeedOptions::default(),
    )
    .unwrap();
    assert!(r.converged(), "{:?}", r.stop);
    // The reference starts elsewhere: the truth pushed the other way from the nominal.
    let mut start = cell.t_flange_sensor_true;
    for k in 0..6 {
        start.0[k] += cell.t_flange_sensor_true.0[k] - cell.data.t_flange_sensor_nominal.0[k];
    }
    let (reference, reference_cost) = reference_minimum(&cell.data, &noisy, start);
    assert!(
        reference_cost > 1e-3,
        "noise must leave a residual: {reference_cost}"
    );
    assert_scp_close(&r.t_flange_sensor, &reference, 1e-6, 1e-6);
    assert!(
        r.final_cost_mm2 <= reference_cost * (1.0 + 1e-10),
        "seed {} vs reference {reference_cost}",
        r.final_cost_mm2
    );
    // Noise moves the estimate off the truth (the seed's weakness, geometry.md).
    let off = (r.t_flange_sensor.translation() - cell.t_flange_sensor_true.translation()).norm();
    assert!(off > 1e-3, "{off}");
}

#[test]
fn iteration_limit_is_reported_not_an_error() {
    let cell = seed_cell();
    let options = SeedOptions {
        max_iterations: 1,
        ..SeedOptions::default()
    };
    let r = identify(
        &cell.data,
        &cell.t_sensor_jig,
        &ParamId::SENSOR_ALL,
        &options,
    )
    .unwrap();
    assert_eq!(r.stop, SeedStop::MaxIterations);
    assert!(!r.converged());
    assert_eq!(r.iterations, 1);
    assert!(r.final_cost_mm2 < r.initial_cost_mm2);
}

#[test]
fn bad_input_is_refused() {
    let cell = seed_cell();
    let (data, poses) = (&cell.data, &cell.t_sensor_jig);
    let o = SeedOptions::default();
    let all = ParamId::SENSOR_ALL;
    assert_eq!(identify(data, poses, &[], &o), Err(SeedError::NoParameters));
    for bad in [
        SeedOptions { lambda: -1.0, ..o },
        SeedOptions {
            lambda: f64::NAN,
            ..o
        },
        SeedOptions {
            step_tolerance: f64::INFINITY,
            ..o
        },
    ] {
        assert!(matches!(
            identify(data, poses, &all, &bad),
            Err(SeedError::BadOptions(_))
        ));
    }
    assert_eq!(
        identify(data, poses, &[ParamId::Sensor(0), ParamId::Sensor(0)], &o),
        Err(SeedError::DuplicateParameter(ParamId::Sensor(0)))
    );
    assert!(matches!(
        identify(data, poses, &[kin(6, KinParamKind::D)], &o),
        Err(SeedError::UnknownParameter { joints: 6, .. })
    ));
    assert!(matches!(
        identify(data, poses, &[ParamId::Sensor(6)], &o),
        Err(SeedError::UnknownParameter { .. })
    ));
    assert_eq!(
        identify(data, &poses[1..], &all, &o),
        Err(SeedError::PoseCount {
            expected: 21,
            got: 20
        })
    );
    // A placement left with one sample.
    let mut one = data.clone();
    one.samples.retain(|s| s.placement != 1 || s.id == "B-03");
    let keep: Vec<Iso3> = data
        .samples
        .iter()
        .zip(poses)
        .filter(|(s, _)| s.placement != 1 || s.id == "B-03")
        .map(|(_, p)| *p)
        .collect();
    let err = identify(&one, &keep, &all, &o).unwrap_err();
    assert_eq!(
        err,
        SeedError::TooFewSamples {
            placement: "B".into(),
            count: 1
        }
    );
    assert!(err.to_string().contains("placement B has 1 usable sample"));
    // A placement with no samples at all is simply absent.
    let mut none = data.clone();
    none.samples.retain(|s| s.placement != 1);
    let keep: Vec<Iso3> = data
        .samples
        .iter()
        .zip(poses)
        .filter(|(s, _)| s.placement != 1)
        .map(|(_, p)| *p)
        .collect();
    assert!(identify(&none, &keep, &all, &o).unwrap().converged());
    let mut empty = data.clone();
    empty.samples.clear();
    assert_eq!(identify(&empty, &[], &all, &o), Err(SeedError::NoSamples));
    let mut short = data.clone();
    short.samples[4].joints_rad.pop();
    assert!(matches!(
        identify(&short, poses, &all, &o),
        Err(SeedError::Kinematics { ref sample, source: KinematicsError::JointCount { expected: 6, got: 5 } }) if sample == "A-05"
    ));
    let mut nan = data.clone();
    nan.samples[2].joints_rad[3] = f64::NAN;
    assert!(matches!(
        identify(&nan, poses, &all, &o),
        Err(SeedError::Kinematics {
            source: KinematicsError::NotFinite { joint: 4 },
            ..
        })
    ));
    let mut bad_poses = poses.clone();
    bad_poses[8].translation.vector.y = f64::INFINITY;
    assert_eq!(
        identify(data, &bad_poses, &all, &o),
        Err(SeedError::NotFinite {
            what: "sample B-02: t_sensor_jig".into()
        })
    );
    let mut bad_nominal = data.clone();
    bad_nominal.t_flange_sensor_nominal.0[1] = f64::NAN;
    assert!(matches!(
        identify(&bad_nominal, poses, &all, &o),
        Err(SeedError::NotFinite { .. })
    ));
    let mut bad_index = data.clone();
    bad_index.samples[0].placement = 9;
    assert!(matches!(
        identify(&bad_index, poses, &all, &o),
        Err(SeedError::PlacementIndex {
            index: 9,
            count: 3,
            ..
        })
    ));
}
