//! Tests of the `maddpg` module: gradient coverage, the update maths against hand
//! computations, Gumbel-softmax, determinism, weight publishing, and a small learning task.

use super::*;
use crate::adam::sorted_vars;
use crate::config::ActorGradient;
use crate::replay::{EpisodeRecord, ReplaySpec, StepRecord};
use crate::testutil::{all_params, filled_replay, tiny_cfg, tiny_net, values};
use candle_core::Var;
use candle_nn::Init;
use rand::SeedableRng;
use robot_agent::actor::{ActorRuntime, LearnedKind, layout_hash, load_flat};

fn tensor(v: &[f32]) -> Tensor {
    Tensor::new(v, &Device::Cpu).expect("tensor")
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all()
        .expect("flat")
        .to_vec1::<f32>()
        .expect("values")
}

/// Asserts that `grads` holds a non-zero gradient for every variable of `vm`.
#[track_caller]
fn check_every_var_has_a_gradient(vm: &VarMap, grads: &candle_core::backprop::GradStore) {
    let vars = sorted_vars(vm).expect("vars");
    assert!(!vars.is_empty());
    for (name, var) in vars {
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("no gradient reaches {name}"));
        let norm = g.sqr().expect("sqr").sum_all().expect("sum");
        let norm = norm.to_scalar::<f32>().expect("scalar");
        assert!(
            norm > 0.0 && norm.is_finite(),
            "{name}: gradient norm^2 {norm}"
        );
    }
}

#[test]
fn gradients_reach_every_parameter_of_actor_and_critic() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let net = tiny_net(kind);
        let replay = filled_replay(&net, 3, 6, 1);
        let mut m = Maddpg::new(net, 3, tiny_cfg(1)).expect("maddpg");
        let batch = m.sample_batch(&replay).expect("batch");
        let y = m.targets(&batch).expect("targets");
        let (critic_loss, _) = m.critic_loss(&batch, &y).expect("critic loss");
        check_every_var_has_a_gradient(&m.critic_vm, &critic_loss.backward().expect("bwd"));
        for estimator in [ActorGradient::ExpectedQ, ActorGradient::GumbelSt] {
            m.cfg.actor_gradient = estimator;
            let actor_loss = m.actor_loss(&batch).expect("actor loss");
            check_every_var_has_a_gradient(&m.actor_vm, &actor_loss.backward().expect("bwd"));
        }
    }
}

#[test]
fn the_semi_mdp_target_discounts_by_the_action_s_duration() {
    let t = |v: &[f32]| Tensor::from_slice(v, (v.len(), 1), &Device::Cpu).expect("tensor");
    // gamma 0.9 per 20 ticks: a 20-tick action is discounted by 0.9, a 40-tick one by
    // 0.81, a 10-tick one by sqrt(0.9); terminal transitions do not bootstrap.
    let y = td_target_smdp(
        &t(&[1.0, 1.0, 1.0, 1.0]),
        &t(&[0.0, 0.0, 0.0, 1.0]),
        &t(&[10.0, 10.0, 10.0, 10.0]),
        &t(&[20.0, 40.0, 10.0, 20.0]),
        0.9,
        20.0,
    )
    .expect("target");
    let got = flat(&y);
    let want = [1.0 + 9.0, 1.0 + 8.1, 1.0 + 10.0 * 0.9f32.sqrt(), 1.0];
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-4, "{got:?} vs {want:?}");
    }
    assert!(!y.track_op(), "targets are constants");
}

#[test]
fn td_target_masks_terminal_transitions() {
    // NumPy:
    //   r = np.array([1.0, 0.5, -0.25, 2.0]); term = np.array([0, 1, 0, 1])
    //   q_next = np.array([10.0, 10.0, 4.0, -3.0]); gamma = 0.5
    //   r + gamma * (1 - term) * q_next  ->  [6.0, 0.5, 1.75, 2.0]
    let y = td_target(
        &tensor(&[1.0, 0.5, -0.25, 2.0]),
        &tensor(&[0.0, 1.0, 0.0, 1.0]),
        &tensor(&[10.0, 10.0, 4.0, -3.0]),
        0.5,
    )
    .expect("td");
    assert_eq!(flat(&y), vec![6.0, 0.5, 1.75, 2.0]);
}

fn var_map_with(values: &[f32]) -> VarMap {
    let vm = VarMap::new();
    vm.get(
        values.len(),
        "w",
        Init::Const(0.0),
        DType::F32,
        &Device::Cpu,
    )
    .expect("var");
    sorted_vars(&vm).expect("vars")[0]
        .1
        .set(&tensor(values))
        .expect("set");
    vm
}

#[test]
fn soft_update_matches_a_hand_computation() {
    // NumPy:
    //   target = np.array([1.0, 2.0, 3.0]); online = np.array([11.0, -2.0, 0.5]); tau = 0.25
    //   tau * online + (1 - tau) * target  ->  [3.5, 1.0, 2.375]
    let target = var_map_with(&[1.0, 2.0, 3.0]);
    let online = var_map_with(&[11.0, -2.0, 0.5]);
    soft_update(&target, &online, 0.25).expect("soft update");
    assert_eq!(values(&target), vec![3.5, 1.0, 2.375]);
    assert_eq!(values(&online), vec![11.0, -2.0, 0.5]);
    soft_update(&target, &online, 1.0).expect("copy");
    assert_eq!(values(&target), values(&online));
    assert!(soft_update(&online, &online, 0.5).is_err());
    assert!(soft_update(&online, &online.clone(), 0.5).is_err());
}

#[test]
fn gumbel_softmax_st_is_one_hot_forward_soft_backward_and_samples_the_softmax() {
    // Row: logits [0, ln 2, ln 5, masked x5] -> softmax probabilities [1/8, 2/8, 5/8, 0...].
    let masked = robot_agent::actor::MASKED_LOGIT as f32;
    let mut row = [masked; N_SECTORS];
    row[..3].copy_from_slice(&[0.0, 2f32.ln(), 5f32.ln()]);
    let rows = 4000;
    let logits_var = Var::from_vec(row.repeat(rows), (rows, N_SECTORS), &Device::Cpu).expect("var");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let y = gumbel_softmax_st(logits_var.as_tensor(), 1.0, &mut rng).expect("gumbel");
    let v = flat(&y);
    let mut counts = [0usize; N_SECTORS];
    for r in 0..rows {
        let line = &v[r * N_SECTORS..(r + 1) * N_SECTORS];
        assert!(line.iter().all(|&x| x == 0.0 || x == 1.0), "{line:?}");
        assert_eq!(line.iter().sum::<f32>(), 1.0);
        counts[line.iter().position(|&x| x == 1.0).expect("one")] += 1;
    }
    assert!(
        counts[3..].iter().all(|&c| c == 0),
        "masked sector chosen: {counts:?}"
    );
    for (k, p) in [0.125, 0.25, 0.625].iter().enumerate() {
        let freq = counts[k] as f64 / rows as f64;
        assert!((freq - p).abs() < 0.03, "sector {k}: {freq} vs {p}");
    }
    // The same seed gives the same samples.
    let again = gumbel_softmax_st(
        logits_var.as_tensor(),
        1.0,
        &mut ChaCha8Rng::seed_from_u64(5),
    )
    .expect("gumbel");
    assert_eq!(flat(&again), v);
    // The gradient is the soft sample's: non-zero on the unmasked logits.
    let w = tensor(&[1.0, -1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let loss = y.broadcast_mul(&w).expect("mul").sum_all().expect("sum");
    let grads = loss.backward().expect("bwd");
    let g = flat(
        grads
            .get(logits_var.as_tensor())
            .expect("gradient reaches the logits"),
    );
    assert!(g.iter().any(|&x| x != 0.0));
    assert!(g.iter().all(|x| x.is_finite()));
}

#[test]
fn targets_start_as_copies_and_then_trail_the_online_nets_by_tau() {
    let net = tiny_net(LearnedKind::DmeDrl);
    let replay = filled_replay(&net, 2, 4, 2);
    let mut m = Maddpg::new(net, 2, tiny_cfg(2)).expect("maddpg");
    let before = all_params(&m);
    assert_eq!(before[0], before[1], "target actor is a copy");
    assert_eq!(before[2], before[3], "target critic is a copy");
    let batch = m.sample_batch(&replay).expect("batch");
    m.update(&batch).expect("update");
    let after = all_params(&m);
    let tau = m.config().tau as f32;
    for (online, target) in [(0, 1), (2, 3)] {
        assert_ne!(after[online], before[online], "online net {online} moved");
        for ((t, o), t0) in after[target]
            .iter()
            .zip(&after[online])
            .zip(&before[target])
        {
            let want = tau * o + (1.0 - tau) * t0;
            assert!((t - want).abs() <= 1e-6, "{t} vs {want}");
        }
    }
    assert_eq!(m.updates(), 1);
}

#[test]
fn prefetched_updates_equal_the_sequential_loop_bit_for_bit() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let net = tiny_net(kind);
        let replay = filled_replay(&net, 3, 5, 4);
        let mut seq = Maddpg::new(net, 3, tiny_cfg(5)).expect("maddpg");
        let seq_losses: Vec<f64> = (0..5)
            .map(|_| {
                let batch = seq.sample_batch(&replay).expect("batch");
                seq.update(&batch).expect("update").critic_loss
            })
            .collect();
        let mut pre = Maddpg::new(net, 3, tiny_cfg(5)).expect("maddpg");
        let pre_losses: Vec<f64> = pre
            .run_updates(&replay, 5)
            .expect("updates")
            .iter()
            .map(|s| s.critic_loss)
            .collect();
        assert_eq!(seq_losses, pre_losses, "{kind:?}");
        assert_eq!(all_params(&seq), all_params(&pre), "{kind:?}");
        // The sampling RNG ended in the same state: the next minibatch is the same.
        let a = seq.sample_batch(&replay).expect("batch");
        let b = pre.sample_batch(&replay).expect("batch");
        assert_eq!(
            a.reward
                .flatten_all()
                .expect("flat")
                .to_vec1::<f32>()
                .expect("v"),
            b.reward
                .flatten_all()
                .expect("flat")
                .to_vec1::<f32>()
                .expect("v")
        );
    }
}

#[test]
fn the_same_seed_gives_bit_identical_losses_and_parameters() {
    let cases = [
        (LearnedKind::DmeDrl, ActorGradient::ExpectedQ),
        (LearnedKind::Maddpg, ActorGradient::ExpectedQ),
        (LearnedKind::DmeDrl, ActorGradient::GumbelSt),
    ];
    for (kind, actor_gradient) in cases {
        let net = tiny_net(kind);
        let run = |seed: u64| {
            let replay = filled_replay(&net, 3, 5, 4);
            let cfg = TrainConfig {
                actor_gradient,
                ..tiny_cfg(seed)
            };
            let mut m = Maddpg::new(net, 3, cfg).expect("maddpg");
            let stats: Vec<(f64, f64, f64)> = (0..4)
                .map(|_| {
                    let batch = m.sample_batch(&replay).expect("batch");
                    let s = m.update(&batch).expect("update");
                    (s.critic_loss, s.actor_loss, s.q_mean)
                })
                .collect();
            (stats, all_params(&m))
        };
        let (a, b, c) = (run(7), run(7), run(8));
        assert_eq!(a.0, b.0, "{kind:?} {actor_gradient:?} losses");
        assert_eq!(a.1, b.1, "{kind:?} {actor_gradient:?} parameters");
        assert_ne!(a.1, c.1, "{kind:?}: another seed, other parameters");
    }
}

#[test]
fn published_weights_load_into_the_robot_actor() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let net = tiny_net(kind);
        let m = Maddpg::new(net, 2, tiny_cfg(3)).expect("maddpg");
        let rt = ActorRuntime::new(&net, 99).expect("runtime");
        assert_eq!(
            layout_hash(m.actor_var_map()).expect("hash"),
            rt.layout_hash()
        );
        load_flat(rt.var_map(), &m.actor_weights().expect("weights")).expect("load");
        let replay = filled_replay(&net, 2, 2, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let batch = replay.sample(1, &mut rng).expect("batch");
        let input =
            actor_rows(batch.frames.as_ref(), &batch.vector, &batch.mask, &net).expect("rows");
        let want = flat(&m.actor().forward(&input).expect("forward"));
        // Robot 0 of the sampled transition, through the robot's own entry point.
        let frames = input
            .frames
            .as_ref()
            .map(|f| flat(&f.narrow(0, 0, 1).expect("row")))
            .unwrap_or_default();
        let vector = flat(&input.vector.narrow(0, 0, 1).expect("row"));
        let mask_row = flat(&input.mask.narrow(0, 0, 1).expect("row"));
        let mut mask = [false; N_SECTORS];
        for (k, m) in mask.iter_mut().enumerate() {
            *m = mask_row[k] == 1.0;
        }
        let got = rt.logits(&frames, &vector, &mask).expect("logits");
        // The same function, not always the same bits: a one-row forward and a batched one
        // may take different gemm kernels (on an AMD EPYC the last bit of a logit differs;
        // on the Intel Xeon of earlier runs they were equal). Wrongly loaded weights miss
        // by orders of magnitude more than this tolerance.
        for (k, (g, w)) in got.iter().zip(&want[..N_SECTORS]).enumerate() {
            assert!(
                (g - w).abs() <= 1e-5 * w.abs().max(1e-3),
                "{kind:?} sector {k}: robot {g}, trainer {w}"
            );
        }
    }
}

/// Single-transition episodes of the synthetic task: robot `i`'s vector holds a one-hot
/// of a random target sector plus noise in its first 8 entries; the reward is 1 for the
/// target sector, 0 otherwise; every episode ends in a terminal state.
fn bandit_episode(spec: &ReplaySpec, e: u32, rng: &mut ChaCha8Rng, act: bool) -> EpisodeRecord {
    let mut first = Vec::new();
    let mut last = Vec::new();
    for _ in 0..spec.n_robots {
        let target = rng.random_range(0..N_SECTORS);
        let mut vector: Vec<f32> = (0..spec.vector_len).map(|_| rng.random::<f32>()).collect();
        for (k, v) in vector.iter_mut().take(N_SECTORS).enumerate() {
            *v = if k == target { 1.0 } else { 0.0 } + 0.5 * rng.random::<f32>();
        }
        let action = if act {
            rng.random_range(0..N_SECTORS as u8)
        } else {
            target as u8
        };
        first.push(StepRecord {
            frame: Vec::new(),
            vector,
            mask: u8::MAX,
            action,
            reward_prev: 0.0,
            ticks_prev: 20,
            done: false,
        });
        last.push(StepRecord {
            frame: Vec::new(),
            vector: vec![0.0; spec.vector_len],
            mask: u8::MAX,
            action: 255,
            reward_prev: if usize::from(action) == target {
                1.0
            } else {
                0.0
            },
            ticks_prev: 20,
            done: true,
        });
    }
    EpisodeRecord {
        episode: e,
        rounds: vec![first, last],
    }
}

#[test]
fn a_small_maddpg_learns_a_one_step_task_well_above_chance() {
    let net = NetConfig {
        hidden: 32,
        ..NetConfig::new(LearnedKind::Maddpg)
    };
    let n_robots = 2;
    let cfg = TrainConfig {
        seed: 11,
        batch_size: 64,
        critic_hidden: 64,
        lr_actor: 1e-3,
        warmup_transitions: 0,
        ..TrainConfig::default()
    };
    assert_eq!(cfg.actor_gradient, ActorGradient::ExpectedQ);
    let spec = ReplaySpec::new(&net, n_robots);
    let mut replay = ReplayBuffer::new(spec, 4000);
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for e in 0..2000 {
        replay
            .push_episode(bandit_episode(&spec, e, &mut rng, true))
            .expect("push");
    }
    // Held-out observations whose recorded action is the right one (for scoring only).
    let mut eval = ReplayBuffer::new(spec, 1000);
    for e in 0..500 {
        eval.push_episode(bandit_episode(&spec, e, &mut rng, false))
            .expect("push");
    }
    let eval_batch = eval.sample(500, &mut rng).expect("eval batch");
    let correct: Vec<u32> = flat(
        &eval_batch
            .action
            .argmax(D::Minus1)
            .expect("argmax")
            .to_dtype(DType::F32)
            .expect("f32"),
    )
    .iter()
    .map(|&a| a as u32)
    .collect();
    let accuracy = |m: &Maddpg| {
        let greedy = m.greedy_actions(&eval_batch).expect("greedy");
        greedy.iter().zip(&correct).filter(|(a, b)| a == b).count() as f64 / greedy.len() as f64
    };
    let mut m = Maddpg::new(net, n_robots, cfg).expect("maddpg");
    let before = accuracy(&m);
    // 1600 updates: the observation has 107 values, 99 of them noise here.
    for _ in 0..1600 {
        let batch = m.sample_batch(&replay).expect("batch");
        m.update(&batch).expect("update");
    }
    let after = accuracy(&m);
    // Chance is 1/8. (With `ActorGradient::GumbelSt` this run stays near chance; see
    // docs/maddpg.md.)
    assert!(after > 0.6, "greedy accuracy {before} -> {after}");
}

/// A minibatch whose rewards are not finite makes the critic's gradient non-finite: the
/// update is refused with an error that names the network, and no weight moves.
#[test]
fn a_non_finite_gradient_is_refused_before_it_reaches_the_weights() {
    let net = tiny_net(LearnedKind::Maddpg);
    let replay = filled_replay(&net, 3, 6, 1);
    let mut m = Maddpg::new(net, 3, tiny_cfg(1)).expect("maddpg");
    let mut batch = m.sample_batch(&replay).expect("batch");
    let rows = batch.reward.dims().to_vec();
    batch.reward = Tensor::full(f32::NAN, rows, &Device::Cpu).expect("nan rewards");
    let before = all_params(&m);
    match m.update(&batch) {
        Err(UpdateError::NonFinite { network, update }) => {
            assert_eq!((network, update), ("critic", 0));
        }
        other => panic!("expected a refused critic update, got {other:?}"),
    }
    assert_eq!(before, all_params(&m));
    assert_eq!(m.updates(), 0);
}

/// Logits of every row of `batch` (with `frames` in place of the batch's) and the critic's
/// `Q_i` of the buffer actions.
fn actor_and_critic_outputs(m: &Maddpg, batch: &Batch, frames: &Tensor) -> (Vec<f32>, Vec<f32>) {
    let (b, n, v) = batch.vector.dims3().expect("dims");
    let f_dims = frames.dims().to_vec();
    let rows = Tensor::reshape(frames, [&[b * n][..], &f_dims[2..]].concat()).expect("rows");
    let input = ActorInput {
        frames: Some(rows),
        vector: batch.vector.reshape((b * n, v)).expect("vector"),
        mask: batch.mask.reshape((b * n, N_SECTORS)).expect("mask"),
    };
    let logits = m.actor.forward(&input).expect("logits");
    let q = m
        .critic
        .q_all(
            Some(&latest_frames(frames).expect("latest")),
            &batch.vector,
            &batch.action,
        )
        .expect("q");
    (flat(&logits), flat(&q))
}

#[test]
fn zero_map_init_starts_dme_drl_blind_to_the_frames_and_the_first_update_opens_the_map() {
    let net = tiny_net(LearnedKind::DmeDrl);
    let replay = filled_replay(&net, 3, 6, 1);
    for zero in [false, true] {
        let cfg = TrainConfig {
            zero_map_init: zero,
            ..tiny_cfg(1)
        };
        let mut m = Maddpg::new(net, 3, cfg).expect("maddpg");
        let batch = m.sample_batch(&replay).expect("batch");
        let frames = batch.frames.clone().expect("frames");
        let other = ((&frames * -1.0).expect("neg") + 1.0).expect("flip");
        let (la, qa) = actor_and_critic_outputs(&m, &batch, &frames);
        let (lb, qb) = actor_and_critic_outputs(&m, &batch, &other);
        assert_eq!(
            la == lb,
            zero,
            "actor logits blind to the frames iff zero_map_init"
        );
        assert_eq!(
            qa == qb,
            zero,
            "critic Q blind to the frames iff zero_map_init"
        );
        if zero {
            m.update(&batch).expect("update");
            let (la, qa) = actor_and_critic_outputs(&m, &batch, &frames);
            let (lb, qb) = actor_and_critic_outputs(&m, &batch, &other);
            assert_ne!(la, lb, "after an update the actor reads the frames");
            assert_ne!(qa, qb, "after an update the critic reads the frames");
        }
    }
}

#[test]
fn a_critic_without_the_map_has_no_encoder_and_ignores_the_frames() {
    let net = tiny_net(LearnedKind::DmeDrl);
    let replay = filled_replay(&net, 3, 6, 1);
    let cfg = TrainConfig {
        critic_reads_map: false,
        ..tiny_cfg(1)
    };
    let mut m = Maddpg::new(net, 3, cfg).expect("maddpg");
    assert!(
        crate::testutil::names(&m.critic_vm)
            .iter()
            .all(|n| !n.starts_with("critic.enc")),
        "no critic encoder"
    );
    assert!(
        crate::testutil::names(&m.actor_vm)
            .iter()
            .any(|n| n.starts_with("actor.enc")),
        "the actor keeps its encoder"
    );
    let batch = m.sample_batch(&replay).expect("batch");
    let frames = batch.frames.clone().expect("frames");
    let other = ((&frames * -1.0).expect("neg") + 1.0).expect("flip");
    let (la, qa) = actor_and_critic_outputs(&m, &batch, &frames);
    let (lb, qb) = actor_and_critic_outputs(&m, &batch, &other);
    assert_ne!(la, lb, "the actor reads the frames");
    assert_eq!(qa, qb, "the critic does not");
    m.update(&batch)
        .expect("the update runs without critic frames");
}
