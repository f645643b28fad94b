//! Fused CPU kernels for the actor and critic networks, as candle custom ops with
//! hand-written backward passes: the frame encoder ([`encoder`]) and the GRU over the `K`
//! frames of a history ([`gru`]). Each computes the same function as the plain candle
//! composition it replaces (tested against it, values and gradients), in fewer, larger
//! matrix products and without the per-node buffers of candle's autograd.

pub mod encoder;
pub mod gemm;
pub mod gru;

use candle_core::{CpuStorage, Layout, Result, Tensor};

/// The contiguous `f32` values of a CPU storage under `layout`.
pub(crate) fn cpu_slice<'a>(storage: &'a CpuStorage, layout: &Layout) -> Result<&'a [f32]> {
    let CpuStorage::F32(values) = storage else {
        candle_core::bail!("fused kernels take f32 tensors");
    };
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg("fused kernels take contiguous tensors".into()))?;
    Ok(&values[start..end])
}

/// A tensor's values, flattened (a copy).
pub(crate) fn to_vec(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_vec1::<f32>()
}

/// Runs `f` on a CPU tensor's contiguous values without copying them (unless the tensor
/// is not contiguous).
pub(crate) fn with_values<R>(t: &Tensor, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        candle_core::Storage::Cpu(cpu) => Ok(f(cpu_slice(cpu, layout)?)),
        _ => candle_core::bail!("fused kernels run on the CPU"),
    }
}

/// `x[i, j] = max(x[i, j] + bias[j], 0)` for a row-major `(rows, bias.len())` matrix.
pub(crate) fn add_bias_relu(x: &mut [f32], bias: &[f32]) {
    for row in x.chunks_exact_mut(bias.len()) {
        for (v, b) in row.iter_mut().zip(bias) {
            *v = (*v + b).max(0.0);
        }
    }
}

/// Zeroes the gradient where the ReLU output was not positive (candle passes the gradient
/// where the pre-activation is >= 0; the two differ only where it is exactly 0).
pub(crate) fn relu_mask_in_place(grad: &mut [f32], out: &[f32]) {
    for (g, &y) in grad.iter_mut().zip(out) {
        if y <= 0.0 {
            *g = 0.0;
        }
    }
}

/// Column sums of a row-major matrix with `cols` columns, written into `out`.
pub(crate) fn col_sums_into(x: &[f32], cols: usize, out: &mut [f32]) {
    out[..cols].fill(0.0);
    for row in x.chunks_exact(cols) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

/// Adds the column sums of a row-major matrix with `cols` columns to `out`.
pub(crate) fn add_col_sums(x: &[f32], cols: usize, out: &mut [f32]) {
    for row in x.chunks_exact(cols) {
        for (o, v) in out.iter_mut().zip(row) {
            *o += v;
        }
    }
}

#[cfg(test)]
mod tests;
