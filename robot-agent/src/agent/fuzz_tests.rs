//! Fuzz harness (stable Rust, proptest) for what a robot accepts from its teammates: peer
//! messages with any header and any payload (random bytes, valid full and delta maps, and
//! mutations of them), on links of any kind, for every classic policy. Asserts no panic,
//! a belief of the map's size with the robot's own scans intact, messages that fail the
//! checks counted as bad, and commitments that stay inside the map. CI runs a few hundred
//! episodes; `DME_FUZZ_CASES=1000000 cargo test --release -p robot-agent fuzz_` is the long
//! run.

use super::*;
use proptest::prelude::*;
use shared::grid::Grid;
use shared::mapcodec::encode_full;
use shared::msg::{Link, WakeWriter};
use shared::testing::fuzz_cases;

const W: u32 = 16;
const H: u32 = 12;
const ROBOTS: u32 = 3;

/// A start wake-up at `pose` that reveals the 5 x 5 free square around the robot.
fn start_wake(pose: Cell) -> (WakeHeader, Vec<u32>) {
    let mut known = Vec::new();
    for dy in -2..=2 {
        for dx in -2..=2 {
            let c = Cell::new(pose.x + dx, pose.y + dy);
            if c.x >= 0 && c.y >= 0 && c.x < W as i32 && c.y < H as i32 {
                known.push(c);
            }
        }
    }
    super::tests::start_wake_on((W, H), ROBOTS, pose, &known, 0)
}

/// A payload: a valid full or delta map of random cells, random bytes, or either with a
/// few bytes overwritten.
fn payload() -> impl Strategy<Value = (u32, Vec<u8>)> {
    let cells = proptest::collection::vec(0u8..3, (W * H) as usize);
    (
        0u32..3,
        cells,
        proptest::collection::vec(any::<u8>(), 0..64),
        proptest::collection::vec((any::<usize>(), any::<u8>()), 0..3),
    )
        .prop_map(|(shape, cells, raw, edits)| {
            let grid = Grid::from_vec(W, H, cells.iter().map(|&c| Belief::from_code(c)).collect())
                .expect("size");
            let mut out = Vec::new();
            let coding = match shape {
                0 => {
                    encode_full(&grid, &mut out);
                    MapCoding::Full as u32
                }
                1 => {
                    shared::mapcodec::encode_delta(&grid, |i| i % 3 != 0, &mut out);
                    MapCoding::Delta as u32
                }
                _ => {
                    out = raw;
                    MapCoding::Delta as u32
                }
            };
            for (at, b) in edits {
                if !out.is_empty() {
                    let i = at % out.len();
                    out[i] = b;
                }
            }
            (coding, out)
        })
}

fn small_or_any_u32() -> impl Strategy<Value = u32> {
    prop_oneof![4 => 0u32..4, 1 => any::<u32>()]
}

fn small_or_any_i32() -> impl Strategy<Value = i32> {
    prop_oneof![4 => -1i32..20, 1 => any::<i32>()]
}

fn peer_msg() -> impl Strategy<Value = PeerMsg> {
    (
        (0u64..8, small_or_any_u32(), small_or_any_u32(), 0u32..4),
        (prop_oneof![0u32..3, any::<u32>()], any::<u32>()),
        (
            small_or_any_i32(),
            small_or_any_i32(),
            small_or_any_i32(),
            small_or_any_i32(),
        ),
        (
            prop_oneof![3 => Just(W), 1 => any::<u32>()],
            prop_oneof![3 => Just(H), 1 => any::<u32>()],
        ),
        prop_oneof![5 => Just(0u32), 1 => any::<u32>()],
        payload(),
    )
        .prop_map(
            |(
                (seq, from, to, kind),
                (coding_override, msg_seq),
                (px, py, tx, ty),
                (width, height),
                episode,
                (coding, payload),
            )| PeerMsg {
                header: PeerHeader {
                    seq,
                    from: RobotId::new(from),
                    to: RobotId::new(to),
                    kind,
                    coding: if coding_override < 2 {
                        coding
                    } else {
                        coding_override
                    },
                    msg_seq,
                    pose_x: px,
                    pose_y: py,
                    target_x: tx,
                    target_y: ty,
                    width,
                    height,
                    episode,
                },
                payload,
            },
        )
}

/// A tick record as a server (or anything on the network) might send: a pose anywhere,
/// mostly near the map, and cell words of any index and code.
fn record() -> impl Strategy<Value = (u32, Cell, Vec<u32>)> {
    (
        any::<u32>(),
        (small_or_any_i32(), small_or_any_i32()),
        proptest::collection::vec(prop_oneof![0u32..800, any::<u32>()], 0..12),
    )
        .prop_map(|(tick, (x, y), cells)| (tick, Cell::new(x, y), cells))
}

fn link() -> impl Strategy<Value = Link> {
    (small_or_any_u32(), any::<f32>(), any::<u32>()).prop_map(|(peer, dist, flags)| Link {
        peer: RobotId::new(peer),
        dist,
        flags: LinkFlags::from_bits_truncate(flags),
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(400)))]

    #[test]
    fn fuzz_peer_messages_and_links(
        policy in prop_oneof![
            Just(PolicyKind::Nf),
            Just(PolicyKind::NfSector),
            Just(PolicyKind::Rf),
            Just(PolicyKind::Utility),
        ],
        robot in 0u32..ROBOTS,
        pose in (2i32..14, 2i32..10),
        phases in proptest::collection::vec(
            (
                proptest::collection::vec(peer_msg(), 0..4),
                proptest::collection::vec(link(), 0..3),
                proptest::collection::vec(record(), 0..3),
            ),
            1..6,
        ),
    ) {
        let cfg = RunConfig { robots: ROBOTS, ..RunConfig::default() };
        let mut agent = Agent::new(
            RobotId::new(robot),
            cfg,
            classic_policy(policy).expect("a classic policy"),
        );
        let pose = Cell::new(pose.0, pose.1);
        let (h, words) = start_wake(pose);
        let view = WakeView::decode(&h, &words).expect("a valid start");
        let mut out = Vec::new();
        agent.handle_wake(&h, &view, &mut Vec::new(), &mut out);
        let own: Vec<usize> = (0..agent.belief().len())
            .filter(|&i| agent.belief()[i] == Belief::Free)
            .collect();
        let mut offered = 0u32;
        let no_records = phases.iter().all(|(_, _, r)| r.is_empty());
        for (k, (msgs, links, records)) in phases.into_iter().enumerate() {
            offered += msgs.len() as u32;
            let mut inbox = msgs;
            let mut w = WakeWriter::default();
            for (tick, pose, cells) in &records {
                w.push_record(*tick, *pose, *tick, cells);
            }
            for l in links {
                w.push_link(l);
            }
            let header = WakeHeader {
                seq: 2 * (k as u64 + 1),
                tick: k as u64 + 1,
                kind: WakeKind::Step as u32,
                flags: WakeFlags::COMM_DUE,
                n_records: w.n_records,
                n_links: w.n_links,
            };
            let view = WakeView::decode(&header, &w.words).expect("links decode");
            out.clear();
            let commit = agent.handle_wake(&header, &view, &mut inbox, &mut out);
            let inside = |c: u32| (c as usize) < (W * H) as usize;
            prop_assert!(commit.words.iter().take(commit.header.n_path as usize).all(|&c| inside(c)));
            for m in &out {
                prop_assert!(m.header.to.index() < ROBOTS as usize && m.header.to != RobotId::new(robot));
            }
        }
        prop_assert_eq!(agent.belief().len(), (W * H) as usize);
        // What the robot saw itself is never overwritten by a teammate (its own later
        // scans may change it).
        if no_records {
            prop_assert!(own.iter().all(|&i| agent.belief()[i] == Belief::Free));
        }
        prop_assert!(agent.stats().msgs_bad <= offered);
        prop_assert!(agent.teammates().iter().all(|t| t.pose.is_none() || t.heard_at.is_some()));
    }
}
