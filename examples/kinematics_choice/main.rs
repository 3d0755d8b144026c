//! Which kinematic model should a solve identify, on data that were NOT planned (issue 26)?
//! Random whole-arm viewpoints (14 per placement plus the taught pose), the default priors
//! (`PriorOptions::default()`: 0.05 degrees, 0.5 mm), the jig's geometry estimated, at 3 and at 6
//! placements; judged as `kinematics_bench` judges: the rigid-aligned RMS error of points
//! measured at 20 scan poses at each of three other jig places (no noise at scan time).
//!
//! The cell is `kinematics_bench`'s (`examples/kinematics_bench/cell.rs`, shared): every DH parameter off by a uniform draw of up to 0.05 degrees / 0.5 mm,
//! joint noise 0.002 degrees, jig holes off by 0.05 mm per axis, sensor noise 0.05 mm; a pose
//! the true sensor cannot see is lost, one the five-point quality gate refuses is retaken twice
//! and then skipped.
//!
//! `cargo run --release --example kinematics_choice -- --cells 8`: per cell and campaign size
//! SCP only / MAP all DH / the leave-one-placement-out choice / the predicted-error choice, mm,
//! and the worst ratio of each choice to the better of SCP only and MAP all; `-- --draws K`: the
//! RMS over K noise draws per cell; `-- --wrist`: also the seed's 3 x 7 wrist-only campaign;
//! `-- --diagnose SEED`: one cell's MAP all as placements are added, against its prediction.
//! `-- --misspec --cells 8`: MAP all DH with priors wrong by a factor of 2 either way (and with
//! the evidence's prior scale), and with sensor noise 1.5 times the stated: measured error,
//! the variance factor, and the post-campaign prediction with the stated and the estimated
//! noise.
//! `-- --shrink --cells 40 --draws 4 --placements 3`: per cell SCP only, MAP all at the stated
//! priors, today's choice, MAP all with the kinematic priors at the evidence's scale, and MAP
//! all at the bench's true scale (1/sqrt 3); RMS over cells and the worst ratio to the better of
//! SCP only and MAP all (chosen with hindsight, per cell).
//! `-- --lopo --cells 20 --draws 4`: the leave-one-placement-out error over a continuum of
//! prior scales (0, 0.1, 0.3, 0.58, 1) as a criterion.

use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::SeedableRng;
use scpcal::core::align::rigid_aligned_rms;
use scpcal::core::data::{CalibrationData, Sample};
use scpcal::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use scpcal::core::identify::ml::{self, MlOptions, MlSolution};
use scpcal::core::identify::prior::PriorOptions;
use scpcal::core::identify::selection::{
    default_candidates, select_kinematics, DEFAULT_MIN_RELATIVE_GAIN,
};
use scpcal::core::identify::ParamId;
use scpcal::core::plan::model_choice::{choose_by_predicted_error, DEFAULT_PREDICTED_GAIN};
use scpcal::core::plan::point_error::{ModelSpec, PointErrorModel, TrueSpread, Workspace};
use scpcal::core::plan::viewpoints::{draw_viewpoints, ViewpointContext, ViewpointRanges};
use scpcal::core::point::{point_in_base, CellCalibration};
use scpcal::core::profile::{label_reported_points, ExtractionSettings, ReportedPoints};
use scpcal::core::robot::RobotModel;
use scpcal::core::sim::SimCell;

/// Shared with `kinematics_bench` (not every item is used here).
#[path = "../kinematics_bench/cell.rs"]
#[allow(dead_code)]
mod cell;
use cell::*;
mod continuum;
use continuum::{lopo_continuum, shrink_table};

const RANDOM_VIEWS: usize = 14;
const RETAKES: usize = 2;

fn viewpoints(
    cell: &SimCell,
    p: usize,
    count: usize,
    seed: u64,
    ranges: &ViewpointRanges,
) -> Vec<Vec<f64>> {
    let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
    let pl = &cell.truth.placements[p];
    let t_base_jig = assumed_t_base_jig(cell, p);
    let (lo, hi) = (vec![-170f64.to_radians(); 6], vec![170f64.to_radians(); 6]);
    let ctx = ViewpointContext {
        robot: &cell.robot_nominal,
        t_flange_sensor: &t_flange_sensor,
        jig: &cell.jig_nominal,
        t_base_jig: &t_base_jig,
        fov: &cell.fov,
        taught_rad: &pl.taught_joints_rad,
        joint_min_rad: &lo,
        joint_max_rad: &hi,
        extraction: &ExtractionSettings::default(),
        gate: &FivePointTolerances::default(),
        sensor_sigma_mm: cell.config.sensor_sigma_mm,
    };
    let mut rng = StdRng::seed_from_u64(seed);
    draw_viewpoints(&ctx, ranges, count, 1, 50 * count, &mut rng)
        .expect("viewpoints around the jig")
        .into_iter()
        .map(|v| v.joints_rad)
        .collect()
}

struct Bench {
    cell: SimCell,
    /// Per calibration placement: the taught pose and random whole-arm viewpoints (actual).
    campaign: Vec<Vec<Vec<f64>>>,
    validation: Vec<Vec<f64>>,
    points_in_sensor: Vec<Point3<f64>>,
}

impl Bench {
    fn new(seed: u64, noise_factor: f64) -> Bench {
        let cell = cell_with(
            seed,
            Sources {
                noise_factor,
                ..ALL_SOURCES
            },
        );
        let campaign = (0..CALIBRATION)
            .map(|p| {
                let mut v = vec![cell.truth.placements[p].taught_joints_rad.clone()];
                v.extend(viewpoints(
                    &cell,
                    p,
                    RANDOM_VIEWS,
                    seed * 100 + p as u64,
                    &ViewpointRanges::default(),
                ));
                v
            })
            .collect();
        let validation = (CALIBRATION..CALIBRATION + 3)
            .flat_map(|p| {
                viewpoints(
                    &cell,
                    p,
                    VALIDATION_POSES,
                    seed * 100 + 50 + p as u64,
                    &scan_ranges(),
                )
            })
            .collect();
        let points_in_sensor = [
            (-25.0, 200.0),
            (0.0, 200.0),
            (25.0, 200.0),
            (-25.0, 240.0),
            (25.0, 160.0),
        ]
        .iter()
        .map(|(y, z)| Point3::new(0.0, *y, *z))
        .collect();
        Bench {
            cell,
            campaign,
            validation,
            points_in_sensor,
        }
    }

    /// The first `placements` placements of the campaign measured as a campaign measures.
    fn dataset(&self, placements: usize, seed: u64) -> CalibrationData {
        self.measured(&self.campaign[..placements], seed)
    }

    /// The seed paper's campaign: 3 placements x 7 wrist-only poses (`SimCell::poses_around`).
    fn wrist_dataset(&self, seed: u64) -> CalibrationData {
        let mut rng = StdRng::seed_from_u64(seed * 7);
        let wrist: Vec<Vec<Vec<f64>>> = (0..3)
            .map(|p| self.cell.poses_around(p, 7, &mut rng).expect("wrist poses"))
            .collect();
        self.measured(&wrist, seed * 11)
    }

    /// Poses per placement measured as a campaign measures.
    fn measured(&self, campaign: &[Vec<Vec<f64>>], seed: u64) -> CalibrationData {
        let placements = campaign.len();
        let mut rng = StdRng::seed_from_u64(seed);
        let mut samples = Vec::new();
        let tolerances = FivePointTolerances::default();
        let extraction = ExtractionSettings::default();
        for (p, qs) in campaign.iter().enumerate() {
            for (k, q) in qs.iter().enumerate() {
                for _ in 0..=RETAKES {
                    let Some(points) = self.cell.measure(p, q, &mut rng) else {
                        break;
                    };
                    let reported = ReportedPoints {
                        frame_counter: 0,
                        timestamp_us: 0,
                        points_sensor: points.to_vec(),
                    };
                    let ok = label_reported_points(&reported, &self.cell.jig_nominal, &extraction)
                        .ok()
                        .and_then(|e| {
                            jig_pose_from_five_points(
                                &self.cell.jig_nominal,
                                &e.points,
                                Labelling::Unknown,
                                &tolerances,
                            )
                            .ok()
                        })
                        .is_some();
                    if ok {
                        samples.push(Sample {
                            id: format!("{}-{:02}", self.cell.truth.placements[p].name, k + 1),
                            placement: p,
                            joints_rad: self.cell.read_joints(q, &mut rng),
                            points,
                        });
                        break;
                    }
                }
            }
        }
        CalibrationData {
            robot_nominal: self.cell.robot_nominal.clone(),
            jig: self.cell.jig_nominal.clone(),
            t_flange_sensor_nominal: self.cell.t_flange_sensor_nominal,
            placements: self.cell.truth.placements[..placements]
                .iter()
                .map(|p| p.name.clone())
                .collect(),
            samples,
        }
    }

    fn held_out_mm(&self, robot: &RobotModel, t_fs: &scpcal::core::pose::PoseParams) -> f64 {
        let cal = CellCalibration {
            robot: robot.clone(),
            t_flange_sensor: *t_fs,
        };
        let truth = CellCalibration {
            robot: self.cell.truth.robot.clone(),
            t_flange_sensor: self.cell.truth.t_flange_sensor,
        };
        let (mut got, mut want) = (Vec::new(), Vec::new());
        for q in &self.validation {
            for p in &self.points_in_sensor {
                got.push(point_in_base(&cal, q, p).expect("valid readings"));
                want.push(point_in_base(&truth, q, p).expect("valid readings"));
            }
        }
        rigid_aligned_rms(&got, &want).expect("enough points")
    }

    fn of(&self, sol: &MlSolution) -> f64 {
        self.held_out_mm(&sol.state.robot, &sol.state.t_flange_sensor)
    }

    fn solved_mm(&self, data: &CalibrationData, opts: &MlOptions) -> f64 {
        match ml::solve(data, opts) {
            Ok(sol) => self.of(&sol),
            Err(e) => {
                eprintln!("  solve failed: {e}");
                f64::NAN
            }
        }
    }

    fn workspace(&self) -> Workspace {
        Workspace {
            configs_rad: self.validation.clone(),
            points_in_sensor: self
                .points_in_sensor
                .iter()
                .map(|p| [p.x, p.y, p.z])
                .collect(),
        }
    }
}

fn scaled_priors(scale: f64) -> PriorOptions {
    let d = PriorOptions::default();
    PriorOptions {
        angle_std_deg: d.angle_std_deg * scale,
        length_std_mm: d.length_std_mm * scale,
        ..d
    }
}

fn base(priors: PriorOptions) -> MlOptions {
    MlOptions {
        priors: Some(priors),
        estimate_jig_geometry: true,
        ..MlOptions::default()
    }
}

fn with_all(opts: &MlOptions, robot: &RobotModel) -> MlOptions {
    let mut o = opts.clone();
    o.params
        .extend(robot.all_params().into_iter().map(ParamId::Kin));
    o
}

fn arg<T: std::str::FromStr>(name: &str) -> Option<T> {
    std::env::args()
        .skip_while(|a| a != name)
        .nth(1)
        .and_then(|v| v.parse().ok())
}

/// The held-out errors of one dataset: SCP only, MAP all DH, the leave-one-placement-out
/// choice, the predicted-error choice
/// and the cell-risk choice; the three choices' names, the evidence's prior scale.
fn four_ways(b: &Bench, data: &CalibrationData) -> ([f64; 5], String, f64) {
    let robot = &b.cell.robot_nominal;
    let opts = base(PriorOptions::default());
    let scp = b.solved_mm(
        data,
        &MlOptions {
            estimate_jig_geometry: true,
            ..MlOptions::default()
        },
    );
    let map = b.solved_mm(data, &with_all(&opts, robot));
    let candidates = default_candidates(robot);
    let solve_with = |kin: &[scpcal::core::robot::KinParam]| {
        let mut o = opts.clone();
        o.params.extend(kin.iter().map(|k| ParamId::Kin(*k)));
        b.solved_mm(data, &o)
    };
    let (lopo, lopo_name) =
        match select_kinematics(data, &opts, &candidates, DEFAULT_MIN_RELATIVE_GAIN) {
            Ok(sel) => (
                solve_with(&sel.chosen().kinematics),
                sel.chosen().name.clone(),
            ),
            Err(e) => {
                eprintln!("  LOPO failed: {e}");
                (f64::NAN, "-".into())
            }
        };
    let (new, new_name, scale, risk, risk_name) =
        match choose_by_predicted_error(data, &opts, &candidates, DEFAULT_PREDICTED_GAIN) {
            Ok((c, largest)) => {
                let all = robot.all_params().len();
                let mm_of = |i: usize| {
                    if c.scores[i].kinematics.len() == all {
                        b.of(&largest)
                    } else {
                        solve_with(&c.scores[i].kinematics)
                    }
                };
                let r = c.chosen_by_cell_risk(DEFAULT_PREDICTED_GAIN);
                (
                    mm_of(c.chosen),
                    c.chosen().name.clone(),
                    c.spread.kin_prior_scale,
                    mm_of(r),
                    c.scores[r].name.clone(),
                )
            }
            Err(e) => {
                eprintln!("  predicted choice failed: {e}");
                (f64::NAN, "-".into(), f64::NAN, f64::NAN, "-".into())
            }
        };
    (
        [scp, map, lopo, new, risk],
        format!("{lopo_name}/{new_name}/{risk_name}"),
        scale,
    )
}

/// Per cell and campaign (3 x 15, 6 x 15 random whole-arm; with `wrist` also the seed's 3 x 7
/// wrist-only poses): the RMS over `draws` noise draws of each method's held-out error, and
/// each choice's ratio to the better of SCP only and MAP all.
fn choice_table(cells: u64, sizes: &[usize], draws: u64, wrist: bool) {
    println!(
        "held-out mm, RMS over {draws} noise draw(s); choice names: the last draw's; s: the evidence's kinematic prior scale"
    );
    println!(
        "cell campaign | SCP only | MAP all DH | LOPO (10 %) | predicted (5 %) | cell risk (5 %) | ratios LOPO / predicted / risk | s    | chosen (last draw)"
    );
    let mut campaigns: Vec<String> = sizes.iter().map(|p| format!("{p}x15")).collect();
    if wrist {
        campaigns.push("wrist3x7".into());
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mut worst = vec![[0.0f64; 3]; campaigns.len()];
    let mut per_draw_worst = vec![[0.0f64; 3]; campaigns.len()];
    for seed in 1..=cells {
        let b = Bench::new(seed, 1.0);
        for (ci, campaign) in campaigns.iter().enumerate() {
            let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 5];
            let (mut names, mut scale) = (String::new(), 0.0);
            for draw in 0..draws {
                let noise_seed = seed * 13 + 1000 * draw;
                let data = match sizes.get(ci) {
                    Some(&p) => b.dataset(p, noise_seed + p as u64),
                    None => b.wrist_dataset(seed + 1000 * draw),
                };
                let (v, n, s) = four_ways(&b, &data);
                for k in 0..5 {
                    cols[k].push(v[k]);
                }
                let better = v[0].min(v[1]);
                for k in 0..3 {
                    per_draw_worst[ci][k] = per_draw_worst[ci][k].max(v[2 + k] / better);
                }
                (names, scale) = (n, s);
            }
            let f: Vec<f64> = cols.iter().map(|c| rms(c)).collect();
            let better = f[0].min(f[1]);
            let r: Vec<f64> = (2..5).map(|k| f[k] / better).collect();
            for k in 0..3 {
                worst[ci][k] = worst[ci][k].max(r[k]);
            }
            println!(
                "{seed:>4} {campaign:<8} | {:8.3} | {:10.3} | {:11.3} | {:15.3} | {:15.3} | {:.2} / {:.2} / {:.2}             | {scale:4.2} | {names}",
                f[0], f[1], f[2], f[3], f[4], r[0], r[1], r[2]
            );
        }
    }
    for (ci, c) in campaigns.iter().enumerate() {
        let (w, d) = (worst[ci], per_draw_worst[ci]);
        println!(
            "{c}: worst ratio (RMS over draws) to the better of SCP only and MAP all: LOPO {:.2}, predicted {:.2}, cell risk {:.2}; worst single draw: {:.2} / {:.2} / {:.2}",
            w[0], w[1], w[2], d[0], d[1], d[2]
        );
    }
}

/// The post-campaign prediction over the validation workspace at the solution, with the
/// stated noise and with the residuals' (the variance factor).
fn predictions(
    b: &Bench,
    data: &CalibrationData,
    sol: &MlSolution,
    spec: &ModelSpec,
) -> (f64, f64) {
    let model = PointErrorModel::new(
        &sol.state,
        &data.placements,
        ml::NoiseModel::default(),
        &PriorOptions::default(),
        &b.workspace(),
    )
    .expect("prediction model");
    let configs: Vec<(usize, Vec<f64>)> = data
        .samples
        .iter()
        .map(|s| (s.placement, s.joints_rad.clone()))
        .collect();
    let a = model.information(&configs).expect("information");
    let used = vec![true; data.placements.len()];
    let stated = model.predicted_rms_mm(&a, spec, &used).unwrap_or(f64::NAN);
    let scaled = model
        .predicted_rms_mm_given(
            &a,
            spec,
            &used,
            TrueSpread {
                noise_variance_scale: sol.variance_factor,
                ..TrueSpread::AS_STATED
            },
        )
        .unwrap_or(f64::NAN);
    (stated, scaled)
}

fn misspec_table(cells: u64, sizes: &[usize]) {
    println!("MAP all DH + jig on random whole-arm data, held-out mm; priors = default x factor");
    println!(
        "cell P | x1 (stated) | x0.5    | x2      | x1 with evidence scale (s) | noise 1.5x: measured  vf   predicted stated / from residuals"
    );
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mut cols: Vec<Vec<Vec<f64>>> = vec![vec![Vec::new(); 7]; sizes.len()];
    for seed in 1..=cells {
        let b = Bench::new(seed, 1.0);
        let noisy = Bench::new(seed, 1.5);
        let robot = &b.cell.robot_nominal;
        for (si, &placements) in sizes.iter().enumerate() {
            let data = b.dataset(placements, seed * 13 + placements as u64);
            let at = |f: f64| b.solved_mm(&data, &with_all(&base(scaled_priors(f)), robot));
            let (x1, half, twice) = (at(1.0), at(0.5), at(2.0));
            let candidates = default_candidates(robot);
            let opts = base(PriorOptions::default());
            let (eb, s) = match choose_by_predicted_error(&data, &opts, &candidates, 0.05) {
                Ok((c, _)) => {
                    let s = c.spread.kin_prior_scale;
                    (at(s), s)
                }
                Err(_) => (f64::NAN, f64::NAN),
            };
            let noisy_data = noisy.dataset(placements, seed * 13 + placements as u64);
            let all = with_all(&opts, robot);
            let (measured, vf, stated, scaled) = match ml::solve(&noisy_data, &all) {
                Ok(sol) => {
                    let spec = ModelSpec {
                        params: all.params.clone(),
                        estimate_jig_geometry: true,
                    };
                    let (p, q) = predictions(&noisy, &noisy_data, &sol, &spec);
                    (noisy.of(&sol), sol.variance_factor, p, q)
                }
                Err(_) => (f64::NAN, f64::NAN, f64::NAN, f64::NAN),
            };
            for (k, v) in [x1, half, twice, eb, measured, stated, scaled]
                .into_iter()
                .enumerate()
            {
                cols[si][k].push(v);
            }
            println!(
                "{seed:>4} {placements} | {x1:11.3} | {half:7.3} | {twice:7.3} | {eb:7.3} (s={s:5.2})           | {measured:8.3} {vf:5.2} {stated:8.3} / {scaled:.3}"
            );
        }
    }
    for (si, &p) in sizes.iter().enumerate() {
        let c = &cols[si];
        let r = |k: usize| rms(&c[k]);
        let worst = |k: usize| {
            c[k].iter()
                .zip(&c[0])
                .map(|(v, x)| v / x)
                .fold(0.0f64, f64::max)
        };
        println!(
            "{p} placements, RMS over cells: x1 {:.3} | x0.5 {:.3} ({:+.0} %, worst cell {:+.0} %) | x2 {:.3} ({:+.0} %, worst {:+.0} %) | evidence {:.3} ({:+.0} %)",
            r(0),
            r(1),
            100.0 * (r(1) / r(0) - 1.0),
            100.0 * (worst(1) - 1.0),
            r(2),
            100.0 * (r(2) / r(0) - 1.0),
            100.0 * (worst(2) - 1.0),
            r(3),
            100.0 * (r(3) / r(0) - 1.0)
        );
        println!(
            "{p} placements, noise 1.5x: measured RMS {:.3} mm ({:+.0} % vs stated noise), predicted with the stated noise {:.3}, with the residuals' {:.3}",
            r(4),
            100.0 * (r(4) / r(0) - 1.0),
            r(5),
            r(6)
        );
    }
}

/// `--diagnose SEED`: one cell's MAP all DH as placements are added, with the fit's variance
/// factor and the post-campaign prediction over the validation workspace.
fn diagnose(seed: u64) {
    let b = Bench::new(seed, 1.0);
    let robot = &b.cell.robot_nominal;
    for placements in 2..=CALIBRATION {
        let data = b.dataset(placements, seed * 13 + placements as u64);
        for (label, jig) in [("jig estimated", true), ("jig as drawn", false)] {
            let opts = with_all(
                &MlOptions {
                    estimate_jig_geometry: jig,
                    ..base(PriorOptions::default())
                },
                robot,
            );
            let sol = ml::solve(&data, &opts).expect("solve");
            let spec = ModelSpec {
                params: opts.params.clone(),
                estimate_jig_geometry: jig,
            };
            let (pred, _) = predictions(&b, &data, &sol, &spec);
            println!(
                "P={placements} {label:<13} samples {:3} | MAP all {:.3} mm (predicted {pred:.3}) | vf {:.3} | outliers {} | iterations {}",
                data.samples.len(),
                b.of(&sol),
                sol.variance_factor,
                sol.outliers.len(),
                sol.solver.iterations
            );
        }
    }
}

fn main() {
    if let Some(seed) = arg::<u64>("--diagnose") {
        diagnose(seed);
        return;
    }
    let cells: u64 = arg("--cells").unwrap_or(8);
    if std::env::args().any(|a| a == "--shrink") {
        let first: u64 = arg("--first").unwrap_or(1);
        let p: usize = arg("--placements").unwrap_or(3);
        shrink_table(first..=first + cells - 1, p, arg("--draws").unwrap_or(4));
        return;
    }
    if std::env::args().any(|a| a == "--lopo") {
        let first: u64 = arg("--first").unwrap_or(1);
        let p: usize = arg("--placements").unwrap_or(3);
        lopo_continuum(first..=first + cells - 1, p, arg("--draws").unwrap_or(4));
        return;
    }
    let sizes: Vec<usize> = arg::<String>("--placements")
        .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_else(|| vec![3, 6]);
    if std::env::args().any(|a| a == "--misspec") {
        misspec_table(cells, &sizes);
    } else {
        let draws = arg("--draws").unwrap_or(1);
        choice_table(
            cells,
            &sizes,
            draws,
            std::env::args().any(|a| a == "--wrist"),
        );
    }
}
