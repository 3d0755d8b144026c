//! The simulated controller behind the mock: state, motion over time, scripted faults.
//!
//! Motion is evaluated lazily from the clock (`tokio::time::Instant`) rather than by a
//! ticking task, so the position at any instant is exact and the mock costs nothing between
//! requests. Every entry point takes `now` so readers (the mock sensor) and the protocol
//! server see the same trajectory.

use crate::devices::robot::message::{
    ControllerMode, ControllerState, ErrorCode, Identity, Reply, Request, PROTOCOL_VERSION,
};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::time::Duration;
use tokio::time::Instant;

/// How the simulated controller is built.
#[derive(Debug, Clone, PartialEq)]
pub struct MockRobotConfig {
    pub controller_name: String,
    pub initial_joints_deg: Vec<f64>,
    /// The controller's own joint limits (a MOVE outside gets `ERR RANGE`), degrees.
    pub joint_min_deg: Vec<f64>,
    pub joint_max_deg: Vec<f64>,
    /// Joint speed at 100 %, deg/s. A move lasts (largest joint distance) / (this x speed %).
    pub max_joint_speed_deg_s: f64,
    /// Where a move really ends: target plus a uniform error in +-this, per joint, degrees.
    pub settle_error_deg: f64,
    /// Amplitude of the hunting motion when a move is scripted never to settle, degrees.
    pub hunt_amplitude_deg: f64,
    /// Seed of the settling-error generator.
    pub seed: u64,
}

impl Default for MockRobotConfig {
    fn default() -> Self {
        MockRobotConfig {
            controller_name: "mock-6ax".into(),
            initial_joints_deg: vec![0.0, -30.0, 60.0, 0.0, 45.0, 0.0],
            joint_min_deg: vec![-180.0, -120.0, -150.0, -270.0, -120.0, -360.0],
            joint_max_deg: vec![180.0, 120.0, 150.0, 270.0, 120.0, 360.0],
            max_joint_speed_deg_s: 250.0,
            settle_error_deg: 0.002,
            hunt_amplitude_deg: 0.5,
            seed: 1,
        }
    }
}

/// Faults a test can switch on at any time. One-shot entries are consumed when they fire.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultScript {
    /// Read requests but neither execute nor answer them (a hung robot program).
    pub silent: bool,
    /// On the next request with this verb (`"MOVE"`, `"STATE"`, ...): execute it, then close
    /// the link without answering. One-shot.
    pub drop_link_on: Option<&'static str>,
    /// Bytes written just before the next reply (line noise). One-shot.
    pub garbage_before_next_reply: Option<Vec<u8>>,
    /// Damage one byte of the next reply so its CRC fails. One-shot.
    pub corrupt_next_reply: bool,
    /// Trigger an e-stop this long after the next move starts. One-shot.
    pub estop_during_next_move: Option<Duration>,
    /// Moves reach the target area but hunt around it and stay "in motion".
    pub never_settle: bool,
    /// Close every new link at once, without reading from it (a controller whose program is
    /// not running, an unplugged cable). TCP only; set it and call `drop_links` to cut the
    /// current link too.
    pub refuse_links: bool,
    /// Hold the next `MOVE` this long before acting on it (the link serves nothing else
    /// meanwhile), then execute it whether or not its link is still open: a MOVE delivered
    /// after the host's request timeout (a congested switch, a proxy, a serial adapter's
    /// buffer), so the host may already have given up and sent STOP on a new link. One-shot.
    pub hold_next_move: Option<Duration>,
    /// Read `STOP` requests but neither execute nor answer them, while answering everything
    /// else: the STOP that does not get through (lost on the wire, or a controller task that
    /// services STOP and is wedged) while a motion goes on.
    pub ignore_stops: bool,
}

/// What the mock saw, for tests to assert on.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MockCounters {
    /// Connections accepted (TCP) or served (pty).
    pub connections: u64,
    /// Well-formed requests received, whether or not they were answered.
    pub requests: u64,
    /// `MOVE` requests received (executed or not).
    pub moves_received: u64,
    /// `MOVE` requests that started a motion.
    pub moves_started: u64,
    pub stops: u64,
    /// Lines dropped for bad framing or CRC.
    pub lines_rejected: u64,
    /// When the last `STOP` arrived (tests measure stop latency against it).
    pub last_stop_at: Option<Instant>,
}

/// One `MOVE` as it arrived on the wire, executed or not.
#[derive(Debug, Clone, PartialEq)]
pub struct ReceivedMove {
    pub at: Instant,
    pub speed_pct: f64,
    pub joints_deg: Vec<f64>,
}

/// The most `MOVE`s [`MockRobotState::received_moves`] keeps (the oldest are dropped).
pub const MAX_RECORDED_MOVES: usize = 100_000;

/// Called with every well-formed request before the mock acts on it (even when silent), so a
/// test can switch a fault on at an exact point of a conversation.
pub type RequestHook = Box<dyn FnMut(&Request, &mut MockRobotState) + Send>;

/// Holds the hook; only says whether one is set when printed.
#[derive(Default)]
pub struct HookSlot(pub Option<RequestHook>);

impl std::fmt::Debug for HookSlot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "hook" } else { "no hook" })
    }
}

#[derive(Debug, Clone)]
struct Motion {
    from_deg: Vec<f64>,
    /// Target plus settling error: where the joints really end.
    to_deg: Vec<f64>,
    start: Instant,
    duration: Duration,
    estop_at: Option<Instant>,
    never_settles: bool,
}

impl Motion {
    fn end(&self) -> Instant {
        self.start + self.duration
    }

    fn position_at(&self, now: Instant, hunt_amplitude_deg: f64) -> Vec<f64> {
        let t = match self.estop_at {
            Some(e) if e < now => e,
            _ => now,
        };
        if t >= self.end() {
            if self.never_settles {
                let phase = (t - self.end()).as_secs_f64() * std::f64::consts::TAU * 5.0;
                let offset = hunt_amplitude_deg * phase.cos();
                return self.to_deg.iter().map(|v| v + offset).collect();
            }
            return self.to_deg.clone();
        }
        let f = if self.duration.is_zero() {
            1.0
        } else {
            ((t - self.start).as_secs_f64() / self.duration.as_secs_f64()).clamp(0.0, 1.0)
        };
        // Smoothstep: zero velocity at both ends, like a trapezoid-ish industrial profile.
        let s = f * f * (3.0 - 2.0 * f);
        self.from_deg
            .iter()
            .zip(&self.to_deg)
            .map(|(a, b)| a + (b - a) * s)
            .collect()
    }
}

/// The simulated controller.
#[derive(Debug)]
pub struct MockRobotState {
    config: MockRobotConfig,
    pub servo_on: bool,
    pub estop: bool,
    pub mode: ControllerMode,
    /// 0 = no fault.
    pub fault_code: u32,
    /// The last accepted MOVE target, degrees.
    pub commanded_deg: Option<Vec<f64>>,
    /// Position when no motion is active.
    resting_deg: Vec<f64>,
    motion: Option<Motion>,
    rng: StdRng,
    pub script: FaultScript,
    pub counters: MockCounters,
    /// Every `MOVE` received, oldest first (capped at [`MAX_RECORDED_MOVES`]).
    pub received_moves: Vec<ReceivedMove>,
    pub hook: HookSlot,
}

impl MockRobotState {
    pub fn new(config: MockRobotConfig) -> Self {
        MockRobotState {
            servo_on: true,
            estop: false,
            mode: ControllerMode::Auto,
            fault_code: 0,
            commanded_deg: None,
            resting_deg: config.initial_joints_deg.clone(),
            motion: None,
            rng: StdRng::seed_from_u64(config.seed),
            script: FaultScript::default(),
            counters: MockCounters::default(),
            received_moves: Vec::new(),
            hook: HookSlot::default(),
            config,
        }
    }

    pub fn config(&self) -> &MockRobotConfig {
        &self.config
    }

    pub fn axis_count(&self) -> usize {
        self.config.initial_joints_deg.len()
    }

    /// The true joint positions at `now`, degrees: what the mechanism really does, settling
    /// error and all (the mock sensor renders from these).
    pub fn actual_joints_deg_at(&self, now: Instant) -> Vec<f64> {
        match &self.motion {
            Some(m) => m.position_at(now, self.config.hunt_amplitude_deg),
            None => self.resting_deg.clone(),
        }
    }

    /// Whether the controller reports motion at `now` (after [`Self::advance`]).
    pub fn in_motion(&self) -> bool {
        self.motion.is_some()
    }

    /// Applies what happened up to `now`: scripted e-stops and finished moves.
    pub fn advance(&mut self, now: Instant) {
        let Some(motion) = &self.motion else { return };
        if let Some(at) = motion.estop_at.filter(|&at| at <= now) {
            self.resting_deg = motion.position_at(at, self.config.hunt_amplitude_deg);
            self.motion = None;
            self.estop = true;
            self.servo_on = false;
        } else if now >= motion.end() && !motion.never_settles {
            self.resting_deg = motion.to_deg.clone();
            self.motion = None;
        }
    }

    /// Freezes any motion where it is.
    pub fn halt(&mut self, now: Instant) {
        self.advance(now);
        if self.motion.is_some() {
            self.resting_deg = self.actual_joints_deg_at(now);
            self.motion = None;
        }
    }

    /// The arm stands at `joints_deg` now, whatever it did before: a shadow arm mirroring a
    /// robot this process does not drive (`mock::follow`) takes each reading this way.
    pub fn place_at(&mut self, joints_deg: &[f64]) {
        self.motion = None;
        self.resting_deg = joints_deg.to_vec();
    }

    /// Makes the robot start hunting where it is now and stay "in motion" until stopped (a
    /// servo loop that lost its tuning after the move had arrived).
    pub fn start_hunting(&mut self, now: Instant) {
        self.advance(now);
        let here = self.actual_joints_deg_at(now);
        self.motion = Some(Motion {
            from_deg: here.clone(),
            to_deg: here,
            start: now,
            duration: Duration::ZERO,
            estop_at: None,
            never_settles: true,
        });
    }

    /// Records a `MOVE` as received (called for every one, executed or not).
    pub fn record_move(&mut self, speed_pct: f64, joints_deg: &[f64], now: Instant) {
        self.counters.moves_received += 1;
        if self.received_moves.len() >= MAX_RECORDED_MOVES {
            self.received_moves.remove(0);
        }
        self.received_moves.push(ReceivedMove {
            at: now,
            speed_pct,
            joints_deg: joints_deg.to_vec(),
        });
    }

    /// The controller state at `now` (advances first).
    pub fn state(&mut self, now: Instant) -> ControllerState {
        self.advance(now);
        ControllerState {
            servo_on: self.servo_on,
            estop: self.estop,
            mode: self.mode,
            fault_code: self.fault_code,
            in_motion: self.in_motion(),
        }
    }

    /// Executes one request as a robot-side program would.
    pub fn execute(&mut self, request: &Request, now: Instant) -> Reply {
        self.advance(now);
        match request {
            Request::Identify => Reply::Identity(Identity {
                protocol_version: PROTOCOL_VERSION,
                axis_count: self.axis_count(),
                controller_name: self.config.controller_name.clone(),
            }),
            Request::State => Reply::State(self.state(now)),
            Request::ReadJoints => Reply::Joints(self.actual_joints_deg_at(now)),
            Request::Stop => {
                self.counters.stops += 1;
                self.counters.last_stop_at = Some(now);
                self.halt(now);
                Reply::Ok
            }
            Request::MoveTo {
                speed_pct,
                joints_deg,
            } => {
                self.record_move(*speed_pct, joints_deg, now);
                self.start_move(*speed_pct, joints_deg, now)
            }
        }
    }

    fn start_move(&mut self, speed_pct: f64, target_deg: &[f64], now: Instant) -> Reply {
        if target_deg.len() != self.axis_count() {
            return Reply::error(
                ErrorCode::Axes,
                &format!(
                    "expected {} joints, got {}",
                    self.axis_count(),
                    target_deg.len()
                ),
            );
        }
        if !(speed_pct > 0.0 && speed_pct <= 100.0) {
            return Reply::error(ErrorCode::Range, "speed must be in (0, 100]");
        }
        let limits = self
            .config
            .joint_min_deg
            .iter()
            .zip(&self.config.joint_max_deg);
        if let Some(j) = target_deg
            .iter()
            .zip(limits)
            .position(|(v, (lo, hi))| !(v >= lo && v <= hi))
        {
            return Reply::error(ErrorCode::Range, &format!("joint {} outside limits", j + 1));
        }
        if self.estop {
            return Reply::error(ErrorCode::Estop, "emergency stop active");
        }
        if self.fault_code != 0 {
            return Reply::error(ErrorCode::Fault, &format!("fault {}", self.fault_code));
        }
        if !self.servo_on {
            return Reply::error(ErrorCode::Servo, "servo off");
        }
        if self.in_motion() {
            return Reply::error(ErrorCode::Busy, "move in progress");
        }
        let from_deg = self.actual_joints_deg_at(now);
        let error = self.config.settle_error_deg;
        let to_deg: Vec<f64> = target_deg
            .iter()
            .map(|t| t + error * (2.0 * self.rng.random::<f64>() - 1.0))
            .collect();
        let distance_deg = from_deg
            .iter()
            .zip(&to_deg)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let speed_deg_s = self.config.max_joint_speed_deg_s * speed_pct / 100.0;
        let duration = Duration::from_secs_f64((distance_deg / speed_deg_s).min(3600.0));
        self.motion = Some(Motion {
            from_deg,
            to_deg,
            start: now,
            duration,
            estop_at: self.script.estop_during_next_move.take().map(|d| now + d),
            never_settles: self.script.never_settle,
        });
        self.commanded_deg = Some(target_deg.to_vec());
        self.counters.moves_started += 1;
        Reply::Ok
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn move_req(speed_pct: f64, joints_deg: Vec<f64>) -> Request {
        Request::MoveTo {
            speed_pct,
            joints_deg,
        }
    }

    #[test]
    fn a_move_takes_distance_over_speed_and_ends_near_the_target() {
        let mut s = MockRobotState::new(MockRobotConfig::default());
        let t0 = Instant::now();
        let mut target = s.actual_joints_deg_at(t0);
        target[0] += 50.0; // 50 deg at 100 % of 250 deg/s = 200 ms
        assert_eq!(s.execute(&move_req(100.0, target.clone()), t0), Reply::Ok);
        let mid = s.actual_joints_deg_at(t0 + Duration::from_millis(100));
        assert!((mid[0] - 25.0).abs() < 0.1, "halfway at half time: {mid:?}");
        assert!(s.state(t0 + Duration::from_millis(150)).in_motion);
        assert!(!s.state(t0 + Duration::from_millis(201)).in_motion);
        let end = s.actual_joints_deg_at(t0 + Duration::from_millis(300));
        for (e, t) in end.iter().zip(&target) {
            assert!((e - t).abs() <= 0.002 + 1e-12);
        }
        assert_ne!(end, target, "a real robot never lands exactly");
    }

    #[test]
    fn refusals_carry_the_right_code() {
        let t0 = Instant::now();
        let mut s = MockRobotState::new(MockRobotConfig::default());
        let home = s.actual_joints_deg_at(t0);
        let code = |s: &mut MockRobotState, r: Request| match s.execute(&r, t0) {
            Reply::Error { code, .. } => code,
            other => panic!("expected ERR, got {other:?}"),
        };
        assert_eq!(code(&mut s, move_req(10.0, vec![0.0])), ErrorCode::Axes);
        assert_eq!(code(&mut s, move_req(0.0, home.clone())), ErrorCode::Range);
        let mut far = home.clone();
        far[1] = 500.0;
        assert_eq!(code(&mut s, move_req(10.0, far)), ErrorCode::Range);
        s.fault_code = 7;
        assert_eq!(code(&mut s, move_req(10.0, home.clone())), ErrorCode::Fault);
        s.fault_code = 0;
        s.servo_on = false;
        assert_eq!(code(&mut s, move_req(10.0, home.clone())), ErrorCode::Servo);
        s.estop = true;
        assert_eq!(code(&mut s, move_req(10.0, home)), ErrorCode::Estop);
        assert_eq!(s.counters.moves_received, 6);
        assert_eq!(s.counters.moves_started, 0);
    }

    #[test]
    fn scripted_estop_freezes_the_move_part_way() {
        let t0 = Instant::now();
        let mut s = MockRobotState::new(MockRobotConfig::default());
        s.script.estop_during_next_move = Some(Duration::from_millis(50));
        let mut target = s.actual_joints_deg_at(t0);
        target[0] += 50.0;
        s.execute(&move_req(100.0, target), t0);
        let st = s.state(t0 + Duration::from_millis(120));
        assert!(st.estop && !st.servo_on && !st.in_motion);
        let frozen = s.actual_joints_deg_at(t0 + Duration::from_millis(500));
        assert!(frozen[0] > 0.1 && frozen[0] < 25.0, "{frozen:?}");
        assert_eq!(s.script.estop_during_next_move, None, "one-shot");
    }

    #[test]
    fn a_never_settling_move_hunts_until_stopped() {
        let t0 = Instant::now();
        let mut s = MockRobotState::new(MockRobotConfig::default());
        s.script.never_settle = true;
        let mut target = s.actual_joints_deg_at(t0);
        target[0] += 5.0;
        s.execute(&move_req(100.0, target.clone()), t0);
        let later = t0 + Duration::from_secs(2);
        assert!(s.state(later).in_motion);
        let hunting = s.actual_joints_deg_at(later);
        assert!((hunting[0] - target[0]).abs() > 0.1, "{hunting:?}");
        s.execute(&Request::Stop, later);
        assert!(!s.state(later).in_motion);
    }
}
