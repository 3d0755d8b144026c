//! `ctl verify`'s lines for the statistical test (`core::verify`): the verdict with its
//! statistic and p-value, the estimated SCP change with its std, and why; the poses left out
//! and the trend over the calibration's stored verifications.

use crate::core::verify::{DriftVerdict, VerifyTest};
use crate::daemon::api::Verified;

/// The rows after the spread: `test`, `change`, `change std`, `reason`.
pub fn test_rows(v: &Verified) -> Vec<(String, String)> {
    let Some(t) = &v.test else {
        return v
            .test_error
            .iter()
            .map(|e| ("test".to_owned(), format!("not made: {e}")))
            .collect();
    };
    let mut rows = vec![
        (
            "test".to_owned(),
            format!(
                "{} (statistic {:.2}, critical {:.2} at {} false alarms, {} dof, p = {:.3e}; baseline {})",
                t.verdict.name(),
                t.statistic,
                t.critical_value,
                t.false_alarm_rate,
                t.degrees_of_freedom,
                t.p_value,
                baseline_word(t)
            ),
        ),
        ("change".to_owned(), change_line(t)),
        (
            "change std".to_owned(),
            format!(
                "x {:.3} y {:.3} z {:.3} mm  rx {:.4} ry {:.4} rz {:.4} deg",
                t.change_std.x,
                t.change_std.y,
                t.change_std.z,
                t.change_std.rx,
                t.change_std.ry,
                t.change_std.rz
            ),
        ),
    ];
    if !t.held.is_empty() {
        rows.push((
            "not tested".to_owned(),
            format!("{} (not determined by these poses)", t.held.join(", ")),
        ));
    }
    rows.extend(t.reasons.iter().map(|r| ("reason".to_owned(), r.clone())));
    rows.extend(v.skipped.iter().map(|s| ("left out".to_owned(), s.clone())));
    if let Some(trend) = &v.trend {
        rows.push(("trend".to_owned(), trend_line(trend)));
    }
    rows
}

/// `over 12 verifications: creeping z (+0.096 ± 0.012 mm/day)`, or `no creep`.
pub fn trend_line(t: &crate::core::verify::trend::Trend) -> String {
    use crate::core::pose::Pose6;
    let creeping: Vec<String> = t
        .creeping
        .iter()
        .filter_map(|name| {
            let i = Pose6::NAMES.iter().position(|n| n == name)?;
            let unit = if i >= 3 { "deg/day" } else { "mm/day" };
            Some(format!(
                "{name} ({:+.4} ± {:.4} {unit})",
                t.rate_per_day[i], t.rate_std_per_day[i]
            ))
        })
        .collect();
    if creeping.is_empty() {
        format!("over {} verifications: no creep", t.verifications)
    } else {
        format!(
            "over {} verifications: creeping {}",
            t.verifications,
            creeping.join(", ")
        )
    }
}

fn baseline_word(t: &VerifyTest) -> &'static str {
    match t.baseline {
        crate::core::verify::BaselineKind::FixedJig => {
            "the calibration's samples at these poses, the jig standing still"
        }
        crate::core::verify::BaselineKind::Reference => {
            "the calibration's samples at these poses, the jig's pose estimated afresh"
        }
        crate::core::verify::BaselineKind::Prior => "the calibration's uncertainty",
    }
}

/// `x +0.012 y ... mm  rx ... deg  (|t| 0.034 mm, 0.0123°, 11 % of the limits)`.
pub fn change_line(t: &VerifyTest) -> String {
    format!(
        "x {:+.3} y {:+.3} z {:+.3} mm  rx {:+.4} ry {:+.4} rz {:+.4} deg  ({:.3} mm, {:.4}°: {:.0} % of the limits {} mm, {}°)",
        t.change.x,
        t.change.y,
        t.change.z,
        t.change.rx,
        t.change.ry,
        t.change.rz,
        t.translation_change_mm,
        t.rotation_change_deg,
        100.0 * t.share_of_limit,
        t.max_translation_change_mm,
        t.max_rotation_change_deg
    )
}

/// The test says `recalibrate` (the spread alone failing is reported as before).
pub fn needs_recalibration(v: &Verified) -> bool {
    v.test
        .as_ref()
        .is_some_and(|t| t.verdict == DriftVerdict::Recalibrate)
}

/// Why `recalibrate`, one line.
pub fn recalibrate_reason(v: &Verified) -> String {
    v.test
        .as_ref()
        .map(|t| format!("recalibrate: {}", t.reasons.join("; ")))
        .unwrap_or_default()
}

/// `ctl history --verifications`: one line per stored verification of the active
/// calibration, oldest first, then the trend.
pub fn format_verifications(h: &crate::daemon::api::History) -> String {
    if h.verifications.is_empty() {
        return format!(
            "no verifications of {}\n",
            h.active
                .as_deref()
                .unwrap_or("any calibration (none is active)")
        );
    }
    let mut out = format!(
        "{:<20}  {:<12}  {:>5}  {:>9}  {:<11}  {:>9}  {:>9}  {:>8}  {}\n",
        "when (UTC)",
        "calibration",
        "poses",
        "spread mm",
        "test",
        "change mm",
        "change °",
        "p",
        "sensor °C"
    );
    for r in &h.verifications {
        let t = r.test.as_ref();
        let num =
            |v: Option<f64>, digits: usize| v.map_or("-".to_owned(), |v| format!("{v:.digits$}"));
        out.push_str(&format!(
            "{:<20}  {:<12}  {:>5}  {:>9.3}  {:<11}  {:>9}  {:>9}  {:>8}  {}\n",
            crate::report::utc::iso8601(r.unix_s),
            r.calibration,
            r.poses,
            r.max_deviation_mm,
            t.map_or("none", |t| t.verdict.name()),
            num(t.map(|t| t.translation_change_mm), 3),
            num(t.map(|t| t.rotation_change_deg), 4),
            t.map_or("-".to_owned(), |t| format!("{:.2e}", t.p_value)),
            num(r.sensor_temperature_c, 1),
        ));
    }
    if let Some(trend) = &h.verification_trend {
        out.push_str(&format!("trend {}\n", trend_line(trend)));
    }
    out
}

/// The trend picture of `ctl history --verifications --svg`: the active calibration's listed
/// verifications, the limits their newest test was judged by (the configured defaults when
/// none has a test), and the trend the daemon computed over all of them.
pub fn trend_figure(h: &crate::daemon::api::History) -> crate::report::trend_svg::TrendFigure {
    let calibration = h.active.clone().unwrap_or_default();
    let newest_test = h.verifications.iter().rev().find_map(|r| r.test.as_ref());
    let defaults = crate::core::verify::VerifyOptions::default();
    crate::report::trend_svg::TrendFigure {
        title: format!("scpcal: verifications of {calibration}"),
        points: crate::daemon::verifications::trend_points(&h.verifications, &calibration),
        max_translation_change_mm: newest_test.map_or(defaults.max_translation_change_mm, |t| {
            t.max_translation_change_mm
        }),
        max_rotation_change_deg: newest_test.map_or(defaults.max_rotation_change_deg, |t| {
            t.max_rotation_change_deg
        }),
        trend: h.verification_trend.clone(),
    }
}
