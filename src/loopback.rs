//! An in-process transport: the world and every agent in one thread, messages passed as
//! plain vectors. It runs exactly the same world and agent code as the multi-process
//! system, without IPC, which makes it the baseline of `dme bench sim` and a fast oracle in
//! tests (a multi-process run must give the same result).

use robot_agent::agent::{Agent, PeerMsg, TrajStep};
use shared::config::RunConfig;
use shared::metrics::EpisodeResult;
use shared::msg::WakeView;
use sim_server::world::{Answer, EpisodeOutputs, Reply, Transport, Wake, World};

/// Every agent of a team, driven directly.
pub struct Loopback {
    agents: Vec<Agent>,
    inboxes: Vec<Vec<PeerMsg>>,
    out: Vec<PeerMsg>,
    /// Trajectory segments the agents produced, by robot (training episodes).
    pub traj: Vec<Vec<TrajStep>>,
}

impl Loopback {
    /// Agents for every robot of `cfg`, with the policy a robot process would build (a
    /// learned one is loaded from `cfg.checkpoint`).
    pub fn new(cfg: &RunConfig) -> anyhow::Result<Self> {
        let n = cfg.robots as usize;
        let mut agents = Vec::with_capacity(n);
        for i in 0..n {
            let policy = robot_agent::make_policy(cfg, "loopback")?;
            agents.push(Agent::new(i, cfg.clone(), policy));
        }
        Ok(Self {
            agents,
            inboxes: vec![Vec::new(); n],
            out: Vec::new(),
            traj: vec![Vec::new(); n],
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
    ) -> anyhow::Result<()> {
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
        for m in sent {
            if let Some(inbox) = self.inboxes.get_mut(m.header.to as usize) {
                inbox.push(m);
            }
        }
        Ok(())
    }
}

/// Runs one episode of `cfg` in-process; returns the outputs and the agents' final state.
pub fn run_in_process(cfg: &RunConfig) -> anyhow::Result<(EpisodeOutputs, Loopback)> {
    let map = shared::map::load(&cfg.map)?;
    let world = World::new(map, cfg.clone())?;
    let mut lb = Loopback::new(cfg)?;
    let out = world.run(&mut lb)?;
    Ok((out, lb))
}

/// The parts of a result that must not depend on the machine or the transport: everything
/// but timing, pids and the output directory.
pub fn comparable(r: &EpisodeResult) -> serde_json::Result<serde_json::Value> {
    let mut v = serde_json::to_value(r)?;
    if let Some(o) = v.as_object_mut() {
        o.remove("timing");
        o.remove("pids");
        if let Some(c) = o.get_mut("config").and_then(|c| c.as_object_mut()) {
            c.remove("out_dir");
            c.remove("gif");
            c.remove("result_only");
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::config::{CommModel, MapEncoding, PolicyKind, RunMode, Schedule, WakeMode};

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
            assert_eq!(last.done, 1, "the final segment is terminal");
            assert_eq!(last.step.action, u8::MAX);
            assert!(steps[..steps.len() - 1].iter().all(|s| s.done == 0));
            // One decision per round played, plus the final observation.
            assert_eq!(steps.len() as u32, last.round + 1);
            assert_eq!(last.round, out.result.decisions as u32 / cfg.robots);
        }
    }
}
