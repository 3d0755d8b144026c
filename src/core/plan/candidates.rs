//! Candidate poses around a taught pose, and an order that keeps joint travel short.
//!
//! A candidate is kept only outside the ambiguous region
//! ([`crate::core::visibility::crossings_square_on_both_faces`]): a view with the sheet
//! nearly square to the strings on both front faces is refused by the quality gate under
//! noise, so measuring it would be a wasted pose. The taught pose is measured anyway and is not
//! held to it.

use crate::core::fov::{SensorFov, ViewProblem};
use crate::core::jig::{Crossing, Jig};
use crate::core::measurement::predict_all;
use crate::core::pose::Iso3;
use crate::core::robot::RobotModel;
use crate::core::visibility::crossings_square_on_both_faces;
use rand::{Rng, RngExt};

/// How candidates are drawn around a taught pose.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateSettings {
    /// Joints moved (0-based).
    pub moved_joints: Vec<usize>,
    /// Half-range of the uniform draw per moved joint, radians.
    pub range_rad: Vec<f64>,
    /// Candidates wanted.
    pub count: usize,
    /// Fewest candidates that still make a plan (the poses to choose); fewer is an error.
    pub required: usize,
    /// Draws tried before giving up (each must be inside the limits and visible).
    pub max_draws: usize,
    /// Joint limits, radians.
    pub joint_min_rad: Vec<f64>,
    pub joint_max_rad: Vec<f64>,
    /// Safety margin on the field of view: mm inside its width and depth range, and this
    /// fraction more of each string's end kept clear.
    pub fov_margin_mm: f64,
    pub string_margin: f64,
}

/// Why no plan could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CandidateError {
    #[error("the taught pose does not see the jig (predicted by the nominal model): {0}")]
    TaughtNotVisible(ViewProblem),
    #[error("the taught pose is outside the joint limits at joint {joint}")]
    TaughtOutsideLimits { joint: usize },
    #[error("no feasible candidate: none of {draws} draws around the taught pose is inside the limits and predicted to see all five strings (with the planning margins)")]
    NoFeasibleCandidate { draws: usize },
    #[error("only {found} candidates are inside the limits and predicted to see all five strings after {draws} draws; {required} are needed")]
    TooFewCandidates {
        found: usize,
        required: usize,
        draws: usize,
    },
    #[error("bad candidate settings: {0}")]
    Settings(&'static str),
}

/// The field of view grown by the planning margins: what the sensor may still see when the
/// true SCP differs from the nominal one by as much as the margins allow for. A pose the
/// nominal model puts outside the real field of view, but inside this one, is near the edge:
/// the nominal model cannot tell whether it sees the jig (the seed cell's documented poses
/// C-02, C-04 and C-05 are such poses: the nominal model puts them 1.4 mm, 0.3 mm and 0.9 mm
/// outside, the true sensor sees them 1.4 mm, 2.4 mm and 0.3 mm inside).
pub fn grown_fov(fov: &SensorFov, margin_mm: f64, string_margin: f64) -> SensorFov {
    SensorFov {
        y_half_width_mm: fov.y_half_width_mm + margin_mm,
        z_min_mm: (fov.z_min_mm - margin_mm).max(0.0),
        z_max_mm: fov.z_max_mm + margin_mm,
        min_incidence_sin: fov.min_incidence_sin,
        string_end_margin: (fov.string_end_margin - string_margin).max(0.0),
    }
}

/// The field of view shrunk by the planning margins.
pub fn shrunk_fov(fov: &SensorFov, margin_mm: f64, string_margin: f64) -> SensorFov {
    SensorFov {
        y_half_width_mm: (fov.y_half_width_mm - margin_mm).max(0.0),
        z_min_mm: fov.z_min_mm + margin_mm,
        z_max_mm: (fov.z_max_mm - margin_mm).max(fov.z_min_mm + margin_mm),
        min_incidence_sin: fov.min_incidence_sin,
        string_end_margin: (fov.string_end_margin + string_margin).min(0.49),
    }
}

/// Whether the nominal model predicts that the sensor at joints `q_rad` sees all five strings.
pub fn predicted_view(
    robot: &RobotModel,
    t_flange_sensor: &Iso3,
    jig: &Jig,
    t_base_jig: &Iso3,
    fov: &SensorFov,
    q_rad: &[f64],
) -> Result<(), ViewProblem> {
    predicted_crossings(robot, t_flange_sensor, jig, t_base_jig, fov, q_rad).map(|_| ())
}

/// The crossings the nominal model predicts at joints `q_rad`, when all five are in view.
pub fn predicted_crossings(
    robot: &RobotModel,
    t_flange_sensor: &Iso3,
    jig: &Jig,
    t_base_jig: &Iso3,
    fov: &SensorFov,
    q_rad: &[f64],
) -> Result<[Crossing; 5], ViewProblem> {
    let t_base_flange = robot
        .t_base_flange(q_rad)
        .map_err(|_| ViewProblem::BadFov("joint readings do not fit the robot"))?;
    let crossings = predict_all(jig, &(t_base_flange * t_flange_sensor), t_base_jig)
        .map_err(ViewProblem::Parallel)?;
    fov.check(&crossings)?;
    Ok(crossings)
}

/// Draws candidates uniformly around `taught_rad`: each inside the limits, predicted (by the
/// nominal model, with margins) to see all five strings and outside the ambiguous region (not
/// square to the strings on both faces). The taught pose is not among them.
///
/// The taught pose itself is checked against the sensor's real field of view, not the shrunk
/// one: it is measured whatever the plan, so it only has to see the jig. Stops at
/// `settings.count` candidates or `settings.max_draws` draws; fewer than `settings.required`
/// is an error.
#[allow(clippy::too_many_arguments)]
pub fn draw_candidates<R: Rng + ?Sized>(
    robot: &RobotModel,
    t_flange_sensor: &Iso3,
    jig: &Jig,
    t_base_jig: &Iso3,
    fov: &SensorFov,
    taught_rad: &[f64],
    settings: &CandidateSettings,
    rng: &mut R,
) -> Result<Vec<Vec<f64>>, CandidateError> {
    let n = robot.joint_count();
    if settings.moved_joints.len() != settings.range_rad.len()
        || settings.moved_joints.iter().any(|j| *j >= n)
        || settings.joint_min_rad.len() != n
        || settings.joint_max_rad.len() != n
        || taught_rad.len() != n
    {
        return Err(CandidateError::Settings(
            "joint lists do not match the robot",
        ));
    }
    let inside = |q: &[f64]| {
        q.iter()
            .zip(settings.joint_min_rad.iter().zip(&settings.joint_max_rad))
            .position(|(v, (lo, hi))| !(v >= lo && v <= hi))
    };
    if let Some(j) = inside(taught_rad) {
        return Err(CandidateError::TaughtOutsideLimits { joint: j + 1 });
    }
    if !(settings.fov_margin_mm.is_finite()
        && settings.fov_margin_mm >= 0.0
        && settings.string_margin.is_finite()
        && settings.string_margin >= 0.0
        && settings
            .range_rad
            .iter()
            .all(|r| r.is_finite() && *r >= 0.0))
    {
        return Err(CandidateError::Settings(
            "margins and ranges must be finite and not negative",
        ));
    }
    predicted_view(robot, t_flange_sensor, jig, t_base_jig, fov, taught_rad)
        .map_err(CandidateError::TaughtNotVisible)?;
    let fov = shrunk_fov(fov, settings.fov_margin_mm, settings.string_margin);
    let mut out = Vec::with_capacity(settings.count);
    let mut draws = 0;
    while out.len() < settings.count && draws < settings.max_draws {
        draws += 1;
        let mut q = taught_rad.to_vec();
        for (j, r) in settings.moved_joints.iter().zip(&settings.range_rad) {
            q[*j] += rng.random_range(-1.0..=1.0) * r;
        }
        let seen = || predicted_crossings(robot, t_flange_sensor, jig, t_base_jig, &fov, &q);
        if inside(&q).is_none()
            && seen().is_ok_and(|c| !crossings_square_on_both_faces(&c, jig.side_mm))
        {
            out.push(q);
        }
    }
    if out.is_empty() && settings.required > 0 {
        return Err(CandidateError::NoFeasibleCandidate { draws });
    }
    if out.len() < settings.required {
        return Err(CandidateError::TooFewCandidates {
            found: out.len(),
            required: settings.required,
            draws,
        });
    }
    Ok(out)
}

/// Travel time between two poses for a controller that moves all joints together: the largest
/// single joint move decides.
pub fn travel(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Orders `poses` to keep the total travel from `start` short: nearest neighbour, then 2-opt
/// until no reversal helps. Open path (the robot does not return to the start).
pub fn order_for_short_travel(start: &[f64], mut poses: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut ordered: Vec<Vec<f64>> = Vec::with_capacity(poses.len());
    let mut at = start.to_vec();
    while !poses.is_empty() {
        let (k, _) = poses
            .iter()
            .enumerate()
            .map(|(k, p)| (k, travel(&at, p)))
            .fold(
                (0, f64::INFINITY),
                |best, c| if c.1 < best.1 { c } else { best },
            );
        at = poses.swap_remove(k);
        ordered.push(at.clone());
    }
    // 2-opt on the open path start -> ordered[0] -> ... ; reversing ordered[i..=j].
    let n = ordered.len();
    let node = |ordered: &Vec<Vec<f64>>, i: isize| -> Vec<f64> {
        if i < 0 {
            start.to_vec()
        } else {
            ordered[i as usize].clone()
        }
    };
    let mut improved = true;
    let mut rounds = 0;
    while improved && rounds < 50 {
        improved = false;
        rounds += 1;
        for i in 0..n {
            for j in i + 1..n {
                let before = node(&ordered, i as isize - 1);
                let old = travel(&before, &ordered[i])
                    + if j + 1 < n {
                        travel(&ordered[j], &ordered[j + 1])
                    } else {
                        0.0
                    };
                let new = travel(&before, &ordered[j])
                    + if j + 1 < n {
                        travel(&ordered[i], &ordered[j + 1])
                    } else {
                        0.0
                    };
                if new + 1e-12 < old {
                    ordered[i..=j].reverse();
                    improved = true;
                }
            }
        }
    }
    ordered
}

/// Total travel of a path from `start` through `poses`.
pub fn path_travel(start: &[f64], poses: &[Vec<f64>]) -> f64 {
    let mut at = start;
    let mut total = 0.0;
    for p in poses {
        total += travel(at, p);
        at = p;
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn ordering_never_lengthens_the_path() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for _ in 0..50 {
            let poses: Vec<Vec<f64>> = (0..8)
                .map(|_| (0..6).map(|_| rng.random_range(-1.0..1.0)).collect())
                .collect();
            let start = vec![0.0; 6];
            let ordered = order_for_short_travel(&start, poses.clone());
            assert_eq!(ordered.len(), poses.len());
            for p in &poses {
                assert!(ordered.contains(p));
            }
            assert!(path_travel(&start, &ordered) <= path_travel(&start, &poses) + 1e-12);
        }
    }

    /// A taught view square to the strings on both faces (the jig as
    /// `daemon::plan::default_t_sensor_jig` assumes it): the wrist moves around it that stay
    /// square are dropped, the tilted ones kept.
    #[test]
    fn candidates_stay_out_of_the_ambiguous_region_the_taught_pose_need_not() {
        use crate::core::pose::Pose6;
        use crate::core::sim::{SimCell, SimConfig};
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let taught = cell.truth.placements[0].taught_joints_rad.clone();
        let t_flange_sensor = cell.t_flange_sensor_nominal.to_isometry();
        let jig = &cell.jig_nominal;
        let mid = 0.5 * (cell.fov.z_min_mm + cell.fov.z_max_mm);
        let t_sensor_jig = Pose6 {
            x: -0.5 * jig.height_mm,
            y: 0.0,
            z: mid - 3f64.sqrt() / 4.0 * jig.side_mm,
            rx: 0.0,
            ry: 0.0,
            rz: 0.0,
        };
        let t_base_jig = cell.robot_nominal.t_base_flange(&taught).unwrap()
            * t_flange_sensor
            * t_sensor_jig.to_isometry();
        let at = |q: &[f64]| {
            predicted_crossings(
                &cell.robot_nominal,
                &t_flange_sensor,
                jig,
                &t_base_jig,
                &cell.fov,
                q,
            )
            .unwrap()
        };
        assert!(
            crossings_square_on_both_faces(&at(&taught), jig.side_mm),
            "the taught view is ambiguous, or this test shows nothing"
        );
        let settings = CandidateSettings {
            moved_joints: vec![3, 4, 5],
            range_rad: [10.0f64, 10.0, 10.0].map(f64::to_radians).to_vec(),
            count: 40,
            required: 10,
            max_draws: 20_000,
            joint_min_rad: vec![-3.0; 6],
            joint_max_rad: vec![3.0; 6],
            fov_margin_mm: 0.0,
            string_margin: 0.0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let drawn = draw_candidates(
            &cell.robot_nominal,
            &t_flange_sensor,
            jig,
            &t_base_jig,
            &cell.fov,
            &taught,
            &settings,
            &mut rng,
        )
        .unwrap();
        assert_eq!(drawn.len(), 40);
        for q in &drawn {
            assert!(
                !crossings_square_on_both_faces(&at(q), jig.side_mm),
                "{q:?}"
            );
        }
    }

    #[test]
    fn fov_margin_shrinks() {
        let f = shrunk_fov(&SensorFov::default(), 5.0, 0.02);
        assert_eq!(f.y_half_width_mm, 70.0);
        assert_eq!(f.z_min_mm, 105.0);
        assert!(f.string_end_margin > SensorFov::default().string_end_margin);
    }
}
