//! Adam with inspectable state, and global-norm gradient clipping.
//!
//! candle-nn's `AdamW` defaults to weight decay 0.01 and keeps its moments private, so a
//! checkpoint cannot capture it and a resumed run would diverge from an uninterrupted one.
//! [`Adam`] follows PyTorch's `torch.optim.Adam` (L2 weight decay added to the gradient,
//! 0 by default) and exposes its moments and step counter for saving and loading.

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use candle_nn::VarMap;
use std::collections::HashMap;

/// Adam hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamParams {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
    /// L2 penalty added to the gradient (`g + weight_decay * theta`).
    pub weight_decay: f64,
}

impl Default for AdamParams {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        }
    }
}

pub use robot_agent::actor::sorted_vars;

/// Adam over a fixed, name-sorted set of variables.
#[derive(Debug)]
pub struct Adam {
    params: AdamParams,
    vars: Vec<(String, Var)>,
    /// First moments, one per var (same number of values), outside any graph.
    m: Vec<Vec<f32>>,
    /// Second moments.
    v: Vec<Vec<f32>>,
    step: u64,
}

impl Adam {
    /// An optimiser for every variable of `vm`, moments at zero.
    pub fn new(vm: &VarMap, params: AdamParams) -> Result<Self> {
        let vars = sorted_vars(vm)?;
        let m: Vec<Vec<f32>> = vars
            .iter()
            .map(|(_, v)| vec![0.0; v.elem_count()])
            .collect();
        let v = m.clone();
        Ok(Self {
            params,
            vars,
            m,
            v,
            step: 0,
        })
    }

    /// The hyperparameters.
    pub fn params(&self) -> &AdamParams {
        &self.params
    }

    /// Changes the learning rate (for schedules).
    pub fn set_lr(&mut self, lr: f64) {
        self.params.lr = lr;
    }

    /// Number of steps taken (the `t` of the bias correction).
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The optimised variables, sorted by name.
    pub fn vars(&self) -> &[(String, Var)] {
        &self.vars
    }

    /// Just the variables (for [`clip_grad_norm`]).
    pub fn var_list(&self) -> Vec<Var> {
        self.vars.iter().map(|(_, v)| v.clone()).collect()
    }

    /// One Adam step with the gradients in `grads`; variables without a gradient are left
    /// alone (as PyTorch does for parameters whose `.grad` is `None`).
    ///
    /// ```text
    /// t += 1
    /// g = grad + weight_decay * theta
    /// m = beta1 * m + (1 - beta1) * g
    /// v = beta2 * v + (1 - beta2) * g^2
    /// theta -= lr * (m / (1 - beta1^t)) / (sqrt(v / (1 - beta2^t)) + eps)
    /// ```
    pub fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let p = self.params;
        let t = self.step as f64;
        // One pass per variable over theta, its gradient and both moments, in f32 with the
        // scalars rounded once (PyTorch's `_single_tensor_adam` order of operations).
        let (b1, b2) = (p.beta1 as f32, p.beta2 as f32);
        let (c1, c2) = ((1.0 - p.beta1) as f32, (1.0 - p.beta2) as f32);
        let m_scale = (1.0 / (1.0 - p.beta1.powf(t))) as f32;
        let v_scale = (1.0 / (1.0 - p.beta2.powf(t))) as f32;
        let (lr, eps, wd) = (p.lr as f32, p.eps as f32, p.weight_decay as f32);
        for (k, (_, var)) in self.vars.iter().enumerate() {
            let Some(grad) = grads.get(var.as_tensor()) else {
                continue;
            };
            let g = grad.flatten_all()?.to_vec1::<f32>()?;
            let mut theta = var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            let (m, v) = (&mut self.m[k], &mut self.v[k]);
            for i in 0..theta.len() {
                let gi = if wd > 0.0 { g[i] + wd * theta[i] } else { g[i] };
                m[i] = b1 * m[i] + c1 * gi;
                v[i] = b2 * v[i] + c2 * (gi * gi);
                let m_hat = m[i] * m_scale;
                let v_hat = v[i] * v_scale;
                theta[i] -= lr * (m_hat / (v_hat.sqrt() + eps));
            }
            var.set(&Tensor::from_vec(theta, var.shape(), var.device())?)?;
        }
        Ok(())
    }

    /// The moments as named tensors, `"{prefix}.m.{var}"` and `"{prefix}.v.{var}"`, for a
    /// safetensors file. The step counter is not a tensor: save [`step_count`](Self::step_count)
    /// alongside.
    pub fn state_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.vars.len());
        for (k, (name, var)) in self.vars.iter().enumerate() {
            for (which, values) in [("m", &self.m[k]), ("v", &self.v[k])] {
                if let Ok(t) = Tensor::from_slice(values, var.shape(), var.device()) {
                    out.push((format!("{prefix}.{which}.{name}"), t));
                }
            }
        }
        out
    }

    /// Restores the moments saved by [`state_tensors`](Self::state_tensors) and the step
    /// counter; fails if a moment is missing or has the wrong shape.
    pub fn load_state(
        &mut self,
        tensors: &HashMap<String, Tensor>,
        prefix: &str,
        step: u64,
    ) -> Result<()> {
        let mut m = Vec::with_capacity(self.vars.len());
        let mut v = Vec::with_capacity(self.vars.len());
        for (name, var) in &self.vars {
            for (which, out) in [("m", &mut m), ("v", &mut v)] {
                let key = format!("{prefix}.{which}.{name}");
                let t = tensors
                    .get(&key)
                    .ok_or_else(|| candle_core::Error::Msg(format!("missing Adam state {key}")))?;
                if t.dims() != var.dims() {
                    candle_core::bail!(
                        "Adam state {key} has shape {:?}, the variable {:?}",
                        t.dims(),
                        var.dims()
                    );
                }
                out.push(
                    t.to_dtype(candle_core::DType::F32)?
                        .flatten_all()?
                        .to_vec1::<f32>()?,
                );
            }
        }
        self.m = m;
        self.v = v;
        self.step = step;
        Ok(())
    }
}

/// Scales the gradients of `vars` in place so that their global L2 norm is at most
/// `max_norm` (PyTorch's `clip_grad_norm_`, with its `1e-6` guard), and returns the norm
/// before clipping. A non-finite norm is returned as is, with the gradients untouched.
pub fn clip_grad_norm(vars: &[Var], grads: &mut GradStore, max_norm: f64) -> Result<f64> {
    let mut sum_sq = 0f64;
    for var in vars {
        if let Some(g) = grads.get(var.as_tensor()) {
            sum_sq += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
        }
    }
    let norm = sum_sq.sqrt();
    if norm.is_finite() && norm > max_norm {
        let scale = max_norm / (norm + 1e-6);
        for var in vars {
            if let Some(g) = grads.get(var.as_tensor()).cloned() {
                grads.insert(var.as_tensor(), (g * scale)?);
            }
        }
    }
    Ok(norm)
}

#[cfg(test)]
mod tests;
