//! The actor networks of the learned policies (candle), shared by the robot process (which
//! acts with them) and the trainer (which trains them), so the two cannot drift apart.
//!
//! - [`LearnedKind::DmeDrl`]: per-frame CNN -> GRU over the last `K` frames (zero initial
//!   state) -> MLP with the aux vector -> 8 sector logits.
//! - [`LearnedKind::Maddpg`]: the raw-MADDPG baseline, an MLP over the raw vector
//!   (aux + laser ranges): no map, no history.
//!
//! [`NetConfig`] switches the parts independently (`map`, `laser`, the frame spec), which
//! is how the ablations are built.
//!
//! The CNN is built from "patchify" convolutions whose stride equals their kernel, so each
//! is a gather plus a matmul. The encoder and the GRU run as fused kernels with
//! hand-written backward passes (`crate::kernels`); the plain candle composition of the
//! same function is kept as `forward_reference`, the oracle of their tests.
//!
//! Shapes: frames `(B, K, C, H, W)` (see `ObsSpec::frame_dims`), vector `(B, vector_len)`,
//! mask `(B, 8)` with 1 for sectors holding a reachable frontier; logits `(B, 8)`, masked
//! sectors set to [`MASKED_LOGIT`].
//!
//! candle's CPU RNG cannot be seeded, so every network is re-initialised from a seeded
//! ChaCha RNG after construction ([`reseed`]).

use crate::kernels::encoder::{EncoderShape, PATCH1, PATCH2, encode};
use crate::kernels::gru::{GruShape, gru_last};
use crate::obs::{AUX_DIM, GLOBAL_FEATURES, LASER_BEAMS, ObsSpec, SECTOR_FEATURES, SF_IS_NEAREST};
use candle_core::{D, DType, Device, Module, Result, Tensor};
use candle_nn::{GRU, GRUConfig, Linear, RNN, VarBuilder, VarMap, linear};
use rand::Rng;
use serde::{Deserialize, Serialize};
use shared::frontier::N_SECTORS;

/// Logit given to masked (empty) sectors.
pub const MASKED_LOGIT: f64 = -1e9;

/// Which learned policy a network belongs to (defined with the other policy names).
pub use shared::config::LearnedKind;

/// Network sizes and inputs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Which policy.
    pub kind: LearnedKind,
    /// Observation shape (views, channels and history length).
    pub obs: ObsSpec,
    /// Whether the actor reads map frames through the CNN and the GRU (DME-DRL; off in
    /// the "no CNN" ablation and in raw MADDPG).
    pub map: bool,
    /// Whether the vector ends with the laser ranges (raw MADDPG).
    pub laser: bool,
    /// Channels after the first patchify layer.
    pub enc1: usize,
    /// Channels after the second patchify layer.
    pub enc2: usize,
    /// Frame embedding width.
    pub embed: usize,
    /// Hidden width of the GRU and the MLP heads.
    pub hidden: usize,
    /// Weight `beta` of a fixed nearest-frontier prior added to the logits: `beta` on the
    /// sector holding the nearest reachable frontier (the aux vector's
    /// `SF_IS_NEAREST` feature), so that an untrained actor already acts like nearest
    /// frontier and learning adds a residual (0: off, the paper's actor).
    #[serde(default)]
    pub nf_prior: f32,
}

impl NetConfig {
    /// The default sizes for `kind`.
    pub fn new(kind: LearnedKind) -> Self {
        Self {
            kind,
            obs: ObsSpec::default(),
            map: kind == LearnedKind::DmeDrl,
            laser: kind == LearnedKind::Maddpg,
            enc1: 16,
            enc2: 32,
            embed: 128,
            hidden: 128,
            nf_prior: 0.0,
        }
    }

    /// Length of the scalar input vector (aux, plus the laser ranges if any).
    pub fn vector_len(&self) -> usize {
        AUX_DIM + if self.laser { LASER_BEAMS } else { 0 }
    }

    /// True if the policy reads map frames.
    pub fn uses_frames(&self) -> bool {
        self.map
    }

    /// The frame encoder's shapes.
    pub fn encoder_shape(&self) -> EncoderShape {
        let (channels, height, width) = self.obs.frame_dims();
        EncoderShape {
            channels,
            height,
            width,
            enc1: self.enc1,
            enc2: self.enc2,
            embed: self.embed,
        }
    }
}

/// Per-frame encoder: two patchify convolutions and a linear layer, each with a ReLU.
/// [`forward`](Self::forward) runs the fused kernel (`crate::kernels::encoder`);
/// [`forward_reference`](Self::forward_reference) the same function as plain candle ops.
#[derive(Debug, Clone)]
pub struct FrameEncoder {
    p1: Linear,
    p2: Linear,
    fc: Linear,
    shape: EncoderShape,
}

impl FrameEncoder {
    /// Builds the encoder for frames of `cfg.obs`.
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        let shape = cfg.encoder_shape();
        if !shape.is_valid() {
            candle_core::bail!(
                "frames of {}x{} cells do not divide into {}x{} patches",
                shape.height,
                shape.width,
                PATCH1 * PATCH2,
                PATCH1 * PATCH2
            );
        }
        Ok(Self {
            p1: linear(shape.channels * PATCH1 * PATCH1, cfg.enc1, vb.pp("p1"))?,
            p2: linear(cfg.enc1 * PATCH2 * PATCH2, cfg.enc2, vb.pp("p2"))?,
            fc: linear(shape.fc_inputs(), cfg.embed, vb.pp("fc"))?,
            shape,
        })
    }

    /// The encoder's shapes.
    pub fn shape(&self) -> &EncoderShape {
        &self.shape
    }

    /// All parameters as one flat tensor, in the fused kernel's order.
    fn flat_params(&self) -> Result<Tensor> {
        let mut parts = Vec::with_capacity(6);
        for layer in [&self.p1, &self.p2, &self.fc] {
            parts.push(layer.weight().flatten_all()?);
            let bias = layer
                .bias()
                .ok_or_else(|| candle_core::Error::Msg("encoder layer without bias".into()))?;
            parts.push(bias.clone());
        }
        Tensor::cat(&parts, 0)
    }

    /// `(B, C, H, W)` -> `(B, embed)`, with the fused kernel.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        encode(x, &self.flat_params()?, self.shape)
    }

    /// The same as [`forward`](Self::forward) without building a backward pass.
    pub fn forward_no_grad(&self, x: &Tensor) -> Result<Tensor> {
        encode(x, &self.flat_params()?.detach(), self.shape)
    }

    /// `(B, C, H, W)` -> `(B, embed)` as plain candle ops (the reference of the kernel).
    pub fn forward_reference(&self, x: &Tensor) -> Result<Tensor> {
        let b = x.dim(0)?;
        let s = &self.shape;
        let (c, g1y, g1x) = (s.channels, s.height / PATCH1, s.width / PATCH1);
        let (g2y, g2x) = (g1y / PATCH2, g1x / PATCH2);
        // (B, C, g1y, P1, g1x, P1) -> (B, g1y, g1x, C, P1, P1) -> (B, g1y*g1x, C*P1*P1)
        let h = x
            .reshape(vec![b, c, g1y, PATCH1, g1x, PATCH1])?
            .permute((0, 2, 4, 1, 3, 5))?
            .contiguous()?
            .reshape((b, g1y * g1x, c * PATCH1 * PATCH1))?;
        let h = self.p1.forward(&h)?.relu()?;
        // (B, g1y, g1x, E1) = (B, g2y, P2, g2x, P2, E1) -> (B, g2y, g2x, P2, P2, E1)
        let h = h
            .reshape(vec![b, g2y, PATCH2, g2x, PATCH2, s.enc1])?
            .permute((0, 1, 3, 2, 4, 5))?
            .contiguous()?
            .reshape((b, g2y * g2x, PATCH2 * PATCH2 * s.enc1))?;
        let h = self.p2.forward(&h)?.relu()?;
        self.fc.forward(&h.flatten_from(1)?)?.relu()
    }
}

/// The GRU over a frame history: candle's `GRU` (the reference) and the same variables as
/// one flat tensor for the fused kernel (`crate::kernels::gru`).
#[derive(Debug, Clone)]
struct HistoryGru {
    gru: GRU,
    params: [Tensor; 4],
    shape: GruShape,
}

impl HistoryGru {
    fn new(input: usize, hidden: usize, vb: VarBuilder) -> Result<Self> {
        let gru = candle_nn::gru(input, hidden, GRUConfig::default(), vb.clone())?;
        // The variables candle's GRU just created, fetched by name.
        let g = 3 * hidden;
        let params = [
            vb.get((g, input), "weight_ih_l0")?,
            vb.get((g, hidden), "weight_hh_l0")?,
            vb.get(g, "bias_ih_l0")?,
            vb.get(g, "bias_hh_l0")?,
        ];
        Ok(Self {
            gru,
            params,
            shape: GruShape { input, hidden },
        })
    }

    fn flat_params(&self) -> Result<Tensor> {
        let parts = self
            .params
            .iter()
            .map(|p| p.flatten_all())
            .collect::<Result<Vec<_>>>()?;
        Tensor::cat(&parts, 0)
    }

    /// Last hidden state `(B, H)` of `x` `(B, K, E)` from a zero state.
    fn last(&self, x: &Tensor, grad: bool) -> Result<Tensor> {
        let params = self.flat_params()?;
        if grad {
            gru_last(x, &params, self.shape)
        } else {
            gru_last(&x.detach(), &params.detach(), self.shape)
        }
    }

    /// The same with candle's GRU step by step (the reference of the kernel).
    fn last_reference(&self, x: &Tensor) -> Result<Tensor> {
        let (b, k) = (x.dim(0)?, x.dim(1)?);
        // Zero initial state (the reference code drew it at random on every pass).
        let mut state = self.gru.zero_state(b)?;
        for t in 0..k {
            state = self.gru.step(&x.narrow(1, t, 1)?.squeeze(1)?, &state)?;
        }
        Ok(state.h().clone())
    }
}

/// A batch of actor inputs.
#[derive(Debug, Clone)]
pub struct ActorInput {
    /// `(B, K, C, H, W)` frames, oldest first (DME-DRL only).
    pub frames: Option<Tensor>,
    /// `(B, vector_len)` aux or raw vector.
    pub vector: Tensor,
    /// `(B, 8)`: 1 where the sector holds a reachable frontier, else 0.
    pub mask: Tensor,
}

/// How [`Actor`] computes its map branch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    /// Fused kernels, with a backward pass.
    Fused,
    /// Fused kernels, forward only.
    FusedNoGrad,
    /// Plain candle ops (the reference).
    Reference,
}

/// An actor network (either kind).
#[derive(Debug, Clone)]
pub struct Actor {
    cfg: NetConfig,
    enc: Option<FrameEncoder>,
    gru: Option<HistoryGru>,
    h1: Linear,
    h2: Linear,
    out: Linear,
}

impl Actor {
    /// Builds an actor with names under `vb`.
    pub fn new(cfg: &NetConfig, vb: VarBuilder) -> Result<Self> {
        let (enc, gru, head_in) = if cfg.uses_frames() {
            (
                Some(FrameEncoder::new(cfg, vb.pp("enc"))?),
                Some(HistoryGru::new(cfg.embed, cfg.hidden, vb.pp("gru"))?),
                cfg.hidden + cfg.vector_len(),
            )
        } else {
            (None, None, cfg.vector_len())
        };
        Ok(Self {
            cfg: *cfg,
            enc,
            gru,
            h1: linear(head_in, cfg.hidden, vb.pp("h1"))?,
            h2: linear(cfg.hidden, cfg.hidden, vb.pp("h2"))?,
            out: linear(cfg.hidden, N_SECTORS, vb.pp("out"))?,
        })
    }

    /// The network's configuration.
    pub fn config(&self) -> &NetConfig {
        &self.cfg
    }

    /// Masked logits `(B, 8)` (fused kernels, differentiable).
    pub fn forward(&self, input: &ActorInput) -> Result<Tensor> {
        self.forward_with(input, Path::Fused)
    }

    /// Masked logits `(B, 8)` without building a backward pass through the map branch
    /// (acting, target networks).
    pub fn forward_no_grad(&self, input: &ActorInput) -> Result<Tensor> {
        Ok(self.forward_with(input, Path::FusedNoGrad)?.detach())
    }

    /// Masked logits `(B, 8)` with the plain candle composition, the reference the fused
    /// kernels are tested against.
    pub fn forward_reference(&self, input: &ActorInput) -> Result<Tensor> {
        self.forward_with(input, Path::Reference)
    }

    fn forward_with(&self, input: &ActorInput, path: Path) -> Result<Tensor> {
        let x = match (&self.enc, &self.gru, &input.frames) {
            (Some(enc), Some(gru), Some(frames)) => {
                let (b, k) = (frames.dim(0)?, frames.dim(1)?);
                let s = enc.shape();
                let flat = frames.reshape((b * k, s.channels, s.height, s.width))?;
                let e = match path {
                    Path::Fused => enc.forward(&flat)?,
                    Path::FusedNoGrad => enc.forward_no_grad(&flat)?,
                    Path::Reference => enc.forward_reference(&flat)?,
                }
                .reshape((b, k, self.cfg.embed))?;
                let h = match path {
                    Path::Fused => gru.last(&e, true)?,
                    Path::FusedNoGrad => gru.last(&e, false)?,
                    Path::Reference => gru.last_reference(&e)?,
                };
                Tensor::cat(&[&h, &input.vector], D::Minus1)?
            }
            (None, None, _) => input.vector.clone(),
            _ => candle_core::bail!("DME-DRL actor needs frames"),
        };
        let h = self.h1.forward(&x)?.relu()?;
        let h = self.h2.forward(&h)?.relu()?;
        let mut logits = self.out.forward(&h)?;
        if let Some(prior) = self.prior_logits(&input.vector)? {
            logits = (logits + prior)?;
        }
        mask_logits(&logits, &input.mask)
    }

    /// The fixed nearest-frontier prior the actor adds to its logits, `(B, 8)` (`None`
    /// without one): `nf_prior` on the nearest sector of each row, 0 elsewhere.
    pub fn prior_logits(&self, vector: &Tensor) -> Result<Option<Tensor>> {
        if self.cfg.nf_prior == 0.0 {
            return Ok(None);
        }
        Ok(Some(
            (nearest_sector_indicator(vector)? * f64::from(self.cfg.nf_prior))?,
        ))
    }
}

/// `(B, 8)`: the aux vector's "target is the nearest of all sectors" feature of each
/// sector (a constant of the observation, not differentiated).
fn nearest_sector_indicator(vector: &Tensor) -> Result<Tensor> {
    let cols: Vec<Tensor> = (0..N_SECTORS)
        .map(|k| vector.narrow(1, GLOBAL_FEATURES + SECTOR_FEATURES * k + SF_IS_NEAREST, 1))
        .collect::<Result<_>>()?;
    Ok(Tensor::cat(&cols, 1)?.detach())
}

/// Sets logits of masked sectors (mask 0) to [`MASKED_LOGIT`]; gradients flow only through
/// unmasked ones.
pub fn mask_logits(logits: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let neg = ((mask.ones_like()? - mask)? * MASKED_LOGIT)?;
    (logits * mask)? + neg
}

/// Every variable of `vm` with its name, sorted by name (the order every flat export,
/// reseeding and optimiser uses).
pub fn sorted_vars(vm: &VarMap) -> Result<Vec<(String, candle_core::Var)>> {
    let data = vm
        .data()
        .lock()
        .map_err(|_| candle_core::Error::Msg("var map lock poisoned".into()))?;
    let mut vars: Vec<(String, candle_core::Var)> =
        data.iter().map(|(n, v)| (n.clone(), v.clone())).collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(vars)
}

/// Re-initialises every variable of `vm` from a ChaCha RNG seeded with `seed`, in sorted
/// name order: weights uniform in `+-1/sqrt(fan_in)` (PyTorch's default for linear layers),
/// biases likewise with the fan-in of their weight. Makes initialisation reproducible
/// (candle's CPU RNG cannot be seeded).
pub fn reseed(vm: &VarMap, seed: u64) -> Result<()> {
    let vars = sorted_vars(vm)?;
    let dims_of = |name: &str| {
        vars.iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.dims().to_vec())
    };
    let mut rng = shared::rng::rng_for(seed, shared::rng::Stream::NetInit, 0);
    for (name, var) in &vars {
        let weight_name = name
            .replace("bias_ih", "weight_ih")
            .replace("bias_hh", "weight_hh")
            .replace("bias", "weight");
        let dims = dims_of(&weight_name).unwrap_or_else(|| var.dims().to_vec());
        let fan_in: usize = if dims.len() > 1 {
            dims[1..].iter().product()
        } else {
            dims[0]
        };
        let bound = 1.0 / (fan_in.max(1) as f32).sqrt();
        let values: Vec<f32> = (0..var.elem_count())
            .map(|_| rng.random_range(-bound..bound))
            .collect();
        var.set(&Tensor::from_vec(values, var.shape(), var.device())?)?;
    }
    Ok(())
}

/// A stable hash of the variables' names and shapes, to refuse weights of another layout.
pub fn layout_hash(vm: &VarMap) -> Result<u64> {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for (n, v) in sorted_vars(vm)? {
        for b in n.bytes() {
            h = shared::rng::splitmix64(h ^ u64::from(b));
        }
        for &d in v.dims() {
            h = shared::rng::splitmix64(h ^ d as u64);
        }
    }
    Ok(h)
}

/// Every parameter flattened in sorted-name order (for publishing weights over iceoryx2).
pub fn flat_params(vm: &VarMap) -> Result<Vec<f32>> {
    let mut out = Vec::new();
    for (_, v) in sorted_vars(vm)? {
        out.extend(v.as_tensor().flatten_all()?.to_vec1::<f32>()?);
    }
    Ok(out)
}

/// Loads parameters written by [`flat_params`].
pub fn load_flat(vm: &VarMap, flat: &[f32]) -> Result<()> {
    let vars = sorted_vars(vm)?;
    let total: usize = vars.iter().map(|(_, v)| v.elem_count()).sum();
    if total != flat.len() {
        candle_core::bail!(
            "weights hold {} values, the actor needs {total}",
            flat.len()
        );
    }
    let mut off = 0;
    for (_, v) in vars {
        let k = v.elem_count();
        v.set(&Tensor::from_slice(
            &flat[off..off + k],
            v.shape(),
            v.device(),
        )?)?;
        off += k;
    }
    Ok(())
}

/// An actor with its own variables on the CPU, for acting in a robot process.
pub struct ActorRuntime {
    vm: VarMap,
    actor: Actor,
    layout: u64,
}

impl ActorRuntime {
    /// A freshly initialised actor (seeded).
    pub fn new(cfg: &NetConfig, seed: u64) -> Result<Self> {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let actor = Actor::new(cfg, vb.pp("actor"))?;
        reseed(&vm, seed)?;
        let layout = layout_hash(&vm)?;
        Ok(Self { vm, actor, layout })
    }

    /// Loads weights from a safetensors file into a new actor of shape `cfg`.
    pub fn load(cfg: &NetConfig, path: &std::path::Path) -> Result<Self> {
        let mut rt = Self::new(cfg, 0)?;
        rt.vm.load(path)?;
        Ok(rt)
    }

    /// The variables.
    pub fn var_map(&self) -> &VarMap {
        &self.vm
    }

    /// The layout hash of the variables.
    pub fn layout_hash(&self) -> u64 {
        self.layout
    }

    /// The network.
    pub fn actor(&self) -> &Actor {
        &self.actor
    }

    /// Masked logits for one observation: `frames` holds `K` frames (oldest first,
    /// `K * frame_len` values) for DME-DRL and is ignored otherwise.
    pub fn logits(
        &self,
        frames: &[f32],
        vector: &[f32],
        mask: &[bool; N_SECTORS],
    ) -> Result<Vec<f32>> {
        let cfg = self.actor.config();
        let dev = Device::Cpu;
        let frames = if cfg.uses_frames() {
            let (c, h, w) = cfg.obs.frame_dims();
            Some(Tensor::from_slice(
                frames,
                (1, cfg.obs.frames, c, h, w),
                &dev,
            )?)
        } else {
            None
        };
        let mask: Vec<f32> = mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
        let input = ActorInput {
            frames,
            vector: Tensor::from_slice(vector, (1, vector.len()), &dev)?,
            mask: Tensor::from_vec(mask, (1, N_SECTORS), &dev)?,
        };
        self.actor
            .forward_no_grad(&input)?
            .squeeze(0)?
            .to_vec1::<f32>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reseeding_makes_two_actors_identical() {
        let cfg = NetConfig::new(LearnedKind::DmeDrl);
        let a = ActorRuntime::new(&cfg, 7).expect("actor");
        let b = ActorRuntime::new(&cfg, 7).expect("actor");
        let c = ActorRuntime::new(&cfg, 8).expect("actor");
        let fa = flat_params(a.var_map()).expect("flat");
        assert_eq!(fa, flat_params(b.var_map()).expect("flat"));
        assert_ne!(fa, flat_params(c.var_map()).expect("flat"));
    }

    #[test]
    fn masked_sectors_get_the_masked_logit_and_others_are_finite() {
        for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
            let cfg = NetConfig::new(kind);
            let rt = ActorRuntime::new(&cfg, 1).expect("actor");
            let frames = vec![0.5; cfg.obs.frames * cfg.obs.frame_len()];
            let vector = vec![0.1; cfg.vector_len()];
            let mut mask = [false; N_SECTORS];
            mask[2] = true;
            mask[5] = true;
            let l = rt.logits(&frames, &vector, &mask).expect("logits");
            for (k, v) in l.iter().enumerate() {
                if mask[k] {
                    assert!(v.is_finite() && v.abs() < 1e3, "{kind:?} sector {k}: {v}");
                } else {
                    assert_eq!(*v as f64, MASKED_LOGIT as f32 as f64);
                }
            }
        }
    }

    #[test]
    fn a_strong_nf_prior_makes_an_untrained_actor_pick_the_nearest_sector() {
        use crate::obs::{GLOBAL_FEATURES, SECTOR_FEATURES, SF_IS_NEAREST};
        for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
            let cfg = NetConfig {
                nf_prior: 50.0,
                ..NetConfig::new(kind)
            };
            let rt = ActorRuntime::new(&cfg, 1).expect("actor");
            let frames = vec![0.5; cfg.obs.frames * cfg.obs.frame_len()];
            for nearest in [1, 6] {
                let mut vector = vec![0.1; cfg.vector_len()];
                for k in 0..N_SECTORS {
                    vector[GLOBAL_FEATURES + SECTOR_FEATURES * k + SF_IS_NEAREST] =
                        if k == nearest { 1.0 } else { 0.0 };
                }
                let mask = [true; N_SECTORS];
                let l = rt.logits(&frames, &vector, &mask).expect("logits");
                let best = (0..N_SECTORS)
                    .max_by(|&a, &b| l[a].total_cmp(&l[b]))
                    .expect("a sector");
                assert_eq!(best, nearest, "{kind:?}: {l:?}");
            }
        }
    }

    #[test]
    fn flat_params_round_trip() {
        let cfg = NetConfig::new(LearnedKind::Maddpg);
        let a = ActorRuntime::new(&cfg, 3).expect("actor");
        let b = ActorRuntime::new(&cfg, 4).expect("actor");
        load_flat(b.var_map(), &flat_params(a.var_map()).expect("flat")).expect("load");
        assert_eq!(
            flat_params(a.var_map()).expect("flat"),
            flat_params(b.var_map()).expect("flat")
        );
        assert!(load_flat(b.var_map(), &[1.0, 2.0]).is_err());
    }
}
