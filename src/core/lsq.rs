//! One damped least-squares kernel (Levenberg-Marquardt on the normal equations) for every
//! non-linear fit of the core: the five-point refinement ([`super::five_point`], six unknowns in
//! one unit, a fixed-size system), the maximum-likelihood estimator
//! ([`super::identify::ml`], hundreds of unknowns of unlike units) and the numerical inverse
//! kinematics ([`super::ik`]).
//!
//! The caller supplies `JᵀJ`, `Jᵀr` and the cost at a point and the cost at a trial point; the
//! kernel chooses the damping, accepts or rejects steps and decides when to stop. It is generic
//! over the dimension so the five-point fit keeps its stack-allocated 6x6 system.
//!
//! Two damping forms:
//! - [`Damping::Marquardt`]: `JᵀJ + λ·diag(JᵀJ)`, so millimetres and radians need no common
//!   scale; λ follows the gain ratio (actual over predicted decrease).
//! - [`Damping::Levenberg`]: `JᵀJ + λ·(trace(JᵀJ)/n)·I`, for unknowns already in one unit;
//!   λ falls tenfold with every accepted step down to a floor.
//!
//! Either way a rejected step raises λ tenfold.

use nalgebra::allocator::Allocator;
use nalgebra::{DefaultAllocator, Dim, OMatrix, OVector};

/// How the normal equations are damped and how the damping follows the fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Damping {
    Marquardt,
    Levenberg,
}

/// When to stop, and the damping schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LsqSettings {
    pub damping: Damping,
    pub initial_lambda: f64,
    /// Floor of λ after accepted steps.
    pub min_lambda: f64,
    /// λ above this with no step accepted: no step lowers the cost (the minimum to working
    /// precision).
    pub max_lambda: f64,
    /// So is this many rejected steps in a row.
    pub max_rejections: usize,
    /// Most accepted steps.
    pub max_iterations: usize,
    /// Converged when a step would lower (or lowered) the cost by at most this much.
    pub cost_tolerance: f64,
    /// ... or lowered it by at most this fraction of the cost.
    pub relative_cost_tolerance: f64,
    /// ... or was shorter than this (Euclidean norm in the unknowns' units).
    pub step_tolerance: f64,
}

impl Default for LsqSettings {
    fn default() -> Self {
        LsqSettings {
            damping: Damping::Marquardt,
            initial_lambda: 1e-4,
            min_lambda: 1e-12,
            max_lambda: 1e16,
            max_rejections: usize::MAX,
            max_iterations: 100,
            cost_tolerance: 1e-10,
            relative_cost_tolerance: 0.0,
            step_tolerance: 0.0,
        }
    }
}

/// `JᵀJ`, `Jᵀr` and the cost `|r|²` at one point.
#[derive(Debug, Clone)]
pub struct NormalEquations<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    pub jtj: OMatrix<f64, D, D>,
    pub jtr: OVector<f64, D>,
    pub cost: f64,
}

/// A least-squares problem as the kernel sees it.
pub trait LsqProblem<D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    type Point: Clone;
    type Error;

    /// The normal equations at `x`. The kernel calls this at the start and after every accepted
    /// step; a problem whose weights depend on the point re-evaluates them here.
    fn linearize(&mut self, x: &Self::Point) -> Result<NormalEquations<D>, Self::Error>;

    /// The cost at a trial point, judged with the weights of the last linearisation. `None`
    /// when the point leaves the model's domain (a failed step, not an error).
    fn trial_cost(&self, x: &Self::Point) -> Option<f64>;

    /// `x` moved by `step`.
    fn apply(&self, x: &Self::Point, step: &OVector<f64, D>) -> Self::Point;
}

/// Why the kernel stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// A step (predicted or taken) changed the cost or the point by less than the tolerances.
    Converged,
    /// No damping gives a step that lowers the cost: the minimum to working precision.
    NoDescent,
    /// The damped system could not be factored even with the largest damping.
    Singular,
    /// `max_iterations` accepted steps.
    IterationLimit,
}

impl Stop {
    /// Converged or at the minimum to working precision.
    pub fn converged(self) -> bool {
        matches!(self, Stop::Converged | Stop::NoDescent)
    }
}

/// The result of [`minimize`].
#[derive(Debug, Clone)]
pub struct LsqOutcome<X, D: Dim>
where
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    pub point: X,
    /// The normal equations at `point`.
    pub normal: NormalEquations<D>,
    /// Steps tried (accepted or not).
    pub attempts: usize,
    /// Trial-cost evaluations plus linearisations.
    pub evaluations: usize,
    pub stop: Stop,
}

/// Minimises `problem` from `start`.
pub fn minimize<D, P>(
    problem: &mut P,
    start: P::Point,
    settings: &LsqSettings,
) -> Result<LsqOutcome<P::Point, D>, P::Error>
where
    D: Dim,
    P: LsqProblem<D>,
    DefaultAllocator: Allocator<D, D> + Allocator<D>,
{
    let mut x = start;
    let mut normal = problem.linearize(&x)?;
    let n = normal.jtr.len();
    let mut lambda = settings.initial_lambda;
    let mut evaluations = 1;
    let mut attempts = 0;
    let mut accepted = 0;
    let mut rejections = 0;
    let finish = |x, normal, attempts, evaluations, stop| {
        Ok(LsqOutcome {
            point: x,
            normal,
            attempts,
            evaluations,
            stop,
        })
    };
    if n == 0 {
        return finish(x, normal, attempts, evaluations, Stop::Converged);
    }
    loop {
        if accepted >= settings.max_iterations {
            return finish(x, normal, attempts, evaluations, Stop::IterationLimit);
        }
        attempts += 1;
        let mut damped = normal.jtj.clone();
        match settings.damping {
            Damping::Marquardt => {
                for i in 0..n {
                    // A column without effect still gets a positive diagonal.
                    damped[(i, i)] += lambda * normal.jtj[(i, i)].max(f64::MIN_POSITIVE);
                }
            }
            Damping::Levenberg => {
                let typical = (normal.jtj.trace() / n as f64).max(f64::MIN_POSITIVE);
                for i in 0..n {
                    damped[(i, i)] += lambda * typical;
                }
            }
        }
        let Some(chol) = damped.cholesky() else {
            lambda *= 10.0;
            rejections += 1;
            if lambda > settings.max_lambda || rejections >= settings.max_rejections {
                return finish(x, normal, attempts, evaluations, Stop::Singular);
            }
            continue;
        };
        let step = -chol.solve(&normal.jtr);
        // Decrease of the cost the linear model predicts for this step.
        let predicted = -(2.0 * step.dot(&normal.jtr) + (&normal.jtj * &step).dot(&step));
        if predicted.is_nan() || predicted <= settings.cost_tolerance {
            return finish(x, normal, attempts, evaluations, Stop::Converged);
        }
        let trial = problem.apply(&x, &step);
        evaluations += 1;
        match problem.trial_cost(&trial) {
            Some(c) if c.is_finite() && c < normal.cost => {
                let decrease = normal.cost - c;
                let ratio = decrease / predicted;
                let converged = decrease <= settings.cost_tolerance
                    || decrease <= settings.relative_cost_tolerance * normal.cost
                    || step.norm() < settings.step_tolerance;
                x = trial;
                normal = problem.linearize(&x)?;
                evaluations += 1;
                accepted += 1;
                rejections = 0;
                lambda = match settings.damping {
                    Damping::Marquardt if ratio > 0.75 => lambda / 3.0,
                    Damping::Marquardt if ratio < 0.25 => lambda * 2.0,
                    Damping::Marquardt => lambda,
                    Damping::Levenberg => lambda * 0.1,
                }
                .max(settings.min_lambda);
                if converged {
                    return finish(x, normal, attempts, evaluations, Stop::Converged);
                }
            }
            _ => {
                lambda *= 10.0;
                rejections += 1;
                if lambda > settings.max_lambda || rejections >= settings.max_rejections {
                    return finish(x, normal, attempts, evaluations, Stop::NoDescent);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector, Dyn, Matrix2, Vector2, U2};

    /// Rosenbrock as least squares: r = (10 (y - x²), 1 - x).
    struct Rosenbrock;

    impl LsqProblem<U2> for Rosenbrock {
        type Point = Vector2<f64>;
        type Error = ();
        fn linearize(&mut self, p: &Vector2<f64>) -> Result<NormalEquations<U2>, ()> {
            let r = Vector2::new(10.0 * (p.y - p.x * p.x), 1.0 - p.x);
            let j = Matrix2::new(-20.0 * p.x, 10.0, -1.0, 0.0);
            Ok(NormalEquations {
                jtj: j.transpose() * j,
                jtr: j.transpose() * r,
                cost: r.norm_squared(),
            })
        }
        fn trial_cost(&self, p: &Vector2<f64>) -> Option<f64> {
            Some((10.0 * (p.y - p.x * p.x)).powi(2) + (1.0 - p.x).powi(2))
        }
        fn apply(&self, p: &Vector2<f64>, s: &Vector2<f64>) -> Vector2<f64> {
            p + s
        }
    }

    #[test]
    fn both_dampings_find_the_rosenbrock_minimum() {
        for damping in [Damping::Marquardt, Damping::Levenberg] {
            let settings = LsqSettings {
                damping,
                max_iterations: 500,
                cost_tolerance: 1e-30,
                ..LsqSettings::default()
            };
            let out = minimize(&mut Rosenbrock, Vector2::new(-1.2, 1.0), &settings).unwrap();
            assert!(out.stop.converged(), "{damping:?}: {:?}", out.stop);
            assert!(
                (out.point - Vector2::new(1.0, 1.0)).norm() < 1e-6,
                "{damping:?}"
            );
        }
    }

    /// A linear problem `A x = b` in dynamic size: one Gauss-Newton step solves it.
    struct Linear {
        a: DMatrix<f64>,
        b: DVector<f64>,
    }

    impl LsqProblem<Dyn> for Linear {
        type Point = DVector<f64>;
        type Error = ();
        fn linearize(&mut self, x: &DVector<f64>) -> Result<NormalEquations<Dyn>, ()> {
            let r = &self.a * x - &self.b;
            Ok(NormalEquations {
                jtj: self.a.transpose() * &self.a,
                jtr: self.a.transpose() * &r,
                cost: r.norm_squared(),
            })
        }
        fn trial_cost(&self, x: &DVector<f64>) -> Option<f64> {
            Some((&self.a * x - &self.b).norm_squared())
        }
        fn apply(&self, x: &DVector<f64>, s: &DVector<f64>) -> DVector<f64> {
            x + s
        }
    }

    #[test]
    fn a_linear_problem_is_solved_and_an_empty_one_is_converged() {
        let a = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1000.0, 1.0, 1.0]);
        let b = DVector::from_vec(vec![1.0, 2.0, 3.0]);
        let mut p = Linear { a, b };
        let out = minimize(&mut p, DVector::zeros(2), &LsqSettings::default()).unwrap();
        assert!(out.stop.converged());
        let exact = (p.a.transpose() * &p.a)
            .cholesky()
            .unwrap()
            .solve(&(p.a.transpose() * &p.b));
        assert!((out.point - exact).norm() < 1e-8);

        let mut empty = Linear {
            a: DMatrix::zeros(3, 0),
            b: DVector::zeros(3),
        };
        let out = minimize(&mut empty, DVector::zeros(0), &LsqSettings::default()).unwrap();
        assert_eq!(out.stop, Stop::Converged);
    }

    /// A trial that always leaves the domain ends as `NoDescent`, never loops.
    struct NoWay;

    impl LsqProblem<U2> for NoWay {
        type Point = Vector2<f64>;
        type Error = ();
        fn linearize(&mut self, _: &Vector2<f64>) -> Result<NormalEquations<U2>, ()> {
            Ok(NormalEquations {
                jtj: Matrix2::identity(),
                jtr: Vector2::new(1.0, 1.0),
                cost: 1.0,
            })
        }
        fn trial_cost(&self, _: &Vector2<f64>) -> Option<f64> {
            None
        }
        fn apply(&self, p: &Vector2<f64>, s: &Vector2<f64>) -> Vector2<f64> {
            p + s
        }
    }

    #[test]
    fn no_acceptable_step_is_no_descent() {
        let settings = LsqSettings {
            max_rejections: 30,
            cost_tolerance: 0.0,
            ..LsqSettings::default()
        };
        let out = minimize(&mut NoWay, Vector2::zeros(), &settings).unwrap();
        assert_eq!(out.stop, Stop::NoDescent);
        assert!(out.attempts <= 30);
    }
}
