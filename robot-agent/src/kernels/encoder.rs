//! The frame encoder as one fused candle op: two "patchify" layers (stride == kernel, so
//! each is a gather plus a matrix product) and a linear layer, each followed by a ReLU,
//! with a hand-written backward pass.
//!
//! It computes exactly the function of the plain composition in `crate::actor`
//! (`FrameEncoder::forward_reference`): frames `(R, C, H, W)` -> embeddings `(R, E)`.
//! The parameters come as one flat tensor in the order
//! `[p1.weight, p1.bias, p2.weight, p2.bias, fc.weight, fc.bias]` (candle's `Linear`
//! layout, weights `(out, in)`), so the network's variables keep their names and shapes.
//!
//! Why fused: candle builds the patches with permute + contiguous copies, allocates a
//! gradient buffer per graph node and computes the gradient of the raw frames, which no one
//! needs. Here the patches are gathered a few frames at a time (in cache) straight into the
//! matrix product, and the backward pass stops at the first layer's weights.

use super::gemm::{Op, matmul};
use super::{add_bias_relu, col_sums_into, cpu_slice, relu_mask_in_place, to_vec, with_values};
use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use std::sync::Mutex;

/// Patch side of the first layer (its stride too).
pub const PATCH1: usize = 4;
/// Patch side of the second layer, in first-layer cells.
pub const PATCH2: usize = 2;

/// Shapes of the encoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncoderShape {
    /// Input channels `C`.
    pub channels: usize,
    /// Input height `H` (a multiple of `PATCH1 * PATCH2`).
    pub height: usize,
    /// Input width `W` (a multiple of `PATCH1 * PATCH2`).
    pub width: usize,
    /// Channels after the first layer.
    pub enc1: usize,
    /// Channels after the second layer.
    pub enc2: usize,
    /// Embedding width `E`.
    pub embed: usize,
}

impl EncoderShape {
    fn grid1(&self) -> (usize, usize) {
        (self.height / PATCH1, self.width / PATCH1)
    }

    fn grid2(&self) -> (usize, usize) {
        let (gy, gx) = self.grid1();
        (gy / PATCH2, gx / PATCH2)
    }

    /// Inputs of one first-layer patch.
    pub fn k1(&self) -> usize {
        self.channels * PATCH1 * PATCH1
    }

    /// Inputs of one second-layer patch.
    pub fn k2(&self) -> usize {
        self.enc1 * PATCH2 * PATCH2
    }

    /// Inputs of the linear layer.
    pub fn fc_inputs(&self) -> usize {
        let (gy, gx) = self.grid2();
        gy * gx * self.enc2
    }

    /// Values of one frame.
    pub fn frame_len(&self) -> usize {
        self.channels * self.height * self.width
    }

    /// Offsets of the six parameter blocks in the flat tensor, and the total.
    fn offsets(&self) -> ([usize; 6], usize) {
        let sizes = [
            self.enc1 * self.k1(),
            self.enc1,
            self.enc2 * self.k2(),
            self.enc2,
            self.embed * self.fc_inputs(),
            self.embed,
        ];
        let mut offs = [0; 6];
        let mut total = 0;
        for (o, s) in offs.iter_mut().zip(sizes) {
            *o = total;
            total += s;
        }
        (offs, total)
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.offsets().1
    }

    /// True if the sides divide into whole patches.
    pub fn is_valid(&self) -> bool {
        let p = PATCH1 * PATCH2;
        self.height > 0
            && self.width > 0
            && self.height.is_multiple_of(p)
            && self.width.is_multiple_of(p)
    }
}

/// Activations kept for the backward pass.
#[derive(Debug)]
struct Saved {
    rows: usize,
    h1: Vec<f32>,
    a2: Vec<f32>,
    h2: Vec<f32>,
}

/// The fused encoder op; build it with [`PatchEncoder::new`] and apply it with
/// [`encode`].
#[derive(Debug)]
pub struct PatchEncoder {
    shape: EncoderShape,
    saved: Option<Mutex<Option<Saved>>>,
}

impl PatchEncoder {
    /// An op for `shape`; `keep_for_backward` keeps the activations the backward pass needs.
    pub fn new(shape: EncoderShape, keep_for_backward: bool) -> Self {
        Self {
            shape,
            saved: keep_for_backward.then(|| Mutex::new(None)),
        }
    }
}

/// Splits the flat parameters into the six blocks.
fn blocks<'a>(shape: &EncoderShape, params: &'a [f32]) -> [&'a [f32]; 6] {
    let (o, total) = shape.offsets();
    let end = [o[1], o[2], o[3], o[4], o[5], total];
    std::array::from_fn(|i| &params[o[i]..end[i]])
}

/// Frames per block of the first layer: their patches (`8 x 128 x 80` values for two
/// 32 x 32 views of 5 channels, 330 kB) stay in the L2 cache between gather and product.
const BLOCK_FRAMES: usize = 8;

/// Gathers the first-layer patches of frames `first..first + n` into `a1`: row
/// `(r, gy, gx)`, column `(c, py, px)`. Each input row of `W` values holds `W / PATCH1`
/// runs of PATCH1 values, one for each patch along it.
fn gather_patches(s: &EncoderShape, frames: &[f32], first: usize, n: usize, a1: &mut [f32]) {
    let (g1y, g1x) = s.grid1();
    let k1 = s.k1();
    for r in 0..n {
        for c in 0..s.channels {
            for y in 0..s.height {
                let (gy, py) = (y / PATCH1, y % PATCH1);
                let src = (((first + r) * s.channels + c) * s.height + y) * s.width;
                let (runs, _) = frames[src..src + s.width].as_chunks::<PATCH1>();
                let start = (r * g1y + gy) * g1x * k1 + (c * PATCH1 + py) * PATCH1;
                for (gx, run) in runs.iter().enumerate() {
                    let at = start + gx * k1;
                    let dst: &mut [f32; PATCH1] = (&mut a1[at..at + PATCH1])
                        .try_into()
                        .expect("a run of PATCH1 values");
                    *dst = *run;
                }
            }
        }
    }
}

/// The forward pass on slices: embeddings `(rows, E)` and the activations.
fn forward(shape: &EncoderShape, frames: &[f32], params: &[f32]) -> (Vec<f32>, Saved) {
    let s = shape;
    let rows = frames.len() / s.frame_len();
    let [w1, b1, w2, b2, wfc, bfc] = blocks(s, params);
    let (g1y, g1x) = s.grid1();
    let (g2y, g2x) = s.grid2();
    let p2 = PATCH2;
    let (k1, k2) = (s.k1(), s.k2());
    // First layer, a block of frames at a time so that the gathered patches stay in cache
    // (the backward pass gathers them again rather than keeping them).
    let rows1 = rows * g1y * g1x;
    let per_frame = g1y * g1x;
    let mut h1 = vec![0.0f32; rows1 * s.enc1];
    let mut a1 = vec![0.0f32; BLOCK_FRAMES.min(rows) * per_frame * k1];
    for first in (0..rows).step_by(BLOCK_FRAMES) {
        let n = BLOCK_FRAMES.min(rows - first);
        gather_patches(s, frames, first, n, &mut a1);
        let out = &mut h1[first * per_frame * s.enc1..(first + n) * per_frame * s.enc1];
        matmul(n * per_frame, s.enc1, k1, &a1, Op::N, w1, Op::T, out, false);
        add_bias_relu(out, b1);
    }
    // Second layer patches: row (r, g2y, g2x), column (py2, px2, e1).
    let rows2 = rows * g2y * g2x;
    let run = p2 * s.enc1;
    let mut a2 = vec![0.0f32; rows2 * k2];
    for r in 0..rows {
        for y2 in 0..g2y {
            for py in 0..p2 {
                for x2 in 0..g2x {
                    let src = ((r * g1y + y2 * p2 + py) * g1x + x2 * p2) * s.enc1;
                    let dst = ((r * g2y + y2) * g2x + x2) * k2 + py * run;
                    a2[dst..dst + run].copy_from_slice(&h1[src..src + run]);
                }
            }
        }
    }
    let mut h2 = vec![0.0f32; rows2 * s.enc2];
    matmul(rows2, s.enc2, k2, &a2, Op::N, w2, Op::T, &mut h2, false);
    add_bias_relu(&mut h2, b2);
    // Linear layer over the flattened (g2y, g2x, e2) grid of each frame.
    let kfc = s.fc_inputs();
    let mut out = vec![0.0f32; rows * s.embed];
    matmul(rows, s.embed, kfc, &h2, Op::N, wfc, Op::T, &mut out, false);
    add_bias_relu(&mut out, bfc);
    (out, Saved { rows, h1, a2, h2 })
}

/// The backward pass: the gradient of the flat parameters from the output gradient `dy`
/// and the output `y` (both `(rows, E)`).
fn backward(
    shape: &EncoderShape,
    frames: &[f32],
    params: &[f32],
    saved: &Saved,
    y: &[f32],
    dy: &[f32],
) -> Vec<f32> {
    let s = shape;
    let rows = saved.rows;
    let [_, _, w2, _, wfc, _] = blocks(s, params);
    let (o, total) = s.offsets();
    let mut grad = vec![0.0f32; total];
    let (g1y, g1x) = s.grid1();
    let (g2y, g2x) = s.grid2();
    let p2 = PATCH2;
    let (k1, k2, kfc) = (s.k1(), s.k2(), s.fc_inputs());
    let rows1 = rows * g1y * g1x;
    let rows2 = rows * g2y * g2x;
    {
        // Linear layer.
        let mut dz3 = dy.to_vec();
        relu_mask_in_place(&mut dz3, y);
        let (head, tail) = grad.split_at_mut(o[5]);
        matmul(
            s.embed,
            kfc,
            rows,
            &dz3,
            Op::T,
            &saved.h2,
            Op::N,
            &mut head[o[4]..],
            false,
        );
        col_sums_into(&dz3, s.embed, &mut tail[..s.embed]);
        let mut dh2 = vec![0.0f32; rows * kfc];
        matmul(rows, kfc, s.embed, &dz3, Op::N, wfc, Op::N, &mut dh2, false);
        relu_mask_in_place(&mut dh2, &saved.h2);
        // Second layer: dh2 is dz2 now, (rows2, enc2).
        let (head, tail) = grad.split_at_mut(o[3]);
        matmul(
            s.enc2,
            k2,
            rows2,
            &dh2,
            Op::T,
            &saved.a2,
            Op::N,
            &mut head[o[2]..],
            false,
        );
        col_sums_into(&dh2, s.enc2, &mut tail[..s.enc2]);
        let mut da2 = vec![0.0f32; rows2 * k2];
        matmul(rows2, k2, s.enc2, &dh2, Op::N, w2, Op::N, &mut da2, false);
        // Scatter the patch gradients back onto the first layer's grid (a permutation).
        let run = p2 * s.enc1;
        let mut dh1 = vec![0.0f32; rows1 * s.enc1];
        for r in 0..rows {
            for y2 in 0..g2y {
                for py in 0..p2 {
                    for x2 in 0..g2x {
                        let dst = ((r * g1y + y2 * p2 + py) * g1x + x2 * p2) * s.enc1;
                        let src = ((r * g2y + y2) * g2x + x2) * k2 + py * run;
                        dh1[dst..dst + run].copy_from_slice(&da2[src..src + run]);
                    }
                }
            }
        }
        relu_mask_in_place(&mut dh1, &saved.h1);
        let (head, tail) = grad.split_at_mut(o[1]);
        let per_frame = g1y * g1x;
        let mut a1 = vec![0.0f32; BLOCK_FRAMES.min(rows) * per_frame * k1];
        for first in (0..rows).step_by(BLOCK_FRAMES) {
            let n = BLOCK_FRAMES.min(rows - first);
            gather_patches(s, frames, first, n, &mut a1);
            let dz = &dh1[first * per_frame * s.enc1..(first + n) * per_frame * s.enc1];
            matmul(
                s.enc1,
                k1,
                n * per_frame,
                dz,
                Op::T,
                &a1,
                Op::N,
                head,
                first > 0,
            );
        }
        col_sums_into(&dh1, s.enc1, &mut tail[..s.enc1]);
    }
    grad
}

impl CustomOp2 for PatchEncoder {
    fn name(&self) -> &'static str {
        "patch-encoder"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let frames = cpu_slice(s1, l1)?;
        let params = cpu_slice(s2, l2)?;
        let shape = &self.shape;
        if params.len() != shape.n_params() {
            candle_core::bail!(
                "patch encoder: {} parameters, the shape needs {}",
                params.len(),
                shape.n_params()
            );
        }
        let dims = l1.dims();
        if dims.len() != 4 || dims[1..] != [shape.channels, shape.height, shape.width] {
            candle_core::bail!(
                "patch encoder: input {dims:?}, expected (R, {}, {}, {})",
                shape.channels,
                shape.height,
                shape.width
            );
        }
        let rows = dims[0];
        let (out, saved) = forward(shape, frames, params);
        if let Some(slot) = &self.saved {
            *slot
                .lock()
                .map_err(|_| candle_core::Error::Msg("encoder state poisoned".into()))? =
                Some(saved);
        }
        Ok((CpuStorage::F32(out), Shape::from((rows, shape.embed))))
    }

    fn bwd(
        &self,
        frames: &Tensor,
        params: &Tensor,
        res: &Tensor,
        grad_res: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let slot = self.saved.as_ref().ok_or_else(|| {
            candle_core::Error::Msg("patch encoder built without backward".into())
        })?;
        let guard = slot
            .lock()
            .map_err(|_| candle_core::Error::Msg("encoder state poisoned".into()))?;
        let saved = guard.as_ref().ok_or_else(|| {
            candle_core::Error::Msg("patch encoder: no forward pass saved".into())
        })?;
        let (params_v, y, dy) = (to_vec(params)?, to_vec(res)?, to_vec(grad_res)?);
        let grad = with_values(frames, |f| {
            backward(&self.shape, f, &params_v, saved, &y, &dy)
        })?;
        // The raw frames need no gradient: they are data.
        Ok((
            None,
            Some(Tensor::from_vec(grad, params.shape(), params.device())?),
        ))
    }
}

/// Applies the fused encoder to `frames` `(R, C, H, W)` with flat `params`; builds the
/// backward pass only when `params` takes part in a graph.
pub fn encode(frames: &Tensor, params: &Tensor, shape: EncoderShape) -> Result<Tensor> {
    let frames = frames.contiguous()?;
    let params = params.contiguous()?;
    if params.track_op() {
        frames.apply_op2(&params, PatchEncoder::new(shape, true))
    } else {
        frames.apply_op2_no_bwd(&params, &PatchEncoder::new(shape, false))
    }
}
