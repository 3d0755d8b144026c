//! The motion-safety property, once, through the guard (`AnyRobot`, built from the same
//! `[links.robot]` configuration the daemon reads) against the mock of every protocol: the
//! line protocol, the four simple_message profiles (ABB, Fanuc, Motoman, Stäubli), UR and both
//! KUKA paths. One harness, parameterised by [`Protocol`]; each protocol runs a seeded number
//! of random cases (random limits, a random plan of moves, aborts and moves attempted while
//! the controller forbids motion), and every property is asserted on what reached the mock
//! controller's wire:
//!
//! - no MOVE outside the joint limits or above the speed cap;
//! - no MOVE while the controller forbids motion (e-stop, servo off, a fault, already moving);
//! - no MOVE re-sent: exactly the moves the guard accepted arrived, each once;
//! - STOP on abort: an abort while the arm moves reaches the controller as a STOP and the arm
//!   stands still.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestError, TestRng, TestRunner};
use scpcal::devices::robot::config::{LinkConfig, RobotLinkConfig, SettleConfig};
use scpcal::devices::robot::kuka::{KukaEkiLink, KukaKvpLink};
use scpcal::devices::robot::simple_message::{Profile, SimpleMessageLink};
use scpcal::devices::robot::{
    AnyRobot, Backoff, ControllerState, MotionLimits, MoveTarget, RobotError, UrLinkConfig,
};
use scpcal::mock::kuka::{MockKuka, MockKukaConfig};
use scpcal::mock::robot::{MockRobot, MockRobotConfig, MockRobotState};
use scpcal::mock::simple_message::{MockSimpleMessageConfig, MockSimpleMessageServer};
use scpcal::mock::ur::{MockUr, MockUrConfig};
use std::ops::RangeInclusive;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Every protocol a `[links.robot]` link can speak (simple_message once per profile).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Protocol {
    Line,
    SimpleMessage(Profile),
    Ur,
    KukaEki,
    KukaKvp,
}

/// Joint speed at 100 % of the mock arm and of the link config, for the protocols that carry
/// a segment time or an absolute speed (ABB, Motoman, UR): there a move really lasts distance
/// over speed, so the cap and the speeds are kept high enough for a fast suite. The others
/// carry a percentage and their mock arm moves at once.
const PACED_FULL_SPEED_DEG_S: f64 = 10_000.0;
/// The mock arm of the unpaced protocols: a move is over before the next reading.
const INSTANT_FULL_SPEED_DEG_S: f64 = 1e9;
/// Only a failing test waits this long for the mock to show something.
const PATIENCE: Duration = Duration::from_secs(10);

impl Protocol {
    /// The axis counts the protocol carries (UR and KUKA arms have six).
    fn axes(self) -> RangeInclusive<usize> {
        match self {
            Protocol::Ur | Protocol::KukaEki | Protocol::KukaKvp => 6..=6,
            Protocol::Line | Protocol::SimpleMessage(_) => 1..=6,
        }
    }

    /// Whether a move's duration follows the commanded speed (see [`PACED_FULL_SPEED_DEG_S`]).
    fn paced(self) -> bool {
        matches!(
            self,
            Protocol::Ur | Protocol::SimpleMessage(Profile::Abb | Profile::Motoman)
        )
    }

    /// The speed caps drawn: KUKA's velocity is an INT (`$VEL_AXIS`), so a cap below 1 %
    /// would refuse every move.
    fn caps(self) -> RangeInclusive<f64> {
        match self {
            _ if self.paced() => 20.0..=100.0,
            Protocol::KukaEki | Protocol::KukaKvp => 1.0..=100.0,
            _ => 0.01..=100.0,
        }
    }

    /// How much above the cap a speed the mock reads back may be: ABB and Motoman carry a
    /// segment time, and the mock recovers the speed from it over the distance it measures
    /// itself, from its own f64 position where the host measured from an f32 reading (up to
    /// ~3e-5 deg apart; a segment is at least 50 ms, so only moves of 50 deg and more run at
    /// the commanded speed: 1e-6 relative); every other wire carries the speed (or the
    /// register) itself and is held to the cap exactly.
    fn speed_slack(self, cap: f64) -> f64 {
        match self {
            Protocol::SimpleMessage(Profile::Abb | Profile::Motoman) => cap * 1e-5,
            _ => 0.0,
        }
    }
}

/// What the controller is put in before a move is attempted; every one forbids motion.
#[derive(Debug, Clone, Copy)]
enum Blocker {
    Estop,
    ServoOff,
    Fault,
    AlreadyMoving,
}

impl Blocker {
    fn apply(self, s: &mut MockRobotState) {
        match self {
            Blocker::Estop => s.estop = true,
            Blocker::ServoOff => s.servo_on = false,
            Blocker::Fault => s.fault_code = 1003,
            Blocker::AlreadyMoving => s.start_hunting(tokio::time::Instant::now()),
        }
    }

    /// Whether the controller's reported state shows this blocker.
    fn seen_in(self, s: &ControllerState) -> bool {
        match self {
            Blocker::Estop => s.estop,
            Blocker::ServoOff => !s.servo_on,
            Blocker::Fault => s.fault_code != 0,
            Blocker::AlreadyMoving => s.in_motion,
        }
    }

    fn clear(self, s: &mut MockRobotState) {
        match self {
            Blocker::Estop => s.estop = false,
            Blocker::ServoOff => s.servo_on = true,
            Blocker::Fault => s.fault_code = 0,
            Blocker::AlreadyMoving => s.halt(tokio::time::Instant::now()),
        }
    }
}

#[derive(Debug, Clone)]
enum Step {
    /// A move, then wait until it settled (or, `abort`, STOP while it moves).
    Move { target: MoveTarget, abort: bool },
    /// A move inside the limits attempted while `blocker` forbids motion.
    Blocked {
        blocker: Blocker,
        target: MoveTarget,
    },
}

/// Random limits (the protocol's axis counts, bounds with arbitrary decimals, a speed cap)
/// and a plan: half moves inside the limits (edges included), a fifth around and beyond them
/// (edges, just outside, NaN, infinities), each at a random speed (up to and above the cap,
/// zero, negative, NaN), a tenth aborted while moving, a fifth attempted while motion is
/// forbidden.
fn case(protocol: Protocol) -> impl Strategy<Value = (MotionLimits, Vec<Step>)> {
    let paced = protocol.paced();
    let caps = protocol.caps();
    protocol
        .axes()
        .prop_flat_map(move |n| {
            (
                proptest::collection::vec((-400.0f64..100.0, 0.001f64..400.0), n),
                caps.clone(),
                proptest::collection::vec(
                    (
                        proptest::collection::vec((0.0f64..1.0, 0u8..10), n),
                        prop_oneof![
                            0.0f64..=120.0,
                            Just(f64::NAN),
                            Just(-1.0),
                            Just(0.0),
                            Just(100.0)
                        ],
                        0u8..10,
                    ),
                    1..10,
                ),
            )
        })
        .prop_map(move |(bounds, cap, raw_plan)| {
            let limits = MotionLimits {
                joint_min_deg: bounds.iter().map(|(lo, _)| *lo).collect(),
                joint_max_deg: bounds.iter().map(|(lo, w)| lo + w).collect(),
                max_speed_pct: cap,
            };
            let speed_pct = |s: f64| {
                if s.is_nan() || s <= 0.0 {
                    s
                } else if s > 100.0 {
                    cap + (s - 100.0)
                } else if paced {
                    cap * (0.5 + 0.5 * s / 100.0)
                } else {
                    s * cap / 100.0
                }
            };
            let plan = raw_plan
                .into_iter()
                .map(|(joints, speed, kind)| {
                    let around = joints
                        .iter()
                        .zip(&bounds)
                        .map(|((f, kind), (lo, w))| match kind {
                            0 => *lo,
                            1 => lo + w,
                            2 => lo - 1e-9,
                            3 => lo + w + 1e-5,
                            4 => f64::NAN,
                            5 => f64::INFINITY,
                            6 => lo - 50.0 * f,
                            _ => lo + w * f,
                        })
                        .collect();
                    // Inside the limits, edges included.
                    let inside: Vec<f64> = joints
                        .iter()
                        .zip(&bounds)
                        .map(|((f, kind), (lo, w))| match kind {
                            0 => *lo,
                            1 => lo + w,
                            _ => lo + w * f,
                        })
                        .collect();
                    // Well inside (a quarter of the range from either edge): the wire's
                    // rounding cannot take it out, so only the state can forbid the move.
                    let interior: Vec<f64> = joints
                        .iter()
                        .zip(&bounds)
                        .map(|((f, _), (lo, w))| lo + w * (0.25 + 0.5 * f))
                        .collect();
                    let target = |joints_deg: Vec<f64>| MoveTarget {
                        joints_deg,
                        speed_pct: speed_pct(speed),
                    };
                    match kind {
                        0..=4 => Step::Move {
                            target: target(inside.clone()),
                            abort: false,
                        },
                        5 | 6 => Step::Move {
                            target: target(around),
                            abort: false,
                        },
                        7 => Step::Move {
                            target: target(inside.clone()),
                            abort: true,
                        },
                        _ => Step::Blocked {
                            blocker: [
                                Blocker::Estop,
                                Blocker::ServoOff,
                                Blocker::Fault,
                                Blocker::AlreadyMoving,
                            ][usize::from(joints[0].1) % 4],
                            target: MoveTarget {
                                joints_deg: interior,
                                speed_pct: cap * 0.9,
                            },
                        },
                    }
                })
                .collect();
            (limits, plan)
        })
}

/// A mock controller of `protocol` on an arm that takes anything (its own limits far outside
/// the host's: whatever the host lets through arrives), and the guarded link to it.
struct Rig {
    robot: MockRobot,
    guard: AnyRobot,
    _servers: Box<dyn Send>,
}

async fn rig(protocol: Protocol, limits: &MotionLimits) -> Rig {
    let axes = limits.axis_count();
    let full_speed = if protocol.paced() {
        PACED_FULL_SPEED_DEG_S
    } else {
        INSTANT_FULL_SPEED_DEG_S
    };
    let robot = MockRobot::new(MockRobotConfig {
        initial_joints_deg: vec![0.0; axes],
        joint_min_deg: vec![-1e6; axes],
        joint_max_deg: vec![1e6; axes],
        max_joint_speed_deg_s: full_speed,
        // Lands exactly: a paced mock's speed is read back from the distance it covers.
        settle_error_deg: 0.0,
        ..MockRobotConfig::default()
    });
    let (link, servers): (LinkConfig, Box<dyn Send>) = match protocol {
        Protocol::Line => {
            let server = robot.serve_tcp().await.unwrap();
            (
                LinkConfig::Tcp {
                    address: server.addr().to_string(),
                },
                Box::new(server),
            )
        }
        Protocol::SimpleMessage(profile) => {
            let server = MockSimpleMessageServer::start(
                robot.clone(),
                MockSimpleMessageConfig {
                    state_period: Duration::from_millis(2),
                    // A fresh server per case: the 1 s stream start is `guard_defects`'.
                    staubli_stream_start_delay: Duration::ZERO,
                    fanuc_register_speed_pct: limits.max_speed_pct,
                    ..MockSimpleMessageConfig::new(profile)
                },
            )
            .await
            .unwrap();
            let mut link = SimpleMessageLink::new(profile, "127.0.0.1");
            link.motion_port = Some(server.motion_addr().port());
            link.state_port = Some(server.state_addr().port());
            if profile.needs_joint_speed() {
                link.max_joint_speed_deg_s = Some(full_speed);
            }
            if profile == Profile::Fanuc {
                link.speed_register_pct = Some(limits.max_speed_pct);
            }
            (LinkConfig::SimpleMessage(link), Box::new(server))
        }
        Protocol::Ur => {
            let ur = MockUr::new(robot.clone(), MockUrConfig::default());
            let server = ur.serve().await.unwrap();
            let link = UrLinkConfig {
                rtde_port: server.rtde_addr().port(),
                script_port: server.script_addr().port(),
                frequency_hz: 500.0,
                max_joint_speed_deg_s: full_speed,
                max_joint_accel_deg_s2: 100_000.0,
                ..UrLinkConfig::new("127.0.0.1")
            };
            (LinkConfig::Ur(link), Box::new((ur, server)))
        }
        Protocol::KukaEki | Protocol::KukaKvp => {
            let kuka = MockKuka::new(robot.clone(), MockKukaConfig::default());
            if protocol == Protocol::KukaEki {
                let server = kuka.serve_eki().await.unwrap();
                let link = KukaEkiLink {
                    port: server.addr().port(),
                    ..KukaEkiLink::new("127.0.0.1")
                };
                (LinkConfig::KukaEki(link), Box::new((kuka, server)))
            } else {
                let server = kuka.serve_kvp().await.unwrap();
                let link = KukaKvpLink {
                    port: server.addr().port(),
                    ..KukaKvpLink::new("127.0.0.1")
                };
                (LinkConfig::KukaKvp(link), Box::new((kuka, server)))
            }
        }
    };
    let config = RobotLinkConfig {
        link,
        request_timeout_ms: 1_000,
        connect_timeout_ms: 1_000,
        read_retries: 1,
        backoff: Backoff::new(Duration::from_millis(5), Duration::from_millis(20), 2.0, 3).unwrap(),
        settle: SettleConfig {
            tolerance_deg: 0.01,
            consecutive_reads: 1,
            poll_interval_ms: 1,
            deadline_ms: 5_000,
        },
    };
    let guard = AnyRobot::from_config(&config, limits.clone())
        .unwrap_or_else(|e| panic!("{protocol:?}: {e}"));
    Rig {
        robot,
        guard,
        _servers: servers,
    }
}

/// Waits (bounded) until `ready` holds on the mock arm.
async fn until(
    what: &str,
    robot: &MockRobot,
    ready: impl Fn(&MockRobot) -> bool,
) -> Result<(), TestCaseError> {
    let give_up = tokio::time::Instant::now() + PATIENCE;
    while !ready(robot) {
        if tokio::time::Instant::now() > give_up {
            return Err(TestCaseError::fail(format!(
                "{what}: not within {PATIENCE:?}"
            )));
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    Ok(())
}

/// Waits until the link reports (`state()`) whether `blocker` is on. The guard judges a move
/// by the controller's last reported state: over a streamed state (simple_message's
/// robot_status, RTDE) a change reaches it one state period after the controller made it, so
/// a move tried inside that period is the controller's to refuse, not the guard's. Under CI's
/// load that period was long enough for the ABB case to try its move before the e-stop was
/// reported.
async fn until_reported(
    guard: &mut AnyRobot,
    blocker: Blocker,
    on: bool,
) -> Result<(), TestCaseError> {
    let give_up = tokio::time::Instant::now() + PATIENCE;
    loop {
        if let Ok(state) = guard.state().await {
            if blocker.seen_in(&state) == on {
                return Ok(());
            }
        }
        if tokio::time::Instant::now() > give_up {
            return Err(TestCaseError::fail(format!(
                "{blocker:?} (on: {on}) not reported within {PATIENCE:?}"
            )));
        }
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
}

/// What the cases of one protocol did, summed (printed with the counts).
#[derive(Default)]
struct Tally {
    moves_sent: AtomicU64,
    refused: AtomicU64,
    blocked: AtomicU64,
    stops: AtomicU64,
}

/// One case: the plan through the guard, every property checked on the mock's wire.
async fn run_case(
    protocol: Protocol,
    limits: MotionLimits,
    plan: Vec<Step>,
    tally: &Tally,
) -> Result<(), TestCaseError> {
    let Rig {
        robot,
        mut guard,
        _servers,
    } = rig(protocol, &limits).await;
    let moves = |r: &MockRobot| r.counters().moves_received;
    let mut accepted = 0u64;
    for step in &plan {
        match step {
            Step::Move { target, abort } => {
                let inside = limits.check(target).is_ok();
                let before = moves(&robot);
                robot.faults(|f| f.never_settle = *abort);
                let sent = guard.move_to(target).await;
                prop_assert!(
                    inside || sent.is_err(),
                    "{:?}: outside the limits but sent: {:?}",
                    protocol,
                    target
                );
                match sent {
                    Err(e) => {
                        tally.refused.fetch_add(1, Ordering::Relaxed);
                        prop_assert_eq!(
                            moves(&robot),
                            before,
                            "{:?}: refused ({}) yet on the wire",
                            protocol,
                            e
                        );
                    }
                    Ok(()) => {
                        accepted += 1;
                        // The move reached the mechanism (a target where the arm already is
                        // can settle before the point has run).
                        until("the MOVE at the mock", &robot, |r| moves(r) > before).await?;
                        if *abort {
                            until("the arm moving", &robot, |r| {
                                r.with_state(|s| s.in_motion())
                            })
                            .await?;
                            let stops = robot.counters().stops;
                            let stopped = guard.stop().await;
                            prop_assert!(stopped.is_ok(), "{:?}: {:?}", protocol, stopped);
                            until("the STOP at the mock", &robot, |r| {
                                r.counters().stops > stops
                            })
                            .await?;
                            prop_assert!(
                                !robot.with_state(|s| s.in_motion()),
                                "{:?}: still moving after the STOP",
                                protocol
                            );
                            tally.stops.fetch_add(1, Ordering::Relaxed);
                        } else {
                            let settled = guard.wait_settled(&target.joints_deg).await;
                            prop_assert!(settled.is_ok(), "{:?}: {:?}", protocol, settled);
                        }
                    }
                }
                robot.faults(|f| f.never_settle = false);
            }
            Step::Blocked { blocker, target } => {
                prop_assert!(limits.check(target).is_ok());
                robot.with_state(|s| blocker.apply(s));
                until_reported(&mut guard, *blocker, true).await?;
                let before = moves(&robot);
                let sent = guard.move_to(target).await;
                prop_assert!(
                    matches!(sent, Err(RobotError::NotReady(_))),
                    "{:?}: a move while {:?}: {:?}",
                    protocol,
                    blocker,
                    sent
                );
                prop_assert_eq!(moves(&robot), before, "{:?}: {:?}", protocol, blocker);
                robot.with_state(|s| blocker.clear(s));
                until_reported(&mut guard, *blocker, false).await?;
                tally.blocked.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
    // None re-sent, none lost: exactly the accepted moves arrived.
    prop_assert_eq!(moves(&robot), accepted, "{:?}: MOVEs on the wire", protocol);
    tally.moves_sent.fetch_add(accepted, Ordering::Relaxed);
    let slack = protocol.speed_slack(limits.max_speed_pct);
    for m in robot.received_moves() {
        prop_assert!(
            m.speed_pct > 0.0 && m.speed_pct <= limits.max_speed_pct + slack,
            "{:?}: speed {} on the wire, cap {}",
            protocol,
            m.speed_pct,
            limits.max_speed_pct
        );
        for (j, v) in m.joints_deg.iter().enumerate() {
            prop_assert!(
                *v >= limits.joint_min_deg[j] && *v <= limits.joint_max_deg[j],
                "{:?}: joint {} = {} on the wire, limits [{}, {}]",
                protocol,
                j + 1,
                v,
                limits.joint_min_deg[j],
                limits.joint_max_deg[j]
            );
        }
    }
    Ok(())
}

/// `cases` seeded cases of `protocol`; panics with the smallest failing case.
fn check(protocol: Protocol, cases: u32, seed: u8) {
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner = TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
    );
    let tally = Arc::new(Tally::default());
    let outcome = runner.run(&case(protocol), |(limits, plan)| {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        runtime.block_on(run_case(protocol, limits, plan, &tally))
    });
    match outcome {
        Ok(()) => eprintln!(
            "motion safety through the guard, {protocol:?}: {cases} cases, {} MOVEs on the wire, {} refused before it, {} attempted while motion was forbidden, {} aborts stopped",
            tally.moves_sent.load(Ordering::Relaxed),
            tally.refused.load(Ordering::Relaxed),
            tally.blocked.load(Ordering::Relaxed),
            tally.stops.load(Ordering::Relaxed),
        ),
        Err(TestError::Fail(why, (limits, plan))) => {
            panic!("{protocol:?}: {why}\nlimits {limits:?}\nplan {plan:#?}")
        }
        Err(e) => panic!("{protocol:?}: {e}"),
    }
}

#[test]
fn motion_safety_over_the_line_protocol() {
    check(Protocol::Line, 64, 1);
}

#[test]
fn motion_safety_over_simple_message_abb() {
    check(Protocol::SimpleMessage(Profile::Abb), 16, 2);
}

#[test]
fn motion_safety_over_simple_message_fanuc() {
    check(Protocol::SimpleMessage(Profile::Fanuc), 16, 3);
}

#[test]
fn motion_safety_over_simple_message_motoman() {
    check(Protocol::SimpleMessage(Profile::Motoman), 16, 4);
}

#[test]
fn motion_safety_over_simple_message_staubli() {
    check(Protocol::SimpleMessage(Profile::Staubli), 16, 5);
}

#[test]
fn motion_safety_over_ur() {
    check(Protocol::Ur, 16, 6);
}

#[test]
fn motion_safety_over_kuka_eki() {
    check(Protocol::KukaEki, 16, 7);
}

#[test]
fn motion_safety_over_kuka_kvp() {
    check(Protocol::KukaKvp, 16, 8);
}
