//! The centralized critic, shared by all robots (parameter sharing: the robots are
//! homogeneous), used only in training.
//!
//! `Q_i(o_1..o_N, a_1..a_N)` reads the team's observations and actions ordered
//! **self-first**: robot `i`, then the others in index order. Per robot `j` the input is
//! `[FrameEncoder(latest frame of o_j) (DME-DRL only; the critic's own encoder weights),
//! vector_j, one-hot a_j]`; the `N` blocks are concatenated and fed to an MLP
//! `hidden -> hidden -> 1` (ReLU).
//!
//! For an update the `N` critics `Q_0..Q_{N-1}` of a minibatch are evaluated at once: the
//! per-robot features are computed once, `(B, N, F)`, permuted into the `N` self-first
//! orders, `(B, N, N, F)`, and flattened into `B * N` rows (row `b * N + i` is `Q_i` of
//! transition `b`).
//!
//! The actor's expected-Q gradient needs `Q_i` at each of the 8 own actions
//! ([`Critic::q_every_own_action`]). Only the own one-hot block of the first layer's input
//! changes between them, so the first layer is evaluated once per row and the 8 variants
//! add one weight column each: `fc1(x + e_k) = fc1(x) + W1[:, own_k]`. That is 8 times
//! less work in the widest layer than running `8 * B * N` full rows.

use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder, linear};
use robot_agent::actor::{FrameEncoder, NetConfig};
use shared::frontier::N_SECTORS;

/// Default hidden width of the critic MLP.
pub const DEFAULT_CRITIC_HIDDEN: usize = 256;

/// The centralized critic.
#[derive(Debug, Clone)]
pub struct Critic {
    enc: Option<FrameEncoder>,
    fc1: Linear,
    fc2: Linear,
    out: Linear,
    net: NetConfig,
    n_robots: usize,
    feature_dim: usize,
}

/// `order[i * N + s]` = the robot in slot `s` of robot `i`'s self-first order.
pub fn self_first_order(n_robots: usize) -> Vec<u32> {
    let mut order = Vec::with_capacity(n_robots * n_robots);
    for i in 0..n_robots {
        order.push(i as u32);
        order.extend((0..n_robots).filter(|&j| j != i).map(|j| j as u32));
    }
    order
}

/// `(B, N, D)` -> `(B, N, N, D)`: entry `[b, i, s]` is robot `order_i[s]`'s row, where
/// `order_i` is robot `i`'s self-first order.
pub fn self_first(x: &Tensor) -> Result<Tensor> {
    let (b, n, d) = x.dims3()?;
    let order = Tensor::from_vec(self_first_order(n), n * n, x.device())?;
    x.index_select(&order, 1)?.reshape((b, n, n, d))
}

impl Critic {
    /// A critic for `n_robots` robots with the default hidden width, names under `vb`.
    pub fn new(net: &NetConfig, n_robots: usize, vb: VarBuilder) -> Result<Self> {
        Self::with_hidden(net, n_robots, DEFAULT_CRITIC_HIDDEN, vb)
    }

    /// A critic with hidden width `hidden`.
    pub fn with_hidden(
        net: &NetConfig,
        n_robots: usize,
        hidden: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        if n_robots == 0 {
            candle_core::bail!("a critic needs at least one robot");
        }
        let enc = if net.uses_frames() {
            Some(FrameEncoder::new(net, vb.pp("enc"))?)
        } else {
            None
        };
        let feature_dim = net.vector_len() + if enc.is_some() { net.embed } else { 0 };
        let input = n_robots * (feature_dim + N_SECTORS);
        Ok(Self {
            enc,
            fc1: linear(input, hidden, vb.pp("fc1"))?,
            fc2: linear(hidden, hidden, vb.pp("fc2"))?,
            out: linear(hidden, 1, vb.pp("out"))?,
            net: *net,
            n_robots,
            feature_dim,
        })
    }

    /// Robots the critic was built for.
    pub fn n_robots(&self) -> usize {
        self.n_robots
    }

    /// Width `F` of one robot's observation features.
    pub fn feature_dim(&self) -> usize {
        self.feature_dim
    }

    /// Per-robot observation features `(B, N, F)`: `[encoder(latest frame), vector]`
    /// (DME-DRL) or the vector itself. `latest_frames` is `(B, N, C, H, W)`, `vector`
    /// `(B, N, V)`.
    pub fn features(&self, latest_frames: Option<&Tensor>, vector: &Tensor) -> Result<Tensor> {
        self.features_with(latest_frames, vector, true)
    }

    /// [`features`](Self::features) as constants (no backward pass).
    pub fn features_no_grad(
        &self,
        latest_frames: Option<&Tensor>,
        vector: &Tensor,
    ) -> Result<Tensor> {
        Ok(self.features_with(latest_frames, vector, false)?.detach())
    }

    fn features_with(
        &self,
        latest_frames: Option<&Tensor>,
        vector: &Tensor,
        grad: bool,
    ) -> Result<Tensor> {
        let (b, n, _) = vector.dims3()?;
        match (&self.enc, latest_frames) {
            (Some(enc), Some(frames)) => {
                let s = enc.shape();
                let flat = frames.reshape((b * n, s.channels, s.height, s.width))?;
                let e = if grad {
                    enc.forward(&flat)?
                } else {
                    enc.forward_no_grad(&flat)?
                };
                Tensor::cat(&[&e.reshape((b, n, self.net.embed))?, vector], D::Minus1)
            }
            (None, _) => Ok(vector.clone()),
            (Some(_), None) => candle_core::bail!("the DME-DRL critic needs frames"),
        }
    }

    /// Q values `(B * N, 1)` from self-first features `(B, N, N, F)` and self-first
    /// one-hot actions `(B, N, N, 8)` (see [`self_first`]); row `b * N + i` is `Q_i`.
    pub fn q_rows(&self, features: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let (b, n, _, _) = features.dims4()?;
        let x = Tensor::cat(&[features, actions], D::Minus1)?
            .reshape((b * n, n * (self.feature_dim + N_SECTORS)))?;
        self.mlp(&x)
    }

    /// `Q_i` for every robot `i` of every transition, `(B * N, 1)`, from the team's latest
    /// frames `(B, N, C, S, S)`, vectors `(B, N, V)` and one-hot actions `(B, N, 8)` in
    /// robot index order.
    pub fn q_all(
        &self,
        latest_frames: Option<&Tensor>,
        vector: &Tensor,
        action: &Tensor,
    ) -> Result<Tensor> {
        let f = self.features(latest_frames, vector)?;
        self.q_rows(&self_first(&f)?, &self_first(action)?)
    }

    /// [`q_all`](Self::q_all) as constants, without a backward pass (target critic).
    pub fn q_all_no_grad(
        &self,
        latest_frames: Option<&Tensor>,
        vector: &Tensor,
        action: &Tensor,
    ) -> Result<Tensor> {
        let f = self.features_no_grad(latest_frames, vector)?;
        Ok(self
            .q_rows(&self_first(&f)?, &self_first(action)?)?
            .detach())
    }

    /// `Q_i` with robot `i`'s own action replaced by each of the 8 one-hot actions and the
    /// others' actions kept, `(B * N, 8)` (column k: own action `e_k`), as constants.
    /// `features` `(B, N, N, F)` and `actions` `(B, N, N, 8)` are self-first; slot 0's
    /// action is ignored.
    pub fn q_every_own_action(&self, features: &Tensor, actions: &Tensor) -> Result<Tensor> {
        let (b, n, _, f) = features.dims4()?;
        let rows = b * n;
        let own_zero = actions.narrow(2, 0, 1)?.zeros_like()?;
        let actions = if n > 1 {
            Tensor::cat(&[&own_zero, &actions.narrow(2, 1, n - 1)?], 2)?
        } else {
            own_zero
        };
        let x = Tensor::cat(&[features, &actions], D::Minus1)?
            .reshape((rows, n * (f + N_SECTORS)))?
            .detach();
        let base = self.fc1.forward(&x)?.detach(); // (rows, hidden)
        let w1 = self.fc1.weight().detach(); // (hidden, n * (F + 8))
        // Row k: the first-layer weights of own action k, (8, hidden).
        let own = w1.narrow(1, f, N_SECTORS)?.t()?.contiguous()?;
        let hidden = base.dim(1)?;
        let pre = base
            .unsqueeze(0)?
            .broadcast_add(&own.unsqueeze(1)?)?
            .reshape((N_SECTORS * rows, hidden))?; // row k * rows + r
        let h = pre.relu()?;
        let h = self.fc2.forward(&h)?.relu()?;
        let q = self.out.forward(&h)?; // (8 * rows, 1)
        Ok(q.reshape((N_SECTORS, rows))?.t()?.contiguous()?.detach())
    }

    /// `Q` of robot 0 of the given inputs, `(B, 1)`: the inputs must already be ordered
    /// self-first (the robot being evaluated in slot 0). Shapes as in [`q_all`](Self::q_all).
    pub fn forward(
        &self,
        latest_frames: Option<&Tensor>,
        vector: &Tensor,
        action: &Tensor,
    ) -> Result<Tensor> {
        let f = self.features(latest_frames, vector)?;
        let (b, n, _) = f.dims3()?;
        let x = Tensor::cat(&[&f, action], D::Minus1)?
            .reshape((b, n * (self.feature_dim + N_SECTORS)))?;
        self.mlp(&x)
    }

    /// The MLP on flattened inputs `(R, N * (F + 8))` -> `(R, 1)`.
    fn mlp(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.fc1.forward(x)?.relu()?;
        let h = self.fc2.forward(&h)?.relu()?;
        self.out.forward(&h)
    }
}

/// The latest frame of each history: `(B, N, K, C, H, W)` -> `(B, N, C, H, W)`.
pub fn latest_frames(frames: &Tensor) -> Result<Tensor> {
    let k = frames.dim(2)?;
    frames.narrow(2, k - 1, 1)?.squeeze(2)
}

#[cfg(test)]
mod tests;
