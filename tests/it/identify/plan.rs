//! The pose planner on the documented configuration and the simulated cell:
//! - planned poses predict a smaller SCP uncertainty than random ones from the same candidates;
//! - the prediction matches the spread of real ML estimates over repeated simulated runs;
//! - every planned pose is inside the limits and predicted visible; bad inputs get named errors;
//! - `scpcal plan` prints tables and the plan file, whose documented example parses.

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use scpcal::cli::plan::{run, PlanArgs, PlanCliError};
use scpcal::core::data::{CalibrationData, Sample};
use scpcal::core::identify::ml::{solve, MlOptions};
use scpcal::core::plan::candidates::{predicted_view, shrunk_fov, CandidateError};
use scpcal::core::plan::{Criterion, Objective, PlanError, Prepared};
use scpcal::core::sim::{SimCell, SimConfig};
use scpcal::daemon::config::{self, PoseSource, Settings};
use scpcal::daemon::plan::{campaign_request, plan_campaign, PlanSetupError};
use scpcal::format::plan::{JigPoseSource, PlanFile};

pub const EXAMPLE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"));

fn settings() -> Settings {
    config::parse(EXAMPLE, "config/scpcal.toml").unwrap()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// `count` random candidates per placement.
fn random_selection(
    prepared: &Prepared,
    count: usize,
    rng: &mut impl rand::Rng,
) -> Vec<Vec<usize>> {
    (0..prepared.placements())
        .map(|p| {
            let mut idx: Vec<usize> = (0..prepared.candidates(p).len()).collect();
            idx.shuffle(rng);
            idx.truncate(count);
            idx
        })
        .collect()
}

/// Sets the candidate seed of every generated placement and moves each simulated jig a little,
/// so every seed is a different cell.
fn seeded_cell(seed: u64) -> Settings {
    let mut s = settings();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    for p in s.sim.placements.iter_mut() {
        let t = &mut p.t_sensor_jig_at_taught;
        t.y += rng.random_range(-5.0..5.0);
        t.z += rng.random_range(-15.0..15.0);
        t.rx += rng.random_range(-4.0..4.0);
        t.ry += rng.random_range(-4.0..4.0);
        t.rz += rng.random_range(-10.0..10.0);
    }
    for placements in s.campaigns.values_mut() {
        for p in placements.iter_mut() {
            if let PoseSource::Generated(g) = &mut p.poses {
                g.seed += seed * 31;
            }
        }
    }
    s
}

#[test]
fn planned_poses_beat_random_ones_from_the_same_candidates() {
    let mut ratios_7 = Vec::new();
    let mut ratios_14 = Vec::new();
    for seed in 1..=4u64 {
        let s = seeded_cell(seed);
        let (request, _) = campaign_request(&s, "planned", None, None).unwrap();
        let prepared = Prepared::new(&request).unwrap();
        let (selection, design) = prepared.select().unwrap();
        let planned = prepared.plan_with(&selection, design.as_ref()).unwrap();
        let figure = |sel: &[Vec<usize>]| {
            let p = prepared.plan_with(sel, None).unwrap().prediction;
            (
                p.sensor_combined_std_mm.unwrap(),
                p.sensor_origin_std_mm.unwrap(),
            )
        };
        let (planned_combined, planned_origin) = figure(&selection);
        let mut rng = rand::rngs::StdRng::seed_from_u64(100 + seed);
        let random_7: Vec<(f64, f64)> = (0..101)
            .map(|_| figure(&random_selection(&prepared, 6, &mut rng)))
            .collect();
        let random_14: Vec<(f64, f64)> = (0..101)
            .map(|_| figure(&random_selection(&prepared, 13, &mut rng)))
            .collect();
        let m7 = median(random_7.iter().map(|f| f.0).collect());
        let m7_origin = median(random_7.iter().map(|f| f.1).collect());
        let m14 = median(random_14.iter().map(|f| f.0).collect());
        println!(
            "cell {seed}: SCP std (six at the lever arm {:.0} mm): planned 7 {planned_combined:.4} mm, \
             median random 7 {m7:.4} mm ({:+.0} %), median random 14 {m14:.4} mm; origin: planned \
             {planned_origin:.4} mm, median random 7 {m7_origin:.4} mm",
            planned.lever_arm_mm,
            100.0 * (planned_combined / m7 - 1.0)
        );
        assert!(planned_combined < m7, "cell {seed}");
        assert!(planned_origin < m7_origin, "cell {seed}");
        ratios_7.push(planned_combined / m7);
        ratios_14.push(planned_combined / m14);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "mean over cells: planned / median random 7 = {:.3}, planned / median random 14 = {:.3}",
        mean(&ratios_7),
        mean(&ratios_14)
    );
}

/// Measures `poses` of placement `p` on the simulated cell.
fn measure(cell: &SimCell, poses: &[Vec<Vec<f64>>], rng: &mut impl rand::Rng) -> CalibrationData {
    let mut samples = Vec::new();
    for (p, placement) in poses.iter().enumerate() {
        for (k, q) in placement.iter().enumerate() {
            let points = cell.measure(p, q, rng).unwrap_or_else(|| {
                panic!(
                    "planned pose {k} of placement {p} does not see the jig in the simulated cell: {:?}",
                    cell.view(p, q).err()
                )
            });
            samples.push(Sample {
                id: format!("{}-{:02}", cell.truth.placements[p].name, k + 1),
                placement: p,
                joints_rad: cell.read_joints(q, rng),
                points,
            });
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

#[test]
fn the_prediction_matches_the_spread_of_repeated_ml_estimates() {
    let s = settings();
    let planned = plan_campaign(&s, "planned", None, None, "offline").unwrap();
    // Only noise in play: the jig as designed, so the ML model is exact.
    let cell = SimCell::new(&SimConfig {
        jig_manufacturing_sigma_mm: 0.0,
        ..s.sim.clone()
    })
    .unwrap();
    let poses: Vec<Vec<Vec<f64>>> = planned
        .plan
        .placements
        .iter()
        .map(|p| p.poses_rad.clone())
        .collect();
    let runs = 200;
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let estimates: Vec<[f64; 6]> = (0..runs)
        .map(|_| {
            let data = measure(&cell, &poses, &mut rng);
            solve(&data, &MlOptions::default())
                .unwrap()
                .state
                .t_flange_sensor
                .0
        })
        .collect();
    let spread: Vec<f64> = (0..6)
        .map(|i| {
            let mean = estimates.iter().map(|e| e[i]).sum::<f64>() / runs as f64;
            let var =
                estimates.iter().map(|e| (e[i] - mean).powi(2)).sum::<f64>() / (runs - 1) as f64;
            let s = var.sqrt();
            if i < 3 {
                s
            } else {
                s.to_degrees()
            }
        })
        .collect();
    let predicted: Vec<f64> = planned
        .plan
        .prediction
        .sensor_std
        .iter()
        .map(|s| s.unwrap())
        .collect();
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    for (what, range) in [("position, mm", 0..3), ("angle, deg", 3..6)] {
        let (p, e) = (rms(&predicted[range.clone()]), rms(&spread[range.clone()]));
        println!(
            "SCP {what}: predicted RMS std {p:.4}, spread of {runs} ML runs {e:.4} (ratio {:.3})",
            e / p
        );
        for i in range {
            println!(
                "  {}: predicted {:.4}, observed {:.4}",
                ["x", "y", "z", "rx", "ry", "rz"][i],
                predicted[i],
                spread[i]
            );
        }
        assert!(
            (e / p - 1.0).abs() < 0.2,
            "{what}: predicted {p}, observed {e}"
        );
    }
}

#[test]
fn every_planned_pose_is_inside_the_limits_and_predicted_visible() {
    let base = settings();
    let mut variants = Vec::new();
    for (criterion, objective, all_joints) in [
        (Criterion::A, Objective::Scp, false),
        (Criterion::Ds, Objective::Scp, false),
        (Criterion::A, Objective::ScpAndKinematics, true),
    ] {
        let mut s = base.clone();
        s.plan.criterion = criterion;
        s.plan.objective = objective;
        if all_joints {
            s.params.extend(
                s.robot_nominal
                    .all_params()
                    .into_iter()
                    .map(scpcal::core::identify::ParamId::Kin),
            );
            for p in s.campaigns.get_mut("planned").unwrap() {
                if let PoseSource::Generated(g) = &mut p.poses {
                    g.moved_joints = vec![1, 2, 3, 4, 5, 6];
                    g.range_deg = vec![2.0, 2.0, 2.0, 6.0, 6.0, 20.0];
                }
            }
        }
        variants.push(s);
    }
    for s in &variants {
        let planned = plan_campaign(s, "planned", None, None, "offline").unwrap();
        let (request, sources) = campaign_request(s, "planned", None, None).unwrap();
        assert!(sources.iter().all(|s| *s == JigPoseSource::SimulatedCell));
        let margin = shrunk_fov(&s.fov, s.plan.fov_margin_mm, s.plan.string_margin);
        for (p, r) in planned.plan.placements.iter().zip(&request.placements) {
            assert_eq!(p.poses_rad.len(), 7);
            assert_eq!(
                p.poses_rad[0], r.taught_rad,
                "the taught pose is measured first"
            );
            for (k, q) in p.poses_rad.iter().enumerate() {
                for (j, v) in q.iter().enumerate() {
                    let deg = v.to_degrees();
                    assert!(
                        deg >= s.limits.joint_min_deg[j] && deg <= s.limits.joint_max_deg[j],
                        "{} pose {k} joint {j}: {deg}",
                        p.name
                    );
                }
                assert!(p.visible[k]);
                if k > 0 {
                    // Independently: visible with the planning margins.
                    predicted_view(
                        &s.robot_nominal,
                        &s.t_flange_sensor_nominal.to_isometry(),
                        &s.jig,
                        &r.t_base_jig,
                        &margin,
                        q,
                    )
                    .unwrap();
                }
            }
        }
        let pred = &planned.plan.prediction;
        println!(
            "{:?} {:?}: SCP origin std {:.4} mm, condition {:.1}, held {:?}",
            planned.plan.criterion,
            planned.plan.objective,
            pred.sensor_origin_std_mm.unwrap(),
            pred.condition_number,
            pred.held
                .iter()
                .map(|h| h.name.as_str())
                .collect::<Vec<_>>()
        );
    }
}

#[test]
fn bad_inputs_get_named_errors() {
    // A taught pose that does not see the jig (the configured jig pose is out of range).
    let bad = EXAMPLE.replacen(
        "moved_joints = [4, 5, 6], range_deg = [6.0, 6.0, 20.0], count = 7, candidates = 500 }",
        "moved_joints = [4, 5, 6], range_deg = [6.0, 6.0, 20.0], count = 7, candidates = 500, t_sensor_jig_at_taught = { x = -40.0, y = 0.0, z = 900.0, rx = 0.0, ry = 0.0, rz = 0.0 } }",
        1,
    );
    assert_ne!(bad, EXAMPLE, "the example changed: update this test");
    let s = config::parse(&bad, "t.toml").unwrap();
    let e = plan_campaign(&s, "planned", None, None, "offline").unwrap_err();
    match &e {
        PlanSetupError::Plan(PlanError::Candidates {
            placement,
            source: CandidateError::TaughtNotVisible(_),
        }) => assert_eq!(placement, "A"),
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("placement A"), "{e}");
    assert!(e.to_string().contains("does not see the jig"), "{e}");

    // No feasible candidate: a margin that no view can keep.
    let mut s = settings();
    s.plan.fov_margin_mm = 70.0;
    s.plan.draws_per_candidate = 2;
    let e = plan_campaign(&s, "planned", None, None, "offline").unwrap_err();
    assert!(
        matches!(
            e,
            PlanSetupError::Plan(PlanError::Candidates {
                source: CandidateError::NoFeasibleCandidate { .. },
                ..
            })
        ),
        "{e:?}"
    );
    assert!(e.to_string().contains("no feasible candidate"), "{e}");

    // Unknown campaign and placement; a bad [plan] section in the file.
    let s = settings();
    assert!(matches!(
        plan_campaign(&s, "nope", None, None, "offline"),
        Err(PlanSetupError::NoCampaign(_))
    ));
    assert!(matches!(
        plan_campaign(&s, "planned", None, Some("Z"), "offline"),
        Err(PlanSetupError::NoPlacement { .. })
    ));
    // The example has a [plan] section: give it a bad value rather than a second header.
    let bad = EXAMPLE.replacen("[plan]\n", "[plan]\nlever_arm_mm = -3.0\n", 1);
    assert_ne!(
        bad, EXAMPLE,
        "the example lost its [plan] section: update this test"
    );
    let e = config::parse(&bad, "t.toml").unwrap_err().to_string();
    assert!(e.contains("plan") && e.contains("lever_arm_mm"), "{e}");
}

fn temp_config(text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scpcal.toml");
    std::fs::write(&path, text).unwrap();
    (dir, path)
}

#[test]
fn the_cli_prints_tables_and_the_plan_file() {
    let (_dir, path) = temp_config(EXAMPLE);
    let args = |json: bool, placement: Option<&str>| PlanArgs {
        config: path.clone(),
        campaign: Some("planned".into()),
        placement: placement.map(str::to_string),
        json,
    };
    let mut out = Vec::new();
    run(&args(false, None), &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    for needle in [
        "placement A: 7 poses (1 given, 6 chosen from 500 candidates)",
        "placement C",
        "sensor.rz",
        "SCP origin std",
        "condition number",
        "taught",
    ] {
        assert!(text.contains(needle), "`{needle}` missing from\n{text}");
    }
    assert!(!text.contains("NOT predicted"), "{text}");

    let mut out = Vec::new();
    run(&args(true, Some("B")), &mut out).unwrap();
    let file = PlanFile::from_json_str(std::str::from_utf8(&out).unwrap()).unwrap();
    assert_eq!(file.placements.len(), 1);
    assert_eq!(file.placements[0].name, "B");
    assert_eq!(file.placements[0].poses_deg.len(), 7);
    assert_eq!(file.prediction.poses, 7);
    assert_eq!(file.prediction.params.len(), 6);
    assert!(file.prediction.warning.is_none());

    // A target the plan cannot reach is a warning in the output, named.
    let strict = EXAMPLE.replacen(
        "# target_sensor_std_mm = 0.5",
        "target_sensor_std_mm = 0.01",
        1,
    );
    assert_ne!(strict, EXAMPLE, "the example changed: update this test");
    let (_dir2, strict_path) = temp_config(&strict);
    let mut out = Vec::new();
    run(
        &PlanArgs {
            config: strict_path,
            ..args(false, None)
        },
        &mut out,
    )
    .unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(
        text.contains("warning: the plan cannot reach the target accuracy"),
        "{text}"
    );

    // A bad input exits with the configuration status.
    let e = run(
        &PlanArgs {
            campaign: Some("nope".into()),
            ..args(false, None)
        },
        &mut Vec::new(),
    )
    .unwrap_err();
    assert!(matches!(e, PlanCliError::Plan(_)));
    assert_eq!(e.exit_code(), scpcal::cli::EXIT_CONFIG);
}

#[test]
fn the_documented_plan_file_parses() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/plan.md"))
        .expect("protocol/plan.md");
    let blocks = crate::results::dataset_doc::fenced_blocks(&doc, "json");
    assert_eq!(
        blocks.len(),
        1,
        "protocol/plan.md should hold one json example"
    );
    let file =
        PlanFile::from_json_str(&blocks[0]).unwrap_or_else(|e| panic!("example refused: {e}"));
    assert_eq!(file.placements.len(), 1);
    let p = &file.placements[0];
    assert_eq!(p.poses_deg.len(), p.visible.len());
    assert!(p.fixed >= 1);
    assert!(file.prediction.sensor_origin_std_mm.is_some());
    // The writer refuses what the reader refuses.
    let mut broken = file.clone();
    broken.format = "scpcal.plan/0".into();
    assert!(broken.to_json_string().is_err());
    assert!(PlanFile::from_json_str(&file.to_json_string().unwrap()).unwrap() == file);
}
