//! The skeleton's contract, proven once for any wire: a scripted wire on paused tokio time
//! plays what a sensor can do (answer late, answer twice, send a bad frame, drop the
//! connection, refuse, stay silent) and the tests check what the link makes of it. The TCP and
//! GenICam wires are tested against their own mocks in `tests/it/sensor/sensor_link.rs` and
//! `tests/it/sensor/genicam_link.rs`.

use super::*;
use crate::core::profile::Profile;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

/// One scripted answer to `receive`: after `after`, this.
enum Step {
    /// A frame answering the trigger with this id (`None`: the current one), index `index`.
    Answer {
        id: Option<u32>,
        index: u64,
    },
    /// A frame received at a given offset from the current trigger (negative: before it).
    ReceivedAt {
        offset_ms: i64,
        index: u64,
    },
    Unproven {
        index: u64,
    },
    Bad,
    Lost,
}

#[derive(Default)]
struct Script {
    /// Results of successive connect attempts; `Ok` once empty.
    connects: VecDeque<Result<(), WireError>>,
    /// Per trigger: the steps `receive` plays (after each its delay); silence when empty.
    answers: VecDeque<Vec<(u64, Step)>>,
    current: VecDeque<(u64, Step)>,
    last_trigger: Option<(u32, Instant)>,
    /// What the test can read back.
    connect_calls: Vec<Instant>,
    triggers: Vec<u32>,
    closes: u32,
}

#[derive(Clone, Default)]
struct Scripted(Arc<Mutex<Script>>);

impl Scripted {
    fn script(&self) -> std::sync::MutexGuard<'_, Script> {
        self.0.lock().unwrap()
    }
    fn answer(&self, steps: Vec<(u64, Step)>) {
        self.script().answers.push_back(steps);
    }
}

fn ms(ms: u64) -> Duration {
    Duration::from_millis(ms)
}

fn stamp(index: u64, provenance: Provenance) -> FrameStamp {
    FrameStamp {
        index: FrameIndex::Monotonic(index),
        timestamp_us: index * 1000,
        provenance,
        temperatures: Some(SensorTemperatures {
            internal_c: Some(40.0 + index as f64),
            laser_c: None,
        }),
    }
}

impl SensorWire for Scripted {
    type Frame = u64;

    fn peer(&self) -> String {
        "scripted".into()
    }

    async fn connect(&mut self) -> Result<(), WireError> {
        let mut s = self.script();
        s.connect_calls.push(Instant::now());
        s.connects.pop_front().unwrap_or(Ok(()))
    }

    async fn trigger(
        &mut self,
        request: TriggerRequest,
        _deadline: Instant,
    ) -> Result<Triggered, WireError> {
        let mut s = self.script();
        s.triggers.push(request.id);
        s.last_trigger = Some((request.id, Instant::now()));
        s.current = s.answers.pop_front().unwrap_or_default().into();
        Ok(Triggered::default())
    }

    async fn receive(&mut self, deadline: Instant) -> Result<Received<u64>, WireError> {
        let next = self.script().current.pop_front();
        let Some((after, step)) = next else {
            tokio::time::sleep_until(deadline).await;
            return Ok(Received::Nothing);
        };
        tokio::time::sleep(ms(after)).await;
        let (id, at) = self.script().last_trigger.expect("triggered");
        let frame = |index, provenance| Received::Frame {
            stamp: stamp(index, provenance),
            frame: index,
        };
        Ok(match step {
            Step::Answer { id: answers, index } => {
                frame(index, Provenance::Answers(answers.unwrap_or(id)))
            }
            Step::ReceivedAt { offset_ms, index } => {
                let when = if offset_ms < 0 {
                    at - ms(offset_ms.unsigned_abs())
                } else {
                    at + ms(offset_ms as u64)
                };
                frame(index, Provenance::ReceivedAt(when))
            }
            Step::Unproven { index } => frame(index, Provenance::Unproven),
            Step::Bad => Received::Bad("scripted bad frame".into()),
            Step::Lost => return Err(WireError::Lost("scripted".into())),
        })
    }

    fn assemble(&mut self, frame: u64, accepted: &SensorFrame) -> Assembled {
        assert_eq!(frame, accepted.frame_counter);
        Assembled::Done(Measurement::Profile(Profile {
            frame_counter: accepted.frame_counter,
            timestamp_us: accepted.timestamp_us,
            points_sensor: Vec::new(),
        }))
    }

    async fn send_ping(&mut self, _nonce: u32, _deadline: Instant) -> Result<(), WireError> {
        Ok(())
    }

    fn close(&mut self) {
        self.script().closes += 1;
    }
}

const TIMEOUT_MS: u64 = 100;

fn link() -> (SensorLink<Scripted>, Scripted) {
    let wire = Scripted::default();
    let settings = LinkSettings {
        mode: SensorMode::Profile,
        connect_timeout: ms(50),
        trigger_timeout: ms(TIMEOUT_MS),
        trigger_retries: 2,
        ping_timeout: ms(30),
        backoff: Backoff::new(ms(10), ms(25), 2.0, 4).unwrap(),
    };
    (SensorLink::with_wire(wire.clone(), settings), wire)
}

fn counter(m: Measurement) -> u64 {
    m.frame_counter()
}

#[tokio::test(start_paused = true)]
async fn a_stale_frame_is_never_taken_whatever_its_index() {
    let (mut link, wire) = link();
    // Call 1, attempt 1 is answered only after its deadline (frame 1, at 150 ms); attempt 2
    // in time (frame 2). The late frame 1 arrives during attempt 2, answers attempt 1 of
    // this call: fresh. Call 2 sees the left-over answer to call 1 first: stale.
    wire.answer(vec![]);
    wire.answer(vec![(
        5,
        Step::Answer {
            id: Some(1),
            index: 1,
        },
    )]);
    wire.answer(vec![
        (
            1,
            Step::Answer {
                id: Some(2),
                index: 50,
            },
        ),
        (
            1,
            Step::ReceivedAt {
                offset_ms: -1,
                index: 51,
            },
        ),
        (1, Step::Unproven { index: 52 }),
        (1, Step::Answer { id: None, index: 3 }),
    ]);
    assert_eq!(counter(link.trigger().await.unwrap()), 1);
    assert_eq!(counter(link.trigger().await.unwrap()), 3);
    let s = link.stats();
    assert_eq!(
        (s.stale_replies, s.missed_replies, s.measurements),
        (3, 1, 2)
    );
    assert_eq!(s.triggers_sent, 3);
    let last = link.last_frame().unwrap();
    assert_eq!((last.frame_counter, last.timestamp_us), (3, 3000));
    assert_eq!(last.temperatures.unwrap().internal_c, Some(43.0));
    // A frame received after the trigger is fresh.
    wire.answer(vec![(
        1,
        Step::ReceivedAt {
            offset_ms: 0,
            index: 4,
        },
    )]);
    assert_eq!(counter(link.trigger().await.unwrap()), 4);
}

#[tokio::test(start_paused = true)]
async fn a_repeated_index_is_refused_until_a_new_connection() {
    let (mut link, wire) = link();
    wire.answer(vec![(1, Step::Answer { id: None, index: 7 })]);
    wire.answer(vec![
        (1, Step::Answer { id: None, index: 7 }),
        (1, Step::Answer { id: None, index: 6 }),
        (1, Step::Answer { id: None, index: 8 }),
    ]);
    assert_eq!(counter(link.trigger().await.unwrap()), 7);
    assert_eq!(counter(link.trigger().await.unwrap()), 8);
    assert_eq!(link.stats().repeated_frames, 2);
    // A lost link: the sensor may have restarted and count from 1 again.
    wire.answer(vec![(1, Step::Lost)]);
    wire.answer(vec![(1, Step::Answer { id: None, index: 1 })]);
    assert_eq!(counter(link.trigger().await.unwrap()), 1);
    let s = link.stats();
    assert_eq!((s.link_losses, s.reconnects), (1, 1));
}

#[tokio::test(start_paused = true)]
async fn bad_frames_are_counted_and_the_trigger_retried() {
    let (mut link, wire) = link();
    // Attempt 1: two bad frames, then nothing: missed at its deadline. Attempt 2: a bad
    // frame, then the answer.
    wire.answer(vec![(1, Step::Bad), (1, Step::Bad)]);
    wire.answer(vec![
        (1, Step::Bad),
        (2, Step::Answer { id: None, index: 9 }),
    ]);
    let started = Instant::now();
    assert_eq!(counter(link.trigger().await.unwrap()), 9);
    assert_eq!(started.elapsed(), ms(TIMEOUT_MS + 3));
    let s = link.stats();
    assert_eq!(
        (s.rejected_buffers, s.missed_replies, s.triggers_sent),
        (3, 1, 2)
    );
    // Only bad frames: the call fails after its attempts, naming the counts, and drops the
    // connection so the next call gets a fresh one.
    for _ in 0..3 {
        wire.answer(vec![(1, Step::Bad)]);
    }
    match link.trigger().await {
        Err(SensorError::NoMeasurement {
            attempts: 3,
            missed: 3,
            lost: 0,
            repeated: 0,
            timeout_ms: TIMEOUT_MS,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    assert_eq!(link.stats().rejected_buffers, 6);
    assert!(!link.is_connected());
    assert_eq!(wire.script().closes, 1);
}

#[tokio::test(start_paused = true)]
async fn a_silent_sensor_costs_exactly_its_attempts_and_a_ping_its_timeout() {
    let (mut link, wire) = link();
    link.connect().await.unwrap();
    let started = Instant::now();
    assert!(matches!(
        link.trigger().await,
        Err(SensorError::NoMeasurement { missed: 3, .. })
    ));
    assert_eq!(started.elapsed(), ms(3 * TIMEOUT_MS));
    assert_eq!(wire.script().triggers, [1, 2, 3]);
    let started = Instant::now();
    assert!(matches!(
        link.ping().await,
        Err(SensorError::PingTimeout { timeout_ms: 30, .. })
    ));
    assert_eq!(started.elapsed(), ms(30));
}

#[tokio::test(start_paused = true)]
async fn reconnecting_waits_the_backoff_and_a_refusal_is_not_retried() {
    let (mut link, wire) = link();
    let gone = || Err(WireError::Unreachable(io::Error::other("refused")));
    wire.script()
        .connects
        .extend([gone(), gone(), gone(), gone()]);
    let started = Instant::now();
    match link.trigger().await {
        Err(SensorError::Connect { attempts: 4, .. }) => {}
        other => panic!("{other:?}"),
    }
    let waits: Vec<Duration> = wire
        .script()
        .connect_calls
        .windows(2)
        .map(|w| w[1] - w[0])
        .collect();
    // 10 ms doubling, capped at 25 ms.
    assert_eq!(waits, [ms(10), ms(20), ms(25)]);
    assert_eq!(started.elapsed(), ms(55));
    // The device answers but refuses its configuration: one attempt, named.
    wire.script().connect_calls.clear();
    wire.script().connects.push_back(Err(WireError::Refused(
        "PixelFormat reads back Mono8".into(),
    )));
    match link.trigger().await {
        Err(SensorError::Device { reason, .. }) => assert!(reason.contains("PixelFormat")),
        other => panic!("{other:?}"),
    }
    assert_eq!(wire.script().connect_calls.len(), 1);
    // Reachable again: connects and measures; the first connection is not a reconnect.
    wire.answer(vec![(1, Step::Answer { id: None, index: 1 })]);
    link.trigger().await.unwrap();
    assert_eq!(link.stats().reconnects, 0);
}

/// A connect that hangs is cut at `connect_timeout` and counts as a failed attempt.
#[tokio::test(start_paused = true)]
async fn a_hanging_connect_is_cut_at_its_timeout() {
    struct Hanging;
    impl SensorWire for Hanging {
        type Frame = ();
        fn peer(&self) -> String {
            "hanging".into()
        }
        async fn connect(&mut self) -> Result<(), WireError> {
            std::future::pending().await
        }
        async fn trigger(&mut self, _: TriggerRequest, _: Instant) -> Result<Triggered, WireError> {
            unreachable!("never connected")
        }
        async fn receive(&mut self, _: Instant) -> Result<Received<()>, WireError> {
            unreachable!("never connected")
        }
        fn assemble(&mut self, _: (), _: &SensorFrame) -> Assembled {
            Assembled::NeedMore
        }
        async fn send_ping(&mut self, _: u32, _: Instant) -> Result<(), WireError> {
            unreachable!("never connected")
        }
        fn close(&mut self) {}
    }
    let (template, _) = link();
    let mut link = SensorLink::with_wire(Hanging, *template.settings());
    let started = Instant::now();
    match link.trigger().await {
        Err(SensorError::Connect {
            attempts: 4,
            source,
            ..
        }) => {
            assert_eq!(source.kind(), io::ErrorKind::TimedOut)
        }
        other => panic!("{other:?}"),
    }
    // Four attempts of 50 ms and the waits of 10, 20 and 25 ms between them.
    assert_eq!(started.elapsed(), ms(4 * 50 + 55));
}
