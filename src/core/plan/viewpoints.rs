//! Whole-arm candidates: viewpoints around the jig (stand-off, height along the pillar, lateral
//! offset, tilt, roll and yaw of the sheet), each turned into joint readings by inverse
//! kinematics of the nominal model ([`crate::core::ik`]) from the taught pose, kept when inside
//! the joint limits and predicted (nominal model, planning margins) to see all five strings.
//! Every joint moves: this is the `moved_joints = "all"` kind of placement.
//!
//! A viewpoint is the jig's pose in the sensor frame,
//! `t_sensor_jig = Trans(0, lateral, standoff) · Rz(yaw) · Ry(tilt) · Rx(roll) · Trans(-height, 0, 0)`:
//! the sheet (`x_P = 0`) meets the pillar's axis `x_J` at `height` along it, `standoff` in
//! front of the sensor; the rotations turn the jig about that point (`trans-rz-ry-rx`).

use super::candidates::{predicted_view, shrunk_fov};
use crate::core::fov::SensorFov;
use crate::core::ik::{solve_ik, IkSettings};
use crate::core::jig::Jig;
use crate::core::pose::{Iso3, Pose6};
use crate::core::robot::RobotModel;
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
}

impl Default for ViewpointRanges {
    fn default() -> Self {
        ViewpointRanges {
            standoff_mm: None,
            height_fraction: [0.25, 0.75],
            lateral_mm: 20.0,
            tilt_deg: 20.0,
            roll_deg: 20.0,
            yaw_deg: 25.0,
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
    pub fov_margin_mm: f64,
    pub string_margin: f64,
}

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

fn check(r: &ViewpointRanges) -> Result<(), ViewpointError> {
    let finite = [r.lateral_mm, r.tilt_deg, r.roll_deg, r.yaw_deg]
        .iter()
        .all(|v| v.is_finite() && *v >= 0.0);
    let [h0, h1] = r.height_fraction;
    if !finite || !(0.0..=1.0).contains(&h0) || !(h0..=1.0).contains(&h1) {
        return Err(ViewpointError::Ranges(
            "ranges must be finite and non-negative, heights fractions 0 <= lo <= hi <= 1",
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

/// Draws up to `wanted` reachable, visible viewpoints in at most `max_draws` draws; fewer than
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
    let fov = shrunk_fov(ctx.fov, ctx.fov_margin_mm, ctx.string_margin);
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
        if predicted_view(
            ctx.robot,
            ctx.t_flange_sensor,
            ctx.jig,
            ctx.t_base_jig,
            &fov,
            &q,
        )
        .is_ok()
        {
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
            fov_margin_mm: 5.0,
            string_margin: 0.05,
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
    }
}
