//! The robot process's share of an episode's Rerun recording (see the `viz` crate): its
//! belief map with its pose and frontier cells (the first wake-up of an episode, then at
//! most every `map_every` ticks, at wake-ups: the map only changes when the robot is woken),
//! and the sector probabilities of each decision of a learned policy. It only reads the
//! agent's state.

use crate::agent::Agent;
use shared::msg::{RobotId, WakeKind, WakeView};
use viz::{EpisodeRecording, Recorder, Role, VizConfig};

/// What a robot process logs, across the episodes of its run.
#[derive(Debug)]
pub struct AgentRecorder {
    cfg: VizConfig,
    run_id: String,
    robot: RobotId,
    rec: Option<Recorder>,
}

impl AgentRecorder {
    /// The recorder of robot `robot` in run `run_id`, if the run is recorded.
    pub fn for_run(run_id: &str, robot: RobotId) -> anyhow::Result<Option<Self>> {
        Ok(VizConfig::read(run_id)?.map(|cfg| Self {
            cfg,
            run_id: run_id.to_string(),
            robot,
            rec: None,
        }))
    }

    /// Logs what `agent` knows after the wake-up `view` at `tick`: opens the episode's
    /// recording at its start (if the world server logs it) and closes it at its end.
    pub fn after_wake(
        &mut self,
        agent: &Agent,
        tick: u64,
        view: &WakeView<'_>,
    ) -> anyhow::Result<()> {
        if view.start.is_some() {
            self.close();
            let episode = EpisodeRecording::read(&self.run_id)?;
            if let Some(episode) = episode.filter(|e| e.log) {
                let role = Role::Robot(self.robot.index());
                self.rec = Some(Recorder::open(&self.cfg, &episode, role)?);
            }
        }
        let Some(rec) = &mut self.rec else {
            return Ok(());
        };
        let i = self.robot.index();
        rec.tick(tick);
        let end = matches!(view.kind, WakeKind::End | WakeKind::Shutdown);
        if rec.map_due(tick) || end {
            let belief = agent.belief();
            rec.belief(
                i,
                belief.width(),
                belief.height(),
                belief.cells(),
                agent.pose(),
                agent.frontier_cells(),
            );
        }
        let decided = agent.last_decision().is_some_and(|d| d.tick == tick);
        if decided && let Some(probs) = agent.policy().sector_probabilities() {
            rec.sectors(i, &probs);
        }
        if end {
            self.close();
        }
        Ok(())
    }

    /// Closes the current recording, if any (a logging error is reported on stderr: it
    /// never fails the robot).
    fn close(&mut self) {
        if let Some(rec) = self.rec.take()
            && let Err(e) = rec.finish()
        {
            eprintln!(
                "dme robot {}: the episode's recording is incomplete: {e}",
                self.robot
            );
        }
    }
}

impl Drop for AgentRecorder {
    fn drop(&mut self) {
        self.close();
    }
}
