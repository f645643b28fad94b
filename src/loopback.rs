//! An in-process transport: the world and every agent in one thread, messages passed as
//! plain vectors. It runs exactly the same world and agent code as the multi-process
//! system, without IPC, which makes it the baseline of `dme bench sim` and a fast oracle in
//! tests (a multi-process run must give the same result).

use robot_agent::agent::{Agent, PeerMsg, classic_policy};
use shared::config::RunConfig;
use shared::metrics::EpisodeResult;
use shared::msg::WakeView;
use sim_server::world::{Answer, EpisodeOutputs, Reply, Transport, Wake, World};

/// Every agent of a team, driven directly.
pub struct Loopback {
    agents: Vec<Agent>,
    inboxes: Vec<Vec<PeerMsg>>,
    out: Vec<PeerMsg>,
}

impl Loopback {
    /// Agents for every robot of `cfg`, with the classic policy `cfg.policy`.
    pub fn new(cfg: &RunConfig) -> anyhow::Result<Self> {
        let n = cfg.robots as usize;
        let mut agents = Vec::with_capacity(n);
        for i in 0..n {
            let policy = classic_policy(cfg.policy).ok_or_else(|| {
                anyhow::anyhow!("policy {} is not a classic policy", cfg.policy.name())
            })?;
            agents.push(Agent::new(i, cfg.clone(), policy));
        }
        Ok(Self {
            agents,
            inboxes: vec![Vec::new(); n],
            out: Vec::new(),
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
pub fn comparable(r: &EpisodeResult) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("timing");
        o.remove("pids");
        if let Some(c) = o.get_mut("config").and_then(|c| c.as_object_mut()) {
            c.remove("out_dir");
            c.remove("gif");
            c.remove("result_only");
        }
    }
    v
}
