//! The solve report as a picture: one self-contained SVG (no scripts, no external fonts or
//! styles) with three panels:
//! 1. the seed's Fig. 5: for every sample, the distance from the base to the jig origin minus
//!    its placement's mean, with the nominal model (before) and the identified one (after);
//! 2. the residual of every sample and string, `|measured - predicted|` in mm;
//! 3. the singular value spectrum of the whitened Jacobian (columns scaled to unit norm), for
//!    every candidate unknown before the solve and for the estimated ones after it.
//!
//! The input is plain numbers ([`Figure`]) so that any estimator's report can be drawn.

use std::fmt::Write as _;

/// What the picture shows.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Figure {
    pub title: String,
    pub placements: Vec<FigurePlacement>,
    /// Drawn as a reference line in the residual panel.
    pub sensor_sigma_mm: Option<f64>,
    pub singular_values_before: Vec<f64>,
    pub singular_values_after: Vec<f64>,
    /// Names of the curves in panel 1 (e.g. `nominal`, `identified (ml)`).
    pub before_label: String,
    pub after_label: String,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct FigurePlacement {
    pub name: String,
    pub samples: Vec<FigureSample>,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct FigureSample {
    pub id: String,
    /// Distance to the jig origin minus the placement mean, nominal model, mm.
    pub deviation_before_mm: Option<f64>,
    /// The same with the identified model, mm.
    pub deviation_after_mm: Option<f64>,
    /// `|measured - predicted|` per string in file order (`A`, `B'`, `B`, `C'`, `C`), mm.
    pub residual_per_string_mm: Option<[f64; 5]>,
}

const WIDTH: f64 = 1000.0;
const PANEL_HEIGHT: f64 = 260.0;
const LEFT: f64 = 80.0;
const RIGHT: f64 = 30.0;
const TOP: f64 = 60.0;
const GAP: f64 = 90.0;
const BEFORE: &str = "#d95f02";
const AFTER: &str = "#1b65b0";
const STRING_COLOURS: [&str; 5] = ["#1b9e77", "#7570b3", "#e7298a", "#66a61e", "#a6761d"];
const STRING_NAMES: [&str; 5] = ["A", "B'", "B", "C'", "C"];

/// Text safe for SVG character data and attribute values.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c if c.is_control() => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// Round numbers for axis ticks: 1, 2 or 5 times a power of ten, about `count` of them.
fn nice_ticks(lo: f64, hi: f64, count: usize) -> Vec<f64> {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) {
        return vec![lo];
    }
    let raw = span / count.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).take(50).map(|k| k as f64 * step).collect()
}

fn fmt_tick(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e4).contains(&a) {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.0e}")
    }
}

/// A panel's data-to-pixel mapping.
struct Panel {
    top: f64,
    x_lo: f64,
    x_hi: f64,
    y_lo: f64,
    y_hi: f64,
    log_y: bool,
}

impl Panel {
    fn width() -> f64 {
        WIDTH - LEFT - RIGHT
    }

    fn x(&self, v: f64) -> f64 {
        LEFT + (v - self.x_lo) / (self.x_hi - self.x_lo) * Self::width()
    }

    fn y(&self, v: f64) -> f64 {
        let (v, lo, hi) = if self.log_y {
            (v.max(1e-300).log10(), self.y_lo.log10(), self.y_hi.log10())
        } else {
            (v, self.y_lo, self.y_hi)
        };
        let t = ((v - lo) / (hi - lo)).clamp(-0.02, 1.02);
        self.top + PANEL_HEIGHT * (1.0 - t)
    }

    fn frame(&self, out: &mut String, title: &str, y_label: &str) {
        let _ = write!(
            out,
            r##"<rect x="{LEFT}" y="{}" width="{}" height="{PANEL_HEIGHT}" fill="#fcfcfc" stroke="#888"/>"##,
            self.top,
            Self::width()
        );
        let _ = write!(
            out,
            r##"<text x="{LEFT}" y="{}" font-size="15" font-weight="bold">{}</text>"##,
            self.top - 12.0,
            escape(title)
        );
        let _ = write!(
            out,
            r##"<text transform="translate(18 {}) rotate(-90)" font-size="12" text-anchor="middle">{}</text>"##,
            self.top + PANEL_HEIGHT / 2.0,
            escape(y_label)
        );
        let ticks = if self.log_y {
            let lo = self.y_lo.log10().floor() as i32;
            let hi = self.y_hi.log10().ceil() as i32;
            let stride = ((hi - lo) / 8).max(1);
            (lo..=hi)
                .step_by(stride as usize)
                .map(|e| 10f64.powi(e))
                .filter(|v| *v >= self.y_lo && *v <= self.y_hi)
                .collect()
        } else {
            nice_ticks(self.y_lo, self.y_hi, 6)
        };
        for t in ticks {
            let y = self.y(t);
            let _ = write!(
                out,
                r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#e2e2e2"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
                LEFT + Self::width(),
                LEFT - 6.0,
                y + 4.0,
                fmt_tick(t)
            );
        }
    }
}

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// A legend in the top right corner inside a panel whose top edge is at `top`.
fn legend(out: &mut String, top: f64, items: &[(&str, &str)]) {
    let widths: Vec<f64> = items
        .iter()
        .map(|(_, l)| 22.0 + 6.8 * l.chars().count() as f64)
        .collect();
    let total: f64 = widths.iter().sum::<f64>() + 8.0;
    let right = LEFT + Panel::width() - 6.0;
    let _ = write!(
        out,
        r##"<rect x="{:.1}" y="{:.1}" width="{total:.1}" height="22" fill="white" fill-opacity="0.85" stroke="#ccc"/>"##,
        right - total,
        top + 6.0
    );
    let y = top + 21.0;
    let mut x = right - total + 12.0;
    for ((colour, label), w) in items.iter().zip(&widths) {
        let _ = write!(
            out,
            r##"<circle cx="{x:.1}" cy="{:.1}" r="5" fill="{colour}"/><text x="{:.1}" y="{:.1}" font-size="12">{}</text>"##,
            y - 4.0,
            x + 9.0,
            y,
            escape(label)
        );
        x += w;
    }
}

/// Samples laid out along x, placement by placement with a gap; returns each sample's x and
/// the span of each placement.
fn layout(fig: &Figure) -> (Vec<f64>, Vec<(f64, f64)>, f64) {
    let mut xs = Vec::new();
    let mut spans = Vec::new();
    let mut x = 0.0;
    for p in &fig.placements {
        let start = x;
        for _ in &p.samples {
            xs.push(x);
            x += 1.0;
        }
        spans.push((start, x - 1.0));
        x += 1.5;
    }
    (xs, spans, (x - 1.5).max(1.0))
}

fn placement_labels(out: &mut String, fig: &Figure, panel: &Panel, spans: &[(f64, f64)]) {
    for (p, (a, b)) in fig.placements.iter().zip(spans) {
        let _ = write!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">placement {}</text>"##,
            panel.x((a + b) / 2.0),
            panel.top + PANEL_HEIGHT + 18.0,
            escape(&p.name)
        );
    }
}

fn samples(fig: &Figure) -> impl Iterator<Item = &FigureSample> {
    fig.placements.iter().flat_map(|p| p.samples.iter())
}

fn fig5_panel(out: &mut String, fig: &Figure, top: f64) {
    let (xs, spans, x_hi) = layout(fig);
    let values = samples(fig).flat_map(|s| [s.deviation_before_mm, s.deviation_after_mm]);
    let m = finite_range(values.flatten().map(f64::abs))
        .map(|(_, hi)| hi)
        .unwrap_or(1.0)
        .max(1e-3)
        * 1.1;
    let panel = Panel {
        top,
        x_lo: -1.0,
        x_hi: x_hi + 1.0,
        y_lo: -m,
        y_hi: m,
        log_y: false,
    };
    panel.frame(
        out,
        "Seed Fig. 5: distance base \u{2192} jig origin, minus the placement mean",
        "deviation, mm",
    );
    let zero = panel.y(0.0);
    let _ = write!(
        out,
        r##"<line x1="{LEFT}" y1="{zero:.1}" x2="{:.1}" y2="{zero:.1}" stroke="#555"/>"##,
        LEFT + Panel::width()
    );
    for (s, x) in samples(fig).zip(&xs) {
        for (v, colour, dx) in [
            (s.deviation_before_mm, BEFORE, -0.12),
            (s.deviation_after_mm, AFTER, 0.12),
        ] {
            if let Some(v) = v.filter(|v| v.is_finite()) {
                let _ = write!(
                    out,
                    r##"<circle cx="{:.1}" cy="{:.1}" r="4" fill="{colour}"><title>{}: {v:.4} mm</title></circle>"##,
                    panel.x(x + dx),
                    panel.y(v),
                    escape(&s.id)
                );
            }
        }
    }
    placement_labels(out, fig, &panel, &spans);
    legend(
        out,
        top,
        &[(BEFORE, &fig.before_label), (AFTER, &fig.after_label)],
    );
}

fn residual_panel(out: &mut String, fig: &Figure, top: f64) {
    let (xs, spans, x_hi) = layout(fig);
    let all = samples(fig)
        .filter_map(|s| s.residual_per_string_mm)
        .flat_map(|r| r.into_iter());
    let hi = finite_range(all.chain(fig.sensor_sigma_mm.map(|s| 2.0 * s)))
        .map(|(_, hi)| hi)
        .unwrap_or(1.0)
        .max(1e-4)
        * 1.1;
    let panel = Panel {
        top,
        x_lo: -1.0,
        x_hi: x_hi + 1.0,
        y_lo: 0.0,
        y_hi: hi,
        log_y: false,
    };
    panel.frame(
        out,
        "Residuals per sample and string, |measured \u{2212} predicted|",
        "mm",
    );
    if let Some(sigma) = fig.sensor_sigma_mm.filter(|s| s.is_finite() && *s > 0.0) {
        // |(y, z)| of pure noise has mean about 1.25 sigma; the line marks sigma itself.
        let y = panel.y(sigma);
        let _ = write!(
            out,
            r##"<line x1="{LEFT}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#999" stroke-dasharray="6 4"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end" fill="#666">sensor sigma {sigma} mm</text>"##,
            LEFT + Panel::width(),
            LEFT + Panel::width() - 4.0,
            y - 4.0
        );
    }
    for (s, x) in samples(fig).zip(&xs) {
        let Some(r) = s.residual_per_string_mm else {
            continue;
        };
        for (k, v) in r.iter().enumerate().filter(|(_, v)| v.is_finite()) {
            let cx = panel.x(x - 0.3 + 0.15 * k as f64);
            let _ = write!(
                out,
                r##"<line x1="{cx:.1}" y1="{:.1}" x2="{cx:.1}" y2="{:.1}" stroke="{}" stroke-width="3"><title>{} {}: {v:.4} mm</title></line>"##,
                panel.y(0.0),
                panel.y(*v),
                STRING_COLOURS[k],
                escape(&s.id),
                STRING_NAMES[k]
            );
        }
    }
    placement_labels(out, fig, &panel, &spans);
    let items: Vec<(&str, &str)> = STRING_COLOURS
        .iter()
        .zip(STRING_NAMES)
        .map(|(c, n)| (*c, n))
        .collect();
    legend(out, top, &items);
}

fn spectrum_panel(out: &mut String, fig: &Figure, top: f64) {
    let clean = |v: &[f64]| -> Vec<f64> { v.iter().map(|s| s.max(1e-17)).collect() };
    let before = clean(&fig.singular_values_before);
    let after = clean(&fig.singular_values_after);
    let (lo, hi) = finite_range(before.iter().chain(&after).copied()).unwrap_or((1e-3, 1.0));
    let n = before.len().max(after.len()).max(1) as f64;
    let panel = Panel {
        top,
        x_lo: 0.0,
        x_hi: n + 1.0,
        y_lo: 10f64.powf(lo.log10().floor()),
        y_hi: 10f64
            .powf(hi.log10().ceil())
            .max(10f64.powf(lo.log10().floor() + 1.0)),
        log_y: true,
    };
    panel.frame(
        out,
        "Singular values of the whitened Jacobian (columns scaled to unit norm)",
        "singular value",
    );
    for (values, colour, label) in [(&before, BEFORE, "before"), (&after, AFTER, "after")] {
        let mut path = String::new();
        for (i, v) in values.iter().enumerate() {
            let (x, y) = (panel.x(i as f64 + 1.0), panel.y(*v));
            let _ = write!(path, "{}{x:.1},{y:.1} ", if i == 0 { "M" } else { "L" });
            let _ = write!(
                out,
                r##"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="{colour}"><title>{label} #{}: {v:.3e}</title></circle>"##,
                i + 1
            );
        }
        if !path.is_empty() {
            let _ = write!(
                out,
                r##"<path d="{}" fill="none" stroke="{colour}" stroke-opacity="0.5"/>"##,
                path.trim_end()
            );
        }
    }
    let _ = write!(
        out,
        r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">index (largest first)</text>"##,
        LEFT + Panel::width() / 2.0,
        top + PANEL_HEIGHT + 18.0
    );
    legend(
        out,
        top,
        &[
            (BEFORE, "all candidates, at the start"),
            (AFTER, "estimated, at the solution"),
        ],
    );
}

/// The whole picture as an SVG document.
pub fn render(fig: &Figure) -> String {
    let height = TOP + 3.0 * PANEL_HEIGHT + 2.0 * GAP + 40.0;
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
    fig5_panel(&mut out, fig, TOP);
    out.push('\n');
    residual_panel(&mut out, fig, TOP + PANEL_HEIGHT + GAP);
    out.push('\n');
    spectrum_panel(&mut out, fig, TOP + 2.0 * (PANEL_HEIGHT + GAP));
    out.push_str("\n</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        Figure {
            title: "scpcal solve <cell> & more".into(),
            placements: vec![
                FigurePlacement {
                    name: "A".into(),
                    samples: (0..7)
                        .map(|i| FigureSample {
                            id: format!("A-{i:02}"),
                            deviation_before_mm: Some(2.0 * (i as f64 - 3.0)),
                            deviation_after_mm: Some(0.1 * (i as f64 - 3.0)),
                            residual_per_string_mm: Some([0.05, 0.07, 0.02, 0.04, 0.06]),
                        })
                        .collect(),
                },
                FigurePlacement {
                    name: "B".into(),
                    samples: vec![FigureSample {
                        id: "B-01".into(),
                        deviation_before_mm: Some(f64::NAN),
                        deviation_after_mm: None,
                        residual_per_string_mm: None,
                    }],
                },
            ],
            sensor_sigma_mm: Some(0.05),
            singular_values_before: vec![2.0, 1.0, 0.3, 1e-9, 0.0],
            singular_values_after: vec![2.0, 1.0, 0.3],
            before_label: "nominal".into(),
            after_label: "identified".into(),
        }
    }

    #[test]
    fn renders_every_point_and_escapes_text() {
        let svg = render(&figure());
        assert!(svg.starts_with("<?xml"));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("scpcal solve &lt;cell&gt; &amp; more"));
        // 7 + 7 Fig. 5 points, 7 x 5 residual bars, 5 + 3 singular values.
        assert_eq!(svg.matches("mm</title></circle>").count(), 14);
        assert_eq!(svg.matches("mm</title></line>").count(), 35);
        assert_eq!(
            svg.matches("</title></circle>").count() - 14,
            8,
            "singular values"
        );
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn empty_figure_is_still_a_document() {
        let svg = render(&Figure::default());
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(!svg.contains("NaN"));
    }

    #[test]
    fn ticks_are_round() {
        let t = nice_ticks(0.0, 1.0, 5);
        assert_eq!(t.len(), 6);
        assert!(t
            .iter()
            .enumerate()
            .all(|(k, v)| (v - 0.2 * k as f64).abs() < 1e-12));
        assert_eq!(nice_ticks(-3.0, 3.0, 6).len(), 7);
        assert_eq!(fmt_tick(0.25), "0.25");
        assert_eq!(fmt_tick(1e-6), "1e-6");
    }
}
