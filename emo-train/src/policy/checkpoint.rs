//! Checkpoints of policy learning: the agent (networks, targets, alpha, optimiser moments),
//! the model buffer, and the learner's state, through the one checkpoint mechanism of the
//! trainer ([`crate::model::checkpoint::Checkpointer`]). Saved after an epoch, so a resumed
//! run continues at the next epoch with the same buffer, stream and counters: it produces the
//! same bytes as a run that was never killed.

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::learner::{Learner, LearnerState};
use crate::model::checkpoint::Checkpointer;
use crate::model::TrainError;

#[derive(Debug, Serialize, Deserialize)]
struct Saved {
    state: LearnerState,
    sac_steps: [usize; 3],
    sac_updates: usize,
    buffer_head: usize,
}

/// Saves `learner`.
pub fn save(
    c: &mut Checkpointer,
    learner: &Learner,
    extra: &[(String, Tensor)],
) -> Result<(), TrainError> {
    let dev = Device::Cpu;
    let mut tensors: HashMap<String, Tensor> = learner.sac.named_tensors().into_iter().collect();
    let head = learner.model_buffer.to_tensors("model_buffer", &mut tensors, &dev)?;
    tensors.extend(extra.iter().cloned());
    let saved = Saved {
        state: learner.state.clone(),
        sac_steps: learner.sac.optimiser_steps(),
        sac_updates: learner.sac.updates,
        buffer_head: head,
    };
    c.save_tensors(&tensors, &saved)
}

/// Restores `learner` from the run's checkpoint, if there is one; returns the tensors (for
/// what a caller saved beside, e.g. algorithm 4's model).
pub fn restore(
    c: &mut Checkpointer,
    learner: &mut Learner,
) -> Result<Option<HashMap<String, Tensor>>, TrainError> {
    let Some((saved, tensors)) = c.load_tensors::<Saved>(&Device::Cpu)? else { return Ok(None) };
    learner.sac.restore(&tensors, saved.sac_steps, saved.sac_updates)?;
    learner
        .model_buffer
        .restore_tensors("model_buffer", &tensors, saved.buffer_head)
        .map_err(|e| TrainError::Checkpoint(e.to_string()))?;
    learner.state = saved.state;
    Ok(Some(tensors))
}
