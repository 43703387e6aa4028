//! What a `.emo` file holds, for people (`emo-train inspect`), and untrained files for trying
//! bindings (`emo-train random-model`).

use std::fmt::Write as _;
use std::path::Path;

use emo_core::format::{EmoFile, Layer};
use emo_core::pessimistic_mdp::Step;
use emo_core::random::RandomSpec;
use emo_core::Model;

/// The answer of `model` to one query at its input mean: a smoke test of a file.
pub fn query_at_input_mean(model: &Model<'_>) -> Result<Step, emo_core::Error> {
    let d = &model.file().dynamics;
    let n_obs = model.obs_dim();
    let mean: Vec<f32> = d.input_norm.mean.iter().collect();
    let (obs, act) = mean.split_at(n_obs);
    let (mut next, mut var) = (vec![0.0; n_obs], vec![0.0; n_obs + 1]);
    model.predict(obs, act, &mut next, &mut var)
}

fn widths(layers: &[Layer<'_>]) -> String {
    layers.iter().map(|l| l.fan_out.to_string()).collect::<Vec<_>>().join(" x ")
}

/// A human-readable summary of a loaded file.
pub fn describe(path: &Path, size: usize, model: &Model<'_>) -> String {
    let f: &EmoFile<'_> = model.file();
    let d = &f.dynamics;
    let mut s = String::new();
    // Writing into a String cannot fail.
    let version = f.format_version().map_or_else(|e| e.to_string(), |v| v.to_string());
    let weights = f.layers().next().map_or(emo_core::format::WeightType::F32, |l| l.weight.kind());
    let _ = writeln!(
        s,
        "{}: .emo version {version} ({weights:?} weights), {size} bytes",
        path.display()
    );
    let _ = writeln!(
        s,
        "dynamics: obs {} act {} -> [{}] {:?} -> 2 heads of {}; {} parameters",
        d.obs_dim,
        d.act_dim,
        widths(&d.trunk),
        d.activation,
        d.out_dim(),
        d.parameter_count()
    );
    let _ = writeln!(s, "rules: {:?}", f.rules);
    match &f.policy {
        Some(p) => {
            let _ = writeln!(
                s,
                "policy: [{}] {:?}; {} parameters",
                widths(&p.trunk),
                p.activation,
                p.parameter_count()
            );
        }
        None => {
            let _ = writeln!(s, "policy: none");
        }
    }
    let pr = &f.provenance;
    let _ = writeln!(
        s,
        "provenance: {} | dataset {:?} sha256 {:?} | seed {} | config {} bytes",
        pr.trainer,
        pr.dataset,
        pr.dataset_sha256,
        pr.seed,
        pr.config.len()
    );
    let _ = writeln!(s, "kernel on this CPU: {:?}", model.kernel());
    s
}

/// A `.emo` file with random weights and the paper's halfcheetah shapes (with the policy
/// unless `no_policy`).
pub fn random_file(seed: u64, no_policy: bool) -> Result<Vec<u8>, emo_core::Error> {
    let mut spec = RandomSpec::halfcheetah();
    if no_policy {
        spec.policy_hidden = None;
    }
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch)?;
    let mut bytes = vec![0u8; file.encoded_len()?];
    file.encode(&mut bytes)?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_model_round_trips_through_the_file_and_describes_itself() {
        let dir = std::env::temp_dir().join(format!("emo-inspect-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.emo");
        std::fs::write(&path, random_file(3, false).unwrap()).unwrap();
        let bytes = crate::read_emo(&path).unwrap();
        let model = crate::load_emo(&bytes, &path).unwrap();
        let text = describe(&path, bytes.len(), &model);
        assert!(
            text.contains(
                "obs 17 act 6 -> [200 x 200 x 200 x 200] Swish -> 2 heads of 18; 132636 parameters"
            ),
            "{text}"
        );
        assert!(text.contains("policy: [256 x 256] Relu; 71942 parameters"), "{text}");
        assert!(query_at_input_mean(&model).unwrap().uncertainty.is_finite());
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let half = crate::read_emo(&path).unwrap();
        let e = crate::load_emo(&half, &path).unwrap_err().to_string();
        assert!(e.contains("r.emo") && e.contains("truncated"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
