//! The campaign in memory (mirrors of `campaign.json` and of the journal, `samples.jsonl`) and the decisions
//! that only read it: which pose is next, whether a placement still needs its plan, where a
//! resume goes.

use crate::core::data::Sample;
use crate::daemon::api::{CampaignStatus, Phase, Prediction};
use crate::daemon::config::{PoseSource, Settings};
use crate::daemon::store::CampaignRecord;
use crate::format::dataset::{Dataset, SampleExtras};
use crate::solve::SamplePose;
use std::collections::BTreeSet;

pub struct Current {
    pub record: CampaignRecord,
    pub dataset: Dataset,
    /// The jig pose the quality gate found for each sample of `dataset` (same order); `None`
    /// for samples read back from disk, whose poses the solve computes again.
    pub poses: Vec<Option<SamplePose>>,
    /// The latest accuracy prediction of the plan (none before the preflight, nor after a
    /// restart until the next one).
    pub prediction: Option<Prediction>,
    /// Placements whose measured jig pose has been predicted from (listed poses only).
    pub predicted: BTreeSet<usize>,
}

impl Current {
    /// Every placement's planned poses, joints in degrees, as the planner takes them.
    pub fn planned_poses_deg(&self) -> Vec<Vec<Vec<f64>>> {
        self.record
            .plan
            .iter()
            .map(|p| p.poses_deg.clone())
            .collect()
    }

    pub fn new(record: CampaignRecord, dataset: Dataset) -> Self {
        let poses = vec![None; dataset.data.samples.len()];
        Current {
            record,
            dataset,
            poses,
            prediction: None,
            predicted: BTreeSet::new(),
        }
    }

    fn has_sample(&self, id: &str) -> bool {
        self.dataset.data.samples.iter().any(|s| s.id == id)
    }

    fn is_done(&self, id: &str) -> bool {
        self.has_sample(id) || self.record.skipped.iter().any(|s| s.id == id)
    }

    /// Whether the current placement is generated, has its taught pose measured, and still
    /// lacks the poses the planner adds (`daemon::plan`).
    pub fn needs_plan(&self, settings: &Settings) -> bool {
        let p = self.record.placement;
        let Some(PoseSource::Generated(g)) = settings
            .campaigns
            .get(&self.record.name)
            .and_then(|c| c.get(p))
            .map(|s| &s.poses)
        else {
            return false;
        };
        self.record
            .plan
            .get(p)
            .is_some_and(|pl| pl.poses_deg.len() < g.count)
            && self.dataset.data.samples_of(p).next().is_some()
    }

    /// Whether the current placement lists its poses, has its first sample (which located the
    /// jig) and has not been predicted from yet (`predict`).
    pub fn needs_prediction(&self, settings: &Settings) -> bool {
        let p = self.record.placement;
        let listed = matches!(
            settings
                .campaigns
                .get(&self.record.name)
                .and_then(|c| c.get(p))
                .map(|s| &s.poses),
            Some(PoseSource::Explicit(_))
        );
        listed && !self.predicted.contains(&p) && self.dataset.data.samples_of(p).next().is_some()
    }

    /// The next pose of the current placement not yet measured or skipped.
    pub fn next_pose(&self) -> Option<usize> {
        let p = self.record.placement;
        (0..self.record.plan.get(p)?.poses_deg.len())
            .find(|k| !self.is_done(&self.record.sample_id(p, *k)))
    }

    /// Where `resume` goes. The controller's state is unknown after a fault or a restart: it
    /// is all checked again (preflight) before anything moves. Only a campaign with nothing
    /// left to measure goes straight back to its identification.
    pub fn resume_phase(&self) -> Phase {
        let last = self.record.placement + 1 >= self.record.plan.len();
        if last && self.next_pose().is_none() {
            Phase::Identifying
        } else {
            Phase::Preflight
        }
    }

    /// Adds a sample saved to the journal, its extras beside it (index for index).
    pub fn push_sample(&mut self, sample: Sample, extras: SampleExtras) {
        let samples = &mut self.dataset.data.samples;
        samples.push(sample);
        let before = samples.len() - 1;
        self.dataset
            .extras
            .samples
            .resize(before, SampleExtras::default());
        self.dataset.extras.samples.push(extras);
    }

    /// Takes back the last sample, `id`, whose journal line did not reach the disk (`pending`):
    /// the pose is then measured again, as one never measured.
    pub fn drop_unsaved(&mut self, id: &str) {
        let samples = &mut self.dataset.data.samples;
        if samples.last().is_some_and(|s| s.id == id) {
            samples.pop();
            let n = samples.len();
            self.dataset.extras.samples.truncate(n);
            self.poses.truncate(n);
        }
    }

    /// Records a sample's jig pose as the gate found it (the list may be short after a
    /// restart: samples read back have none).
    pub fn push_pose(&mut self, pose: SamplePose) {
        let before = self.dataset.data.samples.len().saturating_sub(1);
        self.poses.resize(before, None);
        self.poses.push(Some(pose));
    }

    /// The placement the status names: the one being measured, or, while the campaign waits
    /// for the jig, the one the jig must be moved to (`continue` measures it).
    pub fn shown_placement(&self) -> usize {
        let r = &self.record;
        if r.phase == Phase::WaitingForJig && r.placement + 1 < r.plan.len() {
            r.placement + 1
        } else {
            r.placement
        }
    }

    pub fn status(&self) -> CampaignStatus {
        let r = &self.record;
        let shown = self.shown_placement();
        CampaignStatus {
            id: r.id.clone(),
            name: r.name.clone(),
            phase: r.phase,
            placement: shown,
            placement_name: r
                .plan
                .get(shown)
                .map(|p| p.name.clone())
                .unwrap_or_default(),
            placements: r.plan.len(),
            samples: self.dataset.data.samples.len(),
            planned: r.planned(),
            reason: r.reason.clone(),
            prediction: self.prediction.clone().map(Box::new),
        }
    }
}
