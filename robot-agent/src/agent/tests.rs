//! Unit tests of the agent's state machine with hand-made wake-ups and messages.

use super::*;
use shared::grid::Grid;
use shared::mapcodec::encode_full;
use shared::msg::{WakeWriter, pack_cell};

const W: u32 = 20;
const H: u32 = 10;

fn agent(robot: usize) -> Agent {
    let cfg = RunConfig {
        robots: 2,
        ..RunConfig::default()
    };
    Agent::new(
        RobotId::from_index(robot),
        cfg,
        classic_policy(PolicyKind::Nf).expect("nf"),
    )
}

/// A start wake-up at `pose` whose scan reveals the cells `known` as free.
fn start_wake(pose: Cell, known: &[Cell], episode: u32) -> (WakeHeader, Vec<u32>) {
    start_wake_on((W, H), 2, pose, known, episode)
}

/// A start wake-up of a `size` map (width, height) and a team of `n_robots`, at `pose`,
/// whose scan reveals the cells `known` as free (the fuzz harness and the loop's tests use
/// it too).
pub(crate) fn start_wake_on(
    size: (u32, u32),
    n_robots: u32,
    pose: Cell,
    known: &[Cell],
    episode: u32,
) -> (WakeHeader, Vec<u32>) {
    let start = StartWake {
        size,
        n_robots,
        episode,
        mode: EpisodeMode::Explore,
        weights_version: 0,
    };
    start.walking(&[pose], known)
}

/// What a start wake-up announces.
pub(crate) struct StartWake {
    /// Map width and height.
    pub size: (u32, u32),
    pub n_robots: u32,
    pub episode: u32,
    pub mode: EpisodeMode,
    pub weights_version: u32,
}

impl StartWake {
    /// The wake-up, its records putting the robot at each of `poses` in turn, the last one
    /// revealing the cells `known` as free.
    pub(crate) fn walking(&self, poses: &[Cell], known: &[Cell]) -> (WakeHeader, Vec<u32>) {
        let (width, height) = self.size;
        let mut w = WakeWriter::default();
        StartInfo {
            width,
            height,
            resolution: 0.05,
            n_robots: self.n_robots,
            episode: self.episode,
            mode: self.mode,
            weights_version: self.weights_version,
            epsilon: 0.0,
        }
        .write(&mut w.words);
        let cells: Vec<u32> = known
            .iter()
            .map(|c| pack_cell((c.y * width as i32 + c.x) as u32, Belief::Free))
            .collect();
        for (k, &p) in poses.iter().enumerate() {
            let sensed: &[u32] = if k + 1 == poses.len() { &cells } else { &[] };
            w.push_record(0, p, 0, sensed);
        }
        let header = WakeHeader {
            seq: 0,
            tick: 0,
            kind: WakeKind::Start as u32,
            flags: WakeFlags::NONE,
            n_records: w.n_records,
            n_links: w.n_links,
        };
        (header, w.words)
    }
}

fn step_wake(seq: u64, tick: u64) -> (WakeHeader, Vec<u32>) {
    (
        WakeHeader {
            seq,
            tick,
            kind: WakeKind::Step as u32,
            ..WakeHeader::default()
        },
        Vec::new(),
    )
}

fn handle(a: &mut Agent, (h, words): &(WakeHeader, Vec<u32>), inbox: &mut Vec<PeerMsg>) -> Commit {
    let view = WakeView::decode(h, words).expect("decodes");
    let mut out = Vec::new();
    a.handle_wake(h, &view, inbox, &mut out)
}

fn map_msg(from: u32, seq: u64, episode: u32, known: &[(Cell, Belief)]) -> PeerMsg {
    let mut g = Grid::new(W, H, Belief::Unknown);
    for &(c, b) in known {
        g.set(c, b);
    }
    let mut payload = Vec::new();
    encode_full(&g, &mut payload);
    PeerMsg {
        header: PeerHeader {
            seq,
            from: RobotId::new(from),
            to: RobotId::new(0),
            kind: PeerKind::Map as u32,
            coding: MapCoding::Full as u32,
            msg_seq: 1,
            width: W,
            height: H,
            episode,
            target_x: -1,
            target_y: -1,
            ..PeerHeader::default()
        },
        payload,
    }
}

#[test]
fn a_peer_map_fills_unknown_cells_and_never_overwrites_known_ones() {
    let mut a = agent(0);
    let pose = Cell::new(2, 2);
    handle(
        &mut a,
        &start_wake(pose, &[pose, Cell::new(3, 2)], 0),
        &mut Vec::new(),
    );
    let mut inbox = vec![map_msg(
        1,
        0,
        0,
        &[
            (Cell::new(3, 2), Belief::Occupied),
            (Cell::new(10, 5), Belief::Occupied),
        ],
    )];
    handle(&mut a, &step_wake(2, 1), &mut inbox);
    assert_eq!(
        a.belief().get(Cell::new(3, 2)),
        Some(Belief::Free),
        "known cell kept"
    );
    assert_eq!(
        a.belief().get(Cell::new(10, 5)),
        Some(Belief::Occupied),
        "unknown filled"
    );
    assert_eq!(a.belief().get(Cell::new(11, 5)), Some(Belief::Unknown));
}

#[test]
fn messages_of_the_current_phase_wait_for_the_next_one() {
    let mut a = agent(0);
    let pose = Cell::new(2, 2);
    handle(&mut a, &start_wake(pose, &[pose], 0), &mut Vec::new());
    let c = Cell::new(7, 7);
    // Sent in phase 4: the agent handling phase 4 must not use it yet.
    let mut inbox = vec![map_msg(1, 4, 0, &[(c, Belief::Free)])];
    handle(&mut a, &step_wake(4, 2), &mut inbox);
    assert_eq!(a.belief().get(c), Some(Belief::Unknown));
    handle(&mut a, &step_wake(6, 3), &mut Vec::new());
    assert_eq!(a.belief().get(c), Some(Belief::Free));
}

#[test]
fn messages_of_another_episode_are_dropped() {
    let mut a = agent(0);
    let pose = Cell::new(2, 2);
    handle(&mut a, &start_wake(pose, &[pose], 3), &mut Vec::new());
    let c = Cell::new(7, 7);
    let mut inbox = vec![map_msg(1, 0, 2, &[(c, Belief::Free)])];
    handle(&mut a, &step_wake(2, 1), &mut inbox);
    assert_eq!(a.belief().get(c), Some(Belief::Unknown));
}

#[test]
fn a_robot_with_no_reachable_frontier_idles() {
    let mut a = agent(0);
    // Everything known: a closed 20 x 10 box, no frontier anywhere.
    let all: Vec<Cell> = (0..H as i32)
        .flat_map(|y| (0..W as i32).map(move |x| Cell::new(x, y)))
        .collect();
    let c = handle(
        &mut a,
        &start_wake(Cell::new(2, 2), &all, 0),
        &mut Vec::new(),
    );
    assert!(c.header.flags.contains(IntentFlags::IDLE));
    assert_eq!(c.header.n_path, 0);
}

#[test]
fn the_commitment_leads_to_the_nearest_frontier_and_watches_it() {
    let mut a = agent(0);
    let pose = Cell::new(2, 2);
    // A known free corridor along row 2 from x = 1 to x = 6; everything else unknown.
    let known: Vec<Cell> = (1..=6).map(|x| Cell::new(x, 2)).collect();
    let c = handle(&mut a, &start_wake(pose, &known, 0), &mut Vec::new());
    assert!(c.header.flags.contains(IntentFlags::DECIDED));
    assert!(c.header.n_path >= 1);
    // The nearest frontier cells are the corridor cells next to the robot.
    let first = c.words[0] as i32;
    let first = Cell::new(first % W as i32, first / W as i32);
    assert!(first.chebyshev(pose) == 1, "first step {first}");
    assert!(
        c.header.n_watch >= 5,
        "target and its neighbours are watched"
    );
}

#[test]
fn the_reward_counts_own_or_team_novelty_as_configured() {
    let idx = |x: i32, y: i32| (y * W as i32 + x) as u32;
    for (novelty, want) in [(Novelty::Own, 2.0), (Novelty::Team, 3.0)] {
        let cfg = RunConfig {
            robots: 2,
            reward_area: 1.0,
            reward_distance: 0.0,
            reward_novelty: novelty,
            ..RunConfig::default()
        };
        let mut a = Agent::new(
            RobotId::from_index(0),
            cfg,
            classic_policy(PolicyKind::Nf).expect("nf"),
        );
        let pose = Cell::new(3, 3);
        // The start decides, which takes (and resets) the reward earned so far.
        handle(
            &mut a,
            &start_wake(pose, &[pose, Cell::new(4, 3)], 0),
            &mut Vec::new(),
        );
        // Two cells new to this robot's map, three the server counts as new to the team.
        let mut w = WakeWriter::default();
        w.push_record(
            1,
            pose,
            3,
            &[
                pack_cell(idx(5, 3), Belief::Free),
                pack_cell(idx(6, 3), Belief::Occupied),
            ],
        );
        let end = WakeHeader {
            seq: 1,
            tick: 1,
            kind: WakeKind::End as u32,
            n_records: w.n_records,
            ..WakeHeader::default()
        };
        handle(&mut a, &(end, w.words), &mut Vec::new());
        assert_eq!(a.take_reward(), want, "{novelty}");
        assert_eq!(a.take_reward(), 0.0, "{novelty}: the counters reset");
    }
}

#[test]
fn bad_messages_are_counted_and_change_nothing() {
    let mut a = agent(0);
    let pose = Cell::new(2, 2);
    handle(&mut a, &start_wake(pose, &[pose], 0), &mut Vec::new());
    let c = Cell::new(10, 5);
    let known = [(c, Belief::Occupied)];
    let mut to_other = map_msg(1, 0, 0, &known);
    to_other.header.to = RobotId::new(1);
    let from_self = map_msg(0, 0, 0, &known);
    // A payload of the right size under a header naming another width (or height).
    let mut wrong_width = map_msg(1, 0, 0, &known);
    wrong_width.header.width = W + 1;
    let mut wrong_height = map_msg(1, 0, 0, &known);
    wrong_height.header.height = H + 1;
    let mut inbox = vec![to_other, from_self, wrong_width, wrong_height];
    handle(&mut a, &step_wake(2, 1), &mut inbox);
    assert_eq!(a.stats().msgs_bad, 4);
    assert_eq!(a.belief().get(c), Some(Belief::Unknown));
}

#[test]
fn a_peers_announced_target_is_kept_and_minus_one_means_none() {
    let mut a = agent(0);
    let pose = Cell::new(2, 2);
    handle(&mut a, &start_wake(pose, &[pose], 0), &mut Vec::new());
    let position = |seq: u64, msg_seq: u32, target: (i32, i32)| {
        let mut m = map_msg(1, seq, 0, &[]);
        m.header.kind = PeerKind::Position as u32;
        m.header.msg_seq = msg_seq;
        m.header.pose_x = 7;
        m.header.pose_y = 3;
        (m.header.target_x, m.header.target_y) = target;
        m.payload.clear();
        m
    };
    // Column 0 is a target like any other.
    handle(&mut a, &step_wake(2, 1), &mut vec![position(0, 1, (0, 4))]);
    let mate = a.teammates()[1];
    assert_eq!(mate.target, Some(Cell::new(0, 4)));
    assert_eq!(mate.pose, Some(Cell::new(7, 3)));
    handle(
        &mut a,
        &step_wake(4, 2),
        &mut vec![position(2, 2, (-1, -1))],
    );
    assert_eq!(a.teammates()[1].target, None);
    assert_eq!(a.stats().msgs_lost, 0);
    // Counters 3 and 4 never arrived.
    handle(&mut a, &step_wake(6, 3), &mut vec![position(4, 5, (1, 1))]);
    assert_eq!(a.stats().msgs_lost, 2);
    assert_eq!(a.stats().msgs_bad, 0);
}
