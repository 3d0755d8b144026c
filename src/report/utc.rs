//! Dates for people: a Unix time as UTC ISO 8601 (`2026-12-18T12:42:13Z`), without a
//! calendar crate (the civil-from-days algorithm of H. Hinnant, "chrono-Compatible Low-Level
//! Date Algorithms").

/// `seconds` since 1970-01-01T00:00:00Z as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn iso8601(seconds: u64) -> String {
    let days = (seconds / 86_400) as i64;
    let rest = seconds % 86_400;
    let (year, month, day) = civil_from_days(days);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    )
}

/// Year, month (1-12), day (1-31) of `days` since 1970-01-01.
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_dates() {
        assert_eq!(iso8601(0), "1970-01-01T00:00:00Z");
        // `date -u -d @1714644000 +%FT%TZ`
        assert_eq!(iso8601(1_714_644_000), "2024-05-02T10:00:00Z");
        // A leap day and the last second of a century year that is a leap year.
        assert_eq!(iso8601(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(iso8601(978_307_199), "2000-12-31T23:59:59Z");
        // Far beyond any record: no overflow, still a date.
        assert!(iso8601(u64::MAX).ends_with('Z'));
    }
}
