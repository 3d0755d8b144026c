//! The laser sensor link: the client of `src/devices/sensor/` against the mock sensor over TCP,
//! with every scripted fault.

use crate::harness::sensor::*;
use bytes::BytesMut;
use scpcal::core::jig::{Crossing, FivePoints, StringId};
use scpcal::core::profile::{
    extract_five_points, label_reported_points, ExtractionError, ExtractionSettings, Profile,
};
use scpcal::devices::backoff::Backoff;
use scpcal::devices::sensor::codec::{Message, SensorCodec, WireFivePoints};
use scpcal::devices::sensor::{
    LineSensor, Measurement, ReconnectBackoff, SensorError, SensorLinkConfig, SensorMode,
    TcpLineSensor,
};
use scpcal::mock::sensor::{CrossingSource, MockSensor, MockSensorConfig};
use std::sync::Arc;
use tokio_util::codec::Decoder;

use scpcal::mock::sensor::MockSensorFaults;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;

/// The jig as the mock sees it: fixed at the test pose.
fn fixed_source() -> CrossingSource {
    let crossings = true_crossings();
    Arc::new(move || Some(crossings))
}

/// Trigger and ping timeout of the tests: short, so a test with a few missed triggers
/// stays around a second, yet far above a normal answer's few milliseconds on a loaded
/// machine.
const TIMEOUT_MS: u64 = 1000;

fn config(addr: std::net::SocketAddr, mode: SensorMode) -> SensorLinkConfig {
    SensorLinkConfig {
        mode,
        connect_timeout_ms: 500,
        trigger_timeout_ms: TIMEOUT_MS,
        trigger_retries: 2,
        ping_timeout_ms: TIMEOUT_MS,
        backoff: Backoff::new(Duration::from_millis(10), Duration::from_millis(40), 2.0, 4)
            .unwrap(),
        ..SensorLinkConfig::new(addr.to_string())
    }
}

async fn mock() -> (MockSensor, MockSensorFaults) {
    let mock = MockSensor::spawn(fixed_source(), MockSensorConfig::default())
        .await
        .unwrap();
    let faults = mock.faults();
    (mock, faults)
}

fn profile_of(m: Measurement) -> Profile {
    match m {
        Measurement::Profile(p) => p,
        other => panic!("expected a profile, got {other:?}"),
    }
}

/// Largest distance of extracted points from the true crossings, mm.
fn error_mm(points: &FivePoints, truth: &[Crossing; 5]) -> f64 {
    StringId::ALL
        .iter()
        .map(|id| (points[id.index()] - truth[id.index()].yz_sensor).norm())
        .fold(0.0, f64::max)
}

#[tokio::test]
async fn profiles_arrive_with_rising_frame_counters_and_give_the_five_points() {
    let (mock, _) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    let mut last = 0;
    for _ in 0..3 {
        let p = profile_of(sensor.trigger().await.unwrap());
        assert!(p.frame_counter > last);
        last = p.frame_counter;
        assert_eq!(p.points_sensor.len(), 2001);
        let e = extract_five_points(&p, &jig(), &ExtractionSettings::default()).unwrap();
        let err = error_mm(&e.points, &true_crossings());
        assert!(err < 0.15, "{err}");
    }
    let s = sensor.stats();
    assert_eq!(
        (s.triggers_sent, s.measurements, s.missed_replies),
        (3, 3, 0)
    );
    assert_eq!(mock.stats().triggers, 3);
    let pong = sensor.ping().await.unwrap();
    assert!(pong.round_trip < Duration::from_millis(TIMEOUT_MS));
}

#[tokio::test]
async fn five_points_mode_reports_the_strings_for_the_host_to_label() {
    let (mock, _) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::FivePoints)).unwrap();
    let Measurement::FivePoints(reported) = sensor.trigger().await.unwrap() else {
        panic!("expected five points");
    };
    assert_eq!(reported.points_sensor.len(), 5);
    let e = label_reported_points(&reported, &jig(), &ExtractionSettings::default()).unwrap();
    // 0.03 mm noise per coordinate, 1 µm counts.
    let err = error_mm(&e.points, &true_crossings());
    assert!(err < 0.15, "{err}");
}

#[tokio::test]
async fn missed_triggers_are_retried_after_the_timeout() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    faults.miss_triggers(2);
    let started = tokio::time::Instant::now();
    sensor.trigger().await.unwrap();
    assert!(started.elapsed() >= Duration::from_millis(2 * TIMEOUT_MS));
    let s = sensor.stats();
    assert_eq!(
        (s.triggers_sent, s.missed_replies, s.measurements),
        (3, 2, 1)
    );
    assert_eq!(mock.stats().triggers, 3);
    assert_eq!(mock.stats().frames, 1);
}

#[tokio::test]
async fn a_sensor_that_stops_answering_gives_a_clear_error() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    sensor.trigger().await.unwrap();
    faults.set_silent(true);
    let err = sensor.trigger().await.unwrap_err();
    match &err {
        SensorError::NoMeasurement {
            attempts, missed, ..
        } => assert_eq!((*attempts, *missed), (3, 3)),
        other => panic!("{other:?}"),
    }
    let text = err.to_string();
    let expected = format!("3 triggers of {TIMEOUT_MS} ms each: 3 unanswered");
    assert!(text.contains(&expected), "{text}");
    assert!(matches!(
        sensor.ping().await,
        Err(SensorError::PingTimeout {
            timeout_ms: TIMEOUT_MS,
            ..
        })
    ));
    // Answering again: the next call (on a fresh connection) measures.
    faults.set_silent(false);
    sensor.trigger().await.unwrap();
    let s = sensor.stats();
    assert_eq!((s.reconnects, s.link_losses), (1, 0));
}

#[tokio::test]
async fn a_repeated_frame_is_not_a_new_measurement() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    let first = profile_of(sensor.trigger().await.unwrap());
    faults.repeat_frames(1);
    let second = profile_of(sensor.trigger().await.unwrap());
    assert!(second.frame_counter > first.frame_counter);
    assert_ne!(second.points_sensor, first.points_sensor);
    let s = sensor.stats();
    assert_eq!((s.repeated_frames, s.missed_replies), (1, 1));
    assert_eq!(mock.stats().replies, 3);
}

#[tokio::test]
async fn a_late_answer_is_never_taken_for_the_next_call() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    faults.delay_replies(1);
    // Attempt 1 (frame 1) is held and arrives with attempt 2's answer (frame 2): frame 1
    // answers this call, frame 2 is left over.
    let first = profile_of(sensor.trigger().await.unwrap());
    assert_eq!(first.frame_counter, 1);
    // The next call must skip the left-over frame 2 and take frame 3.
    let second = profile_of(sensor.trigger().await.unwrap());
    assert_eq!(second.frame_counter, 3);
    assert_eq!(sensor.stats().stale_replies, 1);
    assert_eq!(sensor.stats().missed_replies, 1);
}

#[tokio::test]
async fn a_corrupt_frame_is_dropped_and_the_trigger_retried() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    faults.corrupt_replies(1);
    let p = profile_of(sensor.trigger().await.unwrap());
    assert_eq!(p.frame_counter, 2);
    let s = sensor.stats();
    assert_eq!((s.missed_replies, s.measurements), (1, 1));
    assert!(s.codec.sync_losses >= 1, "{:?}", s.codec);
}

#[tokio::test]
async fn garbage_before_an_answer_is_skipped() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    faults.send_garbage(3000);
    let p = profile_of(sensor.trigger().await.unwrap());
    assert_eq!(p.frame_counter, 1);
    let s = sensor.stats();
    assert_eq!(s.missed_replies, 0);
    assert_eq!(s.codec.sync_losses, 1);
    assert!(s.codec.skipped_bytes >= 3000, "{:?}", s.codec);
}

#[tokio::test]
async fn a_dropped_link_is_reopened_and_the_trigger_resent() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    sensor.trigger().await.unwrap();
    faults.drop_link();
    // The mock has closed its end before the next trigger is sent.
    mock.wait_closed(1).await;
    sensor.trigger().await.unwrap();
    let s = sensor.stats();
    assert_eq!((s.reconnects, s.link_losses, s.measurements), (1, 1, 2));
    assert_eq!(mock.stats().connections, 2);
}

#[tokio::test]
async fn a_missing_string_reaches_the_extraction_as_too_few_strings() {
    let (mock, faults) = mock().await;
    let mut sensor = TcpLineSensor::new(config(mock.addr(), SensorMode::Profile)).unwrap();
    faults.missing_string(Some(StringId::Cp));
    let p = profile_of(sensor.trigger().await.unwrap());
    assert_eq!(
        extract_five_points(&p, &jig(), &ExtractionSettings::default()),
        Err(ExtractionError::TooFewStrings { found: 4 })
    );
    let mut five = TcpLineSensor::new(config(mock.addr(), SensorMode::FivePoints)).unwrap();
    let Measurement::FivePoints(reported) = five.trigger().await.unwrap() else {
        panic!("expected five points");
    };
    assert_eq!(reported.points_sensor.len(), 4);
    assert_eq!(
        label_reported_points(&reported, &jig(), &ExtractionSettings::default()),
        Err(ExtractionError::TooFewStrings { found: 4 })
    );
}

#[tokio::test]
async fn a_sensor_that_is_gone_is_a_connect_error_after_the_backoff() {
    let (mock, _) = mock().await;
    let addr = mock.addr();
    // Returns once the listener is closed.
    mock.stop().await;
    let mut sensor = TcpLineSensor::new(config(addr, SensorMode::Profile)).unwrap();
    let started = tokio::time::Instant::now();
    match sensor.trigger().await {
        Err(SensorError::Connect { attempts: 4, .. }) => {}
        other => panic!("{other:?}"),
    }
    // Waits of 10, 20 and 40 ms between the four attempts.
    assert!(started.elapsed() >= Duration::from_millis(70));
}

/// A hand-rolled sensor that answers every trigger with five points, whatever was asked.
#[tokio::test]
async fn an_answer_of_the_wrong_kind_is_a_configuration_error() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move {
        let (mut stream, _) = listener.accept().await.unwrap();
        let mut buf = [0u8; 24];
        stream.read_exact(&mut buf).await.unwrap();
        let mut codec = SensorCodec::new();
        let Some(Message::Trigger { trigger_id, .. }) =
            codec.decode(&mut BytesMut::from(&buf[..])).unwrap()
        else {
            return;
        };
        let answer = Message::FivePoints(WireFivePoints {
            trigger_id,
            frame_counter: 1,
            timestamp_us: 0,
            unit_nm: 1000,
            points: [None; 5],
        });
        stream.write_all(&encode(&[answer])).await.unwrap();
        // Keep the connection open until the link closes it.
        let _ = stream.read(&mut [0u8; 1]).await;
    });
    let mut sensor = TcpLineSensor::new(config(addr, SensorMode::Profile)).unwrap();
    let err = sensor.trigger().await.unwrap_err();
    assert!(
        matches!(
            err,
            SensorError::WrongReply {
                expected: "profile",
                got: "five-points",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_bad_config_is_refused_before_connecting() {
    let mut c = SensorLinkConfig::new("127.0.0.1:9");
    c.reconnect = Some(ReconnectBackoff {
        attempts: 0,
        ..ReconnectBackoff::default()
    });
    match TcpLineSensor::new(c) {
        Err(SensorError::Config(e)) => assert_eq!(e.field, "reconnect.attempts"),
        other => panic!("{:?}", other.err()),
    }
}
