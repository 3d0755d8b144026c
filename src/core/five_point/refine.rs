//! The refinement in the sensor's own coordinates: Levenberg-Marquardt on the ten residuals
//! between the measured points and the crossings the jig's own strings predict.

use super::input::at;
use super::FivePointError;
use crate::core::jig::{FivePoints, Jig, StringId};
use crate::core::lsq::{self, Damping, LsqProblem, LsqSettings, NormalEquations, Stop};
use crate::core::measurement::CrossingModel;
use crate::core::pose::{Iso3, SpatialDerivative};
use nalgebra::{Matrix2x6, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6, U6};

/// Refinement iterations allowed before it gives up. A well-conditioned view converges in a
/// handful; along the flat valley of a near-level view convergence is only linear.
pub(super) const MAX_REFINE_ITERATIONS: usize = 200;
/// Damping of the first refinement step, relative to the mean diagonal of `JᵀJ`; it falls
/// tenfold with every successful step down to the floor, and rises tenfold on a failed one.
pub(super) const INITIAL_DAMPING: f64 = 1e-3;
pub(super) const MIN_DAMPING: f64 = 1e-15;
/// Damping raises tried before a step that does not lower the cost counts as convergence.
pub(super) const MAX_DAMPING_RAISES: usize = 30;
/// A refinement step shorter than this (mm, rotations scaled by the jig height) is convergence.
pub(super) const CONVERGED_STEP_MM: f64 = 1e-11;
/// So is a step that lowers a non-zero cost by less than this fraction: on noisy data the pose
/// is then within ~`sqrt(1e-12 · cost)` (far below a micrometre) of the minimum, and along the
/// flat valley of a level view the data say no more anyway.
pub(super) const STALLED_COST_REL: f64 = 1e-12;

/// A refined pose, with its RMS crossing residual over the five strings.
#[derive(Debug, Clone)]
pub(super) struct Refined {
    pub(super) t_sensor_jig: Iso3,
    pub(super) rms: f64,
    /// False when the iteration limit came first (the pose is then the last iterate).
    pub(super) converged: bool,
}

/// Levenberg-Marquardt on the ten residuals `predicted (y, z) - measured (y, z)`.
///
/// The damping matters near a level view: there one direction of the pose is observable only to
/// second order, and a hypothesis started on the ridge between the two `±θ` minima would make
/// plain Gauss-Newton take huge, useless steps. Far from that the damping falls away and the
/// iteration is Gauss-Newton, quadratically convergent on exact data.
pub(super) fn refine(
    jig: &Jig,
    measured: &FivePoints,
    start: &Iso3,
) -> Result<Refined, FivePointError> {
    let mut problem = FitProblem::new(jig, measured);
    if !problem.cost(start).is_finite() {
        return Err(FivePointError::NotConverged { iterations: 0 });
    }
    let settings = LsqSettings {
        damping: Damping::Levenberg,
        initial_lambda: INITIAL_DAMPING,
        min_lambda: MIN_DAMPING,
        max_lambda: f64::INFINITY,
        max_rejections: MAX_DAMPING_RAISES,
        max_iterations: MAX_REFINE_ITERATIONS,
        cost_tolerance: 0.0,
        relative_cost_tolerance: STALLED_COST_REL,
        step_tolerance: CONVERGED_STEP_MM,
    };
    let out = lsq::minimize(&mut problem, *start, &settings)?;
    let converged = match out.stop {
        Stop::Converged | Stop::NoDescent => true,
        Stop::IterationLimit => false,
        Stop::Singular => {
            return Err(FivePointError::NotConverged {
                iterations: out.attempts,
            })
        }
    };
    Ok(refined(out.point, out.normal.cost, converged))
}

pub(super) fn refined(t_sensor_jig: Iso3, cost: f64, converged: bool) -> Refined {
    Refined {
        t_sensor_jig,
        rms: (cost / 5.0).sqrt(),
        converged,
    }
}

/// The least-squares problem of one profile, over a local perturbation of the pose: a
/// translation `u` and a rotation `w` about a pivot at the measured points (rotating about the
/// sensor origin, 200 mm away, would couple the two badly). Rotations are scaled by the jig
/// height so that all six unknowns are in millimetres.
pub(super) struct FitProblem<'a> {
    jig: &'a Jig,
    measured: &'a FivePoints,
    pivot: Vector3<f64>,
    scale: f64,
}

impl<'a> FitProblem<'a> {
    fn new(jig: &'a Jig, measured: &'a FivePoints) -> Self {
        let pivot = measured
            .iter()
            .map(|p| Vector3::new(0.0, p.x, p.y))
            .sum::<Vector3<f64>>()
            / 5.0;
        FitProblem {
            jig,
            measured,
            pivot,
            scale: jig.height_mm,
        }
    }

    /// Sum of squared crossing residuals; infinite when a string runs parallel to the sheet.
    fn cost(&self, t: &Iso3) -> f64 {
        StringId::ALL
            .iter()
            .map(|&id| match self.jig.crossing(t, id) {
                Some(c) => (c.yz_sensor - at(self.measured, id)).norm_squared(),
                None => f64::INFINITY,
            })
            .sum()
    }

    /// `Trans(pivot + u) · Rot(w) · Trans(-pivot) · t`: to first order every point moves by
    /// `u + w × (p - pivot)`, the motion [`FitProblem::motions`] describes.
    fn perturbed(&self, t: &Iso3, step: &Vector6<f64>) -> Iso3 {
        let u = Vector3::new(step[0], step[1], step[2]);
        let w = Vector3::new(step[3], step[4], step[5]) / self.scale;
        let rotate = UnitQuaternion::from_scaled_axis(w);
        let about_pivot = Iso3::from_parts(Translation3::from(self.pivot + u), rotate)
            * Iso3::from_parts(Translation3::from(-self.pivot), UnitQuaternion::identity());
        about_pivot * t
    }

    /// The six unknowns' motions as spatial derivatives in `{P}`.
    fn motions(&self) -> [SpatialDerivative; 6] {
        let e = [Vector3::x(), Vector3::y(), Vector3::z()];
        let rotate = |axis: Vector3<f64>| {
            SpatialDerivative::rotation_about(axis, &self.pivot).scaled(1.0 / self.scale)
        };
        [
            SpatialDerivative::translation(e[0]),
            SpatialDerivative::translation(e[1]),
            SpatialDerivative::translation(e[2]),
            rotate(e[0]),
            rotate(e[1]),
            rotate(e[2]),
        ]
    }
}

impl LsqProblem<U6> for FitProblem<'_> {
    type Point = Iso3;
    type Error = FivePointError;

    /// `JᵀJ` and `Jᵀr` of the ten residuals, from the measurement model's derivatives with the
    /// sensor as base frame.
    fn linearize(&mut self, t: &Iso3) -> Result<NormalEquations<U6>, FivePointError> {
        let motions = self.motions();
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        let mut cost = 0.0;
        for id in StringId::ALL {
            // A string parallel to the sheet: the refinement cannot go on from here.
            let model = CrossingModel::new(self.jig, id, &Iso3::identity(), t)
                .ok_or(FivePointError::NotConverged { iterations: 0 })?;
            let residual = model.yz() - at(self.measured, id);
            let mut block = Matrix2x6::zeros();
            for (k, motion) in motions.iter().enumerate() {
                block.set_column(k, &model.d_yz_jig(motion));
            }
            jtj += block.transpose() * block;
            jtr += block.transpose() * residual;
            cost += residual.norm_squared();
        }
        Ok(NormalEquations { jtj, jtr, cost })
    }

    fn trial_cost(&self, t: &Iso3) -> Option<f64> {
        Some(self.cost(t))
    }

    fn apply(&self, t: &Iso3, step: &Vector6<f64>) -> Iso3 {
        self.perturbed(t, step)
    }
}

/// Heights `x_J` and fractions of the crossings of the jig's own strings in pose `t`.
pub(super) fn crossings_along_strings(
    jig: &Jig,
    t: &Iso3,
) -> Result<([f64; 5], [f64; 5]), FivePointError> {
    let mut heights = [0.0; 5];
    let mut fractions = [0.0; 5];
    for id in StringId::ALL {
        let c = jig
            .crossing(t, id)
            .ok_or(FivePointError::ParallelString { string: id })?;
        let s = jig.string(id);
        heights[id.index()] = s.from_jig.x + c.fraction * (s.to_jig.x - s.from_jig.x);
        fractions[id.index()] = c.fraction;
    }
    Ok((heights, fractions))
}
