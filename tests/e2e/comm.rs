//! Layered communication through real processes: no communication sends nothing, and the
//! map encoding changes bytes but not behaviour. (The per-message radius rules, the byte
//! accounting and the merge rule are checked in process, where every message and belief is
//! visible: see the tests of `src/loopback.rs`.)

use crate::util::TestRun;

const SMALL: &str = "gen:office:seed=3:size=120x120";

#[test]
fn no_communication_sends_zero_bytes() {
    let r = TestRun::new("nc").explore_ok(&["--map", SMALL, "--comm", "nc"]);
    assert_eq!(r.bytes_total, 0);
    assert_eq!(r.messages_map + r.messages_position, 0);
}

/// The map encoding changes how many bytes a map message takes, never what the robots do:
/// full and delta runs walk the same trajectories, tick for tick.
#[test]
fn full_and_delta_encodings_give_identical_trajectories_and_delta_fewer_bytes() {
    for comm in ["cc", "lc"] {
        let base = [
            "--map", SMALL, "--seed", "4", "--robots", "3", "--comm", comm,
        ];
        let full_run = TestRun::new("full");
        let full = full_run.explore_ok(&[&base[..], &["--map-encoding", "full"]].concat());
        let delta_run = TestRun::new("delta");
        let delta = delta_run.explore_ok(&[&base[..], &["--map-encoding", "delta"]].concat());
        assert_eq!(full.ticks, delta.ticks, "{comm}");
        assert_eq!(full.distance_cells, delta.distance_cells, "{comm}");
        // Per robot everything but the map bytes agrees.
        let behaviour = |r: &shared::metrics::EpisodeResult| {
            r.per_robot
                .iter()
                .map(|p| {
                    let mut p = p.clone();
                    p.bytes_map = 0;
                    p
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(behaviour(&full), behaviour(&delta), "{comm}");
        assert_eq!(full.messages_map, delta.messages_map, "{comm}");
        let trajectory = |run: &TestRun| {
            std::fs::read_to_string(run.out.join("trajectory.csv")).expect("trajectory.csv")
        };
        assert_eq!(
            trajectory(&full_run),
            trajectory(&delta_run),
            "{comm}: trajectories"
        );
        assert!(delta.bytes_map > 0, "{comm}");
        assert!(
            delta.bytes_map < full.bytes_map,
            "{comm}: delta {} vs full {}",
            delta.bytes_map,
            full.bytes_map
        );
        // Bytes are real message bytes: header plus payload. A full map message on this map
        // is the header plus one byte per cell; totals add up.
        let cells = u64::from(full.map.width) * u64::from(full.map.height);
        let header = std::mem::size_of::<shared::msg::PeerHeader>() as u64;
        assert_eq!(
            full.bytes_map,
            full.messages_map * (cells + header),
            "{comm}"
        );
        for r in [&full, &delta] {
            assert_eq!(r.bytes_total, r.bytes_map + r.bytes_position, "{comm}");
        }
    }
}
