//! A ring buffer of transitions `(s, a, r, s', done)`, row-major `f32` arrays.
//!
//! One type serves every source: online SAC's experience, the model rollouts of algorithm 5
//! (where the capacity is the retention window: `retain_rounds` rounds of rollouts), and the
//! dataset rows mixed in at the real-data ratio. `done` is the termination flag only: a time
//! limit is not an end of the task, so its transitions still bootstrap.

use candle_core::{Device, Tensor};
use emo_core::rng::Rng;
use emo_core::SplitMix64;

/// The names of the arrays in a checkpoint, in [`ReplayBuffer::arrays`] order.
const ARRAYS: [&str; 5] = ["obs", "act", "reward", "next_obs", "done"];

/// A batch as tensors.
#[derive(Debug)]
pub struct Batch {
    /// `[B, D]`.
    pub obs: Tensor,
    /// `[B, A]`.
    pub act: Tensor,
    /// `[B]`.
    pub reward: Tensor,
    /// `[B, D]`.
    pub next_obs: Tensor,
    /// `[B]`, 1 where the next state is terminal.
    pub done: Tensor,
    /// How many rows, from the first, are D's: what behaviour cloning clones (0: none).
    pub behaviour: usize,
}

/// The buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    /// Next slot to write.
    head: usize,
    /// Rows held.
    len: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
}

/// Rows gathered from buffers, before they become tensors.
#[derive(Debug, Default)]
pub struct Rows {
    obs: Vec<f32>,
    act: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
    /// How many rows, from the first, are D's (the learner sets it after drawing them).
    pub behaviour: usize,
}

impl Rows {
    /// Rows held.
    pub fn len(&self) -> usize {
        self.reward.len()
    }

    /// Whether no row is held.
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }

    /// The rows as flat slices, for the fused update.
    pub fn view(&self) -> super::fused::BatchRows<'_> {
        super::fused::BatchRows {
            obs: &self.obs,
            act: &self.act,
            reward: &self.reward,
            next_obs: &self.next_obs,
            done: &self.done,
            behaviour: self.behaviour,
        }
    }

    /// The rows as a [`Batch`].
    pub fn into_batch(
        self,
        obs_dim: usize,
        act_dim: usize,
        dev: &Device,
    ) -> candle_core::Result<Batch> {
        let n = self.reward.len();
        Ok(Batch {
            obs: Tensor::from_vec(self.obs, (n, obs_dim), dev)?,
            act: Tensor::from_vec(self.act, (n, act_dim), dev)?,
            reward: Tensor::from_vec(self.reward, n, dev)?,
            next_obs: Tensor::from_vec(self.next_obs, (n, obs_dim), dev)?,
            done: Tensor::from_vec(self.done, n, dev)?,
            behaviour: self.behaviour,
        })
    }
}

impl ReplayBuffer {
    /// An empty buffer holding at most `capacity` rows (the oldest go first).
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> ReplayBuffer {
        ReplayBuffer {
            obs_dim,
            act_dim,
            capacity: capacity.max(1),
            head: 0,
            len: 0,
            obs: Vec::new(),
            act: Vec::new(),
            reward: Vec::new(),
            next_obs: Vec::new(),
            done: Vec::new(),
        }
    }

    /// Rows held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The most rows it holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// `(obs_dim, act_dim)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.obs_dim, self.act_dim)
    }

    /// Adds one transition, replacing the oldest when full.
    pub fn push(&mut self, obs: &[f32], act: &[f32], reward: f32, next_obs: &[f32], done: bool) {
        let (d, a) = (self.obs_dim, self.act_dim);
        debug_assert!(obs.len() == d && next_obs.len() == d && act.len() == a);
        if self.len < self.capacity {
            self.obs.extend_from_slice(obs);
            self.act.extend_from_slice(act);
            self.reward.push(reward);
            self.next_obs.extend_from_slice(next_obs);
            self.done.push(f32::from(u8::from(done)));
            self.len += 1;
        } else {
            let i = self.head;
            self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
            self.act[i * a..(i + 1) * a].copy_from_slice(act);
            self.reward[i] = reward;
            self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
            self.done[i] = f32::from(u8::from(done));
        }
        self.head = (self.head + 1) % self.capacity;
    }

    /// Appends `n` rows drawn uniformly (with replacement) to `rows`.
    pub fn sample_into(&self, n: usize, rng: &mut SplitMix64, rows: &mut Rows) {
        if self.len == 0 {
            return;
        }
        for _ in 0..n {
            let i = (rng.next_u64() % self.len as u64) as usize;
            self.append(i, rows);
        }
    }

    /// Appends the `n` rows [`ReplayBuffer::sample_into`] would draw (the same draws from
    /// `rng`), those that `first` marks before the others, each group in draw order; returns
    /// how many are marked. `first` holds a flag per slot (for a buffer filled once and never
    /// overwritten, as D's is, slot `i` is the `i`-th row pushed); a slot past its end is
    /// unmarked.
    pub fn sample_into_marked_first(
        &self,
        n: usize,
        rng: &mut SplitMix64,
        first: &[bool],
        rows: &mut Rows,
    ) -> usize {
        if self.len == 0 {
            return 0;
        }
        let drawn: Vec<usize> =
            (0..n).map(|_| (rng.next_u64() % self.len as u64) as usize).collect();
        let marked = |i: usize| first.get(i).copied().unwrap_or(false);
        drawn.iter().filter(|&&i| marked(i)).for_each(|&i| self.append(i, rows));
        drawn.iter().filter(|&&i| !marked(i)).for_each(|&i| self.append(i, rows));
        drawn.iter().filter(|&&i| marked(i)).count()
    }

    /// Appends the row in slot `i` to `rows`.
    fn append(&self, i: usize, rows: &mut Rows) {
        let (d, a) = (self.obs_dim, self.act_dim);
        rows.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
        rows.act.extend_from_slice(&self.act[i * a..(i + 1) * a]);
        rows.reward.push(self.reward[i]);
        rows.next_obs.extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
        rows.done.push(self.done[i]);
    }

    /// `n` rows drawn uniformly, as a batch.
    pub fn sample(
        &self,
        n: usize,
        rng: &mut SplitMix64,
        dev: &Device,
    ) -> candle_core::Result<Batch> {
        let mut rows = Rows::default();
        self.sample_into(n, rng, &mut rows);
        rows.into_batch(self.obs_dim, self.act_dim, dev)
    }

    /// The row `i` in insertion order, oldest first: `(obs, act, reward, next_obs, done)`.
    pub fn row(&self, i: usize) -> (&[f32], &[f32], f32, &[f32], bool) {
        let (d, a) = (self.obs_dim, self.act_dim);
        let start = if self.len < self.capacity { 0 } else { self.head };
        let j = (start + i) % self.len.max(1);
        (
            &self.obs[j * d..(j + 1) * d],
            &self.act[j * a..(j + 1) * a],
            self.reward[j],
            &self.next_obs[j * d..(j + 1) * d],
            self.done[j] != 0.0,
        )
    }

    /// Puts the arrays into `tensors` as `PREFIX.obs`, `PREFIX.act`, ... for a checkpoint;
    /// returns the write position, which the checkpoint keeps beside them.
    pub fn to_tensors(
        &self,
        prefix: &str,
        tensors: &mut std::collections::HashMap<String, Tensor>,
        dev: &Device,
    ) -> candle_core::Result<usize> {
        let (head, arrays) = self.arrays();
        for (name, a) in ARRAYS.iter().zip(arrays) {
            tensors.insert(format!("{prefix}.{name}"), Tensor::from_slice(a, a.len(), dev)?);
        }
        Ok(head)
    }

    /// Replaces the rows with those [`ReplayBuffer::to_tensors`] saved (same sizes and
    /// capacity); an error names what is missing or does not fit.
    pub fn restore_tensors(
        &mut self,
        prefix: &str,
        tensors: &std::collections::HashMap<String, Tensor>,
        head: usize,
    ) -> candle_core::Result<()> {
        let mut arrays: [Vec<f32>; 5] = Default::default();
        for (slot, name) in arrays.iter_mut().zip(ARRAYS) {
            let t = tensors.get(&format!("{prefix}.{name}")).ok_or_else(|| {
                candle_core::Error::Msg(format!("checkpoint lacks {prefix}.{name}"))
            })?;
            *slot = t.to_vec1::<f32>()?;
        }
        *self = ReplayBuffer::from_arrays(self.obs_dim, self.act_dim, self.capacity, head, arrays)
            .ok_or_else(|| {
                candle_core::Error::Msg(format!(
                    "the checkpoint's {prefix} does not fit a buffer of {} rows",
                    self.capacity
                ))
            })?;
        Ok(())
    }

    /// The arrays, for a checkpoint: `(head, [obs, act, reward, next_obs, done])`.
    pub fn arrays(&self) -> (usize, [&[f32]; 5]) {
        (self.head, [&self.obs, &self.act, &self.reward, &self.next_obs, &self.done])
    }

    /// A buffer from checkpointed arrays; `None` when their lengths do not fit.
    pub fn from_arrays(
        obs_dim: usize,
        act_dim: usize,
        capacity: usize,
        head: usize,
        arrays: [Vec<f32>; 5],
    ) -> Option<ReplayBuffer> {
        let [obs, act, reward, next_obs, done] = arrays;
        let len = reward.len();
        let fits = len <= capacity.max(1)
            && head < capacity.max(1)
            && obs.len() == len * obs_dim
            && next_obs.len() == len * obs_dim
            && act.len() == len * act_dim
            && done.len() == len;
        fits.then_some(ReplayBuffer {
            obs_dim,
            act_dim,
            capacity: capacity.max(1),
            head,
            len,
            obs,
            act,
            reward,
            next_obs,
            done,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A buffer of `n` rows whose every value is the row's index.
    fn buffer(n: usize) -> ReplayBuffer {
        let mut b = ReplayBuffer::new(2, 1, n);
        for i in 0..n {
            let v = i as f32;
            b.push(&[v, v], &[v], v, &[v, v], false);
        }
        b
    }

    /// The rows' indices (their rewards), checking that every array moved with its row.
    fn indices(rows: &Rows) -> Vec<usize> {
        (0..rows.len())
            .map(|k| {
                let v = rows.reward[k];
                assert_eq!(rows.obs[2 * k..2 * k + 2], [v, v]);
                assert_eq!(rows.next_obs[2 * k..2 * k + 2], [v, v]);
                assert_eq!(rows.act[k], v);
                v as usize
            })
            .collect()
    }

    #[test]
    fn marked_rows_come_first_and_the_draws_are_the_plain_samples() {
        let b = buffer(10);
        let marked: Vec<bool> = (0..10).map(|i| i % 3 == 0).collect();
        let (mut plain, mut ordered) = (Rows::default(), Rows::default());
        let (mut r1, mut r2) = (SplitMix64::new(7), SplitMix64::new(7));
        b.sample_into(40, &mut r1, &mut plain);
        let k = b.sample_into_marked_first(40, &mut r2, &marked, &mut ordered);
        // The same draws: the generators stay in step, and the same rows in another order.
        assert_eq!(r1.next_u64(), r2.next_u64());
        let (plain, ordered) = (indices(&plain), indices(&ordered));
        let first: Vec<usize> = plain.iter().copied().filter(|i| i % 3 == 0).collect();
        let rest: Vec<usize> = plain.iter().copied().filter(|i| i % 3 != 0).collect();
        assert!(k > 0 && k < 40, "both kinds drawn: {k}");
        assert_eq!(k, first.len());
        assert_eq!(ordered[..k], first[..]);
        assert_eq!(ordered[k..], rest[..]);
        // Nothing marked: the plain sample, none counted; an empty buffer draws nothing.
        let mut none = Rows::default();
        assert_eq!(b.sample_into_marked_first(40, &mut SplitMix64::new(7), &[], &mut none), 0);
        assert_eq!(indices(&none), plain);
        let mut empty = Rows::default();
        let e = ReplayBuffer::new(2, 1, 4);
        assert_eq!(e.sample_into_marked_first(5, &mut SplitMix64::new(7), &marked, &mut empty), 0);
        assert!(empty.is_empty());
    }
}
