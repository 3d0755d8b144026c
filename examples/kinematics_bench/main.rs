//! Does calibrating the arm pay? The realistic simulated cell of issue 15, judged as a scanning
//! cell judges it: where points measured on poses NOT used to calibrate (three other jig places
//! spread over the workspace) land in the base frame, RMS, after the single rigid motion that
//! best aligns them with where they really are.
//!
//! The cell: every DH parameter off by a uniform draw of up to 0.05 degrees / 0.5 mm, joint
//! noise 0.002 degrees, jig holes off by 0.05 mm (std per axis, so up to about 0.1 mm), sensor
//! noise 0.05 mm; six calibration placements and three validation places spread over the
//! workspace. The validation points are five points of the sheet at 20 whole-arm scan poses
//! per validation place, without measurement noise (the figure is the calibration's error).
//!
//! Planned as the daemon plans: whole-arm viewpoints (the default `ViewpointRanges`, 400
//! candidates per placement) around where the jig is believed to stand (its pose measured at
//! the taught pose, carried by the nominal robot and SCP); measured as a campaign measures: a
//! pose the true sensor cannot see is lost, one the quality gate refuses is retaken as often as
//! `[campaign] retakes` says (the documented configuration's; the gate is the core's
//! `QualityGate`, as the engine runs it) and then skipped (the counts are printed).
//!
//! `cargo run --release --example kinematics_bench [-- --cells N]` (default 5 cells, seeds 1..=N);
//! `-- --decompose N --repeats R`: the planned campaign's prediction against R noise draws;
//! `-- --study N`: its prediction as the viewpoint ranges widen and the candidates grow;
//! `-- --quantile N`: the plan's 90 % quantile against one measured campaign per cell;
//! `-- --misspec N`: planned campaigns solved with wrong priors, measured with wrong noise.

use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::SeedableRng;
use scpcal::core::align::rigid_aligned_rms;
use scpcal::core::data::{CalibrationData, Sample};
use scpcal::core::five_point::QualityGate;
use scpcal::core::identify::ml::{self, MlOptions, MlState};
use scpcal::core::identify::prior::PriorOptions;
use scpcal::core::identify::selection::{default_candidates, select_kinematics};
use scpcal::core::identify::ParamId;
use scpcal::core::plan::point_error::{ModelSpec, PointErrorModel, Workspace};
use scpcal::core::plan::viewpoints::{draw_viewpoints, ViewpointContext, ViewpointRanges};
use scpcal::core::plan::whole_arm::{design, full_model};
use scpcal::core::point::{point_in_base, CellCalibration};
use scpcal::core::pose::Iso3;
use scpcal::core::profile::ReportedPoints;
use scpcal::core::profile::{label_reported_points, ExtractionSettings};
use scpcal::core::robot::RobotModel;
use scpcal::core::sim::SimCell;

mod bench;
mod cell;
mod estimators;

use bench::*;
use estimators::*;

/// `--decompose`: the prediction of the planned 6 x 15 split by error source (noise, the
/// robot's DH errors, the jig's hole errors), each against the bench with only that source
/// switched on (noise: the mean square over `repeats` noise draws), and for the robot's errors
/// alone the linear prediction of the realised error from the true DH offsets.
fn decompose(seed: u64, repeats: u64) {
    use nalgebra::{DMatrix, DVector};
    use scpcal::core::identify::ml::Unknown;
    let only = |robot_errors, jig_errors, noise| Sources {
        robot_errors,
        jig_errors,
        noise,
        noise_factor: 1.0,
    };
    println!("== cell {seed}: the planned 6x15 prediction by source (MAP all DH + jig) ==");
    for (label, sources) in [
        ("all sources", ALL_SOURCES),
        ("noise only", only(false, false, true)),
        ("DH errors only", only(true, false, false)),
        ("jig errors only", only(false, true, false)),
    ] {
        let b = Bench::with(seed, sources);
        let plan = plan_campaign(&b);
        let model = &plan.model;
        let a = model
            .information(&configs_of(&plan.poses))
            .expect("information");
        let n = model.unknowns.len();
        let prior_inv = |keep: &dyn Fn(&Unknown) -> bool| {
            DMatrix::from_diagonal(&DVector::from_iterator(
                n,
                (0..n).map(|i| match model.prior_std[i] {
                    Some(s) if keep(&model.unknowns[i]) => 1.0 / (s * s),
                    _ => 0.0,
                }),
            ))
        };
        let flat = DMatrix::from_diagonal(&DVector::from_iterator(
            n,
            (0..n).map(|i| {
                if model.prior_std[i].is_none() {
                    1e-8
                } else {
                    0.0
                }
            }),
        ));
        let kin_inv = prior_inv(&|u| matches!(u, Unknown::Param(ParamId::Kin(_))));
        let jig_inv = prior_inv(&|u| matches!(u, Unknown::JigHole(_)));
        let info = &a + &kin_inv + &jig_inv + &flat;
        let cov = info.clone().try_inverse().expect("information inverts");
        let part = |w: &DMatrix<f64>| (&model.m * &cov * w * &cov).trace().max(0.0).sqrt();
        let (p_noise, p_kin, p_jig) = (part(&a), part(&kin_inv), part(&jig_inv));
        let total = (p_noise.powi(2) + p_kin.powi(2) + p_jig.powi(2)).sqrt();
        let (dof, spread) = scatter_of_one_draw(model, &cov, &(&kin_inv + &jig_inv), &a);
        let runs = if sources.noise { repeats } else { 1 };
        let mut sq = 0.0;
        for r in 0..runs {
            let data = b.dataset(&plan.poses, seed * 17 + r);
            let m = b.solved_mm(&data, &map_all(&b.cell.robot_nominal, true));
            sq += m * m;
        }
        let measured = (sq / runs as f64).sqrt();
        println!(
            "{label:<16} ({runs} draws) the squared error of one draw has {dof:.1} effective degrees of freedom: one draw's RMS scatters by ±{:.0} % (1σ of the mean square)",
            100.0 * spread
        );
        print!(
            "{label:<16} measured {measured:.4} mm | predicted total {total:.4} (design {:.4}) = noise {p_noise:.4} + DH {p_kin:.4} + jig {p_jig:.4} (RSS)",
            plan.predicted
        );
        if sources.robot_errors && !sources.jig_errors && !sources.noise {
            // Linear MAP: the estimate's error is -I⁻¹ Σ⁻¹ δ for true offsets δ.
            let delta = DVector::from_iterator(
                n,
                model.unknowns.iter().map(|u| match u {
                    Unknown::Param(ParamId::Kin(k)) => {
                        b.cell.truth.robot.param(*k) - b.cell.robot_nominal.param(*k)
                    }
                    _ => 0.0,
                }),
            );
            let e = -(&cov * (&kin_inv * &delta));
            let realised = (e.transpose() * &model.m * &e)[(0, 0)].max(0.0).sqrt();
            print!(" | linear prediction of this draw {realised:.4}");
        }
        println!();
    }
}

/// How much one calibration's realised squared point error scatters about its expectation:
/// the error `e ~ N(0, C)` with `C = I⁻¹ (A + Σ_prior⁻¹) I⁻¹` (noise and prior parts) has
/// `E[eᵀMe] = tr(MC)` and `Var[eᵀMe] = 2 tr((MC)²)`, i.e. `tr(MC)² / tr((MC)²)` effective
/// degrees of freedom. Returns them and the relative std of the mean square.
fn scatter_of_one_draw(
    model: &PointErrorModel,
    cov: &nalgebra::DMatrix<f64>,
    prior_inv: &nalgebra::DMatrix<f64>,
    a: &nalgebra::DMatrix<f64>,
) -> (f64, f64) {
    let c = cov * (a + prior_inv) * cov;
    let mc = &model.m * c;
    let t1 = mc.trace();
    let t2 = (&mc * &mc).trace();
    let dof = t1 * t1 / t2;
    (dof, (2.0 / dof).sqrt())
}

/// `--study N`: the planned 6 x 15's predicted error (no measurement) as the viewpoint ranges
/// widen and the candidates grow, on cells 1..=N: what chose `ViewpointRanges::default()`.
fn study(cells: u64) {
    let narrow = scan_ranges();
    let ranges = |tilt: f64, roll: f64, yaw: f64, lateral: f64, height: [f64; 2]| ViewpointRanges {
        tilt_deg: tilt,
        roll_deg: roll,
        yaw_deg: yaw,
        lateral_mm: lateral,
        height_fraction: height,
        ..ViewpointRanges::default()
    };
    let rows: Vec<(&str, ViewpointRanges, usize)> = vec![
        (
            "±20-25° (the first planner's), 60 candidates",
            narrow.clone(),
            60,
        ),
        ("±20-25°, 200 candidates", narrow.clone(), 200),
        ("±20-25°, 400 candidates", narrow.clone(), 400),
        (
            "tilt ±40°, 200",
            ranges(40.0, 20.0, 25.0, 20.0, [0.25, 0.75]),
            200,
        ),
        (
            "roll ±40°, 200",
            ranges(20.0, 40.0, 25.0, 20.0, [0.25, 0.75]),
            200,
        ),
        (
            "yaw ±40°, 200",
            ranges(20.0, 20.0, 40.0, 20.0, [0.25, 0.75]),
            200,
        ),
        (
            "tilt and roll ±40°, 200",
            ranges(40.0, 40.0, 25.0, 20.0, [0.25, 0.75]),
            200,
        ),
        ("the defaults, 200", ViewpointRanges::default(), 200),
        (
            "the defaults, 400 (the bench)",
            ViewpointRanges::default(),
            400,
        ),
        ("±60°, 400", ranges(60.0, 60.0, 60.0, 40.0, [0.1, 0.9]), 400),
    ];
    println!("predicted held-out RMS of the planned 6 x 15 (MAP all DH + jig), mm, per cell:");
    for (label, r, count) in rows {
        let predicted: Vec<String> = (1..=cells)
            .map(|seed| {
                let b = Bench::with_candidates(seed, ALL_SOURCES, &r, count);
                format!("{:.3}", plan_campaign(&b).predicted)
            })
            .collect();
        println!("  {label:<48} {}", predicted.join(" "));
    }
}

/// `--quantile N`: on cells 1..=N, the planned campaign's prefixes (3 x 5, 3 x 15, 6 x 15 of
/// the 6 x 15 design, as the plan's curve lists them) measured once each (MAP all DH + jig),
/// against the curve's mean and 90 % quantile: the stated 90 % should hold on 90 % of cells.
fn quantile_check(cells: u64) {
    let sizes = [(3usize, 5usize), (3, 15), (6, 15)];
    let mut hits = [0usize; 3];
    let mut mean_hits = [0usize; 3];
    println!("cell | measured / mean / p90 mm for 3x5 | 3x15 | 6x15");
    for seed in 1..=cells {
        let b = Bench::new(seed);
        let planned = plan_campaign(&b);
        let mut row = Vec::new();
        for (i, &(pp, k)) in sizes.iter().enumerate() {
            let poses: Vec<Vec<Vec<f64>>> = planned.poses[..pp]
                .iter()
                .map(|v| v[..k].to_vec())
                .collect();
            let data = b.dataset(&poses, seed * 23 + (100 * pp + k) as u64);
            let measured = b.solved_mm(&data, &map_all(&b.cell.robot_nominal, true));
            let c = planned
                .design
                .curve
                .iter()
                .find(|c| c.placements == pp && c.poses_per_placement == k)
                .copied()
                .expect("the curve lists every prefix");
            hits[i] += usize::from(measured <= c.p90_mm);
            mean_hits[i] += usize::from(measured <= c.predicted_mm);
            row.push(format!(
                "{measured:.3} / {:.3} / {:.3}",
                c.predicted_mm, c.p90_mm
            ));
        }
        println!("{seed:>4} | {}", row.join(" | "));
    }
    for (i, (pp, k)) in sizes.iter().enumerate() {
        println!(
            "{pp}x{k}: measured at or under the stated 90 % on {} of {cells} cells ({:.0} %), under the mean on {}",
            hits[i],
            100.0 * hits[i] as f64 / cells as f64,
            mean_hits[i]
        );
    }
}

/// `--misspec N`: planned campaigns (3 x 15 and 6 x 15 of the 6 x 15 design, planned with the
/// right priors and noise) solved with the kinematic priors half and twice the right ones, and
/// measured on the same cell with 1.5 times the stated sensor noise: the held-out error's growth.
fn misspec_planned(cells: u64) {
    let scaled = |f: f64| {
        let p = priors();
        PriorOptions {
            angle_std_deg: p.angle_std_deg * f,
            length_std_mm: p.length_std_mm * f,
            ..p
        }
    };
    let with_priors = |robot: &RobotModel, f: f64| MlOptions {
        priors: Some(scaled(f)),
        ..map_all(robot, true)
    };
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let sizes = [(3usize, 15usize), (6, 15)];
    let mut cols = vec![vec![Vec::new(); 4]; sizes.len()];
    println!("cell PxK | right priors | x0.5 | x2 | noise 1.5x (variance factor)");
    for seed in 1..=cells {
        let b = Bench::new(seed);
        let noisy = Bench::with(
            seed,
            Sources {
                noise_factor: 1.5,
                ..ALL_SOURCES
            },
        );
        let planned = plan_campaign(&b);
        let robot = &b.cell.robot_nominal;
        for (i, &(pp, k)) in sizes.iter().enumerate() {
            let poses: Vec<Vec<Vec<f64>>> = planned.poses[..pp]
                .iter()
                .map(|v| v[..k].to_vec())
                .collect();
            let s = seed * 29 + (100 * pp + k) as u64;
            let data = b.dataset(&poses, s);
            let v: Vec<f64> = [1.0, 0.5, 2.0]
                .iter()
                .map(|&f| b.solved_mm(&data, &with_priors(robot, f)))
                .collect();
            let noisy_data = noisy.dataset(&poses, s);
            let (n, vf) = match ml::solve(&noisy_data, &map_all(robot, true)) {
                Ok(sol) => (
                    noisy.held_out_mm(&sol.state.robot, &sol.state.t_flange_sensor),
                    sol.variance_factor,
                ),
                Err(_) => (f64::NAN, f64::NAN),
            };
            println!(
                "{seed:>4} {pp}x{k} | {:.3} | {:.3} | {:.3} | {n:.3} ({vf:.2})",
                v[0], v[1], v[2]
            );
            for (c, x) in cols[i].iter_mut().zip([v[0], v[1], v[2], n]) {
                c.push(x);
            }
        }
    }
    for (i, (pp, k)) in sizes.iter().enumerate() {
        let c = &cols[i];
        let growth = |j: usize| 100.0 * (rms(&c[j]) / rms(&c[0]) - 1.0);
        let worst = |j: usize| {
            c[j].iter()
                .zip(&c[0])
                .map(|(v, x)| v / x)
                .fold(0.0f64, f64::max)
        };
        println!(
            "planned {pp}x{k}, RMS over {cells} cells: right {:.3} mm | priors x0.5 {:+.0} % (worst cell x{:.2}) | x2 {:+.0} % (worst x{:.2}) | noise 1.5x {:+.0} % (worst x{:.2})",
            rms(&c[0]),
            growth(1),
            worst(1),
            growth(2),
            worst(2),
            growth(3),
            worst(3)
        );
    }
}

fn main() {
    if let Some(cells) = std::env::args()
        .skip_while(|a| a != "--misspec")
        .nth(1)
        .and_then(|v| v.parse::<u64>().ok())
    {
        misspec_planned(cells);
        return;
    }
    if let Some(cells) = std::env::args()
        .skip_while(|a| a != "--quantile")
        .nth(1)
        .and_then(|v| v.parse::<u64>().ok())
    {
        quantile_check(cells);
        return;
    }
    if let Some(cells) = std::env::args()
        .skip_while(|a| a != "--study")
        .nth(1)
        .and_then(|v| v.parse::<u64>().ok())
    {
        study(cells);
        return;
    }
    let repeats: u64 = std::env::args()
        .skip_while(|a| a != "--repeats")
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(4);
    if let Some(cells) = std::env::args()
        .skip_while(|a| a != "--decompose")
        .nth(1)
        .and_then(|v| v.parse::<u64>().ok())
    {
        for seed in 1..=cells {
            decompose(seed, repeats);
        }
        return;
    }
    let cells: u64 = std::env::args()
        .skip_while(|a| a != "--cells")
        .nth(1)
        .and_then(|v| v.parse().ok())
        .unwrap_or(5);
    let mut planned_measured = Vec::new();
    let mut planned_predicted = Vec::new();
    let mut worse_than_scp = 0;
    for seed in 1..=cells {
        let b = Bench::new(seed);
        println!("== cell {seed} ==");
        let true_scp = b.held_out_mm(&b.cell.robot_nominal, &b.cell.truth.t_flange_sensor);
        println!("nominal robot with the TRUE SCP:                 {true_scp:.3} mm");

        // The seed's 21 wrist-only poses (3 placements x 7).
        let mut rng = StdRng::seed_from_u64(seed * 7);
        let wrist: Vec<Vec<Vec<f64>>> = (0..3)
            .map(|p| b.cell.poses_around(p, 7, &mut rng).expect("wrist poses"))
            .collect();
        let data = b.dataset(&wrist, seed * 11);
        let (scp, map, chosen, name) = three_ways(&b, &data, false);
        println!("seed's 21 wrist poses:  SCP only {scp:.3} | MAP all DH {map:.3} | selected ({name}) {chosen:.3} mm");
        if chosen > scp * (1.0 + 1e-9) {
            worse_than_scp += 1;
        }

        // Random whole-arm viewpoints, 3 x 15.
        let random3: Vec<Vec<Vec<f64>>> = (0..3)
            .map(|p| {
                let mut v = vec![b.cell.truth.placements[p].taught_joints_rad.clone()];
                v.extend(b.candidates[p].iter().take(14).cloned());
                v
            })
            .collect();
        let data = b.dataset(&random3, seed * 13);
        let (scp, map, chosen, name) = three_ways(&b, &data, true);
        println!("whole-arm random 3x15:  SCP only {scp:.3} | MAP all DH {map:.3} | selected ({name}) {chosen:.3} mm");
        if chosen > scp * (1.0 + 1e-9) {
            worse_than_scp += 1;
        }

        // Planned whole-arm campaign, 6 x 15, jig estimated.
        let Planned {
            model,
            spec,
            fixed,
            poses: planned,
            predicted,
            design: d,
        } = plan_campaign(&b);
        let configs = configs_of(&planned);
        let a = model.information(&configs).expect("information");
        let used = vec![true; CALIBRATION];
        let scp_spec = ModelSpec {
            params: ParamId::SENSOR_ALL.to_vec(),
            estimate_jig_geometry: true,
        };
        let predicted_scp = model
            .predicted_rms_mm(&a, &scp_spec, &used)
            .unwrap_or(f64::NAN);
        let data = b.dataset(&planned, seed * 17);
        let (scp, map, chosen, name) = three_ways(&b, &data, true);
        println!(
            "whole-arm planned 6x15 ({} samples): SCP only {scp:.3} (predicted {predicted_scp:.3}) | MAP all DH + jig {map:.3} (predicted {predicted:.3}) | selected ({name}) {chosen:.3} mm",
            data.samples.len()
        );
        if chosen > scp * (1.0 + 1e-9) {
            worse_than_scp += 1;
        }
        planned_measured.push(map);
        planned_predicted.push(predicted);
        if let Some(c) = d.needed_for(0.10) {
            println!(
                "plan: {} placements x {} poses predicted to reach 0.10 mm at 90 % ({:.3} mm, mean {:.3})",
                c.placements, c.poses_per_placement, c.p90_mm, c.predicted_mm
            );
        } else {
            println!("plan: no campaign up to 6 x 15 is predicted to reach 0.10 mm");
        }

        // As the number of poses grows: random whole-arm viewpoints, 6 placements.
        println!("growth, random whole-arm 6 x k, MAP all DH + jig (measured/predicted mm):");
        for k in [5usize, 10, 15, 25, 40] {
            let poses: Vec<Vec<Vec<f64>>> = (0..CALIBRATION)
                .map(|p| {
                    let mut v = fixed[p].clone();
                    v.extend(b.candidates[p].iter().take(k - 1).cloned());
                    v
                })
                .collect();
            let data = b.dataset(&poses, seed * 19 + k as u64);
            let measured = b.solved_mm(&data, &map_all(&b.cell.robot_nominal, true));
            let configs: Vec<(usize, Vec<f64>)> = poses
                .iter()
                .enumerate()
                .flat_map(|(p, qs)| qs.iter().map(move |q| (p, q.clone())))
                .collect();
            let a = model.information(&configs).expect("information");
            let pred = model.predicted_rms_mm(&a, &spec, &used).unwrap_or(f64::NAN);
            println!("  k={k}: {measured:.3}/{pred:.3}");
        }
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let m = rms(&planned_measured);
    let p = rms(&planned_predicted);
    println!("== summary over {cells} cells ==");
    println!(
        "planned 6x15, MAP all DH + jig: measured RMS {m:.3} mm, predicted {p:.3} mm ({:+.0} %)",
        100.0 * (p - m) / m
    );
    println!("scenarios where the selected model was worse than SCP only: {worse_than_scp}");
}
