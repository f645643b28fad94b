//! The world server's share of an episode's Rerun recording (see the `viz` crate): the
//! ground truth once, then at every tick the true poses, the radio links and the team's
//! metrics; the trails every `map_every` ticks and at the end; each commitment's target and
//! path and each phase's messages as they arrive. It only reads the world's state.

use super::{Reply, World};
use shared::grid::Cell;
use shared::msg::{IntentHeader, IntentKind, LinkFlags};

impl World {
    /// Logs this episode to `rec` (the world server's part of the recording).
    pub fn record_to(&mut self, rec: viz::Recorder) {
        self.recorder = Some(rec);
    }

    /// The state before the first phase: the ground truth, then tick 0.
    pub(super) fn record_start(&mut self) {
        let Some(rec) = &mut self.recorder else {
            return;
        };
        rec.layout(self.robots.len());
        rec.tick(0);
        let truth = &self.map.truth;
        rec.truth(truth.width(), truth.height(), truth.cells());
        self.record_tick();
    }

    /// The state after a tick's moves and scans.
    pub(super) fn record_tick(&mut self) {
        let Some(rec) = &mut self.recorder else {
            return;
        };
        rec.tick(self.tick);
        rec.flush_columns_if_due();
        // Every `map_every` ticks: the trails.
        let due = rec.map_due(self.tick);
        for (i, r) in self.robots.iter().enumerate() {
            rec.pose(i, r.pose, r.alive);
            if due {
                rec.trail(i, &r.trail);
            }
        }
        let poses: Vec<Cell> = self.robots.iter().map(|r| r.pose).collect();
        let mut links = Vec::new();
        for i in 0..self.robots.len() {
            for j in i + 1..self.robots.len() {
                if !self.robots[i].alive || !self.robots[j].alive {
                    continue;
                }
                let flags = self.links[i]
                    .iter()
                    .find(|l| l.peer.index() == j)
                    .map_or(LinkFlags::NONE, |l| l.flags);
                links.push((i, j, flags));
            }
        }
        rec.links(&poses, &links);
        let distance: f64 = self.robots.iter().map(|r| r.distance).sum();
        let bytes: u64 = self
            .robots
            .iter()
            .map(|r| r.last.bytes_map + r.last.bytes_position)
            .sum();
        rec.metrics(self.coverage.team_fraction(), distance, bytes);
    }

    /// Robot `i`'s answer `reply`, which followed its answer `prev`: its commitment, and
    /// the messages it sent in the phase.
    pub(super) fn record_reply(&self, i: usize, prev: &IntentHeader, reply: &Reply) {
        let Some(rec) = &self.recorder else { return };
        let h = &reply.header;
        if IntentKind::from_u32(h.kind) != Some(IntentKind::Commit) {
            return;
        }
        let r = &self.robots[i];
        let path: Vec<Cell> = std::iter::once(r.pose)
            .chain(r.path.iter().copied())
            .collect();
        let target =
            (h.target_x >= 0 && h.target_y >= 0).then(|| Cell::new(h.target_x, h.target_y));
        let retargeted = (h.target_x, h.target_y) != (prev.target_x, prev.target_y);
        if h.flags.contains(shared::msg::IntentFlags::DECIDED) || retargeted {
            rec.commitment(i, target, &path);
        }
        if h.sent_mask != 0 {
            let to: Vec<usize> = (0..self.robots.len())
                .filter(|&j| h.sent_mask & (1 << j) != 0)
                .collect();
            let maps = h.msgs_map.saturating_sub(prev.msgs_map);
            let positions = h.msgs_position.saturating_sub(prev.msgs_position);
            let bytes = (h.bytes_map + h.bytes_position)
                .saturating_sub(prev.bytes_map + prev.bytes_position);
            rec.message(i, &to, maps, positions, bytes);
        }
    }

    /// The last trails, then the recording closed; a logging error is reported on stderr
    /// (it never fails the episode).
    pub(super) fn record_end(&mut self) {
        let Some(rec) = self.recorder.take() else {
            return;
        };
        rec.tick(self.tick);
        for (i, r) in self.robots.iter().enumerate() {
            rec.trail(i, &r.trail);
        }
        if let Err(e) = rec.finish() {
            eprintln!("dme server: the episode's recording is incomplete: {e}");
        }
    }
}
