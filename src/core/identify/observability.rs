//! What a data set can determine: rank-revealing selection of identifiable parameters,
//! conditioning figures, covariance and correlations.
//!
//! Everything here works on a *whitened* Jacobian (rows divided by their noise, so that one
//! unit of residual is one standard deviation) whose columns are the unknowns in priority
//! order: the nuisance jig poses first, then the SCP, then kinematic and jig-geometry
//! parameters. The large `m x n` matrix is reduced once to its `n x n` triangular factor `R`
//! (`JᵀJ = RᵀR`); every later step works on `R`, so the cost is linear in the number of samples.
//!
//! # The identifiability rule
//! Columns are scaled to unit norm (the scale of a parameter then does not matter), and taken
//! in priority order. A column whose sine of the angle to the span of the columns accepted
//! before it is below [`IdentifiabilityOptions::relative_threshold`] (default 1e-4) is a
//! combination of them: that parameter is *not identifiable* from these data and is held at
//! nominal, and the parameters it is a combination of are named. Why 1e-4 and not machine
//! precision: poses that are meant to share joints 1-3 differ by the encoder noise (1e-5 rad
//! class), which makes a structurally absorbed parameter (`a2` under wrist-only motion) look
//! independent at the 1e-5 level; parameters the data really see sit at 1e-3 and above. A parameter that passes this
//! rank test but whose predicted standard deviation (configured noise) would exceed
//! [`IdentifiabilityOptions::max_std_mm`] / [`IdentifiabilityOptions::max_std_deg`] is held as
//! *weakly determined*: the lowest-priority parameter involved (itself or one correlated with
//! it above the correlation limit) is held first, and the test is repeated.

pub use super::unknowns::ColumnInfo;
use super::unknowns::{Unknown, WhitenedJacobian};
use nalgebra::{DMatrix, DVector};
use std::fmt;

/// Thresholds of the identifiability test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifiabilityOptions {
    /// Smallest sine of the angle between a unit-scaled column and the span of the columns
    /// before it that still counts as independent.
    pub relative_threshold: f64,
    /// Largest predicted standard deviation of an estimated length, mm.
    pub max_std_mm: f64,
    /// Largest predicted standard deviation of an estimated angle, degrees.
    pub max_std_deg: f64,
    /// Correlations of identified parameters above this (absolute) are reported.
    pub correlation_limit: f64,
}

impl Default for IdentifiabilityOptions {
    fn default() -> Self {
        IdentifiabilityOptions {
            relative_threshold: 1e-4,
            max_std_mm: 5.0,
            max_std_deg: 0.5,
            correlation_limit: 0.9,
        }
    }
}

/// Why a parameter is held at its nominal value.
#[derive(Debug, Clone, PartialEq)]
pub enum HeldReason {
    /// Not among the parameters asked for.
    NotSelected,
    /// Changing it does not change any measurement.
    NoEffect,
    /// Its effect is a combination of parameters estimated before it.
    Dependent {
        /// The non-nuisance parameters of the combination, largest share first (at most 3).
        on: Vec<String>,
        /// The jig placements' poses take part in the combination.
        with_jig: bool,
    },
    /// Identifiable in principle, but the data determine it only to `std` (edge units).
    Weak {
        std: f64,
        limit: f64,
        unit: &'static str,
        /// Held because of its correlation with this parameter, which was too uncertain.
        correlated_with: Option<(String, f64)>,
    },
}

impl fmt::Display for HeldReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeldReason::NotSelected => write!(f, "not selected for identification"),
            HeldReason::NoEffect => write!(f, "has no effect on these measurements"),
            HeldReason::Dependent { on, with_jig } if on.is_empty() => {
                let _ = with_jig;
                write!(
                    f,
                    "not identifiable from these poses: its effect is the same as moving the \
                     jig (each placement's pose absorbs it)"
                )
            }
            HeldReason::Dependent { on, with_jig } => write!(
                f,
                "not identifiable from these poses: its effect is a combination of {}{}",
                on.join(", "),
                if *with_jig {
                    " and the jig placements' poses"
                } else {
                    ""
                }
            ),
            HeldReason::Weak {
                std,
                limit,
                unit,
                correlated_with: None,
            } => write!(
                f,
                "weakly determined by these poses: std would be {std:.3} {unit} (limit {limit} {unit})"
            ),
            HeldReason::Weak {
                std,
                limit,
                unit,
                correlated_with: Some((other, rho)),
            } => write!(
                f,
                "weakly determined by these poses together with {other} (correlation {rho:.3}): \
                 std would be {std:.3} {unit} (limit {limit} {unit})"
            ),
        }
    }
}

/// The outcome of the identifiability test, by column index.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Columns to estimate, in priority order.
    pub estimated: Vec<usize>,
    /// Columns held at nominal, with the reason.
    pub held: Vec<(usize, HeldReason)>,
}

/// A problem that cannot be solved at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObservabilityError {
    #[error(
        "{0} cannot be determined from the data (a placement needs at least one complete sample)"
    )]
    NuisanceNotDetermined(String),
    #[error("the Jacobian has {columns} columns but {names} column descriptions")]
    ColumnCount { columns: usize, names: usize },
    #[error("the Jacobian contains a value that is not finite")]
    NotFinite,
}

/// Conditioning of a whitened Jacobian with unit-norm columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Conditioning {
    /// Singular values, largest first (dimensionless: columns scaled to unit norm).
    pub singular_values: Vec<f64>,
    /// Largest over smallest singular value (`inf` when the smallest is 0).
    pub condition_number: f64,
    /// Borm & Menq's O1: geometric mean of the singular values over `sqrt(rows)`.
    pub observability_index: f64,
    pub rows: usize,
}

/// A pair of identified parameters whose estimates move together.
#[derive(Debug, Clone, PartialEq)]
pub struct Correlation {
    pub a: String,
    pub b: String,
    pub rho: f64,
}

/// The triangular factor `R` (`min(m, n) x n`) of `J = QR`.
pub fn triangular_factor(j: &DMatrix<f64>) -> DMatrix<f64> {
    j.clone().qr().r()
}

fn unit_columns(r: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let mut scaled = r.clone();
    let mut norms = Vec::with_capacity(r.ncols());
    for mut c in scaled.column_iter_mut() {
        let n = c.norm();
        norms.push(n);
        if n > 0.0 {
            c /= n;
        }
    }
    (scaled, norms)
}

/// Conditioning figures of `j` (rows whitened) after scaling its columns to unit norm.
pub fn conditioning(j: &DMatrix<f64>) -> Conditioning {
    conditioning_from_r(&triangular_factor(j), j.nrows())
}

/// The same from the triangular factor of a `rows`-row Jacobian.
pub fn conditioning_from_r(r: &DMatrix<f64>, rows: usize) -> Conditioning {
    if r.ncols() == 0 || r.nrows() == 0 {
        return conditioning_of(Vec::new(), r.ncols(), rows);
    }
    let (scaled, _) = unit_columns(r);
    conditioning_of(
        scaled.singular_values().iter().copied().collect(),
        r.ncols(),
        rows,
    )
}

/// The same from the normal matrix `JᵀJ` (singular values as square roots of its
/// eigenvalues: accurate to about `1e-8` of the largest, enough for a problem that has passed
/// the identifiability test).
pub fn conditioning_from_normal(n: &DMatrix<f64>, rows: usize) -> Conditioning {
    let k = n.ncols();
    if k == 0 {
        return conditioning_of(Vec::new(), 0, rows);
    }
    let d: Vec<f64> = (0..k)
        .map(|i| {
            let v = n[(i, i)];
            if v > 0.0 {
                1.0 / v.sqrt()
            } else {
                0.0
            }
        })
        .collect();
    let scaled = DMatrix::from_fn(k, k, |a, b| n[(a, b)] * d[a] * d[b]);
    let s = scaled
        .symmetric_eigenvalues()
        .iter()
        .map(|l| l.max(0.0).sqrt())
        .collect();
    conditioning_of(s, k, rows)
}

fn conditioning_of(mut s: Vec<f64>, columns: usize, rows: usize) -> Conditioning {
    if columns == 0 || rows == 0 {
        return Conditioning {
            singular_values: Vec::new(),
            condition_number: f64::INFINITY,
            observability_index: 0.0,
            rows,
        };
    }
    // Fewer rows than columns: the missing singular values are zero.
    s.resize(columns, 0.0);
    s.sort_by(|a, b| b.total_cmp(a));
    let smallest = s.last().copied().unwrap_or(0.0);
    let condition_number = if smallest > 0.0 {
        s[0] / smallest
    } else {
        f64::INFINITY
    };
    let observability_index = if smallest > 0.0 {
        (s.iter().map(|v| v.ln()).sum::<f64>() / s.len() as f64).exp() / (rows as f64).sqrt()
    } else {
        0.0
    };
    Conditioning {
        singular_values: s,
        condition_number,
        observability_index,
        rows,
    }
}

/// Covariance `s² (JᵀJ)⁻¹` from the normal matrix, by a Cholesky factorisation of its
/// diagonally scaled form; `None` when it is not positive definite.
pub fn covariance_from_normal(n: &DMatrix<f64>, variance_factor: f64) -> Option<DMatrix<f64>> {
    let k = n.ncols();
    let mut d = Vec::with_capacity(k);
    for i in 0..k {
        let v = n[(i, i)];
        if !(v > 0.0 && v.is_finite()) {
            return None;
        }
        d.push(1.0 / v.sqrt());
    }
    let scaled = DMatrix::from_fn(k, k, |a, b| n[(a, b)] * d[a] * d[b]);
    let inv = scaled.cholesky()?.inverse();
    let cov = DMatrix::from_fn(k, k, |a, b| inv[(a, b)] * d[a] * d[b] * variance_factor);
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}

/// Covariance `s² (JᵀJ)⁻¹` of the parameters of `j`, or `None` when `JᵀJ` is singular.
pub fn covariance(j: &DMatrix<f64>, variance_factor: f64) -> Option<DMatrix<f64>> {
    covariance_from_r(&triangular_factor(j), variance_factor)
}

/// The same from the triangular factor.
pub fn covariance_from_r(r: &DMatrix<f64>, variance_factor: f64) -> Option<DMatrix<f64>> {
    let n = r.ncols();
    if r.nrows() < n {
        return None;
    }
    // Re-triangularise: `r` may be a column subset of a larger factor.
    let r = if is_upper_triangular(r) {
        r.rows(0, n).into_owned()
    } else {
        triangular_factor(r)
    };
    let scale = r.diagonal().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if r.diagonal().iter().any(|v| v.abs() <= scale * 1e-14) || scale == 0.0 {
        return None;
    }
    let r_inv = r.solve_upper_triangular(&DMatrix::identity(n, n))?;
    let cov = &r_inv * r_inv.transpose() * variance_factor;
    cov.iter().all(|v| v.is_finite()).then_some(cov)
}

fn is_upper_triangular(r: &DMatrix<f64>) -> bool {
    r.nrows() >= r.ncols()
        && (0..r.ncols()).all(|c| (c + 1..r.nrows()).all(|row| r[(row, c)] == 0.0))
}

/// Standard deviations in edge units (mm, degrees) from a covariance in core units.
pub fn std_edge(cov: &DMatrix<f64>, is_angle: impl Fn(usize) -> bool) -> Vec<f64> {
    (0..cov.nrows())
        .map(|i| {
            let s = cov[(i, i)].max(0.0).sqrt();
            if is_angle(i) {
                s.to_degrees()
            } else {
                s
            }
        })
        .collect()
}

/// Pairs among `keep` whose correlation exceeds `limit` in absolute value, largest first.
pub fn correlations(
    cov: &DMatrix<f64>,
    names: &[String],
    keep: &[bool],
    limit: f64,
) -> Vec<Correlation> {
    let n = cov.nrows();
    let mut out = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            if !(keep[a] && keep[b]) {
                continue;
            }
            let d = (cov[(a, a)] * cov[(b, b)]).sqrt();
            if d <= 0.0 {
                continue;
            }
            let rho = cov[(a, b)] / d;
            if rho.abs() > limit {
                out.push(Correlation {
                    a: names[a].clone(),
                    b: names[b].clone(),
                    rho,
                });
            }
        }
    }
    out.sort_by(|x, y| y.rho.abs().total_cmp(&x.rho.abs()));
    out
}

/// Decides which columns of the whitened Jacobian `j` the data determine (see the module
/// documentation for the rule). Columns must be in priority order.
pub fn select_identifiable(
    j: &DMatrix<f64>,
    columns: &[ColumnInfo],
    opts: &IdentifiabilityOptions,
) -> Result<Selection, ObservabilityError> {
    if j.iter().any(|v| !v.is_finite()) {
        return Err(ObservabilityError::NotFinite);
    }
    select_identifiable_from_r(&triangular_factor(j), columns, opts)
}

/// The same from the triangular factor `R` of the Jacobian.
pub fn select_identifiable_from_r(
    r: &DMatrix<f64>,
    columns: &[ColumnInfo],
    opts: &IdentifiabilityOptions,
) -> Result<Selection, ObservabilityError> {
    if r.ncols() != columns.len() {
        return Err(ObservabilityError::ColumnCount {
            columns: r.ncols(),
            names: columns.len(),
        });
    }
    if r.iter().any(|v| !v.is_finite()) {
        return Err(ObservabilityError::NotFinite);
    }
    let (unit, norms) = unit_columns(r);
    let max_norm = norms.iter().fold(0.0f64, |m, v| m.max(*v));
    let mut basis: Vec<DVector<f64>> = Vec::new();
    let mut accepted: Vec<usize> = Vec::new();
    let mut held = Vec::new();
    for (k, info) in columns.iter().enumerate() {
        let reason = if norms[k] <= max_norm * 1e-12 || norms[k] == 0.0 {
            Some(HeldReason::NoEffect)
        } else {
            let u = unit.column(k).into_owned();
            let mut v = u.clone();
            // Modified Gram-Schmidt, twice, keeps the basis orthogonal to working precision.
            for _ in 0..2 {
                for q in &basis {
                    let c = q.dot(&v);
                    v.axpy(-c, q, 1.0);
                }
            }
            let sine = v.norm();
            if sine < opts.relative_threshold {
                Some(dependence(&unit, &accepted, columns, &u))
            } else {
                basis.push(v / sine);
                None
            }
        };
        match reason {
            None => accepted.push(k),
            Some(_) if info.nuisance => {
                return Err(ObservabilityError::NuisanceNotDetermined(info.name.clone()))
            }
            Some(reason) => held.push((k, reason)),
        }
    }
    hold_weak(r, columns, opts, &mut accepted, &mut held);
    held.sort_by_key(|(k, _)| *k);
    Ok(Selection {
        estimated: accepted,
        held,
    })
}

/// Names the accepted columns that the (dependent) unit column `u` is a combination of.
fn dependence(
    unit: &DMatrix<f64>,
    accepted: &[usize],
    columns: &[ColumnInfo],
    u: &DVector<f64>,
) -> HeldReason {
    let a = unit.select_columns(accepted);
    let coef = a
        .clone()
        .svd(true, true)
        .solve(u, 1e-12)
        .unwrap_or_else(|_| DVector::zeros(accepted.len()));
    // The share of each group in the combination.
    let mut jig_part = DVector::zeros(u.nrows());
    let mut shares: Vec<(f64, &str)> = Vec::new();
    for (i, &k) in accepted.iter().enumerate() {
        if columns[k].nuisance {
            jig_part.axpy(coef[i], &a.column(i), 1.0);
        } else if coef[i].abs() > 0.05 {
            shares.push((coef[i].abs(), &columns[k].name));
        }
    }
    shares.sort_by(|x, y| y.0.total_cmp(&x.0));
    HeldReason::Dependent {
        on: shares.iter().take(3).map(|(_, n)| n.to_string()).collect(),
        with_jig: jig_part.norm() > 0.05,
    }
}

/// The standard-deviation part of the rule, on the columns that passed the rank test.
fn hold_weak(
    r: &DMatrix<f64>,
    columns: &[ColumnInfo],
    opts: &IdentifiabilityOptions,
    accepted: &mut Vec<usize>,
    held: &mut Vec<(usize, HeldReason)>,
) {
    let limit = |k: usize| {
        if columns[k].is_angle {
            (opts.max_std_deg, "deg")
        } else {
            (opts.max_std_mm, "mm")
        }
    };
    loop {
        let Some(cov) = covariance_from_r(&r.select_columns(accepted.iter()), 1.0) else {
            return;
        };
        let std = std_edge(&cov, |i| columns[accepted[i]].is_angle);
        let violators: Vec<usize> = (0..accepted.len())
            .filter(|&i| !columns[accepted[i]].nuisance && std[i] > limit(accepted[i]).0)
            .collect();
        if violators.is_empty() {
            return;
        }
        let rho = |a: usize, b: usize| cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt();
        // The lowest-priority parameter that is too uncertain or tied to one that is.
        let candidate = (0..accepted.len()).rev().find_map(|i| {
            if columns[accepted[i]].nuisance {
                return None;
            }
            if violators.contains(&i) {
                return Some((i, None));
            }
            violators
                .iter()
                .map(|&v| (v, rho(i, v)))
                .filter(|(_, r)| r.abs() > opts.correlation_limit)
                .max_by(|x, y| x.1.abs().total_cmp(&y.1.abs()))
                .map(|(v, r)| (i, Some((columns[accepted[v]].name.clone(), r))))
        });
        let Some((i, correlated_with)) = candidate else {
            return;
        };
        let k = accepted.remove(i);
        let (lim, unit) = limit(k);
        held.push((
            k,
            HeldReason::Weak {
                std: std[i],
                limit: lim,
                unit,
                correlated_with,
            },
        ));
    }
}

/// The uncertainty a set of configurations would give, before anything is measured.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// The unknowns that would be estimated, in priority order.
    pub estimated: Vec<Unknown>,
    /// The unknowns that would be held, and why.
    pub held: Vec<(Unknown, HeldReason)>,
    /// Predicted covariance of `estimated` (core units, configured noise).
    pub covariance: DMatrix<f64>,
    /// Predicted standard deviations of `estimated`, mm and degrees.
    pub std_edge: Vec<f64>,
}

impl Prediction {
    /// Predicted std of each SCP component (mm, degrees), `None` when it would be held.
    pub fn sensor_std_edge(&self) -> [Option<f64>; 6] {
        std::array::from_fn(|i| {
            let u = Unknown::Param(super::ParamId::Sensor(i));
            self.estimated
                .iter()
                .position(|e| *e == u)
                .map(|k| self.std_edge[k])
        })
    }
}

/// Predicted covariance from a whitened Jacobian built without measurements
/// ([`super::ml::whitened_jacobian`]): the identifiability rule decides what would be held, and
/// the covariance of the rest follows from the configured noise alone.
pub fn predicted_covariance(
    wj: &WhitenedJacobian,
    opts: &IdentifiabilityOptions,
) -> Result<Prediction, ObservabilityError> {
    let selection = select_identifiable(&wj.matrix, &wj.columns, opts)?;
    let j = wj.matrix.select_columns(selection.estimated.iter());
    let covariance = if selection.estimated.is_empty() {
        DMatrix::zeros(0, 0)
    } else {
        covariance(&j, 1.0).ok_or(ObservabilityError::NotFinite)?
    };
    let estimated: Vec<_> = selection
        .estimated
        .iter()
        .map(|&k| wj.unknowns[k])
        .collect();
    let std_edge = std_edge(&covariance, |i| estimated[i].is_angle());
    Ok(Prediction {
        held: selection
            .held
            .iter()
            .map(|(k, r)| (wj.unknowns[*k], r.clone()))
            .collect(),
        estimated,
        covariance,
        std_edge,
    })
}

#[cfg(test)]
mod tests;
