//! An in-process transport: the world and every agent in one thread, messages passed as
//! plain vectors. It runs exactly the same world and agent code as the multi-process
//! system, without IPC, which makes it the baseline of `dme bench sim` and a fast oracle in
//! tests (a multi-process run must give the same result).

use robot_agent::agent::{Agent, PeerMsg, TrajStep};
use shared::config::RunConfig;
use shared::map::WorldMap;
use shared::metrics::EpisodeResult;
use shared::msg::WakeView;
use sim_server::world::{Answer, EpisodeOutputs, Reply, Transport, TransportError, Wake, World};

/// One peer message as it was sent, with both robots' cells at that tick.
#[derive(Debug, Clone, PartialEq)]
pub struct SentMessage {
    /// The tick of the wake-up during which it was sent.
    pub tick: u64,
    /// Sender and receiver.
    pub from: usize,
    /// Receiver.
    pub to: usize,
    /// A `PeerKind` as `u32`.
    pub kind: u32,
    /// Header plus payload bytes: what the bytes counters must add up.
    pub bytes: u64,
    /// Sender's cell.
    pub from_cell: shared::grid::Cell,
    /// Receiver's cell.
    pub to_cell: shared::grid::Cell,
}

/// Every agent of a team, driven directly.
pub struct Loopback {
    agents: Vec<Agent>,
    inboxes: Vec<Vec<PeerMsg>>,
    out: Vec<PeerMsg>,
    /// Trajectory segments the agents produced, by robot (training episodes).
    pub traj: Vec<Vec<TrajStep>>,
    /// Every peer message sent, in order (for tests of the communication rules).
    pub sent: Vec<SentMessage>,
}

impl Loopback {
    /// Agents for every robot of `cfg`, with the policy a robot process would build (a
    /// learned one is loaded from `cfg.checkpoint`).
    pub fn new(cfg: &RunConfig) -> anyhow::Result<Self> {
        let n = cfg.robots as usize;
        let mut agents = Vec::with_capacity(n);
        for i in 0..n {
            let policy = robot_agent::make_policy(cfg, "loopback")?;
            agents.push(Agent::new(
                shared::msg::RobotId::from_index(i),
                cfg.clone(),
                policy,
            ));
        }
        Ok(Self {
            agents,
            inboxes: vec![Vec::new(); n],
            out: Vec::new(),
            traj: vec![Vec::new(); n],
            sent: Vec::new(),
        })
    }

    /// The agents (for inspecting beliefs after a run).
    pub fn agents(&self) -> &[Agent] {
        &self.agents
    }
}

impl Transport for Loopback {
    fn exchange(
        &mut self,
        wakes: &[Wake<'_>],
        answers: &mut Vec<(usize, Answer)>,
    ) -> Result<(), TransportError> {
        let mut sent = Vec::new();
        for w in wakes {
            let agent = &mut self.agents[w.robot];
            if agent.crash_due(w.header.tick) {
                answers.push((w.robot, Answer::Failed));
                continue;
            }
            let view = WakeView::decode(&w.header, w.words)?;
            self.out.clear();
            let mut inbox = std::mem::take(&mut self.inboxes[w.robot]);
            let commit = agent.handle_wake(&w.header, &view, &mut inbox, &mut self.out);
            self.inboxes[w.robot] = inbox;
            if let Some(step) = agent.take_traj() {
                self.traj[w.robot].push(step);
            }
            sent.append(&mut self.out);
            answers.push((
                w.robot,
                Answer::Reply(Reply {
                    header: commit.header,
                    words: commit.words,
                }),
            ));
        }
        let tick = wakes.first().map_or(0, |w| w.header.tick);
        let header_bytes = std::mem::size_of::<shared::msg::PeerHeader>() as u64;
        for m in sent {
            let (from, to) = (m.header.from.index(), m.header.to.index());
            if let (Some(a), Some(b)) = (self.agents.get(from), self.agents.get(to)) {
                self.sent.push(SentMessage {
                    tick,
                    from,
                    to,
                    kind: m.header.kind,
                    bytes: header_bytes + m.payload.len() as u64,
                    from_cell: a.pose(),
                    to_cell: b.pose(),
                });
            }
            if let Some(inbox) = self.inboxes.get_mut(to) {
                inbox.push(m);
            }
        }
        Ok(())
    }
}

/// Runs one episode of `cfg` in-process; returns the outputs and the agents' final state.
pub fn run_in_process(cfg: &RunConfig) -> anyhow::Result<(EpisodeOutputs, Loopback)> {
    run_in_process_on(shared::map::load(&cfg.map)?, cfg)
}

/// The same on `map`, already loaded (`cfg.map`'s own map), as the persistent episode
/// service loads each map once.
pub fn run_in_process_on(
    map: WorldMap,
    cfg: &RunConfig,
) -> anyhow::Result<(EpisodeOutputs, Loopback)> {
    let world = World::new(map, cfg.clone())?;
    let mut lb = Loopback::new(cfg)?;
    let out = world.run(&mut lb)?;
    Ok((out, lb))
}

/// The parts of a result that must not depend on the machine or the transport: everything
/// but timing, pids, the output settings, the polling before blocking and the transport.
pub fn comparable(r: &EpisodeResult) -> serde_json::Result<serde_json::Value> {
    let mut v = serde_json::to_value(r)?;
    if let Some(o) = v.as_object_mut() {
        o.remove("timing");
        o.remove("pids");
        if let Some(c) = o.get_mut("config").and_then(|c| c.as_object_mut()) {
            c.remove("out_dir");
            c.remove("gif");
            c.remove("result_only");
            // How long processes poll before they block changes timing only.
            c.remove("spin_us");
            // Nor does what carries the messages.
            c.remove("transport");
            c.remove("listen");
            c.remove("remote_robots");
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::config::{CommModel, MapEncoding, PolicyKind, RunMode, Schedule, WakeMode};
    use shared::msg::StepEnd;

    const MAP: &str = "gen:house:seed=5:size=120x120";

    fn run_both(cfg: &RunConfig) -> (EpisodeOutputs, EpisodeOutputs) {
        let ev = RunConfig {
            wake: WakeMode::Event,
            ..cfg.clone()
        };
        let et = RunConfig {
            wake: WakeMode::EveryTick,
            ..cfg.clone()
        };
        (
            run_in_process(&ev).expect("event run").0,
            run_in_process(&et).expect("every-tick run").0,
        )
    }

    fn same(a: &EpisodeOutputs, b: &EpisodeOutputs, what: &str) {
        assert_eq!(a.trails, b.trails, "{what}: trajectories differ");
        let strip = |r: &EpisodeResult| {
            let mut v = comparable(r).expect("serialises");
            let o = v.as_object_mut().expect("object");
            o.remove("wake_phases");
            o["config"].as_object_mut().expect("config").remove("wake");
            v
        };
        assert_eq!(strip(&a.result), strip(&b.result), "{what}: results differ");
    }

    /// See: issue 13. The layered model's rules, checked per message rather than through a
    /// total that happens to compare one way on one map: no map message to a peer beyond the
    /// map radius, no position message beyond the position radius, and the byte counters
    /// are exactly the header plus payload of the messages sent.
    #[test]
    fn every_message_respects_its_radius_and_every_byte_is_counted() {
        use shared::msg::PeerKind;
        let cases = [
            (CommModel::Lc, MapEncoding::Full, 20.0, 60.0),
            (CommModel::Lc, MapEncoding::Delta, 12.0, 40.0),
            (CommModel::Cc, MapEncoding::Full, 20.0, 60.0),
            (CommModel::Cc, MapEncoding::Delta, 20.0, 30.0),
        ];
        for (comm, coding, d1, d2) in cases {
            let cfg = RunConfig {
                map: MAP.into(),
                comm,
                map_encoding: coding,
                d1,
                d2,
                // Every robot is woken every tick, so each one's cell is current when a
                // message is logged.
                wake: WakeMode::EveryTick,
                seed: 4,
                ..RunConfig::default()
            };
            let what = format!("{comm:?}/{coding:?} d1 {d1} d2 {d2}");
            let (out, lb) = run_in_process(&cfg).expect("runs");
            let r = &out.result;
            let map_msgs: Vec<_> = lb
                .sent
                .iter()
                .filter(|m| m.kind == PeerKind::Map as u32)
                .collect();
            let pos_msgs: Vec<_> = lb
                .sent
                .iter()
                .filter(|m| m.kind == PeerKind::Position as u32)
                .collect();
            assert_eq!(
                map_msgs.len() + pos_msgs.len(),
                lb.sent.len(),
                "{what}: unknown kind"
            );
            assert!(
                !map_msgs.is_empty(),
                "{what}: no map message, the test sees nothing"
            );
            let map_r = cfg.map_radius().expect("a map radius");
            for m in &map_msgs {
                let d = m.from_cell.dist(m.to_cell);
                assert!(
                    d <= map_r,
                    "{what}: map message at distance {d} > {map_r}: {m:?}"
                );
            }
            for m in &pos_msgs {
                let d = m.from_cell.dist(m.to_cell);
                let r = cfg
                    .position_radius()
                    .expect("positions are sent only under LC");
                assert!(
                    d <= r,
                    "{what}: position message at distance {d} > {r}: {m:?}"
                );
            }
            let sum = |msgs: &[&SentMessage]| msgs.iter().map(|m| m.bytes).sum::<u64>();
            assert_eq!(r.bytes_map, sum(&map_msgs), "{what}: map bytes");
            assert_eq!(r.bytes_position, sum(&pos_msgs), "{what}: position bytes");
            assert_eq!(
                r.bytes_total,
                r.bytes_map + r.bytes_position,
                "{what}: total"
            );
            assert_eq!(
                r.messages_map,
                map_msgs.len() as u64,
                "{what}: map messages"
            );
            assert_eq!(
                r.messages_position,
                pos_msgs.len() as u64,
                "{what}: position messages"
            );
            if comm == CommModel::Lc {
                assert!(
                    pos_msgs.iter().any(|m| m.from_cell.dist(m.to_cell) > map_r),
                    "{what}: no position-only message between D1 and D2: the layer is untested"
                );
            }
        }
    }

    /// Runs in process so that it can read every agent's belief map (the oracle-equivalence
    /// test shows the in-process run equals the real processes).
    #[test]
    fn merged_maps_never_contain_cells_that_no_robot_sensed() {
        use shared::grid::Belief;
        for (comm, coding) in [
            (CommModel::Cc, MapEncoding::Full),
            (CommModel::Cc, MapEncoding::Delta),
            (CommModel::Lc, MapEncoding::Delta),
        ] {
            let cfg = RunConfig {
                map: "gen:office:seed=3:size=120x120".into(),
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

    #[test]
    fn event_wake_ups_equal_every_tick_lockstep_across_configurations() {
        let base = RunConfig {
            map: MAP.into(),
            max_ticks: 3000,
            ..RunConfig::default()
        };
        let cases = [
            (
                "nf-sector cc full",
                RunConfig {
                    policy: PolicyKind::NfSector,
                    comm: CommModel::Cc,
                    ..base.clone()
                },
            ),
            (
                "nf nc",
                RunConfig {
                    comm: CommModel::Nc,
                    ..base.clone()
                },
            ),
            (
                "utility lc delta period 1",
                RunConfig {
                    policy: PolicyKind::Utility,
                    map_encoding: MapEncoding::Delta,
                    comm_period: 1,
                    ..base.clone()
                },
            ),
            (
                "rf rounds",
                RunConfig {
                    policy: PolicyKind::Rf,
                    schedule: Schedule::Rounds,
                    seed: 3,
                    ..base.clone()
                },
            ),
            (
                "nf rounds cc",
                RunConfig {
                    schedule: Schedule::Rounds,
                    comm: CommModel::Cc,
                    ..base.clone()
                },
            ),
            (
                "nf noise",
                RunConfig {
                    sensor: shared::sensor::SensorConfig {
                        noise_std: 1.5,
                        ..Default::default()
                    },
                    ..base.clone()
                },
            ),
            (
                "nf los dropout 5 robots",
                RunConfig {
                    los: true,
                    dropout: 0.3,
                    robots: 5,
                    ..base.clone()
                },
            ),
        ];
        for (what, cfg) in cases {
            let (a, b) = run_both(&cfg);
            same(&a, &b, what);
            assert!(a.result.wake_phases <= b.result.wake_phases, "{what}");
        }
    }

    #[test]
    fn a_learned_policy_is_deterministic_and_wake_mode_independent() {
        let ckpt = crate::checkpoint::shipped(PolicyKind::Maddpg).expect("path");
        let cfg = RunConfig {
            map: MAP.into(),
            policy: PolicyKind::Maddpg,
            schedule: Schedule::Rounds,
            checkpoint: Some(ckpt),
            ..RunConfig::default()
        };
        let (a, b) = run_both(&cfg);
        same(&a, &b, "maddpg rounds");
        let (c, _) = run_in_process(&cfg).expect("again");
        same(&a, &c, "maddpg twice");
    }

    #[test]
    fn a_training_episode_ends_on_the_terminal_record_without_an_extra_round() {
        let ckpt = crate::checkpoint::shipped(PolicyKind::Maddpg).expect("path");
        let cfg = RunConfig {
            map: MAP.into(),
            policy: PolicyKind::Maddpg,
            schedule: Schedule::Rounds,
            mode: RunMode::Explore,
            checkpoint: Some(ckpt),
            ..RunConfig::default()
        };
        // Explore mode records nothing; Train mode (weights from the checkpoint) records one
        // segment per decision plus a final one.
        let map = shared::map::load(&cfg.map).expect("map");
        let world = World::new(
            map,
            RunConfig {
                mode: RunMode::Train,
                epsilon: 0.0,
                ..cfg.clone()
            },
        )
        .expect("world");
        let mut lb = Loopback::new(&cfg).expect("agents");
        let out = world.run(&mut lb).expect("runs");
        assert!(out.result.reached_95);
        for steps in &lb.traj {
            let last = steps.last().expect("segments");
            assert_eq!(
                last.done,
                StepEnd::Terminal,
                "the final segment is terminal"
            );
            assert_eq!(last.step.action, u8::MAX);
            assert!(
                steps[..steps.len() - 1]
                    .iter()
                    .all(|s| s.done == StepEnd::Ongoing)
            );
            // One decision per round played, plus the final observation.
            assert_eq!(steps.len() as u32, last.round + 1);
            assert_eq!(last.round, out.result.decisions as u32 / cfg.robots);
        }
    }
}
