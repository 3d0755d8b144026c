//! `scpcal demo --sensor gocator` and `--sensor tcp` on the same simulated cell: both
//! campaigns complete, and the SCP error over the Gocator Protocol is that over
//! `protocol/sensor.md` (the same cell, the same profile style and noise seed; the Gocator's
//! 16-bit quantisation and the extra frame of its connect-time trigger shift the noise draws,
//! so the same accuracy, not the same digits).

use scpcal::cli::demo::{run, DemoArgs, DemoSensor};
use scpcal::mock::cell::RobotProtocol;
use std::time::Instant;

fn demo(sensor: DemoSensor) -> f64 {
    let args = DemoArgs {
        state_dir: None,
        seed: 1,
        joint_speed_deg_s: 3000.0,
        json: true,
        robot_protocol: RobotProtocol::Line,
        sensor,
        bump_sensor: None,
        via: scpcal::cli::demo::DemoVia::Operator,
    };
    let mut out = Vec::new();
    run(&args, &mut out)
        .unwrap_or_else(|e| panic!("{sensor:?}: {e}\n{}", String::from_utf8_lossy(&out)));
    let json: serde_json::Value = serde_json::from_slice(&out).unwrap();
    json["error"]["position_mm"].as_f64().unwrap()
}

#[test]
fn a_whole_campaign_over_the_gocator_protocol_matches_the_tcp_sensor() {
    let started = Instant::now();
    let over_gocator = demo(DemoSensor::Gocator);
    let gocator_s = started.elapsed().as_secs_f64();
    let over_tcp = demo(DemoSensor::Tcp);
    println!(
        "gocator: demo campaign SCP position error {over_gocator:.4} mm over the Gocator Protocol ({gocator_s:.1} s), {over_tcp:.4} mm over TCP"
    );
    assert!(over_gocator < 0.5, "{over_gocator} mm");
    assert!(
        (over_gocator - over_tcp).abs() < 0.5 * over_tcp + 0.02,
        "{over_gocator} vs {over_tcp} mm"
    );
}
