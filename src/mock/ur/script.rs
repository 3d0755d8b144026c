//! The mock's URScript reader: only the two programs `scpcal` sends, `movej` and `stopj`,
//! either wrapped in `def NAME(): ... end` or as one bare line. Anything else is refused with
//! a reason (a real controller would run it; this mock does not pretend to).
//!
//! A program is complete only once its last line ends in a newline: the controller's runtime
//! does not execute a script without one
//! (`UniversalRobots/Universal_Robots_Client_Library:src/primary/primary_client.cpp`
//! `PrimaryClient::sendScript`).

use thiserror::Error;

/// Longest program accepted, bytes.
pub const MAX_PROGRAM_LEN: usize = 16 * 1024;

/// One statement the mock understands.
#[derive(Debug, Clone, PartialEq)]
pub enum Statement {
    /// `movej([q1..q6], a=A, v=V)`: radians, rad/s^2, rad/s.
    MoveJ {
        q_rad: Vec<f64>,
        a_rad_s2: f64,
        v_rad_s: f64,
    },
    /// `stopj(A)`.
    StopJ { a_rad_s2: f64 },
}

/// A parsed program.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The `def` name; `None` for a bare line.
    pub name: Option<String>,
    pub statement: Statement,
}

#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ScriptError {
    #[error("program of {0} bytes is longer than {MAX_PROGRAM_LEN}")]
    TooLong(usize),
    #[error("program is not UTF-8")]
    NotUtf8,
    #[error("`def` line `{0}` is not `def name():`")]
    BadDef(String),
    #[error("a `def` program must hold exactly one statement and end with `end`")]
    BadBody,
    #[error("statement `{0}` is not a movej or stopj this mock understands")]
    Unsupported(String),
    #[error("`{0}` is not a finite number")]
    BadNumber(String),
    #[error("movej needs 6 joint values, got {0}")]
    JointCount(usize),
}

/// Splits the front of `buffer` into one complete program, if it holds one: a `def` program
/// up to its `end` line, or one bare line. Returns the program's text and the bytes it used.
pub fn take_program(buffer: &[u8]) -> Option<(Vec<u8>, usize)> {
    let mut start = 0;
    let first_line_end = buffer.iter().position(|&b| b == b'\n')?;
    let first = trim_ascii(&buffer[..first_line_end]);
    if !first.starts_with(b"def ") {
        return Some((buffer[..=first_line_end].to_vec(), first_line_end + 1));
    }
    start += first_line_end + 1;
    loop {
        let rel = buffer[start..].iter().position(|&b| b == b'\n')?;
        let line = trim_ascii(&buffer[start..start + rel]);
        start += rel + 1;
        if line == b"end" {
            return Some((buffer[..start].to_vec(), start));
        }
    }
}

fn trim_ascii(bytes: &[u8]) -> &[u8] {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    let end = bytes
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(start, |e| e + 1);
    &bytes[start..end]
}

/// Parses one complete program (as [`take_program`] cut it).
pub fn parse_program(bytes: &[u8]) -> Result<Program, ScriptError> {
    if bytes.len() > MAX_PROGRAM_LEN {
        return Err(ScriptError::TooLong(bytes.len()));
    }
    let text = std::str::from_utf8(bytes).map_err(|_| ScriptError::NotUtf8)?;
    let lines: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    match lines.as_slice() {
        [def, body, "end"] if def.starts_with("def ") => {
            let name = def
                .strip_prefix("def ")
                .and_then(|rest| rest.trim().strip_suffix("():"))
                .filter(|n| {
                    !n.is_empty() && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                })
                .ok_or_else(|| ScriptError::BadDef(clip(def)))?;
            Ok(Program {
                name: Some(name.to_string()),
                statement: parse_statement(body)?,
            })
        }
        [def, ..] if def.starts_with("def ") => Err(ScriptError::BadBody),
        [line] => Ok(Program {
            name: None,
            statement: parse_statement(line)?,
        }),
        _ => Err(ScriptError::BadBody),
    }
}

fn clip(s: &str) -> String {
    s.chars().take(60).collect()
}

fn number(s: &str) -> Result<f64, ScriptError> {
    let s = s.trim();
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && s.len() <= 32 => Ok(v),
        _ => Err(ScriptError::BadNumber(clip(s))),
    }
}

fn parse_statement(line: &str) -> Result<Statement, ScriptError> {
    let unsupported = || ScriptError::Unsupported(clip(line));
    if let Some(args) = line
        .strip_prefix("stopj(")
        .and_then(|r| r.strip_suffix(')'))
    {
        return Ok(Statement::StopJ {
            a_rad_s2: number(args)?,
        });
    }
    let args = line
        .strip_prefix("movej(")
        .and_then(|r| r.strip_suffix(')'))
        .ok_or_else(unsupported)?;
    let (q, rest) = args
        .trim_start()
        .strip_prefix('[')
        .and_then(|r| r.split_once(']'))
        .ok_or_else(unsupported)?;
    let q_rad = q.split(',').map(number).collect::<Result<Vec<_>, _>>()?;
    if q_rad.len() != 6 {
        return Err(ScriptError::JointCount(q_rad.len()));
    }
    let (mut a, mut v) = (None, None);
    let rest = rest
        .trim_start()
        .strip_prefix(',')
        .ok_or_else(unsupported)?;
    for part in rest.split(',') {
        let (key, value) = part.split_once('=').ok_or_else(unsupported)?;
        match key.trim() {
            "a" if a.is_none() => a = Some(number(value)?),
            "v" if v.is_none() => v = Some(number(value)?),
            _ => return Err(unsupported()),
        }
    }
    match (a, v) {
        (Some(a_rad_s2), Some(v_rad_s)) => Ok(Statement::MoveJ {
            q_rad,
            a_rad_s2,
            v_rad_s,
        }),
        _ => Err(unsupported()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::devices::robot::ur::script::{move_program, stop_program, JointMove};

    #[test]
    fn what_the_client_sends_is_what_the_mock_reads() {
        let m = JointMove {
            q_rad: vec![0.1, -1.2, 1.3, 0.0, 0.5, -3.0],
            v_rad_s: 0.3,
            a_rad_s2: 0.14,
        };
        let text = move_program(&m);
        let (program, used) = take_program(text.as_bytes()).unwrap();
        assert_eq!(used, text.len());
        let parsed = parse_program(&program).unwrap();
        assert_eq!(parsed.name.as_deref(), Some("scpcal_move"));
        assert_eq!(
            parsed.statement,
            Statement::MoveJ {
                q_rad: m.q_rad.clone(),
                a_rad_s2: 0.14,
                v_rad_s: 0.3
            }
        );
        let stop = stop_program(1.4);
        let parsed = parse_program(take_program(stop.as_bytes()).unwrap().0.as_slice()).unwrap();
        assert_eq!(parsed.statement, Statement::StopJ { a_rad_s2: 1.4 });
    }

    #[test]
    fn incomplete_and_foreign_programs() {
        assert_eq!(
            take_program(b"def p():\n  stopj(1)\nend"),
            None,
            "no final newline"
        );
        assert_eq!(take_program(b"stopj(2)"), None);
        assert!(take_program(b"stopj(2)\nmore").is_some());
        for bad in [
            "set_digital_out(0, True)\n",
            "movej([1,2,3], a=1, v=1)\n",
            "movej([1,2,3,4,5,6], a=1)\n",
            "movej([1,2,3,4,5,6], a=nan, v=1)\n",
            "def p():\n  stopj(1)\n  stopj(1)\nend\n",
            "def p q():\n  stopj(1)\nend\n",
        ] {
            assert!(parse_program(bad.as_bytes()).is_err(), "{bad}");
        }
    }
}
