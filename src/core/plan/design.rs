//! Optimal experimental design on whitened Jacobian blocks: which candidate poses to measure.
//!
//! Every pose contributes ten whitened rows `J_c` (the five `(y, z)` crossings, divided by
//! their noise), so the Fisher information of a set of poses is `M = P + Σ J_cᵀ J_c`, where `P`
//! is a tiny diagonal prior (stated by the caller; it only makes `M` invertible while the first
//! poses are picked). The covariance is `C = M⁻¹`; what the user cares about is its *interest
//! block* `C_II` (the SCP, optionally the kinematic parameters), which is the inverse of the
//! Schur complement of the information over the nuisance jig poses, so marginalising the jig
//! poses is built in.
//!
//! # Criteria
//! - [`Criterion::A`] (A-optimal): minimise `trace(W C_II W)`, `W` a diagonal of scales that
//!   turn every interest unknown into millimetres (1 for lengths, a lever arm for angles): the
//!   sum of the variances in mm².
//! - [`Criterion::Ds`] (D_s-optimal): minimise `log det C_II`, the volume of the interest
//!   block's confidence ellipsoid; independent of `W`.
//!
//! # Algorithm
//! Greedy forward selection with per-placement quotas: at each step every remaining candidate
//! of a placement that still has room is scored by the exact criterion after adding it (a
//! rank-10 Woodbury update of `C`: `C_II - Gᵀ (I + J C Jᵀ)⁻¹ G`, `G = J C_{·I}`), the best is
//! taken, and `C` is recomputed from `M` by Cholesky (no accumulated rounding). Then a
//! Fedorov-style exchange pass: each selected pose in turn is taken out, and the best candidate
//! of the same placement (itself included) is put in; rounds repeat until none improves the
//! criterion by more than a relative `1e-9`, or the round limit. Exchange can only lower the
//! criterion, so the result is never worse than the greedy one.
//!
//! Cost: a candidate's block touches only its own placement's jig columns and the global ones
//! (`k` columns), so one score costs `O(10·k·n)` for `n` unknowns.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Rows per pose (five strings, `y` and `z`).
pub const ROWS: usize = 10;

/// What "smaller uncertainty" means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Criterion {
    /// Sum of the interest variances in mm² (angles through the lever arm).
    #[default]
    #[serde(rename = "a-optimal")]
    A,
    /// Log-determinant of the interest block of the covariance.
    #[serde(rename = "d-optimal")]
    Ds,
}

impl Criterion {
    pub fn name(self) -> &'static str {
        match self {
            Criterion::A => "A-optimal (trace of the interest covariance, mm²)",
            Criterion::Ds => "D_s-optimal (log-determinant of the interest covariance)",
        }
    }
}

/// One pose's whitened rows, restricted to the columns it touches.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    pub placement: usize,
    /// Indices into the unknowns of the [`DesignSpace`].
    pub columns: Vec<usize>,
    /// `ROWS x columns.len()`.
    pub j: DMatrix<f64>,
}

/// The design problem: the unknowns, what counts, the poses already in, the candidates.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSpace {
    /// Number of unknowns.
    pub unknowns: usize,
    /// The interest unknowns (indices) and the scale that makes each a length (mm per unit).
    pub interest: Vec<usize>,
    pub interest_scale: Vec<f64>,
    /// Prior precision of each unknown (diagonal of `P`), > 0.
    pub prior_precision: Vec<f64>,
    /// Poses that are in the plan whatever happens (taught poses, earlier measurements).
    pub fixed: Vec<Block>,
    pub candidates: Vec<Block>,
    /// How many candidates to choose per placement.
    pub quotas: Vec<usize>,
    /// Most exchange rounds (0: greedy only).
    pub exchange_rounds: usize,
}

/// Why no design could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("placement {placement}: {quota} poses wanted but only {candidates} candidates")]
    TooFewCandidates {
        placement: usize,
        quota: usize,
        candidates: usize,
    },
    #[error("the design space is inconsistent: {0}")]
    Inconsistent(&'static str),
    #[error("the information matrix is not positive definite (a prior precision is missing or a value is not finite)")]
    NotPositiveDefinite,
}

/// The chosen candidates and how the search went.
#[derive(Debug, Clone, PartialEq)]
pub struct Design {
    /// Indices into `candidates`, in the order chosen (exchange replaces in place).
    pub selected: Vec<usize>,
    /// Criterion value after the greedy stage and at the end.
    pub greedy_value: f64,
    pub value: f64,
    pub swaps: usize,
    pub rounds: usize,
}

impl DesignSpace {
    fn validate(&self) -> Result<(), DesignError> {
        let n = self.unknowns;
        let blocks_ok = self.fixed.iter().chain(&self.candidates).all(|b| {
            b.j.nrows() == ROWS
                && b.j.ncols() == b.columns.len()
                && b.columns.iter().all(|c| *c < n)
                && b.placement < self.quotas.len()
        });
        if !blocks_ok {
            return Err(DesignError::Inconsistent(
                "a block does not match the unknowns",
            ));
        }
        if self.interest.is_empty()
            || self.interest.len() != self.interest_scale.len()
            || self.interest.iter().any(|c| *c >= n)
            || self.prior_precision.len() != n
        {
            return Err(DesignError::Inconsistent(
                "interest, scales and prior must match the unknowns",
            ));
        }
        if self
            .interest_scale
            .iter()
            .chain(&self.prior_precision)
            .any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(DesignError::Inconsistent(
                "scales and prior precisions must be positive",
            ));
        }
        for (p, quota) in self.quotas.iter().enumerate() {
            let candidates = self.candidates.iter().filter(|b| b.placement == p).count();
            if candidates < *quota {
                return Err(DesignError::TooFewCandidates {
                    placement: p,
                    quota: *quota,
                    candidates,
                });
            }
        }
        Ok(())
    }

    /// `P + Σ fixed JᵀJ`.
    fn base_information(&self) -> DMatrix<f64> {
        let mut m = DMatrix::from_diagonal(&DVector::from_vec(self.prior_precision.clone()));
        for b in &self.fixed {
            add_block(&mut m, b, 1.0);
        }
        m
    }

    /// The information of the fixed poses plus `selected` candidates.
    pub fn information(&self, selected: &[usize]) -> DMatrix<f64> {
        let mut m = self.base_information();
        for &c in selected {
            add_block(&mut m, &self.candidates[c], 1.0);
        }
        m
    }

    /// The criterion of the fixed poses plus `selected` (`None` if the information cannot be
    /// inverted).
    pub fn value(&self, selected: &[usize], criterion: Criterion) -> Option<f64> {
        let c = invert(&self.information(selected))?;
        interest_value(&self.interest_block(&c), criterion)
    }

    /// `W C_II W`.
    fn interest_block(&self, c: &DMatrix<f64>) -> DMatrix<f64> {
        let m = self.interest.len();
        DMatrix::from_fn(m, m, |a, b| {
            c[(self.interest[a], self.interest[b])]
                * self.interest_scale[a]
                * self.interest_scale[b]
        })
    }

    /// The criterion after adding candidate `block` to the set whose covariance is `c` (and
    /// whose scaled interest block is `c_ii`).
    fn score(
        &self,
        c: &DMatrix<f64>,
        c_ii: &DMatrix<f64>,
        block: &Block,
        criterion: Criterion,
    ) -> Option<f64> {
        let k = block.columns.len();
        let m = self.interest.len();
        let c_ll = DMatrix::from_fn(k, k, |a, b| c[(block.columns[a], block.columns[b])]);
        let c_li = DMatrix::from_fn(k, m, |a, b| {
            c[(block.columns[a], self.interest[b])] * self.interest_scale[b]
        });
        let s = DMatrix::identity(ROWS, ROWS) + &block.j * c_ll * block.j.transpose();
        let g = &block.j * c_li;
        let l = s.cholesky()?;
        let x = l.l().solve_lower_triangular(&g)?;
        match criterion {
            Criterion::A => Some(c_ii.trace() - x.norm_squared()),
            Criterion::Ds => interest_value(&(c_ii - x.transpose() * x), Criterion::Ds),
        }
    }

    /// The best candidate of an allowed placement, not in `taken`, given the covariance `c`.
    fn best(
        &self,
        c: &DMatrix<f64>,
        allowed: impl Fn(usize) -> bool,
        taken: &[bool],
        criterion: Criterion,
    ) -> Option<(usize, f64)> {
        let c_ii = self.interest_block(c);
        let mut best: Option<(usize, f64)> = None;
        for (i, b) in self.candidates.iter().enumerate() {
            if taken[i] || !allowed(b.placement) {
                continue;
            }
            let Some(v) = self.score(c, &c_ii, b, criterion) else {
                continue;
            };
            if best.is_none_or(|(_, bv)| v < bv) {
                best = Some((i, v));
            }
        }
        best
    }

    /// Greedy selection, then exchange (see the module documentation).
    pub fn select(&self, criterion: Criterion) -> Result<Design, DesignError> {
        self.validate()?;
        let mut m = self.base_information();
        let mut taken = vec![false; self.candidates.len()];
        let mut left = self.quotas.clone();
        let mut selected = Vec::with_capacity(left.iter().sum());
        while left.iter().any(|q| *q > 0) {
            let c = invert(&m).ok_or(DesignError::NotPositiveDefinite)?;
            let (i, _) = self
                .best(&c, |p| left[p] > 0, &taken, criterion)
                .ok_or(DesignError::NotPositiveDefinite)?;
            taken[i] = true;
            left[self.candidates[i].placement] -= 1;
            add_block(&mut m, &self.candidates[i], 1.0);
            selected.push(i);
        }
        let value_of = |m: &DMatrix<f64>| -> Result<f64, DesignError> {
            let c = invert(m).ok_or(DesignError::NotPositiveDefinite)?;
            interest_value(&self.interest_block(&c), criterion)
                .ok_or(DesignError::NotPositiveDefinite)
        };
        let greedy_value = value_of(&m)?;
        let mut value = greedy_value;
        let mut swaps = 0;
        let mut rounds = 0;
        while rounds < self.exchange_rounds && !selected.is_empty() {
            rounds += 1;
            let mut improved = false;
            for slot in selected.iter_mut() {
                let out = *slot;
                let placement = self.candidates[out].placement;
                let mut without = m.clone();
                add_block(&mut without, &self.candidates[out], -1.0);
                let c = invert(&without).ok_or(DesignError::NotPositiveDefinite)?;
                taken[out] = false;
                let best = self.best(&c, |p| p == placement, &taken, criterion);
                match best {
                    Some((i, v)) if i != out && v < value - 1e-9 * value.abs() => {
                        add_block(&mut without, &self.candidates[i], 1.0);
                        m = without;
                        taken[i] = true;
                        *slot = i;
                        value = v;
                        swaps += 1;
                        improved = true;
                    }
                    _ => taken[out] = true,
                }
            }
            if !improved {
                break;
            }
        }
        // The Woodbury scores are exact up to rounding; report the value from `M` itself.
        let value = value_of(&m)?;
        Ok(Design {
            selected,
            greedy_value,
            value,
            swaps,
            rounds,
        })
    }
}

/// `m += sign · JᵀJ` scattered into the block's columns.
fn add_block(m: &mut DMatrix<f64>, b: &Block, sign: f64) {
    let local = b.j.transpose() * &b.j;
    for (a, &ca) in b.columns.iter().enumerate() {
        for (c, &cc) in b.columns.iter().enumerate() {
            m[(ca, cc)] += sign * local[(a, c)];
        }
    }
}

/// The inverse of a symmetric positive definite matrix, by Cholesky of its diagonally scaled
/// form (the unknowns mix mm and radians, so the raw diagonal spans many decades).
pub fn invert(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = m.nrows();
    let mut d = Vec::with_capacity(n);
    for i in 0..n {
        let v = m[(i, i)];
        if !(v.is_finite() && v > 0.0) {
            return None;
        }
        d.push(1.0 / v.sqrt());
    }
    let scaled = DMatrix::from_fn(n, n, |a, b| m[(a, b)] * d[a] * d[b]);
    let inv = scaled.cholesky()?.inverse();
    Some(DMatrix::from_fn(n, n, |a, b| inv[(a, b)] * d[a] * d[b]))
}

/// The criterion of a (scaled) interest covariance block.
fn interest_value(c_ii: &DMatrix<f64>, criterion: Criterion) -> Option<f64> {
    match criterion {
        Criterion::A => Some(c_ii.trace()),
        Criterion::Ds => {
            let l = c_ii.clone().cholesky()?;
            Some(2.0 * l.l().diagonal().iter().map(|v| v.ln()).sum::<f64>())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Two unknowns of interest and one nuisance per placement; random candidate blocks.
    fn space(seed: u64, candidates: usize, quotas: Vec<usize>) -> DesignSpace {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let placements = quotas.len();
        let unknowns = 2 + placements;
        let mut block = |p: usize, scale: f64| {
            let columns = vec![0, 1, 2 + p];
            let j = DMatrix::from_fn(ROWS, 3, |_, _| rng.random_range(-1.0..1.0) * scale);
            Block {
                placement: p,
                columns,
                j,
            }
        };
        let fixed = (0..placements).map(|p| block(p, 0.3)).collect();
        let candidates = (0..candidates)
            .map(|i| block(i % placements, 0.2 + (i % 7) as f64 * 0.1))
            .collect();
        DesignSpace {
            unknowns,
            interest: vec![0, 1],
            interest_scale: vec![1.0, 2.0],
            prior_precision: vec![1e-6; unknowns],
            fixed,
            candidates,
            quotas,
            exchange_rounds: 10,
        }
    }

    /// Every subset of `k` candidates of one placement, for a brute-force optimum.
    fn subsets(items: &[usize], k: usize) -> Vec<Vec<usize>> {
        if k == 0 {
            return vec![vec![]];
        }
        let mut out = Vec::new();
        for (i, &x) in items.iter().enumerate() {
            for mut rest in subsets(&items[i + 1..], k - 1) {
                rest.insert(0, x);
                out.push(rest);
            }
        }
        out
    }

    #[test]
    fn scores_match_the_criterion_of_the_enlarged_set() {
        let s = space(1, 12, vec![2, 2]);
        for criterion in [Criterion::A, Criterion::Ds] {
            let selected = [0usize, 3];
            let c = invert(&s.information(&selected)).unwrap();
            let c_ii = s.interest_block(&c);
            for i in [1usize, 5, 8] {
                let woodbury = s.score(&c, &c_ii, &s.candidates[i], criterion).unwrap();
                let direct = s.value(&[0, 3, i], criterion).unwrap();
                assert!(
                    (woodbury - direct).abs() < 1e-9 * direct.abs().max(1.0),
                    "{criterion:?}: {woodbury} vs {direct}"
                );
            }
        }
    }

    #[test]
    fn selection_respects_quotas_and_is_close_to_the_brute_force_optimum() {
        for seed in 0..5 {
            let s = space(seed, 10, vec![3, 0]);
            for criterion in [Criterion::A, Criterion::Ds] {
                let d = s.select(criterion).unwrap();
                assert_eq!(d.selected.len(), 3);
                assert!(d.selected.iter().all(|i| s.candidates[*i].placement == 0));
                assert!(d.value <= d.greedy_value + 1e-12 * d.greedy_value.abs());
                let pool: Vec<usize> = (0..10).filter(|i| i % 2 == 0).collect();
                let optimum = subsets(&pool, 3)
                    .iter()
                    .map(|sub| s.value(sub, criterion).unwrap())
                    .fold(f64::INFINITY, f64::min);
                let worst = subsets(&pool, 3)
                    .iter()
                    .map(|sub| s.value(sub, criterion).unwrap())
                    .fold(f64::NEG_INFINITY, f64::max);
                assert!(d.value >= optimum - 1e-9 * optimum.abs());
                // Exchange from a greedy start reaches the optimum on these small problems, or
                // gets within 2 % of the range between the best and the worst subset.
                assert!(
                    d.value - optimum <= 0.02 * (worst - optimum),
                    "seed {seed} {criterion:?}: {} vs optimum {optimum} (worst {worst})",
                    d.value
                );
            }
        }
    }

    #[test]
    fn too_few_candidates_and_bad_spaces_are_named() {
        let s = space(2, 4, vec![3, 3]);
        assert!(matches!(
            s.select(Criterion::A),
            Err(DesignError::TooFewCandidates { quota: 3, .. })
        ));
        let mut s = space(2, 8, vec![1, 1]);
        s.prior_precision[0] = 0.0;
        assert!(matches!(
            s.select(Criterion::A),
            Err(DesignError::Inconsistent(_))
        ));
    }
}
