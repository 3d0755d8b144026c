//! Beyond the binary choice (issue 26): MAP all with the kinematic priors at the evidence's
//! scale and at the bench's true scale (`--shrink`), and the leave-one-placement-out error over
//! a continuum of prior scales (`--lopo`), each against SCP only and MAP all on the same data.

use super::*;

/// `--lopo`: per cell (RMS over draws) SCP only, MAP all at prior scales, and what the
/// leave-one-placement-out error over that continuum would choose.
pub(crate) fn lopo_continuum(cells: std::ops::RangeInclusive<u64>, placements: usize, draws: u64) {
    const SCALES: [f64; 4] = [0.1, 0.3, 0.58, 1.0];
    println!("cell | SCP   MAP0.1 MAP0.3 MAP0.58 MAP1 | lopo-choice ratio | lopo2 (scp/map1) ratio | lopo figures (last draw)");
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let (mut worst, mut worst2) = (0.0f64, 0.0f64);
    let (mut fails, mut fails2) = (0, 0);
    for seed in cells {
        let b = Bench::new(seed, 1.0);
        let robot = &b.cell.robot_nominal;
        let all = vec![("all".to_string(), robot.all_params())];
        let mut c: Vec<Vec<f64>> = vec![Vec::new(); 7];
        let mut figs = Vec::new();
        for draw in 0..draws {
            let noise_seed = seed * 13 + 1000 * draw;
            let data = b.dataset(placements, noise_seed + placements as u64);
            let mut mm = vec![b.solved_mm(
                &data,
                &MlOptions {
                    estimate_jig_geometry: true,
                    ..MlOptions::default()
                },
            )];
            figs = Vec::new();
            for (k, &f) in SCALES.iter().enumerate() {
                let o = base(scaled_priors(f));
                mm.push(b.solved_mm(&data, &with_all(&o, robot)));
                let sel = select_kinematics(&data, &o, &all, 0.0).expect("lopo");
                if k == 0 {
                    figs.push(sel.scores[0].held_out_rms_mm.unwrap_or(f64::INFINITY));
                }
                figs.push(sel.scores[1].held_out_rms_mm.unwrap_or(f64::INFINITY));
            }
            let pick = (0..figs.len())
                .min_by(|&i, &j| figs[i].total_cmp(&figs[j]))
                .unwrap_or(0);
            let pick2 = if figs[4] < figs[0] { 4 } else { 0 };
            for k in 0..5 {
                c[k].push(mm[k]);
            }
            c[5].push(mm[pick]);
            c[6].push(mm[pick2]);
        }
        let f: Vec<f64> = c.iter().map(|v| rms(v)).collect();
        let better = f[0].min(f[4]);
        let (r, r2) = (f[5] / better, f[6] / better);
        worst = worst.max(r);
        worst2 = worst2.max(r2);
        fails += (r > 1.1) as usize;
        fails2 += (r2 > 1.1) as usize;
        println!(
            "{seed:>4} | {:.3} {:.3} {:.3} {:.3} {:.3} | {:.3} {r:.2} | {:.3} {r2:.2} | {:?}",
            f[0],
            f[1],
            f[2],
            f[3],
            f[4],
            f[5],
            f[6],
            figs.iter()
                .map(|x| (x * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        );
    }
    println!("worst ratio to the better of SCP only and MAP all: lopo over scales {worst:.2} ({fails} cells over 1.1), lopo scp/map {worst2:.2} ({fails2} over 1.1)");
}

/// `--shrink`: per cell (RMS over draws) SCP only, MAP all at the stated priors, today's
/// choice, and MAP all with the kinematic priors at the evidence's scale (shrinkage).
pub(crate) fn shrink_table(cells: std::ops::RangeInclusive<u64>, placements: usize, draws: u64) {
    println!("cell | SCP   MAP1  | choice ratio | MAP@s ratio | MAP@true-scale ratio | s (mean)");
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mut worst = [0.0f64; 3];
    let mut fails = [0usize; 3];
    let mut all: Vec<Vec<f64>> = vec![Vec::new(); 6];
    let n = cells.clone().count();
    for seed in cells {
        let b = Bench::new(seed, 1.0);
        let robot = &b.cell.robot_nominal;
        let opts = base(PriorOptions::default());
        let candidates = default_candidates(robot);
        let mut c: Vec<Vec<f64>> = vec![Vec::new(); 6];
        for draw in 0..draws {
            let noise_seed = seed * 13 + 1000 * draw;
            let data = b.dataset(placements, noise_seed + placements as u64);
            let scp = b.solved_mm(
                &data,
                &MlOptions {
                    estimate_jig_geometry: true,
                    ..MlOptions::default()
                },
            );
            let (ch, largest) =
                choose_by_predicted_error(&data, &opts, &candidates, DEFAULT_PREDICTED_GAIN)
                    .expect("choice");
            let map1 = b.of(&largest);
            let choice = if ch.chosen == 0 {
                scp
            } else if ch.chosen == ch.scores.len() - 1 {
                map1
            } else {
                let mut o = opts.clone();
                o.params
                    .extend(ch.chosen().kinematics.iter().map(|k| ParamId::Kin(*k)));
                b.solved_mm(&data, &o)
            };
            let sc = ch.spread.kin_prior_scale;
            let eb = b.solved_mm(&data, &with_all(&base(scaled_priors(sc)), robot));
            // The bench's DH errors are uniform within the stated std: their std is 1/sqrt(3)
            // of it, the scale a Bayesian told the truth would use.
            let true_scale = b.solved_mm(
                &data,
                &with_all(&base(scaled_priors(1.0 / 3f64.sqrt())), robot),
            );
            for (k, v) in [scp, map1, choice, eb, sc, true_scale]
                .into_iter()
                .enumerate()
            {
                c[k].push(v);
            }
        }
        let f: Vec<f64> = c.iter().map(|v| rms(v)).collect();
        let better = f[0].min(f[1]);
        let r = [f[2] / better, f[3] / better, f[5] / better];
        for k in 0..3 {
            worst[k] = worst[k].max(r[k]);
            fails[k] += (r[k] > 1.1) as usize;
        }
        for k in 0..4 {
            all[k].push(f[k]);
        }
        all[4].push(better);
        all[5].push(f[5]);
        println!(
            "{seed:>4} | {:.3} {:.3} | {:.3} {:.2} | {:.3} {:.2} | {:.3} {:.2} | {:.2}",
            f[0],
            f[1],
            f[2],
            r[0],
            f[3],
            r[1],
            f[5],
            r[2],
            c[4].iter().sum::<f64>() / c[4].len() as f64
        );
    }
    println!(
        "{placements}x15, {n} cells, {draws} draws: RMS over cells SCP {:.3} MAP1 {:.3} hindsight-better {:.3} choice {:.3} MAP@s {:.3} MAP@true-scale {:.3}",
        rms(&all[0]), rms(&all[1]), rms(&all[4]), rms(&all[2]), rms(&all[3]), rms(&all[5])
    );
    println!(
        "worst ratio to the better: choice {:.2} ({} cells > 1.1), MAP@s {:.2} ({} > 1.1), MAP@true-scale {:.2} ({} > 1.1)",
        worst[0], fails[0], worst[1], fails[1], worst[2], fails[2]
    );
}
