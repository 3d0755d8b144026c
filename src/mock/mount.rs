//! The sensor's mounting on the flange in the mock cell, which a test or the demo can knock:
//! an offset added to the TRUE `t_flange_sensor`'s six numbers (`trans-rz-ry-rx`,
//! `T = Trans(x, y, z) · Rz(rz) · Ry(ry) · Rx(rx)`; mm and degrees at the control port), and a
//! creep rate per hour added on top from the moment it is set (a bracket warming up). The
//! jig and the robot stay where they are: only what the sensor sees changes, as when a real
//! sensor is bumped. Not a quirk of any device: the cell's world, which the control port
//! (`protocol/mock-cell.md`) changes.

use crate::core::pose::{Pose6, PoseParams};
use std::sync::Mutex;
// tokio's clock: the wall clock, or a test's paused one (a creep over paused hours).
use tokio::time::Instant;

/// Offset and creep of the true sensor mounting.
#[derive(Debug)]
pub struct SensorMount {
    state: Mutex<MountState>,
}

#[derive(Debug, Clone, Copy)]
struct MountState {
    /// Core units (mm, radians), added to the true SCP's parameters.
    offset: [f64; 6],
    /// Per second, core units.
    creep_per_s: [f64; 6],
    creep_since: Instant,
}

impl Default for SensorMount {
    fn default() -> Self {
        SensorMount {
            state: Mutex::new(MountState {
                offset: [0.0; 6],
                creep_per_s: [0.0; 6],
                creep_since: Instant::now(),
            }),
        }
    }
}

/// mm and degrees (a [`Pose6`]'s components) to core units.
fn core_units(edge: &Pose6) -> [f64; 6] {
    std::array::from_fn(|i| {
        let v = edge.component(i);
        if i >= 3 {
            v.to_radians()
        } else {
            v
        }
    })
}

impl SensorMount {
    fn with<T>(&self, f: impl FnOnce(&mut MountState) -> T) -> T {
        // A poisoned lock only means a panic elsewhere mid-update of plain numbers.
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut s)
    }

    /// Moves the sensor by `offset` (mm, degrees), on top of any earlier bump.
    pub fn bump(&self, offset: &Pose6) {
        let d = core_units(offset);
        self.with(|s| {
            for (v, d) in s.offset.iter_mut().zip(d) {
                *v += d;
            }
        });
    }

    /// Lets the sensor creep at `per_hour` (mm/h, deg/h) from now; the creep so far is kept
    /// as an offset. All zeros stops it.
    pub fn creep(&self, per_hour: &Pose6) {
        let rate = core_units(per_hour).map(|v| v / 3600.0);
        self.with(|s| {
            let t = s.creep_since.elapsed().as_secs_f64();
            for i in 0..6 {
                s.offset[i] += s.creep_per_s[i] * t;
            }
            s.creep_per_s = rate;
            s.creep_since = Instant::now();
        });
    }

    /// The offset now, core units.
    pub fn offset_now(&self) -> [f64; 6] {
        self.with(|s| {
            let t = s.creep_since.elapsed().as_secs_f64();
            std::array::from_fn(|i| s.offset[i] + s.creep_per_s[i] * t)
        })
    }

    /// The true `t_flange_sensor` now, given the world's.
    pub fn t_flange_sensor(&self, world: &PoseParams) -> PoseParams {
        let d = self.offset_now();
        PoseParams(std::array::from_fn(|i| world.0[i] + d[i]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::verify::pose6;

    #[test]
    fn bumps_add_up_and_creep_is_kept_when_its_rate_changes() {
        let m = SensorMount::default();
        let world = PoseParams([1.0, 2.0, 3.0, 0.0, 0.0, 0.0]);
        assert_eq!(m.t_flange_sensor(&world), world);
        let bump = Pose6 {
            x: 0.5,
            y: 0.0,
            z: 0.0,
            rx: 0.0,
            ry: 0.0,
            rz: 0.1,
        };
        m.bump(&bump);
        m.bump(&bump);
        let now = m.t_flange_sensor(&world);
        assert!((now.0[0] - 2.0).abs() < 1e-12);
        assert!((now.0[5] - 0.2f64.to_radians()).abs() < 1e-12);
        // A creep of 3600 mm/h is 1 mm/s: after setting it, the offset grows.
        m.creep(&pose6([3600.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        let before = m.offset_now()[0];
        // Waits on the state: the offset grows as time passes.
        let after = loop {
            let now = m.offset_now()[0];
            if now > before {
                break now;
            }
            std::thread::yield_now();
        };
        m.creep(&pose6([0.0; 6]));
        let stopped = m.offset_now()[0];
        assert!(stopped >= after);
        assert_eq!(m.offset_now()[0], stopped, "no creep after a zero rate");
    }
}
