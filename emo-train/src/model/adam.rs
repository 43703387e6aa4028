//! Adam (Kingma and Ba), with its moments in the open so a run can be checkpointed.
//!
//! Weight decay is a loss term in this recipe ([`super::loss::weight_decay`]), so this is plain
//! Adam, not AdamW.

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};

/// The optimiser state for a set of variables.
#[derive(Debug)]
pub struct Adam {
    vars: Vec<Var>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Steps taken.
    pub t: usize,
    /// Learning rate.
    pub lr: f64,
}

/// The first moment's decay.
pub const BETA1: f64 = 0.9;
/// The second moment's decay.
pub const BETA2: f64 = 0.999;
/// The denominator's epsilon (before bias correction).
pub const EPS: f64 = 1e-8;

impl Adam {
    /// A fresh optimiser for `vars`.
    pub fn new(vars: Vec<Var>, lr: f64) -> candle_core::Result<Adam> {
        let m =
            vars.iter().map(|v| v.as_tensor().zeros_like()).collect::<candle_core::Result<_>>()?;
        let v =
            vars.iter().map(|v| v.as_tensor().zeros_like()).collect::<candle_core::Result<_>>()?;
        Ok(Adam { vars, m, v, t: 0, lr })
    }

    /// The moments, for a checkpoint.
    pub fn moments(&self) -> (&[Tensor], &[Tensor]) {
        (&self.m, &self.v)
    }

    /// Continues from checkpointed moments and step count.
    pub fn restore(&mut self, m: Vec<Tensor>, v: Vec<Tensor>, t: usize) -> candle_core::Result<()> {
        if m.len() != self.vars.len() || v.len() != self.vars.len() {
            return Err(candle_core::Error::Msg(format!(
                "checkpoint has {} moments for {} variables",
                m.len(),
                self.vars.len()
            )));
        }
        for ((mi, vi), var) in m.iter().zip(&v).zip(&self.vars) {
            if mi.dims() != var.dims() || vi.dims() != var.dims() {
                return Err(candle_core::Error::Msg(
                    "checkpoint moments of the wrong shape".into(),
                ));
            }
        }
        (self.m, self.v, self.t) = (m, v, t);
        Ok(())
    }

    /// Minimises `loss` by one step.
    pub fn backward_step(&mut self, loss: &Tensor) -> candle_core::Result<()> {
        let grads = loss.backward()?;
        self.step(&grads)
    }

    /// One step with precomputed gradients; variables without a gradient are left alone.
    pub fn step(&mut self, grads: &GradStore) -> candle_core::Result<()> {
        self.t += 1;
        let c1 = 1.0 - BETA1.powi(self.t as i32);
        let c2 = 1.0 - BETA2.powi(self.t as i32);
        let step = self.lr * c2.sqrt() / c1;
        for ((var, m), v) in self.vars.iter().zip(&mut self.m).zip(&mut self.v) {
            let Some(g) = grads.get(var) else { continue };
            // Detached: a gradient carries the graph it was computed from, and a moment built
            // on it would keep every past step's graph alive.
            let g = g.detach();
            *m = ((&*m * BETA1)? + (&g * (1.0 - BETA1))?)?.detach();
            *v = ((&*v * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?.detach();
            let update = (&*m / (v.sqrt()? + EPS * c2.sqrt())?)?;
            var.set(&(var.as_tensor().detach() - (update * step)?)?)?;
        }
        Ok(())
    }
}
