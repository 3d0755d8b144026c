//! Following a robot this process does not drive (`scpcal mock-cell --sensor-only --follow`):
//! the joints of a real controller, or of a vendor's offline simulator (URSim, RobotStudio's
//! virtual controller, Roboguide, which run the same server programs), read through the
//! daemon's own robot wire, so that the mock sensor renders the simulated jig where that arm
//! is and a whole campaign runs against the controller with no sensor.
//!
//! Read-only, by construction: [`FollowedArm`] owns its guarded link ([`AnyRobot`], the same
//! wire and guard the daemon builds from the same `[links.robot]` section) inside one task that
//! only ever calls [`AnyRobot::read_joints`]. Nothing here calls `move_to`, `wait_settled` or
//! `stop`, the only paths on which the guard writes a MOVE or a STOP, and the type offers no
//! way to reach the link from outside. (`tests/it/mock_follow.rs` watches the robot side of the
//! wire to prove it.)
//!
//! Each reading is mirrored onto a shadow arm (a [`MockRobot`] that no server exposes), which
//! is what the cell's sensor renders from; [`FollowedArm::gate`] lets the sensor wait, per
//! trigger, for a reading taken after the trigger arrived.
//!
//! The controller must accept this second client beside the daemon: RTDE serves several (UR),
//! the line protocol's mock and program accept several connections; a server that takes one
//! client per socket (the abb_driver and fanuc_driver state servers) cannot be followed while
//! the daemon is connected to it.

use super::robot::MockRobot;
use super::sensor::RenderGate;
use crate::devices::robot::{AnyRobot, MotionLimits, RobotLinkConfig, SetupError};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::Instant;

/// The pause between readings for a polled protocol (a streamed one waits for its next state
/// message inside the read, and this is added to it).
pub const FOLLOW_PERIOD: Duration = Duration::from_millis(5);
/// After a failed reading, the next attempt waits this long (the guard's own backoff runs
/// inside each attempt).
const RETRY_PAUSE: Duration = Duration::from_millis(200);
/// How long a trigger waits for a fresh reading before the sensor renders the latest one.
pub const GATE_PATIENCE: Duration = Duration::from_secs(1);

/// What the follower knows: the latest joints and when the reading that gave them started.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Followed {
    /// When the latest successful reading was asked for; `None` before the first.
    pub asked_at: Option<Instant>,
    /// Degrees, one per axis.
    pub joints_deg: Vec<f64>,
    /// Successful readings so far.
    pub readings: u64,
    /// The last failure, cleared by the next reading.
    pub last_error: Option<String>,
}

/// A robot followed read-only; see the module doc. Stops reading when dropped.
pub struct FollowedArm {
    followed: watch::Receiver<Followed>,
    task: JoinHandle<()>,
}

impl FollowedArm {
    /// Starts reading the robot `link` names (`axes` joints) and mirroring each reading onto
    /// `shadow`. The link is built as the daemon builds it; it connects on the first reading.
    pub fn start(
        link: &RobotLinkConfig,
        axes: usize,
        shadow: MockRobot,
    ) -> Result<FollowedArm, SetupError> {
        // Limits the guard needs to exist; nothing is ever checked against them here, since
        // nothing is ever moved.
        let limits = MotionLimits {
            joint_min_deg: vec![-360.0; axes],
            joint_max_deg: vec![360.0; axes],
            max_speed_pct: 100.0,
        };
        let robot = AnyRobot::from_config(link, limits)?;
        let (tx, followed) = watch::channel(Followed::default());
        let task = tokio::spawn(read_forever(robot, shadow, tx));
        Ok(FollowedArm { followed, task })
    }

    /// What the follower knows now.
    pub fn latest(&self) -> Followed {
        self.followed.borrow().clone()
    }

    /// Waits until a reading asked for at or after `after` has arrived, at most `patience`;
    /// `false` when none came in time.
    pub async fn reading_after(&self, after: Instant, patience: Duration) -> bool {
        wait_reading_after(self.followed.clone(), after, patience).await
    }

    /// A render gate for the mock sensor: each trigger waits for a reading taken after it
    /// arrived, at most [`GATE_PATIENCE`] (then the latest reading is rendered).
    pub fn gate(&self) -> RenderGate {
        let followed = self.followed.clone();
        Arc::new(move || {
            let followed = followed.clone();
            let asked = Instant::now();
            Box::pin(async move {
                if !wait_reading_after(followed, asked, GATE_PATIENCE).await {
                    tracing::warn!(
                        "mock sensor: no fresh joint reading within {GATE_PATIENCE:?}; rendering the latest"
                    );
                }
            })
        })
    }
}

impl Drop for FollowedArm {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn wait_reading_after(
    mut followed: watch::Receiver<Followed>,
    after: Instant,
    patience: Duration,
) -> bool {
    let fresh = followed.wait_for(|f| f.asked_at.is_some_and(|at| at >= after));
    matches!(tokio::time::timeout(patience, fresh).await, Ok(Ok(_)))
}

/// The follower's one task: read, mirror, publish, forever. Only `read_joints` is called.
async fn read_forever(mut robot: AnyRobot, shadow: MockRobot, tx: watch::Sender<Followed>) {
    loop {
        let asked_at = Instant::now();
        match robot.read_joints().await {
            Ok(joints_deg) => {
                shadow.with_state(|s| s.place_at(&joints_deg));
                tx.send_modify(|f| {
                    f.asked_at = Some(asked_at);
                    f.joints_deg = joints_deg;
                    f.readings += 1;
                    f.last_error = None;
                });
                tokio::time::sleep(FOLLOW_PERIOD).await;
            }
            Err(e) => {
                let message = e.to_string();
                tracing::warn!(endpoint = %robot.endpoint(), "following the robot: {message}");
                tx.send_modify(|f| f.last_error = Some(message));
                tokio::time::sleep(RETRY_PAUSE).await;
            }
        }
    }
}
