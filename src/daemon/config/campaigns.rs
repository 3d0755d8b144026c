//! The checks of `[campaigns.<name>]`: unique placement names, poses within the limits, a
//! `generate` table's joints, counts and assumed jig pose.

use super::field_path::{key, FieldPath, PathSeg, Problem};
use super::raw_campaign::{MovedJoints, RawCampaign, WholeArm};
use super::settings::{GenerateSettings, PlacementSettings, PoseSource};
use crate::devices::robot::{MotionLimits, MoveTarget};

pub(super) fn campaign_from_raw(
    base: &[PathSeg],
    c: &RawCampaign,
    limits: &MotionLimits,
    speed_pct: f64,
) -> Result<Vec<PlacementSettings>, Problem> {
    let n = limits.axis_count();
    let mut out = Vec::new();
    if c.placements.is_empty() {
        let mut p = base.to_vec();
        p.push(key("placements"));
        return Err((FieldPath(p), "at least one placement is needed".into()));
    }
    for (i, p) in c.placements.iter().enumerate() {
        let mut at = base.to_vec();
        at.extend([key("placements"), PathSeg::Index(i)]);
        if out.iter().any(|o: &PlacementSettings| o.name == p.name) || p.name.trim().is_empty() {
            let mut f = at.clone();
            f.push(key("name"));
            return Err((
                FieldPath(f),
                format!("placement name `{}` is empty or used twice", p.name),
            ));
        }
        let check_pose = |field: &[PathSeg], q: &[f64]| -> Result<(), Problem> {
            if q.len() != n {
                return Err((
                    FieldPath::at(field),
                    format!("has {} joints, the robot has {n}", q.len()),
                ));
            }
            let target = MoveTarget {
                joints_deg: q.to_vec(),
                speed_pct,
            };
            limits
                .check(&target)
                .map_err(|e| (FieldPath::at(field), e.to_string()))
        };
        let poses = match (&p.poses, &p.generate) {
            (Some(poses), None) => {
                if poses.is_empty() {
                    let mut f = at.clone();
                    f.push(key("poses"));
                    return Err((FieldPath(f), "no poses listed".into()));
                }
                for (k, q) in poses.iter().enumerate() {
                    let mut f = at.clone();
                    f.extend([key("poses"), PathSeg::Index(k)]);
                    check_pose(&f, q)?;
                }
                PoseSource::Explicit(poses.clone())
            }
            (None, Some(g)) => {
                let mut f = at.clone();
                f.push(key("generate"));
                let mut taught = f.clone();
                taught.push(key("taught"));
                check_pose(&taught, &g.taught)?;
                let (whole_arm, moved_joints) = match &g.moved_joints {
                    MovedJoints::Named(WholeArm::All) => (true, Vec::new()),
                    MovedJoints::List(list) => (false, list.clone()),
                };
                let joints_ok = if whole_arm {
                    g.range_deg.is_empty()
                } else {
                    moved_joints.len() == g.range_deg.len()
                        && !moved_joints.is_empty()
                        && moved_joints.iter().all(|j| (1..=n).contains(j))
                        && g.range_deg.iter().all(|r| r.is_finite() && *r > 0.0)
                };
                if !joints_ok {
                    return Err((
                        FieldPath(f),
                        format!("moved_joints (1..={n}) and range_deg (> 0) must be non-empty lists of equal length, or moved_joints = \"all\" without range_deg"),
                    ));
                }
                if g.count < 2 || g.candidates < g.count || g.candidates > 100_000 {
                    return Err((
                        FieldPath(f),
                        format!(
                            "count must be at least 2 and candidates between count and 100000 (got count {}, candidates {})",
                            g.count, g.candidates
                        ),
                    ));
                }
                if g.t_sensor_jig_at_taught.is_some_and(|p| !p.is_finite()) {
                    let mut j = f.clone();
                    j.push(key("t_sensor_jig_at_taught"));
                    return Err((FieldPath(j), "all six numbers must be finite".into()));
                }
                PoseSource::Generated(GenerateSettings {
                    taught_deg: g.taught.clone(),
                    whole_arm,
                    moved_joints,
                    range_deg: g.range_deg.clone(),
                    count: g.count,
                    candidates: g.candidates,
                    seed: g.seed,
                    t_sensor_jig_at_taught: g.t_sensor_jig_at_taught,
                })
            }
            _ => {
                return Err((
                    FieldPath(at),
                    "give exactly one of `poses` or `generate`".into(),
                ));
            }
        };
        out.push(PlacementSettings {
            name: p.name.clone(),
            poses,
        });
    }
    Ok(out)
}
