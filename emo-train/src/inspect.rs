//! `emo-train inspect` and `emo-train random-model`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use emo_core::format::{EmoFile, Layer};
use emo_core::random::RandomSpec;
use emo_core::Model;

use crate::output::{write_atomic, WriteError};

/// What these commands can fail on.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The file cannot be read.
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    /// The file is not a valid `.emo` file.
    #[error("{path}: {source}")]
    Invalid { path: PathBuf, source: emo_core::Error },
    /// The output cannot be written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Prints what `path` holds and the answer to one query at the input mean.
pub fn run(path: &Path) -> Result<(), InspectError> {
    let bytes = std::fs::read(path).map_err(|source| InspectError::Read { path: path.into(), source })?;
    let invalid = |source| InspectError::Invalid { path: path.into(), source };
    let model = Model::load(&bytes).map_err(invalid)?;
    print!("{}", describe(path, bytes.len(), &model));
    let d = &model.file().dynamics;
    let n_obs = model.obs_dim();
    let mean: Vec<f32> = d.input_norm.mean.iter().collect();
    let (obs, act) = mean.split_at(n_obs);
    let (mut next, mut var) = (vec![0.0; n_obs], vec![0.0; n_obs + 1]);
    let step = model.predict(obs, act, &mut next, &mut var).map_err(invalid)?;
    println!(
        "query at the input mean: reward {:.4}, u(s,a) {:.4}, penalised reward {:.4}, done {}",
        step.reward, step.uncertainty, step.penalised_reward, step.done
    );
    Ok(())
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
    let _ = writeln!(s, "{}: .emo version {}, {size} bytes", path.display(), emo_core::format::FORMAT_VERSION);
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
            let _ = writeln!(s, "policy: [{}] {:?}; {} parameters", widths(&p.trunk), p.activation, p.parameter_count());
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

/// Writes a random halfcheetah-shaped file to `out`.
pub fn random_model(out: &Path, seed: u64, no_policy: bool) -> Result<(), InspectError> {
    let mut spec = RandomSpec::halfcheetah();
    if no_policy {
        spec.policy_hidden = None;
    }
    let invalid = |source| InspectError::Invalid { path: out.into(), source };
    let mut scratch = vec![0u8; spec.scratch_len()];
    let file = spec.build(seed, &mut scratch).map_err(invalid)?;
    let mut bytes = vec![0u8; file.encoded_len().map_err(invalid)?];
    file.encode(&mut bytes).map_err(invalid)?;
    write_atomic(out, &bytes)?;
    println!("wrote {} ({} bytes, random weights, seed {seed})", out.display(), bytes.len());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_model_round_trips_through_the_file_and_describes_itself() {
        let dir = std::env::temp_dir().join(format!("emo-inspect-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.emo");
        random_model(&path, 3, false).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let model = Model::load(&bytes).unwrap();
        let text = describe(&path, bytes.len(), &model);
        assert!(text.contains("obs 17 act 6 -> [200 x 200 x 200 x 200] Swish -> 2 heads of 18; 132636 parameters"), "{text}");
        assert!(text.contains("policy: [256 x 256] Relu; 71942 parameters"), "{text}");
        run(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = run(&path).unwrap_err().to_string();
        assert!(e.contains("r.emo") && e.contains("truncated"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
