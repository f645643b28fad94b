//! Layered communication through real processes: bytes are counted and compare as the
//! models say; merged maps never hold cells nobody sensed.

use crate::util::TestRun;
use dme::loopback::run_in_process;
use shared::config::{CommModel, MapEncoding, RunConfig};
use shared::grid::Belief;

const SMALL: &str = "gen:office:seed=3:size=120x120";

#[test]
fn no_communication_sends_zero_bytes() {
    let r = TestRun::new("nc").explore_ok(&["--map", SMALL, "--comm", "nc"]);
    assert_eq!(r.bytes_total, 0);
    assert_eq!(r.messages_map + r.messages_position, 0);
}

#[test]
fn layered_sends_fewer_bytes_than_complete_and_delta_fewer_than_full() {
    let base = ["--map", SMALL, "--seed", "4", "--robots", "3"];
    let cc = TestRun::new("cc").explore_ok(&[&base[..], &["--comm", "cc"]].concat());
    let lc = TestRun::new("lc").explore_ok(&[&base[..], &["--comm", "lc"]].concat());
    assert!(cc.bytes_total > 0);
    assert!(
        lc.bytes_total < cc.bytes_total,
        "lc {} vs cc {}",
        lc.bytes_total,
        cc.bytes_total
    );
    let full = TestRun::new("full")
        .explore_ok(&[&base[..], &["--comm", "cc", "--map-encoding", "full"]].concat());
    let delta = TestRun::new("delta")
        .explore_ok(&[&base[..], &["--comm", "cc", "--map-encoding", "delta"]].concat());
    assert!(delta.bytes_map > 0);
    assert!(
        delta.bytes_map < full.bytes_map,
        "delta {} vs full {}",
        delta.bytes_map,
        full.bytes_map
    );
    // Bytes are real message bytes: header plus payload. A full map message on this map is
    // the header plus one byte per cell.
    let cells = u64::from(full.map.width) * u64::from(full.map.height);
    let header = std::mem::size_of::<shared::msg::PeerHeader>() as u64;
    assert_eq!(full.bytes_map, full.messages_map * (cells + header));
}

/// Runs in process (the loopback oracle, which the oracle-equivalence test shows gives the
/// same result as the real processes) so that it can read every agent's belief map.
#[test]
fn merged_maps_never_contain_cells_that_no_robot_sensed() {
    for (comm, coding) in [
        (CommModel::Cc, MapEncoding::Full),
        (CommModel::Cc, MapEncoding::Delta),
        (CommModel::Lc, MapEncoding::Delta),
    ] {
        let cfg = RunConfig {
            map: SMALL.into(),
            comm,
            map_encoding: coding,
            seed: 8,
            ..RunConfig::default()
        };
        let (out, team) = run_in_process(&cfg).expect("runs");
        assert!(out.result.bytes_map > 0);
        // Generated maps have no unreachable free cell, so a robot's own sensing accounts
        // for exactly `sensed_free` of its free cells; anything beyond came from a peer.
        let mut merged_somewhere = false;
        for (r, agent) in team.agents().iter().enumerate() {
            for (i, &b) in agent.belief().cells().iter().enumerate() {
                if b.is_known() {
                    // The team map is the union of what the robots sensed themselves.
                    assert_eq!(
                        out.team[i], b,
                        "{comm:?}/{coding:?}: cell {i} unknown to every sensor"
                    );
                }
            }
            let known_free = agent
                .belief()
                .cells()
                .iter()
                .filter(|b| **b == Belief::Free)
                .count();
            let own = out.result.per_robot[r].sensed_free;
            assert!(
                known_free >= own,
                "{comm:?}/{coding:?}: robot {r} lost cells"
            );
            merged_somewhere |= known_free > own;
        }
        assert!(merged_somewhere);
    }
}
