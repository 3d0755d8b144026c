//! The solve report as a picture: one self-contained SVG (no scripts, no external fonts or
//! styles) with three panels:
//! 1. the seed's Fig. 5: for every sample, the distance from the base to the jig origin minus
//!    its placement's mean, with the nominal model (before) and the identified one (after);
//! 2. the residual of every sample and string, `|measured - predicted|` in mm;
//! 3. the singular value spectrum of the whitened Jacobian (columns scaled to unit norm), for
//!    every candidate unknown before the solve and for the estimated ones after it.
//!
//! The input is plain numbers ([`Figure`]) so that any estimator's report can be drawn;
//! [`Annotations`] add the identified SCP with its std and the verdict above the panels.
//! Every sample's id is written on the x axis; a panel the method leaves empty says so; legends
//! sit above their panel, off the data.

use crate::core::pose::Pose6;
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

/// What the picture says above the panels, when the caller knows it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Annotations {
    /// The identified `t_flange_sensor` (mm, degrees, `trans-rz-ry-rx`).
    pub scp: Option<Pose6>,
    /// Its standard deviations.
    pub scp_std: Option<Pose6>,
    /// `Some(true)` pass, `Some(false)` fail.
    pub verdict_pass: Option<bool>,
    /// The failed criteria, each with its figure.
    pub verdict_reasons: Vec<String>,
}

pub(super) const WIDTH: f64 = 1000.0;
pub(super) const PANEL_HEIGHT: f64 = 260.0;
pub(super) const LEFT: f64 = 80.0;
const RIGHT: f64 = 30.0;
pub(super) const TOP: f64 = 70.0;
/// Room under a panel for the rotated sample ids and the placement names, and above the next
/// one for its title and legend.
pub(super) const GAP: f64 = 125.0;
const HEADER_LINE: f64 = 18.0;
const PASS: &str = "#1a7f37";
pub(super) const FAIL: &str = "#c62828";
const BEFORE: &str = "#d95f02";
const AFTER: &str = "#1b65b0";
pub(super) const STRING_COLOURS: [&str; 5] =
    ["#1b9e77", "#7570b3", "#e7298a", "#66a61e", "#a6761d"];
const STRING_NAMES: [&str; 5] = ["A", "B'", "B", "C'", "C"];

/// Text safe for SVG character data and attribute values.
pub(super) fn escape(s: &str) -> String {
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
pub(super) fn nice_ticks(lo: f64, hi: f64, count: usize) -> Vec<f64> {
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

pub(super) fn fmt_tick(v: f64) -> String {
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
pub(super) struct Panel {
    pub(super) top: f64,
    pub(super) x_lo: f64,
    pub(super) x_hi: f64,
    pub(super) y_lo: f64,
    pub(super) y_hi: f64,
    pub(super) log_y: bool,
}

impl Panel {
    pub(super) fn width() -> f64 {
        WIDTH - LEFT - RIGHT
    }

    pub(super) fn x(&self, v: f64) -> f64 {
        LEFT + (v - self.x_lo) / (self.x_hi - self.x_lo) * Self::width()
    }

    pub(super) fn y(&self, v: f64) -> f64 {
        let (v, lo, hi) = if self.log_y {
            (v.max(1e-300).log10(), self.y_lo.log10(), self.y_hi.log10())
        } else {
            (v, self.y_lo, self.y_hi)
        };
        let t = ((v - lo) / (hi - lo)).clamp(-0.02, 1.02);
        self.top + PANEL_HEIGHT * (1.0 - t)
    }

    pub(super) fn frame(&self, out: &mut String, title: &str, y_label: &str) {
        let _ = write!(
            out,
            r##"<rect x="{LEFT}" y="{}" width="{}" height="{PANEL_HEIGHT}" fill="#fcfcfc" stroke="#888"/>"##,
            self.top,
            Self::width()
        );
        let _ = write!(
            out,
            r##"<text x="{LEFT}" y="{}" font-size="14" font-weight="bold">{}</text>"##,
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

/// A legend right-aligned above the panel whose top edge is at `top`, on the title's line:
/// never over the data.
pub(super) fn legend(out: &mut String, top: f64, items: &[(&str, &str)]) {
    let widths: Vec<f64> = items
        .iter()
        .map(|(_, l)| 22.0 + 6.8 * l.chars().count() as f64)
        .collect();
    let total: f64 = widths.iter().sum::<f64>() + 8.0;
    let right = LEFT + Panel::width();
    let _ = write!(
        out,
        r##"<rect x="{:.1}" y="{:.1}" width="{total:.1}" height="22" fill="white" fill-opacity="0.85" stroke="#ccc"/>"##,
        right - total,
        top - 27.0
    );
    let y = top - 12.0;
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

/// Each sample's id under its position (rotated to fit), then the placement names below.
fn placement_labels(out: &mut String, fig: &Figure, panel: &Panel, spans: &[(f64, f64)]) {
    let (xs, _, _) = layout(fig);
    let bottom = panel.top + PANEL_HEIGHT;
    for (s, x) in samples(fig).zip(&xs) {
        let _ = write!(
            out,
            r##"<text transform="translate({:.1} {:.1}) rotate(-60)" font-size="10" text-anchor="end">{}</text>"##,
            panel.x(*x) + 3.0,
            bottom + 12.0,
            escape(&s.id)
        );
    }
    for (p, (a, b)) in fig.placements.iter().zip(spans) {
        let _ = write!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">placement {}</text>"##,
            panel.x((a + b) / 2.0),
            bottom + 62.0,
            escape(&p.name)
        );
    }
}

/// A note in the middle of a panel that has nothing to show, saying why.
fn empty_note(out: &mut String, top: f64, text: &str) {
    let _ = write!(
        out,
        r##"<text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle" fill="#666">{}</text>"##,
        LEFT + Panel::width() / 2.0,
        top + PANEL_HEIGHT / 2.0,
        escape(text)
    );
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
        "jig distance deviation per sample (Fig. 5 of the seed paper)",
        "distance to the jig minus placement mean, mm",
    );
    if !samples(fig).any(|s| {
        s.deviation_before_mm.is_some_and(f64::is_finite)
            || s.deviation_after_mm.is_some_and(f64::is_finite)
    }) {
        empty_note(out, top, "no sample has a jig pose from its five points");
    }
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
        "residual per sample and string, |measured \u{2212} predicted| (ML fit)",
        "residual, mm",
    );
    if !samples(fig).any(|s| s.residual_per_string_mm.is_some()) {
        empty_note(
            out,
            top,
            "this method gives no residuals per string (the seed's estimator fits jig-origin differences)",
        );
    }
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
        "singular values of the whitened Jacobian, largest first",
        "singular value (unit-norm columns)",
    );
    if before.is_empty() && after.is_empty() {
        empty_note(
            out,
            top,
            "this method gives no singular value spectrum (it has no measurement model)",
        );
    }
    // The two spectra share most values: "before" is drawn as hollow circles left of each
    // index and "after" as filled squares right of it, so both stay visible where they agree.
    for (values, colour, label, dx) in [
        (&before, BEFORE, "before", -0.12),
        (&after, AFTER, "after", 0.12),
    ] {
        let mut path = String::new();
        for (i, v) in values.iter().enumerate() {
            let (x, y) = (panel.x(i as f64 + 1.0 + dx), panel.y(*v));
            let _ = write!(path, "{}{x:.1},{y:.1} ", if i == 0 { "M" } else { "L" });
            if label == "before" {
                let _ = write!(
                    out,
                    r##"<circle cx="{x:.1}" cy="{y:.1}" r="4.5" fill="white" stroke="{colour}" stroke-width="2"><title>{label} #{}: {v:.3e}</title></circle>"##,
                    i + 1
                );
            } else {
                let _ = write!(
                    out,
                    r##"<rect x="{:.1}" y="{:.1}" width="7" height="7" fill="{colour}"><title>{label} #{}: {v:.3e}</title></rect>"##,
                    x - 3.5,
                    y - 3.5,
                    i + 1
                );
            }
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

/// The header lines under the title: the SCP with its std, then the verdict and its reasons.
fn header_lines(notes: &Annotations) -> Vec<(String, &'static str)> {
    let mut lines = Vec::new();
    if let Some(p) = &notes.scp {
        let pm = |v: f64, s: Option<f64>, d: usize| match s {
            Some(s) => format!("{v:.d$} \u{b1} {s:.d$}"),
            None => format!("{v:.d$}"),
        };
        let s = notes.scp_std.as_ref();
        lines.push((
            format!(
                "identified SCP t_flange_sensor (trans-rz-ry-rx): x {} y {} z {} mm",
                pm(p.x, s.map(|s| s.x), 3),
                pm(p.y, s.map(|s| s.y), 3),
                pm(p.z, s.map(|s| s.z), 3)
            ),
            "#222",
        ));
        lines.push((
            format!(
                "rx {} ry {} rz {} deg{}",
                pm(p.rx, s.map(|s| s.rx), 4),
                pm(p.ry, s.map(|s| s.ry), 4),
                pm(p.rz, s.map(|s| s.rz), 4),
                if s.is_none() {
                    " (no std: the method gives none)"
                } else {
                    ""
                }
            ),
            "#222",
        ));
    }
    match notes.verdict_pass {
        Some(true) => lines.push(("verdict: pass".into(), PASS)),
        Some(false) => {
            lines.push(("verdict: fail".into(), FAIL));
            for r in notes.verdict_reasons.iter().take(6) {
                lines.push((format!("  \u{2022} {r}"), FAIL));
            }
        }
        None => {}
    }
    lines
}

/// The whole picture as an SVG document.
pub fn render(fig: &Figure) -> String {
    render_annotated(fig, &Annotations::default())
}

/// The picture with the SCP and the verdict written above the panels.
pub fn render_annotated(fig: &Figure, notes: &Annotations) -> String {
    let header = header_lines(notes);
    let top = TOP + header.len() as f64 * HEADER_LINE;
    let height = top + 3.0 * PANEL_HEIGHT + 2.0 * GAP + 75.0;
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
    for (i, (line, colour)) in header.iter().enumerate() {
        let _ = writeln!(
            out,
            r##"<text x="{LEFT}" y="{:.1}" font-size="13" fill="{colour}"{}>{}</text>"##,
            48.0 + i as f64 * HEADER_LINE,
            if line.starts_with("verdict") {
                r#" font-weight="bold""#
            } else {
                ""
            },
            escape(line)
        );
    }
    fig5_panel(&mut out, fig, top);
    out.push('\n');
    residual_panel(&mut out, fig, top + PANEL_HEIGHT + GAP);
    out.push('\n');
    spectrum_panel(&mut out, fig, top + 2.0 * (PANEL_HEIGHT + GAP));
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
        assert_eq!(svg.matches("</title></circle>").count() - 14, 5, "before");
        assert_eq!(svg.matches("</title></rect>").count(), 3, "after");
        // Every sample's id is on the axis.
        for id in ["A-00", "A-06", "B-01"] {
            assert!(
                svg.contains(&format!(
                    "rotate(-60)\" font-size=\"10\" text-anchor=\"end\">{id}<"
                )),
                "{id}"
            );
        }
        assert!(svg.contains("jig distance deviation per sample (Fig. 5 of the seed paper)"));
        assert!(!svg.contains("no residuals per string"));
        assert!(!svg.contains("NaN") && !svg.contains("inf"));
    }

    #[test]
    fn empty_figure_is_still_a_document() {
        let svg = render(&Figure::default());
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(!svg.contains("NaN"));
        // Every panel says why it is empty.
        assert!(svg.contains("no sample has a jig pose"));
        assert!(svg.contains("this method gives no residuals per string"));
        assert!(svg.contains("this method gives no singular value spectrum"));
    }

    #[test]
    fn the_scp_with_its_std_and_the_verdict_are_in_the_picture() {
        let scp = Pose6 {
            x: -17.2909,
            y: -75.5592,
            z: 116.8525,
            rx: -1.4781,
            ry: 1.6807,
            rz: 22.5591,
        };
        let std = Pose6 {
            x: 0.192,
            y: 0.131,
            z: 0.343,
            rx: 0.0283,
            ry: 0.0494,
            rz: 0.0434,
        };
        let pass = render_annotated(
            &figure(),
            &Annotations {
                scp: Some(scp),
                scp_std: Some(std),
                verdict_pass: Some(true),
                verdict_reasons: vec![],
            },
        );
        assert!(
            pass.contains("x -17.291 \u{b1} 0.192"),
            "std next to the value"
        );
        assert!(pass.contains("rz 22.5591 \u{b1} 0.0434 deg"));
        assert!(pass.contains(&format!(
            "fill=\"{PASS}\" font-weight=\"bold\">verdict: pass<"
        )));
        let fail = render_annotated(
            &figure(),
            &Annotations {
                scp: Some(scp),
                scp_std: None,
                verdict_pass: Some(false),
                verdict_reasons: vec!["method seed gives no uncertainty".into()],
            },
        );
        assert!(fail.contains("verdict: fail"));
        assert!(fail.contains("method seed gives no uncertainty"));
        assert!(fail.contains("no std: the method gives none"));
        // The panels move down to make room, so the header never overlaps a panel.
        assert!(!render(&figure()).contains("verdict"));
    }

    #[test]
    fn legends_sit_above_their_panel() {
        let svg = render(&figure());
        // Each legend box's top is above the top of the panel frame it belongs to.
        let frames: Vec<f64> = svg
            .match_indices(r##"fill="#fcfcfc""##)
            .map(|(i, _)| {
                let tag = &svg[svg[..i].rfind("<rect").unwrap()..i];
                let y = tag.split("y=\"").nth(1).unwrap();
                y[..y.find('"').unwrap()].parse().unwrap()
            })
            .collect();
        let legends: Vec<f64> = svg
            .match_indices(r##"fill-opacity="0.85""##)
            .map(|(i, _)| {
                let tag = &svg[svg[..i].rfind("<rect").unwrap()..i];
                let y = tag.split("y=\"").nth(1).unwrap();
                y[..y.find('"').unwrap()].parse().unwrap()
            })
            .collect();
        assert_eq!(frames.len(), 3);
        assert_eq!(legends.len(), 3);
        for (f, l) in frames.iter().zip(&legends) {
            assert!(l + 22.0 <= *f, "legend at {l} overlaps the panel at {f}");
        }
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
