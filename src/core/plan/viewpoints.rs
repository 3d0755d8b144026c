//! Whole-arm candidates: viewpoints around the jig (stand-off, height along the pillar, lateral
//! offset, tilt, roll and yaw of the sheet), each turned into joint readings by inverse
//! kinematics of the nominal model ([`crate::core::ik`]) from the taught pose, kept when inside
//! the joint limits and predicted (nominal model, planning margins) to see all five strings
//! where the campaign's quality gate accepts them (outside the ambiguous region of
//! [`crate::core::visibility::square_on_both_faces`], and under noise).
//! Every joint moves: this is the `moved_joints = "all"` kind of placement.
//!
//! A viewpoint is the jig's pose in the sensor frame,
//! `t_sensor_jig = Trans(0, lateral, standoff) · Rz(yaw) · Ry(tilt) · Rx(roll) · Trans(-height, 0, 0)`:
//! the sheet (`x_P = 0`) meets the pillar's axis `x_J` at `height` along it, `standoff` in
//! front of the sensor; the rotations turn the jig about that point (`trans-rz-ry-rx`).

use super::candidates::{predicted_crossings, shrunk_fov};
use crate::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use crate::core::fov::SensorFov;
use crate::core::ik::{solve_ik, IkSettings};
use crate::core::jig::{Crossing, FivePoints, Jig};
use crate::core::pose::{Iso3, Pose6};
use crate::core::profile::ReportedPoints;
use crate::core::profile::{label_reported_points, ExtractionSettings};
use crate::core::robot::RobotModel;
use crate::core::sim::gaussian;
use crate::core::visibility::crossings_square_on_both_faces;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

/// The ranges viewpoints are drawn from (uniformly). Lengths mm, angles degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewpointRanges {
    /// Stand-off range; `None`: the field of view's depth range.
    pub standoff_mm: Option<[f64; 2]>,
    /// Height of the sheet along the pillar, as fractions of the jig's height.
    pub height_fraction: [f64; 2],
    pub lateral_mm: f64,
    pub tilt_deg: f64,
    pub roll_deg: f64,
    pub yaw_deg: f64,
    /// Margins the crossings predicted by the nominal model keep: inside the field of view's
    /// width and depth range (mm), off the strings' ends (a fraction of their length, on top
    /// of the sensor's own `string_end_margin`), and above its smallest incidence (sine).
    /// Wider than the joint-range planner's `[plan]` margins: a viewpoint lies up to tens of
    /// degrees from the taught pose, and the nominal SCP's error of a few degrees moves its
    /// crossings by millimetres. On the whole-arm bench (`examples/kinematics_bench/`) the
    /// joint-range margins (5 mm, 0.05, none) lost 5 to 20 % of the planned poses to the true
    /// sensor's field of view, grazing strings first; these lose none.
    pub fov_margin_mm: f64,
    pub string_margin: f64,
    pub incidence_margin_sin: f64,
}

impl Default for ViewpointRanges {
    fn default() -> Self {
        ViewpointRanges {
            standoff_mm: None,
            height_fraction: [0.15, 0.85],
            lateral_mm: 40.0,
            tilt_deg: 40.0,
            roll_deg: 40.0,
            yaw_deg: 40.0,
            fov_margin_mm: 10.0,
            string_margin: 0.1,
            incidence_margin_sin: 0.05,
        }
    }
}

/// One drawn viewpoint and its joint readings.
#[derive(Debug, Clone, PartialEq)]
pub struct Viewpoint {
    pub t_sensor_jig: Iso3,
    /// Joint readings that realise it on the nominal model, radians.
    pub joints_rad: Vec<f64>,
}

/// Where the cell and the jig are.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewpointContext<'a> {
    pub robot: &'a RobotModel,
    pub t_flange_sensor: &'a Iso3,
    pub jig: &'a Jig,
    pub t_base_jig: &'a Iso3,
    pub fov: &'a SensorFov,
    pub taught_rad: &'a [f64],
    pub joint_min_rad: &'a [f64],
    pub joint_max_rad: &'a [f64],
    /// The campaign's extraction and quality gate, run on each candidate's predicted points
    /// (noise-free and with [`GATE_TRIALS`] draws of [`GATE_NOISE_FACTOR`] times
    /// `sensor_sigma_mm` noise): a view they refuse even once is dropped, since the campaign
    /// would retake it and then skip it, or pause.
    pub extraction: &'a ExtractionSettings,
    pub gate: &'a FivePointTolerances,
    /// The sensor's noise, mm per coordinate.
    pub sensor_sigma_mm: f64,
}

/// Noisy runs of the quality gate per candidate view.
pub const GATE_TRIALS: usize = 8;

/// The noise a candidate view must survive, in multiples of the sensor's: the true view differs
/// from the predicted one (the nominal SCP is off by degrees, the jig's holes by a tenth of a
/// millimetre), and a view the gate accepts only narrowly at the sensor's own noise is refused
/// at the true one again and again. On the whole-arm bench (`examples/kinematics_bench/`,
/// 5 cells x 42 campaigns of 6 x 15 poses, this check and the bench's measurement then still
/// without the extraction's shape checks) factors 1, 2 and 3 left 319, 153 and 69 poses skipped
/// after their retakes (746, 378 and 193 retakes); with them, factor 3 leaves 232 of 18,900
/// skipped (528 retakes).
pub const GATE_NOISE_FACTOR: f64 = 3.0;

/// Why no viewpoints were found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ViewpointError {
    #[error("bad viewpoint ranges: {0}")]
    Ranges(&'static str),
    #[error("only {found} of {wanted} viewpoints were reachable and visible after {draws} draws")]
    TooFew {
        found: usize,
        wanted: usize,
        draws: usize,
    },
}

impl ViewpointRanges {
    /// The check every draw makes, without drawing (for a configuration's `check-config`).
    pub fn validate(&self) -> Result<(), ViewpointError> {
        check(self)
    }
}

fn check(r: &ViewpointRanges) -> Result<(), ViewpointError> {
    let finite = [
        r.lateral_mm,
        r.tilt_deg,
        r.roll_deg,
        r.yaw_deg,
        r.fov_margin_mm,
        r.string_margin,
        r.incidence_margin_sin,
    ]
    .iter()
    .all(|v| v.is_finite() && *v >= 0.0);
    let [h0, h1] = r.height_fraction;
    if !finite || !(0.0..=1.0).contains(&h0) || !(h0..=1.0).contains(&h1) {
        return Err(ViewpointError::Ranges(
            "ranges must be finite and non-negative, heights fractions 0 <= lo <= hi <= 1",
        ));
    }
    if r.string_margin >= 0.4 || r.incidence_margin_sin >= 0.5 {
        return Err(ViewpointError::Ranges(
            "string_margin must be below 0.4 and incidence_margin_sin below 0.5",
        ));
    }
    if let Some([s0, s1]) = r.standoff_mm {
        if !(s0.is_finite() && s1.is_finite() && 0.0 < s0 && s0 <= s1) {
            return Err(ViewpointError::Ranges("standoff_mm must be 0 < lo <= hi"));
        }
    }
    Ok(())
}

/// The viewpoint's `t_sensor_jig` (see the module text).
pub fn viewpoint_pose(
    standoff_mm: f64,
    height_mm: f64,
    lateral_mm: f64,
    yaw_deg: f64,
    tilt_deg: f64,
    roll_deg: f64,
) -> Iso3 {
    Pose6 {
        x: 0.0,
        y: lateral_mm,
        z: standoff_mm,
        rx: roll_deg,
        ry: tilt_deg,
        rz: yaw_deg,
    }
    .to_isometry()
        * Iso3::translation(-height_mm, 0.0, 0.0)
}

/// Whether the campaign would refuse the view whose `crossings` the nominal model predicts: in
/// the ambiguous region (the sheet nearly square to the strings on both front faces), or
/// refused by the campaign's extraction and gate on the noise-free points or on any of
/// [`GATE_TRIALS`] noisier copies (not a front view of the jig, a weak view: two jig poses
/// fitting about equally well, a face too short). Such a pose would cost the campaign its
/// retakes and then be skipped, or pause it.
fn gate_refuses<R: Rng + ?Sized>(
    ctx: &ViewpointContext,
    crossings: &[Crossing; 5],
    rng: &mut R,
) -> bool {
    if crossings_square_on_both_faces(crossings, ctx.jig.side_mm) {
        return true;
    }
    let points: FivePoints = std::array::from_fn(|i| crossings[i].yz_sensor);
    let sigma_mm = GATE_NOISE_FACTOR * ctx.sensor_sigma_mm;
    (0..=GATE_TRIALS).any(|trial| {
        let mut noisy = points;
        if trial > 0 {
            for p in noisy.iter_mut() {
                p.x += sigma_mm * gaussian(rng);
                p.y += sigma_mm * gaussian(rng);
            }
        }
        campaign_refuses(ctx, &noisy)
    })
}

/// What the campaign does with five measured points: the extraction's shape checks and
/// labelling (the middle string nearest, the spacings and collinearity the jig allows), then
/// the quality gate (`daemon::engine::measure`'s `extract` and `gate`).
fn campaign_refuses(ctx: &ViewpointContext, points: &FivePoints) -> bool {
    let reported = ReportedPoints {
        frame_counter: 0,
        timestamp_us: 0,
        points_sensor: points.to_vec(),
    };
    match label_reported_points(&reported, ctx.jig, ctx.extraction) {
        Ok(e) => {
            jig_pose_from_five_points(ctx.jig, &e.points, Labelling::Unknown, ctx.gate).is_err()
        }
        Err(_) => true,
    }
}

/// Draws up to `wanted` reachable, visible, unambiguous viewpoints in at most `max_draws` draws; fewer than
/// `required` is an error.
pub fn draw_viewpoints<R: Rng + ?Sized>(
    ctx: &ViewpointContext,
    ranges: &ViewpointRanges,
    wanted: usize,
    required: usize,
    max_draws: usize,
    rng: &mut R,
) -> Result<Vec<Viewpoint>, ViewpointError> {
    check(ranges)?;
    let mut fov = shrunk_fov(ctx.fov, ranges.fov_margin_mm, ranges.string_margin);
    fov.min_incidence_sin = (fov.min_incidence_sin + ranges.incidence_margin_sin).min(0.99);
    let [s0, s1] = ranges.standoff_mm.unwrap_or([fov.z_min_mm, fov.z_max_mm]);
    let [h0, h1] = ranges.height_fraction;
    let uniform = |rng: &mut R, lo: f64, hi: f64| {
        if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        }
    };
    let settings = IkSettings::default();
    let mut out: Vec<Viewpoint> = Vec::with_capacity(wanted);
    let mut draws = 0;
    while out.len() < wanted && draws < max_draws {
        draws += 1;
        let t_sensor_jig = viewpoint_pose(
            uniform(rng, s0, s1),
            uniform(rng, h0, h1) * ctx.jig.height_mm,
            uniform(rng, -ranges.lateral_mm, ranges.lateral_mm),
            uniform(rng, -ranges.yaw_deg, ranges.yaw_deg),
            uniform(rng, -ranges.tilt_deg, ranges.tilt_deg),
            uniform(rng, -ranges.roll_deg, ranges.roll_deg),
        );
        let t_base_sensor = ctx.t_base_jig * t_sensor_jig.inverse();
        let Ok(q) = solve_ik(
            ctx.robot,
            ctx.t_flange_sensor,
            &t_base_sensor,
            ctx.taught_rad,
            ctx.joint_min_rad,
            ctx.joint_max_rad,
            &settings,
        ) else {
            continue;
        };
        let seen = predicted_crossings(
            ctx.robot,
            ctx.t_flange_sensor,
            ctx.jig,
            ctx.t_base_jig,
            &fov,
            &q,
        );
        if seen.is_ok_and(|crossings| !gate_refuses(ctx, &crossings, rng)) {
            out.push(Viewpoint {
                t_sensor_jig,
                joints_rad: q,
            });
        }
    }
    if out.len() < required {
        return Err(ViewpointError::TooFew {
            found: out.len(),
            wanted,
            draws,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::{SimCell, SimConfig};
    use rand::SeedableRng;

    #[test]
    fn viewpoints_move_every_joint_stay_in_limits_and_see_the_jig() {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let p = &cell.truth.placements[0];
        let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
        let lo = vec![-170f64.to_radians(); 6];
        let hi = vec![170f64.to_radians(); 6];
        let ctx = ViewpointContext {
            robot: &cell.robot_nominal,
            t_flange_sensor: &t_flange_sensor,
            jig: &cell.jig_nominal,
            t_base_jig: &p.t_base_jig,
            fov: &cell.fov,
            taught_rad: &p.taught_joints_rad,
            joint_min_rad: &lo,
            joint_max_rad: &hi,
            extraction: &ExtractionSettings::default(),
            gate: &FivePointTolerances::default(),
            sensor_sigma_mm: 0.05,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let views =
            draw_viewpoints(&ctx, &ViewpointRanges::default(), 20, 20, 2000, &mut rng).unwrap();
        let mut moved = [0.0f64; 6];
        for v in &views {
            for j in 0..6 {
                assert!(v.joints_rad[j] >= lo[j] && v.joints_rad[j] <= hi[j]);
                moved[j] = moved[j].max((v.joints_rad[j] - p.taught_joints_rad[j]).abs());
            }
            // The nominal model at the readings puts the sensor at the viewpoint.
            let t = cell.robot_nominal.t_base_flange(&v.joints_rad).unwrap() * t_flange_sensor;
            let want = p.t_base_jig * v.t_sensor_jig.inverse();
            assert!((t.translation.vector - want.translation.vector).norm() < 1e-4);
            // ... where the quality gate accepts what the nominal model predicts.
            let crossings =
                crate::core::measurement::predict_all(&cell.jig_nominal, &t, &p.t_base_jig)
                    .unwrap();
            assert!(!crossings_square_on_both_faces(
                &crossings,
                cell.jig_nominal.side_mm
            ));
            let points: FivePoints = std::array::from_fn(|i| crossings[i].yz_sensor);
            let gate = FivePointTolerances::default();
            assert!(jig_pose_from_five_points(
                &cell.jig_nominal,
                &points,
                Labelling::Unknown,
                &gate
            )
            .is_ok());
        }
        assert!(moved.iter().all(|m| *m > 0.5f64.to_radians()), "{moved:?}");
        // Ranges that cannot work are named.
        let bad = ViewpointRanges {
            height_fraction: [0.8, 0.2],
            ..ViewpointRanges::default()
        };
        assert!(matches!(
            draw_viewpoints(&ctx, &bad, 1, 1, 10, &mut rng),
            Err(ViewpointError::Ranges(_))
        ));
        for bad in [
            ViewpointRanges {
                string_margin: 0.45,
                ..ViewpointRanges::default()
            },
            ViewpointRanges {
                fov_margin_mm: f64::NAN,
                ..ViewpointRanges::default()
            },
            ViewpointRanges {
                incidence_margin_sin: -0.1,
                ..ViewpointRanges::default()
            },
        ] {
            assert!(
                matches!(
                    draw_viewpoints(&ctx, &bad, 1, 1, 10, &mut rng),
                    Err(ViewpointError::Ranges(_))
                ),
                "{bad:?}"
            );
        }
    }
}
