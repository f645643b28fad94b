//! The fused kernels against the plain candle composition they replace: the same values
//! and the same gradients for every parameter, on random inputs.

use crate::actor::{Actor, ActorInput, LearnedKind, NetConfig, reseed, sorted_vars};
use crate::obs::ObsSpec;
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random(shape: &[usize], rng: &mut ChaCha8Rng) -> Tensor {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).expect("tensor")
}

fn small_net(local_window: usize, frames: usize, mates_channel: bool) -> NetConfig {
    NetConfig {
        obs: ObsSpec {
            size: 16,
            frames,
            local_window,
            mates_channel,
        },
        enc1: 6,
        enc2: 10,
        embed: 24,
        hidden: 20,
        ..NetConfig::new(LearnedKind::DmeDrl)
    }
}

/// Largest |a - b| / (1 + |b|) over two equally shaped tensors.
fn max_rel_diff(a: &Tensor, b: &Tensor) -> f32 {
    let a = a
        .flatten_all()
        .expect("flat")
        .to_vec1::<f32>()
        .expect("vec");
    let b = b
        .flatten_all()
        .expect("flat")
        .to_vec1::<f32>()
        .expect("vec");
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs() / (1.0 + y.abs()))
        .fold(0.0, f32::max)
}

#[test]
fn fused_actor_matches_the_reference_in_values_and_every_gradient() {
    for (window, k, mates) in [(0, 1, true), (32, 3, true), (64, 4, false)] {
        let net = small_net(window, k, mates);
        let vm = VarMap::new();
        let actor = Actor::new(&net, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu))
            .expect("actor");
        reseed(&vm, 5).expect("reseed");
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let b = 7;
        let (c, h, w) = net.obs.frame_dims();
        // Frames in [0, 1] like real observations, some exactly zero.
        let frames = (random(&[b, k, c, h, w], &mut rng).relu().expect("relu"))
            .clamp(0.0, 1.0)
            .expect("clamp");
        let mask_values: Vec<f32> = (0..b * 8)
            .map(|i| if i % 3 == 0 { 0.0 } else { 1.0 })
            .collect();
        let input = ActorInput {
            frames: Some(frames),
            vector: random(&[b, net.vector_len()], &mut rng),
            mask: Tensor::from_vec(mask_values, (b, 8), &Device::Cpu).expect("mask"),
        };
        // A loss that weighs every unmasked logit differently.
        let weights = random(&[b, 8], &mut rng);
        let loss_of = |logits: &Tensor| {
            (logits * &input.mask)
                .expect("mul")
                .mul(&weights)
                .expect("mul")
                .sum_all()
                .expect("sum")
        };
        let fused = actor.forward(&input).expect("fused");
        let reference = actor.forward_reference(&input).expect("reference");
        assert!(max_rel_diff(&fused, &reference) < 1e-5, "logits differ");
        let no_grad = actor.forward_no_grad(&input).expect("no grad");
        assert!(
            max_rel_diff(&no_grad, &reference) < 1e-5,
            "no-grad logits differ"
        );
        let g_fused = loss_of(&fused).backward().expect("backward");
        let g_ref = loss_of(&reference).backward().expect("backward");
        for (name, var) in sorted_vars(&vm).expect("vars") {
            let gf = g_fused.get(var.as_tensor());
            let gr = g_ref.get(var.as_tensor());
            let (Some(gf), Some(gr)) = (gf, gr) else {
                panic!(
                    "{name}: gradient missing (fused {}, reference {})",
                    gf.is_some(),
                    gr.is_some()
                );
            };
            let d = max_rel_diff(gf, gr);
            assert!(
                d < 1e-4,
                "window {window} K {k}: {name} gradient differs by {d}"
            );
            let norm = gr
                .sqr()
                .expect("sqr")
                .sum_all()
                .expect("sum")
                .to_scalar::<f32>()
                .expect("scalar");
            // With one frame the hidden-to-hidden weights meet only the zero initial state.
            let must_move = !(k == 1 && name.ends_with("weight_hh_l0"));
            assert!(
                norm > 0.0 || !must_move,
                "{name}: zero reference gradient, the test would not see a bug"
            );
        }
    }
}

#[test]
fn the_fused_path_builds_no_backward_for_forward_only_calls() {
    let net = small_net(32, 2, true);
    let vm = VarMap::new();
    let actor =
        Actor::new(&net, VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu)).expect("actor");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (c, h, w) = net.obs.frame_dims();
    let input = ActorInput {
        frames: Some(random(&[2, 2, c, h, w], &mut rng)),
        vector: random(&[2, net.vector_len()], &mut rng),
        mask: Tensor::ones((2, 8), DType::F32, &Device::Cpu).expect("mask"),
    };
    let logits = actor.forward_no_grad(&input).expect("logits");
    assert!(!logits.track_op());
}
