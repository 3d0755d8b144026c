//! Is the stated noise right? With the right noise figures the weighted cost of a fit is
//! chi-square distributed with the fit's degrees of freedom, so the variance factor (cost over
//! degrees of freedom) lies in `[χ²_{(1-c)/2}(ν)/ν, χ²_{(1+c)/2}(ν)/ν]` with probability `c`.
//! Outside it the stated noise is wrong, and the residuals' own scale is the better figure:
//! the noise standard deviations times `sqrt(variance factor)` (the estimate's std is already
//! scaled by it, `ml::MlSolution::covariance`).

use super::ml::outliers::chi_square_quantile;

/// The confidence of the interval the solve report uses.
pub const DEFAULT_NOISE_CONFIDENCE: f64 = 0.99;

/// The variance factor against its interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseScaleCheck {
    pub variance_factor: f64,
    pub degrees_of_freedom: usize,
    pub confidence: f64,
    /// Where the variance factor lies with probability `confidence` if the noise is as stated.
    pub interval: [f64; 2],
    /// The residuals' noise over the stated: `sqrt(variance_factor)`.
    pub noise_scale: f64,
}

impl NoiseScaleCheck {
    /// The variance factor is outside its interval: the stated noise is wrong.
    pub fn stated_noise_wrong(&self) -> bool {
        !(self.interval[0] <= self.variance_factor && self.variance_factor <= self.interval[1])
    }
}

/// `None` without degrees of freedom, a non-finite variance factor or a confidence outside
/// `(0, 1)`.
pub fn check_noise_scale(
    variance_factor: f64,
    degrees_of_freedom: usize,
    confidence: f64,
) -> Option<NoiseScaleCheck> {
    if degrees_of_freedom == 0
        || !variance_factor.is_finite()
        || variance_factor < 0.0
        || !(confidence > 0.0 && confidence < 1.0)
    {
        return None;
    }
    let nu = degrees_of_freedom as f64;
    let tail = (1.0 - confidence) / 2.0;
    Some(NoiseScaleCheck {
        variance_factor,
        degrees_of_freedom,
        confidence,
        interval: [
            chi_square_quantile(nu, tail) / nu,
            chi_square_quantile(nu, 1.0 - tail) / nu,
        ],
        noise_scale: variance_factor.sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// With 800 degrees of freedom the 99 % interval is about 1 ± 0.13; noise 1.5 times the
    /// stated (variance factor about 2.25) is outside it, the stated noise inside.
    #[test]
    fn a_noise_half_again_the_stated_is_named() {
        let c = check_noise_scale(1.0, 800, DEFAULT_NOISE_CONFIDENCE).unwrap();
        assert!(!c.stated_noise_wrong());
        assert!((c.interval[0] - 0.876).abs() < 0.01, "{c:?}");
        assert!((c.interval[1] - 1.135).abs() < 0.01, "{c:?}");
        let c = check_noise_scale(2.25, 800, DEFAULT_NOISE_CONFIDENCE).unwrap();
        assert!(c.stated_noise_wrong());
        assert!((c.noise_scale - 1.5).abs() < 1e-12);
        assert!(check_noise_scale(0.5, 800, 0.99)
            .unwrap()
            .stated_noise_wrong());
        assert!(check_noise_scale(f64::NAN, 800, 0.99).is_none());
        assert!(check_noise_scale(1.0, 0, 0.99).is_none());
        assert!(check_noise_scale(1.0, 10, 1.0).is_none());
    }

    /// The interval holds its confidence: of 2000 seeded chi-square draws with 50 degrees of
    /// freedom, about 1 % fall outside the 99 % interval.
    #[test]
    fn the_interval_has_its_coverage() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(26);
        let nu = 50;
        let c = check_noise_scale(1.0, nu, 0.99).unwrap();
        let mut outside = 0;
        for _ in 0..2000 {
            let chi2: f64 = (0..nu)
                .map(|_| {
                    // Box-Muller.
                    let (u1, u2): (f64, f64) = (rng.random(), rng.random());
                    let z = (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    z * z
                })
                .sum();
            let vf = chi2 / nu as f64;
            if !(c.interval[0] <= vf && vf <= c.interval[1]) {
                outside += 1;
            }
        }
        assert!((5..=45).contains(&outside), "{outside} of 2000 outside");
    }
}
