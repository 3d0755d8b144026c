//! Tests of `scpcal ctl`: arguments, printing, progress, exit codes.

use super::follow::Progress;
use super::output::Output;
use super::print::*;
use super::*;
use crate::daemon::api::{CampaignResult, CampaignStatus, Event, Phase, Status};
use crate::daemon::operator::protocol::StreamLine;
use crate::daemon::operator::ClientError;
use clap::Parser;
use serde_json::{json, Value};

fn campaign(phase: Phase, samples: usize) -> CampaignStatus {
    CampaignStatus {
        id: "c-0003".into(),
        name: "default".into(),
        phase,
        placement: 1,
        placement_name: "P2".into(),
        placements: 3,
        samples,
        planned: 21,
        reason: None,
        prediction: None,
    }
}

fn status(campaign: Option<CampaignStatus>) -> Status {
    Status {
        robot: "ready".into(),
        sensor: "ready".into(),
        campaign,
        active_calibration: Some("cal-0002".into()),
        ..Status::default()
    }
}

#[derive(Debug, Parser)]
struct Cli {
    #[command(flatten)]
    ctl: CtlArgs,
}

#[test]
fn arguments_parse_into_commands() {
    let cli = Cli::try_parse_from(["ctl", "--json", "start", "night", "--follow"]).expect("parses");
    assert!(cli.ctl.json);
    assert_eq!(cli.ctl.connect, DEFAULT_CONNECT);
    assert_eq!(
        cli.ctl.command.to_command(),
        Some(Command::Start {
            campaign: Some("night".into())
        })
    );
    assert!(cli.ctl.command.follows());
    let cli =
        Cli::try_parse_from(["ctl", "teach", "P2", "--connect", "10.0.0.2:7411"]).expect("parses");
    assert_eq!(cli.ctl.connect, "10.0.0.2:7411");
    assert_eq!(
        cli.ctl.command.to_command(),
        Some(Command::Teach {
            placement: "P2".into()
        })
    );
    assert!(Cli::try_parse_from(["ctl", "rollback"]).is_err());
    let cli = Cli::try_parse_from(["ctl", "watch"]).expect("parses");
    assert_eq!(cli.ctl.command.to_command(), None);
}

#[test]
fn status_is_a_few_aligned_lines() {
    let text = format_status(&status(Some(campaign(Phase::WaitingForJig, 14))));
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "robot        ready");
    assert!(lines.contains(&"phase        waiting for jig"), "{text}");
    assert!(lines.contains(&"placement    2/3 P2"), "{text}");
    assert!(lines.contains(&"samples      14/21"), "{text}");
    assert!(lines.contains(&"calibration  cal-0002"), "{text}");
    let idle = format_status(&status(None));
    assert!(idle.contains("campaign     none"), "{idle}");
}

/// A real solve report of the simulated cell, as the engine stores and answers it.
fn campaign_result(params: &[&str]) -> CampaignResult {
    let cell = crate::core::sim::SimCell::new(&Default::default()).unwrap();
    let dataset = crate::format::dataset::Dataset::new(cell.seeded_dataset().unwrap());
    let robot = &dataset.data.robot_nominal;
    let opts = crate::solve::SolveOptions {
        params: params
            .iter()
            .map(|p| crate::core::identify::ParamId::parse(p, robot).unwrap())
            .collect(),
        ..Default::default()
    };
    let report = crate::solve::solve(&dataset, &opts).unwrap().report;
    CampaignResult {
        campaign: "c-0003".into(),
        result: crate::daemon::records::ResultFile::new("c-0003".into(), report),
        report_text: None,
    }
}

#[test]
fn result_shows_the_sensor_pose_table_with_std_and_the_robot() {
    let result = campaign_result(&["x", "y", "z", "rx", "ry", "rz", "alpha4"]);
    // Read back from the wire as the daemon sends it.
    let wire = serde_json::to_value(Reply::Result(Box::new(result.clone()))).unwrap();
    let command = Command::Result { campaign: None };
    let typed = Reply::from_wire(&command, wire).expect("the engine's shape");
    let text = format_reply(&command, &typed);
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].contains("x mm") && lines[0].contains("rz deg"),
        "{text}"
    );
    let s = result.result.report.sensor;
    let sensor: Vec<&str> = lines[1].split_whitespace().collect();
    assert_eq!(sensor[0], "sensor");
    assert_eq!(sensor[3], format!("{:.4}", s.z), "{text}");
    assert!(lines[2].starts_with("± std"), "{text}");
    let rows: Vec<Vec<&str>> = lines
        .iter()
        .map(|l| l.split_whitespace().collect())
        .collect();
    for expected in [vec!["campaign", "c-0003"], vec!["method", "ml"]] {
        assert!(rows.contains(&expected), "{expected:?} in\n{text}");
    }
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("alpha4") && l.contains("± ") && l.ends_with("deg")),
        "{text}"
    );
    // Another shape is refused by name, not guessed at.
    let e = Reply::from_wire(&command, json!({"campaign": "c-1", "sensor": {}})).unwrap_err();
    assert!(e.to_string().contains("result"), "{e}");
}

#[test]
fn history_has_fixed_columns_utc_dates_and_marks_the_active_and_forced() {
    let pose = json!({"x": 1.5, "y": -2.25, "z": 150.0, "rx": 0.1, "ry": -0.2, "rz": 90.0});
    let history: crate::daemon::api::History = serde_json::from_value(json!({
        "active": "cal-0002",
        "calibrations": [
            {"format": "scpcal.calibration/1", "id": "cal-0002", "campaign": "c-0003",
             "accepted_unix_s": 1714644000, "pose_convention": "trans-rz-ry-rx",
             "t_flange_sensor": pose, "t_flange_sensor_std": null, "robot": null,
             "method": "ml", "summary": null, "verdict": "fail", "forced": true},
            {"format": "scpcal.calibration/1", "id": "cal-0001", "campaign": "c-0001",
             "accepted_unix_s": 1711962000, "pose_convention": "trans-rz-ry-rx",
             "t_flange_sensor": pose, "t_flange_sensor_std": null, "robot": null,
             "method": "seed", "summary": null}
        ]
    }))
    .expect("the engine's shape");
    let text = format_history(&history);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    let header: Vec<&str> = lines[0]
        .split("  ")
        .map(str::trim)
        .filter(|c| !c.is_empty())
        .collect();
    assert_eq!(
        header,
        [
            "id",
            "accepted (UTC)",
            "campaign",
            "method",
            "verdict",
            "t_flange_sensor (trans-rz-ry-rx)"
        ],
        "{text}"
    );
    assert!(
        lines[1].starts_with("*  cal-0002  2024-05-02T10:00:00Z  c-0003"),
        "{text}"
    );
    assert!(lines[1].contains("fail, forced"), "{text}");
    assert!(
        lines[1].ends_with("1.500 -2.250 150.000 mm, 0.1000 -0.2000 90.0000 deg"),
        "{text}"
    );
    // `date -u -d @1711962000 +%FT%TZ`; a record of before verdicts shows `-`.
    assert!(
        lines[2].starts_with("   cal-0001  2024-04-01T09:00:00Z"),
        "{text}"
    );
    assert!(lines[2].contains(" seed "), "{text}");
    assert!(!text.contains("Ml") && !text.contains("Seed"), "{text}");
    let empty = crate::daemon::api::History {
        active: None,
        calibrations: vec![],
        verifications: vec![],
        verification_trend: None,
    };
    assert_eq!(format_history(&empty), "no calibrations\n");
}

#[test]
fn result_prints_the_daemons_report_text_when_it_has_one() {
    let mut result = campaign_result(&["x", "y", "z", "rx", "ry", "rz"]);
    result.report_text = Some("scpcal solve dataset.json (method: ml)\nverdict: pass\n".into());
    let text = format_result(&result);
    assert_eq!(
        text,
        "campaign c-0003\nscpcal solve dataset.json (method: ml)\nverdict: pass\n"
    );
    // Without it, the table, ending with the verdict the result carries.
    result.report_text = None;
    result
        .result
        .report
        .judge(&crate::report::verdict::AcceptanceCriteria::default());
    let table = format_result(&result);
    assert!(table.contains("verdict: "), "{table}");
}

#[test]
fn verify_and_check_print_pass_fail_and_exit_6_on_failure() {
    let verified = json!({"calibration": "cal-0001", "poses": 3, "max_deviation_mm": 1.4,
                          "threshold_mm": 1.0, "verdict": "fail"});
    let typed = Reply::from_wire(&Command::Verify, verified).expect("the engine's shape");
    let text = format_reply(&Command::Verify, &typed);
    assert!(text.starts_with("verify       fail\n"), "{text}");
    assert!(
        text.contains("1.400 mm largest jig-origin deviation, threshold 1 mm"),
        "{text}"
    );
    let check = json!({
        "controller": {"name": "mock-ur", "protocol_version": 1, "axes": 6},
        "state": "servos on, e-stop released, automatic mode, fault none, standing still",
        "ready_for_motion": true, "joints_deg": [0.0, 10.0, -5.0, 0.0, -60.0, 0.0],
        "sensor_frame": 7, "five_points": true, "t_sensor_jig": null,
        "face_tilts_deg": [2.0, 3.0], "jig_seen": false,
        "problems": ["the jig is not seen unambiguously: two different jig poses fit"],
        "warnings": ["the sheet is within 7.5 degrees of square"], "ok": false
    });
    let typed = Reply::from_wire(&Command::Check, check).expect("the engine's shape");
    let text = format_reply(&Command::Check, &typed);
    for needle in [
        "controller  mock-ur (protocol 1, 6 axes)",
        "joints      0.000 10.000 -5.000 0.000 -60.000 0.000 deg",
        "jig         five points found, but no jig pose from them",
        "problem: the jig is not seen unambiguously",
        "warning: the sheet is within 7.5 degrees",
        "check: not ready",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }
    assert_eq!(CtlError::CheckFailed("x".into()).exit_code(), 6);
}

#[test]
fn progress_line_follows_samples_and_phases() {
    let mut progress = Progress::default();
    progress.apply(&StreamLine::Status(Box::new(status(Some(campaign(
        Phase::Measuring,
        7,
    ))))));
    let line = progress.line();
    assert!(line.contains("measuring"), "{line}");
    assert!(line.contains("samples 7/21"), "{line}");
    assert!(line.contains(" 33%"), "{line}");
    progress.apply(&StreamLine::Engine(Event::Sample {
        campaign: "c-0003".into(),
        id: "s8".into(),
        samples: 8,
        planned: 21,
    }));
    assert!(progress.line().contains("samples 8/21"));
    // A sample of another campaign changes nothing.
    progress.apply(&StreamLine::Engine(Event::Sample {
        campaign: "c-9999".into(),
        id: "s1".into(),
        samples: 1,
        planned: 5,
    }));
    assert!(progress.line().contains("samples 8/21"));
    let notices = progress.apply(&StreamLine::Engine(Event::Phase {
        campaign: "c-0003".into(),
        phase: Phase::WaitingForJig,
        reason: None,
    }));
    assert_eq!(notices.len(), 1, "{notices:?}");
    assert!(notices[0].contains("continue"), "{notices:?}");
    assert!(progress.line().contains("waiting for jig"));
    let notices = progress.apply(&StreamLine::Lagged { missed: 5 });
    assert!(notices[0].contains("5 events missed"));
}

#[test]
fn following_stops_only_after_the_campaign_moved_on() {
    let mut progress = Progress::default();
    progress.apply(&StreamLine::Status(Box::new(status(Some(campaign(
        Phase::WaitingForJig,
        7,
    ))))));
    progress.mark_baseline();
    assert!(
        !progress.needs_operator(),
        "still the state before `continue`"
    );
    let mut next_placement = campaign(Phase::WaitingForJig, 7);
    next_placement.placement = 2;
    progress.apply(&StreamLine::Status(Box::new(status(Some(next_placement)))));
    assert!(!progress.needs_operator(), "the phase has not changed yet");
    let mut measuring = campaign(Phase::Measuring, 7);
    measuring.placement = 2;
    measuring.placement_name = "P3".into();
    progress.apply(&StreamLine::Status(Box::new(status(Some(
        measuring.clone(),
    )))));
    assert!(!progress.needs_operator());
    measuring.phase = Phase::AwaitingDecision;
    progress.apply(&StreamLine::Status(Box::new(status(Some(measuring)))));
    assert!(progress.needs_operator());
}

#[test]
fn plain_output_prints_each_progress_line_once_and_live_output_redraws() {
    let mut plain = Output::new(Vec::new(), false);
    plain.progress("a").expect("write");
    plain.progress("a").expect("write");
    plain.progress("b").expect("write");
    plain.finish().expect("write");
    assert_eq!(
        String::from_utf8(plain.into_inner()).expect("utf-8"),
        "a\nb\n"
    );
    let mut live = Output::new(Vec::new(), true);
    live.progress("a").expect("write");
    live.notice("note").expect("write");
    live.progress("a").expect("write");
    live.finish().expect("write");
    assert_eq!(
        String::from_utf8(live.into_inner()).expect("utf-8"),
        "\r\x1b[Ka\r\x1b[Knote\n\r\x1b[Ka\n"
    );
}

#[test]
fn other_replies_say_ok_and_list_their_fields() {
    let pose = json!({"x": 1.5, "y": -2.25, "z": 150.0, "rx": 0.1, "ry": -0.2, "rz": 90.0});
    let read = |command: &Command, wire: Value| {
        let typed = Reply::from_wire(command, wire).expect("the engine's shape");
        format_reply(command, &typed)
    };
    let teach = Command::Teach {
        placement: "P1".into(),
    };
    assert_eq!(
        read(&teach, json!({"placement": "P1", "joints_deg": [0.0, 1.0]})),
        "teach: ok\njoints_deg  [0.0,1.0]\nplacement   P1\n"
    );
    let accepted = json!({"calibration": "cal-0003", "t_flange_sensor": pose});
    assert_eq!(
        read(&Command::Accept { force: false }, accepted),
        "accept: ok\ncalibration      cal-0003\n\
         t_flange_sensor  1.500 -2.250 150.000 mm, 0.1000 -0.2000 90.0000 deg\n"
    );
    assert_eq!(
        read(&Command::Abort, json!({"aborted": true, "stop_sent": true})),
        "abort: ok\naborted    true\nstop_sent  true\n"
    );
    assert!(Reply::from_wire(&Command::Accept { force: false }, Value::Null).is_err());
}

#[test]
fn exit_codes_tell_refusal_from_unreachable() {
    let refused = CtlError::Client(ClientError::Refused(
        crate::daemon::operator::protocol::WireError::new(
            crate::daemon::operator::protocol::ErrorCode::WrongPhase,
            "measuring",
        ),
    ));
    assert_eq!(refused.exit_code(), 1);
    assert_eq!(CtlError::Client(ClientError::Closed).exit_code(), 3);
    let stopped = |phase: Phase| {
        let mut progress = Progress::default();
        progress.apply(&StreamLine::Status(Box::new(status(Some(campaign(
            Phase::Measuring,
            3,
        ))))));
        progress.mark_baseline();
        assert!(progress.stopped().is_none(), "nothing happened yet");
        progress.apply(&StreamLine::Engine(Event::Phase {
            campaign: "c-0003".into(),
            phase,
            reason: Some("the sensor does not answer".into()),
        }));
        progress.stopped().map(|e| (e.exit_code(), e.to_string()))
    };
    assert_eq!(
        stopped(Phase::Paused),
        Some((
            4,
            "campaign c-0003 is paused: the sensor does not answer".into()
        ))
    );
    assert_eq!(stopped(Phase::Failed).map(|s| s.0), Some(5));
    assert_eq!(stopped(Phase::Aborted).map(|s| s.0), Some(5));
    assert_eq!(stopped(Phase::WaitingForJig), None);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(13),
        ..proptest::prelude::ProptestConfig::default()
    })]

    /// Any bytes a daemon (or an impostor) sends as the answer to `check`, `verify`, `result`
    /// or `history` are read into the typed reply or refused with an error, never a panic;
    /// what is read prints.
    #[test]
    fn any_reply_bytes_are_read_or_refused(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..512)) {
        if let Ok(value) = serde_json::from_slice::<Value>(&bytes) {
            for command in [Command::Check, Command::Verify, Command::Result { campaign: None }, Command::History] {
                if let Ok(reply) = Reply::from_wire(&command, value.clone()) {
                    let _ = format_reply(&command, &reply);
                }
            }
        }
    }

    /// Well-formed `check` answers with arbitrary figures print without panicking.
    #[test]
    fn any_check_figures_print(tilt_ab in proptest::num::f64::ANY, tilt_ac in proptest::num::f64::ANY, frame in proptest::prelude::any::<u64>(), ok in proptest::prelude::any::<bool>()) {
        let report = crate::daemon::api::CheckReport {
            controller: None,
            state: None,
            ready_for_motion: ok,
            joints_deg: Some(vec![tilt_ab, tilt_ac]),
            sensor_frame: Some(frame),
            five_points: ok,
            t_sensor_jig: None,
            face_tilts_deg: Some([tilt_ab, tilt_ac]),
            jig_seen: false,
            problems: vec![],
            warnings: crate::daemon::engine::ambiguity_warning([tilt_ab, tilt_ac]).into_iter().collect(),
            ok,
        };
        let text = format_reply(&Command::Check, &Reply::Checked(Box::new(report)));
        proptest::prop_assert!(text.contains("check: "));
    }
}
