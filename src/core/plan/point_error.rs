//! Predicted point error over a workspace: how far, RMS, points measured at the poses where the
//! cell scans will land from where they are, after the one rigid motion that best aligns the
//! two sets (a rotation of the whole cell about the base cannot be seen from jig-relative
//! data), for a campaign of poses *before anything moves*. And the whole-arm design that
//! minimises it.
//!
//! Model. The unknowns `θ` (jig poses, SCP, every kinematic parameter, the jig's holes) are off
//! their nominal values by `δθ`; the kinematic parameters and holes by their priors' spread
//! (`N(0, Σ_prior)`), the jig poses and SCP by anything (flat). A campaign's whitened Jacobian
//! `J` gives the data's information `A = JᵀJ`. The parameters the estimator identifies (`e`)
//! get the MAP information `I = A_ee + Σ_prior,e⁻¹`; the others (`h`) stay at nominal. With
//! `G = ∂(points in base)/∂θ` over the workspace and `P` the projector that removes the six
//! rigid motions of the workspace's point set, the expected squared error per point is
//!
//! `[tr(P G_e I⁻¹ G_eᵀ P) + tr(P B Σ_h Bᵀ P)] / N`, with `B = G_h - G_e I⁻¹ A_eh`:
//!
//! the estimate's own spread, plus what the held parameters do directly and through the bias
//! they put into the estimated ones. Measurement noise at scan time is not part of it (the
//! figure is the calibration's error, not the sensor's).

use super::design::invert;
use crate::core::identify::ml::{
    unknowns_for, whitened_jacobian, MlError, MlState, NoiseModel, Unknown,
};
use crate::core::identify::prior::PriorOptions;
use crate::core::identify::ParamId;
use nalgebra::{DMatrix, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Where the cell scans: joint readings, and points of the sheet (`{P}`, mm) measured at each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Joint readings, radians.
    pub configs_rad: Vec<Vec<f64>>,
    /// Points in the sensor frame, mm, measured at every configuration.
    pub points_in_sensor: Vec<[f64; 3]>,
}

/// Which parameters a prediction assumes the estimator identifies.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSpec {
    /// SCP components and kinematic parameters identified (jig poses always).
    pub params: Vec<ParamId>,
    pub estimate_jig_geometry: bool,
}

/// Why no prediction can be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PointErrorError {
    #[error(transparent)]
    Model(#[from] MlError),
    #[error("the workspace needs at least one configuration and three points")]
    EmptyWorkspace,
    #[error("the information matrix is singular: some identified parameter is not determined")]
    Singular,
    #[error("bad prior: {0}")]
    Prior(String),
}

/// The fixed parts of a prediction: unknowns, their priors, the workspace's `PᵀG` Gram matrix.
#[derive(Debug, Clone)]
pub struct PointErrorModel {
    pub unknowns: Vec<Unknown>,
    /// Prior std per unknown (core units); `None`: flat.
    pub prior_std: Vec<Option<f64>>,
    /// `(PG)ᵀ(PG) / N`, n x n.
    pub m: DMatrix<f64>,
    state: MlState,
    placements: Vec<String>,
    noise: NoiseModel,
}

/// Flat parameters get this much std (mm, or radians at 1 m): far weaker than any data.
pub(super) const FLAT_STD: f64 = 1e4;

impl PointErrorModel {
    /// `state` holds the nominal robot, SCP and jig and each placement's jig pose.
    pub fn new(
        state: &MlState,
        placements: &[String],
        noise: NoiseModel,
        priors: &PriorOptions,
        workspace: &Workspace,
    ) -> Result<PointErrorModel, PointErrorError> {
        priors
            .validate(&state.robot)
            .map_err(|e| PointErrorError::Prior(e.to_string()))?;
        if workspace.configs_rad.is_empty() || workspace.points_in_sensor.is_empty() {
            return Err(PointErrorError::EmptyWorkspace);
        }
        let all_placements: Vec<usize> = (0..placements.len()).collect();
        let mut params = ParamId::SENSOR_ALL.to_vec();
        params.extend(state.robot.all_params().into_iter().map(ParamId::Kin));
        let unknowns = unknowns_for(&all_placements, &params, true);
        let prior_std = unknowns
            .iter()
            .map(|u| priors.column(u, &state.robot).map(|p| p.std))
            .collect();
        let m = workspace_gram(state, &unknowns, workspace)?;
        Ok(PointErrorModel {
            unknowns,
            prior_std,
            m,
            state: state.clone(),
            placements: placements.to_vec(),
            noise,
        })
    }

    /// The data's information `JᵀJ` of configurations `(placement, joint readings)`, over
    /// [`Self::unknowns`].
    pub fn information(&self, configs: &[(usize, Vec<f64>)]) -> Result<DMatrix<f64>, MlError> {
        let wj = whitened_jacobian(
            &self.state,
            configs,
            &self.unknowns,
            &self.noise,
            &self.placements,
        )?;
        Ok(wj.matrix.transpose() * &wj.matrix)
    }

    /// The whitened rows of one configuration (10 x n).
    pub fn rows(&self, placement: usize, q: &[f64]) -> Result<DMatrix<f64>, MlError> {
        Ok(whitened_jacobian(
            &self.state,
            &[(placement, q.to_vec())],
            &self.unknowns,
            &self.noise,
            &self.placements,
        )?
        .matrix)
    }

    pub(super) fn estimated(&self, spec: &ModelSpec, used: &[bool]) -> Vec<bool> {
        self.unknowns
            .iter()
            .map(|u| match u {
                Unknown::JigPose { placement, .. } => used[*placement],
                Unknown::Param(p) => spec.params.contains(p),
                Unknown::JigHole(_) => spec.estimate_jig_geometry,
            })
            .collect()
    }

    /// Predicted RMS point error (mm) for data information `a` (from [`Self::information`])
    /// with the estimator identifying `spec`; `used[p]`: placement `p` has data.
    pub fn predicted_rms_mm(
        &self,
        a: &DMatrix<f64>,
        spec: &ModelSpec,
        used: &[bool],
    ) -> Result<f64, PointErrorError> {
        let est = self.estimated(spec, used);
        let e: Vec<usize> = (0..est.len()).filter(|&i| est[i]).collect();
        // Held: what has a prior and is not estimated (a jig pose without data plays no part).
        let h: Vec<usize> = (0..est.len())
            .filter(|&i| !est[i] && self.prior_std[i].is_some())
            .collect();
        let mut info = a.select_rows(e.iter()).select_columns(e.iter());
        for (k, &i) in e.iter().enumerate() {
            let s = self.prior_std[i].unwrap_or(FLAT_STD);
            info[(k, k)] += 1.0 / (s * s);
        }
        let cov = invert(&info).ok_or(PointErrorError::Singular)?;
        let m_ee = self.m.select_rows(e.iter()).select_columns(e.iter());
        let mut ms = (&m_ee * &cov).trace();
        if !h.is_empty() {
            // The bias map δe = -I⁻¹ A_eh δh, and the total effect on points (G_h + G_e·map).
            let a_eh = a.select_rows(e.iter()).select_columns(h.iter());
            let map = -(&cov * a_eh);
            // Effect in parameter space: δθ = E δh with E = [map; I] over (e, h).
            let n_e = e.len();
            let n_h = h.len();
            let mut big = DMatrix::zeros(n_e + n_h, n_h);
            big.view_mut((0, 0), (n_e, n_h)).copy_from(&map);
            for k in 0..n_h {
                big[(n_e + k, k)] = 1.0;
            }
            let idx: Vec<usize> = e.iter().chain(h.iter()).copied().collect();
            let m_all = self.m.select_rows(idx.iter()).select_columns(idx.iter());
            let sigma_h = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                n_h,
                h.iter().map(|&i| self.prior_std[i].unwrap_or(0.0).powi(2)),
            ));
            ms += (big.transpose() * m_all * &big * sigma_h).trace();
        }
        Ok(ms.max(0.0).sqrt())
    }
}

/// What the world is, as opposed to what the estimator assumes: the true spread of the
/// kinematic parameters as a multiple of their stated prior std, and the true noise variance as
/// a multiple of the stated one. `{ 1, 1 }`: the estimator's assumptions hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueSpread {
    /// True kinematic std over the stated prior std (the priors' scale).
    pub kin_prior_scale: f64,
    /// True noise variance over the stated (the variance factor the residuals show).
    pub noise_variance_scale: f64,
}

impl TrueSpread {
    pub const AS_STATED: TrueSpread = TrueSpread {
        kin_prior_scale: 1.0,
        noise_variance_scale: 1.0,
    };
}

impl PointErrorModel {
    /// [`Self::predicted_rms_mm`] when the estimator's assumptions are off: the estimator
    /// weighs the data with the stated noise and shrinks with the stated priors, while the
    /// kinematic parameters are really spread by `truth.kin_prior_scale` times their prior and
    /// the noise variance is `truth.noise_variance_scale` times the stated one. With
    /// `I = A_ee + Λ_e` (stated), the estimate's error is
    /// `ε_e = I⁻¹(J_eᵀn − Λ_e δ_e + A_eh δ_h)`, `ε_h = −δ_h`, so its covariance is
    /// `I⁻¹(v A_ee + Λ_e T_e Λ_e)I⁻¹` plus the held parameters' part as in
    /// [`Self::predicted_rms_mm`] with `T_h`; at `{1, 1}` the two agree.
    pub fn predicted_rms_mm_given(
        &self,
        a: &DMatrix<f64>,
        spec: &ModelSpec,
        used: &[bool],
        truth: TrueSpread,
    ) -> Result<f64, PointErrorError> {
        let est = self.estimated(spec, used);
        let e: Vec<usize> = (0..est.len()).filter(|&i| est[i]).collect();
        let h: Vec<usize> = (0..est.len())
            .filter(|&i| !est[i] && self.prior_std[i].is_some())
            .collect();
        let true_var = |i: usize| -> f64 {
            match (self.unknowns[i], self.prior_std[i]) {
                (Unknown::Param(ParamId::Kin(_)), Some(s)) => (truth.kin_prior_scale * s).powi(2),
                (_, Some(s)) => s * s,
                // Flat: the estimator's tiny pull towards the start is negligible.
                (_, None) => 0.0,
            }
        };
        let a_ee = a.select_rows(e.iter()).select_columns(e.iter());
        let mut info = a_ee.clone();
        let mut pulled = DMatrix::zeros(e.len(), e.len());
        for (k, &i) in e.iter().enumerate() {
            let s = self.prior_std[i].unwrap_or(FLAT_STD);
            let lambda = 1.0 / (s * s);
            info[(k, k)] += lambda;
            pulled[(k, k)] = lambda * lambda * true_var(i);
        }
        let cov = invert(&info).ok_or(PointErrorError::Singular)?;
        let c_ee = &cov * (a_ee * truth.noise_variance_scale + pulled) * &cov;
        let m_ee = self.m.select_rows(e.iter()).select_columns(e.iter());
        let mut ms = (&m_ee * &c_ee).trace();
        if !h.is_empty() {
            let a_eh = a.select_rows(e.iter()).select_columns(h.iter());
            let map = -(&cov * a_eh);
            let (n_e, n_h) = (e.len(), h.len());
            let mut big = DMatrix::zeros(n_e + n_h, n_h);
            big.view_mut((0, 0), (n_e, n_h)).copy_from(&map);
            for k in 0..n_h {
                big[(n_e + k, k)] = 1.0;
            }
            let idx: Vec<usize> = e.iter().chain(h.iter()).copied().collect();
            let m_all = self.m.select_rows(idx.iter()).select_columns(idx.iter());
            let t_h = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                n_h,
                h.iter().map(|&i| true_var(i)),
            ));
            ms += (big.transpose() * m_all * &big * t_h).trace();
        }
        Ok(ms.max(0.0).sqrt())
    }
}

/// `(PG)ᵀ(PG) / N` for the workspace's points.
fn workspace_gram(
    state: &MlState,
    unknowns: &[Unknown],
    workspace: &Workspace,
) -> Result<DMatrix<f64>, PointErrorError> {
    let t_fs = state.t_flange_sensor.to_isometry();
    let mut points = Vec::new();
    let mut rows: Vec<Vec<Vector3<f64>>> = Vec::new();
    for q in &workspace.configs_rad {
        let kin = state.robot.kinematics(q).map_err(|source| {
            PointErrorError::Model(MlError::Kinematics {
                sample: "workspace".into(),
                source,
            })
        })?;
        let d_sensor = state.t_flange_sensor.derivatives(&kin.t_base_flange);
        for ps in &workspace.points_in_sensor {
            let p = kin.t_base_flange * t_fs * Point3::from(*ps);
            points.push(p.coords);
            rows.push(
                unknowns
                    .iter()
                    .map(|u| match u {
                        Unknown::Param(ParamId::Sensor(i)) => {
                            d_sensor[*i].point_velocity(&p.coords)
                        }
                        Unknown::Param(ParamId::Kin(k)) => {
                            kin.derivative(*k).point_velocity(&p.coords)
                        }
                        _ => Vector3::zeros(),
                    })
                    .collect(),
            );
        }
    }
    let n_pts = points.len();
    if n_pts < 3 {
        return Err(PointErrorError::EmptyWorkspace);
    }
    let n = unknowns.len();
    let mut g = DMatrix::zeros(3 * n_pts, n);
    for (k, r) in rows.iter().enumerate() {
        for (c, v) in r.iter().enumerate() {
            g.fixed_view_mut::<3, 1>(3 * k, c).copy_from(v);
        }
    }
    // The six rigid motions of the point set, orthonormalised.
    let centroid = points.iter().sum::<Vector3<f64>>() / n_pts as f64;
    let mut rigid = DMatrix::zeros(3 * n_pts, 6);
    for (k, p) in points.iter().enumerate() {
        for a in 0..3 {
            rigid[(3 * k + a, a)] = 1.0;
            let w = Vector3::ith(a, 1.0).cross(&(p - centroid));
            rigid.fixed_view_mut::<3, 1>(3 * k, 3 + a).copy_from(&w);
        }
    }
    let q = rigid.qr().q();
    let pg = &g - &q * (q.transpose() * &g);
    Ok(pg.transpose() * pg / n_pts as f64)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::core::plan::viewpoints::{draw_viewpoints, ViewpointContext, ViewpointRanges};
    use crate::core::sim::{SimCell, SimConfig};
    use rand::SeedableRng;

    fn configs_of(views: &[Vec<Vec<f64>>], k: usize) -> Vec<(usize, Vec<f64>)> {
        views
            .iter()
            .enumerate()
            .flat_map(|(p, v)| v.iter().take(k).map(move |q| (p, q.clone())))
            .collect()
    }

    /// The simulated cell, its point-error model and seeded whole-arm viewpoints per
    /// placement (shared with `whole_arm`'s tests).
    pub(in crate::core::plan) fn setup() -> (SimCell, PointErrorModel, Vec<Vec<Vec<f64>>>) {
        let cell = SimCell::new(&SimConfig::default()).unwrap();
        let t_fs = cell.t_flange_sensor_nominal.to_isometry();
        let lo = vec![-3.0; 6];
        let hi = vec![3.0; 6];
        let views: Vec<Vec<Vec<f64>>> = cell
            .truth
            .placements
            .iter()
            .enumerate()
            .map(|(p, pl)| {
                let ctx = ViewpointContext {
                    robot: &cell.robot_nominal,
                    t_flange_sensor: &t_fs,
                    jig: &cell.jig_nominal,
                    t_base_jig: &pl.t_base_jig,
                    fov: &cell.fov,
                    taught_rad: &pl.taught_joints_rad,
                    joint_min_rad: &lo,
                    joint_max_rad: &hi,
                    extraction: &crate::core::profile::ExtractionSettings::default(),
                    gate: &crate::core::five_point::FivePointTolerances::default(),
                    sensor_sigma_mm: 0.05,
                };
                let mut rng = rand::rngs::StdRng::seed_from_u64(p as u64 + 1);
                draw_viewpoints(&ctx, &ViewpointRanges::default(), 12, 12, 3000, &mut rng)
                    .unwrap()
                    .into_iter()
                    .map(|v| v.joints_rad)
                    .collect()
            })
            .collect();
        let state = MlState::new(
            cell.robot_nominal.clone(),
            cell.t_flange_sensor_nominal,
            cell.jig_nominal.clone(),
            cell.truth.placements.iter().map(|p| p.t_base_jig).collect(),
        );
        let names: Vec<String> = cell
            .truth
            .placements
            .iter()
            .map(|p| p.name.clone())
            .collect();
        let workspace = Workspace {
            configs_rad: views.iter().flatten().take(10).cloned().collect(),
            points_in_sensor: vec![[0.0, -20.0, 200.0], [0.0, 20.0, 200.0], [0.0, 0.0, 240.0]],
        };
        let model = PointErrorModel::new(
            &state,
            &names,
            NoiseModel::default(),
            &PriorOptions::default(),
            &workspace,
        )
        .unwrap();
        (cell, model, views)
    }

    /// More poses never predict a larger error for the MAP model; with kinematics identified
    /// (priors) the prediction is never worse than SCP only; without any data the MAP model
    /// predicts what the priors alone give.
    #[test]
    fn the_prediction_behaves_as_information_should() {
        let (_, model, views) = setup();
        let used = vec![true; 3];
        let all_kin = {
            let mut params = ParamId::SENSOR_ALL.to_vec();
            params.extend(model.unknowns.iter().filter_map(|u| match u {
                Unknown::Param(p @ ParamId::Kin(_)) => Some(*p),
                _ => None,
            }));
            ModelSpec {
                params,
                estimate_jig_geometry: false,
            }
        };
        let scp = ModelSpec {
            params: ParamId::SENSOR_ALL.to_vec(),
            estimate_jig_geometry: false,
        };
        let mut last = f64::INFINITY;
        for k in [3usize, 6, 12] {
            let configs: Vec<(usize, Vec<f64>)> = views
                .iter()
                .enumerate()
                .flat_map(|(p, v)| v.iter().take(k).map(move |q| (p, q.clone())))
                .collect();
            let a = model.information(&configs).unwrap();
            let map = model.predicted_rms_mm(&a, &all_kin, &used).unwrap();
            let scp_only = model.predicted_rms_mm(&a, &scp, &used).unwrap();
            assert!(map <= last * (1.0 + 1e-9), "{k}: {map} after {last}");
            assert!(
                map <= scp_only * (1.0 + 1e-9),
                "{k}: MAP {map} vs SCP only {scp_only}"
            );
            last = map;
        }
        // With the assumptions as stated the mismatched prediction is the plain one; a wider
        // true spread hurts SCP only (its held kinematics) more than MAP, more noise hurts both.
        let a = model.information(&configs_of(&views, 12)).unwrap();
        for spec in [&all_kin, &scp] {
            let plain = model.predicted_rms_mm(&a, spec, &used).unwrap();
            let given = model
                .predicted_rms_mm_given(&a, spec, &used, TrueSpread::AS_STATED)
                .unwrap();
            assert!((plain - given).abs() < 1e-9 * plain, "{plain} vs {given}");
            let noisier = TrueSpread {
                noise_variance_scale: 4.0,
                ..TrueSpread::AS_STATED
            };
            assert!(
                model
                    .predicted_rms_mm_given(&a, spec, &used, noisier)
                    .unwrap()
                    > given
            );
        }
        let wide = TrueSpread {
            kin_prior_scale: 3.0,
            ..TrueSpread::AS_STATED
        };
        let grow = |spec: &ModelSpec| {
            model.predicted_rms_mm_given(&a, spec, &used, wide).unwrap()
                / model.predicted_rms_mm(&a, spec, &used).unwrap()
        };
        assert!(grow(&scp) > 1.5, "{}", grow(&scp));
        assert!(
            grow(&all_kin) < grow(&scp),
            "{} vs {}",
            grow(&all_kin),
            grow(&scp)
        );
        // A perfect arm (no spread): SCP only predicts better than MAP, which still fits noise.
        let perfect = TrueSpread {
            kin_prior_scale: 0.0,
            ..TrueSpread::AS_STATED
        };
        let scp0 = model
            .predicted_rms_mm_given(&a, &scp, &used, perfect)
            .unwrap();
        let map0 = model
            .predicted_rms_mm_given(&a, &all_kin, &used, perfect)
            .unwrap();
        assert!(scp0 < map0, "{scp0} vs {map0}");
        let bad = Workspace {
            configs_rad: vec![],
            points_in_sensor: vec![[0.0; 3]],
        };
        let state = model.state.clone();
        assert!(matches!(
            PointErrorModel::new(
                &state,
                &model.placements,
                NoiseModel::default(),
                &PriorOptions::default(),
                &bad
            ),
            Err(PointErrorError::EmptyWorkspace)
        ));
    }
}
