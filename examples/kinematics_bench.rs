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
//! `-- --study N`: its prediction as the viewpoint ranges widen and the candidates grow.

use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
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
use scpcal::core::robot::{DhJointDeg, RobotModel};
use scpcal::core::sim::{PlacementConfig, SimCell, SimConfig};

const CALIBRATION: usize = 6;
/// Whole-arm viewpoint candidates drawn per calibration placement for the design.
const CANDIDATES: usize = 400;
const VALIDATION_POSES: usize = 20;
const JIG_SIGMA_MM: f64 = 0.05;
/// A kinematic model must predict the held-out placements this much better than SCP only.
const MIN_GAIN: f64 = scpcal::core::identify::selection::DEFAULT_MIN_RELATIVE_GAIN;
const MAX_ANGLE_ERROR_DEG: f64 = 0.05;
const MAX_LENGTH_ERROR_MM: f64 = 0.5;

/// What a campaign on this cell applies, from the documented configuration
/// (`config/scpcal.toml`): the quality gate as `[campaign]` sets it (retakes and the `h1`
/// disagreement) and the extraction settings. Read once.
fn configured() -> &'static (QualityGate, ExtractionSettings) {
    static CONFIGURED: std::sync::OnceLock<(QualityGate, ExtractionSettings)> =
        std::sync::OnceLock::new();
    CONFIGURED.get_or_init(|| {
        let settings = scpcal::daemon::config::parse(
            include_str!("../config/scpcal.toml"),
            "config/scpcal.toml",
        )
        .expect("the documented configuration is valid");
        (settings.campaign.quality_gate(), settings.extraction)
    })
}

fn taught(name: &str, q: [f64; 6]) -> PlacementConfig {
    PlacementConfig {
        name: name.to_string(),
        taught_joints_deg: q.to_vec(),
        t_sensor_jig_at_taught: scpcal::core::testkit::standard_view(),
    }
}

/// Which error sources a bench cell has (all of them for the bench's figures; the
/// `--decompose` check switches them on one at a time).
#[derive(Debug, Clone, Copy)]
struct Sources {
    robot_errors: bool,
    jig_errors: bool,
    noise: bool,
}

const ALL_SOURCES: Sources = Sources {
    robot_errors: true,
    jig_errors: true,
    noise: true,
};

fn cell_with(seed: u64, sources: Sources) -> SimCell {
    let mut rng = StdRng::seed_from_u64(seed ^ 0xd11e);
    let mut config = SimConfig {
        seed,
        jig_manufacturing_sigma_mm: if sources.jig_errors {
            JIG_SIGMA_MM
        } else {
            0.0
        },
        ..SimConfig::default()
    };
    if !sources.noise {
        config.sensor_sigma_mm = 0.0;
        config.joint_sigma_deg = 0.0;
    }
    let mut u = |max: f64| rng.random_range(-max..=max);
    config.robot_errors = (0..6)
        .map(|_| DhJointDeg {
            theta_offset: u(MAX_ANGLE_ERROR_DEG),
            d: u(MAX_LENGTH_ERROR_MM),
            a: u(MAX_LENGTH_ERROR_MM),
            alpha: u(MAX_ANGLE_ERROR_DEG),
        })
        .collect();
    if !sources.robot_errors {
        for e in &mut config.robot_errors {
            *e = DhJointDeg {
                theta_offset: 0.0,
                d: 0.0,
                a: 0.0,
                alpha: 0.0,
            };
        }
    }
    config.placements = vec![
        taught("C1", [-45.0, 5.0, -5.0, 0.0, -60.0, 0.0]),
        taught("C2", [-15.0, 20.0, 5.0, 10.0, -70.0, 30.0]),
        taught("C3", [15.0, 0.0, 10.0, -15.0, -50.0, -20.0]),
        taught("C4", [45.0, 15.0, -10.0, 5.0, -65.0, 10.0]),
        taught("C5", [-30.0, 30.0, 15.0, -10.0, -55.0, -30.0]),
        taught("C6", [30.0, -5.0, 0.0, 15.0, -75.0, 20.0]),
        taught("V1", [-60.0, 10.0, 0.0, 0.0, -60.0, 0.0]),
        taught("V2", [0.0, 25.0, -10.0, 5.0, -60.0, 15.0]),
        taught("V3", [60.0, 5.0, 10.0, -5.0, -65.0, -10.0]),
    ];
    SimCell::new(&config).expect("the bench cell is valid")
}

/// Everything one cell's scenarios share.
struct Bench {
    cell: SimCell,
    /// Whole-arm viewpoint candidates per calibration placement (nominal IK), radians.
    candidates: Vec<Vec<Vec<f64>>>,
    /// Validation scan poses (readings = actual), and the sheet points measured at each.
    validation: Vec<Vec<f64>>,
    points_in_sensor: Vec<Point3<f64>>,
}

/// Where the cell scans: the validation places' poses are drawn from these ranges (the
/// narrower viewpoint ranges of the first whole-arm planner, kept fixed so that the measure
/// does not move when the calibration's viewpoint defaults do).
fn scan_ranges() -> ViewpointRanges {
    ViewpointRanges {
        standoff_mm: None,
        height_fraction: [0.25, 0.75],
        lateral_mm: 20.0,
        tilt_deg: 20.0,
        roll_deg: 20.0,
        yaw_deg: 25.0,
        ..ViewpointRanges::default()
    }
}

/// Where the planner believes placement `p`'s jig stands, as the daemon does: the jig's pose
/// measured in the sensor frame at the taught pose, carried into the base by the NOMINAL robot
/// and SCP (`engine/predict.rs`). It is off the truth by what the calibration is for, so the
/// taught view itself is predicted exactly and the views around it less so.
fn assumed_t_base_jig(cell: &SimCell, p: usize) -> Iso3 {
    let pl = &cell.truth.placements[p];
    let t_base_sensor = cell
        .robot_nominal
        .t_base_flange(&pl.taught_joints_rad)
        .expect("taught joints fit the robot")
        * cell.t_flange_sensor_nominal.to_isometry();
    t_base_sensor
        * cell.config.placements[p]
            .t_sensor_jig_at_taught
            .to_isometry()
}

fn viewpoints(
    cell: &SimCell,
    p: usize,
    count: usize,
    seed: u64,
    limits: &(Vec<f64>, Vec<f64>),
    ranges: &ViewpointRanges,
) -> Vec<Vec<f64>> {
    let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
    let pl = &cell.truth.placements[p];
    let t_base_jig = assumed_t_base_jig(cell, p);
    let ctx = ViewpointContext {
        robot: &cell.robot_nominal,
        t_flange_sensor: &t_flange_sensor,
        jig: &cell.jig_nominal,
        t_base_jig: &t_base_jig,
        fov: &cell.fov,
        taught_rad: &pl.taught_joints_rad,
        joint_min_rad: &limits.0,
        joint_max_rad: &limits.1,
        extraction: &configured().1,
        gate: &configured().0.tolerances(),
        sensor_sigma_mm: cell.config.sensor_sigma_mm,
    };
    let mut rng = StdRng::seed_from_u64(seed);
    draw_viewpoints(&ctx, ranges, count, 1, 50 * count, &mut rng)
        .expect("viewpoints around the jig")
        .into_iter()
        .map(|v| v.joints_rad)
        .collect()
}

impl Bench {
    fn new(seed: u64) -> Bench {
        Bench::with(seed, ALL_SOURCES)
    }

    fn with(seed: u64, sources: Sources) -> Bench {
        Bench::with_candidates(seed, sources, &ViewpointRanges::default(), CANDIDATES)
    }

    /// A bench cell whose calibration candidates come from `ranges`, `count` per placement.
    fn with_candidates(
        seed: u64,
        sources: Sources,
        ranges: &ViewpointRanges,
        count: usize,
    ) -> Bench {
        let cell = cell_with(seed, sources);
        let limits = (vec![-170f64.to_radians(); 6], vec![170f64.to_radians(); 6]);
        let candidates = (0..CALIBRATION)
            .map(|p| viewpoints(&cell, p, count, seed * 100 + p as u64, &limits, ranges))
            .collect();
        let validation = (CALIBRATION..CALIBRATION + 3)
            .flat_map(|p| {
                viewpoints(
                    &cell,
                    p,
                    VALIDATION_POSES,
                    seed * 100 + 50 + p as u64,
                    &limits,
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
            candidates,
            validation,
            points_in_sensor,
        }
    }

    /// Measures configurations (actual joints) per calibration placement with noise, as a
    /// campaign would: a pose the true sensor cannot use (a string out of view) is lost; one
    /// whose points the campaign refuses (the extraction's shape checks, then the core's
    /// quality gate, both as configured: see [`configured`]) is measured again up to the
    /// configured retakes, then skipped.
    fn dataset(&self, poses: &[Vec<Vec<f64>>], seed: u64) -> CalibrationData {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut samples = Vec::new();
        let (mut unseen, mut retakes, mut skipped, mut total) = (0, 0, 0, 0);
        let (gate, extraction) = configured();
        for (p, qs) in poses.iter().enumerate() {
            for (k, q) in qs.iter().enumerate() {
                total += 1;
                let mut accepted = None;
                for attempt in 0..=gate.retakes {
                    let Some(points) = self.cell.measure(p, q, &mut rng) else {
                        break;
                    };
                    retakes += usize::from(attempt > 0);
                    let reported = ReportedPoints {
                        frame_counter: 0,
                        timestamp_us: 0,
                        points_sensor: points.to_vec(),
                    };
                    let refused =
                        label_reported_points(&reported, &self.cell.jig_nominal, extraction)
                            .map_err(|e| e.to_string())
                            .and_then(|e| {
                                gate.check(&self.cell.jig_nominal, &e.points)
                                    .map_err(|e| e.to_string())
                            });
                    if refused.is_ok() {
                        accepted = Some(points);
                        break;
                    }
                }
                match accepted {
                    Some(points) => samples.push(Sample {
                        id: format!("{}-{:02}", self.cell.truth.placements[p].name, k + 1),
                        placement: p,
                        joints_rad: self.cell.read_joints(q, &mut rng),
                        points,
                    }),
                    None if self.cell.true_crossings(p, q).is_none() => unseen += 1,
                    None => skipped += 1,
                }
            }
        }
        if unseen + retakes + skipped > 0 {
            println!(
                "  of {total} poses: {unseen} not seen by the true sensor, {retakes} retakes, {skipped} skipped after {} retakes",
                gate.retakes
            );
        }
        CalibrationData {
            robot_nominal: self.cell.robot_nominal.clone(),
            jig: self.cell.jig_nominal.clone(),
            t_flange_sensor_nominal: self.cell.t_flange_sensor_nominal,
            placements: self.cell.truth.placements[..poses.len()]
                .iter()
                .map(|p| p.name.clone())
                .collect(),
            samples,
        }
    }

    /// The held-out rigid-aligned point error of a calibration, mm.
    fn held_out_mm(
        &self,
        robot: &RobotModel,
        t_flange_sensor: &scpcal::core::pose::PoseParams,
    ) -> f64 {
        let cal = CellCalibration {
            robot: robot.clone(),
            t_flange_sensor: *t_flange_sensor,
        };
        let truth = CellCalibration {
            robot: self.cell.truth.robot.clone(),
            t_flange_sensor: self.cell.truth.t_flange_sensor,
        };
        let mut got = Vec::new();
        let mut want = Vec::new();
        for q in &self.validation {
            for p in &self.points_in_sensor {
                got.push(point_in_base(&cal, q, p).expect("valid readings"));
                want.push(point_in_base(&truth, q, p).expect("valid readings"));
            }
        }
        rigid_aligned_rms(&got, &want).expect("enough points")
    }

    fn solved_mm(&self, data: &CalibrationData, opts: &MlOptions) -> f64 {
        match ml::solve(data, opts) {
            Ok(sol) => self.held_out_mm(&sol.state.robot, &sol.state.t_flange_sensor),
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

    fn nominal_state(&self, placements: usize) -> MlState {
        MlState::new(
            self.cell.robot_nominal.clone(),
            self.cell.t_flange_sensor_nominal,
            self.cell.jig_nominal.clone(),
            (0..placements)
                .map(|p| assumed_t_base_jig(&self.cell, p))
                .collect::<Vec<Iso3>>(),
        )
    }
}

/// The priors are the cell's tolerances: a uniform error of up to 0.05 degrees / 0.5 mm has a
/// standard deviation of that over the square root of three; the jig's holes are Gaussian.
fn priors() -> PriorOptions {
    PriorOptions {
        angle_std_deg: MAX_ANGLE_ERROR_DEG / 3f64.sqrt(),
        length_std_mm: MAX_LENGTH_ERROR_MM / 3f64.sqrt(),
        jig_hole_std_mm: Some(JIG_SIGMA_MM),
        ..PriorOptions::default()
    }
}

fn scp_only() -> MlOptions {
    MlOptions::default()
}

fn map_all(robot: &RobotModel, jig: bool) -> MlOptions {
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
fn three_ways(b: &Bench, data: &CalibrationData, jig: bool) -> (f64, f64, f64, String) {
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
struct Planned {
    model: PointErrorModel,
    spec: ModelSpec,
    fixed: Vec<Vec<Vec<f64>>>,
    poses: Vec<Vec<Vec<f64>>>,
    predicted: f64,
    design: scpcal::core::plan::whole_arm::WholeArmDesign,
}

fn plan_campaign(b: &Bench) -> Planned {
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

fn configs_of(poses: &[Vec<Vec<f64>>]) -> Vec<(usize, Vec<f64>)> {
    poses
        .iter()
        .enumerate()
        .flat_map(|(p, qs)| qs.iter().map(move |q| (p, q.clone())))
        .collect()
}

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

fn main() {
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
                "plan: {} placements x {} poses predicted to reach 0.10 mm ({:.3} mm)",
                c.placements, c.poses_per_placement, c.predicted_mm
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
