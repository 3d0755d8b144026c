//! From a profile to the five string points.
//!
//! 1. Gate: keep the valid, finite points inside the depth window.
//! 2. Cluster: walk the points in `y` order; a point joins the open cluster whose last point is
//!    within [`ExtractionSettings::depth_jump_mm`] in depth, provided the gap in `y` is at most
//!    [`ExtractionSettings::split_gap_mm`]; otherwise it starts a new cluster. Several clusters
//!    can be open at once, so a stray point inside a string does not cut the string in two, and
//!    a string in front of the background is its own cluster.
//! 3. Classify: too few points → spurious; at most [`ExtractionSettings::max_string_width_mm`]
//!    wide → a string, unless it carries on a wider cluster's surface across a string-sized gap
//!    (a piece of the background cut off behind a string); wider and well behind the deepest
//!    string → background; wider and not behind → an obstacle or merged strings, which rejects
//!    the profile.
//! 4. Centre: the median `y` and the median `z` of each string cluster, plus
//!    [`ExtractionSettings::depth_bias_mm`]: the sensor sees the near surface of the round
//!    string, not its axis. For a string of radius `r` seen over the central 80 % of its width,
//!    the median surface point sits `sqrt(1 - 0.4²)·r ≈ 0.92·r` in front of the axis; the
//!    default (0.23 mm) is that for a 0.5 mm string. The remaining error is the bias model's
//!    (a few hundredths of a millimetre), below the sensors' depth noise.
//! 5. Check the shape against the jig (independent of which end is `B`): `A`, the middle
//!    cluster, nearer than both ends; each end at a distance from `A` that two parallel strings
//!    `a` apart on a face of height `h` allow, `[a, sqrt(a² + h²)]`; each diagonal point on the
//!    line through `A` and its end (a face is a plane, so the sheet meets it in a line).
//! 6. Label by [`LineOrientation`].

use super::{Profile, ReportedPoints, MAX_PROFILE_POINTS};
use crate::core::jig::{FivePoints, Jig, StringId};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Which end of the laser line string `B` appears on.
///
/// A profile alone cannot tell: the ideal jig is invariant under the half turn
/// `(x, y, z) ↦ (h − x, −y, z)` about the axis through the middle of `A` parallel to `z_J`,
/// which swaps `B ↔ C` and `B' ↔ C'`; both labellings of any profile are exact for some jig
/// pose. The orientation is a fact of the setup (how the sensor meets the jig): take it from
/// the crossings the nominal cell model predicts ([`LineOrientation::of_points`]) or from the
/// settings, and hand [`Extraction::labelled`] the other one to try the mirror.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LineOrientation {
    /// `B` at the most negative `y`: the line reads `B, B', A, C', C` with increasing `y`.
    #[default]
    BAtNegativeY,
    /// `B` at the most positive `y`: the line reads `C, C', A, B', B` with increasing `y`.
    BAtPositiveY,
}

impl LineOrientation {
    pub fn mirrored(self) -> Self {
        match self {
            LineOrientation::BAtNegativeY => LineOrientation::BAtPositiveY,
            LineOrientation::BAtPositiveY => LineOrientation::BAtNegativeY,
        }
    }

    /// The orientation in which labelled points (e.g. predicted by the nominal model) lie.
    pub fn of_points(points: &FivePoints) -> Self {
        if points[StringId::B.index()].x <= points[StringId::C.index()].x {
            LineOrientation::BAtNegativeY
        } else {
            LineOrientation::BAtPositiveY
        }
    }

    /// Label five points given in increasing `y`.
    pub fn label(self, along_y: &[Vector2<f64>; 5]) -> FivePoints {
        let mut out = [Vector2::zeros(); 5];
        for (i, id) in StringId::ALONG_LINE.iter().enumerate() {
            let k = match self {
                LineOrientation::BAtNegativeY => i,
                LineOrientation::BAtPositiveY => 4 - i,
            };
            out[id.index()] = along_y[k];
        }
        out
    }
}

/// One end of the line, named without assuming which string it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineEnd {
    /// The cluster at the most negative `y`.
    LowY,
    /// The cluster at the most positive `y`.
    HighY,
}

impl fmt::Display for LineEnd {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LineEnd::LowY => "low-y end",
            LineEnd::HighY => "high-y end",
        })
    }
}

/// How to find the strings in a profile. Lengths in mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExtractionSettings {
    /// Points outside `[near, far]` depth are ignored: the first gate against a background
    /// and against dirt on the sensor window.
    pub depth_window_mm: [f64; 2],
    /// A gap in `y` wider than this ends a cluster. Several lateral pitches, so a dropout or
    /// two inside a string does not split it.
    pub split_gap_mm: f64,
    /// A point further than this in depth from a cluster's last point does not join it.
    pub depth_jump_mm: f64,
    /// Clusters with fewer points are spurious (dust, a stray reflection).
    pub min_points_per_string: usize,
    /// The widest cluster along `y` that still counts as one fine string.
    pub max_string_width_mm: f64,
    /// A cluster wider than a string whose median depth is more than this behind the deepest
    /// string is background (back plate, wall); a wide cluster that is not behind rejects the
    /// profile (an obstacle, or two strings merged).
    pub background_margin_mm: f64,
    /// Added to a string cluster's median depth to reach the string's axis (see the module
    /// doc): the sensor sees the near surface of a round string.
    pub depth_bias_mm: f64,
    /// Slack on the jig's spacing bounds (jig tolerance, noise).
    pub spacing_tolerance_mm: f64,
    /// The largest distance of a diagonal's point from the line through `A` and its end.
    pub collinearity_tolerance_mm: f64,
    /// Which end of the line `B` appears on.
    pub orientation: LineOrientation,
}

impl Default for ExtractionSettings {
    fn default() -> Self {
        ExtractionSettings {
            depth_window_mm: [0.0, 5000.0],
            split_gap_mm: 0.5,
            depth_jump_mm: 1.0,
            min_points_per_string: 2,
            max_string_width_mm: 2.0,
            background_margin_mm: 5.0,
            depth_bias_mm: 0.23,
            spacing_tolerance_mm: 1.5,
            collinearity_tolerance_mm: 0.5,
            orientation: LineOrientation::BAtNegativeY,
        }
    }
}

impl ExtractionSettings {
    /// Check every field; the message names the field.
    pub fn validate(&self) -> Result<(), ExtractionError> {
        let bad = |what: &str| Err(ExtractionError::BadSettings(what.to_string()));
        let [near, far] = self.depth_window_mm;
        if !(near.is_finite() && far.is_finite() && near < far) {
            return bad("depth_window_mm must be two finite depths, near < far");
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !positive(self.split_gap_mm) {
            return bad("split_gap_mm must be positive");
        }
        if !positive(self.depth_jump_mm) {
            return bad("depth_jump_mm must be positive");
        }
        if !(1..=MAX_PROFILE_POINTS).contains(&self.min_points_per_string) {
            return bad("min_points_per_string must be at least 1");
        }
        if !positive(self.max_string_width_mm) {
            return bad("max_string_width_mm must be positive");
        }
        if !non_negative(self.background_margin_mm) {
            return bad("background_margin_mm must be zero or positive");
        }
        if !(self.depth_bias_mm.is_finite() && self.depth_bias_mm.abs() <= 10.0) {
            return bad("depth_bias_mm must be finite and at most 10 mm in size");
        }
        if !non_negative(self.spacing_tolerance_mm) {
            return bad("spacing_tolerance_mm must be zero or positive");
        }
        if !non_negative(self.collinearity_tolerance_mm) {
            return bad("collinearity_tolerance_mm must be zero or positive");
        }
        Ok(())
    }
}

/// Why a profile does not give five string points.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExtractionError {
    #[error("invalid extraction settings: {0}")]
    BadSettings(String),
    #[error("no valid point inside the depth window {near_mm}..{far_mm} mm")]
    NoValidPoints { near_mm: f64, far_mm: f64 },
    #[error("found {found} string-like clusters, need 5 (a string outside the field of view, shadowed or too faint)")]
    TooFewStrings { found: usize },
    #[error("found {found} string-like clusters, need 5 (something else in the sheet; narrow the depth window)")]
    TooManyStrings { found: usize },
    #[error("cluster at y = {y_mm:.2} mm is {width_mm:.2} mm wide (a string is at most {max_mm} mm) and not behind the strings: an obstacle or two merged strings")]
    ClusterTooWide {
        y_mm: f64,
        width_mm: f64,
        max_mm: f64,
    },
    #[error("middle string at depth {middle_z_mm:.2} mm is not nearer than both ends ({low_z_mm:.2}, {high_z_mm:.2} mm): not a front view of the jig")]
    DepthOrderImplausible {
        middle_z_mm: f64,
        low_z_mm: f64,
        high_z_mm: f64,
    },
    #[error("{end} is {distance_mm:.2} mm from the middle string; the jig allows {min_mm:.2}..{max_mm:.2} mm")]
    SpacingImplausible {
        end: LineEnd,
        distance_mm: f64,
        min_mm: f64,
        max_mm: f64,
    },
    #[error("the diagonal's point towards the {end} is {offset_mm:.2} mm off the line through the middle string and that end (tolerance {tolerance_mm} mm)")]
    NotCollinear {
        end: LineEnd,
        offset_mm: f64,
        tolerance_mm: f64,
    },
}

/// What a cluster of profile points was taken for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClusterKind {
    String,
    Spurious,
    Background,
    TooWide,
}

/// One cluster of neighbouring profile points, for diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    pub kind: ClusterKind,
    pub points: usize,
    /// Smallest and largest `y`, mm.
    pub y_range_mm: [f64; 2],
    /// Median `y` and median `z` of the points (no depth bias), mm.
    pub median_yz_sensor: Vector2<f64>,
    /// Median absolute deviation of `z` from its median, mm.
    pub depth_spread_mm: f64,
}

impl Cluster {
    pub fn width_mm(&self) -> f64 {
        self.y_range_mm[1] - self.y_range_mm[0]
    }
}

/// Figures of merit of one extraction.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExtractionQuality {
    /// Valid, finite points in the profile.
    pub valid_points: usize,
    /// Of those, how many lay outside the depth window.
    pub outside_window: usize,
    pub spurious_clusters: usize,
    pub background_clusters: usize,
    /// The fewest points any string cluster had (the weakest string).
    pub fewest_points_per_string: usize,
    /// The widest string cluster, mm.
    pub widest_string_mm: f64,
    /// Distance of the low-y and the high-y end from the middle string, mm.
    pub spacing_mm: [f64; 2],
    /// Distance of each diagonal's point from the line through the middle string and its end,
    /// low-y side then high-y side, mm: with a perfect jig and no noise both are 0.
    pub collinearity_offsets_mm: [f64; 2],
}

/// Five string points found in a profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Extraction {
    /// The points labelled by [`Extraction::orientation`], indexed by [`StringId::index`].
    pub points: FivePoints,
    pub orientation: LineOrientation,
    /// The five string centres in increasing `y` (unlabelled), mm.
    pub along_y: [Vector2<f64>; 5],
    /// Every cluster found, in increasing `y` of its first point (empty for reported points).
    pub clusters: Vec<Cluster>,
    pub quality: ExtractionQuality,
}

impl Extraction {
    /// The five points labelled for `orientation` (the mirror of [`Extraction::points`] when it
    /// differs from [`Extraction::orientation`]).
    pub fn labelled(&self, orientation: LineOrientation) -> FivePoints {
        orientation.label(&self.along_y)
    }
}

/// Find the five strings in `profile` and label them (see the module doc for the steps).
pub fn extract_five_points(
    profile: &Profile,
    jig: &Jig,
    settings: &ExtractionSettings,
) -> Result<Extraction, ExtractionError> {
    settings.validate()?;
    let (mut gated, mut quality) =
        in_depth_window(profile.points_sensor.iter().flatten().copied(), settings)?;
    gated.sort_by(|p, q| p.x.total_cmp(&q.x).then(p.y.total_cmp(&q.y)));
    let clusters = classify(cluster_points(&gated, settings), settings);

    if let Some(wide) = clusters.iter().find(|c| c.kind == ClusterKind::TooWide) {
        return Err(ExtractionError::ClusterTooWide {
            y_mm: wide.median_yz_sensor.x,
            width_mm: wide.width_mm(),
            max_mm: settings.max_string_width_mm,
        });
    }
    let count = |kind| clusters.iter().filter(|c| c.kind == kind).count();
    quality.spurious_clusters = count(ClusterKind::Spurious);
    quality.background_clusters = count(ClusterKind::Background);
    let strings: Vec<&Cluster> = clusters
        .iter()
        .filter(|c| c.kind == ClusterKind::String)
        .collect();
    check_count(strings.len())?;
    quality.fewest_points_per_string = strings.iter().map(|c| c.points).min().unwrap_or(0);
    quality.widest_string_mm = strings.iter().map(|c| c.width_mm()).fold(0.0, f64::max);
    let centres: Vec<Vector2<f64>> = strings
        .iter()
        .map(|c| c.median_yz_sensor + Vector2::new(0.0, settings.depth_bias_mm))
        .collect();
    finish(&centres, jig, settings, clusters, quality)
}

/// Check and label the points a five-point sensor reported. Its points are taken as string
/// centres already: no depth bias is added. The depth window applies.
pub fn label_reported_points(
    reported: &ReportedPoints,
    jig: &Jig,
    settings: &ExtractionSettings,
) -> Result<Extraction, ExtractionError> {
    settings.validate()?;
    let (gated, quality) = in_depth_window(reported.points_sensor.iter().copied(), settings)?;
    check_count(gated.len())?;
    let quality = ExtractionQuality {
        fewest_points_per_string: 1,
        ..quality
    };
    finish(&gated, jig, settings, Vec::new(), quality)
}

/// The finite points inside the depth window, and the counts the quality figures start from;
/// an error naming the window when none is left.
fn in_depth_window(
    points: impl Iterator<Item = Vector2<f64>>,
    settings: &ExtractionSettings,
) -> Result<(Vec<Vector2<f64>>, ExtractionQuality), ExtractionError> {
    let [near, far] = settings.depth_window_mm;
    let mut valid_points = 0;
    let gated: Vec<Vector2<f64>> = points
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .inspect(|_| valid_points += 1)
        .filter(|p| (near..=far).contains(&p.y))
        .collect();
    if gated.is_empty() {
        return Err(ExtractionError::NoValidPoints {
            near_mm: near,
            far_mm: far,
        });
    }
    let quality = ExtractionQuality {
        valid_points,
        outside_window: valid_points - gated.len(),
        ..ExtractionQuality::default()
    };
    Ok((gated, quality))
}

fn check_count(found: usize) -> Result<(), ExtractionError> {
    match found {
        5 => Ok(()),
        n if n < 5 => Err(ExtractionError::TooFewStrings { found: n }),
        n => Err(ExtractionError::TooManyStrings { found: n }),
    }
}

/// Sort five centres along `y`, check the shape against the jig, label.
fn finish(
    centres: &[Vector2<f64>],
    jig: &Jig,
    settings: &ExtractionSettings,
    clusters: Vec<Cluster>,
    mut quality: ExtractionQuality,
) -> Result<Extraction, ExtractionError> {
    let mut along_y = [Vector2::zeros(); 5];
    along_y.copy_from_slice(centres);
    along_y.sort_by(|p, q| p.x.total_cmp(&q.x));
    let (spacing, offsets) = check_shape(&along_y, jig, settings)?;
    quality.spacing_mm = spacing;
    quality.collinearity_offsets_mm = offsets;
    Ok(Extraction {
        points: settings.orientation.label(&along_y),
        orientation: settings.orientation,
        along_y,
        clusters,
        quality,
    })
}

/// The checks of step 5; returns the spacings and the collinearity offsets.
fn check_shape(
    along_y: &[Vector2<f64>; 5],
    jig: &Jig,
    settings: &ExtractionSettings,
) -> Result<([f64; 2], [f64; 2]), ExtractionError> {
    // In the points, `.x` is the sensor's y and `.y` its depth z.
    let (low, middle, high) = (along_y[0], along_y[2], along_y[4]);
    if !(middle.y < low.y && middle.y < high.y) {
        return Err(ExtractionError::DepthOrderImplausible {
            middle_z_mm: middle.y,
            low_z_mm: low.y,
            high_z_mm: high.y,
        });
    }
    let (a, h, tol) = (jig.side_mm, jig.height_mm, settings.spacing_tolerance_mm);
    let (min_mm, max_mm) = (a - tol, (a * a + h * h).sqrt() + tol);
    let ends = [
        (LineEnd::LowY, low, along_y[1]),
        (LineEnd::HighY, high, along_y[3]),
    ];
    let mut spacing = [0.0; 2];
    let mut offsets = [0.0; 2];
    for (k, (end, end_point, diagonal)) in ends.into_iter().enumerate() {
        let distance_mm = (end_point - middle).norm();
        if !(min_mm..=max_mm).contains(&distance_mm) {
            return Err(ExtractionError::SpacingImplausible {
                end,
                distance_mm,
                min_mm,
                max_mm,
            });
        }
        spacing[k] = distance_mm;
        let dir = (end_point - middle) / distance_mm.max(1e-9);
        let rel = diagonal - middle;
        let offset_mm = (dir.x * rel.y - dir.y * rel.x).abs();
        if offset_mm > settings.collinearity_tolerance_mm {
            return Err(ExtractionError::NotCollinear {
                end,
                offset_mm,
                tolerance_mm: settings.collinearity_tolerance_mm,
            });
        }
        offsets[k] = offset_mm;
    }
    Ok((spacing, offsets))
}

/// A cluster being grown: its points in increasing `y`.
struct Growing {
    ys: Vec<f64>,
    zs: Vec<f64>,
}

impl Growing {
    fn last(&self) -> (f64, f64) {
        // Never empty: a cluster is created with its first point.
        (
            self.ys.last().copied().unwrap_or(f64::NAN),
            self.zs.last().copied().unwrap_or(f64::NAN),
        )
    }
}

/// Step 2 on points sorted by `y`.
fn cluster_points(sorted: &[Vector2<f64>], settings: &ExtractionSettings) -> Vec<Growing> {
    let mut clusters: Vec<Growing> = Vec::new();
    let mut open: Vec<usize> = Vec::new();
    for p in sorted {
        let (y, z) = (p.x, p.y);
        open.retain(|&i| y - clusters[i].last().0 <= settings.split_gap_mm);
        let nearest = open
            .iter()
            .map(|&i| (i, (clusters[i].last().1 - z).abs()))
            .filter(|&(_, dz)| dz <= settings.depth_jump_mm)
            .min_by(|u, v| u.1.total_cmp(&v.1));
        match nearest {
            Some((i, _)) => {
                clusters[i].ys.push(y);
                clusters[i].zs.push(z);
            }
            None => {
                open.push(clusters.len());
                clusters.push(Growing {
                    ys: vec![y],
                    zs: vec![z],
                });
            }
        }
    }
    clusters
}

/// Step 3.
fn classify(growing: Vec<Growing>, settings: &ExtractionSettings) -> Vec<Cluster> {
    // First and last point of each cluster, `(y, z)`, before the medians sort them.
    let ends: Vec<[(f64, f64); 2]> = growing
        .iter()
        .map(|g| {
            let first = (
                g.ys.first().copied().unwrap_or(f64::NAN),
                g.zs.first().copied().unwrap_or(f64::NAN),
            );
            [first, g.last()]
        })
        .collect();
    let mut clusters: Vec<Cluster> = growing
        .into_iter()
        .map(|g| {
            let mut zs = g.zs;
            let median_z = median(&mut zs);
            let mut deviations: Vec<f64> = zs.iter().map(|z| (z - median_z).abs()).collect();
            let mut ys = g.ys;
            let y_range_mm = [
                ys.first().copied().unwrap_or(f64::NAN),
                ys.last().copied().unwrap_or(f64::NAN),
            ];
            let points = ys.len();
            let median_y = median(&mut ys);
            let mut cluster = Cluster {
                kind: ClusterKind::String,
                points,
                y_range_mm,
                median_yz_sensor: Vector2::new(median_y, median_z),
                depth_spread_mm: median(&mut deviations),
            };
            if points < settings.min_points_per_string {
                cluster.kind = ClusterKind::Spurious;
            } else if cluster.width_mm() > settings.max_string_width_mm {
                cluster.kind = ClusterKind::Background;
            }
            cluster
        })
        .collect();
    background_fragments(&mut clusters, &ends, settings);
    let deepest_string = clusters
        .iter()
        .filter(|c| c.kind == ClusterKind::String)
        .map(|c| c.median_yz_sensor.y)
        .fold(f64::NEG_INFINITY, f64::max);
    for c in clusters.iter_mut() {
        if c.kind == ClusterKind::Background
            && c.median_yz_sensor.y <= deepest_string + settings.background_margin_mm
        {
            c.kind = ClusterKind::TooWide;
        }
    }
    clusters
}

/// A narrow cluster that carries on a wide one's surface across a gap a string could fill
/// is a piece of that background, not a string: the background is cut behind a string whose
/// visible columns leave a gap just over [`ExtractionSettings::split_gap_mm`], and the piece
/// between such a string and the end of the field of view (or another string) can be
/// narrower than a string. Counted as a string, it would be the "deepest string" and turn the
/// whole background into an obstacle in front of the strings.
fn background_fragments(
    clusters: &mut [Cluster],
    ends: &[[(f64, f64); 2]],
    settings: &ExtractionSettings,
) {
    let reach_mm = settings.max_string_width_mm + settings.split_gap_mm;
    let continues = |a: (f64, f64), b: (f64, f64)| {
        let gap = b.0 - a.0;
        (0.0..=reach_mm).contains(&gap) && (a.1 - b.1).abs() <= settings.depth_jump_mm
    };
    let fragments: Vec<usize> = (0..clusters.len())
        .filter(|&i| clusters[i].kind == ClusterKind::String)
        .filter(|&i| {
            (0..clusters.len()).any(|w| {
                clusters[w].kind == ClusterKind::Background
                    && (continues(ends[w][1], ends[i][0]) || continues(ends[i][1], ends[w][0]))
            })
        })
        .collect();
    for i in fragments {
        clusters[i].kind = ClusterKind::Background;
    }
}

/// The median (mean of the middle two for an even count); NaN for no values.
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

#[cfg(test)]
mod tests;
