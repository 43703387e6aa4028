//! The methods a pipeline runs: the paper's table 2 variants and the MOPO baseline, on the same
//! data with the same SAC stage.

use serde::{Deserialize, Serialize};

/// What the model stage trains and which MDP the policy learns in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// EMO: the regularised model, lambda = `mdp.lambda`.
    Emo,
    /// NLL + SAC, lambda = 0: the warm-up model without a penalty.
    Nll,
    /// NLL + SAC, lambda != 0: the warm-up model's variance as the penalty.
    NllPenalty,
    /// Algorithm 4: regularisation explores with the current policy.
    EmoInformed,
    /// The MOPO baseline: an ensemble, `u = max_k u_k`.
    Mopo,
}

impl Method {
    /// The name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Emo => "emo",
            Method::Nll => "nll",
            Method::NllPenalty => "nll-penalty",
            Method::EmoInformed => "emo-informed",
            Method::Mopo => "mopo",
        }
    }

    /// Whether the model stage stops after the warm-up: the NLL baselines use the warm-up model,
    /// and algorithm 4 regularises during policy learning instead.
    pub fn warm_up_only(self) -> bool {
        matches!(self, Method::Nll | Method::NllPenalty | Method::EmoInformed)
    }

    /// The name of the MDP a policy learned in: the method's, or `policy` for `emo-train policy`
    /// (whatever MDP its model file carries).
    pub fn label(method: Option<Method>) -> &'static str {
        method.map_or("policy", Method::name)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
