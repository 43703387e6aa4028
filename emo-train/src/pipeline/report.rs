//! The pipeline's report: `report.json` (typed: the policy stage's [`PolicyReport`] and the
//! model stage's [`TrainReport`] embedded as they are) and `report.md`, the same for people.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::Method;
use crate::eval::EvalReport;
use crate::model::train::TrainReport;
use crate::policy::PolicyReport;

/// `report.json`. The policy stage's report is flattened into it, so its keys (`method`,
/// `lambda`, `score`, `curve`, ...) sit at the top level beside the pipeline's own.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PipelineReport {
    /// The dataset's summary line.
    pub dataset: String,
    /// The policy stage: method, lambda, the score (mean of the last evaluations during
    /// training), the learning curve, parameter counts.
    #[serde(flatten)]
    pub policy: PolicyReport,
    /// The final evaluation of `agent.emo` through emo-core.
    pub final_eval: EvalReport,
    /// The model stage's report (tables 4 and 5), where it has one (not the ensemble).
    pub model_report: Option<TrainReport>,
    /// Seconds spent in the model stage by this process (a resumed stage counts from the
    /// resume).
    pub seconds_model: f64,
    /// Seconds spent in the policy stage, likewise.
    pub seconds_policy: f64,
    /// Seconds of the whole run, likewise.
    pub seconds_total: f64,
    /// The resolved config, TOML.
    pub config: String,
    /// The agent file.
    pub agent: PathBuf,
}

impl PipelineReport {
    /// The method (the policy stage always records it in a pipeline).
    pub fn method(&self) -> &'static str {
        Method::label(self.policy.method)
    }

    /// The mean of the last evaluations during training (normalised score where there is one).
    pub fn score(&self) -> Option<f64> {
        self.policy.score
    }
}

/// `report.md`.
pub fn markdown(r: &PipelineReport) -> String {
    let p = &r.policy;
    let opt = |s: Option<f64>| s.map(|v| format!("{v:.2}")).unwrap_or_else(|| "-".into());
    let mut md = format!("# emo pipeline: `{}`\n\n", r.method());
    md.push_str("| | |\n|---|---|\n");
    md.push_str(&format!(
        "| dataset | {} |\n| environment | {} |\n| lambda | {} |\n",
        r.dataset, p.env, p.lambda
    ));
    md.push_str(&format!(
        "| score (mean of the last {} evaluations) | {} |\n",
        p.score_last,
        opt(p.score)
    ));
    if let (Some(w), Some(last)) = (p.best_window, p.score) {
        md.push_str(&format!(
            "| best {} consecutive evaluations | {:.1} (evaluations {} to {}); the last {} are {:.1} below it |\n",
            w.len,
            w.mean,
            w.first + 1,
            w.first + w.len,
            w.len,
            w.mean - last
        ));
    }
    md.push_str(&format!(
        "| `agent.emo` through emo-core ({} episodes) | return {:.1} ± {:.1}, score {} ± {} |\n",
        r.final_eval.episodes,
        r.final_eval.return_mean,
        r.final_eval.return_std,
        opt(r.final_eval.score_mean),
        opt(r.final_eval.score_std)
    ));
    let t = &p.throughput;
    let rate = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.0}"));
    if let Some(m) = &r.model_report {
        md.push_str(&format!(
            "| model stage (this process) | warm-up {} steps/s, regularisation {} steps/s |\n",
            rate(m.warm_up.rate.per_second()),
            rate(m.regularise.rate.per_second())
        ));
    }
    md.push_str(&format!(
        "| throughput (this process) | {} SAC updates/s, {} rollout rows/s, {:.2} s an evaluation episode; seconds in updates {:.0}, rollouts {:.0}, evaluations {:.0} |\n",
        rate(t.updates_per_second()),
        rate(t.rollout_rows_per_second()),
        if t.eval_episodes > 0 { t.eval_seconds / t.eval_episodes as f64 } else { 0.0 },
        t.update_seconds,
        t.rollout_seconds,
        t.eval_seconds
    ));
    md.push_str(&format!(
        "| parameters | dynamics {}, actor {} |\n",
        p.model_parameters, p.actor_parameters
    ));
    md.push_str(&format!(
        "| SAC | {} updates, {} epochs, {} rollout rounds |\n",
        p.updates, p.epochs, p.rounds
    ));
    md.push_str(&format!(
        "| wall clock | model {:.0} s, policy {:.0} s, total {:.0} s |\n\n",
        r.seconds_model, r.seconds_policy, r.seconds_total
    ));
    if let Some(m) = &r.model_report {
        md.push_str("## Diagnostics (the paper's tables 4 and 5)\n\nMean `u` in the training penalty, and in `sqrt(det Sigma)` (the paper's measure) beside it.\n\n| model | u on D | u, rollouts h=2 | u, h=5 | u ratio h5/D | sqrt(det) on D | sqrt(det), h=2 | sqrt(det), h=5 | sqrt(det) ratio h5/D |\n|---|---|---|---|---|---|---|---|---|\n");
        for (name, d) in [("warm-up (NLL)", &m.warm_up_diagnostics), ("EMO", &m.diagnostics)] {
            let sd = &d.sqrt_det;
            md.push_str(&format!(
                "| {name} | {:.4} | {:.4} | {:.4} | {:.2} | {:.3e} | {:.3e} | {:.3e} | {:.2} |\n",
                d.mean_u_data,
                d.mean_u_rollouts_h2,
                d.mean_u_rollouts_h5,
                d.ood_ratio_h5,
                sd.data,
                sd.rollouts_h2,
                sd.rollouts_h5,
                sd.ood_ratio_h5
            ));
        }
        md.push('\n');
    }
    if let Some(round) = &p.last_round {
        md.push_str(&format!(
            "Last rollout round: {} transitions, mean u {:.4}, mean r {:.3}, mean r - lambda u {:.3}, {:.0} % of branches alive at h.\n\n",
            round.transitions,
            round.mean_uncertainty,
            round.mean_reward,
            round.mean_penalised_reward,
            100.0 * round.alive
        ));
    }
    md.push_str("## Learning curve\n\n![learning curve](agent.curve.png)\n\n| updates | return | score |\n|---|---|---|\n");
    for pt in &p.curve {
        md.push_str(&format!(
            "| {} | {:.1} ± {:.1} | {} |\n",
            pt.step,
            pt.return_mean,
            pt.return_std,
            opt(pt.score)
        ));
    }
    md.push_str(&format!("\n## Config\n\n```toml\n{}```\n", r.config));
    md
}
