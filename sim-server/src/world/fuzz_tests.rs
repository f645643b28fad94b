//! Fuzz harness (stable Rust, proptest) for what the world server accepts from robots:
//! intents with any header (kind, flags, slice counts far beyond the slice, sent masks,
//! sequence numbers, robot ids) and any words, under both schedules. Asserts no panic, an
//! episode that ends, robots that only ever stand on free cells and move one step at a
//! time, and a finite distance. CI runs a few hundred episodes;
//! `DME_FUZZ_CASES=1000000 cargo test --release -p sim-server fuzz_` is the long run.

use super::tests::answer_each;
use super::*;
use proptest::prelude::*;
use shared::config::Schedule;
use shared::grid::Truth;
use shared::msg::IntentHeader;
use shared::testing::fuzz_cases;

/// One scripted reply: header fields and words, all from the fuzzer.
#[derive(Debug, Clone)]
struct Garbled {
    kind: u32,
    flags: u32,
    n_path: u32,
    n_watch: u32,
    sent_mask: u64,
    seq_offset: u64,
    robot: u32,
    words: Vec<u32>,
    fail: bool,
}

fn garbled() -> impl Strategy<Value = Garbled> {
    let small_or_any = || prop_oneof![4 => 0u32..6, 1 => any::<u32>()];
    (
        (
            prop_oneof![0u32..4, any::<u32>()],
            any::<u32>(),
            small_or_any(),
            small_or_any(),
        ),
        (
            any::<u64>(),
            prop_oneof![4 => Just(0u64), 1 => any::<u64>()],
            small_or_any(),
        ),
        proptest::collection::vec(prop_oneof![0u32..400, any::<u32>()], 0..12),
        proptest::bool::weighted(0.02),
    )
        .prop_map(
            |((kind, flags, n_path, n_watch), (sent_mask, seq_offset, robot), words, fail)| {
                Garbled {
                    kind,
                    flags,
                    n_path,
                    n_watch,
                    sent_mask,
                    seq_offset,
                    robot,
                    words,
                    fail,
                }
            },
        )
}

/// Answers each wake-up with the next scripted reply.
struct Fuzzed {
    script: Vec<Garbled>,
    next: usize,
}

impl Transport for Fuzzed {
    fn exchange(
        &mut self,
        wakes: &[Wake<'_>],
        answers: &mut Vec<(usize, Answer)>,
    ) -> Result<(), TransportError> {
        answer_each(wakes, answers, |w, _| {
            let g = &self.script[self.next % self.script.len()];
            self.next += 1;
            if g.fail {
                return Answer::Failed;
            }
            let header = IntentHeader {
                seq: w.header.seq.wrapping_add(g.seq_offset),
                robot: RobotId::new(g.robot),
                kind: g.kind,
                flags: IntentFlags::from_bits_truncate(g.flags),
                n_path: g.n_path,
                n_watch: g.n_watch,
                sent_mask: g.sent_mask,
                ..IntentHeader::default()
            };
            Answer::Reply(Reply {
                header,
                words: g.words.clone(),
            })
        })
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(300)))]

    #[test]
    fn fuzz_intents(
        script in proptest::collection::vec(garbled(), 1..20),
        robots in 1u32..4,
        rounds in any::<bool>(),
        seed in 0u64..1000,
    ) {
        let map = super::tests::two_rooms_of(20, 10);
        let truth = map.truth.clone();
        let cfg = RunConfig {
            robots,
            max_ticks: 40,
            seed,
            schedule: if rounds { Schedule::Rounds } else { Schedule::Async },
            ..RunConfig::default()
        };
        let world = World::new(map, cfg).expect("world");
        let mut t = Fuzzed { script, next: 0 };
        let out = world.run(&mut t).expect("the episode ends");
        prop_assert!(out.result.distance_cells.is_finite());
        for trail in &out.trails {
            prop_assert!(trail.iter().all(|&c| truth.get(c) == Some(Truth::Free)));
            prop_assert!(trail.windows(2).all(|p| (p[0].x - p[1].x).abs() <= 1 && (p[0].y - p[1].y).abs() <= 1));
        }
    }
}
