//! Tests of the `adam` module: the update against a hand computation, clipping, and a
//! bit-exact state round trip.

use super::*;
use candle_core::{DType, Device};
use candle_nn::{Init, VarMap};

/// A var map with one variable `w` holding `values`.
fn one_var(values: &[f32]) -> (VarMap, Var) {
    let vm = VarMap::new();
    let t = vm
        .get(
            values.len(),
            "w",
            Init::Const(0.0),
            DType::F32,
            &Device::Cpu,
        )
        .expect("var");
    let var = sorted_vars(&vm).expect("vars").remove(0).1;
    var.set(&Tensor::new(values, &Device::Cpu).expect("tensor"))
        .expect("set");
    drop(t);
    (vm, var)
}

/// Gradients of `sum(w * g)` with respect to `w`, i.e. exactly `g`.
fn grads_equal_to(var: &Var, g: &[f32]) -> GradStore {
    let g = Tensor::new(g, &Device::Cpu).expect("tensor");
    (var.as_tensor() * g)
        .expect("mul")
        .sum_all()
        .expect("sum")
        .backward()
        .expect("backward")
}

fn value(var: &Var) -> Vec<f32> {
    var.as_tensor().to_vec1::<f32>().expect("values")
}

#[track_caller]
fn check_close(got: &[f32], expect: &[f64], tol: f64) {
    assert_eq!(got.len(), expect.len());
    for (g, e) in got.iter().zip(expect) {
        assert!(
            (f64::from(*g) - e).abs() <= tol,
            "got {got:?}, expected {expect:?}"
        );
    }
}

#[test]
fn two_adam_steps_match_a_hand_computation() {
    // Equivalent NumPy (torch.optim.Adam semantics):
    //   x = np.array([1.0, -2.0]); m = v = np.zeros(2); lr, b1, b2, eps = 0.1, 0.9, 0.999, 1e-8
    //   for t, g in [(1, np.array([0.5, 0.25])), (2, np.array([-1.0, 0.1]))]:
    //       m = b1 * m + (1 - b1) * g; v = b2 * v + (1 - b2) * g**2
    //       x -= lr * (m / (1 - b1**t)) / (np.sqrt(v / (1 - b2**t)) + eps)
    //   # after t=1: x = [0.900000002, -2.099999996]
    //   # after t=2: x = [0.9366103542405654, -2.1898575117368706]
    let (vm, var) = one_var(&[1.0, -2.0]);
    let mut adam = Adam::new(
        &vm,
        AdamParams {
            lr: 0.1,
            ..AdamParams::default()
        },
    )
    .expect("adam");
    adam.step(&grads_equal_to(&var, &[0.5, 0.25]))
        .expect("step");
    check_close(&value(&var), &[0.900000002, -2.099999996], 1e-6);
    adam.step(&grads_equal_to(&var, &[-1.0, 0.1]))
        .expect("step");
    check_close(
        &value(&var),
        &[0.9366103542405654, -2.1898575117368706],
        1e-6,
    );
    assert_eq!(adam.step_count(), 2);
    let state: HashMap<String, Tensor> = adam.state_tensors("opt").into_iter().collect();
    let m = state["opt.m.w"].to_vec1::<f32>().expect("m");
    check_close(&m, &[-0.055, 0.0325], 1e-7);
    let v = state["opt.v.w"].to_vec1::<f32>().expect("v");
    check_close(&v, &[0.00124975, 7.24375e-05], 1e-9);
}

#[test]
fn weight_decay_is_off_by_default_and_adds_an_l2_gradient_when_set() {
    // With a zero gradient and no decay nothing moves; with decay 0.5 the gradient becomes
    // 0.5 * w and the first step moves each weight by lr in the direction of -sign(w).
    let (vm, var) = one_var(&[2.0, -4.0]);
    let mut adam = Adam::new(&vm, AdamParams::default()).expect("adam");
    adam.step(&grads_equal_to(&var, &[0.0, 0.0])).expect("step");
    assert_eq!(value(&var), vec![2.0, -4.0]);
    let (vm, var) = one_var(&[2.0, -4.0]);
    let mut adam = Adam::new(
        &vm,
        AdamParams {
            lr: 0.1,
            weight_decay: 0.5,
            ..AdamParams::default()
        },
    )
    .expect("adam");
    adam.step(&grads_equal_to(&var, &[0.0, 0.0])).expect("step");
    check_close(&value(&var), &[1.9, -3.9], 1e-6);
}

#[test]
fn variables_without_gradient_are_left_alone() {
    let (vm, var) = one_var(&[1.0, 2.0]);
    let mut adam = Adam::new(&vm, AdamParams::default()).expect("adam");
    // A loss that does not involve `w`.
    let other = Var::new(&[3.0f32], &Device::Cpu).expect("var");
    let grads = other
        .as_tensor()
        .sum_all()
        .expect("sum")
        .backward()
        .expect("bwd");
    adam.step(&grads).expect("step");
    assert_eq!(value(&var), vec![1.0, 2.0]);
}

#[test]
fn clipping_scales_to_the_max_norm_and_returns_the_norm_before() {
    let (_vm, var) = one_var(&[0.0, 0.0]);
    let mut grads = grads_equal_to(&var, &[3.0, 4.0]);
    let norm = clip_grad_norm(std::slice::from_ref(&var), &mut grads, 1.0).expect("clip");
    assert!((norm - 5.0).abs() < 1e-9);
    let g = grads
        .get(var.as_tensor())
        .expect("grad")
        .to_vec1::<f32>()
        .expect("g");
    check_close(&g, &[0.6, 0.8], 1e-6);
    // Under the limit nothing changes.
    let mut grads = grads_equal_to(&var, &[0.3, 0.4]);
    let norm = clip_grad_norm(std::slice::from_ref(&var), &mut grads, 1.0).expect("clip");
    assert!((norm - 0.5).abs() < 1e-7);
    let g = grads
        .get(var.as_tensor())
        .expect("grad")
        .to_vec1::<f32>()
        .expect("g");
    assert_eq!(g, vec![0.3, 0.4]);
}

#[test]
fn restored_state_continues_bit_for_bit() {
    let grads_seq = [[0.5f32, -0.2], [0.1, 0.7], [-0.3, 0.3], [0.9, -0.9]];
    let (vm, var) = one_var(&[1.0, -1.0]);
    let mut adam = Adam::new(&vm, AdamParams::default()).expect("adam");
    for g in &grads_seq[..2] {
        adam.step(&grads_equal_to(&var, g)).expect("step");
    }
    let state: HashMap<String, Tensor> = adam.state_tensors("a").into_iter().collect();
    let (vm2, var2) = one_var(&value(&var));
    let mut adam2 = Adam::new(&vm2, AdamParams::default()).expect("adam");
    adam2
        .load_state(&state, "a", adam.step_count())
        .expect("load");
    for g in &grads_seq[2..] {
        adam.step(&grads_equal_to(&var, g)).expect("step");
        adam2.step(&grads_equal_to(&var2, g)).expect("step");
        assert_eq!(value(&var), value(&var2));
    }
    assert!(adam2.load_state(&HashMap::new(), "a", 0).is_err());
}
