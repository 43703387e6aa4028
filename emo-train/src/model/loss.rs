//! The losses of algorithm 2, one function per equation.

use candle_core::Tensor;

use super::network::GaussianNet;

/// Equation 2: `L1 = mean over the batch of sum_i 0.5 * (lv_i + (mu_i - target_i)^2 / exp(lv_i))`.
pub fn nll(mean: &Tensor, log_var: &Tensor, target: &Tensor) -> candle_core::Result<Tensor> {
    let batch = mean.dim(0)? as f64;
    let sq = (mean - target)?.sqr()?;
    let per = (log_var + (sq * log_var.neg()?.exp()?)?)?;
    per.sum_all()? * (0.5 / batch)
}

/// Equation 3: `L2 = mean over the rollout batch of sum_i -0.5 * lv_i`: minimising it raises the
/// entropy of the predictions.
pub fn entropy(log_var: &Tensor) -> candle_core::Result<Tensor> {
    let batch = log_var.dim(0)? as f64;
    log_var.sum_all()? * (-0.5 / batch)
}

/// The mean anchor (the project's addition to equation 4, weighted by `regularise.mean_anchor`;
/// docs/decisions.md): `L3 = mean over the rollout batch of sum_i 0.5 * (mu_i - mu0_i)^2 /
/// exp(lv0_i)`, where `mu0`, `lv0` are the warm-up model's prediction at the same inputs (held
/// fixed). It is equation 2's fit term with the warm-up model's Gaussian as the target: where
/// `L2`'s gradient through the shared trunk would move the mean away from D, this holds it where
/// the warm-up model put it, as firmly as the warm-up model was sure of it.
pub fn mean_anchor(
    mean: &Tensor,
    warm_mean: &Tensor,
    warm_log_var: &Tensor,
) -> candle_core::Result<Tensor> {
    let batch = mean.dim(0)? as f64;
    let sq = (mean - warm_mean)?.sqr()?;
    (sq * warm_log_var.neg()?.exp()?)?.sum_all()? * (0.5 / batch)
}

/// Weight decay as a loss term, `sum_l wd_l * 0.5 * sum(W_l^2)` (MOPO's recipe); the last value
/// serves both heads.
pub fn weight_decay(net: &GaussianNet, wd: &[f32]) -> candle_core::Result<Tensor> {
    let mut total = Tensor::zeros((), candle_core::DType::F32, net.input_mean.device())?;
    let heads = [&net.mean_head, &net.log_var_head];
    for (i, layer) in net.trunk.layers.iter().chain(heads).enumerate() {
        let c = f64::from(wd[i.min(wd.len() - 1)]) * 0.5;
        total = (total + (layer.w.as_tensor().sqr()?.sum_all()? * c)?)?;
    }
    Ok(total)
}

/// MOPO's bound term `weight * (sum max - sum min)`: keeps learned bounds from drifting further
/// apart than the data needs (where a bound is fixed, its part has no gradient in the optimiser).
pub fn bounds(net: &GaussianNet, weight: f32) -> candle_core::Result<Tensor> {
    let span = (net.log_var_max.as_tensor().sum_all()? - net.log_var_min.as_tensor().sum_all()?)?;
    span * f64::from(weight)
}

/// The holdout mean squared error of the mean, over rows and outputs (MOPO's early-stopping
/// measure).
pub fn mse(mean: &Tensor, target: &Tensor) -> candle_core::Result<f32> {
    (mean - target)?.sqr()?.mean_all()?.to_scalar::<f32>()
}
