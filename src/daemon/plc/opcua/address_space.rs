//! The OPC UA address space as data (`protocol/opcua.md`, "Address space"): every variable's
//! node id, type and value for a [`Job`], and every method with its arguments. Pure, and
//! built without the `opcua` feature too, so the document's table is checked against it in
//! every build; the server (`server.rs`) turns it into nodes.
//!
//! Node ids are strings in the namespace [`NAMESPACE_URI`] (its index is the server's to
//! choose: a client looks it up in the server's `NamespaceArray`, as OPC UA asks).
//!
//! Every pose here is `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and
//! degrees.

use crate::core::pose::Pose6;
use crate::core::verify::DriftVerdict;
use crate::daemon::job::{Job, JobCommand, JobState};
use crate::report::verdict::Outcome;

/// The namespace of every node below.
pub const NAMESPACE_URI: &str = "urn:scpcal:plc";

/// The object under `Objects` that holds everything, the methods and the event source.
pub const ROOT: &str = "Scpcal";
/// The objects under [`ROOT`] that group the variables.
pub const OBJECTS: [&str; 4] = [
    "Scpcal.Job",
    "Scpcal.Result",
    "Scpcal.Verification",
    "Scpcal.Calibration",
];
/// The event type of the state-change event (a subtype of `BaseEventType`).
pub const EVENT_TYPE: &str = "Scpcal.JobStateChangedEventType";
/// The event's own fields (properties of [`EVENT_TYPE`]), with their types.
pub const EVENT_FIELDS: [(&str, &str); 4] = [
    ("State", "String"),
    ("StateCode", "UInt16"),
    ("ResultCode", "UInt16"),
    ("JobId", "String"),
];

/// A variable's value, typed as OPC UA will carry it.
#[derive(Debug, Clone, PartialEq)]
pub enum NodeValue {
    String(String),
    Boolean(bool),
    UInt16(u16),
    UInt32(u32),
    Int32(i32),
    Int64(i64),
    Double(f64),
}

impl NodeValue {
    /// The OPC UA built-in type's name (`protocol/opcua.md`'s "type" column).
    pub fn type_name(&self) -> &'static str {
        match self {
            NodeValue::String(_) => "String",
            NodeValue::Boolean(_) => "Boolean",
            NodeValue::UInt16(_) => "UInt16",
            NodeValue::UInt32(_) => "UInt32",
            NodeValue::Int32(_) => "Int32",
            NodeValue::Int64(_) => "Int64",
            NodeValue::Double(_) => "Double",
        }
    }
}

fn text(s: Option<&str>) -> NodeValue {
    NodeValue::String(s.unwrap_or("").to_string())
}

fn count(n: usize) -> NodeValue {
    NodeValue::UInt32(u32::try_from(n).unwrap_or(u32::MAX))
}

fn index(n: Option<usize>) -> NodeValue {
    NodeValue::Int32(n.and_then(|n| i32::try_from(n).ok()).unwrap_or(-1))
}

fn verdict(v: Option<Outcome>) -> NodeValue {
    text(v.map(|v| match v {
        Outcome::Pass => "pass",
        Outcome::Fail => "fail",
    }))
}

fn pose(prefix: &'static [&'static str; 6], p: Option<Pose6>) -> Vec<(&'static str, NodeValue)> {
    let values = p.map_or([f64::NAN; 6], |p| [p.x, p.y, p.z, p.rx, p.ry, p.rz]);
    prefix
        .iter()
        .zip(values)
        .map(|(name, v)| (*name, NodeValue::Double(v)))
        .collect()
}

/// Every variable's node id and value for `job` at `now_unix_s`: absent figures are `""`,
/// `-1` (indices, times) or NaN (numbers), never a missing node.
pub fn variables(job: &Job, now_unix_s: u64) -> Vec<(&'static str, NodeValue)> {
    let waiting = job.state == JobState::WaitingForJig;
    let mut v = vec![
        (
            "Scpcal.Job.State",
            NodeValue::String(job.state.name().into()),
        ),
        ("Scpcal.Job.StateCode", NodeValue::UInt16(job.state_code)),
        (
            "Scpcal.Job.Step",
            text(job.step.map(|s| match s {
                crate::daemon::job::Step::Measuring => "measuring",
                crate::daemon::job::Step::Identifying => "identifying",
                crate::daemon::job::Step::Verifying => "verifying",
            })),
        ),
        (
            "Scpcal.Job.ResultCode",
            NodeValue::UInt16(job.result_code_number),
        ),
        (
            "Scpcal.Job.ResultCodeName",
            NodeValue::String(job.result_code.name().into()),
        ),
        ("Scpcal.Job.JobId", text(job.job_id.as_deref())),
        ("Scpcal.Job.Recipe", text(job.recipe.as_deref())),
        ("Scpcal.Job.Placement", index(job.placement)),
        (
            "Scpcal.Job.PlacementName",
            text(job.placement_name.as_deref()),
        ),
        (
            "Scpcal.Job.NextPlacement",
            index(job.placement.filter(|_| waiting)),
        ),
        ("Scpcal.Job.Placements", count(job.placements)),
        ("Scpcal.Job.PosesDone", count(job.poses_done)),
        ("Scpcal.Job.PosesPlanned", count(job.poses_planned)),
        (
            "Scpcal.Job.ProgressPermille",
            NodeValue::UInt16(job.progress_permille),
        ),
        (
            "Scpcal.Job.JigMoveRequested",
            NodeValue::Boolean(job.jig_move_requested),
        ),
        ("Scpcal.Job.Resumable", NodeValue::Boolean(job.resumable)),
        ("Scpcal.Job.Reason", text(job.reason.as_deref())),
        (
            "Scpcal.Job.UnattendedVerification",
            NodeValue::Boolean(job.unattended_verification.allowed),
        ),
    ];
    let result = job.result.as_ref();
    v.push((
        "Scpcal.Result.Campaign",
        text(result.map(|r| r.campaign.as_str())),
    ));
    v.extend(pose(
        &[
            "Scpcal.Result.X",
            "Scpcal.Result.Y",
            "Scpcal.Result.Z",
            "Scpcal.Result.Rx",
            "Scpcal.Result.Ry",
            "Scpcal.Result.Rz",
        ],
        result.map(|r| r.t_flange_sensor),
    ));
    v.extend(pose(
        &[
            "Scpcal.Result.XStd",
            "Scpcal.Result.YStd",
            "Scpcal.Result.ZStd",
            "Scpcal.Result.RxStd",
            "Scpcal.Result.RyStd",
            "Scpcal.Result.RzStd",
        ],
        result.and_then(|r| r.t_flange_sensor_std),
    ));
    v.push((
        "Scpcal.Result.Verdict",
        verdict(result.and_then(|r| r.verdict)),
    ));
    let verify = job.verify.as_ref();
    v.extend([
        (
            "Scpcal.Verification.Calibration",
            text(verify.map(|v| v.calibration.as_str())),
        ),
        (
            "Scpcal.Verification.Poses",
            count(verify.map_or(0, |v| v.poses)),
        ),
        (
            "Scpcal.Verification.MaxDeviationMm",
            NodeValue::Double(verify.map_or(f64::NAN, |v| v.max_deviation_mm)),
        ),
        (
            "Scpcal.Verification.ThresholdMm",
            NodeValue::Double(verify.map_or(f64::NAN, |v| v.threshold_mm)),
        ),
        (
            "Scpcal.Verification.Verdict",
            verdict(verify.map(|v| v.verdict)),
        ),
        (
            "Scpcal.Verification.Test",
            text(
                verify
                    .and_then(|v| v.test.as_ref())
                    .map(|t| match t.verdict {
                        DriftVerdict::Ok => "ok",
                        DriftVerdict::Drift => "drift",
                        DriftVerdict::Recalibrate => "recalibrate",
                    }),
            ),
        ),
    ]);
    let calibration = job.calibration.as_ref();
    let accepted = calibration.and_then(|c| c.accepted_unix_s);
    v.extend([
        (
            "Scpcal.Calibration.Id",
            text(calibration.map(|c| c.id.as_str())),
        ),
        (
            "Scpcal.Calibration.AcceptedUnixS",
            NodeValue::Int64(accepted.and_then(|a| i64::try_from(a).ok()).unwrap_or(-1)),
        ),
        (
            "Scpcal.Calibration.AgeS",
            NodeValue::Int64(
                accepted
                    .and_then(|a| i64::try_from(now_unix_s.saturating_sub(a)).ok())
                    .unwrap_or(-1),
            ),
        ),
    ]);
    v
}

/// A method under [`ROOT`]: its node id, the job command it is, and its input arguments
/// (name, type).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodSpec {
    pub node_id: &'static str,
    pub command: JobCommand,
    pub inputs: &'static [(&'static str, &'static str)],
    pub outputs: &'static [(&'static str, &'static str)],
}

/// Every method. `Start`'s `Campaign` may be `""`: the default campaign.
pub const METHODS: [MethodSpec; 10] = [
    MethodSpec {
        node_id: "Scpcal.Start",
        command: JobCommand::Start,
        inputs: &[("Campaign", "String")],
        outputs: &[("JobId", "String")],
    },
    MethodSpec {
        node_id: "Scpcal.JigMoved",
        command: JobCommand::JigMoved,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.Accept",
        command: JobCommand::Accept,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.Reject",
        command: JobCommand::Reject,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.Abort",
        command: JobCommand::Abort,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.Stop",
        command: JobCommand::Stop,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.Resume",
        command: JobCommand::Resume,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.Verify",
        command: JobCommand::Verify,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.AllowUnattendedVerification",
        command: JobCommand::AllowUnattended,
        inputs: &[],
        outputs: &[],
    },
    MethodSpec {
        node_id: "Scpcal.RevokeUnattendedVerification",
        command: JobCommand::RevokeUnattended,
        inputs: &[],
        outputs: &[],
    },
];

/// The method with this node id.
pub fn method(node_id: &str) -> Option<&'static MethodSpec> {
    METHODS.iter().find(|m| m.node_id == node_id)
}

/// The node id's last part, its browse name.
pub fn browse_name(node_id: &str) -> &str {
    node_id.rsplit('.').next().unwrap_or(node_id)
}

/// The object a variable belongs to (`Scpcal.Job.State` -> `Scpcal.Job`).
pub fn parent(node_id: &str) -> &str {
    node_id.rsplit_once('.').map_or(ROOT, |(p, _)| p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::api::Status;

    #[test]
    fn every_variable_has_one_node_under_a_known_object() {
        let vars = variables(&Job::of(&Status::default()), 0);
        let mut ids: Vec<_> = vars.iter().map(|(id, _)| *id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), vars.len(), "duplicate node ids");
        for (id, _) in &vars {
            assert!(OBJECTS.contains(&parent(id)), "{id}");
        }
        for m in METHODS {
            assert_eq!(parent(m.node_id), ROOT);
        }
    }

    #[test]
    fn idle_has_no_figures_but_every_node() {
        let vars = variables(&Job::of(&Status::default()), 100);
        let get = |id: &str| vars.iter().find(|(i, _)| *i == id).unwrap().1.clone();
        assert_eq!(get("Scpcal.Job.State"), NodeValue::String("idle".into()));
        assert_eq!(get("Scpcal.Job.NextPlacement"), NodeValue::Int32(-1));
        assert_eq!(get("Scpcal.Calibration.AgeS"), NodeValue::Int64(-1));
        assert!(matches!(get("Scpcal.Result.X"), NodeValue::Double(x) if x.is_nan()));
    }
}
