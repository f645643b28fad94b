//! Tests of the `critic` module: self-first ordering, shapes, parameter sharing.

use super::*;
use crate::testutil::tiny_net;
use candle_core::{DType, Device};
use candle_nn::VarMap;
use rand::Rng;
use robot_agent::actor::{LearnedKind, reseed};

const B: usize = 4;
const N: usize = 3;

fn random(shape: &[usize], seed: u64) -> Tensor {
    let mut rng = shared::rng::rng_for(seed, shared::rng::Stream::Eval, 5);
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random::<f32>()).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).expect("tensor")
}

fn one_hot_actions(seed: u64) -> Tensor {
    let mut rng = shared::rng::rng_for(seed, shared::rng::Stream::Eval, 6);
    let mut v = vec![0f32; B * N * N_SECTORS];
    for row in 0..B * N {
        v[row * N_SECTORS + rng.random_range(0..N_SECTORS)] = 1.0;
    }
    Tensor::from_vec(v, (B, N, N_SECTORS), &Device::Cpu).expect("tensor")
}

struct Inputs {
    frames: Option<Tensor>,
    vector: Tensor,
    action: Tensor,
}

fn setup(kind: LearnedKind) -> (VarMap, Critic, Inputs) {
    let net = tiny_net(kind);
    let vm = VarMap::new();
    let vb = candle_nn::VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let critic = Critic::with_hidden(&net, N, 32, vb.pp("critic")).expect("critic");
    reseed(&vm, 3).expect("reseed");
    let (c, h, w) = net.obs.frame_dims();
    let frames = net.uses_frames().then(|| random(&[B, N, c, h, w], 1));
    let inputs = Inputs {
        frames,
        vector: random(&[B, N, net.vector_len()], 2),
        action: one_hot_actions(3),
    };
    (vm, critic, inputs)
}

fn rows(t: &Tensor) -> Vec<f32> {
    t.flatten_all()
        .expect("flat")
        .to_vec1::<f32>()
        .expect("values")
}

#[test]
fn self_first_order_puts_the_robot_first_then_the_others_in_index_order() {
    assert_eq!(self_first_order(1), vec![0]);
    assert_eq!(self_first_order(3), vec![0, 1, 2, 1, 0, 2, 2, 0, 1]);
    let x = Tensor::from_vec(
        (0..6u32).map(|v| v as f32).collect(),
        (1, 3, 2),
        &Device::Cpu,
    )
    .expect("tensor");
    let p = self_first(&x).expect("permute");
    assert_eq!(p.dims(), &[1, 3, 3, 2]);
    assert_eq!(
        rows(&p),
        vec![
            0., 1., 2., 3., 4., 5., 2., 3., 0., 1., 4., 5., 4., 5., 0., 1., 2., 3.
        ]
    );
}

#[test]
fn every_row_of_q_all_is_the_critic_of_that_robot_with_self_first_inputs() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let (_vm, critic, x) = setup(kind);
        let all = critic
            .q_all(x.frames.as_ref(), &x.vector, &x.action)
            .expect("q_all");
        assert_eq!(all.dims(), &[B * N, 1]);
        let all = rows(&all);
        let order = self_first_order(N);
        for i in 0..N {
            let idx =
                Tensor::from_vec(order[i * N..(i + 1) * N].to_vec(), N, &Device::Cpu).expect("idx");
            let pick = |t: &Tensor| t.index_select(&idx, 1).expect("select");
            let q = critic
                .forward(
                    x.frames.as_ref().map(pick).as_ref(),
                    &pick(&x.vector),
                    &pick(&x.action),
                )
                .expect("forward");
            assert_eq!(q.dims(), &[B, 1]);
            for (b, qb) in rows(&q).iter().enumerate() {
                let got = all[b * N + i];
                assert!(
                    (got - qb).abs() <= 1e-5,
                    "{kind:?} b {b} i {i}: {got} vs {qb}"
                );
            }
        }
    }
}

#[test]
fn swapping_two_robots_swaps_their_q_rows() {
    // Parameter sharing: the critic treats robots alike, so relabelling robots 0 and 1
    // relabels their Q values.
    let (_vm, critic, x) = setup(LearnedKind::DmeDrl);
    let swap = Tensor::from_vec(vec![1u32, 0, 2], N, &Device::Cpu).expect("idx");
    let pick = |t: &Tensor| t.index_select(&swap, 1).expect("select");
    let q = rows(
        &critic
            .q_all(x.frames.as_ref(), &x.vector, &x.action)
            .expect("q"),
    );
    let qs = rows(
        &critic
            .q_all(
                x.frames.as_ref().map(pick).as_ref(),
                &pick(&x.vector),
                &pick(&x.action),
            )
            .expect("q"),
    );
    for b in 0..B {
        assert!((q[b * N] - qs[b * N + 1]).abs() <= 1e-5);
        assert!((q[b * N + 1] - qs[b * N]).abs() <= 1e-5);
    }
}

#[test]
fn the_dme_drl_critic_needs_frames_and_has_its_own_encoder() {
    let (vm, critic, x) = setup(LearnedKind::DmeDrl);
    assert!(critic.q_all(None, &x.vector, &x.action).is_err());
    let names: Vec<String> = crate::testutil::names(&vm);
    assert!(
        names.iter().any(|n| n.starts_with("critic.enc.")),
        "{names:?}"
    );
    let (vm, _, _) = setup(LearnedKind::Maddpg);
    assert!(
        !crate::testutil::names(&vm)
            .iter()
            .any(|n| n.contains("enc"))
    );
}

#[test]
fn latest_frames_takes_the_last_history_entry() {
    let f = random(&[2, 3, 4, 5, 8, 8], 9);
    let l = latest_frames(&f).expect("latest");
    assert_eq!(l.dims(), &[2, 3, 5, 8, 8]);
    let direct = f
        .narrow(2, 3, 1)
        .expect("narrow")
        .squeeze(2)
        .expect("squeeze");
    assert_eq!(rows(&l), rows(&direct));
}

#[test]
fn q_of_every_own_action_equals_full_rows_with_that_action() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let (_vm, critic, x) = setup(kind);
        let features = self_first(
            &critic
                .features_no_grad(x.frames.as_ref(), &x.vector)
                .expect("features"),
        )
        .expect("self first");
        let actions = self_first(&x.action).expect("self first");
        let every = critic
            .q_every_own_action(&features, &actions)
            .expect("every action");
        assert_eq!(every.dims(), &[B * N, N_SECTORS]);
        let every = rows(&every);
        for k in 0..N_SECTORS {
            // Slot 0's action replaced by e_k, the others kept.
            let own: Vec<f32> = (0..B * N * N_SECTORS)
                .map(|i| if i % N_SECTORS == k { 1.0 } else { 0.0 })
                .collect();
            let own = Tensor::from_vec(own, (B, N, 1, N_SECTORS), &Device::Cpu).expect("own");
            let acts =
                Tensor::cat(&[&own, &actions.narrow(2, 1, N - 1).expect("rest")], 2).expect("cat");
            let q = rows(&critic.q_rows(&features, &acts).expect("rows"));
            for r in 0..B * N {
                let got = every[r * N_SECTORS + k];
                assert!(
                    (got - q[r]).abs() <= 1e-5 * (1.0 + q[r].abs()),
                    "{kind:?} row {r} action {k}: {got} vs {}",
                    q[r]
                );
            }
        }
    }
}
