//! Tests of the `checkpoint` module: a save/load round trip resumes bit for bit, and the
//! actor file is what robots load.

use super::*;
use crate::testutil::{ScratchDir, all_params, filled_replay, tiny_cfg, tiny_net};
use robot_agent::actor::{ActorRuntime, LearnedKind};

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all()
        .expect("flat")
        .to_vec1::<f32>()
        .expect("values")
}

#[test]
fn a_round_trip_gives_identical_actions_and_identical_further_updates() {
    for kind in [LearnedKind::DmeDrl, LearnedKind::Maddpg] {
        let dir = ScratchDir::new(&format!("ckpt-{kind:?}"));
        let net = tiny_net(kind);
        let replay = filled_replay(&net, 3, 6, 5);
        let mut m = Maddpg::new(net, 3, tiny_cfg(5)).expect("maddpg");
        for _ in 0..3 {
            let batch = m.sample_batch(&replay).expect("batch");
            m.update(&batch).expect("update");
        }
        let extra = CheckpointExtra {
            episode: 17,
            command: "dme train --seed 5",
            replay: Some(&replay),
        };
        m.save(dir.path(), &extra).expect("save");
        let Resumed {
            maddpg: mut back,
            meta,
            replay: back_replay,
        } = Maddpg::load(dir.path()).expect("load");
        let back_replay = back_replay.expect("replay saved");
        assert_eq!(back_replay, replay);
        assert_eq!((meta.episode, meta.updates), (17, 3));
        assert_eq!(meta.command, "dme train --seed 5");
        assert!(meta.created_unix > 0 && meta.has_replay);
        assert_eq!(all_params(&back), all_params(&m));

        // Identical actions for identical inputs, also through the robot's loader.
        let probe = back_replay
            .sample(
                4,
                &mut shared::rng::rng_for(0, shared::rng::Stream::Eval, 0),
            )
            .expect("probe");
        assert_eq!(
            back.greedy_actions(&probe).expect("a"),
            m.greedy_actions(&probe).expect("b")
        );
        let rt = ActorRuntime::load(&net, &dir.path().join(ACTOR_FILE)).expect("runtime");
        assert_eq!(
            robot_agent::actor::flat_params(rt.var_map()).expect("flat"),
            m.actor_weights().expect("weights")
        );

        // Identical further updates (sampling RNG, noise RNG and Adam state all restored).
        for _ in 0..3 {
            let b1 = m.sample_batch(&replay).expect("batch");
            let b2 = back.sample_batch(&back_replay).expect("batch");
            assert_eq!(flat(&b1.reward), flat(&b2.reward));
            let s1 = m.update(&b1).expect("update");
            let s2 = back.update(&b2).expect("update");
            assert_eq!(
                (s1.critic_loss, s1.actor_loss, s1.q_mean),
                (s2.critic_loss, s2.actor_loss, s2.q_mean)
            );
        }
        assert_eq!(all_params(&back), all_params(&m), "{kind:?}");
        for (a, b) in [
            (&m.actor_opt, &back.actor_opt),
            (&m.critic_opt, &back.critic_opt),
        ] {
            assert_eq!(a.step_count(), b.step_count());
            for ((na, ta), (nb, tb)) in a.state_tensors("x").iter().zip(&b.state_tensors("x")) {
                assert_eq!(na, nb);
                assert_eq!(flat(ta), flat(tb));
            }
        }
    }
}

#[test]
fn a_checkpoint_without_replay_loads_without_one() {
    let dir = ScratchDir::new("ckpt-no-replay");
    let net = tiny_net(LearnedKind::Maddpg);
    let m = Maddpg::new(net, 2, tiny_cfg(1)).expect("maddpg");
    let meta = m
        .save(dir.path(), &CheckpointExtra::default())
        .expect("save");
    assert!(!meta.has_replay);
    assert!(!dir.path().join(REPLAY_FILE).exists());
    let back = Maddpg::load(dir.path()).expect("load");
    assert!(back.replay.is_none());
    assert_eq!(read_meta(dir.path()).expect("meta"), meta);
}

#[test]
fn a_checkpoint_of_another_format_is_refused() {
    let dir = ScratchDir::new("ckpt-format");
    let net = tiny_net(LearnedKind::Maddpg);
    let m = Maddpg::new(net, 2, tiny_cfg(1)).expect("maddpg");
    let mut meta = m
        .save(dir.path(), &CheckpointExtra::default())
        .expect("save");
    meta.format += 1;
    std::fs::write(
        dir.path().join(META_FILE),
        serde_json::to_string(&meta).expect("json"),
    )
    .expect("write");
    let err = Maddpg::load(dir.path()).err().expect("refused");
    assert!(
        format!("{err:#}").contains(&format!("checkpoint format {}", CHECKPOINT_FORMAT + 1)),
        "{err:#}"
    );
}

#[test]
fn a_checkpoint_of_another_network_layout_is_refused_with_a_clear_error() {
    // See: issue 13. A checkpoint whose network differs from the one its metadata names
    // (here: made for a 4-frame actor, relabelled as 3 frames) is refused by name.
    let dir = ScratchDir::new("ckpt-layout");
    let net = tiny_net(LearnedKind::DmeDrl);
    let m = Maddpg::new(net, 2, tiny_cfg(1)).expect("maddpg");
    let mut meta = m
        .save(dir.path(), &CheckpointExtra::default())
        .expect("save");
    meta.net.hidden += 4;
    std::fs::write(
        dir.path().join(META_FILE),
        serde_json::to_string(&meta).expect("json"),
    )
    .expect("write");
    let err = Maddpg::load(dir.path()).err().expect("refused");
    assert!(format!("{err:#}").contains("layout"), "{err:#}");
    // The robots' loader refuses it too, naming the file.
    let err = robot_agent::checkpoint::load_actor(dir.path())
        .err()
        .expect("refused");
    assert!(format!("{err:#}").contains("actor.safetensors"), "{err:#}");
}

#[test]
fn rng_state_round_trips_mid_stream() {
    use rand::Rng;
    let mut rng = shared::rng::rng_for(3, shared::rng::Stream::Trainer, 0);
    for _ in 0..13 {
        let _: u32 = rng.random();
    }
    let state = RngState::of(&rng);
    let json = serde_json::to_string(&state).expect("json");
    let mut back = serde_json::from_str::<RngState>(&json)
        .expect("parse")
        .restore()
        .expect("restore");
    for _ in 0..100 {
        assert_eq!(rng.random::<u64>(), back.random::<u64>());
    }
}

#[test]
fn the_moving_average_is_saved_restored_and_is_the_actor_file() {
    let dir = ScratchDir::new("ckpt-ema");
    let net = tiny_net(LearnedKind::DmeDrl);
    let replay = filled_replay(&net, 3, 6, 5);
    let cfg = TrainConfig {
        ema_decay: 0.9,
        ..tiny_cfg(5)
    };
    let mut m = Maddpg::new(net, 3, cfg).expect("maddpg");
    let start = m.ema_weights().expect("ema").expect("an average");
    assert_eq!(
        start,
        m.actor_weights().expect("weights"),
        "starts as the actor"
    );
    let batch = m.sample_batch(&replay).expect("batch");
    m.update(&batch).expect("update");
    // ema = 0.9 * start + 0.1 * actor after the update.
    let actor = m.actor_weights().expect("weights");
    let ema = m.ema_weights().expect("ema").expect("an average");
    assert_ne!(ema, actor);
    for ((e, a), s) in ema.iter().zip(&actor).zip(&start) {
        assert!((e - (0.9 * s + 0.1 * a)).abs() <= 1e-6 * (1.0 + a.abs()));
    }
    let extra = CheckpointExtra {
        episode: 1,
        command: "dme train --ema 0.9",
        replay: Some(&replay),
    };
    m.save(dir.path(), &extra).expect("save");
    let Resumed {
        maddpg: mut back, ..
    } = Maddpg::load(dir.path()).expect("load");
    assert_eq!(
        back.ema_weights().expect("ema"),
        m.ema_weights().expect("ema")
    );
    // The robots' actor file holds the average, the actor validation evaluates.
    let rt = ActorRuntime::load(&net, &dir.path().join(ACTOR_FILE)).expect("runtime");
    assert_eq!(
        robot_agent::actor::flat_params(rt.var_map()).expect("flat"),
        ema
    );
    // And both continue identically.
    for t in [&mut m, &mut back] {
        let batch = t.sample_batch(&replay).expect("batch");
        t.update(&batch).expect("update");
    }
    assert_eq!(
        back.ema_weights().expect("ema"),
        m.ema_weights().expect("ema")
    );
    assert_eq!(all_params(&back), all_params(&m));
}
