//! `scpcal visibility`: before a campaign runs, whether each pose of a placement will see the
//! jig, how much room it leaves, and whether the quality gate would refuse it (above all as
//! ambiguous: a sheet nearly square to the strings). The jig is located from the five points
//! measured at the taught pose (`--points`), or given as `--t-sensor-jig`, or assumed as
//! `scpcal plan` assumes it. Generated placements are planned around that jig with the
//! daemon's own planner, so the poses checked are the ones the campaign would measure.
//!
//! The check of one view is the core's ([`crate::core::visibility::check_view`]); this file
//! locates the jig, plans the placements, and reports.
//!
//! Exit status: 0 when every pose is predicted to see the jig and none is at risk, 1 when some
//! pose is not or is (the report says which and why), 78 for a bad configuration, 65 for bad
//! points.

use super::{EXIT_CONFIG, EXIT_DATA, EXIT_FAILURE};
use crate::core::five_point::FivePointTolerances;
use crate::core::plan::candidates::shrunk_fov;
use crate::core::pose::{Iso3, Pose6};
use crate::core::profile::{label_reported_points, ReportedPoints};
pub use crate::core::visibility::PoseCheck;
use crate::core::visibility::{check_view, ViewCheckSetup};
use crate::daemon::config::{self, ConfigError, PoseSource, RawConfig, Settings};
use crate::daemon::plan::{plan_campaign, PlanSetupError};
use crate::format::plan::JigPoseSource;
use nalgebra::Vector2;
use std::fmt::Write as _;
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct VisibilityArgs {
    /// The daemon's configuration file.
    #[arg(long)]
    pub config: PathBuf,
    /// The campaign (default: the configured default campaign).
    #[arg(long)]
    pub campaign: Option<String>,
    /// The placement to check (default: every placement of the campaign; required with
    /// --points or --t-sensor-jig).
    #[arg(long)]
    pub placement: Option<String>,
    /// The five string points measured at the taught pose, `y,z` in mm in the sensor's sheet,
    /// in increasing y, separated by spaces or `;` (e.g. "-31.5,233.1 -15,216.7 1.2,200.3
    /// 15.9,217 30.4,233.4").
    #[arg(long, conflicts_with = "t_sensor_jig")]
    pub points: Option<String>,
    /// The jig's pose seen from the sensor at the taught pose, `x,y,z,rx,ry,rz` (mm, degrees,
    /// trans-rz-ry-rx).
    #[arg(long, allow_hyphen_values = true)]
    pub t_sensor_jig: Option<String>,
    /// Noisy views per pose given to the quality gate.
    #[arg(long, default_value_t = 200)]
    pub trials: usize,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum VisibilityError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("cannot plan: {0}")]
    Plan(#[from] PlanSetupError),
    #[error("{0}")]
    Usage(String),
    #[error("the measured points: {0}")]
    Points(String),
    #[error("{0}")]
    Verdict(String),
    #[error("writing the report: {0}")]
    Output(#[from] std::io::Error),
}

impl VisibilityError {
    pub fn exit_code(&self) -> u8 {
        match self {
            VisibilityError::Config(_) | VisibilityError::Plan(_) => EXIT_CONFIG,
            VisibilityError::Usage(_) => super::EXIT_USAGE,
            VisibilityError::Points(_) => EXIT_DATA,
            VisibilityError::Verdict(_) | VisibilityError::Output(_) => EXIT_FAILURE,
        }
    }
}

/// One placement's report.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacementCheck {
    pub name: String,
    pub source: &'static str,
    pub t_base_jig: Pose6,
    /// The jig located from the measured points or given, seen from the taught pose.
    pub t_sensor_jig_at_taught: Option<Pose6>,
    pub poses: Vec<PoseCheck>,
}

impl PlacementCheck {
    /// Poses that will not see the jig, and poses with a warning.
    pub fn problems(&self) -> (usize, usize) {
        let unseen = self.poses.iter().filter(|p| p.problem.is_some()).count();
        let warned = self
            .poses
            .iter()
            .filter(|p| p.problem.is_none() && !p.warnings.is_empty())
            .count();
        (unseen, warned)
    }
}

pub fn run(args: &VisibilityArgs, out: &mut dyn Write) -> Result<(), VisibilityError> {
    let settings = config::load(&args.config)?;
    // The raw file for what the typed settings do not carry (the campaign defaults).
    let text = std::fs::read_to_string(&args.config).map_err(|e| ConfigError::Read {
        file: args.config.display().to_string(),
        message: e.to_string(),
    })?;
    let raw: RawConfig = toml::from_str(&text).map_err(|e| ConfigError::Invalid {
        file: args.config.display().to_string(),
        line: 0,
        field: String::new(),
        message: e.message().to_string(),
    })?;
    let checks = check(&settings, &raw, args)?;
    let mut report = String::new();
    let (mut unseen, mut warned) = (0, 0);
    for c in &checks {
        report.push_str(&to_text(c, args.trials));
        let (u, w) = c.problems();
        unseen += u;
        warned += w;
    }
    let verdict = if unseen + warned == 0 {
        "verdict: every pose is predicted to see the jig, none at risk of refusal".to_string()
    } else {
        format!(
            "verdict: {unseen} pose(s) predicted not to see the jig, {warned} at risk (see the \
             warnings)"
        )
    };
    let _ = writeln!(report, "{verdict}");
    out.write_all(report.as_bytes())?;
    if unseen + warned > 0 {
        return Err(VisibilityError::Verdict(verdict));
    }
    Ok(())
}

/// `count` finite numbers separated by commas, semicolons or white space (`--points`,
/// `--t-sensor-jig`), or a message naming `what` is wrong.
pub fn parse_numbers(text: &str, what: &str, count: usize) -> Result<Vec<f64>, String> {
    let values: Result<Vec<f64>, _> = text
        .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>())
        .collect();
    let values = values.map_err(|e| format!("{what}: {e}"))?;
    if values.len() != count || values.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "{what}: expected {count} finite numbers, got {}",
            values.len()
        ));
    }
    Ok(values)
}

/// The five-point tolerances of the daemon's quality gate.
fn gate_tolerances(raw: &RawConfig) -> FivePointTolerances {
    raw.campaign.quality_gate().tolerances()
}

/// The jig pose the user measured or gave, seen from the sensor at the taught pose.
fn measured_t_sensor_jig(
    settings: &Settings,
    raw: &RawConfig,
    args: &VisibilityArgs,
) -> Result<Option<Pose6>, VisibilityError> {
    if let Some(text) = &args.t_sensor_jig {
        let v = parse_numbers(text, "--t-sensor-jig", 6).map_err(VisibilityError::Usage)?;
        return Ok(Some(Pose6 {
            x: v[0],
            y: v[1],
            z: v[2],
            rx: v[3],
            ry: v[4],
            rz: v[5],
        }));
    }
    let Some(text) = &args.points else {
        return Ok(None);
    };
    let v = parse_numbers(text, "--points", 10).map_err(VisibilityError::Points)?;
    let reported = ReportedPoints {
        frame_counter: 0,
        timestamp_us: 0,
        points_sensor: v.chunks(2).map(|p| Vector2::new(p[0], p[1])).collect(),
    };
    let extraction = label_reported_points(&reported, &settings.jig, &settings.extraction)
        .map_err(|e| VisibilityError::Points(e.to_string()))?;
    let (estimate, _) = raw
        .campaign
        .quality_gate()
        .check(&settings.jig, &extraction.points)
        .map_err(|e| VisibilityError::Points(format!("no jig pose: {e}")))?;
    Ok(Some(Pose6::from_isometry(&estimate.t_sensor_jig)))
}

/// Checks every placement asked for.
pub fn check(
    settings: &Settings,
    raw: &RawConfig,
    args: &VisibilityArgs,
) -> Result<Vec<PlacementCheck>, VisibilityError> {
    let campaign = args
        .campaign
        .clone()
        .unwrap_or_else(|| raw.campaign.default.clone());
    let placements = settings
        .campaigns
        .get(&campaign)
        .ok_or_else(|| PlanSetupError::NoCampaign(campaign.clone()))?;
    let measured = measured_t_sensor_jig(settings, raw, args)?;
    if measured.is_some() && args.placement.is_none() {
        return Err(VisibilityError::Usage(
            "--points and --t-sensor-jig need --placement (the jig they locate)".into(),
        ));
    }
    if !(1..=100_000).contains(&args.trials) {
        return Err(VisibilityError::Usage("--trials must be 1..=100000".into()));
    }
    let mut out = Vec::new();
    for placement in placements {
        if args
            .placement
            .as_ref()
            .is_some_and(|n| *n != placement.name)
        {
            continue;
        }
        // Plan with the measured jig where the placement's poses are generated.
        let mut planning = settings.clone();
        if let (Some(pose), Some(list)) = (measured, planning.campaigns.get_mut(&campaign)) {
            for p in list.iter_mut().filter(|p| p.name == placement.name) {
                if let PoseSource::Generated(g) = &mut p.poses {
                    g.t_sensor_jig_at_taught = Some(pose);
                }
            }
        }
        let plan = plan_campaign(&planning, &campaign, None, Some(&placement.name), "offline")?;
        let Some(planned) = plan.file.placements.first() else {
            continue;
        };
        let taught = planned.poses_deg.first().cloned().unwrap_or_default();
        let (t_base_jig, source) = match measured {
            Some(pose) => {
                let t_base_flange = settings
                    .robot_nominal
                    .t_base_flange(&taught.iter().map(|v| v.to_radians()).collect::<Vec<_>>())
                    .map_err(|e| VisibilityError::Usage(format!("taught pose: {e}")))?;
                let t = t_base_flange
                    * settings.t_flange_sensor_nominal.to_isometry()
                    * pose.to_isometry();
                let source = if args.points.is_some() {
                    "located from the measured points"
                } else {
                    "given as --t-sensor-jig"
                };
                (t, source)
            }
            None => (
                planned.t_base_jig.to_isometry(),
                source_name(planned.jig_pose_source),
            ),
        };
        let poses = planned
            .poses_deg
            .iter()
            .enumerate()
            .map(|(k, q)| check_pose(settings, raw, args, &t_base_jig, q, k))
            .collect();
        out.push(PlacementCheck {
            name: placement.name.clone(),
            source,
            t_base_jig: Pose6::from_isometry(&t_base_jig),
            t_sensor_jig_at_taught: measured,
            poses,
        });
    }
    if out.is_empty() {
        return Err(PlanSetupError::NoPlacement {
            campaign,
            placement: args.placement.clone().unwrap_or_default(),
        }
        .into());
    }
    Ok(out)
}

fn source_name(s: JigPoseSource) -> &'static str {
    match s {
        JigPoseSource::Configured => "assumed: the configured t_sensor_jig_at_taught",
        JigPoseSource::SimulatedCell => "assumed: the built-in simulated cell's placement",
        JigPoseSource::Default => "assumed: centred in the field of view",
        JigPoseSource::Measured => "measured",
    }
}

fn check_pose(
    settings: &Settings,
    raw: &RawConfig,
    args: &VisibilityArgs,
    t_base_jig: &Iso3,
    joints_deg: &[f64],
    k: usize,
) -> PoseCheck {
    let planning_fov = shrunk_fov(
        &settings.fov,
        raw.plan.fov_margin_mm,
        raw.plan.string_margin,
    );
    let setup = ViewCheckSetup {
        robot: &settings.robot_nominal,
        t_flange_sensor: settings.t_flange_sensor_nominal.to_isometry(),
        jig: &settings.jig,
        fov: &settings.fov,
        planning_fov: &planning_fov,
        gate: gate_tolerances(raw),
        sensor_sigma_mm: settings.noise.sensor_sigma_mm,
        trials: args.trials,
        seed: args.seed.wrapping_add(k as u64),
    };
    check_view(&setup, t_base_jig, joints_deg)
}

/// The report of one placement, for people.
pub fn to_text(c: &PlacementCheck, trials: usize) -> String {
    let mut s = String::new();
    let j = &c.t_base_jig;
    let _ = writeln!(
        s,
        "placement {}: jig {}; t_base_jig x {:.1} y {:.1} z {:.1} mm, rx {:.1} ry {:.1} rz {:.1} \
         deg (trans-rz-ry-rx)",
        c.name, c.source, j.x, j.y, j.z, j.rx, j.ry, j.rz
    );
    if let Some(p) = &c.t_sensor_jig_at_taught {
        let _ = writeln!(
            s,
            "  for the configuration: t_sensor_jig_at_taught = {{ x = {:.2}, y = {:.2}, z = {:.2}, \
             rx = {:.2}, ry = {:.2}, rz = {:.2} }}",
            p.x, p.y, p.z, p.rx, p.ry, p.rz
        );
    }
    let _ = writeln!(
        s,
        "     #  sees  end margin  max |y| mm  depth mm       incidence  tilt AB  tilt AC  \
         refused/{trials} (ambiguous)"
    );
    for (k, p) in c.poses.iter().enumerate() {
        let mut line = format!(
            "  {:>4}  {:<4}",
            k + 1,
            if p.problem.is_none() { "yes" } else { "NO" }
        );
        match &p.margins {
            Some(m) => {
                let _ = write!(
                    line,
                    "  {:>10.2}  {:>10.1}  {:>6.1}-{:<6.1}  {:>9.2}",
                    m.end_margin,
                    m.max_abs_y_mm,
                    m.z_range_mm[0],
                    m.z_range_mm[1],
                    m.min_incidence_sin
                );
            }
            None => line.push_str("           -           -        -            -"),
        }
        if let Some([ab, ac]) = p.tilts_deg {
            let _ = write!(
                line,
                "  {ab:>7.1}  {ac:>7.1}  {:>8} ({})",
                p.refused, p.ambiguous
            );
        }
        let _ = writeln!(s, "{}", line.trim_end());
        if let Some(problem) = &p.problem {
            let _ = writeln!(s, "        pose {}: does not see the jig: {problem}", k + 1);
        }
        for w in &p.warnings {
            let _ = writeln!(s, "        pose {}: warning: {w}", k + 1);
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn numbers_are_read_or_refused_by_name() {
        assert_eq!(
            parse_numbers("-31.5,233.1 -15;216.7", "--points", 4).unwrap(),
            vec![-31.5, 233.1, -15.0, 216.7]
        );
        let e = parse_numbers("1,2,x", "--points", 3).unwrap_err();
        assert!(e.starts_with("--points:"), "{e}");
        assert!(parse_numbers("1,2", "--points", 3).is_err());
        assert!(parse_numbers("1,NaN,3", "--points", 3).is_err());
        assert!(parse_numbers("1,inf,3", "--points", 3).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 512, rng_seed: proptest::test_runner::RngSeed::Fixed(16), ..ProptestConfig::default() })]

        /// Operator input: any text is read or refused with a message, never a panic.
        #[test]
        fn any_text_is_read_or_refused(text in ".{0,200}", count in 0usize..12) {
            match parse_numbers(&text, "--points", count) {
                Ok(v) => prop_assert!(v.len() == count && v.iter().all(|x| x.is_finite())),
                Err(e) => prop_assert!(e.starts_with("--points:") && e.len() < 400),
            }
        }

        #[test]
        fn written_numbers_read_back(values in proptest::collection::vec(-1e6f64..1e6, 1..11)) {
            let text = values.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(" ");
            prop_assert_eq!(parse_numbers(&text, "x", values.len()).unwrap(), values);
        }
    }
}
