//! The URScript programs this link sends to the secondary interface: one named program per
//! move (`movej`), one to stop (`stopj`).
//!
//! Why whole `def ... end` programs: the controller runs what arrives on the secondary
//! interface as a new program that replaces (aborts) the one running, so the name says in the
//! controller's log whose program it was. A program must end with a newline or the runtime does
//! not execute it (`Universal_Robots_Client_Library:src/primary/primary_client.cpp`
//! `PrimaryClient::sendScript`).

use std::fmt::Write as _;

/// The move program's name.
pub const MOVE_PROGRAM: &str = "scpcal_move";
/// The stop program's name.
pub const STOP_PROGRAM: &str = "scpcal_stop";
/// Decimals of a joint value in radians: 1e-8 rad is 6e-7 deg, far below any tolerance.
pub const JOINT_DECIMALS: usize = 8;
/// Decimals of a speed (rad/s) or an acceleration (rad/s^2).
pub const RATE_DECIMALS: usize = 6;

/// A joint move as `movej` takes it: radians, rad/s, rad/s^2.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMove {
    pub q_rad: Vec<f64>,
    pub v_rad_s: f64,
    pub a_rad_s2: f64,
}

/// `value` rounded as the program text writes it.
pub fn as_written(value: f64, decimals: usize) -> f64 {
    format!("{value:.decimals$}").parse().unwrap_or(value)
}

impl JointMove {
    /// The move as the controller will read it from the program text.
    pub fn as_written(&self) -> JointMove {
        JointMove {
            q_rad: self
                .q_rad
                .iter()
                .map(|q| as_written(*q, JOINT_DECIMALS))
                .collect(),
            v_rad_s: as_written(self.v_rad_s, RATE_DECIMALS),
            a_rad_s2: as_written(self.a_rad_s2, RATE_DECIMALS),
        }
    }
}

/// `def scpcal_move():\n  movej([q1, ..., q6], a=A, v=V)\nend\n`.
pub fn move_program(m: &JointMove) -> String {
    let mut q = String::new();
    for (i, v) in m.q_rad.iter().enumerate() {
        if i > 0 {
            q.push_str(", ");
        }
        let _ = write!(q, "{v:.JOINT_DECIMALS$}");
    }
    format!(
        "def {MOVE_PROGRAM}():\n  movej([{q}], a={:.RATE_DECIMALS$}, v={:.RATE_DECIMALS$})\nend\n",
        m.a_rad_s2, m.v_rad_s
    )
}

/// `def scpcal_stop():\n  stopj(A)\nend\n`: replaces the running program and decelerates the
/// joints at `a_rad_s2`.
pub fn stop_program(a_rad_s2: f64) -> String {
    format!("def {STOP_PROGRAM}():\n  stopj({a_rad_s2:.RATE_DECIMALS$})\nend\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn programs_are_byte_exact() {
        let m = JointMove {
            q_rad: vec![0.0, -FRAC_PI_2, 1.0, 0.0, 0.5, -PI],
            v_rad_s: 0.314159,
            a_rad_s2: 0.1396263,
        };
        assert_eq!(
            move_program(&m),
            "def scpcal_move():\n  movej([0.00000000, -1.57079633, 1.00000000, 0.00000000, 0.50000000, -3.14159265], a=0.139626, v=0.314159)\nend\n"
        );
        assert_eq!(
            stop_program(1.4),
            "def scpcal_stop():\n  stopj(1.400000)\nend\n"
        );
        assert_eq!(format!("{:.9}", m.as_written().q_rad[1]), "-1.570796330");
    }
}
