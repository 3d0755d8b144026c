//! How a campaign measures the bench cell (`cell.rs`, shared with `kinematics_choice`): the
//! configured quality gate and retakes, the planned viewpoints, the held-out point error.
//!
//! Poses: `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and degrees.

pub(crate) use super::cell::*;
use super::*;

/// Whole-arm viewpoint candidates drawn per calibration placement for the design.
pub(crate) const CANDIDATES: usize = 400;
/// A kinematic model must predict the held-out placements this much better than SCP only.
pub(crate) const MIN_GAIN: f64 = scpcal::core::identify::selection::DEFAULT_MIN_RELATIVE_GAIN;

/// What a campaign on this cell applies, from the documented configuration
/// (`config/scpcal.toml`): the quality gate as `[campaign]` sets it (retakes and the `h1`
/// disagreement) and the extraction settings. Read once.
pub(crate) fn configured() -> &'static (QualityGate, ExtractionSettings) {
    static CONFIGURED: std::sync::OnceLock<(QualityGate, ExtractionSettings)> =
        std::sync::OnceLock::new();
    CONFIGURED.get_or_init(|| {
        let settings = scpcal::daemon::config::parse(
            include_str!("../../config/scpcal.toml"),
            "config/scpcal.toml",
        )
        .expect("the documented configuration is valid");
        (settings.campaign.quality_gate(), settings.extraction)
    })
}

/// Everything one cell's scenarios share.
pub(crate) struct Bench {
    pub(crate) cell: SimCell,
    /// Whole-arm viewpoint candidates per calibration placement (nominal IK), radians.
    pub(crate) candidates: Vec<Vec<Vec<f64>>>,
    /// Validation scan poses (readings = actual), and the sheet points measured at each.
    pub(crate) validation: Vec<Vec<f64>>,
    pub(crate) points_in_sensor: Vec<Point3<f64>>,
}

pub(crate) fn viewpoints(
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
    pub(crate) fn new(seed: u64) -> Bench {
        Bench::with(seed, ALL_SOURCES)
    }

    pub(crate) fn with(seed: u64, sources: Sources) -> Bench {
        Bench::with_candidates(seed, sources, &ViewpointRanges::default(), CANDIDATES)
    }

    /// A bench cell whose calibration candidates come from `ranges`, `count` per placement.
    pub(crate) fn with_candidates(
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
    pub(crate) fn dataset(&self, poses: &[Vec<Vec<f64>>], seed: u64) -> CalibrationData {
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
    pub(crate) fn held_out_mm(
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

    pub(crate) fn solved_mm(&self, data: &CalibrationData, opts: &MlOptions) -> f64 {
        match ml::solve(data, opts) {
            Ok(sol) => self.held_out_mm(&sol.state.robot, &sol.state.t_flange_sensor),
            Err(e) => {
                eprintln!("  solve failed: {e}");
                f64::NAN
            }
        }
    }

    pub(crate) fn workspace(&self) -> Workspace {
        Workspace {
            configs_rad: self.validation.clone(),
            points_in_sensor: self
                .points_in_sensor
                .iter()
                .map(|p| [p.x, p.y, p.z])
                .collect(),
        }
    }

    pub(crate) fn nominal_state(&self, placements: usize) -> MlState {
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
