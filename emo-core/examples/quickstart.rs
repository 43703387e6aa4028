//! `cargo run --release -p emo-core --example quickstart`
//!
//! Builds a model with the paper's halfcheetah shapes (random weights: an untrained stand-in
//! until you have a trained `agent.emo`), encodes it to `.emo` bytes, loads it back the way
//! firmware would (borrowing the bytes), and runs the three queries: one step of the
//! pessimistic MDP, a sampled step, and the policy's action, then times them.

use std::time::Instant;

use emo_core::random::RandomSpec;
use emo_core::{Model, SplitMix64};

fn main() -> Result<(), emo_core::Error> {
    // 1. A file. With a trained model this is `std::fs::read("agent.emo")` or `include_bytes!`.
    let spec = RandomSpec::halfcheetah();
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(2024, &mut scratch)?;
    let mut bytes = vec![0u8; file.encoded_len()?];
    file.encode(&mut bytes)?;

    // 2. Load: validates every shape and weight, copies nothing.
    let model = Model::load(&bytes)?;
    let f = model.file();
    println!(
        "loaded {} bytes: obs {} act {}, {} dynamics + {} policy parameters, kernel {:?}",
        bytes.len(),
        model.obs_dim(),
        model.act_dim(),
        f.dynamics.parameter_count(),
        f.policy.as_ref().map_or(0, |p| p.parameter_count()),
        model.kernel()
    );

    // 3. Query.
    let obs = [0.1f32; 17];
    let mut action = [0.0f32; 6];
    model.act(&obs, &mut action)?;
    let (mut next_obs, mut variance) = ([0.0f32; 17], [0.0f32; 18]);
    let step = model.predict(&obs, &action, &mut next_obs, &mut variance)?;
    println!("policy action     {action:.3?}");
    println!("next obs (mean)   {:.3?} ...", &next_obs[..4]);
    println!(
        "reward {:.4}  u(s,a) {:.4}  penalised {:.4}  done {}",
        step.reward, step.uncertainty, step.penalised_reward, step.done
    );
    let mut rng = SplitMix64::new(7);
    let sampled = model.sample(&obs, &action, &mut rng, &mut next_obs, &mut variance)?;
    println!("sampled step: next obs {:.3?} ..., reward {:.4}", &next_obs[..4], sampled.reward);

    // 4. Time it.
    let n = 20_000;
    let t = Instant::now();
    for _ in 0..n {
        std::hint::black_box(model.predict(
            std::hint::black_box(&obs),
            &action,
            &mut next_obs,
            &mut variance,
        )?);
    }
    let predict_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
    let t = Instant::now();
    for _ in 0..n {
        model.act(std::hint::black_box(&obs), &mut action)?;
    }
    let act_us = t.elapsed().as_secs_f64() * 1e6 / n as f64;
    println!("mean over {n} calls: predict {predict_us:.2} us, act {act_us:.2} us (cargo bench -p emo-core for medians)");
    Ok(())
}
