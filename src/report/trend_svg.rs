//! The trend of a calibration's stored verifications as a picture (`scpcal ctl history
//! --verifications --svg FILE`): one self-contained SVG with two panels, the estimated change
//! of the sensor origin (`x y z`, mm) and of its orientation (`rx ry rz`, degrees) since the
//! calibration, against time. Each component is drawn as its points joined in time order with
//! its ±2σ band, the acceptance limits (`[verify] max_translation_change_mm`,
//! `max_rotation_change_deg`) as dashed lines at ±limit, and the trend test's weighted line
//! (`core::verify::trend`): dashed per component, thick and named above the panels where the
//! test says the component creeps (its rate per day against the critical `|rate|/σ`).
//!
//! The limit applies to the change's length (the origin's distance, the orientation's angle);
//! a component beyond ±limit is beyond it, one inside may not be. Points and lines carry
//! `class` and `data-*` attributes, so that a test (or a script) can read the picture back.

use super::svg::{escape, fmt_tick, legend, nice_ticks, Panel, FAIL, GAP, LEFT, PANEL_HEIGHT, TOP};
use super::svg::{STRING_COLOURS, WIDTH};
use crate::core::pose::Pose6;
use crate::core::verify::trend::{line, Trend, TrendPoint};
use std::fmt::Write as _;

/// What the trend picture shows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrendFigure {
    pub title: String,
    /// The verifications, in any order (drawn in time order).
    pub points: Vec<TrendPoint>,
    pub max_translation_change_mm: f64,
    pub max_rotation_change_deg: f64,
    /// The trend test over the points, when one was made (3 or more).
    pub trend: Option<Trend>,
}

const BAND_SIGMAS: f64 = 2.0;
const HOUR: f64 = 3600.0;

/// The whole picture as an SVG document.
pub fn render(fig: &TrendFigure) -> String {
    let mut points = fig.points.clone();
    points.sort_by(|a, b| a.unix_s.total_cmp(&b.unix_s));
    let header = header_lines(fig);
    let top = TOP + header.len() as f64 * 18.0;
    let height = top + 2.0 * PANEL_HEIGHT + GAP + 60.0;
    let mut out = String::new();
    let _ = write!(
        out,
        r##"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{height}" viewBox="0 0 {WIDTH} {height}" font-family="sans-serif">
<rect width="100%" height="100%" fill="white"/>
<text x="{LEFT}" y="26" font-size="18" font-weight="bold">{}</text>
"##,
        escape(&fig.title)
    );
    for (i, (text, colour)) in header.iter().enumerate() {
        let _ = writeln!(
            out,
            r##"<text x="{LEFT}" y="{:.1}" font-size="13" fill="{colour}">{}</text>"##,
            48.0 + i as f64 * 18.0,
            escape(text)
        );
    }
    if points.is_empty() {
        let _ = write!(
            out,
            r##"<text x="{LEFT}" y="{:.1}" font-size="14" fill="#666">no stored verification of this calibration</text>"##,
            top + 20.0
        );
    } else {
        let axis = TimeAxis::of(&points);
        let panels = [
            ("origin change", "mm", 0, fig.max_translation_change_mm),
            (
                "orientation change",
                "degrees",
                3,
                fig.max_rotation_change_deg,
            ),
        ];
        for (k, (title, unit, first, limit)) in panels.into_iter().enumerate() {
            let panel_top = top + k as f64 * (PANEL_HEIGHT + GAP);
            component_panel(
                &mut out,
                &points,
                fig.trend.as_ref(),
                &axis,
                (title, unit),
                first,
                limit,
                panel_top,
            );
            out.push('\n');
        }
    }
    out.push_str("</svg>\n");
    out
}

/// The lines above the panels: the series, and the trend test's outcome.
fn header_lines(fig: &TrendFigure) -> Vec<(String, &'static str)> {
    let mut lines = vec![(
        format!(
            "{} verifications; band ±{BAND_SIGMAS}σ; limits ±{} mm, ±{} deg (on the change's length)",
            fig.points.len(),
            fmt_tick(fig.max_translation_change_mm),
            fmt_tick(fig.max_rotation_change_deg)
        ),
        "#333",
    )];
    match &fig.trend {
        None => lines.push((
            "trend: not tested (fewer than 3 verifications)".into(),
            "#333",
        )),
        Some(t) if t.creeping.is_empty() => lines.push((
            format!(
                "trend: no creep (no component's |rate|/σ above {:.2})",
                t.critical_z
            ),
            "#333",
        )),
        Some(t) => {
            for name in &t.creeping {
                if let Some(i) = Pose6::NAMES.iter().position(|n| n == name) {
                    let unit = if i < 3 { "mm" } else { "deg" };
                    lines.push((
                        format!(
                            "trend: {name} creeps {:+.4} {unit}/day ± {:.4} (|rate|/σ {:.1} > {:.2})",
                            t.rate_per_day[i],
                            t.rate_std_per_day[i],
                            (t.rate_per_day[i] / t.rate_std_per_day[i]).abs(),
                            t.critical_z
                        ),
                        FAIL,
                    ));
                }
            }
        }
    }
    lines
}

/// Time on the x axis: hours since the first verification, or days beyond three days.
struct TimeAxis {
    start: f64,
    /// Seconds per axis unit.
    unit_s: f64,
    unit: &'static str,
    hi: f64,
}

impl TimeAxis {
    fn of(points: &[TrendPoint]) -> TimeAxis {
        let start = points[0].unix_s;
        let span = points[points.len() - 1].unix_s - start;
        let (unit_s, unit) = if span > 72.0 * HOUR {
            (24.0 * HOUR, "days")
        } else {
            (HOUR, "hours")
        };
        TimeAxis {
            start,
            unit_s,
            unit,
            hi: (span / unit_s).max(1e-3),
        }
    }

    fn at(&self, unix_s: f64) -> f64 {
        (unix_s - self.start) / self.unit_s
    }
}

#[allow(clippy::too_many_arguments)]
fn component_panel(
    out: &mut String,
    points: &[TrendPoint],
    trend: Option<&Trend>,
    axis: &TimeAxis,
    (title, unit): (&str, &str),
    first: usize,
    limit: f64,
    top: f64,
) {
    let components = first..first + 3;
    let reach = points
        .iter()
        .flat_map(|p| {
            components
                .clone()
                .map(|i| p.change[i].abs() + BAND_SIGMAS * p.change_std[i].abs())
        })
        .filter(|v| v.is_finite())
        .fold(limit.abs(), f64::max)
        * 1.15;
    let reach = if reach > 0.0 { reach } else { 1.0 };
    let pad = axis.hi * 0.03;
    let panel = Panel {
        top,
        x_lo: -pad,
        x_hi: axis.hi + pad,
        y_lo: -reach,
        y_hi: reach,
        log_y: false,
    };
    panel.frame(out, title, &format!("change since the calibration, {unit}"));
    for t in nice_ticks(0.0, axis.hi, 8) {
        let x = panel.x(t);
        let _ = write!(
            out,
            r##"<text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
            top + PANEL_HEIGHT + 16.0,
            fmt_tick(t)
        );
    }
    let _ = write!(
        out,
        r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{} since the first verification</text>"##,
        LEFT + Panel::width() / 2.0,
        top + PANEL_HEIGHT + 34.0,
        axis.unit
    );
    let (x0, x1) = (LEFT, LEFT + Panel::width());
    let y0 = panel.y(0.0);
    let _ = write!(
        out,
        r##"<line class="zero" x1="{x0}" y1="{y0:.2}" x2="{x1:.1}" y2="{y0:.2}" stroke="#999"/>"##
    );
    for value in [limit, -limit] {
        let y = panel.y(value);
        let _ = write!(
            out,
            r##"<line class="limit" data-value="{value}" x1="{x0}" y1="{y:.2}" x2="{x1:.1}" y2="{y:.2}" stroke="{FAIL}" stroke-dasharray="8 4"/>"##
        );
    }
    let _ = write!(
        out,
        r##"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end" fill="{FAIL}">limit ±{} {unit}</text>"##,
        x1 - 4.0,
        panel.y(limit) - 4.0,
        fmt_tick(limit)
    );
    let mut items = Vec::new();
    for (k, i) in components.enumerate() {
        let name = Pose6::NAMES[i];
        let colour = STRING_COLOURS[k];
        items.push((colour, name));
        let at = |p: &TrendPoint, sigmas: f64| {
            format!(
                "{:.2},{:.2}",
                panel.x(axis.at(p.unix_s)),
                panel.y(p.change[i] + sigmas * p.change_std[i])
            )
        };
        let upper = points.iter().map(|p| at(p, BAND_SIGMAS));
        let lower = points.iter().rev().map(|p| at(p, -BAND_SIGMAS));
        let band: Vec<String> = upper.chain(lower).collect();
        let _ = write!(
            out,
            r##"<polygon class="band" data-component="{name}" points="{}" fill="{colour}" fill-opacity="0.15" stroke="none"/>"##,
            band.join(" ")
        );
        let series: Vec<String> = points.iter().map(|p| at(p, 0.0)).collect();
        let _ = write!(
            out,
            r##"<polyline class="series" data-component="{name}" points="{}" fill="none" stroke="{colour}" stroke-width="1.5"/>"##,
            series.join(" ")
        );
        for p in points {
            let _ = write!(
                out,
                r##"<circle class="point" data-component="{name}" data-unix-s="{}" data-value="{}" cx="{:.2}" cy="{:.2}" r="3" fill="{colour}"/>"##,
                p.unix_s,
                p.change[i],
                panel.x(axis.at(p.unix_s)),
                panel.y(p.change[i])
            );
        }
        if let (Some(trend), Some(l)) = (trend, line(points, i)) {
            let creeping = trend.creeping.iter().any(|c| c == name);
            let last = axis.hi;
            let days = axis.unit_s / (24.0 * HOUR);
            let y_at = |t: f64| panel.y(l.at_first + l.rate_per_day * t * days);
            let _ = write!(
                out,
                r##"<line class="trend" data-component="{name}" data-creeping="{creeping}" data-rate-per-day="{}" x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{}" stroke-width="{}" stroke-dasharray="3 3"/>"##,
                l.rate_per_day,
                panel.x(0.0),
                y_at(0.0),
                panel.x(last),
                y_at(last),
                if creeping { FAIL } else { colour },
                if creeping { 3 } else { 1 }
            );
        }
    }
    legend(out, top, &items);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::verify::trend::trend;

    /// A z creep of 0.004 mm/h for a day, checked hourly, with a known last point.
    fn series() -> Vec<TrendPoint> {
        (0..24)
            .rev()
            .map(|k| TrendPoint {
                unix_s: 1.8e9 + k as f64 * HOUR,
                change: [0.0, 0.01, 0.004 * k as f64, 0.0, 0.0, 0.002],
                change_std: [0.02, 0.02, 0.01, 0.01, 0.01, 0.01],
            })
            .collect()
    }

    fn attr(element: &str, name: &str) -> String {
        let key = format!(" {name}=\"");
        let from = element
            .find(&key)
            .unwrap_or_else(|| panic!("{name} in {element}"))
            + key.len();
        element[from..].split('"').next().unwrap().to_string()
    }

    fn elements<'a>(svg: &'a str, tag: &str, class: &str) -> Vec<&'a str> {
        svg.split('<')
            .filter(|e| e.starts_with(tag) && e.contains(&format!("class=\"{class}\"")))
            .collect()
    }

    #[test]
    fn the_plot_draws_the_series_in_time_order_with_its_band_limits_and_trend() {
        let points = series();
        let fig = TrendFigure {
            title: "cal-000003 <trend>".into(),
            trend: trend(&points, 0.01),
            points,
            max_translation_change_mm: 0.3,
            max_rotation_change_deg: 0.1,
        };
        let svg = render(&fig);
        assert!(svg.contains("cal-000003 &lt;trend&gt;"));

        // Points in time order, whatever the input's order: x grows with time, and z's
        // values (growing) go up the picture (y falls).
        let z: Vec<&str> = elements(&svg, "circle", "point")
            .into_iter()
            .filter(|e| attr(e, "data-component") == "z")
            .collect();
        assert_eq!(z.len(), 24);
        let num = |e: &str, a: &str| attr(e, a).parse::<f64>().unwrap();
        for w in z.windows(2) {
            assert!(num(w[0], "data-unix-s") < num(w[1], "data-unix-s"));
            assert!(num(w[0], "cx") < num(w[1], "cx"));
            assert!(num(w[0], "cy") > num(w[1], "cy"));
        }
        let series = elements(&svg, "polyline", "series");
        assert_eq!(series.len(), 6);

        // A band per component: 2 points per verification (the upper edge, then the lower).
        let bands = elements(&svg, "polygon", "band");
        assert_eq!(bands.len(), 6);
        for b in &bands {
            assert_eq!(attr(b, "points").split(' ').count(), 48, "{b}");
        }

        // Limit lines at ±0.3 mm and ±0.1 deg, symmetric about the zero line; the z point
        // at 0.092 mm sits below +0.3 mm's line, in proportion.
        let limits = elements(&svg, "line", "limit");
        let values: Vec<String> = limits.iter().map(|l| attr(l, "data-value")).collect();
        assert_eq!(values, ["0.3", "-0.3", "0.1", "-0.1"]);
        let zero = num(elements(&svg, "line", "zero")[0], "y1");
        let plus = num(limits[0], "y1");
        let minus = num(limits[1], "y1");
        assert!(
            (zero - plus - (minus - zero)).abs() < 0.02,
            "{plus} {zero} {minus}"
        );
        let last_z = z[23];
        let expect = zero - (zero - plus) * 0.092 / 0.3;
        assert!((num(last_z, "cy") - expect).abs() < 0.05, "{last_z}");

        // The trend test flags z only: its line is the creeping one, with the rate per day.
        let trends = elements(&svg, "line", "trend");
        let creeping: Vec<String> = trends
            .iter()
            .filter(|l| attr(l, "data-creeping") == "true")
            .map(|l| attr(l, "data-component"))
            .collect();
        assert_eq!(creeping, ["z"]);
        let z_trend = trends
            .iter()
            .find(|l| attr(l, "data-component") == "z")
            .unwrap();
        assert!((num(z_trend, "data-rate-per-day") - 0.096).abs() < 1e-9);
        assert!(svg.contains("trend: z creeps +0.0960 mm/day"), "{svg}");
    }

    #[test]
    fn no_verification_says_so_and_one_needs_no_trend() {
        let empty = render(&TrendFigure::default());
        assert!(empty.contains("no stored verification"));
        let one = render(&TrendFigure {
            points: series()[..1].to_vec(),
            max_translation_change_mm: 0.3,
            max_rotation_change_deg: 0.1,
            ..TrendFigure::default()
        });
        assert!(one.contains("trend: not tested"));
        assert_eq!(elements(&one, "circle", "point").len(), 6);
        assert!(!one.contains("NaN"), "{one}");
    }
}
