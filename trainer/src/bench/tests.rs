//! Tests of the `bench` module: a tiny measurement reports sane numbers.

use super::*;
use crate::testutil::tiny_net;

#[test]
fn a_tiny_measurement_reports_positive_rates_and_parameter_counts() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let r = measure_updates(tiny_net(kind), 2, 4, 3, 1).expect("bench");
        assert_eq!((r.iters, r.warmup, r.batch_size, r.n_robots), (3, 1, 4, 2));
        assert!(r.median_ms > 0.0 && r.updates_per_sec > 0.0);
        assert!(r.min_ms <= r.median_ms && r.median_ms <= r.max_ms);
        assert!(r.actor_params > 0 && r.critic_params > 0);
        assert!(r.replay_bytes_per_transition > 0.0);
        assert!(r.threads >= 1);
    }
}

#[test]
fn synthetic_episodes_pass_the_replay_validation() {
    let spec = ReplaySpec::new(&tiny_net(LearnedKind::DmeDrl), 3);
    let mut rng = shared::rng::rng_for(1, shared::rng::Stream::Eval, 1);
    let ep = synthetic_episode(&spec, 0, 5, true, &mut rng);
    assert_eq!(ep.rounds.len(), 6);
    let mut replay = ReplayBuffer::new(spec, 100);
    replay.push_episode(ep).expect("valid");
    assert_eq!(replay.len(), 5);
}
