//! `emo-train eval`: the file's deterministic policy in the real simulator
//! ([`emo_train::evaluate_file`]).

use std::path::PathBuf;

use emo_train::{evaluate_file, write_json, AgentFiles};

use super::CliError;

/// `emo-train eval`'s arguments.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The .emo file with a policy.
    #[arg(long)]
    agent: PathBuf,
    /// HalfCheetah-v4, Hopper-v4, Walker2d-v4, Pendulum-v1.
    #[arg(long)]
    env: String,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the first episode's reset (episode k uses seed + k).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the JSON report (default: beside the agent, NAME.eval-sSEED-nEPISODES.json,
    /// so that the run's own final evaluation, NAME.eval.json, is never overwritten).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also ask the file's model for every real step of the policy's episodes and set its
    /// answers against the simulator's: the return its MDP gives the same steps, its error and
    /// `u`, and whether it saw each fall coming (the report's `model_check`).
    #[arg(long)]
    model_check: bool,
}

/// Runs `emo-train eval`.
pub fn run(args: &EvalArgs) -> Result<(), CliError> {
    let report = evaluate_file(&args.agent, &args.env, args.episodes, args.seed, args.model_check)?;
    // Written before anything is printed: a reader that closes the pipe early (`| head`) ends
    // the process at the next line, and the report must already be on disk by then.
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| AgentFiles::new(&args.agent).extra_eval(args.episodes, args.seed));
    write_json(&out, &report)?;
    let score = match (report.score_mean, report.score_std) {
        (Some(m), Some(s)) => format!(", D4RL normalised score {m:.2} +- {s:.2}"),
        _ => String::new(),
    };
    println!(
        "{}: {} episodes, return {:.2} +- {:.2}{score}",
        report.env, report.episodes, report.return_mean, report.return_std
    );
    if let Some(c) = &report.model_check {
        print_check(c);
    }
    println!("wrote {}", out.display());
    Ok(())
}

/// The model check's lines: the means, then one line an episode.
fn print_check(c: &emo_train::path_check::PathCheck) {
    println!(
        "the model along the policy's path (lambda {}): r a step {:.3} (simulator {:.3}), u {:.3}, one-step error {:.3}",
        c.lambda, c.model_reward_per_step, c.true_reward_per_step, c.mean_u, c.mean_error
    );
    if let Some(p) = c.falls_predicted {
        println!("falls the model's rule saw: {:.0} %", 100.0 * p);
    }
    if let Some(g) = c.gamma {
        // v (1 - gamma) is the constant `r - lambda u` a step of a path that never ends with
        // the same worth: what a gait that does not fall must beat.
        println!(
            "each episode's worth at its start at the policy's gamma {g}: sum gamma^t (r - lambda u), and as a step (what a path that never ends must earn a step to be worth as much)"
        );
    }
    for (k, e) in c.episodes.iter().enumerate() {
        let fall = match (e.fall_predicted, e.u_before_fall) {
            (Some(seen), Some(u)) => {
                format!(
                    ", fell ({}), u over the last {} steps {u:.3}",
                    if seen { "seen" } else { "not seen" },
                    emo_train::path_check::BEFORE_FALL
                )
            }
            _ => String::new(),
        };
        let worth = match (e.discounted_penalised_return, c.gamma) {
            (Some(v), Some(g)) => format!(", worth {v:.1} ({:.3} a step)", v * (1.0 - g)),
            _ => String::new(),
        };
        println!(
            "  episode {k}: {} steps, return {:.1}, the model's {:.1} (penalised {:.1}{worth}), u {:.3}, error {:.3}, false ends {}{fall}",
            e.length, e.true_return, e.model_return, e.penalised_return, e.mean_u, e.mean_error, e.false_ends
        );
    }
}
