//! Mock Universal Robots controller: the other end of `protocol/ur.md`. An RTDE server and a
//! secondary-interface script sink over TCP, both driving the same simulated arm as the line
//! protocol's mock ([`MockRobot`]), so the mock sensor sees what this controller does.
//!
//! What is modelled, with its source:
//! - RTDE handshake and stream as UR's controller serves them (`UniversalRobots/
//!   RTDE_Python_Client_Library:rtde/rtde.py`, `rtde/serialize.py`): setup replies carry the
//!   *types* of the requested variables, `NOT_FOUND` for a variable it does not serve (the
//!   fake server in `Universal_Robots_Client_Library:tests/fake_rtde_server.cpp` echoes the
//!   names instead; the real controller answers types, which is what `serialize.py`
//!   `DataConfig.unpack_recipe` reads); data packages start with the recipe id; only protocol
//!   version 2 is accepted; `START` before a recipe is refused.
//! - The secondary interface executes a program as soon as it is complete, a new program
//!   replacing the running one, and acknowledges nothing; a program without its final newline
//!   is not run (`Universal_Robots_Client_Library:src/primary/primary_client.cpp`
//!   `sendScript`). Only `movej`/`stopj` are understood ([`script`]); anything else is logged
//!   and refused.
//! - Remote control off (e-Series in local control): programs from the network are ignored
//!   (`devices.md` 1.4, background; PolyScope shows a message, nothing reaches the client).
//! - Safety: a protective stop or an e-stop halts the arm and stops the program; a program sent
//!   during one is refused. This mock stops the program on a protective stop; a real
//!   controller may leave it paused until the operator acts on the pendant.
//!
//! Not modelled: the state packages the secondary interface streams back (the client never
//! reads them), the primary interface, the dashboard server, RTDE inputs (setup inputs is
//! answered with `NOT_FOUND` for every variable), protocol version 1.

mod rtde_server;
pub mod script;
mod script_sink;

pub use rtde_server::{MockUrServer, MockUrThread};

use super::robot::MockRobot;
use crate::devices::robot::ur::rtde::UrcontrolVersion;
use crate::devices::robot::ur::state::*;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::time::Instant;

/// How the mock UR controller is built.
#[derive(Debug, Clone, PartialEq)]
pub struct MockUrConfig {
    /// What `GET_URCONTROL_VERSION` answers (an e-Series 5.15 by default).
    pub version: UrcontrolVersion,
    /// Highest output rate served, Hz (500 e-Series, 125 CB3).
    pub max_frequency_hz: f64,
    /// A program shows as running at least this long (a real controller needs some ms to
    /// start and end one, so a client polling at 125 Hz sees it).
    pub min_program_duration: Duration,
}

impl Default for MockUrConfig {
    fn default() -> Self {
        MockUrConfig {
            version: UrcontrolVersion {
                major: 5,
                minor: 15,
                bugfix: 0,
                build: 0,
            },
            max_frequency_hz: 500.0,
            min_program_duration: Duration::from_millis(30),
        }
    }
}

/// UR-specific faults (e-stop, fault codes, silence, refused and dropped links are the shared
/// [`MockRobot`]'s: `with_state(|s| s.estop = true)`, `faults(|f| f.silent = true)`,
/// `drop_links()`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UrFaults {
    /// Safety mode PROTECTIVE_STOP: the arm halts, programs are refused.
    pub protective_stop: bool,
    /// e-Series local control: programs from the network are ignored.
    pub remote_control_off: bool,
}

/// What the mock saw.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UrCounters {
    pub rtde_connections: u64,
    pub script_connections: u64,
    /// Complete programs received on the secondary interface.
    pub programs_received: u64,
    pub programs_refused: u64,
    pub data_packages_sent: u64,
    /// Why the last program was refused.
    pub last_refusal: Option<String>,
}

#[derive(Debug, Clone)]
struct RunningProgram {
    started: Instant,
}

#[derive(Debug)]
struct UrSide {
    config: MockUrConfig,
    faults: UrFaults,
    counters: UrCounters,
    program: Option<RunningProgram>,
    /// The controller's clock starts here (`timestamp`).
    booted: Instant,
}

/// Shared handle to the mock UR controller (cheap to clone).
#[derive(Clone)]
pub struct MockUr {
    robot: MockRobot,
    side: Arc<Mutex<UrSide>>,
}

/// Step of the finite difference behind `actual_qd`.
const VELOCITY_STEP: Duration = Duration::from_millis(2);

impl MockUr {
    pub fn new(robot: MockRobot, config: MockUrConfig) -> Self {
        MockUr {
            robot,
            side: Arc::new(Mutex::new(UrSide {
                config,
                faults: UrFaults::default(),
                counters: UrCounters::default(),
                program: None,
                booted: Instant::now(),
            })),
        }
    }

    fn lock(&self) -> MutexGuard<'_, UrSide> {
        self.side.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn robot(&self) -> &MockRobot {
        &self.robot
    }

    pub fn config(&self) -> MockUrConfig {
        self.lock().config.clone()
    }

    /// Changes the UR-specific faults; a protective stop halts the arm at once.
    pub fn faults(&self, f: impl FnOnce(&mut UrFaults)) {
        let mut side = self.lock();
        f(&mut side.faults);
        if side.faults.protective_stop {
            side.program = None;
            drop(side);
            self.robot.with_state(|s| s.halt(Instant::now()));
        }
    }

    pub fn counters(&self) -> UrCounters {
        self.lock().counters.clone()
    }

    /// The state a data package reports now.
    pub fn snapshot(&self) -> UrState {
        let now = Instant::now();
        let mut side = self.lock();
        let protective = side.faults.protective_stop;
        let (q_deg, q_prev_deg, commanded_deg, moving, estop, servo_on, fault_code) =
            self.robot.with_state(|s| {
                if (s.estop || protective) && s.in_motion() {
                    // A safety stop halts the arm wherever it is.
                    s.halt(now);
                }
                let q = s.actual_joints_deg_at(now);
                let prev = s.actual_joints_deg_at(now.checked_sub(VELOCITY_STEP).unwrap_or(now));
                (
                    q.clone(),
                    prev,
                    s.commanded_deg.clone().unwrap_or(q),
                    s.in_motion(),
                    s.estop,
                    s.servo_on,
                    s.fault_code,
                )
            });
        let min_duration = side.config.min_program_duration;
        if estop || protective {
            side.program = None;
        }
        if let Some(p) = &side.program {
            if !moving && now >= p.started + min_duration {
                side.program = None;
            }
        }
        let running = side.program.is_some();
        let safety_mode = if estop {
            SAFETY_ROBOT_EMERGENCY_STOP
        } else if protective {
            SAFETY_PROTECTIVE_STOP
        } else if fault_code != 0 {
            SAFETY_FAULT
        } else {
            SAFETY_NORMAL
        };
        let robot_mode = if estop {
            ROBOT_MODE_POWER_OFF
        } else if servo_on {
            ROBOT_MODE_RUNNING
        } else {
            ROBOT_MODE_IDLE
        };
        let rad6 = |deg: &[f64]| -> [f64; 6] {
            std::array::from_fn(|i| deg.get(i).copied().unwrap_or(0.0).to_radians())
        };
        let dt = VELOCITY_STEP.as_secs_f64();
        let qd_deg: Vec<f64> = q_deg
            .iter()
            .zip(&q_prev_deg)
            .map(|(a, b)| (a - b) / dt)
            .collect();
        let mut bits = 0;
        if servo_on && !estop {
            bits |= STATUS_BIT_POWER_ON;
        }
        if running {
            bits |= STATUS_BIT_PROGRAM_RUNNING;
        }
        UrState {
            timestamp_s: (now - side.booted).as_secs_f64(),
            actual_q_rad: rad6(&q_deg),
            actual_qd_rad_s: rad6(&qd_deg),
            target_q_rad: rad6(&commanded_deg),
            robot_mode,
            safety_mode,
            runtime_state: if running {
                RUNTIME_PLAYING
            } else {
                RUNTIME_STOPPED
            },
            robot_status_bits: bits,
        }
    }

    /// Runs one complete program from the secondary interface, as the controller would.
    fn run_program(&self, text: &[u8]) {
        let now = Instant::now();
        let mut side = self.lock();
        side.counters.programs_received += 1;
        let refuse = |side: &mut UrSide, why: String| {
            tracing::info!("mock UR: program refused: {why}");
            side.counters.programs_refused += 1;
            side.counters.last_refusal = Some(why);
        };
        if side.faults.remote_control_off {
            return refuse(
                &mut side,
                "remote control is off: programs from the network are ignored".into(),
            );
        }
        let program = match script::parse_program(text) {
            Ok(p) => p,
            Err(e) => return refuse(&mut side, e.to_string()),
        };
        if side.faults.protective_stop {
            return refuse(&mut side, "protective stop".into());
        }
        let outcome = self.robot.with_state(|s| {
            use crate::devices::robot::message::{Reply, Request};
            if s.estop {
                return Err("emergency stop".to_string());
            }
            if s.fault_code != 0 || !s.servo_on {
                return Err("the arm is not running".to_string());
            }
            // A new program replaces the one running.
            s.halt(now);
            match &program.statement {
                script::Statement::StopJ { .. } => {
                    s.execute(&Request::Stop, now);
                    Ok(())
                }
                script::Statement::MoveJ { q_rad, v_rad_s, .. } => {
                    let max = s.config().max_joint_speed_deg_s;
                    let speed_pct = (v_rad_s.to_degrees() / max * 100.0).clamp(1e-6, 100.0);
                    let joints_deg = q_rad.iter().map(|q| q.to_degrees()).collect();
                    match s.execute(
                        &Request::MoveTo {
                            speed_pct,
                            joints_deg,
                        },
                        now,
                    ) {
                        Reply::Ok => Ok(()),
                        other => Err(format!("runtime error: {other:?}")),
                    }
                }
            }
        });
        match outcome {
            Ok(()) => side.program = Some(RunningProgram { started: now }),
            Err(why) => refuse(&mut side, why),
        }
    }
}
