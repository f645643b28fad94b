#!/usr/bin/env python3
"""PyTorch (CPU) replica of one MADDPG update of dme's learned policies, the baseline of
`dme bench train --against PYTHON`.

The network shapes come from the Rust side as JSON (`--net`, written by `dme bench
train`), so the replica follows the shipped networks when they change; it refuses to run
(exit 2) if its parameter counts differ from the ones the Rust side expects
(`--expect-params ACTOR,CRITIC`).

What it mirrors, op for op:
  robot-agent/src/actor.rs     FrameEncoder (patchify 4x4 -> patchify 2x2 -> linear, ReLU
                               after each; frames (C, S, V*S) with V views side by side),
                               GRU over K frames from a zero state, MLP head with the
                               vector, 8 masked logits
  trainer/src/critic.rs        centralized critic: per robot [encoder(latest frame),
                               vector, one-hot action] in self-first order -> H -> H -> 1;
                               q_every_own_action (first layer once, + one weight column
                               per own action) with --expected-q factored
  trainer/src/maddpg.rs        update(): TD target with the target networks and a one-hot
                               Gumbel sample, critic MSE + clip + Adam, expected-Q actor
                               loss + logit regulariser + clip + Adam, soft updates
  trainer/src/adam.rs          Adam == torch.optim.Adam; clip == clip_grad_norm_

Timing: median of --iters updates after --warmup, one update at a time, minibatch creation
not timed (as trainer/src/bench.rs). Prints one JSON object.

Set-up (once; the registry serves CUDA builds of torch that run on the CPU):
    python3 -m venv ~/torch-venv && ~/torch-venv/bin/pip install torch numpy
"""

import argparse
import json
import math
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

N_SECTORS = 8
PATCH1 = 4
PATCH2 = 2
MASKED_LOGIT = -1e9


class Shapes:
    """The Rust NetConfig plus the constants the replica needs."""

    def __init__(self, d):
        self.kind = d["kind"]
        obs = d["obs"]
        self.size = obs["size"]
        self.frames = obs["frames"]
        self.views = 2 if obs.get("local_window", 0) > 0 else 1
        self.channels = 5 if obs.get("mates_channel", True) else 4
        self.map = d["map"]
        self.laser = d["laser"]
        self.enc1, self.enc2 = d["enc1"], d["enc2"]
        self.embed, self.hidden = d["embed"], d["hidden"]
        self.vector_len = d["vector_len"]
        self.critic_hidden = d["critic_hidden"]

    @property
    def height(self):
        return self.size

    @property
    def width(self):
        return self.size * self.views


class Encoder(nn.Module):
    """Two patchify layers (reshape + permute + Linear) and a Linear, ReLU after each."""

    def __init__(self, s):
        super().__init__()
        self.s = s
        g2y = s.height // (PATCH1 * PATCH2)
        g2x = s.width // (PATCH1 * PATCH2)
        self.p1 = nn.Linear(s.channels * PATCH1 * PATCH1, s.enc1)
        self.p2 = nn.Linear(s.enc1 * PATCH2 * PATCH2, s.enc2)
        self.fc = nn.Linear(g2y * g2x * s.enc2, s.embed)

    def forward(self, x):  # (R, C, H, W) -> (R, E)
        s = self.s
        r = x.shape[0]
        g1y, g1x = s.height // PATCH1, s.width // PATCH1
        g2y, g2x = g1y // PATCH2, g1x // PATCH2
        h = x.reshape(r, s.channels, g1y, PATCH1, g1x, PATCH1).permute(0, 2, 4, 1, 3, 5)
        h = F.relu(self.p1(h.reshape(r, g1y * g1x, s.channels * PATCH1 * PATCH1)))
        h = h.reshape(r, g2y, PATCH2, g2x, PATCH2, s.enc1).permute(0, 1, 3, 2, 4, 5)
        h = F.relu(self.p2(h.reshape(r, g2y * g2x, PATCH2 * PATCH2 * s.enc1)))
        return F.relu(self.fc(h.flatten(1)))


class Actor(nn.Module):
    def __init__(self, s):
        super().__init__()
        self.s = s
        if s.map:
            self.enc = Encoder(s)
            self.gru = nn.GRU(s.embed, s.hidden, batch_first=True)
            head_in = s.hidden + s.vector_len
        else:
            self.enc = self.gru = None
            head_in = s.vector_len
        self.h1 = nn.Linear(head_in, s.hidden)
        self.h2 = nn.Linear(s.hidden, s.hidden)
        self.out = nn.Linear(s.hidden, N_SECTORS)

    def forward(self, frames, vector, mask):  # frames (R, K, C, H, W) or None
        s = self.s
        if self.enc is not None:
            r, k = frames.shape[0], frames.shape[1]
            e = self.enc(frames.reshape(r * k, s.channels, s.height, s.width)).reshape(r, k, s.embed)
            _, h = self.gru(e)  # zero initial state
            x = torch.cat([h[0], vector], dim=-1)
        else:
            x = vector
        logits = self.out(F.relu(self.h2(F.relu(self.h1(x)))))
        return logits * mask + (1.0 - mask) * MASKED_LOGIT


def self_first_order(n):
    order = []
    for i in range(n):
        order.append(i)
        order.extend(j for j in range(n) if j != i)
    return order


class Critic(nn.Module):
    def __init__(self, s, n):
        super().__init__()
        self.s, self.n = s, n
        self.enc = Encoder(s) if s.map else None
        self.feature_dim = s.vector_len + (s.embed if s.map else 0)
        self.fc1 = nn.Linear(n * (self.feature_dim + N_SECTORS), s.critic_hidden)
        self.fc2 = nn.Linear(s.critic_hidden, s.critic_hidden)
        self.out = nn.Linear(s.critic_hidden, 1)
        self.register_buffer("order", torch.tensor(self_first_order(n), dtype=torch.long))

    def self_first(self, x):  # (B, N, D) -> (B, N, N, D)
        b, n, d = x.shape
        return x.index_select(1, self.order).reshape(b, n, n, d)

    def features(self, latest, vector):  # latest (B, N, C, H, W)
        if self.enc is None:
            return vector
        s = self.s
        b, n = vector.shape[0], vector.shape[1]
        e = self.enc(latest.reshape(b * n, s.channels, s.height, s.width)).reshape(b, n, s.embed)
        return torch.cat([e, vector], dim=-1)

    def mlp(self, x):
        return self.out(F.relu(self.fc2(F.relu(self.fc1(x)))))

    def q_rows(self, feats, acts):  # (B, N, N, F), (B, N, N, 8) -> (B*N, 1)
        b, n = feats.shape[0], feats.shape[1]
        return self.mlp(torch.cat([feats, acts], dim=-1).reshape(b * n, -1))

    def q_all(self, latest, vector, action):
        return self.q_rows(self.self_first(self.features(latest, vector)), self.self_first(action))

    @torch.no_grad()
    def q_every_own_action(self, feats, acts, factored):
        """(B*N, 8): Q_i with the own action replaced by each one-hot, others kept."""
        b, n, _, f = feats.shape
        k = N_SECTORS
        if factored:
            acts = torch.cat([torch.zeros_like(acts[:, :, :1]), acts[:, :, 1:]], dim=2)
            base = self.fc1(torch.cat([feats, acts], dim=-1).reshape(b * n, -1))
            own = self.fc1.weight[:, f:f + k].t()  # (8, H)
            h = F.relu(base.unsqueeze(0) + own.unsqueeze(1)).reshape(k * b * n, -1)
            q = self.out(F.relu(self.fc2(h)))
            return q.reshape(k, b * n).t()
        eye = torch.eye(k).reshape(k, 1, 1, 1, k).expand(k, b, n, 1, k).reshape(k * b, n, 1, k)
        fe = feats.unsqueeze(0).expand(k, b, n, n, f).reshape(k * b, n, n, f)
        ac = acts.unsqueeze(0).expand(k, b, n, n, k).reshape(k * b, n, n, k)
        ac = torch.cat([eye, ac[:, :, 1:]], dim=2) if n > 1 else eye
        return self.q_rows(fe, ac).reshape(k, b * n).t()


def params(m):
    return sum(p.numel() for p in m.parameters())


@torch.no_grad()
def reseed(m, gen):
    """Every parameter uniform in +-1/sqrt(fan_in) of its weight (actor.rs reseed)."""
    named = dict(m.named_parameters())
    for name in sorted(named):
        p = named[name]
        w = name.replace("bias_ih", "weight_ih").replace("bias_hh", "weight_hh").replace("bias", "weight")
        dims = list(named[w].shape) if w in named else list(p.shape)
        fan_in = math.prod(dims[1:]) if len(dims) > 1 else dims[0]
        bound = 1.0 / math.sqrt(max(fan_in, 1))
        p.uniform_(-bound, bound, generator=gen)


def one_hot_sample(logits, gen):
    """One-hot of argmax(logits + Gumbel noise): a sample of softmax(logits)."""
    u = torch.empty_like(logits).uniform_(1e-10, 1.0, generator=gen)
    idx = (logits - torch.log(-torch.log(u))).argmax(dim=-1, keepdim=True)
    return torch.zeros_like(logits).scatter_(-1, idx, 1.0)


class Update:
    """trainer/src/maddpg.rs Maddpg::update with the TrainConfig defaults."""

    gamma, tau, lr_actor, lr_critic, clip, actor_reg = 0.95, 0.01, 3e-4, 1e-3, 0.5, 1e-3

    def __init__(self, s, n, factored, seed):
        self.s, self.n, self.factored = s, n, factored
        gen = torch.Generator().manual_seed(seed)
        self.actor, self.critic = Actor(s), Critic(s, n)
        reseed(self.actor, gen)
        reseed(self.critic, gen)
        self.t_actor, self.t_critic = Actor(s), Critic(s, n)
        self.t_actor.load_state_dict(self.actor.state_dict())
        self.t_critic.load_state_dict(self.critic.state_dict())
        for p in list(self.t_actor.parameters()) + list(self.t_critic.parameters()):
            p.requires_grad_(False)
        self.opt_a = torch.optim.Adam(self.actor.parameters(), lr=self.lr_actor)
        self.opt_c = torch.optim.Adam(self.critic.parameters(), lr=self.lr_critic)
        self.gen = torch.Generator().manual_seed(seed + 1)

    def rows(self, frames, vector, mask):
        b, n, v = vector.shape
        f = None
        if frames is not None:
            s = self.s
            f = frames.reshape(b * n, s.frames, s.channels, s.height, s.width)
        return f, vector.reshape(b * n, v), mask.reshape(b * n, N_SECTORS)

    def step(self, bt):
        b, n, _ = bt["vector"].shape
        t0 = time.perf_counter()
        with torch.no_grad():
            nl = self.t_actor(*self.rows(bt["next_frames"], bt["next_vector"], bt["next_mask"]))
            na = one_hot_sample(nl, self.gen).reshape(b, n, N_SECTORS)
            nlat = bt["next_frames"][:, :, -1] if bt["next_frames"] is not None else None
            qn = self.t_critic.q_all(nlat, bt["next_vector"], na)
            term = bt["terminal"].reshape(b, 1).expand(b, n).reshape(b * n, 1)
            y = bt["reward"].reshape(b * n, 1) + self.gamma * (1.0 - term) * qn
        t1 = time.perf_counter()
        lat = bt["frames"][:, :, -1] if bt["frames"] is not None else None
        q = self.critic.q_all(lat, bt["vector"], bt["action"])
        lc = F.mse_loss(q, y)
        self.opt_c.zero_grad(set_to_none=True)
        lc.backward()
        torch.nn.utils.clip_grad_norm_(self.critic.parameters(), self.clip)
        self.opt_c.step()
        t2 = time.perf_counter()
        frames, vector, mask = self.rows(bt["frames"], bt["vector"], bt["mask"])
        logits = self.actor(frames, vector, mask)
        with torch.no_grad():
            feats = self.critic.self_first(self.critic.features(lat, bt["vector"]))
            acts = self.critic.self_first(bt["action"])
            qk = self.critic.q_every_own_action(feats, acts, self.factored)
        pg = -(torch.softmax(logits, dim=-1) * qk).sum(-1).mean()
        reg = (logits * mask).pow(2).sum() / max(float(mask.sum().item()), 1.0)
        la = pg + self.actor_reg * reg
        self.opt_a.zero_grad(set_to_none=True)
        la.backward()
        torch.nn.utils.clip_grad_norm_(self.actor.parameters(), self.clip)
        self.opt_a.step()
        t3 = time.perf_counter()
        with torch.no_grad():
            for tgt, src in ((self.t_actor, self.actor), (self.t_critic, self.critic)):
                for pt, ps in zip(tgt.parameters(), src.parameters()):
                    pt.mul_(1.0 - self.tau).add_(ps, alpha=self.tau)
        t4 = time.perf_counter()
        ms = lambda a, z: (z - a) * 1e3
        return {"target_ms": ms(t0, t1), "critic_ms": ms(t1, t2), "actor_ms": ms(t2, t3),
                "soft_update_ms": ms(t3, t4)}


def random_batch(s, n, b, gen):
    bits = torch.arange(N_SECTORS)

    def mask():
        m = torch.randint(1, 256, (b, n, 1), generator=gen)
        return ((m >> bits) & 1).float()

    m0 = mask()
    act = torch.multinomial(m0.reshape(-1, N_SECTORS), 1, generator=gen).reshape(b, n)
    fshape = (b, n, s.frames, s.channels, s.height, s.width)
    return {
        "frames": torch.rand(fshape, generator=gen) if s.map else None,
        "next_frames": torch.rand(fshape, generator=gen) if s.map else None,
        "vector": torch.rand(b, n, s.vector_len, generator=gen),
        "next_vector": torch.rand(b, n, s.vector_len, generator=gen),
        "mask": m0,
        "next_mask": mask(),
        "action": F.one_hot(act, N_SECTORS).float(),
        "reward": torch.rand(b, n, generator=gen) * 0.15 - 0.05,
        "terminal": (torch.rand(b, generator=gen) < 0.02).float(),
    }


@torch.no_grad()
def check_factored(s, n):
    """The factored every-action pass equals the naive one."""
    c = Critic(s, n)
    reseed(c, torch.Generator().manual_seed(3))
    gen = torch.Generator().manual_seed(4)
    b = 5
    feats = torch.rand(b, n, n, c.feature_dim, generator=gen)
    acts = F.one_hot(torch.randint(0, N_SECTORS, (b, n, n), generator=gen), N_SECTORS).float()
    d = (c.q_every_own_action(feats, acts, True) - c.q_every_own_action(feats, acts, False)).abs().max()
    return float(d)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--net", required=True, help="the Rust network as JSON (dme bench train writes it)")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--iters", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--expected-q", choices=["factored", "naive"], default="factored",
                    help="factored: the first critic layer once per row (what the Rust trainer does); "
                         "naive: 8 x B x N full rows")
    ap.add_argument("--expect-params", help="ACTOR,CRITIC parameter counts of the Rust networks")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    s = Shapes(json.loads(args.net))
    u = Update(s, args.robots, args.expected_q == "factored", args.seed)
    counts = (params(u.actor), params(u.critic))
    if args.expect_params:
        want = tuple(int(v) for v in args.expect_params.split(","))
        if want != counts:
            print(f"parameter counts differ: replica actor/critic {counts}, Rust {want}", file=sys.stderr)
            sys.exit(2)
    diff = check_factored(s, args.robots)
    if diff > 1e-4:
        print(f"factored and naive every-action passes differ by {diff}", file=sys.stderr)
        sys.exit(2)
    gen = torch.Generator().manual_seed(args.seed + 99)
    times, phases = [], {}
    for i in range(args.warmup + args.iters):
        bt = random_batch(s, args.robots, args.batch, gen)
        t0 = time.perf_counter()
        ph = u.step(bt)
        dt = (time.perf_counter() - t0) * 1e3
        if i >= args.warmup:
            times.append(dt)
            for k, v in ph.items():
                phases.setdefault(k, []).append(v)
    med = statistics.median(times)
    print(json.dumps({
        "torch": torch.__version__,
        "threads": args.threads,
        "batch": args.batch,
        "expected_q": args.expected_q,
        "median_ms": med,
        "min_ms": min(times),
        "max_ms": max(times),
        "updates_per_sec": 1e3 / med,
        "phases": {k: statistics.median(v) for k, v in phases.items()},
        "actor_params": counts[0],
        "critic_params": counts[1],
    }))


if __name__ == "__main__":
    main()
