//! Pose planning: candidate configurations around each taught pose, the selection that
//! minimises the predicted uncertainty of the SCP, and the order that keeps travel short.
//!
//! - [`candidates`]: candidate poses within the limits that the nominal model predicts to see
//!   all five strings with a margin; the short-travel order.
//! - [`design`]: greedy + exchange selection, A-optimal (mm², angles at a lever arm) or
//!   D_s-optimal, on whitened Jacobian blocks with the jig poses marginalised.
//! - [`predict`]: the predicted std of every identified parameter, the conditioning, what the
//!   poses cannot determine, the target check.
//! - [`viewpoints`]: whole-arm candidates, viewpoints around the jig reached by inverse
//!   kinematics of the nominal model (every joint moves).
//! - [`point_error`]: the predicted point error over a workspace (after the best rigid
//!   alignment) of any campaign and model, MAP priors included.
//! - [`point_error_quantile`]: its 90 % quantile over cells drawn from the priors (and noise
//!   draws), the figure `scpcal plan` states a target is reached at.
//! - [`model_choice`]: which kinematic parameters a solve identifies, chosen by the point
//!   error each model is predicted to leave, with the priors' and noise's scale estimated from
//!   the residuals (empirical Bayes).
//! - [`whole_arm`]: the `scp-and-kinematics` design minimising it over viewpoint candidates,
//!   and the campaign size that reaches a target.
//! - [`point_plan`]: the `scp-and-kinematics` objective inside the planner: the selection
//!   minimising the point error over the configured workspace, and the campaign size that
//!   reaches `target_point_error_mm`.
//! - [`workspace`]: the `scp-and-kinematics` workspace as a box in the base frame: scan poses
//!   drawn in it and reached by inverse kinematics from the taught poses.
//! - [`planner`]: the whole pipeline ([`plan`]), and [`Prepared`] to evaluate any selection;
//!   its settings (`options`) and request (`request`) apart from the candidate draw (`draw`),
//!   the SCP criterion's design space (`scp_design`) and the selection and plan (`prepared`).
pub mod candidates;
pub mod design;
pub mod model_choice;
pub mod planner;
pub mod point_error;
pub mod point_error_quantile;
/// Inside the planner (it takes the [`PlanRequest`]); its path kept.
pub use planner::point_plan;
pub mod predict;
pub mod viewpoints;
pub mod whole_arm;
pub mod workspace;

pub use design::Criterion;
pub use planner::{
    plan, Objective, PlacementRequest, Plan, PlanError, PlanOptions, PlanRequest, PlannedPlacement,
    Prepared,
};
pub use predict::PlanPrediction;
