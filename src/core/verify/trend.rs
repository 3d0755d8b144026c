//! The trend over stored verifications: a slow creep that no single check flags.
//!
//! Each verification gives an estimated SCP change with a standard deviation per component.
//! A weighted least-squares line `change = a + b·t` per component (weights `1/σ²`) gives the
//! creep rate `b` and its standard deviation; the trend alarms when some component's
//! `|b| / σ_b` exceeds the two-sided normal quantile at the false-alarm rate divided by the
//! number of components tested (Bonferroni, so the whole test keeps the rate). Verifications
//! measured against the same reference share its noise, which this treats as independent: the
//! rate's std is then slightly optimistic, and the series should span several verifications.

use super::stats;
use serde::{Deserialize, Serialize};

/// One verification in the series: when, and the change it estimated (mm, degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrendPoint {
    pub unix_s: f64,
    /// `x y z` mm, `rx ry rz` degrees.
    pub change: [f64; 6],
    pub change_std: [f64; 6],
}

/// The creep per component, per day (mm/day, deg/day), with its std and whether it alarms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trend {
    pub verifications: usize,
    pub rate_per_day: [f64; 6],
    pub rate_std_per_day: [f64; 6],
    /// `|rate| / std` above which a component alarms.
    pub critical_z: f64,
    /// Components whose creep is significant (`x`, ..., `rz`).
    pub creeping: Vec<String>,
}

/// One component's weighted least-squares line over the series: the change at the first
/// point's time, the rate per day and the rate's std; `None` where the component has fewer
/// than two usable points or no spread in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrendLine {
    /// The line's value at `points[0].unix_s` (mm or degrees).
    pub at_first: f64,
    pub rate_per_day: f64,
    pub rate_std_per_day: f64,
}

/// Component `i`'s line (`x y z rx ry rz`), weights `1/σ²`; time in days from the first point.
pub fn line(points: &[TrendPoint], i: usize) -> Option<TrendLine> {
    let day = 86_400.0;
    let t0 = points.first()?.unix_s;
    let (mut sw, mut st, mut sy, mut stt, mut sty) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in points {
        let s = p.change_std[i];
        if !(s.is_finite() && s > 0.0) {
            continue;
        }
        let w = 1.0 / (s * s);
        let t = (p.unix_s - t0) / day;
        sw += w;
        st += w * t;
        sy += w * p.change[i];
        stt += w * t * t;
        sty += w * t * p.change[i];
    }
    let det = sw * stt - st * st;
    (det > 0.0 && det.is_finite()).then(|| TrendLine {
        at_first: (stt * sy - st * sty) / det,
        rate_per_day: (sw * sty - st * sy) / det,
        rate_std_per_day: (sw / det).sqrt(),
    })
}

/// The trend of `points` at `false_alarm_rate`; `None` with fewer than 3 points or no spread
/// in time.
pub fn trend(points: &[TrendPoint], false_alarm_rate: f64) -> Option<Trend> {
    if points.len() < 3 {
        return None;
    }
    let mut rate = [0.0; 6];
    let mut rate_std = [f64::INFINITY; 6];
    for i in 0..6 {
        if let Some(l) = line(points, i) {
            rate[i] = l.rate_per_day;
            rate_std[i] = l.rate_std_per_day;
        }
    }
    let tested = rate_std.iter().filter(|s| s.is_finite()).count();
    if tested == 0 {
        return None;
    }
    let alpha = false_alarm_rate / tested as f64;
    // Two-sided: |z| > z(1 - α/2); z² is chi-square with 1 degree of freedom.
    let critical_z = stats::chi_square_quantile(1.0, 1.0 - alpha).sqrt();
    let creeping = (0..6)
        .filter(|&i| rate_std[i].is_finite() && (rate[i] / rate_std[i]).abs() > critical_z)
        .map(|i| crate::core::pose::Pose6::NAMES[i].to_string())
        .collect();
    Some(Trend {
        verifications: points.len(),
        rate_per_day: rate,
        rate_std_per_day: rate_std.map(|s| if s.is_finite() { s } else { 0.0 }),
        critical_z,
        creeping,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::sim::gaussian;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn series(creep_mm_per_day: f64, seed: u64) -> Vec<TrendPoint> {
        let mut rng = StdRng::seed_from_u64(seed);
        // Three checks a day for ten days, each with 0.06 mm / 0.02 deg std per component
        // (the noise drawn is the noise stated).
        let change_std = [0.06, 0.06, 0.06, 0.02, 0.02, 0.02];
        (0..30)
            .map(|k| {
                let days = k as f64 / 3.0;
                let change = std::array::from_fn(|i| {
                    let truth = if i == 1 { creep_mm_per_day * days } else { 0.0 };
                    truth + change_std[i] * gaussian(&mut rng)
                });
                TrendPoint {
                    unix_s: 1.8e9 + days * 86_400.0,
                    change,
                    change_std,
                }
            })
            .collect()
    }

    #[test]
    fn a_slow_creep_no_single_check_flags_is_flagged_by_the_trend() {
        // 0.02 mm/day: after ten days 0.2 mm, inside one check's noise (the 0.3 mm limit and a
        // 6-dof test at 1 % need several std), but a clear slope: the rate's std over 30
        // checks is 0.0038 mm/day, so 0.02 mm/day is 5 of them against a critical 3.1.
        let points = series(0.02, 4);
        let single_z = points
            .iter()
            .map(|p| (p.change[1] / p.change_std[1]).abs())
            .fold(0.0, f64::max);
        assert!(
            single_z < 4.5,
            "a single check would have flagged it: {single_z}"
        );
        let t = trend(&points, 0.01).unwrap();
        assert_eq!(t.creeping, vec!["y".to_string()], "{t:?}");
        assert!((t.rate_per_day[1] - 0.02).abs() < 3.0 * t.rate_std_per_day[1]);
        // Without creep nothing is flagged (seeded; the rate is 1 % by construction).
        let still = trend(&series(0.0, 4), 0.01).unwrap();
        assert!(still.creeping.is_empty(), "{still:?}");
        assert!(trend(&points[..2], 0.01).is_none());
    }

    #[test]
    fn the_line_goes_through_an_exact_series() {
        let points: Vec<TrendPoint> = (0..4)
            .map(|k| TrendPoint {
                unix_s: 1.8e9 + k as f64 * 43_200.0,
                change: [0.1 + 0.05 * k as f64, 0.0, 0.0, 0.0, 0.0, 0.0],
                change_std: [0.01; 6],
            })
            .collect();
        let l = line(&points, 0).unwrap();
        assert!((l.at_first - 0.1).abs() < 1e-12, "{l:?}");
        assert!((l.rate_per_day - 0.1).abs() < 1e-12, "{l:?}");
        assert!(line(&points[..1], 0).is_none());
    }
}
