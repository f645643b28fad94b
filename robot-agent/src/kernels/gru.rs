//! A single-layer GRU run over a whole sequence from a zero initial state, as one fused
//! candle op with back-propagation through time written out by hand. It returns the last
//! hidden state only, which is all the actor reads.
//!
//! The gate formula is candle-nn's `GRU::step` (PyTorch's): with `gi = x W_ih^T + b_ih`
//! and `gh = h W_hh^T + b_hh`, each split into (r, z, n) thirds,
//! `r = sigmoid(gi_r + gh_r)`, `z = sigmoid(gi_z + gh_z)`, `n = tanh(gi_n + r * gh_n)`,
//! `h' = z * h - (z - 1) * n`.
//! The parameters come as one flat tensor `[weight_ih (3H, E), weight_hh (3H, H),
//! bias_ih (3H), bias_hh (3H)]`, the variables of candle's GRU in that order.
//!
//! Why fused: candle runs about fifteen small ops per step, each with its own buffers and
//! gradient nodes; here the input projection of all steps is one matrix product, and a step
//! is one product plus one pass over the gates.

use super::gemm::{Op, matmul};
use super::{add_col_sums, col_sums_into, cpu_slice, to_vec};
use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use std::sync::Mutex;

/// Shapes of the GRU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GruShape {
    /// Input width `E`.
    pub input: usize,
    /// Hidden width `H`.
    pub hidden: usize,
}

impl GruShape {
    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        let g = 3 * self.hidden;
        g * self.input + g * self.hidden + 2 * g
    }

    /// Offsets of `weight_ih`, `weight_hh`, `bias_ih`, `bias_hh`.
    fn offsets(&self) -> [usize; 4] {
        let g = 3 * self.hidden;
        let w_hh = g * self.input;
        let b_ih = w_hh + g * self.hidden;
        [0, w_hh, b_ih, b_ih + g]
    }
}

/// What the backward pass needs.
#[derive(Debug)]
struct Saved {
    batch: usize,
    steps: usize,
    /// The input `(B * K, E)`.
    x: Vec<f32>,
    /// Hidden states `h_0 .. h_K`, each `(B, H)` (`h_0 = 0`).
    h: Vec<f32>,
    /// Per step `(B, H)`: r, z, n and gh_n.
    r: Vec<f32>,
    z: Vec<f32>,
    n: Vec<f32>,
    gh_n: Vec<f32>,
}

/// The fused GRU op; apply it with [`gru_last`].
#[derive(Debug)]
pub struct GruSeq {
    shape: GruShape,
    saved: Option<Mutex<Option<Saved>>>,
}

impl GruSeq {
    /// An op for `shape`; `keep_for_backward` keeps what the backward pass needs.
    pub fn new(shape: GruShape, keep_for_backward: bool) -> Self {
        Self {
            shape,
            saved: keep_for_backward.then(|| Mutex::new(None)),
        }
    }
}

fn sigmoid(v: f32) -> f32 {
    1.0 / ((-v).exp() + 1.0)
}

/// The forward pass on slices: `x` is `(B, K, E)`; returns `h_K` `(B, H)` and the state.
fn forward(
    shape: &GruShape,
    x: &[f32],
    batch: usize,
    steps: usize,
    params: &[f32],
) -> (Vec<f32>, Saved) {
    let (e, hd) = (shape.input, shape.hidden);
    let g = 3 * hd;
    let [o_wih, o_whh, o_bih, o_bhh] = shape.offsets();
    let w_ih = &params[o_wih..o_whh];
    let w_hh = &params[o_whh..o_bih];
    let b_ih = &params[o_bih..o_bhh];
    let b_hh = &params[o_bhh..o_bhh + g];
    // gi for every (b, t) at once: (B * K, 3H).
    let mut gi = vec![0.0f32; batch * steps * g];
    matmul(batch * steps, g, e, x, Op::N, w_ih, Op::T, &mut gi, false);
    for row in gi.chunks_exact_mut(g) {
        for (v, b) in row.iter_mut().zip(b_ih) {
            *v += b;
        }
    }
    let plane = batch * hd;
    let mut h = vec![0.0f32; (steps + 1) * plane];
    let mut r = vec![0.0f32; steps * plane];
    let mut z = vec![0.0f32; steps * plane];
    let mut n = vec![0.0f32; steps * plane];
    let mut gh_n = vec![0.0f32; steps * plane];
    let mut gh = vec![0.0f32; batch * g];
    for t in 0..steps {
        let (done, rest) = h.split_at_mut((t + 1) * plane);
        let h_prev = &done[t * plane..];
        let h_next = &mut rest[..plane];
        matmul(batch, g, hd, h_prev, Op::N, w_hh, Op::T, &mut gh, false);
        for b in 0..batch {
            let gi_row = &gi[(b * steps + t) * g..(b * steps + t + 1) * g];
            let gh_row = &gh[b * g..(b + 1) * g];
            for j in 0..hd {
                let k = t * plane + b * hd + j;
                let rg = sigmoid(gi_row[j] + (gh_row[j] + b_hh[j]));
                let zg = sigmoid(gi_row[hd + j] + (gh_row[hd + j] + b_hh[hd + j]));
                let hn = gh_row[2 * hd + j] + b_hh[2 * hd + j];
                let ng = (gi_row[2 * hd + j] + rg * hn).tanh();
                let hp = h_prev[b * hd + j];
                h_next[b * hd + j] = zg * hp - (zg - 1.0) * ng;
                r[k] = rg;
                z[k] = zg;
                n[k] = ng;
                gh_n[k] = hn;
            }
        }
    }
    let last = h[steps * plane..].to_vec();
    (
        last,
        Saved {
            batch,
            steps,
            x: x.to_vec(),
            h,
            r,
            z,
            n,
            gh_n,
        },
    )
}

/// Back-propagation through time: gradients of the input `(B, K, E)` and of the flat
/// parameters, from the gradient `dh` `(B, H)` of the last hidden state.
fn backward(shape: &GruShape, params: &[f32], s: &Saved, dh_last: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (e, hd) = (shape.input, shape.hidden);
    let g = 3 * hd;
    let (batch, steps) = (s.batch, s.steps);
    let plane = batch * hd;
    let [o_wih, o_whh, o_bih, o_bhh] = shape.offsets();
    let w_ih = &params[o_wih..o_whh];
    let w_hh = &params[o_whh..o_bih];
    let mut grad = vec![0.0f32; shape.n_params()];
    let mut dgi = vec![0.0f32; batch * steps * g];
    let mut dgh = vec![0.0f32; batch * g];
    let mut dh = dh_last.to_vec();
    let mut dh_prev = vec![0.0f32; plane];
    for t in (0..steps).rev() {
        let h_prev = &s.h[t * plane..(t + 1) * plane];
        for b in 0..batch {
            let dgi_row = &mut dgi[(b * steps + t) * g..(b * steps + t + 1) * g];
            let dgh_row = &mut dgh[b * g..(b + 1) * g];
            for j in 0..hd {
                let k = t * plane + b * hd + j;
                let (rg, zg, ng, hn) = (s.r[k], s.z[k], s.n[k], s.gh_n[k]);
                let d = dh[b * hd + j];
                let dn = d * (1.0 - zg);
                let dz = d * (h_prev[b * hd + j] - ng);
                dh_prev[b * hd + j] = d * zg;
                let dn_pre = dn * (1.0 - ng * ng);
                let dr_pre = dn_pre * hn * rg * (1.0 - rg);
                let dz_pre = dz * zg * (1.0 - zg);
                dgi_row[j] = dr_pre;
                dgi_row[hd + j] = dz_pre;
                dgi_row[2 * hd + j] = dn_pre;
                dgh_row[j] = dr_pre;
                dgh_row[hd + j] = dz_pre;
                dgh_row[2 * hd + j] = dn_pre * rg;
            }
        }
        // weight_hh and bias_hh; h_0 = 0 contributes nothing to weight_hh.
        if t > 0 {
            matmul(
                g,
                hd,
                batch,
                &dgh,
                Op::T,
                h_prev,
                Op::N,
                &mut grad[o_whh..o_bih],
                true,
            );
        }
        add_col_sums(&dgh, g, &mut grad[o_bhh..o_bhh + g]);
        // dh_{t-1} = dh_t * z + dgh W_hh.
        matmul(batch, hd, g, &dgh, Op::N, w_hh, Op::N, &mut dh_prev, true);
        std::mem::swap(&mut dh, &mut dh_prev);
    }
    matmul(
        g,
        e,
        batch * steps,
        &dgi,
        Op::T,
        &s.x,
        Op::N,
        &mut grad[o_wih..o_whh],
        false,
    );
    col_sums_into(&dgi, g, &mut grad[o_bih..o_bhh]);
    let mut dx = vec![0.0f32; batch * steps * e];
    matmul(
        batch * steps,
        e,
        g,
        &dgi,
        Op::N,
        w_ih,
        Op::N,
        &mut dx,
        false,
    );
    (dx, grad)
}

impl CustomOp2 for GruSeq {
    fn name(&self) -> &'static str {
        "gru-seq"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = cpu_slice(s1, l1)?;
        let params = cpu_slice(s2, l2)?;
        let shape = &self.shape;
        if params.len() != shape.n_params() {
            candle_core::bail!(
                "gru: {} parameters, the shape needs {}",
                params.len(),
                shape.n_params()
            );
        }
        let dims = l1.dims();
        if dims.len() != 3 || dims[2] != shape.input {
            candle_core::bail!("gru: input {dims:?}, expected (B, K, {})", shape.input);
        }
        let (batch, steps) = (dims[0], dims[1]);
        let (out, saved) = forward(shape, x, batch, steps, params);
        if let Some(slot) = &self.saved {
            *slot
                .lock()
                .map_err(|_| candle_core::Error::Msg("gru state poisoned".into()))? = Some(saved);
        }
        Ok((CpuStorage::F32(out), Shape::from((batch, shape.hidden))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let slot = self
            .saved
            .as_ref()
            .ok_or_else(|| candle_core::Error::Msg("gru built without backward".into()))?;
        let guard = slot
            .lock()
            .map_err(|_| candle_core::Error::Msg("gru state poisoned".into()))?;
        let saved = guard
            .as_ref()
            .ok_or_else(|| candle_core::Error::Msg("gru: no forward pass saved".into()))?;
        let (dx, dp) = backward(&self.shape, &to_vec(params)?, saved, &to_vec(grad_res)?);
        Ok((
            Some(Tensor::from_vec(dx, x.shape(), x.device())?),
            Some(Tensor::from_vec(dp, params.shape(), params.device())?),
        ))
    }
}

/// The last hidden state `(B, H)` of a GRU run over `x` `(B, K, E)` from a zero state, with
/// flat `params`; builds the backward pass only when an input takes part in a graph.
pub fn gru_last(x: &Tensor, params: &Tensor, shape: GruShape) -> Result<Tensor> {
    let x = x.contiguous()?;
    let params = params.contiguous()?;
    if params.track_op() || x.track_op() {
        x.apply_op2(&params, GruSeq::new(shape, true))
    } else {
        x.apply_op2_no_bwd(&params, &GruSeq::new(shape, false))
    }
}
