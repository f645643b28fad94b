//! Round trips of every header's frame, and the fuzz harness of the frame decoder (random
//! bytes and mutations of valid frames): no panic, a named error for every refusal, and
//! never more slice elements than the frame's bytes hold.

use super::*;
use crate::fuzz_tests::{apply, edit};
use crate::testing::fuzz_cases;
use proptest::prelude::*;

fn wake(seq: u64, tick: u64, kind: u32, flags: u32, n: (u32, u32)) -> WakeHeader {
    WakeHeader {
        seq,
        tick,
        kind,
        flags: WakeFlags::from_bits_truncate(flags),
        n_records: n.0,
        n_links: n.1,
    }
}

fn peer(words: [u32; 12], seq: u64) -> PeerHeader {
    PeerHeader {
        seq,
        from: RobotId::new(words[0]),
        to: RobotId::new(words[1]),
        kind: words[2],
        coding: words[3],
        msg_seq: words[4],
        pose_x: words[5] as i32,
        pose_y: words[6] as i32,
        target_x: words[7] as i32,
        target_y: words[8] as i32,
        width: words[9],
        height: words[10],
        episode: words[11],
    }
}

fn same_peer(a: &PeerHeader, b: &PeerHeader) -> bool {
    let mut x = Vec::new();
    let mut y = Vec::new();
    a.put(&mut x);
    b.put(&mut y);
    x == y && a.seq == b.seq && a.from == b.from && a.episode == b.episode
}

#[test]
fn a_frame_is_tag_header_then_little_endian_elements() {
    let h = wake(0x0102, 7, 2, 1, (1, 0));
    let f = encode(&h, &[1u32, 0x0a0b_0c0d]);
    assert_eq!(&f[..4], b"Wak4");
    assert_eq!(f.len(), 4 + 32 + 8);
    assert_eq!(&f[4..6], &[0x02, 0x01]);
    assert_eq!(&f[f.len() - 4..], &[0x0d, 0x0c, 0x0b, 0x0a]);
    let (back, words) = decode::<WakeHeader, u32>(&f).expect("decodes");
    assert_eq!(words, vec![1, 0x0a0b_0c0d]);
    assert_eq!((back.seq, back.tick, back.flags), (h.seq, h.tick, h.flags));
}

#[test]
fn refusals_name_what_is_wrong() {
    let f = encode(&wake(1, 1, 1, 0, (0, 0)), &[5u32]);
    assert!(matches!(
        decode::<WakeHeader, u32>(&f[..10]),
        Err(WireError::Short { need: 36, .. })
    ));
    assert!(matches!(
        decode::<IntentHeader, u32>(&f),
        Err(WireError::Tag { .. })
    ));
    assert!(matches!(
        decode::<WakeHeader, u32>(&f[..f.len() - 1]),
        Err(WireError::Ragged { len: 3, .. })
    ));
    let mut bad = f.clone();
    bad[4 + 20] = 0x80; // the flags field's low byte: an undefined bit
    assert!(matches!(
        decode::<WakeHeader, u32>(&bad),
        Err(WireError::Flags { bits: 0x80, .. })
    ));
    let huge = vec![0u8; MAX_FRAME_BYTES + 1];
    assert!(matches!(
        decode::<WakeHeader, u8>(&huge),
        Err(WireError::TooLong { .. })
    ));
    for e in [
        decode::<WakeHeader, u32>(&f[..10]).err(),
        decode::<IntentHeader, u32>(&f).err(),
    ] {
        assert!(e.expect("refused").to_string().contains("Header"));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(fuzz_cases(2000)))]

    #[test]
    fn every_header_round_trips(
        a in any::<u64>(), b in any::<u64>(), c in any::<u64>(),
        w in proptest::array::uniform12(any::<u32>()),
        items in proptest::collection::vec(any::<u32>(), 0..40),
    ) {
        let h = wake(a, b, w[0], w[1], (w[2], w[3]));
        let (back, words) = decode::<WakeHeader, u32>(&encode(&h, &items)).expect("wake");
        prop_assert_eq!((back.seq, back.tick, back.kind, back.flags, back.n_records, back.n_links),
            (h.seq, h.tick, h.kind, h.flags, h.n_records, h.n_links));
        prop_assert_eq!(&words, &items);

        let i = IntentHeader {
            seq: a, robot: RobotId::new(w[0]), kind: w[1],
            flags: IntentFlags::from_bits_truncate(w[2]), n_path: w[3], n_watch: w[4], pid: w[5],
            sent_mask: b, bytes_map: c, bytes_position: a ^ c, msgs_map: w[6],
            msgs_position: w[7], decisions: w[8], msgs_lost: w[9], target_x: w[10] as i32,
            target_y: w[11] as i32,
        };
        let (back, _) = decode::<IntentHeader, u32>(&encode(&i, &items)).expect("intent");
        let (mut x, mut y) = (Vec::new(), Vec::new());
        i.put(&mut x);
        back.put(&mut y);
        prop_assert_eq!(x, y);

        let p = peer(w, a);
        let bytes: Vec<u8> = items.iter().map(|&v| v as u8).collect();
        let (back, body) = decode::<PeerHeader, u8>(&encode(&p, &bytes)).expect("peer");
        prop_assert!(same_peer(&p, &back));
        prop_assert_eq!(body, bytes);

        let floats: Vec<f32> = items.iter().map(|&v| f32::from_bits(v)).collect();
        let t = TrajHeader {
            episode: w[0], round: w[1], robot: RobotId::new(w[2]), n_robots: w[3], action: w[4],
            action_mask: w[5], reward: f32::from_bits(w[6]), done: w[7], weights_version: w[8],
            len: w[9], frame_len: w[10], ticks_prev: w[11],
        };
        let (back, vals) = decode::<TrajHeader, f32>(&encode(&t, &floats)).expect("traj");
        prop_assert_eq!(back.reward.to_bits(), t.reward.to_bits());
        prop_assert_eq!((back.episode, back.ticks_prev, back.robot), (t.episode, t.ticks_prev, t.robot));
        prop_assert!(vals.iter().zip(&floats).all(|(a, b)| a.to_bits() == b.to_bits()));

        let wh = WeightsHeader { version: w[0], len: w[1], layout_hash: c, sets: w[2], reserved: w[3] };
        let (back, _) = decode::<WeightsHeader, f32>(&encode(&wh, &floats)).expect("weights");
        prop_assert_eq!((back.version, back.len, back.layout_hash, back.sets), (wh.version, wh.len, wh.layout_hash, wh.sets));

        let r = TrainReady { version: w[0], episode: w[1], stopping: w[2], pid: w[3] };
        let (back, _) = decode::<TrainReady, u8>(&encode(&r, &[] as &[u8])).expect("ready");
        prop_assert_eq!((back.version, back.episode, back.stopping, back.pid), (r.version, r.episode, r.stopping, r.pid));

        let s = EpisodeSummary {
            episode: w[0], mode: w[1], eval_map: w[2], rounds: w[3], ticks: a,
            explored: f64::from_bits(b), distance_cells: f64::from_bits(c), bytes_total: a ^ b,
            reached: w[4], failed: w[5], weights_version: w[6], map_seed: w[7],
        };
        let (back, _) = decode::<EpisodeSummary, u8>(&encode(&s, &[] as &[u8])).expect("summary");
        prop_assert_eq!(back.explored.to_bits(), s.explored.to_bits());
        prop_assert_eq!((back.ticks, back.map_seed, back.bytes_total), (s.ticks, s.map_seed, s.bytes_total));
    }

    #[test]
    fn fuzz_frames(
        valid in any::<bool>(),
        noise in proptest::collection::vec(any::<u8>(), 0..200),
        items in proptest::collection::vec(any::<u32>(), 0..30),
        edits in proptest::collection::vec(edit(), 0..6),
        a in any::<u64>(), w in proptest::array::uniform12(any::<u32>()),
    ) {
        let mut bytes = if valid {
            match w[0] % 3 {
                0 => encode(&wake(a, a / 2, w[1], w[2], (w[3], w[4])), &items),
                1 => encode(&peer(w, a), &noise),
                _ => encode(&TrainReady { version: w[0], episode: w[1], stopping: w[2], pid: w[3] }, &items),
            }
        } else {
            noise.clone()
        };
        apply(&mut bytes, &edits);
        let mut words = Vec::new();
        match decode_into::<WakeHeader, u32>(&bytes, &mut words) {
            Ok(h) => {
                prop_assert_eq!(words.len() * 4 + 36, bytes.len());
                prop_assert_eq!(h.flags.bits() & !WakeFlags::ALL.bits(), 0);
            }
            Err(e) => {
                prop_assert!(words.is_empty());
                prop_assert!(e.to_string().contains("WakeHeader"));
            }
        }
        let mut body = Vec::new();
        if decode_into::<PeerHeader, u8>(&bytes, &mut body).is_ok() {
            prop_assert_eq!(body.len() + 60, bytes.len());
        }
        let mut floats = Vec::new();
        if decode_into::<TrajHeader, f32>(&bytes, &mut floats).is_ok() {
            prop_assert_eq!(floats.len() * 4 + 52, bytes.len());
        }
        for r in [
            decode::<IntentHeader, u32>(&bytes).map(|_| ()),
            decode::<WeightsHeader, f32>(&bytes).map(|_| ()),
            decode::<TrainReady, u8>(&bytes).map(|_| ()),
            decode::<EpisodeSummary, u8>(&bytes).map(|_| ()),
        ] {
            if let Err(e) = r {
                prop_assert!(!e.to_string().is_empty());
            }
        }
    }
}
