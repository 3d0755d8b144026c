//! `scpcal visibility`: the built-in cell's placements, a taught pose located from measured
//! points, a taught pose in the ambiguous region, and the sweep behind the tilt requirement of
//! `docs/integrator.md` (`cargo test --release --test it visibility:: -- --nocapture` prints
//! the figures the guide quotes).

use rand::SeedableRng;
use scpcal::cli::visibility::{check, to_text, VisibilityArgs, VisibilityError};
use scpcal::core::five_point::FivePointTolerances;
use scpcal::core::jig::Jig;
use scpcal::core::pose::Pose6;
use scpcal::core::sim::{SimCell, SimConfig};
use scpcal::core::visibility::{face_tilts_deg, noise_risk, MIN_FACE_TILT_DEG};
use scpcal::daemon::config::{self, RawConfig};
use std::path::PathBuf;

const EXAMPLE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"));

fn args(campaign: &str, placement: Option<&str>) -> VisibilityArgs {
    VisibilityArgs {
        config: PathBuf::from("config/scpcal.toml"),
        campaign: Some(campaign.into()),
        placement: placement.map(str::to_string),
        points: None,
        t_sensor_jig: None,
        trials: 200,
        seed: 1,
    }
}

fn settings() -> (config::Settings, RawConfig) {
    (
        config::parse(EXAMPLE, "config/scpcal.toml").unwrap(),
        toml::from_str(EXAMPLE).unwrap(),
    )
}

#[test]
fn the_built_in_cells_placements_as_the_nominal_model_sees_them() {
    let (settings, raw) = settings();
    // The planned campaign's poses are chosen to be seen (with the planner's margins).
    let checks = check(&settings, &raw, &args("planned", None)).unwrap();
    assert_eq!(checks.len(), 3);
    for c in &checks {
        eprint!("campaign planned, {}", to_text(c, 200));
        assert!(c.source.contains("simulated cell"), "{}", c.source);
        for (k, p) in c.poses.iter().enumerate() {
            assert_eq!(p.problem, None, "planned {} pose {}", c.name, k + 1);
            assert!(!p.tight, "planned {} pose {}", c.name, k + 1);
        }
    }
    // The default campaign's listed poses were drawn with the true robot and SCP; the nominal
    // ones (what the daemon knows) see placements A and B from every pose, C only from some
    // (docs/integrator.md quotes this report).
    let checks = check(&settings, &raw, &args("default", None)).unwrap();
    for c in &checks {
        eprint!("campaign default, {}", to_text(c, 200));
        let unseen = c.poses.iter().filter(|p| p.problem.is_some()).count();
        match c.name.as_str() {
            "A" | "B" => assert_eq!(unseen, 0, "default {}", c.name),
            _ => assert!(unseen < c.poses.len(), "default {}", c.name),
        }
    }
}

/// What an integrator does: read the five points at the taught pose, hand them over.
#[test]
fn a_taught_pose_located_from_measured_points_checks_the_planned_poses() {
    let (settings, raw) = settings();
    let cell = SimCell::new(&SimConfig::default()).unwrap();
    let taught = &cell.truth.placements[2].taught_joints_rad;
    let crossings = cell
        .true_crossings(2, taught)
        .expect("the taught pose sees the jig");
    let mut along_y: Vec<_> = crossings.iter().map(|c| c.yz_sensor).collect();
    along_y.sort_by(|a, b| a.x.total_cmp(&b.x));
    let points = along_y
        .iter()
        .map(|p| format!("{:.3},{:.3}", p.x, p.y))
        .collect::<Vec<_>>()
        .join(" ");
    let mut a = args("planned", Some("C"));
    a.points = Some(points);
    let checks = check(&settings, &raw, &a).unwrap();
    let c = &checks[0];
    eprint!("{}", to_text(c, 200));
    assert_eq!(c.source, "located from the measured points");
    assert_eq!(
        c.poses.len(),
        7,
        "the taught pose and the 6 planned around it"
    );
    assert!(c.poses.iter().all(|p| p.problem.is_none()));
    // The planner plans around the located jig: where the nominal model puts it.
    let truth = Pose6::from_isometry(&cell.truth.placements[2].t_base_jig);
    let dist = ((c.t_base_jig.x - truth.x).powi(2)
        + (c.t_base_jig.y - truth.y).powi(2)
        + (c.t_base_jig.z - truth.z).powi(2))
    .sqrt();
    // Nominal robot and SCP differ from the true ones: millimetres, not centimetres.
    assert!(dist < 20.0, "located {:?} vs true {truth:?}", c.t_base_jig);

    let mut bad = args("planned", Some("C"));
    bad.points = Some("1,2 3".into());
    assert!(matches!(
        check(&settings, &raw, &bad),
        Err(VisibilityError::Points(_))
    ));
    let mut no_placement = args("planned", None);
    no_placement.t_sensor_jig = Some("-40,0,200,3,12,-8".into());
    assert!(matches!(
        check(&settings, &raw, &no_placement),
        Err(VisibilityError::Usage(_))
    ));
}

#[test]
fn a_sheet_square_to_the_strings_is_warned_about() {
    let (settings, raw) = settings();
    let mut a = args("default", Some("A"));
    a.t_sensor_jig = Some("-40,0,200,0,0.5,0.6".into());
    let checks = check(&settings, &raw, &a).unwrap();
    let taught = &checks[0].poses[0];
    eprint!("{}", to_text(&checks[0], 200));
    assert!(taught.problem.is_none(), "it sees the jig");
    let tilts = taught.tilts_deg.unwrap();
    assert!(tilts[0] < 1.0 && tilts[1] < 1.0, "{tilts:?}");
    assert!(
        taught
            .warnings
            .iter()
            .any(|w| w.contains("of square to the strings")),
        "{:?}",
        taught.warnings
    );
    assert!(taught.refused > 0, "the gate refuses some noisy views");

    // The binary says so in its exit status.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args([
            "visibility",
            "--config",
            concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml"),
            "--placement",
            "A",
            "--t-sensor-jig",
            "-40,0,200,0,0.5,0.6",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("warning") && text.contains("verdict"),
        "{text}"
    );
}

/// The figures behind the 7.5 degree requirement: the gate's refusals under 0.05 mm noise as
/// the sheet tilts away from square (equal turns about y_P and z_P; the jig 200 mm away, the
/// sheet across the strings' middle).
#[test]
fn refusals_fall_as_the_sheet_tilts_against_the_strings() {
    let jig = Jig::ideal(60.0, 80.0).unwrap();
    let tol = FivePointTolerances::default();
    let trials = 1000;
    eprintln!("turn/deg  tilt AB/deg  tilt AC/deg  refused/{trials}  ambiguous");
    let mut refused_at = Vec::new();
    for turn in [0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.5, 10.0, 15.0] {
        let t_sensor_jig = Pose6 {
            x: -40.0,
            y: 0.0,
            z: 200.0,
            rx: 0.0,
            ry: turn,
            rz: turn,
        }
        .to_isometry();
        let points = jig.crossings(&t_sensor_jig).unwrap().map(|c| c.yz_sensor);
        let tilts = face_tilts_deg(&points, jig.side_mm);
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let risk = noise_risk(&jig, &points, &tol, 0.05, trials, &mut rng);
        eprintln!(
            "{turn:>8.1}  {:>11.1}  {:>11.1}  {:>12}  {:>9}",
            tilts[0],
            tilts[1],
            risk.refused(),
            risk.ambiguous
        );
        refused_at.push((tilts[0].max(tilts[1]), risk.refused()));
    }
    let (largest_tilt, refused) = refused_at[0];
    assert!(
        largest_tilt < 1.0 && refused > trials / 10,
        "{refused_at:?}"
    );
    for (tilt, refused) in refused_at {
        if tilt >= MIN_FACE_TILT_DEG {
            assert!(refused * 50 <= trials, "tilt {tilt}: {refused} refused");
        }
    }
}

const GUIDE: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/integrator.md"));

/// `docs/integrator.md` quotes the simulated cell's placements and the default margins.
#[test]
fn the_integrators_guide_quotes_the_code() {
    let sim = SimConfig::default();
    for p in &sim.placements {
        let joints = p
            .taught_joints_deg
            .iter()
            .map(|v| format!("{v}"))
            .collect::<Vec<_>>()
            .join(", ");
        let j = &p.t_sensor_jig_at_taught;
        let row = format!(
            "| {} | {joints} | x {}, y {}, z {}, rx {}, ry {}, rz {} |",
            p.name, j.x, j.y, j.z, j.rx, j.ry, j.rz
        );
        assert!(
            GUIDE.contains(&row),
            "the guide should have the row `{row}`"
        );
    }
    let fov = scpcal::core::fov::SensorFov::default();
    let plan = scpcal::core::plan::PlanOptions::default();
    let pct = |f: f64| format!("{:.0} %", f * 100.0);
    for phrase in [
        format!(
            "between {} and {} of its length",
            pct(fov.string_end_margin),
            pct(1.0 - fov.string_end_margin)
        ),
        format!(
            "({} to {})",
            pct(fov.string_end_margin + plan.string_margin),
            pct(1.0 - fov.string_end_margin - plan.string_margin)
        ),
        format!("`|y| <= {}` mm", fov.y_half_width_mm),
        format!(
            "between {} and {} mm from the sensor",
            fov.z_min_mm, fov.z_max_mm
        ),
        format!("(sine {})", fov.min_incidence_sin),
        format!("at least {MIN_FACE_TILT_DEG}° from square to the strings"),
        format!("planned poses {} mm inside", plan.fov_margin_mm),
    ] {
        assert!(
            GUIDE.replace('\n', " ").contains(&phrase),
            "the guide should say `{phrase}`"
        );
    }
    assert!(!GUIDE.contains("TILT-SWEEP") && !GUIDE.contains("PLACEMENT-MARGINS"));
}
