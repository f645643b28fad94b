//! Fuzz harness (stable Rust, proptest) for what the trainer accepts from robots:
//! trajectory segments with any header (episode, round, robot, action, mask, reward, end
//! marker, frame split) and any data, missing or repeated, through the episode assembly,
//! the replay buffer and a sampled batch. Asserts no panic and no hang (a claimed last
//! round of `u32::MAX` is answered without a walk over it), robots outside the team
//! refused, and that only episodes the replay buffer validates are stored. CI runs a few
//! hundred episodes; `DME_FUZZ_CASES=1000000 cargo test --release -p trainer fuzz_` is the
//! long run.

use super::*;
use crate::replay::{ReplayBuffer, ReplaySpec};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shared::msg::TrajHeader;
use shared::testing::fuzz_cases;

const N: usize = 2;
const SPEC: ReplaySpec = ReplaySpec {
    n_robots: N,
    uses_frames: true,
    frame_dims: (1, 2, 2),
    history: 2,
    vector_len: 3,
};

/// One change to a valid segment.
#[derive(Debug, Clone)]
enum Garble {
    Keep,
    Drop,
    Round(u32),
    Robot(u32),
    Done(u32),
    Action(u32),
    FrameLen(u32),
    Reward(f32),
    Data(Vec<f32>),
}

fn garble() -> impl Strategy<Value = Garble> {
    prop_oneof![
        12 => Just(Garble::Keep),
        1 => Just(Garble::Drop),
        1 => prop_oneof![0u32..6, Just(u32::MAX)].prop_map(Garble::Round),
        1 => prop_oneof![0u32..4, any::<u32>()].prop_map(Garble::Robot),
        1 => any::<u32>().prop_map(Garble::Done),
        1 => prop_oneof![0u32..10, any::<u32>()].prop_map(Garble::Action),
        1 => prop_oneof![0u32..10, any::<u32>()].prop_map(Garble::FrameLen),
        1 => prop_oneof![Just(f32::NAN), Just(f32::INFINITY), any::<f32>()].prop_map(Garble::Reward),
        1 => proptest::collection::vec(prop_oneof![Just(f32::NAN), 0f32..1.0], 0..10).prop_map(Garble::Data),
    ]
}

/// Robot `robot`'s valid segment of round `round` in an episode of rounds `0..=last`.
fn segment(episode: u32, round: u32, robot: usize, last: u32) -> Segment {
    let frame_len = SPEC.frame_len();
    let data = vec![0.5; frame_len + SPEC.vector_len];
    Segment {
        header: TrajHeader {
            episode,
            round,
            robot: RobotId::from_index(robot),
            n_robots: N as u32,
            action: if round == last {
                255
            } else {
                (round + robot as u32) % 8
            },
            action_mask: 0xff,
            reward: if round == 0 { 0.0 } else { 1.0 },
            done: if round == last {
                StepEnd::Terminal as u32
            } else {
                StepEnd::Ongoing as u32
            },
            len: data.len() as u32,
            frame_len: frame_len as u32,
            ..TrajHeader::default()
        },
        data,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(500)))]

    #[test]
    fn fuzz_trajectory_segments(
        last in 1u32..5,
        garbles in proptest::collection::vec(garble(), 10),
        extra in proptest::collection::vec((any::<u32>(), any::<u32>()), 0..3),
        seed in any::<u64>(),
    ) {
        let mut a = Assembly::default();
        let mut refused = 0;
        let mut k = 0;
        for round in 0..=last {
            for robot in 0..N {
                let mut seg = segment(7, round, robot, last);
                let g = &garbles[k % garbles.len()];
                k += 1;
                match g.clone() {
                    Garble::Keep => {}
                    Garble::Drop => continue,
                    Garble::Round(r) => seg.header.round = r,
                    Garble::Robot(r) => seg.header.robot = RobotId::new(r),
                    Garble::Done(d) => seg.header.done = d,
                    Garble::Action(x) => seg.header.action = x,
                    Garble::FrameLen(f) => seg.header.frame_len = f,
                    Garble::Reward(r) => seg.header.reward = r,
                    Garble::Data(d) => seg.data = d,
                }
                let outside = seg.header.robot.index() >= N;
                match a.file(seg, N) {
                    Err(robot) => {
                        prop_assert!(outside && robot.index() >= N);
                        refused += 1;
                    }
                    Ok(()) => prop_assert!(!outside),
                }
            }
        }
        // Final markers claiming far-away rounds, possibly for robots outside the team.
        for (round, robot) in extra {
            let mut seg = segment(7, round, robot as usize % 4, round);
            seg.header.robot = RobotId::new(robot % 4);
            let _ = a.file(seg, N);
        }
        a.summary = Some((EpisodeSummary::default(), Instant::now()));
        let _ = a.complete(N);
        let (record, _lost) = a.into_record(7, N);
        let mut replay = ReplayBuffer::new(SPEC, 64);
        if let Some(rec) = record {
            prop_assert!(rec.rounds.iter().all(|row| row.len() == N));
            if replay.push_episode(rec).is_ok() && !replay.is_empty() {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let refs = replay.sample_refs(4, &mut rng).expect("a non-empty buffer samples");
                prop_assert!(replay.batch(&refs).is_ok());
            }
        }
        prop_assert!(refused <= 2 * (last as usize + 1));
    }
}

#[test]
fn a_final_segment_claiming_round_u32_max_is_incomplete_at_once() {
    let mut a = Assembly::default();
    for robot in 0..N {
        a.file(segment(1, u32::MAX, robot, u32::MAX), N)
            .expect("inside the team");
    }
    a.summary = Some((EpisodeSummary::default(), Instant::now()));
    // Without the count check this walked 2^32 rounds per robot.
    assert!(!a.complete(N));
    let (record, lost) = a.into_record(1, N);
    assert!(record.is_none());
    assert_eq!(lost, 2 * u64::from(u32::MAX) - 2);
}
