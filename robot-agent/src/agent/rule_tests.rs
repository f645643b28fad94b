//! Unit tests of the decision rule, the reward terms, the per-episode random streams and
//! the trajectory records, each driven by hand-made wake-ups (written against the mutants
//! the robot-agent library's tests used to miss: docs/RESULTS.md, "Mutation testing").

use super::tests::StartWake;
use super::*;
use crate::actor::{ActorRuntime, LearnedKind, NetConfig};
use crate::policy::LearnedPolicy;
use shared::config::{FaultSpec, PlanMode};
use shared::grid::Grid;
use shared::mapcodec::encode_full;
use shared::msg::{Link, LinkFlags, MapCoding, PeerHeader, PeerKind, WakeWriter, pack_cell};

const W: u32 = 20;
const H: u32 = 10;

fn cfg(schedule: Schedule) -> RunConfig {
    RunConfig {
        robots: 2,
        schedule,
        seed: 99,
        ..RunConfig::default()
    }
}

fn agent_with(robot: usize, cfg: RunConfig, policy: PolicyKind) -> Agent {
    Agent::new(
        RobotId::from_index(robot),
        cfg,
        classic_policy(policy).expect("a classic policy"),
    )
}

fn idx(c: Cell) -> u32 {
    (c.y * W as i32 + c.x) as u32
}

fn free(cells: &[Cell]) -> Vec<u32> {
    cells
        .iter()
        .map(|&c| pack_cell(idx(c), Belief::Free))
        .collect()
}

/// Free cells of the rectangle `x0..=x1` by `y0..=y1`.
fn block(x0: i32, x1: i32, y0: i32, y1: i32) -> Vec<Cell> {
    (y0..=y1)
        .flat_map(|y| (x0..=x1).map(move |x| Cell::new(x, y)))
        .collect()
}

/// A start wake-up of episode `episode` (mode `mode`, weights version `version`) at `pose`
/// whose scan reveals `known` as free.
fn start(pose: Cell, known: &[Cell], episode: u32, mode: EpisodeMode, version: u32) -> Wake {
    start_walking(&[pose], known, episode, mode, version)
}

/// A start wake-up whose records put the robot at each of `poses` in turn (the last one
/// sensing `known`).
fn start_walking(
    poses: &[Cell],
    known: &[Cell],
    episode: u32,
    mode: EpisodeMode,
    version: u32,
) -> Wake {
    let start = StartWake {
        size: (W, H),
        n_robots: 2,
        episode,
        mode,
        weights_version: version,
    };
    start.walking(poses, known)
}

/// A wake-up of `kind` at `tick` whose records put the robot at each pose in turn, the
/// last one also sensing the cell words `cells`.
/// A step wake-up at `tick` whose last record, at the last of `poses`, senses `wall`
/// occupied.
fn wall_seen(tick: u64, poses: &[Cell], wall: Cell) -> Wake {
    wake(
        tick,
        WakeKind::Step,
        WakeFlags::NONE,
        poses,
        &[pack_cell(idx(wall), Belief::Occupied)],
    )
}

fn wake(tick: u64, kind: WakeKind, flags: WakeFlags, poses: &[Cell], cells: &[u32]) -> Wake {
    let mut w = WakeWriter::default();
    for (k, &p) in poses.iter().enumerate() {
        let sensed: &[u32] = if k + 1 == poses.len() { cells } else { &[] };
        w.push_record(tick as u32, p, 0, sensed);
    }
    let header = WakeHeader {
        seq: 2 * tick,
        tick,
        kind: kind as u32,
        flags,
        n_records: w.n_records,
        n_links: w.n_links,
    };
    (header, w.words)
}

type Wake = (WakeHeader, Vec<u32>);

fn handle(a: &mut Agent, (h, words): &Wake) -> Commit {
    let view = WakeView::decode(h, words).expect("decodes");
    a.handle_wake(h, &view, &mut Vec::new(), &mut Vec::new())
}

/// The committed path of a commitment (cells in walking order).
fn path_of(c: &Commit) -> Vec<Cell> {
    c.words[..c.header.n_path as usize]
        .iter()
        .map(|&i| Cell::new(i as i32 % W as i32, i as i32 / W as i32))
        .collect()
}

fn decided(c: &Commit) -> bool {
    c.header.flags.contains(IntentFlags::DECIDED)
}

#[test]
fn the_reward_pays_the_distance_walked_since_the_last_decision() {
    let cfg = RunConfig {
        reward_area: 0.0,
        reward_distance: -0.5,
        ..cfg(Schedule::Async)
    };
    let mut a = agent_with(0, cfg, PolicyKind::Nf);
    let pose = Cell::new(2, 2);
    handle(
        &mut a,
        &start(pose, &block(1, 8, 1, 4), 0, EpisodeMode::Explore, 0),
    );
    // One straight step and one diagonal step, both after the decision at the start.
    let end = wake(
        1,
        WakeKind::End,
        WakeFlags::NONE,
        &[Cell::new(3, 2), Cell::new(4, 3)],
        &[],
    );
    handle(&mut a, &end);
    let want = -0.5 * (1.0 + std::f64::consts::SQRT_2);
    assert!((f64::from(a.take_reward()) - want).abs() < 1e-6);
    assert_eq!(a.take_reward(), 0.0, "the distance resets with the reward");
    assert_eq!(a.pose(), Cell::new(4, 3));
}

/// The target random frontier picks at the start of `episode` for robot `robot`.
fn rf_first_target(robot: usize, episode: u32) -> Cell {
    let mut a = agent_with(robot, cfg(Schedule::Async), PolicyKind::Rf);
    let c = handle(
        &mut a,
        &start(
            Cell::new(5, 4),
            &block(2, 15, 2, 7),
            episode,
            EpisodeMode::Explore,
            0,
        ),
    );
    *path_of(&c).last().expect("a path to a frontier")
}

#[test]
fn every_robot_and_episode_draws_its_own_random_stream() {
    let targets: Vec<[Cell; 2]> = (0..6)
        .map(|e| [rf_first_target(0, e), rf_first_target(1, e)])
        .collect();
    assert_eq!(targets[3], [rf_first_target(0, 3), rf_first_target(1, 3)]);
    assert!(
        targets.iter().any(|t| t[0] != targets[0][0]),
        "one robot's episodes all drew the same target: {targets:?}"
    );
    assert!(
        targets.iter().any(|t| t[0] != t[1]),
        "the two robots drew the same targets: {targets:?}"
    );
    // Episodes of one agent re-seed at each start: the agent's own history does not leak.
    let mut a = agent_with(1, cfg(Schedule::Async), PolicyKind::Rf);
    for e in 0..4 {
        let c = handle(
            &mut a,
            &start(
                Cell::new(5, 4),
                &block(2, 15, 2, 7),
                e,
                EpisodeMode::Explore,
                0,
            ),
        );
        assert_eq!(path_of(&c).last(), Some(&targets[e as usize][1]));
    }
}

#[test]
fn the_fault_goes_to_its_robot_in_every_episode() {
    let cfg = RunConfig {
        fault: Some(FaultSpec {
            robot: RobotId::from_index(1),
            fault: Fault::PathJump,
        }),
        ..cfg(Schedule::Async)
    };
    let pose = Cell::new(2, 2);
    for robot in [0, 1] {
        let mut a = agent_with(robot, cfg.clone(), PolicyKind::Nf);
        for episode in 0..2 {
            let c = handle(
                &mut a,
                &start(pose, &block(1, 8, 1, 4), episode, EpisodeMode::Explore, 0),
            );
            let first = path_of(&c)[0];
            let want = if robot == 1 { 2 } else { 1 };
            assert_eq!(
                first.chebyshev(pose),
                want,
                "robot {robot}, episode {episode}: first step {first}"
            );
        }
    }
}

#[test]
fn in_rounds_a_walked_path_ends_the_macro_action_until_the_next_round() {
    let mut a = agent_with(0, cfg(Schedule::Rounds), PolicyKind::Nf);
    let pose = Cell::new(2, 2);
    let known: Vec<Cell> = (1..=6).map(|x| Cell::new(x, 2)).collect();
    let c = handle(&mut a, &start(pose, &known, 0, EpisodeMode::Explore, 0));
    assert!(decided(&c));
    assert!(!c.header.flags.contains(IntentFlags::MACRO_DONE));
    let path = path_of(&c);
    assert_eq!(a.path().copied().collect::<Vec<_>>(), path);
    // Half the path walked: the macro-action goes on.
    if path.len() > 1 {
        let c = handle(
            &mut a,
            &wake(1, WakeKind::Step, WakeFlags::NONE, &path[..1], &[]),
        );
        assert!(!decided(&c));
        assert!(!c.header.flags.contains(IntentFlags::MACRO_DONE));
    }
    let c = handle(
        &mut a,
        &wake(2, WakeKind::Step, WakeFlags::NONE, &path, &[]),
    );
    assert!(!decided(&c), "no decision between rounds");
    assert!(c.header.flags.contains(IntentFlags::MACRO_DONE));
    let c = handle(&mut a, &wake(3, WakeKind::Step, WakeFlags::NONE, &[], &[]));
    assert!(!decided(&c));
    assert!(c.header.flags.contains(IntentFlags::MACRO_DONE), "it waits");
    let c = handle(
        &mut a,
        &wake(4, WakeKind::RoundStart, WakeFlags::NONE, &[], &[]),
    );
    assert!(decided(&c), "the next round decides");
    assert!(!c.header.flags.contains(IntentFlags::MACRO_DONE));
    assert_eq!(a.stats().decisions, 2);
}

#[test]
fn in_rounds_a_rejected_step_ends_the_macro_action() {
    let mut a = agent_with(0, cfg(Schedule::Rounds), PolicyKind::Nf);
    let pose = Cell::new(2, 2);
    let c = handle(
        &mut a,
        &start(pose, &block(1, 8, 1, 4), 0, EpisodeMode::Explore, 0),
    );
    assert!(c.header.n_path > 0);
    let c = handle(&mut a, &wake(1, WakeKind::Step, WakeFlags::NONE, &[], &[]));
    assert!(!c.header.flags.contains(IntentFlags::MACRO_DONE));
    let c = handle(
        &mut a,
        &wake(2, WakeKind::Step, WakeFlags::REJECTED, &[], &[]),
    );
    assert!(!decided(&c));
    assert!(c.header.flags.contains(IntentFlags::MACRO_DONE));
    assert_eq!(c.header.n_path, 0);
}

#[test]
fn in_async_a_rejected_step_or_a_target_that_stops_being_a_frontier_decides_again() {
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    let pose = Cell::new(2, 2);
    let known: Vec<Cell> = (1..=6).map(|x| Cell::new(x, 2)).collect();
    handle(&mut a, &start(pose, &known, 0, EpisodeMode::Explore, 0));
    let c = handle(
        &mut a,
        &wake(1, WakeKind::Step, WakeFlags::NONE, &[pose], &[]),
    );
    assert!(!decided(&c), "nothing changed: the commitment holds");
    assert!(a.last_decision().is_none());
    let c = handle(
        &mut a,
        &wake(2, WakeKind::Step, WakeFlags::REJECTED, &[pose], &[]),
    );
    assert!(decided(&c), "a rejected step decides again");
    assert!(a.last_decision().is_some());
    // The whole map known free: no frontier is left, the target included.
    let all = free(&block(0, W as i32 - 1, 0, H as i32 - 1));
    let c = handle(
        &mut a,
        &wake(3, WakeKind::Step, WakeFlags::NONE, &[pose], &all),
    );
    assert!(
        decided(&c),
        "a target that is no longer a frontier decides again"
    );
    assert!(c.header.flags.contains(IntentFlags::IDLE));
    assert_eq!(a.last_decision().map(|d| d.choice), Some(None));
    let c = handle(
        &mut a,
        &wake(4, WakeKind::Step, WakeFlags::NONE, &[pose], &[]),
    );
    assert!(
        !decided(&c),
        "idle with an unchanged map: nothing to decide"
    );
    let wall = pack_cell(idx(Cell::new(9, 9)), Belief::Occupied);
    let c = handle(
        &mut a,
        &wake(5, WakeKind::Step, WakeFlags::NONE, &[pose], &[wall]),
    );
    assert!(decided(&c), "idle with a changed map: decides again");
}

#[test]
fn random_frontier_replans_to_its_target_around_a_cell_found_blocked() {
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Rf);
    let pose = Cell::new(5, 4);
    let c = handle(
        &mut a,
        &start(pose, &block(2, 15, 2, 7), 1, EpisodeMode::Explore, 0),
    );
    let path = path_of(&c);
    let target = *path.last().expect("a path");
    // A cell in the middle of the path turns out to be a wall.
    let (k, wall) = path
        .iter()
        .enumerate()
        .find(|&(k, c)| k > 0 && k + 1 < path.len() && c.chebyshev(target) > 1)
        .map(|(k, &c)| (k, c))
        .expect("this seed's path has a middle cell away from the target");
    let walked = &path[..k - 1];
    let mut poses = vec![pose];
    poses.extend_from_slice(walked);
    let c = handle(&mut a, &wall_seen(1, &poses, wall));
    assert!(!decided(&c), "rf keeps its target");
    let new = path_of(&c);
    assert_eq!(new.last(), Some(&target), "{new:?}");
    assert!(!new.contains(&wall), "{new:?} goes through the wall {wall}");
    assert_eq!(a.path().copied().collect::<Vec<_>>(), new);
}

#[test]
fn a_training_episode_records_each_decision_with_the_previous_action() {
    let actor = ActorRuntime::new(&NetConfig::new(LearnedKind::Maddpg), 1).expect("actor");
    let mut a = Agent::new(
        RobotId::from_index(0),
        cfg(Schedule::Rounds),
        Box::new(LearnedPolicy::new(actor)),
    );
    let pose = Cell::new(2, 2);
    handle(
        &mut a,
        &start(pose, &block(1, 8, 1, 4), 4, EpisodeMode::Train, 7),
    );
    assert_eq!(a.weights_version(), 7);
    let first = a.take_traj().expect("the start decision is recorded");
    assert_eq!((first.episode, first.round, first.ticks_prev), (4, 0, 0));
    assert_eq!(first.weights_version, 7);
    assert_eq!(first.done, StepEnd::Ongoing);
    assert_eq!(a.take_traj(), None, "taken once");
    handle(
        &mut a,
        &wake(5, WakeKind::RoundStart, WakeFlags::NONE, &[], &[]),
    );
    let second = a.take_traj().expect("the second decision");
    assert_eq!((second.round, second.ticks_prev), (1, 5));
    for (flags, done) in [
        (WakeFlags::TERMINAL, StepEnd::Terminal),
        (WakeFlags::NONE, StepEnd::Truncated),
    ] {
        let mut b = Agent::new(
            RobotId::from_index(0),
            cfg(Schedule::Rounds),
            Box::new(LearnedPolicy::new(
                ActorRuntime::new(&NetConfig::new(LearnedKind::Maddpg), 1).expect("actor"),
            )),
        );
        handle(
            &mut b,
            &start(pose, &block(1, 8, 1, 4), 4, EpisodeMode::Train, 7),
        );
        b.take_traj();
        handle(&mut b, &wake(8, WakeKind::End, flags, &[], &[]));
        let last = b.take_traj().expect("the final observation");
        assert_eq!((last.done, last.ticks_prev), (done, 8));
    }
    // The same end in an evaluation episode records nothing.
    handle(
        &mut a,
        &start(pose, &block(1, 8, 1, 4), 5, EpisodeMode::Eval, 7),
    );
    a.take_traj();
    handle(
        &mut a,
        &wake(3, WakeKind::End, WakeFlags::TERMINAL, &[], &[]),
    );
    assert_eq!(a.take_traj(), None);
}

#[test]
fn the_accessors_report_the_agent_and_its_run() {
    let mut a = agent_with(1, cfg(Schedule::Async), PolicyKind::Nf);
    assert_eq!(a.robot(), RobotId::from_index(1));
    assert_eq!(a.n_robots(), 2);
    assert_eq!(a.config().seed, 99);
    assert_eq!(a.teammates().len(), 2);
    let pose = Cell::new(2, 2);
    let c = handle(
        &mut a,
        &start(pose, &block(1, 8, 1, 4), 0, EpisodeMode::Explore, 3),
    );
    assert_eq!(a.pose(), pose);
    assert_eq!(a.weights_version(), 3);
    assert_eq!(a.stats().decisions, 1);
    assert_eq!(a.path().copied().collect::<Vec<_>>(), path_of(&c));
    // Another policy takes the next decisions: rf does not go to nf's nearest frontier in
    // every episode.
    a.set_policy(classic_policy(PolicyKind::Rf).expect("rf"));
    let picks: Vec<Cell> = (1..6)
        .map(|e| {
            let c = handle(
                &mut a,
                &start(pose, &block(1, 8, 1, 4), e, EpisodeMode::Explore, 0),
            );
            *path_of(&c).last().expect("a path")
        })
        .collect();
    assert!(
        picks.iter().any(|&t| t.chebyshev(pose) > 1),
        "rf's targets {picks:?} are all next to the robot"
    );
}

#[test]
fn the_start_pose_is_where_the_robot_is_and_later_start_records_are_walked() {
    let cfg = RunConfig {
        reward_area: 0.0,
        reward_distance: -1.0,
        ..cfg(Schedule::Rounds)
    };
    let actor = ActorRuntime::new(&NetConfig::new(LearnedKind::Maddpg), 1).expect("actor");
    let mut a = Agent::new(
        RobotId::from_index(0),
        cfg,
        Box::new(LearnedPolicy::new(actor)),
    );
    // Placed at (4, 4), far from the agent's default cell (a jump that would count 1 cell),
    // then one diagonal step to (5, 5).
    let poses = [Cell::new(4, 4), Cell::new(5, 5)];
    handle(
        &mut a,
        &start_walking(&poses, &block(1, 8, 1, 6), 0, EpisodeMode::Train, 0),
    );
    let first = a.take_traj().expect("the start decision is recorded");
    assert_eq!(
        first.reward_prev,
        -std::f32::consts::SQRT_2,
        "only the step after placement is walked"
    );
}

#[test]
fn nearest_frontier_decides_again_when_its_path_is_blocked_instead_of_replanning() {
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    // Deep inside a known room: the nearest frontier is on the room's top row, 3 cells up.
    let pose = Cell::new(6, 4);
    let c = handle(
        &mut a,
        &start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0),
    );
    let path = path_of(&c);
    assert_eq!(path.len(), 3, "{path:?}");
    let wall = path[1];
    let c = handle(&mut a, &wall_seen(1, &[pose], wall));
    assert!(decided(&c), "a blocked path ends nf's commitment");
    assert_eq!(a.stats().decisions, 2);
}

#[test]
fn in_async_a_round_start_decides_even_while_the_commitment_holds() {
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    let pose = Cell::new(6, 4);
    handle(
        &mut a,
        &start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0),
    );
    let c = handle(
        &mut a,
        &wake(1, WakeKind::Step, WakeFlags::NONE, &[pose], &[]),
    );
    assert!(!decided(&c));
    let c = handle(
        &mut a,
        &wake(2, WakeKind::RoundStart, WakeFlags::NONE, &[pose], &[]),
    );
    assert!(decided(&c));
}

#[test]
fn a_decision_sends_to_each_linked_peer_without_waiting_for_a_communication_tick() {
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    let pose = Cell::new(6, 4);
    let (mut h, mut words) = start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0);
    let mut w = WakeWriter {
        words: std::mem::take(&mut words),
        n_records: h.n_records,
        n_links: 0,
    };
    w.push_link(Link {
        peer: RobotId::from_index(1),
        dist: 5.0,
        flags: LinkFlags::MAP | LinkFlags::POSITION,
    });
    h.n_links = w.n_links;
    let view = WakeView::decode(&h, &w.words).expect("decodes");
    let mut out = Vec::new();
    let c = a.handle_wake(&h, &view, &mut Vec::new(), &mut out);
    assert!(decided(&c));
    assert!(!h.flags.contains(WakeFlags::COMM_DUE));
    assert_eq!(out.len(), 1, "one message to the one linked peer");
    assert_eq!(out[0].header.to, RobotId::from_index(1));
    assert_eq!(a.stats().msgs_map + a.stats().msgs_position, 1);
}

/// `wake` with links to the given peers appended.
fn with_links((mut h, mut words): Wake, links: &[(usize, LinkFlags)]) -> Wake {
    let mut w = WakeWriter {
        words: std::mem::take(&mut words),
        n_records: h.n_records,
        n_links: 0,
    };
    for &(peer, flags) in links {
        w.push_link(Link {
            peer: RobotId::from_index(peer),
            dist: 5.0,
            flags,
        });
    }
    h.n_links = w.n_links;
    (h, w.words)
}

fn handle_out(a: &mut Agent, (h, words): &Wake) -> (Commit, Vec<PeerMsg>) {
    let view = WakeView::decode(h, words).expect("decodes");
    let mut out = Vec::new();
    let c = a.handle_wake(h, &view, &mut Vec::new(), &mut out);
    (c, out)
}

#[test]
fn messages_carry_what_each_link_allows_and_periodic_sends_wait_a_period() {
    let cfg = RunConfig {
        robots: 3,
        comm_period: 20,
        ..cfg(Schedule::Async)
    };
    let mut a = agent_with(0, cfg, PolicyKind::Nf);
    let links = [
        (0, LinkFlags::MAP),
        (1, LinkFlags::MAP | LinkFlags::POSITION),
        (2, LinkFlags::POSITION),
    ];
    let pose = Cell::new(6, 4);
    let (c, out) = handle_out(
        &mut a,
        &with_links(
            start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0),
            &links,
        ),
    );
    assert!(decided(&c));
    let header = std::mem::size_of::<PeerHeader>() as u64;
    let target = *path_of(&c).last().expect("a path");
    assert_eq!(out.len(), 2, "nothing to itself");
    let (map, pos) = (&out[0], &out[1]);
    assert_eq!(
        (map.header.to, map.header.kind),
        (RobotId::from_index(1), PeerKind::Map as u32)
    );
    assert_eq!(
        (pos.header.to, pos.header.kind),
        (RobotId::from_index(2), PeerKind::Position as u32)
    );
    assert!(!map.payload.is_empty() && pos.payload.is_empty());
    for m in &out {
        assert_eq!(m.header.from, RobotId::from_index(0));
        assert_eq!(m.header.msg_seq, 1);
        assert_eq!((m.header.pose_x, m.header.pose_y), (pose.x, pose.y));
        assert_eq!((m.header.target_x, m.header.target_y), (target.x, target.y));
        assert_eq!((m.header.width, m.header.height), (W, H));
    }
    let bit = |i: usize| RobotId::from_index(i).bit().expect("a bit");
    assert_eq!(c.header.sent_mask, bit(1) | bit(2));
    let s = a.stats();
    assert_eq!((s.msgs_map, s.msgs_position), (1, 1));
    assert_eq!(s.bytes_map, header + map.payload.len() as u64);
    assert_eq!(s.bytes_position, header);
    assert_eq!(
        (c.header.bytes_map, c.header.bytes_position),
        (s.bytes_map, s.bytes_position)
    );
    // A communication tick inside the period sends nothing; the first one after it does.
    let due = |tick| {
        with_links(
            wake(tick, WakeKind::Step, WakeFlags::COMM_DUE, &[pose], &[]),
            &links,
        )
    };
    let (c, out) = handle_out(&mut a, &due(19));
    assert!(!decided(&c));
    assert!(out.is_empty(), "{} messages within the period", out.len());
    assert_eq!(c.header.sent_mask, 0);
    let (_, out) = handle_out(&mut a, &due(20));
    assert_eq!(out.len(), 2);
    assert!(out.iter().all(|m| m.header.msg_seq == 2));
    let s2 = a.stats();
    assert_eq!((s2.msgs_map, s2.msgs_position), (2, 2));
    assert_eq!(
        s2.bytes_map,
        s.bytes_map + header + out[0].payload.len() as u64
    );
    assert_eq!(s2.bytes_position, 2 * header);
    // Without COMM_DUE and without a decision nothing goes out.
    let quiet = with_links(
        wake(45, WakeKind::Step, WakeFlags::NONE, &[pose], &[]),
        &links,
    );
    assert!(handle_out(&mut a, &quiet).1.is_empty());
}

#[test]
fn an_idle_robot_announces_no_target_and_watches_nothing() {
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    let all = block(0, W as i32 - 1, 0, H as i32 - 1);
    let (c, out) = handle_out(
        &mut a,
        &with_links(
            start(Cell::new(2, 2), &all, 0, EpisodeMode::Explore, 0),
            &[(1, LinkFlags::POSITION)],
        ),
    );
    assert!(c.header.flags.contains(IntentFlags::IDLE));
    assert_eq!((c.header.target_x, c.header.target_y), (-1, -1));
    assert_eq!(c.header.n_watch, 0);
    assert_eq!((out[0].header.target_x, out[0].header.target_y), (-1, -1));
}

#[test]
fn in_rounds_the_watch_list_is_the_path_only_and_empty_once_the_macro_action_is_done() {
    let mut a = agent_with(0, cfg(Schedule::Rounds), PolicyKind::Nf);
    let pose = Cell::new(6, 4);
    let c = handle(
        &mut a,
        &start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0),
    );
    assert_eq!(
        c.header.n_watch, c.header.n_path,
        "no watch around the target"
    );
    let path = path_of(&c);
    let c = handle(
        &mut a,
        &wake(1, WakeKind::Step, WakeFlags::NONE, &path, &[]),
    );
    assert!(c.header.flags.contains(IntentFlags::MACRO_DONE));
    assert_eq!((c.header.n_path, c.header.n_watch), (0, 0));
    // In async the target and its 4 neighbours are watched too.
    let mut b = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    let c = handle(
        &mut b,
        &start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0),
    );
    assert_eq!(c.header.n_watch, c.header.n_path + 5);
}

/// The cells a delta map message carries.
fn delta_cells(m: &PeerMsg) -> Vec<Cell> {
    assert_eq!(m.header.coding, MapCoding::Delta as u32);
    let mut cells = Vec::new();
    shared::mapcodec::decode_delta(&m.payload, (W * H) as usize, |i, _| {
        cells.push(Cell::new(i as i32 % W as i32, i as i32 / W as i32));
    })
    .expect("a valid delta");
    cells.sort_by_key(|c| (c.y, c.x));
    cells
}

#[test]
fn delta_messages_carry_what_changed_since_the_last_send_and_nothing_of_the_peers_own() {
    let cfg = RunConfig {
        robots: 3,
        comm_period: 20,
        map_encoding: MapEncoding::Delta,
        ..cfg(Schedule::Async)
    };
    let mut a = agent_with(0, cfg, PolicyKind::Nf);
    let links = [(1, LinkFlags::MAP), (2, LinkFlags::MAP)];
    let room = block(1, 12, 1, 8);
    let (_, out) = handle_out(
        &mut a,
        &with_links(
            start(Cell::new(6, 4), &room, 0, EpisodeMode::Explore, 0),
            &links,
        ),
    );
    assert_eq!(out.len(), 2);
    for m in &out {
        assert_eq!(
            delta_cells(m),
            room,
            "the first delta is the whole known map"
        );
    }
    // Robot 1 sends two cells; this robot then scans one more, and a communication tick
    // comes after the period.
    let mut theirs = Grid::new(W, H, Belief::Unknown);
    let from_peer = [Cell::new(15, 5), Cell::new(16, 5)];
    for &c in &from_peer {
        theirs.set(c, Belief::Free);
    }
    let mut payload = Vec::new();
    encode_full(&theirs, &mut payload);
    let mut inbox = vec![PeerMsg {
        header: PeerHeader {
            seq: 1,
            from: RobotId::from_index(1),
            to: RobotId::from_index(0),
            kind: PeerKind::Map as u32,
            coding: MapCoding::Full as u32,
            msg_seq: 1,
            width: W,
            height: H,
            episode: 0,
            target_x: -1,
            target_y: -1,
            ..PeerHeader::default()
        },
        payload,
    }];
    let scanned = Cell::new(14, 5);
    let (h, words) = with_links(
        wake(
            20,
            WakeKind::Step,
            WakeFlags::COMM_DUE,
            &[Cell::new(6, 4)],
            &free(&[scanned]),
        ),
        &links,
    );
    let view = WakeView::decode(&h, &words).expect("decodes");
    let mut out = Vec::new();
    a.handle_wake(&h, &view, &mut inbox, &mut out);
    assert_eq!(out.len(), 2);
    let to = |i: usize| {
        out.iter()
            .find(|m| m.header.to == RobotId::from_index(i))
            .expect("a message to each peer")
    };
    assert_eq!(
        delta_cells(to(1)),
        vec![scanned],
        "robot 1's own cells not sent back"
    );
    let mut want = vec![scanned];
    want.extend(from_peer);
    assert_eq!(delta_cells(to(2)), want);
}

#[test]
fn the_reference_baselines_keep_a_target_that_stops_being_a_frontier_and_watch_only_its_path() {
    // rf and nf-sector walk to their target as the reference's `move_to_targets` does; nf
    // (not a reference baseline) decides again, as the contrast.
    for (policy, commits) in [
        (PolicyKind::Rf, true),
        (PolicyKind::NfSector, true),
        (PolicyKind::Nf, false),
    ] {
        let mut a = agent_with(0, cfg(Schedule::Async), policy);
        let pose = Cell::new(6, 4);
        let c = handle(
            &mut a,
            &start(pose, &block(1, 12, 1, 8), 2, EpisodeMode::Explore, 0),
        );
        assert!(c.header.n_path > 0, "{policy:?}: a path");
        assert_eq!(
            c.header.n_watch == c.header.n_path,
            commits,
            "{policy:?}: a watch around the target only when it does not commit"
        );
        let all = free(&block(0, W as i32 - 1, 0, H as i32 - 1));
        let c = handle(
            &mut a,
            &wake(1, WakeKind::Step, WakeFlags::NONE, &[pose], &all),
        );
        assert_eq!(
            decided(&c),
            !commits,
            "{policy:?}: walks on to its target only when it commits"
        );
    }
}

#[test]
fn an_idle_decision_ends_the_macro_action_in_rounds_only_and_records_no_choice() {
    let all = block(0, W as i32 - 1, 0, H as i32 - 1);
    for schedule in [Schedule::Async, Schedule::Rounds] {
        let mut a = agent_with(0, cfg(schedule), PolicyKind::Nf);
        let c = handle(
            &mut a,
            &start(Cell::new(2, 2), &all, 0, EpisodeMode::Explore, 0),
        );
        assert!(c.header.flags.contains(IntentFlags::IDLE));
        assert_eq!(
            c.header.flags.contains(IntentFlags::MACRO_DONE),
            schedule == Schedule::Rounds,
            "{schedule:?}"
        );
        let record = a.last_decision().expect("a decision");
        assert_eq!(record.choice, None, "{schedule:?}");
    }
    // A decision that leads somewhere records its choice.
    let mut a = agent_with(0, cfg(Schedule::Async), PolicyKind::Nf);
    let c = handle(
        &mut a,
        &start(
            Cell::new(2, 2),
            &block(1, 8, 1, 4),
            0,
            EpisodeMode::Explore,
            0,
        ),
    );
    let target = *path_of(&c).last().expect("a path");
    let record = a.last_decision().expect("a decision");
    assert_eq!(record.choice.map(|c| c.target), Some(target));
}

/// A 1-cell corridor along row 2 from `(1, 2)` to `(12, 2)`, everything else unknown.
fn corridor() -> Vec<Cell> {
    block(1, 12, 2, 2)
}

/// An `rf` agent under `cfg` started at `pose` in the [`corridor`], with the first seed whose
/// committed target is at least three cells down it, and its path.
fn rf_far_down_the_corridor(cfg: &RunConfig, pose: Cell) -> (Agent, Vec<Cell>) {
    (0..50)
        .find_map(|seed| {
            let mut a = agent_with(
                0,
                RunConfig {
                    seed,
                    ..cfg.clone()
                },
                PolicyKind::Rf,
            );
            let c = handle(
                &mut a,
                &start(pose, &corridor(), 0, EpisodeMode::Explore, 0),
            );
            let path = path_of(&c);
            (path.len() >= 3).then_some((a, path))
        })
        .expect("a seed with a target three cells away")
}

#[test]
fn optimistic_planning_walks_on_and_replans_through_unknown_cells() {
    let cfg = RunConfig {
        plan: PlanMode::Optimistic,
        ..cfg(Schedule::Async)
    };
    // rf commits to a random target, three cells or more down the corridor.
    let pose = Cell::new(1, 2);
    let (mut a, path) = rf_far_down_the_corridor(&cfg, pose);
    let target = *path.last().expect("a path");
    // Nothing changed: the path (free cells) is not blocked and nobody decides.
    let c = handle(
        &mut a,
        &wake(1, WakeKind::Step, WakeFlags::NONE, &[pose], &[]),
    );
    assert!(!decided(&c));
    assert_eq!(path_of(&c), path);
    // The next corridor cell is a wall: the detour crosses unknown cells.
    let wall = path[1];
    let c = handle(&mut a, &wall_seen(2, &[pose], wall));
    assert!(
        !decided(&c),
        "the target stays reachable through unknown cells"
    );
    let new = path_of(&c);
    assert_eq!(new.last(), Some(&target), "{new:?}");
    assert!(!new.contains(&wall), "{new:?}");
    assert!(
        new.iter()
            .any(|&c| a.belief().get(c) == Some(Belief::Unknown)),
        "{new:?} crosses no unknown cell"
    );
}

#[test]
fn in_rounds_a_blocked_path_is_replanned_by_a_committed_policy_and_ends_the_round_of_others() {
    let cfg = RunConfig {
        plan: PlanMode::Optimistic,
        ..cfg(Schedule::Rounds)
    };
    let pose = Cell::new(1, 2);
    // rf commits to its target: a seed whose target is at least three cells down the
    // corridor; its second path cell turns out to be a wall.
    let (mut a, path) = rf_far_down_the_corridor(&cfg, pose);
    let target = *path.last().expect("a path");
    let blocked = |wall: Cell| wall_seen(1, &[pose], wall);
    let c = handle(&mut a, &blocked(path[1]));
    assert!(!decided(&c), "no decision within a round");
    assert!(
        !c.header.flags.contains(IntentFlags::MACRO_DONE),
        "the committed robot walks on"
    );
    let new = path_of(&c);
    assert_eq!(new.last(), Some(&target), "{new:?}");
    assert!(!new.contains(&path[1]), "{new:?}");
    // nf does not commit: the same kind of block ends its round.
    let mut a = agent_with(0, cfg, PolicyKind::Nf);
    let c = handle(
        &mut a,
        &start(pose, &corridor(), 0, EpisodeMode::Explore, 0),
    );
    let first = *path_of(&c).first().expect("a path");
    let c = handle(&mut a, &blocked(first));
    assert!(c.header.flags.contains(IntentFlags::MACRO_DONE));
    assert_eq!(c.header.n_path, 0);
}

#[test]
fn a_committed_target_keeps_its_path_while_it_is_not_blocked() {
    // A U of known cells: east along row 1, down column 6, west along row 6; rf's target
    // at the far end of the U. Then the U's open side turns out free: a shorter way
    // exists, but the old path is not blocked, so the robot keeps it.
    let mut u = block(1, 6, 1, 1);
    u.extend(block(6, 6, 2, 6));
    u.extend(block(1, 5, 6, 6));
    let pose = Cell::new(1, 1);
    let (mut a, path) = (0..100)
        .find_map(|seed| {
            let mut a = agent_with(
                0,
                RunConfig {
                    seed,
                    ..cfg(Schedule::Async)
                },
                PolicyKind::Rf,
            );
            let c = handle(&mut a, &start(pose, &u, 0, EpisodeMode::Explore, 0));
            let path = path_of(&c);
            let end = *path.last()?;
            (end.y == 6 && end.x <= 2).then_some((a, path))
        })
        .expect("a seed whose target is at the far end of the U");
    let shortcut = free(&block(1, 1, 2, 5));
    let c = handle(
        &mut a,
        &wake(1, WakeKind::Step, WakeFlags::NONE, &[pose], &shortcut),
    );
    assert!(!decided(&c));
    assert_eq!(path_of(&c), path, "the path is kept, not replanned");
}

#[test]
fn the_wall_fault_walks_next_to_the_nearest_known_wall_and_steps_into_it() {
    let cfg = RunConfig {
        fault: Some(FaultSpec {
            robot: RobotId::from_index(0),
            fault: Fault::PathWall,
        }),
        ..cfg(Schedule::Async)
    };
    let mut a = agent_with(0, cfg, PolicyKind::Nf);
    let pose = Cell::new(5, 4);
    let wall = Cell::new(9, 4);
    let mut room = block(2, 12, 2, 7);
    room.retain(|&c| c != wall);
    // No wall is known yet: the commitment stays the policy's own (and the fault pending).
    let c = handle(&mut a, &start(pose, &room, 0, EpisodeMode::Explore, 0));
    assert_ne!(path_of(&c).last(), Some(&wall));
    let c = handle(&mut a, &wall_seen(1, &[pose], wall));
    let path = path_of(&c);
    assert_eq!(path.last(), Some(&wall), "{path:?}");
    let before = path[path.len() - 2];
    assert_eq!(a.belief().get(before), Some(Belief::Free));
    assert_eq!(before.chebyshev(wall), 1);
    assert!(
        wall.neighbors4().contains(&before),
        "{before} beside {wall}"
    );
    assert_eq!(path[0].chebyshev(pose), 1);
}

#[test]
fn the_jump_fault_names_the_cell_two_to_the_east() {
    let cfg = RunConfig {
        fault: Some(FaultSpec {
            robot: RobotId::from_index(0),
            fault: Fault::PathJump,
        }),
        ..cfg(Schedule::Async)
    };
    let mut a = agent_with(0, cfg, PolicyKind::Nf);
    let pose = Cell::new(4, 5);
    let c = handle(
        &mut a,
        &start(pose, &block(1, 12, 1, 8), 0, EpisodeMode::Explore, 0),
    );
    assert_eq!(path_of(&c)[0], pose.offset(2, 0));
}

#[test]
fn a_crash_is_due_at_its_tick_and_only_for_its_robot() {
    let cfg = RunConfig {
        fault: Some(FaultSpec {
            robot: RobotId::from_index(1),
            fault: Fault::Crash(5),
        }),
        ..cfg(Schedule::Async)
    };
    let faulty = agent_with(1, cfg.clone(), PolicyKind::Nf);
    let healthy = agent_with(0, cfg, PolicyKind::Nf);
    assert!(!faulty.crash_due(4));
    assert!(faulty.crash_due(5));
    assert!(faulty.crash_due(6));
    assert!(!healthy.crash_due(6));
}
