//! Tests of the `replay` module: capacity, sampling, history padding, quantisation,
//! determinism and the snapshot round trip (properties via proptest).

use super::*;
use crate::testutil::{ScratchDir, tiny_net};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robot_agent::actor::LearnedKind;
use robot_agent::obs::ObsSpec;

/// A value in `[0, 1]` that identifies element `j` of robot `i`'s frame in round `r` of
/// episode `e`.
fn frame_value(e: u32, r: usize, i: usize, j: usize) -> f32 {
    let h = shared::rng::splitmix64(
        (u64::from(e) << 48) ^ ((r as u64) << 32) ^ ((i as u64) << 24) ^ j as u64,
    );
    (h >> 40) as f32 / (1u64 << 24) as f32
}

fn mask_of(e: u32, r: usize, i: usize) -> u8 {
    ((e as usize + 7 * r + 3 * i) % 255 + 1) as u8
}

fn action_of(e: u32, r: usize, i: usize) -> u8 {
    ((e as usize + r + i) % N_SECTORS) as u8
}

/// An episode of `t_max` transitions whose every value says where it came from:
/// `vector = [e, r, i, 0.5, ...]`, `reward_prev = r + i / 4`.
fn labelled_episode(spec: &ReplaySpec, e: u32, t_max: usize, done: bool) -> EpisodeRecord {
    let rounds = (0..=t_max)
        .map(|r| {
            (0..spec.n_robots)
                .map(|i| {
                    let mut vector = vec![0.5; spec.vector_len];
                    vector[0] = e as f32;
                    vector[1] = r as f32;
                    vector[2] = i as f32;
                    StepRecord {
                        frame: (0..spec.frame_len())
                            .map(|j| frame_value(e, r, i, j))
                            .collect(),
                        vector,
                        mask: mask_of(e, r, i),
                        action: if r == t_max { 255 } else { action_of(e, r, i) },
                        reward_prev: if r == 0 {
                            0.0
                        } else {
                            r as f32 + i as f32 / 4.0
                        },
                        // Robot i's action of round r - 1 lasted 10 r + i ticks.
                        ticks_prev: if r == 0 { 0 } else { 10 * r as u32 + i as u32 },
                        done: r == t_max && done,
                    }
                })
                .collect()
        })
        .collect();
    EpisodeRecord { episode: e, rounds }
}

fn spec_for(frames: bool, n_robots: usize, history: usize) -> ReplaySpec {
    let kind = if frames {
        LearnedKind::DmeDrl
    } else {
        LearnedKind::Maddpg
    };
    let mut net = tiny_net(kind);
    net.obs = ObsSpec {
        frames: history,
        ..net.obs
    };
    ReplaySpec::new(&net, n_robots)
}

fn values(t: &Tensor) -> Vec<f32> {
    t.flatten_all()
        .expect("flat")
        .to_vec1::<f32>()
        .expect("values")
}

/// Checks every entry of `batch` against the labelled episodes it was drawn from.
fn check_batch(replay: &ReplayBuffer, refs: &[TransitionRef], batch: &Batch, done: &[bool]) {
    let spec = *replay.spec();
    let (n, k, v, flen) = (
        spec.n_robots,
        spec.history,
        spec.vector_len,
        spec.frame_len(),
    );
    let vector = values(&batch.vector);
    let next_vector = values(&batch.next_vector);
    let mask = values(&batch.mask);
    let next_mask = values(&batch.next_mask);
    let action = values(&batch.action);
    let reward = values(&batch.reward);
    let terminal = values(&batch.terminal);
    let duration = values(&batch.duration);
    let frames = batch.frames.as_ref().map(values);
    let next_frames = batch.next_frames.as_ref().map(values);
    assert_eq!(frames.is_some(), spec.uses_frames);
    for (b, r) in refs.iter().enumerate() {
        let ep = &replay.episodes[r.slot];
        assert!(r.slot < replay.episodes());
        assert!(r.t >= ep.first_t && r.t < ep.last_round, "{r:?}");
        let t = r.t as usize;
        let e = r.episode;
        for i in 0..n {
            let row = b * n + i;
            assert_eq!(vector[row * v..row * v + 3], [e as f32, t as f32, i as f32]);
            assert_eq!(next_vector[row * v + 1], (t + 1) as f32);
            for s in 0..N_SECTORS {
                let bit = |m: u8| f32::from(m >> s & 1);
                assert_eq!(mask[row * N_SECTORS + s], bit(mask_of(e, t, i)));
                assert_eq!(next_mask[row * N_SECTORS + s], bit(mask_of(e, t + 1, i)));
                let hot = f32::from(u8::from(s == usize::from(action_of(e, t, i))));
                assert_eq!(action[row * N_SECTORS + s], hot);
            }
            assert_eq!(reward[row], (t + 1) as f32 + i as f32 / 4.0);
            for (all, at) in [(&frames, t), (&next_frames, t + 1)] {
                let Some(all) = all else { continue };
                for slot in 0..k {
                    let base = (row * k + slot) * flen;
                    let got = &all[base..base + flen];
                    let back = k - 1 - slot;
                    if back > at {
                        assert!(
                            got.iter().all(|&x| x == 0.0),
                            "padding of {r:?} slot {slot}"
                        );
                    } else {
                        for (j, &x) in got.iter().enumerate() {
                            let want = frame_value(e, at - back, i, j);
                            assert!((x - want).abs() <= 1.0 / 510.0 + 1e-6, "{x} vs {want}");
                        }
                    }
                }
            }
        }
        let want_terminal = t + 1 == ep.last_round as usize && done[e as usize];
        assert_eq!(terminal[b], f32::from(u8::from(want_terminal)));
        // The joint action of round t lasted as long as its slowest robot's: 10 (t + 1) +
        // (n - 1) ticks.
        assert_eq!(duration[b], (10 * (t + 1) + n - 1) as f32, "{r:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn replay_invariants_hold_for_any_sequence_of_episodes(
        frames in any::<bool>(),
        n_robots in 1usize..=3,
        history in 1usize..=4,
        capacity in 1usize..40,
        episodes in prop::collection::vec((0usize..=12, any::<bool>()), 1..8),
        batch_size in 1usize..10,
        seed in any::<u64>(),
    ) {
        let spec = spec_for(frames, n_robots, history);
        let mut replay = ReplayBuffer::new(spec, capacity);
        // Model of the eviction rule: transitions kept per stored episode, oldest first.
        let mut model: std::collections::VecDeque<usize> = Default::default();
        let done: Vec<bool> = episodes.iter().map(|&(_, d)| d).collect();
        for (e, &(t_max, d)) in episodes.iter().enumerate() {
            replay.push_episode(labelled_episode(&spec, e as u32, t_max, d)).expect("push");
            if t_max > 0 {
                model.push_back(t_max.min(capacity));
                while model.iter().sum::<usize>() > capacity {
                    model.pop_front();
                }
            }
            prop_assert!(replay.len() <= capacity);
            prop_assert_eq!(replay.len(), model.iter().sum::<usize>());
            prop_assert_eq!(replay.episodes(), model.len());
        }
        if replay.is_empty() {
            prop_assert!(matches!(
                replay.sample(batch_size, &mut ChaCha8Rng::seed_from_u64(seed)),
                Err(ReplayError::Empty)
            ));
            return Ok(());
        }
        let refs = replay
            .sample_refs(batch_size, &mut ChaCha8Rng::seed_from_u64(seed))
            .expect("sample");
        prop_assert_eq!(refs.len(), batch_size);
        let batch = replay.batch(&refs).expect("batch");
        prop_assert_eq!(batch.size().expect("size"), batch_size);
        prop_assert_eq!(batch.n_robots().expect("robots"), n_robots);
        prop_assert_eq!(replay.capacity(), capacity);
        check_batch(&replay, &refs, &batch, &done);
        // Same seed, same batch.
        let again = replay.sample(batch_size, &mut ChaCha8Rng::seed_from_u64(seed)).expect("s");
        prop_assert_eq!(values(&again.vector), values(&batch.vector));
        prop_assert_eq!(values(&again.reward), values(&batch.reward));
        if let (Some(a), Some(b)) = (&again.frames, &batch.frames) {
            prop_assert_eq!(values(a), values(b));
        }
    }

    #[test]
    fn quantisation_error_is_at_most_half_a_step(v in 0f32..=1.0) {
        let back = f32::from(quantise(v)) / QUANT;
        prop_assert!((back - v).abs() <= 1.0 / 510.0 + 1e-7, "{} -> {}", v, back);
    }
}

#[test]
fn sampling_is_uniform_over_transitions_not_episodes() {
    // Episodes of 1 and 9 transitions: the long one must get about 90 % of the draws.
    let spec = spec_for(false, 2, 1);
    let mut replay = ReplayBuffer::new(spec, 100);
    replay
        .push_episode(labelled_episode(&spec, 0, 1, true))
        .expect("push");
    replay
        .push_episode(labelled_episode(&spec, 1, 9, true))
        .expect("push");
    let refs = replay
        .sample_refs(5000, &mut ChaCha8Rng::seed_from_u64(3))
        .expect("sample");
    let long = refs.iter().filter(|r| r.episode == 1).count() as f64 / 5000.0;
    assert!((long - 0.9).abs() < 0.02, "{long}");
}

#[test]
fn an_episode_longer_than_the_capacity_keeps_its_last_transitions_and_their_history() {
    let spec = spec_for(true, 1, 3);
    let mut replay = ReplayBuffer::new(spec, 4);
    replay
        .push_episode(labelled_episode(&spec, 0, 10, true))
        .expect("push");
    assert_eq!(replay.len(), 4);
    let refs = replay
        .sample_refs(64, &mut ChaCha8Rng::seed_from_u64(1))
        .expect("sample");
    assert!(refs.iter().all(|r| (6..10).contains(&r.t)));
    let batch = replay.batch(&refs).expect("batch");
    check_batch(&replay, &refs, &batch, &[true]);
    // Rounds 4..=10 are stored: the history of round 6 reaches back to round 4.
    let arrays: usize = replay.episodes.iter().map(StoredEpisode::heap_bytes).sum();
    assert_eq!(arrays, 7 * spec.bytes_per_round());
}

#[test]
fn malformed_episodes_are_refused() {
    let spec = spec_for(true, 2, 2);
    let mut replay = ReplayBuffer::new(spec, 10);
    let good = labelled_episode(&spec, 0, 3, false);
    let mut e = good.clone();
    e.rounds[1].pop();
    assert!(matches!(
        replay.push_episode(e),
        Err(ReplayError::RobotCount { .. })
    ));
    let mut e = good.clone();
    e.rounds[2][1].frame.pop();
    assert!(matches!(
        replay.push_episode(e),
        Err(ReplayError::Length { field: "frame", .. })
    ));
    let mut e = good.clone();
    e.rounds[0][0].action = 8;
    assert!(matches!(
        replay.push_episode(e),
        Err(ReplayError::Action { .. })
    ));
    let mut e = good.clone();
    e.rounds[3][0].reward_prev = f32::NAN;
    assert!(matches!(
        replay.push_episode(e),
        Err(ReplayError::NonFinite { .. })
    ));
    assert!(replay.is_empty());
    replay
        .push_episode(good)
        .expect("the final record's action 255 is fine");
    assert_eq!(replay.len(), 3);
}

#[test]
fn memory_per_transition_is_the_stored_rounds_plus_little_overhead() {
    let spec = spec_for(true, 3, 4);
    let mut replay = ReplayBuffer::new(spec, 1000);
    for e in 0..10 {
        replay
            .push_episode(labelled_episode(&spec, e, 50, false))
            .expect("push");
    }
    // The arrays hold exactly the stored rounds (51 per episode of 50 transitions).
    let arrays: usize = replay.episodes.iter().map(StoredEpisode::heap_bytes).sum();
    assert_eq!(arrays, 10 * 51 * spec.bytes_per_round());
    // The rest is the episode table: whole slots, at least one per stored episode.
    let slot = std::mem::size_of::<StoredEpisode>();
    let table = replay.bytes() - arrays;
    assert_eq!(table % slot, 0, "{table} bytes of table, slots of {slot}");
    assert!(table >= replay.episodes() * slot, "{table} bytes of table");
    let per_round = spec.bytes_per_round() as f64;
    let bpt = replay.bytes_per_transition();
    // 51 stored rounds per 50 transitions, plus the episode table.
    assert!(bpt >= per_round * 51.0 / 50.0, "{bpt} vs {per_round}");
    assert!(
        bpt <= per_round * 51.0 / 50.0 + 64.0,
        "{bpt} vs {per_round}"
    );
}

#[test]
fn a_snapshot_round_trip_is_bit_exact() {
    let dir = ScratchDir::new("replay-snapshot");
    let spec = spec_for(true, 2, 3);
    let mut replay = ReplayBuffer::new(spec, 30);
    for e in 0..6 {
        replay
            .push_episode(labelled_episode(&spec, e, 7, e % 2 == 0))
            .expect("push");
    }
    let path = dir.path().join("replay.bin");
    replay.save(&path).expect("save");
    let back = ReplayBuffer::load(&path).expect("load");
    assert_eq!(back, replay);
    let a = replay
        .sample(16, &mut ChaCha8Rng::seed_from_u64(9))
        .expect("a");
    let b = back
        .sample(16, &mut ChaCha8Rng::seed_from_u64(9))
        .expect("b");
    assert_eq!(
        values(a.frames.as_ref().expect("f")),
        values(b.frames.as_ref().expect("f"))
    );
    assert_eq!(values(&a.terminal), values(&b.terminal));
    std::fs::write(&path, b"not a snapshot at all").expect("write");
    assert!(ReplayBuffer::load(&path).is_err());
}

#[test]
fn a_snapshot_claiming_more_than_its_file_can_hold_is_an_error_not_an_allocation() {
    let dir = ScratchDir::new("replay-huge");
    let spec = spec_for(true, 2, 3);
    let cfg = bincode::config::standard();
    // Episode counts beyond any limit (2^40) and beyond only the limit that the file's
    // size sets (2^20 episodes of a few hundred bytes each, from a file of 60 bytes).
    for claimed in [1u64 << 40, 1 << 20] {
        let mut bytes = bincode::encode_to_vec((*b"DMEREPLY", 1u32), cfg).expect("header");
        bytes.extend(bincode::encode_to_vec((&spec, 30u64), cfg).expect("spec"));
        // The episode count as a bincode varint: 0xfd then a u64.
        bytes.push(0xfd);
        bytes.extend(claimed.to_le_bytes());
        let path = dir.path().join("replay.bin");
        std::fs::write(&path, &bytes).expect("write");
        let err = ReplayBuffer::load(&path).expect_err("refused");
        assert!(
            matches!(
                err,
                ReplayError::Decode(bincode::error::DecodeError::LimitExceeded)
            ),
            "{claimed} episodes: {err:?}"
        );
    }
}

#[test]
fn a_snapshot_of_an_episode_longer_than_the_buffer_round_trips() {
    let dir = ScratchDir::new("replay-snapshot-trimmed");
    let spec = spec_for(true, 2, 3);
    let mut replay = ReplayBuffer::new(spec, 10);
    replay
        .push_episode(labelled_episode(&spec, 0, 30, true))
        .expect("push");
    // Only the last 10 transitions are kept, with the 2 rounds of history before them.
    let ep = &replay.episodes[0];
    assert_eq!((ep.first_t, ep.round_offset, ep.last_round), (20, 18, 30));
    assert_eq!(replay.len(), 10);
    let path = dir.path().join("replay.bin");
    replay.save(&path).expect("save");
    let back = ReplayBuffer::load(&path).expect("load");
    assert_eq!(back.episodes, replay.episodes);
    assert_eq!(back.len(), 10);
}

#[test]
fn a_buffer_asked_for_no_room_still_holds_one_transition() {
    let spec = spec_for(false, 2, 1);
    let mut replay = ReplayBuffer::new(spec, 0);
    assert_eq!(replay.capacity(), 1);
    replay
        .push_episode(labelled_episode(&spec, 0, 3, true))
        .expect("push");
    assert_eq!(replay.len(), 1);
    assert_eq!(replay.episodes(), 1);
}

#[test]
fn references_to_transitions_that_are_not_stored_are_refused() {
    let spec = spec_for(false, 2, 2);
    let mut replay = ReplayBuffer::new(spec, 4);
    replay
        .push_episode(labelled_episode(&spec, 0, 10, true))
        .expect("push");
    // Transitions 6..10 of episode 0 are stored, in slot 0.
    let stale = |slot, episode, t| {
        let refs = [TransitionRef { slot, episode, t }];
        matches!(replay.batch(&refs), Err(ReplayError::StaleReference(_)))
    };
    for t in [6, 9] {
        let refs = [TransitionRef {
            slot: 0,
            episode: 0,
            t,
        }];
        replay.batch(&refs).expect("a stored transition");
    }
    assert!(stale(0, 0, 5), "before the first stored transition");
    assert!(stale(0, 0, 10), "the last round has no transition");
    assert!(stale(0, 1, 7), "another episode's number");
    assert!(stale(1, 0, 7), "a slot that holds nothing");
}

#[test]
fn a_snapshot_whose_episodes_do_not_match_its_layout_is_refused() {
    let dir = ScratchDir::new("replay-layout");
    let spec = spec_for(true, 2, 3);
    let mut replay = ReplayBuffer::new(spec, 4);
    replay
        .push_episode(labelled_episode(&spec, 0, 9, true))
        .expect("push");
    let path = dir.path().join("replay.bin");
    replay.save(&path).expect("save");
    ReplayBuffer::load(&path).expect("the untouched snapshot loads");
    // Each way an episode can disagree with its rounds or the spec's shapes.
    type Break = fn(&mut StoredEpisode);
    let breaks: [(&str, Break); 8] = [
        ("history before the offset", |e| {
            e.first_t = e.round_offset - 1
        }),
        ("no transition", |e| e.first_t = e.last_round),
        ("frames", |e| e.frames.truncate(e.frames.len() - 1)),
        ("vectors", |e| e.vectors.truncate(e.vectors.len() - 1)),
        ("masks", |e| e.masks.truncate(e.masks.len() - 1)),
        ("actions", |e| e.actions.truncate(e.actions.len() - 1)),
        ("rewards", |e| e.rewards.truncate(e.rewards.len() - 1)),
        ("ticks", |e| e.ticks.truncate(e.ticks.len() - 1)),
    ];
    for (what, break_it) in breaks {
        let mut bad = replay.clone();
        break_it(&mut bad.episodes[0]);
        bad.save(&path).expect("save");
        assert!(
            matches!(ReplayBuffer::load(&path), Err(ReplayError::Snapshot(_))),
            "{what}: loaded"
        );
    }
}
