//! The spread of the predicted point error from cell to cell: not the mean over the DH prior
//! ([`PointErrorModel::predicted_rms_mm`]) but its 90 % quantile, the figure a user can read as
//! "on nine cells of ten the campaign does at least this well" (issue 26: a plan's "needed" was
//! an expectation, and 3 of 8 cells missed it).
//!
//! Model. On one cell the estimate's error `ε` (over the identified and held unknowns) is
//! linear in the cell's parameter errors and the campaign's noise, both Gaussian, so `ε ~ N(0,
//! C)` with `C` as in [`PointErrorModel::predicted_rms_mm_given`] (the same prior, noise and
//! held-parameter parts, here kept as a matrix). The squared RMS point error over the
//! workspace is `εᵀ M ε = Σ λᵢ zᵢ²`, `zᵢ` independent standard normals and `λᵢ` the eigenvalues
//! of `M^½ C M^½`; its mean `Σ λᵢ` is the mean prediction squared. The quantile of this weighted
//! sum of chi-squares is taken from the chi-square with the same mean and variance
//! (Satterthwaite: `a χ²_ν`, `a = Σλ²/Σλ`, `ν = (Σλ)²/Σλ²`), through the Wilson–Hilferty
//! cube-root normal approximation of the chi-square's quantile; a test checks it against
//! direct sampling.
//!
//! The quantile is over cells and noise draws together: what one campaign on a cell drawn from
//! the priors does. Units: mm out; core units inside.

use super::design::invert;
use super::point_error::{ModelSpec, PointErrorError, PointErrorModel, TrueSpread, FLAT_STD};
use crate::core::identify::ml::Unknown;
use crate::core::identify::ParamId;
use nalgebra::{DMatrix, DVector};

/// The confidence `scpcal plan` states its `p90_mm` figures at.
pub const PLAN_CONFIDENCE: f64 = 0.9;
/// The standard normal's 90 % quantile.
const Z_90: f64 = 1.281_551_565_544_600_4;

impl PointErrorModel {
    /// The eigenvalues `λᵢ` (mm²) of the squared RMS point error's quadratic form, see the
    /// module header; their sum is `predicted_rms_mm_given(..)²`.
    pub fn point_error_spectrum(
        &self,
        a: &DMatrix<f64>,
        spec: &ModelSpec,
        used: &[bool],
        truth: TrueSpread,
    ) -> Result<Vec<f64>, PointErrorError> {
        let est = self.estimated(spec, used);
        let e: Vec<usize> = (0..est.len()).filter(|&i| est[i]).collect();
        let h: Vec<usize> = (0..est.len())
            .filter(|&i| !est[i] && self.prior_std[i].is_some())
            .collect();
        let true_var = |i: usize| -> f64 {
            match (self.unknowns[i], self.prior_std[i]) {
                (Unknown::Param(ParamId::Kin(_)), Some(s)) => (truth.kin_prior_scale * s).powi(2),
                (_, Some(s)) => s * s,
                (_, None) => 0.0,
            }
        };
        let (n_e, n_h) = (e.len(), h.len());
        let a_ee = a.select_rows(e.iter()).select_columns(e.iter());
        let mut info = a_ee.clone();
        let mut pulled = DMatrix::zeros(n_e, n_e);
        for (k, &i) in e.iter().enumerate() {
            let s = self.prior_std[i].unwrap_or(FLAT_STD);
            let lambda = 1.0 / (s * s);
            info[(k, k)] += lambda;
            pulled[(k, k)] = lambda * lambda * true_var(i);
        }
        let cov = invert(&info).ok_or(PointErrorError::Singular)?;
        let mut c = DMatrix::zeros(n_e + n_h, n_e + n_h);
        c.view_mut((0, 0), (n_e, n_e))
            .copy_from(&(&cov * (a_ee * truth.noise_variance_scale + pulled) * &cov));
        if n_h > 0 {
            // The held parameters' error δh moves the estimate by -I⁻¹ A_eh δh: ε = E δh
            // over (e, h) with E = [-I⁻¹ A_eh; 1].
            let a_eh = a.select_rows(e.iter()).select_columns(h.iter());
            let mut big = DMatrix::zeros(n_e + n_h, n_h);
            big.view_mut((0, 0), (n_e, n_h)).copy_from(&-(&cov * a_eh));
            for k in 0..n_h {
                big[(n_e + k, k)] = 1.0;
            }
            let t_h = DMatrix::from_diagonal(&DVector::from_iterator(
                n_h,
                h.iter().map(|&i| true_var(i)),
            ));
            c += &big * t_h * big.transpose();
        }
        let idx: Vec<usize> = e.iter().chain(h.iter()).copied().collect();
        let m = self.m.select_rows(idx.iter()).select_columns(idx.iter());
        // M^½ C M^½ (M is symmetric positive semi-definite).
        let eig = m.symmetric_eigen();
        let root = DVector::from_iterator(
            eig.eigenvalues.len(),
            eig.eigenvalues.iter().map(|v| v.max(0.0).sqrt()),
        );
        let m_half =
            &eig.eigenvectors * DMatrix::from_diagonal(&root) * eig.eigenvectors.transpose();
        let s = &m_half * c * &m_half;
        let s = (&s + s.transpose()) * 0.5;
        Ok(s.symmetric_eigenvalues()
            .iter()
            .map(|v| v.max(0.0))
            .collect())
    }

    /// The 90 % quantile over cells and noise draws of the RMS point error (mm), with the
    /// stated priors and noise.
    pub fn predicted_p90_mm(
        &self,
        a: &DMatrix<f64>,
        spec: &ModelSpec,
        used: &[bool],
    ) -> Result<f64, PointErrorError> {
        let spectrum = self.point_error_spectrum(a, spec, used, TrueSpread::AS_STATED)?;
        Ok(weighted_chi_square_p90(&spectrum).sqrt())
    }
}

/// The 90 % quantile of `Σ λᵢ zᵢ²` (`zᵢ` standard normal), see the module header.
pub fn weighted_chi_square_p90(lambda: &[f64]) -> f64 {
    let s1: f64 = lambda.iter().filter(|v| v.is_finite()).sum();
    let s2: f64 = lambda.iter().filter(|v| v.is_finite()).map(|v| v * v).sum();
    if !(s1 > 0.0 && s2 > 0.0) {
        return 0.0;
    }
    let (scale, dof) = (s2 / s1, s1 * s1 / s2);
    let w = 2.0 / (9.0 * dof);
    let cube = (1.0 - w + Z_90 * w.sqrt()).max(0.0);
    scale * dof * cube * cube * cube
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::plan::point_error::tests::setup;
    use crate::core::plan::whole_arm::full_model;
    use rand::{RngExt, SeedableRng};

    /// The sampled 90 % quantile of `Σ λ z²`.
    fn sampled_p90(lambda: &[f64], seed: u64) -> f64 {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut v: Vec<f64> = (0..20_000)
            .map(|_| {
                lambda
                    .iter()
                    .map(|l| {
                        // Box-Muller.
                        let (u1, u2): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random());
                        let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                        l * z * z
                    })
                    .sum()
            })
            .collect();
        v.sort_by(f64::total_cmp);
        v[(0.9 * v.len() as f64) as usize]
    }

    #[test]
    fn the_quantile_of_a_weighted_chi_square_matches_sampling() {
        for lambda in [
            vec![1.0],
            vec![1.0; 10],
            vec![4.0, 1.0, 0.25, 0.01],
            vec![1.0, 1e-3, 1e-3, 1e-3, 1e-3],
        ] {
            let (got, want) = (weighted_chi_square_p90(&lambda), sampled_p90(&lambda, 7));
            assert!(
                (got / want - 1.0).abs() < 0.05,
                "{lambda:?}: {got} vs sampled {want}"
            );
        }
        assert_eq!(weighted_chi_square_p90(&[]), 0.0);
    }

    #[test]
    fn the_spectrum_sums_to_the_mean_prediction_and_the_quantile_lies_above_it() {
        let (_, model, views) = setup();
        let spec = full_model(&model, true);
        let configs: Vec<(usize, Vec<f64>)> = views
            .iter()
            .enumerate()
            .flat_map(|(p, v)| v.iter().take(5).map(move |q| (p, q.clone())))
            .collect();
        let a = model.information(&configs).unwrap();
        let used = [true; 3];
        let mean = model.predicted_rms_mm(&a, &spec, &used).unwrap();
        let spectrum = model
            .point_error_spectrum(&a, &spec, &used, TrueSpread::AS_STATED)
            .unwrap();
        let total: f64 = spectrum.iter().sum();
        assert!(
            (total.sqrt() / mean - 1.0).abs() < 1e-6,
            "{} vs {mean}",
            total.sqrt()
        );
        let p90 = model.predicted_p90_mm(&a, &spec, &used).unwrap();
        assert!(p90 > mean && p90 < 3.0 * mean, "p90 {p90}, mean {mean}");
    }
}
