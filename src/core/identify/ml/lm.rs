//! Levenberg-Marquardt on the normal equations, with Marquardt's scaling (the damping is
//! proportional to the diagonal of `JᵀJ`, so millimetres and radians need no common scale).
//!
//! Why not the `levenberg-marquardt` crate, which the first version used: on the seed's
//! 21-sample problem one LM pass through the crate took 5.5 ms (and a solve 14.8 ms in
//! `cargo bench --bench ml`), half of it inside the crate's dense pivoted QR of the full
//! `m x n` Jacobian, repeated for every iteration; with this solver the whole solve takes
//! 0.9 ms. The problem's structure (each sample touches the global unknowns and its own
//! placement's jig pose only) lets `JᵀJ` be assembled block by block for a fraction of that,
//! and the
//! identifiability stage has already removed the directions that would make the normal
//! equations ill-conditioned. The QR-based analysis is kept where precision matters (the
//! rank test and the reported spectrum before the solve, see `observability`).

use super::model::{Linearization, Problem};
use super::unknowns::MlState;
use super::MlError;
use nalgebra::{DMatrix, DVector};

/// When to stop.
#[derive(Debug, Clone, Copy)]
pub(super) struct LmSettings {
    pub max_iterations: usize,
    /// Stop when a step would lower the cost (chi-square units: 1 = one standard deviation
    /// squared) by less than this.
    pub tolerance: f64,
}

pub(super) struct LmOutcome {
    pub state: MlState,
    /// The linearisation at `state` (its whiteners belong to the final estimate).
    pub linearization: Linearization,
    pub iterations: usize,
    pub evaluations: usize,
    /// `JᵀJ` at the final state.
    pub normal: DMatrix<f64>,
}

fn step_to(state: &MlState, problem: &Problem, step: &DVector<f64>) -> MlState {
    let mut out = state.clone();
    for (u, d) in problem.columns.iter().zip(step.iter()) {
        out.set(u, state.get(u) + d);
    }
    out
}

/// Minimises the problem's cost from `state` over `problem.columns`.
pub(super) fn minimize(
    problem: &Problem,
    mut state: MlState,
    settings: &LmSettings,
) -> Result<LmOutcome, MlError> {
    let n = problem.columns.len();
    let mut lin = problem.linearize(&state)?;
    let (mut jtj, mut jtr, mut cost) = problem.normal_equations(&lin.blocks);
    let mut lambda = 1e-4;
    let mut evaluations = 1;
    let mut iterations = 0;
    let mut converged = n == 0;
    while !converged && iterations < settings.max_iterations {
        iterations += 1;
        let mut damped = jtj.clone();
        for i in 0..n {
            // A column without effect still gets a positive diagonal.
            damped[(i, i)] += lambda * jtj[(i, i)].max(f64::MIN_POSITIVE);
        }
        let Some(chol) = damped.cholesky() else {
            lambda *= 10.0;
            if lambda > 1e16 {
                break;
            }
            continue;
        };
        let step = -chol.solve(&jtr);
        // Decrease of the cost the linear model predicts for this step.
        let predicted = -(2.0 * step.dot(&jtr) + (&jtj * &step).dot(&step));
        if predicted.is_nan() || predicted <= settings.tolerance {
            converged = true;
            break;
        }
        let trial = step_to(&state, problem, &step);
        evaluations += 1;
        // A step that loses a string (parallel to the sheet) is a step too far, not an error.
        match problem.cost(&trial, &lin.whiteners) {
            Ok(c) if c.is_finite() && c < cost => {
                let ratio = (cost - c) / predicted;
                let decrease = cost - c;
                state = trial;
                // Whiteners follow the estimate: the new linearisation evaluates them at it.
                lin = problem.linearize(&state)?;
                (jtj, jtr, cost) = problem.normal_equations(&lin.blocks);
                lambda = if ratio > 0.75 {
                    (lambda / 3.0).max(1e-12)
                } else if ratio < 0.25 {
                    lambda * 2.0
                } else {
                    lambda
                };
                converged = decrease <= settings.tolerance;
            }
            _ => {
                lambda *= 10.0;
                // No step makes the cost smaller: this is the minimum to working precision.
                converged = lambda > 1e16;
            }
        }
    }
    if !converged {
        return Err(MlError::NotConverged(format!(
            "no convergence after {iterations} iterations"
        )));
    }
    Ok(LmOutcome {
        state,
        linearization: lin,
        iterations,
        evaluations,
        normal: jtj,
    })
}
