//! The robot link end to end: the client of `src/devices/robot/` against the mock robot of
//! `src/mock/robot/` over real TCP sockets on 127.0.0.1, over a pseudo-terminal opened by
//! path like a serial port, and over in-memory duplex streams; plus the example transcript of
//! `protocol/robot.md`.

use bytes::BytesMut;
use scpcal::devices::robot::codec::{FrameError, LineCodec};
use scpcal::devices::robot::config::{Backoff, ClientSettings, Settle};
use scpcal::devices::robot::message::{ErrorCode, Frame, ParseError, Reply, Request};
use scpcal::devices::robot::transport::{Connector, FnConnector, SerialConnector, TcpConnector};
use scpcal::devices::robot::RobotClient;
use scpcal::devices::robot::{
    LimitError, MotionLimits, MoveTarget, NotReady, RobotController, RobotError, StopOutcome,
};
use scpcal::mock::robot::{MockRobot, MockRobotConfig};
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::time::Instant;
use tokio_util::codec::Decoder;

const AXES: usize = 6;

pub fn settings() -> ClientSettings {
    ClientSettings {
        request_timeout: Duration::from_millis(100),
        connect_timeout: Duration::from_millis(200),
        read_retries: 1,
        backoff: Backoff::new(Duration::from_millis(5), Duration::from_millis(20), 2.0, 3).unwrap(),
        settle: Settle {
            tolerance_deg: 0.01,
            consecutive_reads: 3,
            poll_interval: Duration::from_millis(5),
            deadline: Duration::from_millis(800),
        },
    }
}

pub fn limits() -> MotionLimits {
    MotionLimits {
        joint_min_deg: vec![-170.0, -110.0, -140.0, -260.0, -110.0, -350.0],
        joint_max_deg: vec![170.0, 110.0, 140.0, 260.0, 110.0, 350.0],
        max_speed_pct: 50.0,
    }
}

/// Fast robot: 1000 deg/s at 100 %, so a 10 degree move at 50 % takes 20 ms.
fn mock() -> MockRobot {
    MockRobot::new(MockRobotConfig {
        max_joint_speed_deg_s: 1000.0,
        ..MockRobotConfig::default()
    })
}

/// A mock slow enough (100 deg/s at 100 %) for a fault to land mid-move.
fn slow_mock() -> MockRobot {
    MockRobot::new(MockRobotConfig {
        max_joint_speed_deg_s: 100.0,
        ..MockRobotConfig::default()
    })
}

fn tcp_client(addr: std::net::SocketAddr) -> RobotClient<TcpConnector> {
    RobotClient::new(
        TcpConnector {
            address: addr.to_string(),
        },
        settings(),
        limits(),
    )
    .unwrap()
}

/// A target 10 degrees away on every axis from the mock's home.
fn target_near_home(robot: &MockRobot) -> MoveTarget {
    MoveTarget {
        joints_deg: robot.actual_joints_deg().iter().map(|j| j + 10.0).collect(),
        speed_pct: 50.0,
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

async fn identify_move_and_settle<C: Connector>(client: &mut RobotClient<C>, robot: &MockRobot) {
    let id = client.identify().await.unwrap();
    assert_eq!((id.protocol_version, id.axis_count), (1, AXES));
    assert_eq!(id.controller_name, "mock-6ax");
    let state = client.state().await.unwrap();
    assert!(state.servo_on && !state.estop && !state.in_motion && state.fault_code == 0);
    let joints = client.read_joints().await.unwrap();
    assert!(max_abs_diff(&joints, &robot.actual_joints_deg()) < 1e-4);

    let target = target_near_home(robot);
    let report = client.move_and_settle(&target).await.unwrap();
    assert!(report.max_error_deg <= 0.01, "{report:?}");
    assert!(
        report.polls >= 3,
        "three consecutive settled polls at least"
    );
    assert!(max_abs_diff(&robot.actual_joints_deg(), &target.joints_deg) <= 0.01);
    assert_eq!(
        robot.with_state(|s| s.commanded_deg.clone()),
        Some(target.joints_deg.clone())
    );
    let counters = robot.counters();
    assert_eq!((counters.moves_received, counters.moves_started), (1, 1));
    assert_eq!(client.stats().frames_rejected, 0);
    assert_eq!(client.stats().timeouts, 0);
}

#[tokio::test]
async fn client_drives_the_mock_over_tcp() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    identify_move_and_settle(&mut client, &robot).await;
    assert_eq!(client.stats().connects, 1);
}

#[tokio::test]
async fn client_drives_the_mock_over_a_pseudo_terminal() {
    let robot = mock();
    let server = robot.serve_pty().unwrap();
    assert!(server.path().starts_with("/dev/"), "{}", server.path());
    let connector = SerialConnector::new_8n1(server.path(), 115_200);
    let mut client = RobotClient::new(connector, settings(), limits()).unwrap();
    identify_move_and_settle(&mut client, &robot).await;
    // Closing and reopening the port by name works like on a real serial line.
    client.disconnect();
    assert!(client.read_joints().await.is_ok());
    assert_eq!(client.stats().connects, 2);
}

#[tokio::test]
async fn a_move_outside_the_limits_never_reaches_the_wire() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    let mut target = target_near_home(&robot);
    target.joints_deg[2] = 141.0;
    match client.move_to(&target).await {
        Err(RobotError::Limit(LimitError::JointOutOfRange { joint: 3, .. })) => {}
        other => panic!("expected joint 3 out of range, got {other:?}"),
    }
    let mut too_fast = target_near_home(&robot);
    too_fast.speed_pct = 80.0;
    assert!(matches!(
        client.move_to(&too_fast).await,
        Err(RobotError::Limit(LimitError::SpeedOutOfRange { .. }))
    ));
    let mut short = target_near_home(&robot);
    short.joints_deg.pop();
    assert!(matches!(
        client.move_to(&short).await,
        Err(RobotError::Limit(LimitError::JointCount { .. }))
    ));
    // Not even a connection was made, let alone a request.
    let counters = robot.counters();
    assert_eq!((counters.connections, counters.requests), (0, 0));
    assert_eq!(client.stats().requests, 0);
}

#[tokio::test]
async fn moves_are_refused_unless_servo_on_no_estop_no_fault() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    let target = target_near_home(&robot);
    type Setter = fn(&mut scpcal::mock::robot::MockRobotState);
    let cases: [(Setter, NotReady); 3] = [
        (|s| s.servo_on = false, NotReady::ServoOff),
        (|s| s.estop = true, NotReady::EStop),
        (
            |s| s.fault_code = 4021,
            NotReady::Fault(scpcal::devices::robot::error::Fault::code(4021)),
        ),
    ];
    for (set, expected) in cases {
        robot.with_state(|s| {
            s.servo_on = true;
            s.estop = false;
            s.fault_code = 0;
            set(s);
        });
        match client.move_to(&target).await {
            Err(RobotError::NotReady(reason)) => assert_eq!(reason, expected),
            other => panic!("expected {expected}, got {other:?}"),
        }
    }
    assert_eq!(robot.counters().moves_received, 0, "no MOVE may be sent");
}

#[tokio::test]
async fn a_silent_robot_times_out_with_a_bounded_wait() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    client.identify().await.unwrap();
    robot.faults(|f| f.silent = true);
    let started = Instant::now();
    let err = client.read_joints().await.unwrap_err();
    let waited = started.elapsed();
    assert!(
        matches!(err, RobotError::Timeout { .. }),
        "expected a timeout, got {err:?}"
    );
    // JOINTS, retried once after a reconnect whose ID handshakes time out too: bounded by
    // (1 + 3 handshake attempts) x 100 ms + backoff, far below a second.
    assert!(waited >= Duration::from_millis(200), "{waited:?}");
    assert!(waited < Duration::from_millis(900), "{waited:?}");
    assert!(client.stats().timeouts >= 2);
    assert!(!client.is_connected());

    robot.faults(|f| f.silent = false);
    assert!(
        client.read_joints().await.is_ok(),
        "recovers once the robot answers"
    );
}

#[tokio::test]
async fn a_lost_move_reply_is_reported_and_the_move_is_not_resent() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    robot.faults(|f| f.drop_link_on = Some("MOVE"));
    let target = target_near_home(&robot);
    match client.move_to(&target).await {
        Err(RobotError::MoveUnconfirmed { cause }) => {
            assert!(
                matches!(*cause, RobotError::Disconnected { .. }),
                "{cause:?}"
            )
        }
        other => panic!("expected MoveUnconfirmed, got {other:?}"),
    }
    assert_eq!(robot.counters().moves_received, 1);
    // The caller decides: here it polls for completion (reads reconnect, the move is not sent again).
    let report = client.wait_settled(&target.joints_deg).await.unwrap();
    assert!(report.reconnects >= 1, "{report:?}");
    assert!(max_abs_diff(&robot.actual_joints_deg(), &target.joints_deg) <= 0.01);
    assert_eq!(
        robot.counters().moves_received,
        1,
        "exactly one MOVE on the wire"
    );
    assert_eq!(robot.counters().connections, 2);
}

#[tokio::test]
async fn a_link_dropped_while_settling_reconnects_without_resending_the_move() {
    let robot = MockRobot::new(MockRobotConfig {
        // 10 degrees at 50 % of 100 deg/s: 200 ms of motion to drop the link in.
        max_joint_speed_deg_s: 100.0,
        ..MockRobotConfig::default()
    });
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    let target = target_near_home(&robot);
    client.move_to(&target).await.unwrap();
    // Dropped once the settle loop has polled (a state, not a clock: on a loaded machine a
    // fixed delay could fall after the settling's end).
    let polled = robot.counters().requests;
    let dropper = {
        let robot = robot.clone();
        tokio::spawn(async move {
            crate::harness::until("the settle loop to poll", || {
                robot.counters().requests > polled
            })
            .await;
            robot.drop_links();
        })
    };
    let report = client.wait_settled(&target.joints_deg).await.unwrap();
    dropper.await.unwrap();
    assert_eq!(report.reconnects, 1, "{report:?}");
    assert!(client.stats().disconnects >= 1);
    assert_eq!(
        robot.counters().moves_received,
        1,
        "exactly one MOVE on the wire"
    );
    assert!(max_abs_diff(&robot.actual_joints_deg(), &target.joints_deg) <= 0.01);
}

#[tokio::test]
async fn garbage_before_a_reply_is_counted_and_skipped() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    client.identify().await.unwrap();

    // Noise ending in a terminator: the reply that follows is intact.
    robot.faults(|f| f.garbage_before_next_reply = Some(b"\x00\xff\x13#~ noise\r\n".to_vec()));
    client.state().await.unwrap();
    assert_eq!(client.stats().frames_rejected, 1);
    assert_eq!(client.stats().retries, 0);

    // Noise without terminator merges with the reply: that line is lost, the read retried.
    robot.faults(|f| f.garbage_before_next_reply = Some(b"\x7f\x01zz".to_vec()));
    client.read_joints().await.unwrap();
    assert_eq!(client.stats().frames_rejected, 2);
    assert_eq!(client.stats().retries, 1);

    // An over-long run of noise is refused once and the link resynchronises.
    robot.faults(|f| {
        f.garbage_before_next_reply = Some([b"x".repeat(1000), b"\n".to_vec()].concat())
    });
    client.state().await.unwrap();
    assert_eq!(client.wire().last_frame_error(), Some(&FrameError::TooLong));
    assert_eq!(client.stats().frames_rejected, 3);
}

#[tokio::test]
async fn a_crc_error_is_counted_and_the_read_is_retried() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    client.identify().await.unwrap();
    robot.faults(|f| f.corrupt_next_reply = true);
    let joints = client.read_joints().await.unwrap();
    assert_eq!(joints.len(), AXES);
    assert!(matches!(
        client.wire().last_frame_error(),
        Some(FrameError::CrcMismatch { .. })
    ));
    assert_eq!(
        (client.stats().frames_rejected, client.stats().retries),
        (1, 1)
    );
    assert_eq!(
        robot.counters().lines_rejected,
        0,
        "the host's lines were all intact"
    );
}

#[tokio::test]
async fn an_estop_during_a_move_stops_and_reports() {
    let robot = slow_mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    robot.faults(|f| f.estop_during_next_move = Some(Duration::from_millis(40)));
    let target = target_near_home(&robot);
    match client.move_and_settle(&target).await {
        Err(RobotError::FaultDuringMove {
            reason: NotReady::EStop,
            state,
            stop: StopOutcome::Acknowledged,
        }) => assert!(state.estop && !state.servo_on),
        other => panic!("expected an e-stop during the move, got {other:?}"),
    }
    assert_eq!(robot.counters().stops, 1);
    assert!(
        max_abs_diff(&robot.actual_joints_deg(), &target.joints_deg) > 1.0,
        "stopped short"
    );
}

#[tokio::test]
async fn a_fault_appearing_mid_move_stops_and_reports_the_code() {
    let robot = slow_mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut client = tcp_client(server.addr());
    let target = target_near_home(&robot);
    client.move_to(&target).await.unwrap();
    robot.with_state(|s| s.fault_code = 310);
    match client.wait_settled(&target.joints_deg).await {
        Err(RobotError::FaultDuringMove {
            reason:
                NotReady::Fault(scpcal::devices::robot::error::Fault {
                    code: 310,
                    name: None,
                }),
            stop: StopOutcome::Acknowledged,
            ..
        }) => {}
        other => panic!("expected fault 310, got {other:?}"),
    }
    assert!(
        !robot.with_state(|s| s.in_motion()),
        "STOP halted the motion"
    );
}

#[tokio::test]
async fn a_move_that_never_settles_is_stopped_at_the_deadline() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let mut settings = settings();
    settings.settle.deadline = Duration::from_millis(250);
    let mut client = RobotClient::new(
        TcpConnector {
            address: server.addr().to_string(),
        },
        settings,
        limits(),
    )
    .unwrap();
    robot.faults(|f| f.never_settle = true);
    let target = target_near_home(&robot);
    let started = Instant::now();
    match client.move_and_settle(&target).await {
        Err(RobotError::SettleDeadline {
            deadline_ms: 250,
            in_motion: true,
            stop: StopOutcome::Acknowledged,
            ..
        }) => {}
        other => panic!("expected the settle deadline, got {other:?}"),
    }
    assert!(started.elapsed() >= Duration::from_millis(250));
    assert!(started.elapsed() < Duration::from_millis(700));
    assert_eq!(robot.counters().stops, 1);
    assert!(!robot.with_state(|s| s.in_motion()));
    assert_eq!(robot.counters().moves_received, 1);
}

#[tokio::test]
async fn a_controller_with_other_axes_is_refused_at_the_handshake() {
    let robot = mock();
    let server = robot.serve_tcp().await.unwrap();
    let four_axes = MotionLimits {
        joint_min_deg: vec![-90.0; 4],
        joint_max_deg: vec![90.0; 4],
        max_speed_pct: 10.0,
    };
    let mut client = RobotClient::new(
        TcpConnector {
            address: server.addr().to_string(),
        },
        settings(),
        four_axes,
    )
    .unwrap();
    assert!(matches!(
        client.state().await,
        Err(RobotError::AxisCount {
            controller: 6,
            limits: 4
        })
    ));
    assert!(!client.is_connected());
}

#[tokio::test]
async fn an_unplugged_pty_reports_disconnect_then_connect_failure() {
    let robot = mock();
    let server = robot.serve_pty().unwrap();
    let path = server.path().to_string();
    let mut client =
        RobotClient::new(SerialConnector::new_8n1(&path, 9600), settings(), limits()).unwrap();
    client.identify().await.unwrap();
    robot.drop_links();
    // The device disappears: reads end (EOF or EIO), reopening by path fails.
    let err = client.read_joints().await.unwrap_err();
    assert!(
        matches!(err, RobotError::Connect { attempts: 3, .. }),
        "expected a connect failure after 3 attempts, got {err:?}"
    );
    assert!(client.stats().disconnects + client.stats().timeouts >= 1);
    assert!(client.stats().connect_failures >= 3);
}

/// In-memory links to `robot`: connection attempt `n` (counted from 0 in the returned
/// counter) reaches it when `reaches(n)`, and is refused otherwise.
fn duplex_connector(
    robot: &MockRobot,
    reaches: impl Fn(u32) -> bool + Send + Sync + 'static,
) -> (impl Connector, std::sync::Arc<std::sync::atomic::AtomicU32>) {
    let attempts = std::sync::Arc::new(std::sync::atomic::AtomicU32::new(0));
    let counter = attempts.clone();
    let robot = robot.clone();
    let connector = FnConnector::new("duplex", move || {
        let robot = robot.clone();
        let n = counter.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let reaches = reaches(n);
        async move {
            if reaches {
                let (host, robot_end) = tokio::io::duplex(4096);
                tokio::spawn(async move { robot.serve_stream(robot_end).await });
                Ok(host)
            } else {
                Err(std::io::Error::new(
                    std::io::ErrorKind::ConnectionRefused,
                    "refused",
                ))
            }
        }
    });
    (connector, attempts)
}

/// In-memory links on paused time: the backoff schedule is exact.
#[tokio::test(start_paused = true)]
async fn reconnects_follow_the_backoff_over_duplex_streams() {
    let robot = mock();
    // Connection attempt n (0-based) reaches the robot for n = 0 and from 3 on.
    let (connector, attempts) = duplex_connector(&robot, |n| n == 0 || n >= 3);
    let mut client = RobotClient::new(connector, settings(), limits()).unwrap();
    client.identify().await.unwrap();
    robot.drop_links();
    tokio::task::yield_now().await;
    // The robot end closed, so STATE fails (zero-byte read or broken pipe) and is repeated:
    // the reconnect's attempts 2 and 3 are refused, 5 ms and then 10 ms of backoff follow
    // them, and attempt 4 connects.
    let started = Instant::now();
    let result = client.state().await;
    let waited = started.elapsed();
    assert!(result.is_ok(), "{result:?}");
    assert_eq!(attempts.load(std::sync::atomic::Ordering::SeqCst), 4);
    assert_eq!(client.stats().connect_failures, 2);
    assert_eq!(client.stats().disconnects, 1);
    assert_eq!(
        waited,
        Duration::from_millis(5 + 10),
        "backoff 5 ms then 10 ms"
    );
}

/// STOP over a lost link, under the guard's one STOP policy: each try is one reconnect
/// attempt without the backoff, the first failure is told at once, and the tries go on every
/// 50 ms for the 3 s window (paused time).
#[tokio::test(start_paused = true)]
async fn stop_over_a_lost_link_fails_at_once_without_the_backoff() {
    use scpcal::devices::robot::STOP_RETRY_WINDOW;
    let robot = mock();
    // Only the first connection attempt reaches the robot.
    let (connector, attempts) = duplex_connector(&robot, |n| n == 0);
    let mut client = RobotClient::new(connector, settings(), limits()).unwrap();
    client.identify().await.unwrap();
    robot.drop_links();
    tokio::task::yield_now().await;
    let started = Instant::now();
    let mut told_after = None;
    let report = client
        .stop_reporting(|_| told_after = Some(started.elapsed()))
        .await;
    assert_eq!(
        told_after,
        Some(Duration::ZERO),
        "no backoff sleep before the first is told"
    );
    let err = report.outcome.as_ref().expect_err("nobody to stop");
    assert!(
        matches!(err, RobotError::Connect { attempts: 1, .. }),
        "{err:?}"
    );
    assert!(
        started.elapsed() <= STOP_RETRY_WINDOW,
        "{:?}",
        started.elapsed()
    );
    // Connects: the first; the first STOP try finds the dropped link, every later try is one
    // connection attempt (none waits out the backoff).
    assert_eq!(
        attempts.load(std::sync::atomic::Ordering::SeqCst),
        report.attempts
    );
    assert!(report.attempts > 1, "{report}");
    // Any other request still follows the whole backoff schedule (3 attempts, 5 + 10 ms).
    let started = Instant::now();
    assert!(matches!(
        client.state().await,
        Err(RobotError::Connect { attempts: 3, .. })
    ));
    assert_eq!(started.elapsed(), Duration::from_millis(5 + 10));
}

/// A hand-written robot side that first answers with a wrong sequence number.
#[tokio::test]
async fn replies_with_another_sequence_number_are_skipped() {
    let (host, robot_end) = tokio::io::duplex(4096);
    let mut host = Some(host);
    let connector = FnConnector::new("duplex", move || {
        let stream = host
            .take()
            .ok_or_else(|| std::io::Error::other("only one link"));
        async move { stream }
    });
    tokio::spawn(async move {
        let (read, mut write) = tokio::io::split(robot_end);
        let mut lines = BufReader::new(read).lines();
        while let Ok(Some(line)) = lines.next_line().await {
            let mut buf = BytesMut::from(format!("{line}\n").as_bytes());
            let Some(Ok(body)) = LineCodec::default().decode(&mut buf).unwrap() else {
                continue;
            };
            let request = Frame::<Request>::parse_body(&body).unwrap();
            let reply = match request.message {
                Request::Identify => "ID 1 6 handmade".to_string(),
                Request::State => "STATE servo=1 estop=0 mode=auto fault=0 moving=0".to_string(),
                _ => "JOINTS 1 2 3 4 5 6".to_string(),
            };
            let mut out = BytesMut::new();
            let stale = request.seq.wrapping_sub(7);
            scpcal::devices::robot::codec::encode_line(
                &format!("{stale} JOINTS 9 9 9 9 9 9"),
                &mut out,
            )
            .unwrap();
            scpcal::devices::robot::codec::encode_line(
                &format!("{} {reply}", request.seq),
                &mut out,
            )
            .unwrap();
            write.write_all(&out).await.unwrap();
        }
    });
    let mut client = RobotClient::new(connector, settings(), limits()).unwrap();
    assert_eq!(
        client.read_joints().await.unwrap(),
        vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    );
    assert_eq!(
        client.stats().stale_replies,
        3,
        "one for ID, one each for the reading's JOINTS and STATE"
    );
}

/// Extracts the ```transcript block of protocol/robot.md, checks every CRC, decodes every
/// line, and checks request/reply pairing by sequence number.
#[test]
fn the_protocol_document_transcript_decodes() {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/robot.md")).unwrap();
    let block: Vec<&str> = doc
        .lines()
        .skip_while(|l| l.trim() != "```transcript")
        .skip(1)
        .take_while(|l| l.trim() != "```")
        .collect();
    assert!(block.len() >= 20, "transcript block not found or too short");
    let mut pending: Option<(u16, Result<Request, ParseError>)> = None;
    let mut verbs_seen = std::collections::BTreeSet::new();
    let mut pairs = 0;
    for line in block {
        let (direction, text) = line.split_at(2);
        let mut buf = BytesMut::from(format!("{text}\n").as_bytes());
        let body = match LineCodec::default().decode(&mut buf).unwrap() {
            Some(Ok(body)) => body,
            other => panic!("{line:?} does not frame: {other:?}"),
        };
        assert!(buf.is_empty());
        match direction {
            "> " => {
                assert!(pending.is_none(), "two requests in flight at {line:?}");
                let seq = scpcal::devices::robot::message::leading_seq(&body).unwrap();
                let request = Frame::<Request>::parse_body(&body).map(|f| f.message);
                if let Ok(r) = &request {
                    verbs_seen.insert(r.verb());
                }
                pending = Some((seq, request));
            }
            "< " => {
                let reply =
                    Frame::<Reply>::parse_body(&body).unwrap_or_else(|e| panic!("{line:?}: {e}"));
                let (seq, request) = pending.take().expect("reply without request");
                assert_eq!(reply.seq, seq, "{line:?}");
                pairs += 1;
                match (request, &reply.message) {
                    (Err(ParseError::UnknownVerb(_)), Reply::Error { code, .. }) => {
                        assert_eq!(*code, ErrorCode::Unknown)
                    }
                    (Err(e), _) => panic!("request before {line:?} does not parse: {e}"),
                    (Ok(Request::Identify), Reply::Identity(id)) => {
                        assert_eq!(id.protocol_version, 1)
                    }
                    (Ok(Request::State), Reply::State(_)) => {}
                    (Ok(Request::ReadJoints), Reply::Joints(j)) => assert_eq!(j.len(), AXES),
                    (
                        Ok(Request::MoveTo { .. } | Request::Stop),
                        Reply::Ok | Reply::Error { .. },
                    ) => {}
                    (Ok(r), m) => panic!("{} answered by {}", r.verb(), m.verb()),
                }
            }
            _ => panic!("line must start with '> ' or '< ': {line:?}"),
        }
    }
    assert!(pending.is_none(), "last request unanswered");
    assert_eq!(pairs, 14);
    assert_eq!(
        verbs_seen.into_iter().collect::<Vec<_>>(),
        vec!["ID", "JOINTS", "MOVE", "STATE", "STOP"],
        "every request kind appears"
    );
}

/// The transcript's damaged-line example really fails its CRC.
#[test]
fn the_documented_damaged_line_is_rejected() {
    let mut buf = BytesMut::from(&b"4 OK*516E\n3 OK*516E\n"[..]);
    let mut codec = LineCodec::default();
    assert_eq!(
        codec.decode(&mut buf).unwrap(),
        Some(Err(FrameError::CrcMismatch {
            received: 0x516E,
            computed: 0x0043
        }))
    );
    assert_eq!(
        codec.decode(&mut buf).unwrap(),
        Some(Ok("3 OK".to_string()))
    );
}

#[tokio::test]
async fn clients_built_from_config_reach_tcp_and_serial_endpoints() {
    use scpcal::devices::robot::RobotLinkConfig;
    let robot = mock();
    let tcp = robot.serve_tcp().await.unwrap();
    let pty = robot.serve_pty().unwrap();
    for link in [
        format!("link = {{ kind = \"tcp\", address = \"{}\" }}", tcp.addr()),
        format!(
            "link = {{ kind = \"serial\", port = \"{}\", baud = 57600, parity = \"even\", stop_bits = 2, data_bits = 7 }}",
            pty.path()
        ),
    ] {
        let text = format!("request_timeout_ms = 200\n{link}\n");
        let config: RobotLinkConfig = toml::from_str(&text).unwrap();
        let mut client = RobotClient::from_config(&config, limits()).unwrap();
        let id = client.identify().await.unwrap_or_else(|e| panic!("{link}: {e}"));
        assert_eq!(id.axis_count, AXES);
        assert!(client.endpoint().starts_with(if link.contains("tcp") { "tcp://" } else { "serial://" }));
    }
}
