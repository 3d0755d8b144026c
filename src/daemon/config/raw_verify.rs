//! `[verify]` as the configuration file has it: the test's figures (`core::verify`'s
//! [`VerifyOptions`]) and when the daemon runs the check on its own (`every`, `at`), which it
//! does only where unattended verification motion is allowed (`unattended`, off by default).

use crate::core::verify::VerifyOptions;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The `[verify]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawVerify {
    pub false_alarm_rate: f64,
    pub detection_probability: f64,
    pub max_translation_change_mm: f64,
    pub max_rotation_change_deg: f64,
    pub jig_fixed: bool,
    /// Run a scheduled check this often (`"8h"`, `"30min"`, `"90s"`, `"1d"`), from the
    /// daemon's start; absent: no periodic check.
    pub every: Option<String>,
    /// Run a scheduled check every day at this time, UTC (`"HH:MM"`); absent: none.
    pub at: Option<String>,
    /// A scheduled check may move the robot with nobody at the cell. `false` (the default):
    /// every scheduled check is skipped and logged, nothing moves.
    pub unattended: bool,
}

impl Default for RawVerify {
    fn default() -> Self {
        let o = VerifyOptions::default();
        RawVerify {
            false_alarm_rate: o.false_alarm_rate,
            detection_probability: o.detection_probability,
            max_translation_change_mm: o.max_translation_change_mm,
            max_rotation_change_deg: o.max_rotation_change_deg,
            jig_fixed: o.jig_fixed,
            every: None,
            at: None,
            unattended: false,
        }
    }
}

/// When the daemon verifies on its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VerifySchedule {
    pub every: Option<Duration>,
    /// Minutes after midnight UTC.
    pub at_utc_min: Option<u32>,
    /// Unattended verification motion allowed.
    pub unattended: bool,
}

impl VerifySchedule {
    /// Whether any check is scheduled.
    pub fn is_set(&self) -> bool {
        self.every.is_some() || self.at_utc_min.is_some()
    }

    /// How long from now until the next check: `since_last` is the time since the last
    /// scheduled check (or the daemon's start), `now_unix_s` the wall clock (for `at`).
    pub fn wait(&self, since_last: Duration, now_unix_s: f64) -> Option<Duration> {
        let periodic = self.every.map(|e| e.saturating_sub(since_last));
        let daily = self.at_utc_min.map(|m| {
            let day = 86_400.0;
            let target = f64::from(m) * 60.0;
            let now = now_unix_s.rem_euclid(day);
            let mut wait = target - now;
            if wait <= 0.0 {
                wait += day;
            }
            Duration::from_secs_f64(wait)
        });
        match (periodic, daily) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }
}

impl RawVerify {
    /// The test's figures.
    pub fn options(&self) -> VerifyOptions {
        VerifyOptions {
            false_alarm_rate: self.false_alarm_rate,
            detection_probability: self.detection_probability,
            max_translation_change_mm: self.max_translation_change_mm,
            max_rotation_change_deg: self.max_rotation_change_deg,
            jig_fixed: self.jig_fixed,
        }
    }

    /// The schedule, or the key that cannot work with why.
    pub fn schedule(&self) -> Result<VerifySchedule, (&'static str, String)> {
        let every = self
            .every
            .as_deref()
            .map(parse_interval)
            .transpose()
            .map_err(|m| ("every", m))?;
        let at_utc_min = self
            .at
            .as_deref()
            .map(parse_time_of_day)
            .transpose()
            .map_err(|m| ("at", m))?;
        Ok(VerifySchedule {
            every,
            at_utc_min,
            unattended: self.unattended,
        })
    }
}

/// The shortest period accepted: a check takes seconds to minutes of robot time.
pub const MIN_INTERVAL: Duration = Duration::from_secs(60);

/// `"8h"`, `"30min"`, `"90s"`, `"2d"`: a positive number and a unit (`s`, `min`, `h`, `d`),
/// at least [`MIN_INTERVAL`].
pub fn parse_interval(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{text}`: a number and a unit expected, e.g. \"8h\""))?;
    let seconds = match unit.trim() {
        "s" => 1.0,
        "min" | "m" => 60.0,
        "h" => 3600.0,
        "d" => 86_400.0,
        u => return Err(format!("`{text}`: unit `{u}` is not one of s, min, h, d")),
    };
    let s = value * seconds;
    if !(s.is_finite() && s >= MIN_INTERVAL.as_secs_f64() && s <= 366.0 * 86_400.0) {
        return Err(format!(
            "`{text}`: must be between {} s and 366 days",
            MIN_INTERVAL.as_secs()
        ));
    }
    Ok(Duration::from_secs_f64(s))
}

/// `"HH:MM"`, UTC, to minutes after midnight.
pub fn parse_time_of_day(text: &str) -> Result<u32, String> {
    let bad = || format!("`{text}`: a time of day \"HH:MM\" (UTC) expected");
    let (h, m) = text.trim().split_once(':').ok_or_else(bad)?;
    let (h, m): (u32, u32) = (h.parse().map_err(|_| bad())?, m.parse().map_err(|_| bad())?);
    if h > 23 || m > 59 {
        return Err(bad());
    }
    Ok(h * 60 + m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intervals_and_times_of_day_parse_or_say_why_not() {
        assert_eq!(parse_interval("8h"), Ok(Duration::from_secs(8 * 3600)));
        assert_eq!(parse_interval("30min"), Ok(Duration::from_secs(1800)));
        assert_eq!(parse_interval("1.5d"), Ok(Duration::from_secs(129_600)));
        assert!(parse_interval("5s").unwrap_err().contains("between 60 s"));
        assert!(parse_interval("8 weeks").unwrap_err().contains("unit"));
        assert!(parse_interval("h").is_err());
        assert!(parse_interval("").is_err());
        assert_eq!(parse_time_of_day("06:30"), Ok(390));
        assert!(parse_time_of_day("24:00").is_err());
        assert!(parse_time_of_day("6h").is_err());
    }

    #[test]
    fn the_wait_is_the_nearer_of_the_period_and_the_time_of_day() {
        let s = VerifySchedule {
            every: Some(Duration::from_secs(8 * 3600)),
            at_utc_min: Some(6 * 60),
            unattended: false,
        };
        // 05:00 UTC, 1 h after the last check: the daily check at 06:00 comes first.
        let five = 5.0 * 3600.0;
        assert_eq!(
            s.wait(Duration::from_secs(3600), five),
            Some(Duration::from_secs(3600))
        );
        // 07:00 UTC, 7.5 h after the last: the period ends in 30 min.
        assert_eq!(
            s.wait(Duration::from_secs(27_000), 7.0 * 3600.0),
            Some(Duration::from_secs(1800))
        );
        // Past the period: due now.
        assert_eq!(
            s.wait(Duration::from_secs(9 * 3600), 7.0 * 3600.0),
            Some(Duration::ZERO)
        );
        assert_eq!(VerifySchedule::default().wait(Duration::ZERO, 0.0), None);
    }
}
