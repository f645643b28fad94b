//! The laser sensor model: a planar range finder simulated by ray casting on the ground truth.
//!
//! A [`Sensor`] is built once from a [`SensorConfig`]. It precomputes, for every beam
//! direction, the exact list of cells the beam passes through (an Amanatides-Woo grid
//! traversal from the centre of the robot's cell), so a scan is only table walks: no
//! trigonometry, no allocation in steady state. Per beam it also records at which of its cells
//! it steps one column or row further (so where it leaves the grid is a table lookup, for any
//! pose and grid) and which of its cells differ from those at the same position on the beam
//! before it (see [`Sensor::scan_changes`]).
//!
//! Conventions:
//! - Angles are in the mathematical convention: 0 points to `+x` (increasing column, right on
//!   screen) and angles grow counter-clockwise with `y` pointing up on screen, which is
//!   *decreasing* row. So `pi / 2` looks at the row above the robot. A beam at angle `a` moves
//!   by `(cos a, -sin a)` in `(column, row)` per unit length.
//! - A ray starts at the centre of the robot's cell. Each template holds every cell the ray
//!   passes through, in order, each once; consecutive cells share an edge (a ray through an
//!   exact cell corner takes the `x` step first), so rays never slip diagonally between two
//!   obstacles that touch at a corner.
//! - Range bound (exact): a template stops before the first cell whose *centre* is farther
//!   than `range` from the robot's centre, so every revealed cell `c` satisfies
//!   `c.dist_sq(pose) <= range * range`. In open space, with at least
//!   [`SensorConfig::dense_beams`]`(range)` beams over 360 degrees, the revealed set is then
//!   *exactly* the disc `{c : c.dist_sq(pose) <= range * range}` (clipped to the grid); this
//!   is checked exhaustively for every range up to 120 and for the default configuration.
//!   With fewer beams, cells near the rim can be missed (360 beams are exact up to range 65).
//! - A ray reveals its cells in order up to and including the first occupied one (revealed
//!   `Occupied`) and stops there; it also stops where it leaves the grid. The robot's own
//!   cell is always revealed `Free`.
//! - Field of view: with `fov_deg >= 360` the heading is ignored. Otherwise the sensor keeps
//!   templates for a full circle of beams at spacing `360 / n` degrees (`n =
//!   ceil(beams * 360 / fov_deg)`), and a scan uses the beams whose direction is within
//!   `fov_deg / 2` of the heading rounded to that spacing (`2 * floor(fov / 2 / spacing) + 1`
//!   beams, centred on the rounded heading).
//! - Noise (only when `noise_std > 0`; otherwise no randomness is consumed, so noise-free
//!   scans do not depend on the RNG): each beam, in beam order, draws one `N(0, noise_std)`
//!   sample `e`. A beam that hits an obstacle at true length `r` (the distance at which the
//!   ray enters the obstacle cell) measures `r' = clamp(r + e, 0, r)`; it reveals the cells it
//!   enters at a distance `<= r'` and reports the last of them `Occupied` (the true obstacle
//!   if `r' = r`, a false obstacle on a truly free cell if the reading is short). A beam that
//!   hits nothing measures `r' = clamp(range + e, 0, range)` and reveals the cells it enters
//!   at a distance `<= r'`, all `Free` (a short max-range reading only loses cells). No beam
//!   ever reveals anything behind the first truly occupied cell on it.
//! - A cell reached by several beams of one scan is reported once. The rule is "free wins": if
//!   any beam reports it `Free` it is reported `Free`, otherwise `Occupied`. A truly occupied
//!   cell is only ever reported `Occupied`, so without noise every report equals the truth.

use crate::grid::{Belief, Cell, Truth, TruthGrid};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::ops::Range;

mod blocks;
use blocks::BeamBlocks;
pub use blocks::{BLOCK_SHIFT, BlockNews};

/// Default sensor range in cells (the reference's 40).
pub const DEFAULT_RANGE: u32 = 40;

/// Default number of beams: one per degree. At the default range of 40 cells adjacent beams
/// are `2 * pi * 40 / 360 = 0.70` cells apart at full range; see [`SensorConfig::dense_beams`]
/// for other ranges.
pub const DEFAULT_BEAMS: u32 = 360;

/// Upper bound on the number of precomputed beam directions over the full circle, which caps
/// the memory of a very narrow, very dense field of view.
pub const MAX_TEMPLATE_BEAMS: u32 = 1 << 16;

/// Largest supported range in cells (offsets are stored as `i16`).
pub const MAX_RANGE: u32 = i16::MAX as u32 - 1;

/// Parameters of the simulated range finder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Maximum range in cells; a revealed cell's centre is at most this far from the robot's.
    pub range: u32,
    /// Number of beams spread over the field of view (at least 1).
    pub beams: u32,
    /// Field of view in degrees, centred on the heading; `360` (or more) ignores the heading.
    pub fov_deg: f64,
    /// Standard deviation of the Gaussian range noise, in cells; `0` disables noise.
    pub noise_std: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            range: DEFAULT_RANGE,
            beams: DEFAULT_BEAMS,
            fov_deg: 360.0,
            noise_std: 0.0,
        }
    }
}

impl SensorConfig {
    /// The smallest number of beams over a full circle for which adjacent beams are less than
    /// one cell apart at `range`: `floor(2 * pi * range) + 1`.
    pub fn dense_beams(range: u32) -> u32 {
        (TAU * f64::from(range)).floor() as u32 + 1
    }
}

/// Which beams of the full-circle template set one scan uses.
#[derive(Debug, Clone, Copy)]
enum Fov {
    /// All beams; the heading is ignored.
    Full,
    /// `2 * half + 1` beams centred on the heading.
    Partial { half: usize },
}

/// A precomputed ray-casting range finder. Build it once per configuration and reuse it: it
/// keeps scratch buffers sized to the last grid it scanned.
#[derive(Debug, Clone)]
pub struct Sensor {
    cfg: SensorConfig,
    fov: Fov,
    /// Template `k` is `ray_start[k]..ray_start[k + 1]` in the per-cell arrays.
    ray_start: Vec<u32>,
    /// Column offset of each template cell from the robot's cell.
    dx: Vec<i16>,
    /// Row offset of each template cell from the robot's cell.
    dy: Vec<i16>,
    /// Distance along the ray at which it enters each template cell, in cells.
    t_enter: Vec<f32>,
    /// Largest `|dx|` or `|dy|` of any template cell.
    reach: i32,
    /// Row-major index offsets of the template cells for a grid `lin_width` columns wide.
    lin: Vec<isize>,
    lin_width: Option<u32>,
    /// Per-cell scan stamp for deduplication within one scan.
    stamp: Vec<u32>,
    /// Per-cell position in the output of the current scan (noisy scans only).
    slot: Vec<u32>,
    epoch: u32,
    /// A scan buffer for [`Sensor::scan_changes`] with noise.
    scratch: Vec<(u32, Belief)>,
    /// Per template, what the scans need to know about it beyond its cells; listed twice
    /// over, so that any window of beams is one slice.
    rays: Vec<Ray>,
    /// The fresh cells of all templates (see [`Ray`]): their positions in their template.
    fresh_pos: Vec<u32>,
    /// The fresh cells' indices in the per-cell arrays.
    fresh_cell: Vec<u32>,
    /// The fresh cells' entries of `lin`, for a grid `lin_width` columns wide.
    fresh_lin: Vec<isize>,
    /// Per template, for each position `p` from 0 to its length, how many of its fresh
    /// cells lie before `p` (see [`Ray`]).
    fresh_below: Vec<u32>,
    /// Grid-exit positions of all templates (see [`Ray`]).
    exit: Vec<u32>,
    /// The blocks each template touches, for [`Sensor::scan_changes_skipping`] (shared by
    /// the process's sensors with the same templates).
    beam_blocks: std::sync::Arc<BeamBlocks>,
    /// The blocks that may hold news in the current skipping scan.
    window: Vec<u64>,
    /// Beams passed over by skipping scans so far (counted in test builds only: the count
    /// in the beam loop cost 6 % of the scans' instructions).
    #[cfg(test)]
    passed_over: u64,
}

/// What the scans use about one template beyond its cells.
///
/// Its *fresh* cells are those whose cell differs from the cell at the same position of the
/// template before it (`k - 1` modulo the number of templates), or that the template before
/// it does not reach. Its *exits* are, for `m = 0, 1, ...`, the position of its first cell
/// with `|dx| = m + 1` (the x exits), and the same with `|dy|` (the y exits): a pose `m`
/// cells from the grid's edge in the template's direction leaves the grid there.
#[derive(Debug, Clone, Copy, Default)]
struct Ray {
    /// Its first cell's index in the per-cell arrays.
    start: u32,
    /// Number of cells.
    len: u32,
    /// How many leading cells it shares with the template before it.
    shared: u32,
    /// Its fresh cells are entries `fresh_start..fresh_end` of the fresh arrays.
    fresh_start: u32,
    /// See `fresh_start`.
    fresh_end: u32,
    /// Its counts of fresh cells before each position are
    /// `fresh_below[below_start..=below_start + len]`.
    below_start: u32,
    /// Its x exits are `exit[exit_start..exit_start + x_exits]`, its y exits follow.
    exit_start: u32,
    /// Number of x exits: the largest `|dx|` of its cells.
    x_exits: u32,
    /// Number of y exits: the largest `|dy|` of its cells.
    y_exits: u32,
    /// Whether it moves towards smaller columns (`dx < 0`).
    x_neg: bool,
    /// Whether it moves towards smaller rows (`dy < 0`).
    y_neg: bool,
}

/// How many cells a pose has between itself and each edge of the grid.
#[derive(Debug, Clone, Copy)]
struct Margins {
    left: usize,
    right: usize,
    up: usize,
    down: usize,
}

impl Margins {
    /// The margins of `pose`, which must lie inside `truth`.
    fn of(truth: &TruthGrid, pose: Cell) -> Self {
        // A pose inside the grid has non-negative coordinates below the grid's size.
        let (x, y) = (pose.x as usize, pose.y as usize);
        Self {
            left: x,
            right: (truth.width() as usize).saturating_sub(x + 1),
            up: y,
            down: (truth.height() as usize).saturating_sub(y + 1),
        }
    }
}

impl Sensor {
    /// Builds the ray templates for `cfg`. Out-of-domain values are clamped rather than
    /// rejected: `beams` to at least 1, `range` to [`MAX_RANGE`], `fov_deg` to `(0, 360]`
    /// (non-positive or NaN means a single beam), a negative or NaN `noise_std` to 0.
    pub fn new(cfg: SensorConfig) -> Self {
        let mut cfg = cfg;
        cfg.beams = cfg.beams.max(1);
        cfg.range = cfg.range.min(MAX_RANGE);
        // `f64::max` maps NaN to the other operand; `clamp` would keep it.
        cfg.noise_std = cfg.noise_std.max(0.0);
        cfg.fov_deg = cfg.fov_deg.max(0.0).clamp(0.0, 360.0);

        let (n_full, fov) = if cfg.fov_deg >= 360.0 {
            (cfg.beams.min(MAX_TEMPLATE_BEAMS) as usize, Fov::Full)
        } else {
            let wanted = (f64::from(cfg.beams) * 360.0 / cfg.fov_deg.max(1e-9)).ceil();
            let n_full = wanted.clamp(1.0, f64::from(MAX_TEMPLATE_BEAMS)) as usize;
            let spacing = 360.0 / n_full as f64;
            // The small epsilon keeps a beam exactly on the FOV edge despite rounding.
            let half = ((cfg.fov_deg / 2.0) / spacing + 1e-9).floor() as usize;
            (
                n_full,
                Fov::Partial {
                    half: half.min((n_full - 1) / 2),
                },
            )
        };

        let mut sensor = Self {
            cfg,
            fov,
            ray_start: Vec::with_capacity(n_full + 1),
            dx: Vec::new(),
            dy: Vec::new(),
            t_enter: Vec::new(),
            reach: 0,
            lin: Vec::new(),
            lin_width: None,
            stamp: Vec::new(),
            slot: Vec::new(),
            epoch: 0,
            scratch: Vec::new(),
            rays: Vec::with_capacity(2 * n_full),
            fresh_pos: Vec::new(),
            fresh_cell: Vec::new(),
            fresh_lin: Vec::new(),
            fresh_below: Vec::new(),
            exit: Vec::new(),
            beam_blocks: std::sync::Arc::default(),
            window: Vec::new(),
            #[cfg(test)]
            passed_over: 0,
        };
        sensor.ray_start.push(0);
        for k in 0..n_full {
            let theta = TAU * k as f64 / n_full as f64;
            sensor.trace(theta);
            sensor.ray_start.push(sensor.dx.len() as u32);
        }
        sensor.reach = sensor
            .dx
            .iter()
            .chain(&sensor.dy)
            .map(|d| i32::from(*d).abs())
            .max()
            .unwrap_or(0);
        sensor.index_templates();
        if cfg.noise_std <= 0.0 {
            // Noisy scans cast every beam: they need no table.
            let key = blocks::TableKey {
                templates: n_full,
                range: cfg.range,
            };
            sensor.beam_blocks = BeamBlocks::shared(key, sensor.reach);
        }
        sensor
    }

    /// Fills `rays` and the fresh and exit arrays from the traced cells.
    fn index_templates(&mut self) {
        let n_full = self.n_templates();
        let span = |k: usize| self.ray_start[k] as usize..self.ray_start[k + 1] as usize;
        for k in 0..n_full {
            let cells = span(k);
            let before = span((k + n_full - 1) % n_full);
            let mut ray = Ray {
                start: cells.start as u32,
                len: cells.len() as u32,
                below_start: self.fresh_below.len() as u32,
                fresh_start: self.fresh_pos.len() as u32,
                exit_start: self.exit.len() as u32,
                ..Ray::default()
            };
            let mut y_exits = Vec::new();
            for (pos, i) in cells.clone().enumerate() {
                let j = before.start + pos;
                let same = j < before.end && (self.dx[i], self.dy[i]) == (self.dx[j], self.dy[j]);
                self.fresh_below
                    .push(self.fresh_pos.len() as u32 - ray.fresh_start);
                if !same {
                    self.fresh_pos.push(pos as u32);
                    self.fresh_cell.push(i as u32);
                } else if self.fresh_pos.len() as u32 == ray.fresh_start {
                    ray.shared += 1;
                }
                // Each cell is one step from the one before it (the origin for the first), so
                // `|dx|` and `|dy|` grow by one exactly at the cells listed.
                let (px, py) = if pos == 0 {
                    (0, 0)
                } else {
                    (self.dx[i - 1], self.dy[i - 1])
                };
                if self.dx[i] != px {
                    self.exit.push(pos as u32);
                    ray.x_exits += 1;
                    ray.x_neg = self.dx[i] < 0;
                }
                if self.dy[i] != py {
                    y_exits.push(pos as u32);
                    ray.y_exits += 1;
                    ray.y_neg = self.dy[i] < 0;
                }
            }
            self.exit.extend(y_exits);
            ray.fresh_end = self.fresh_pos.len() as u32;
            self.fresh_below.push(ray.fresh_end - ray.fresh_start);
            self.rays.push(ray);
        }
        self.rays.extend_from_within(..);
    }

    /// Appends the template of the ray at angle `theta` (Amanatides-Woo traversal from the
    /// centre of the origin cell).
    fn trace(&mut self, theta: f64) {
        let dir_x = theta.cos();
        let dir_y = -theta.sin();
        let range_sq = i64::from(self.cfg.range) * i64::from(self.cfg.range);
        let step_x = if dir_x >= 0.0 { 1 } else { -1 };
        let step_y = if dir_y >= 0.0 { 1 } else { -1 };
        let delta_x = if dir_x != 0.0 {
            1.0 / dir_x.abs()
        } else {
            f64::INFINITY
        };
        let delta_y = if dir_y != 0.0 {
            1.0 / dir_y.abs()
        } else {
            f64::INFINITY
        };
        // The ray starts at the cell centre, half a cell from the first boundary each way.
        let mut next_x = 0.5 * delta_x;
        let mut next_y = 0.5 * delta_y;
        let (mut x, mut y) = (0i32, 0i32);
        loop {
            let t = if next_x <= next_y {
                x += step_x;
                let t = next_x;
                next_x += delta_x;
                t
            } else {
                y += step_y;
                let t = next_y;
                next_y += delta_y;
                t
            };
            if i64::from(x) * i64::from(x) + i64::from(y) * i64::from(y) > range_sq {
                break;
            }
            // Offsets are bounded by MAX_RANGE, which fits an i16.
            self.dx.push(x as i16);
            self.dy.push(y as i16);
            self.t_enter.push(t as f32);
        }
    }

    /// The configuration after clamping.
    pub fn config(&self) -> &SensorConfig {
        &self.cfg
    }

    /// How many beams [`Sensor::scan_changes_skipping`] has passed over since the sensor was
    /// built (test builds only).
    #[cfg(test)]
    pub fn beams_passed_over(&self) -> u64 {
        self.passed_over
    }

    /// Number of precomputed beam directions over the full circle.
    pub fn n_templates(&self) -> usize {
        self.ray_start.len() - 1
    }

    /// The cells of template `k` as offsets from the robot's cell, in ray order.
    pub fn template(&self, k: usize) -> impl Iterator<Item = (i32, i32)> + '_ {
        let range = self.ray_start[k] as usize..self.ray_start[k + 1] as usize;
        range.map(|j| (i32::from(self.dx[j]), i32::from(self.dy[j])))
    }

    /// The direction (radians, see the module docs for the convention) of template `k`.
    pub fn template_angle(&self, k: usize) -> f64 {
        TAU * k as f64 / self.n_templates() as f64
    }

    /// Whether a scan is a function of the truth and the pose alone (noise-free, full field
    /// of view). Then a robot that scans again from a cell it has scanned from before learns
    /// nothing: [`Sensor::scan_changes`] finds every revealed cell known and reports nothing,
    /// so the scan can be skipped.
    pub fn repeats_exactly(&self) -> bool {
        self.cfg.noise_std <= 0.0 && matches!(self.fov, Fov::Full)
    }

    /// The templates a scan at `heading_rad` uses: `(first, count)`, wrapping around the
    /// full circle.
    pub fn beam_window(&self, heading_rad: f64) -> (usize, usize) {
        let n_full = self.n_templates();
        match self.fov {
            Fov::Full => (0, n_full),
            Fov::Partial { half } => {
                let spacing = TAU / n_full as f64;
                // NaN or infinite headings map to beam 0 (the cast saturates), deterministically.
                let centre = (heading_rad / spacing).round().rem_euclid(n_full as f64) as usize;
                let centre = centre % n_full;
                ((centre + n_full - half) % n_full, 2 * half + 1)
            }
        }
    }

    /// Sizes the scratch buffers to `truth` and starts a new deduplication epoch.
    fn prepare(&mut self, truth: &TruthGrid, noisy: bool) -> u32 {
        if self.lin_width != Some(truth.width()) {
            let width = truth.width() as isize;
            self.lin.clear();
            self.lin.extend(
                self.dx
                    .iter()
                    .zip(&self.dy)
                    .map(|(&dx, &dy)| isize::from(dy) * width + isize::from(dx)),
            );
            self.fresh_lin.clear();
            self.fresh_lin
                .extend(self.fresh_cell.iter().map(|&i| self.lin[i as usize]));
            self.lin_width = Some(truth.width());
        }
        if self.stamp.len() != truth.len() {
            // Old stamps are all below the next epoch, so resizing never fakes a visit.
            self.stamp.resize(truth.len(), 0);
        }
        if noisy && self.slot.len() != truth.len() {
            self.slot.resize(truth.len(), 0);
        }
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.fill(0);
            self.epoch = 1;
        }
        self.epoch
    }

    /// Scans `truth` from `pose` and appends every revealed cell exactly once to `out` as
    /// `(row-major index, observed state)`: first the robot's own cell (`Free`), then the
    /// cells of each beam in beam order. `heading_rad` matters only for a field of view below
    /// 360 degrees; `rng` is used only when `noise_std > 0`. See the module docs for the
    /// exact model. The pose must be a free cell inside the grid (checked in debug builds;
    /// a pose outside the grid reveals nothing in release builds).
    pub fn scan(
        &mut self,
        truth: &TruthGrid,
        pose: Cell,
        heading_rad: f64,
        rng: &mut impl Rng,
        out: &mut Vec<(u32, Belief)>,
    ) {
        debug_assert!(truth.contains(pose), "pose {pose} outside the grid");
        debug_assert!(
            truth.len() <= u32::MAX as usize,
            "grid too large for u32 indices"
        );
        if !truth.contains(pose) {
            return;
        }
        debug_assert!(
            truth[pose] == Truth::Free,
            "pose {pose} is inside an obstacle"
        );
        let noisy = self.cfg.noise_std > 0.0;
        let epoch = self.prepare(truth, noisy);
        let pose_idx = truth.index_of(pose);
        self.stamp[pose_idx] = epoch;
        if noisy {
            self.slot[pose_idx] = out.len() as u32;
        }
        out.push((pose_idx as u32, Belief::Free));

        let reach = self.reach;
        let inside = pose.x >= reach
            && pose.y >= reach
            && i64::from(pose.x) + i64::from(reach) < i64::from(truth.width())
            && i64::from(pose.y) + i64::from(reach) < i64::from(truth.height());
        let margins = Margins::of(truth, pose);
        let n_full = self.n_templates();
        let (first, count) = self.beam_window(heading_rad);
        for j in 0..count {
            let ray = (first + j) % n_full;
            let start = self.ray_start[ray] as usize;
            let mut end = self.ray_start[ray + 1] as usize;
            if !inside {
                end = start + self.in_grid_len(&self.rays[ray], &margins);
            }
            if noisy {
                self.cast_noisy(truth, pose_idx, start..end, rng, out);
            } else {
                self.cast(truth, pose_idx, start..end, out);
            }
        }
    }

    /// How many leading cells of template `ray` lie inside the grid, for a pose with these
    /// margins. A ray moves monotonically in `x` and in `y`, so they form a prefix, which
    /// ends at the first cell that steps one further than the margin on either axis.
    fn in_grid_len(&self, ray: &Ray, margins: &Margins) -> usize {
        let len = ray.len as usize;
        let start = ray.exit_start as usize;
        let x_margin = if ray.x_neg {
            margins.left
        } else {
            margins.right
        };
        let y_margin = if ray.y_neg { margins.up } else { margins.down };
        let x_end = if x_margin < ray.x_exits as usize {
            self.exit.get(start + x_margin).map_or(len, |&p| p as usize)
        } else {
            len
        };
        let y_end = if y_margin < ray.y_exits as usize {
            let y_start = start + ray.x_exits as usize;
            self.exit
                .get(y_start + y_margin)
                .map_or(len, |&p| p as usize)
        } else {
            len
        };
        x_end.min(y_end)
    }

    /// Scans `truth` from `pose` like [`Sensor::scan`] and keeps only what is news to
    /// `known` (a map of what earlier scans of the same robot reported): every revealed cell
    /// whose report differs from `known` is written into `known` and appended to `out`, in
    /// the order [`Sensor::scan`] would report it. With noise this is [`Sensor::scan`]
    /// followed by the comparison. Without noise a report always equals the truth, which
    /// allows two shortcuts: no deduplication (a cell seen again compares equal), and a beam
    /// skips the cells the beam before it has just walked. The cell at position `p` of a
    /// template (counting from 0) is always `p + 1` steps from the robot (`|dx| + |dy| =
    /// p + 1`), so a cell two consecutive templates share sits at the same position in both.
    /// If the beam before stopped at position `s` (its obstacle, or its first cell outside
    /// the grid, or its end), its cells before `s` are free and now known; so before `s` this
    /// beam only visits its cells that differ from the beam before at the same position
    /// (precomputed per template), and from `s` on it walks every cell. If its first `s + 1`
    /// cells are the previous beam's, it stops at `s` too, without visiting anything.
    pub fn scan_changes(
        &mut self,
        truth: &TruthGrid,
        pose: Cell,
        heading_rad: f64,
        rng: &mut impl Rng,
        known: &mut [Belief],
        out: &mut Vec<(u32, Belief)>,
    ) {
        self.scan_changes_skipping(truth, pose, heading_rad, rng, known, out, None);
    }

    /// [`Sensor::scan_changes`] that, given `news`, passes over every beam whose cells all
    /// lie in blocks without news (see [`BlockNews`]). The caller promises that such a block
    /// holds no cell a scan could reveal that differs from `known` (as `crate::scan_skip`
    /// counts them); then the result equals [`Sensor::scan_changes`]'s. Without `news`, with
    /// noise, or when the sensor's reach makes the per-beam block sets too large, every beam
    /// is cast.
    #[allow(clippy::too_many_arguments)]
    pub fn scan_changes_skipping(
        &mut self,
        truth: &TruthGrid,
        pose: Cell,
        heading_rad: f64,
        rng: &mut impl Rng,
        known: &mut [Belief],
        out: &mut Vec<(u32, Belief)>,
        news: Option<BlockNews<'_>>,
    ) {
        debug_assert_eq!(known.len(), truth.len(), "known map of another size");
        if self.cfg.noise_std > 0.0 || known.len() != truth.len() {
            let mut scan = std::mem::take(&mut self.scratch);
            scan.clear();
            self.scan(truth, pose, heading_rad, rng, &mut scan);
            for &(idx, b) in &scan {
                if let Some(k) = known.get_mut(idx as usize)
                    && *k != b
                {
                    *k = b;
                    out.push((idx, b));
                }
            }
            self.scratch = scan;
            return;
        }
        if !truth.contains(pose) {
            return;
        }
        debug_assert!(
            truth[pose] == Truth::Free,
            "pose {pose} is inside an obstacle"
        );
        self.prepare(truth, false);
        let pose_idx = truth.index_of(pose);
        if known[pose_idx] != Belief::Free {
            known[pose_idx] = Belief::Free;
            out.push((pose_idx as u32, Belief::Free));
        }
        let reach = self.reach;
        let inside = pose.x >= reach
            && pose.y >= reach
            && i64::from(pose.x) + i64::from(reach) < i64::from(truth.width())
            && i64::from(pose.y) + i64::from(reach) < i64::from(truth.height());
        let margins = Margins::of(truth, pose);
        let (first, count) = self.beam_window(heading_rad);
        let n_full = self.n_templates();
        // With `news`: the templates' block sets for this pose, and the blocks around the
        // robot that may hold news.
        let mut window = std::mem::take(&mut self.window);
        let (rays, exit) = (&self.rays, &self.exit);
        let steps = |k: usize| {
            let ray: &Ray = &rays[k];
            let x = ray.exit_start as usize..(ray.exit_start + ray.x_exits) as usize;
            let y = x.end..x.end + ray.y_exits as usize;
            blocks::Steps {
                len: ray.len,
                x_exits: &exit[x],
                y_exits: &exit[y],
                x_neg: ray.x_neg,
                y_neg: ray.y_neg,
            }
        };
        let side = 1usize << BLOCK_SHIFT;
        let sets = news
            .filter(|news| {
                news.blocks_w == (truth.width() as usize).div_ceil(side)
                    && news.counts.len() == news.blocks_w * (truth.height() as usize).div_ceil(side)
            })
            .and_then(|news| {
                let sets = self.beam_blocks.sets(pose, steps)?;
                self.beam_blocks.window(pose, news, &mut window);
                Some(sets)
            });
        let cells = truth.cells();
        let mut visit = |idx: usize| {
            let state = cells[idx];
            let b = Belief::from(state);
            if known[idx] != b {
                known[idx] = b;
                out.push((idx as u32, b));
            }
            state == Truth::Occupied
        };
        // Where the previous beam stopped: the position of the obstacle that stopped it, or
        // how many of its cells lie inside the grid. Its cells before that are free and, as
        // it has just walked them, known.
        let mut previous: Option<usize> = None;
        #[cfg(test)]
        let mut passed_over = 0;
        let (rays, lin) = (&self.rays[..], &self.lin[..]);
        let (fresh_pos, fresh_lin) = (&self.fresh_pos[..], &self.fresh_lin[..]);
        let fresh_below = &self.fresh_below[..];
        for (j, ray) in rays[first..first + count].iter().enumerate() {
            if let Some(sets) = &sets {
                let k = first + j;
                let k = if k >= n_full { k - n_full } else { k };
                if !sets.meets(k, &window) {
                    // Every cell this beam could visit is known: nothing to report. Where it
                    // stops is not known either, so the next beam walks all its cells.
                    previous = None;
                    #[cfg(test)]
                    {
                        passed_over += 1;
                    }
                    continue;
                }
            }
            let stop = match previous {
                // The previous beam stopped at a cell the two share (an obstacle, or the
                // first cell outside the grid): so does this one, after the same free cells.
                Some(stopped) if stopped < ray.shared as usize => stopped,
                _ => 'walk: {
                    let lim = if inside {
                        ray.len as usize
                    } else {
                        self.in_grid_len(ray, &margins)
                    };
                    // Before where the previous beam stopped, only the fresh cells can be
                    // news: the others are the previous beam's, free and known.
                    let bound = previous.unwrap_or(0).min(lim);
                    let first_fresh = ray.fresh_start as usize;
                    let n_fresh = fresh_below[ray.below_start as usize + bound] as usize;
                    let fresh = first_fresh..first_fresh + n_fresh;
                    for (i, &offset) in fresh_lin[fresh].iter().enumerate() {
                        if visit(pose_idx.wrapping_add_signed(offset)) {
                            break 'walk fresh_pos[first_fresh + i] as usize;
                        }
                    }
                    let start = ray.start as usize;
                    for (pos, &offset) in lin[start..start + lim].iter().enumerate().skip(bound) {
                        if visit(pose_idx.wrapping_add_signed(offset)) {
                            break 'walk pos;
                        }
                    }
                    lim
                }
            };
            previous = Some(stop);
        }
        self.window = window;
        #[cfg(test)]
        {
            self.passed_over += passed_over;
        }
    }

    /// Casts one noise-free beam over the in-grid template cells `start..end`.
    fn cast(
        &mut self,
        truth: &TruthGrid,
        pose_idx: usize,
        span: Range<usize>,
        out: &mut Vec<(u32, Belief)>,
    ) {
        let epoch = self.epoch;
        let cells = truth.cells();
        for &offset in &self.lin[span] {
            let idx = pose_idx.wrapping_add_signed(offset);
            let state = cells[idx];
            if self.stamp[idx] != epoch {
                self.stamp[idx] = epoch;
                out.push((idx as u32, Belief::from(state)));
            }
            if state == Truth::Occupied {
                break;
            }
        }
    }

    /// Casts one noisy beam over the in-grid template cells `start..end`.
    fn cast_noisy(
        &mut self,
        truth: &TruthGrid,
        pose_idx: usize,
        span: Range<usize>,
        rng: &mut impl Rng,
        out: &mut Vec<(u32, Belief)>,
    ) {
        let (start, end) = (span.start, span.end);
        let epoch = self.epoch;
        let cells = truth.cells();
        let hit = self.lin[start..end]
            .iter()
            .position(|&offset| cells[pose_idx.wrapping_add_signed(offset)] == Truth::Occupied)
            .map(|k| start + k);
        let noise: f64 = rng.sample::<f64, _>(StandardNormal) * self.cfg.noise_std;
        let (true_length, stop) = match hit {
            Some(k) => (f64::from(self.t_enter[k]), k + 1),
            None => (f64::from(self.cfg.range), end),
        };
        let measured = (true_length + noise).clamp(0.0, true_length);
        let revealed = self.t_enter[start..stop]
            .iter()
            .take_while(|&&t| f64::from(t) <= measured)
            .count();
        for k in start..start + revealed {
            let idx = pose_idx.wrapping_add_signed(self.lin[k]);
            let last_of_hit = hit.is_some() && k + 1 == start + revealed;
            let state = if last_of_hit {
                Belief::Occupied
            } else {
                Belief::Free
            };
            if self.stamp[idx] != epoch {
                self.stamp[idx] = epoch;
                self.slot[idx] = out.len() as u32;
                out.push((idx as u32, state));
            } else if state == Belief::Free {
                // Free wins over a (false) obstacle reported by another beam.
                out[self.slot[idx] as usize].1 = Belief::Free;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::collections::{HashMap, HashSet};

    fn open(width: u32, height: u32) -> TruthGrid {
        Grid::new(width, height, Truth::Free)
    }

    fn scan_once(sensor: &mut Sensor, truth: &TruthGrid, pose: Cell) -> Vec<(u32, Belief)> {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut out = Vec::new();
        sensor.scan(truth, pose, 0.0, &mut rng, &mut out);
        out
    }

    fn revealed_cells(truth: &TruthGrid, scan: &[(u32, Belief)]) -> HashSet<Cell> {
        scan.iter()
            .map(|&(i, _)| truth.cell_of(i as usize))
            .collect()
    }

    /// True if the segment from the origin cell's centre along `(dir_x, dir_y)` for `t` in
    /// `[0, t_max]` meets the square of the cell at offset `(x, y)` (slab test).
    fn ray_meets_cell(dir_x: f64, dir_y: f64, t_max: f64, x: i32, y: i32) -> bool {
        let mut lo = 0.0f64;
        let mut hi = t_max;
        for (d, c) in [(dir_x, f64::from(x)), (dir_y, f64::from(y))] {
            let (a, b) = (c - 0.5, c + 0.5);
            if d.abs() < 1e-12 {
                if !(a - 1e-9..=b + 1e-9).contains(&0.0) {
                    return false;
                }
            } else {
                let (t0, t1) = ((a / d).min(b / d), (a / d).max(b / d));
                lo = lo.max(t0);
                hi = hi.min(t1);
            }
        }
        lo <= hi + 1e-9
    }

    #[test]
    fn templates_are_edge_connected_distinct_and_on_the_geometric_ray() {
        let sensor = Sensor::new(SensorConfig::default());
        assert_eq!(sensor.n_templates(), 360);
        for k in 0..sensor.n_templates() {
            let theta = sensor.template_angle(k);
            let (dir_x, dir_y) = (theta.cos(), -theta.sin());
            let cells: Vec<(i32, i32)> = sensor.template(k).collect();
            assert!(!cells.is_empty());
            let mut prev = (0, 0);
            let mut seen = HashSet::new();
            for &(x, y) in &cells {
                assert_eq!(
                    (x - prev.0).abs() + (y - prev.1).abs(),
                    1,
                    "ray {k} has a gap"
                );
                assert!(seen.insert((x, y)), "ray {k} repeats a cell");
                assert!(
                    ray_meets_cell(dir_x, dir_y, 41.0, x, y),
                    "ray {k} off the line"
                );
                assert!(x * x + y * y <= 40 * 40);
                prev = (x, y);
            }
        }
    }

    #[test]
    fn raycast_stops_at_first_occupied_cell() {
        let mut truth = open(21, 21);
        for y in 0..21 {
            truth.set(Cell::new(14, y), Truth::Occupied);
        }
        let mut sensor = Sensor::new(SensorConfig::default());
        let scan = scan_once(&mut sensor, &truth, Cell::new(10, 10));
        let states: HashMap<Cell, Belief> = scan
            .iter()
            .map(|&(i, b)| (truth.cell_of(i as usize), b))
            .collect();
        assert_eq!(states[&Cell::new(14, 10)], Belief::Occupied);
        assert_eq!(states[&Cell::new(13, 10)], Belief::Free);
        assert!(states.keys().all(|c| c.x <= 14), "a ray passed the wall");
        for (c, b) in &states {
            assert_eq!(
                *b,
                Belief::from(truth[*c]),
                "noise-free report differs at {c}"
            );
        }
    }

    #[test]
    fn own_cell_is_revealed_free_first_and_every_cell_once() {
        let truth = open(30, 30);
        let mut sensor = Sensor::new(SensorConfig::default());
        let pose = Cell::new(3, 4);
        let scan = scan_once(&mut sensor, &truth, pose);
        assert_eq!(scan[0], (truth.index_of(pose) as u32, Belief::Free));
        let unique: HashSet<u32> = scan.iter().map(|&(i, _)| i).collect();
        assert_eq!(unique.len(), scan.len());
    }

    /// The cells of `truth` within `range` of `pose` (centre distance).
    fn disc(truth: &TruthGrid, pose: Cell, range: u32) -> HashSet<Cell> {
        let range_sq = i64::from(range) * i64::from(range);
        truth
            .iter()
            .map(|(c, _)| c)
            .filter(|c| c.dist_sq(pose) <= range_sq)
            .collect()
    }

    #[test]
    fn open_space_scan_is_exactly_the_disc_for_dense_beams() {
        for range in 0u32..=120 {
            let cfg = SensorConfig {
                range,
                beams: SensorConfig::dense_beams(range),
                ..SensorConfig::default()
            };
            let mut sensor = Sensor::new(cfg);
            let size = 2 * range + 3;
            let truth = open(size, size);
            let pose = Cell::new(range as i32 + 1, range as i32 + 1);
            let seen = revealed_cells(&truth, &scan_once(&mut sensor, &truth, pose));
            assert_eq!(seen, disc(&truth, pose, range), "range {range}");
        }
    }

    #[test]
    fn default_sensor_sees_the_full_radius_40_disc() {
        let mut sensor = Sensor::new(SensorConfig::default());
        let truth = open(101, 101);
        let pose = Cell::new(50, 50);
        let seen = revealed_cells(&truth, &scan_once(&mut sensor, &truth, pose));
        assert_eq!(seen.len(), 5025);
        assert_eq!(seen, disc(&truth, pose, 40));
    }

    #[test]
    fn zero_range_reveals_only_the_own_cell() {
        let truth = open(5, 5);
        let cfg = SensorConfig {
            range: 0,
            ..SensorConfig::default()
        };
        let scan = scan_once(&mut Sensor::new(cfg), &truth, Cell::new(2, 2));
        assert_eq!(scan, vec![(12, Belief::Free)]);
    }

    #[test]
    fn only_a_noise_free_full_circle_repeats_exactly() {
        let base = SensorConfig::default();
        assert!(Sensor::new(base).repeats_exactly());
        for cfg in [
            SensorConfig {
                noise_std: 0.5,
                ..base
            },
            SensorConfig {
                fov_deg: 270.0,
                ..base
            },
        ] {
            assert!(!Sensor::new(cfg).repeats_exactly(), "{cfg:?}");
        }
    }

    #[test]
    fn narrow_fov_looks_along_the_heading() {
        let truth = open(81, 81);
        let cfg = SensorConfig {
            fov_deg: 90.0,
            beams: 90,
            ..SensorConfig::default()
        };
        let mut sensor = Sensor::new(cfg);
        let pose = Cell::new(40, 40);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        // Heading pi/2 looks up the screen (towards smaller rows).
        let mut out = Vec::new();
        sensor.scan(
            &truth,
            pose,
            std::f64::consts::FRAC_PI_2,
            &mut rng,
            &mut out,
        );
        let seen = revealed_cells(&truth, &out);
        assert!(seen.contains(&Cell::new(40, 5)));
        assert!(!seen.contains(&Cell::new(40, 75)));
        assert!(!seen.contains(&Cell::new(75, 40)));
        for c in &seen {
            let (dx, up) = (f64::from(c.x - pose.x), f64::from(pose.y - c.y));
            if *c != pose {
                // Every revealed cell lies within the 90-degree wedge, up to a cell's width.
                assert!(up + 1.0 >= dx.abs(), "{c} outside the field of view");
            }
        }
        assert_eq!(sensor.beam_window(std::f64::consts::FRAC_PI_2).1, 91);
    }

    #[test]
    fn scan_near_border_matches_the_same_scan_in_a_larger_grid() {
        // The in-grid fast path and the clipping by the grid-exit tables must agree.
        let mut small = open(50, 50);
        let mut large = open(150, 150);
        for i in 0..50 {
            let wall = Cell::new(i, (i * 7) % 50);
            small.set(wall, Truth::Occupied);
            large.set(wall.offset(50, 50), Truth::Occupied);
        }
        let mut sensor = Sensor::new(SensorConfig::default());
        let pose = Cell::new(2, 3);
        let in_small = scan_once(&mut sensor, &small, pose);
        let in_large = scan_once(&mut sensor, &large, pose.offset(50, 50));
        let map_small: HashSet<(Cell, Belief)> = in_small
            .iter()
            .map(|&(i, b)| (small.cell_of(i as usize), b))
            .collect();
        let map_large: HashSet<(Cell, Belief)> = in_large
            .iter()
            .map(|&(i, b)| (large.cell_of(i as usize).offset(-50, -50), b))
            .filter(|(c, _)| small.contains(*c))
            .collect();
        assert_eq!(map_small, map_large);
    }

    #[test]
    fn noisy_scan_can_report_false_obstacles_but_never_sees_through_walls() {
        let mut truth = open(60, 60);
        for y in 0..60 {
            truth.set(Cell::new(45, y), Truth::Occupied);
        }
        let cfg = SensorConfig {
            noise_std: 3.0,
            ..SensorConfig::default()
        };
        let mut sensor = Sensor::new(cfg);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut out = Vec::new();
        sensor.scan(&truth, Cell::new(30, 30), 0.0, &mut rng, &mut out);
        let mut false_obstacles = 0;
        for &(i, b) in &out {
            let c = truth.cell_of(i as usize);
            assert!(c.x <= 45);
            if truth[c] == Truth::Occupied {
                assert_eq!(b, Belief::Occupied);
            } else if b == Belief::Occupied {
                false_obstacles += 1;
            }
        }
        assert!(false_obstacles > 0);
    }

    /// Random grid with obstacles at density `density` percent, plus a free pose.
    fn arb_world() -> impl Strategy<Value = (TruthGrid, Cell, u32)> {
        (5u32..40, 5u32..40, 0u32..40, 1u32..25).prop_flat_map(|(w, h, density, range)| {
            let n = (w * h) as usize;
            (
                proptest::collection::vec(0u32..100, n),
                0..w as i32,
                0..h as i32,
            )
                .prop_map(move |(rolls, x, y)| {
                    let cells = rolls
                        .iter()
                        .map(|&r| {
                            if r < density {
                                Truth::Occupied
                            } else {
                                Truth::Free
                            }
                        })
                        .collect();
                    let mut truth = Grid::from_vec(w, h, cells).expect("sized to w * h");
                    truth.set(Cell::new(x, y), Truth::Free);
                    (truth, Cell::new(x, y), range)
                })
        })
    }

    /// True if `c` is on some template of `sensor` with every cell before it free in truth.
    fn has_clear_ray(sensor: &Sensor, truth: &TruthGrid, pose: Cell, c: Cell) -> bool {
        (0..sensor.n_templates()).any(|k| {
            for (dx, dy) in sensor.template(k) {
                let cell = pose.offset(dx, dy);
                if cell == c {
                    return true;
                }
                if truth.get(cell) != Some(Truth::Free) {
                    return false;
                }
            }
            false
        })
    }

    /// The model of a noise-free scan read straight off the module docs, cell by cell with
    /// bounds-checked coordinates: the own cell, then each beam of the window in order up to
    /// the first occupied cell or the grid's edge. Calls `reveal` on every cell it reaches,
    /// repeats included.
    fn reference_walk(
        sensor: &Sensor,
        truth: &TruthGrid,
        pose: Cell,
        heading: f64,
        mut reveal: impl FnMut(usize, Belief),
    ) {
        reveal(truth.index_of(pose), Belief::Free);
        let n = sensor.n_templates();
        let (first, count) = sensor.beam_window(heading);
        for j in 0..count {
            for (dx, dy) in sensor.template((first + j) % n) {
                let c = pose.offset(dx, dy);
                let Some(t) = truth.get(c) else { break };
                reveal(truth.index_of(c), Belief::from(t));
                if t == Truth::Occupied {
                    break;
                }
            }
        }
    }

    /// A grid of the given size with occupied cells where `rolls` (cycled) fall below
    /// `density` percent, and the cells of `poses` (wrapped into the grid) free.
    fn rolled_grid(w: u32, h: u32, density: u32, rolls: &[u32], poses: &[Cell]) -> TruthGrid {
        let cells = (0..(w * h) as usize)
            .map(|i| {
                if rolls[i % rolls.len()] < density {
                    Truth::Occupied
                } else {
                    Truth::Free
                }
            })
            .collect();
        let mut truth = Grid::from_vec(w, h, cells).expect("sized to w * h");
        for &p in poses {
            truth.set(p, Truth::Free);
        }
        truth
    }

    /// Maps raw numbers to a pose in a `w` x `h` grid, on an edge or in a corner for most
    /// values of `edge`.
    fn pose_in(w: u32, h: u32, edge: u8, x: u32, y: u32) -> Cell {
        let (x, y) = ((x % w) as i32, (y % h) as i32);
        let (right, bottom) = (w as i32 - 1, h as i32 - 1);
        match edge % 8 {
            0 => Cell::new(0, y),
            1 => Cell::new(right, y),
            2 => Cell::new(x, 0),
            3 => Cell::new(x, bottom),
            4 => Cell::new(right, bottom),
            5 => Cell::new(0, 0),
            _ => Cell::new(x, y),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn scan_never_reveals_behind_obstacles_or_beyond_range(
            (truth, pose, range) in arb_world(),
            noise in prop_oneof![Just(0.0), 0.1f64..4.0],
            seed in any::<u64>(),
        ) {
            let cfg = SensorConfig { range, noise_std: noise, ..SensorConfig::default() };
            let mut sensor = Sensor::new(cfg);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mut out = Vec::new();
            sensor.scan(&truth, pose, 0.0, &mut rng, &mut out);
            let unique: HashSet<u32> = out.iter().map(|&(i, _)| i).collect();
            prop_assert_eq!(unique.len(), out.len());
            for &(i, b) in &out {
                let c = truth.cell_of(i as usize);
                prop_assert!(c.dist_sq(pose) <= i64::from(range) * i64::from(range));
                prop_assert!(c == pose || has_clear_ray(&sensor, &truth, pose, c));
                if truth[c] == Truth::Occupied {
                    prop_assert_eq!(b, Belief::Occupied);
                } else if noise == 0.0 {
                    prop_assert_eq!(b, Belief::Free);
                }
            }
        }

        #[test]
        fn scan_changes_reports_what_a_scan_changes_in_the_known_map(
            (truth, pose, range) in arb_world(),
            poses in proptest::collection::vec((0i32..64, 0i32..64), 1..6),
            noise in prop_oneof![Just(0.0f64), 0.5f64..2.0],
            fov_deg in prop_oneof![Just(360.0f64), 30.0f64..330.0],
            heading in 0.0f64..7.0,
        ) {
            let cfg = SensorConfig { range, noise_std: noise, fov_deg, ..SensorConfig::default() };
            let mut sensor = Sensor::new(cfg);
            let mut rng_a = ChaCha8Rng::seed_from_u64(7);
            let mut rng_b = ChaCha8Rng::seed_from_u64(7);
            let mut known_a = vec![Belief::Unknown; truth.len()];
            let mut known_b = known_a.clone();
            let free: Vec<Cell> = truth.iter().filter(|&(_, t)| t == Truth::Free).map(|(c, _)| c).collect();
            let mut route = vec![pose];
            route.extend(poses.iter().map(|&(x, y)| free[(x * 64 + y) as usize % free.len()]));
            for p in route {
                // Reference: a full scan, then the cells whose report differs, in scan order.
                let mut scan = Vec::new();
                sensor.scan(&truth, p, heading, &mut rng_a, &mut scan);
                let mut expected = Vec::new();
                for (idx, b) in scan {
                    if known_a[idx as usize] != b {
                        known_a[idx as usize] = b;
                        expected.push((idx, b));
                    }
                }
                let mut got = Vec::new();
                sensor.scan_changes(&truth, p, heading, &mut rng_b, &mut known_b, &mut got);
                prop_assert_eq!(&got, &expected);
                prop_assert_eq!(&known_a, &known_b);
            }
        }

        #[test]
        fn noise_free_scans_match_the_cell_by_cell_model(
            range in 0u32..46,
            beams in prop_oneof![Just(360u32), 1u32..400],
            fov_deg in prop_oneof![Just(360.0f64), 1.0f64..359.0],
            grids in proptest::collection::vec(
                (
                    // Sizes from below the range to well above it; `same` reuses the size
                    // of the grid before with other contents.
                    (1u32..100, 1u32..100, any::<bool>()),
                    0u32..60,
                    proptest::collection::vec(0u32..100, 1..200),
                    proptest::collection::vec(
                        (any::<u8>(), any::<u32>(), any::<u32>(), 0.0f64..7.0),
                        1..6,
                    ),
                    proptest::collection::vec(0u8..3, 1..50),
                ),
                1..5,
            ),
        ) {
            let cfg = SensorConfig { range, beams, fov_deg, ..SensorConfig::default() };
            // One sensor for every grid, as a robot keeps its sensor across episodes.
            let mut sensor = Sensor::new(cfg);
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let mut size = (1, 1);
            for ((w, h, same), density, rolls, poses, known_codes) in grids {
                if !same {
                    size = (w, h);
                }
                let (w, h) = size;
                let poses: Vec<(Cell, f64)> = poses
                    .iter()
                    .map(|&(edge, x, y, heading)| (pose_in(w, h, edge, x, y), heading))
                    .collect();
                let pose_cells: Vec<Cell> = poses.iter().map(|&(c, _)| c).collect();
                let truth = rolled_grid(w, h, density, &rolls, &pose_cells);
                // A known map with arbitrary earlier reports, as teammates' merges leave it.
                let mut known: Vec<Belief> = (0..truth.len())
                    .map(|i| Belief::from_code(known_codes[i % known_codes.len()]))
                    .collect();
                let mut known_ref = known.clone();
                for (pose, heading) in poses {
                    let mut expected = Vec::new();
                    reference_walk(&sensor, &truth, pose, heading, |idx, b| {
                        if known_ref[idx] != b {
                            known_ref[idx] = b;
                            expected.push((idx as u32, b));
                        }
                    });
                    let mut got = Vec::new();
                    sensor.scan_changes(&truth, pose, heading, &mut rng, &mut known, &mut got);
                    prop_assert_eq!(&got, &expected, "changes at {} in {}x{}", pose, w, h);
                    prop_assert_eq!(&known, &known_ref);

                    let mut seen = HashSet::new();
                    let mut expected_scan = Vec::new();
                    reference_walk(&sensor, &truth, pose, heading, |idx, b| {
                        if seen.insert(idx) {
                            expected_scan.push((idx as u32, b));
                        }
                    });
                    let mut scan = Vec::new();
                    sensor.scan(&truth, pose, heading, &mut rng, &mut scan);
                    prop_assert_eq!(&scan, &expected_scan, "scan at {} in {}x{}", pose, w, h);
                }
            }
        }

        #[test]
        fn noise_free_scan_ignores_the_rng_state(
            (truth, pose, range) in arb_world(),
            seed_a in any::<u64>(),
            seed_b in any::<u64>(),
        ) {
            let cfg = SensorConfig { range, ..SensorConfig::default() };
            let mut sensor = Sensor::new(cfg);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let mut rng_a = ChaCha8Rng::seed_from_u64(seed_a);
            let mut rng_b = ChaCha8Rng::seed_from_u64(seed_b);
            sensor.scan(&truth, pose, 0.0, &mut rng_a, &mut a);
            sensor.scan(&truth, pose, 1.0, &mut rng_b, &mut b);
            prop_assert_eq!(a, b);
            // And the RNG was not advanced.
            prop_assert_eq!(rng_a.random::<u64>(), ChaCha8Rng::seed_from_u64(seed_a).random::<u64>());
        }

        #[test]
        fn noisy_scan_is_reproducible_from_the_seed(
            (truth, pose, range) in arb_world(),
            seed in any::<u64>(),
        ) {
            let cfg = SensorConfig { range, noise_std: 1.5, ..SensorConfig::default() };
            let mut sensor = Sensor::new(cfg);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            sensor.scan(&truth, pose, 0.0, &mut ChaCha8Rng::seed_from_u64(seed), &mut a);
            sensor.scan(&truth, pose, 0.0, &mut ChaCha8Rng::seed_from_u64(seed), &mut b);
            prop_assert_eq!(a, b);
        }

        #[test]
        fn open_space_reveals_the_clipped_disc(range in 1u32..60, x in 0i32..130, y in 0i32..130) {
            let truth = open(130, 130);
            let cfg = SensorConfig { range, beams: SensorConfig::dense_beams(range),
                ..SensorConfig::default() };
            let mut sensor = Sensor::new(cfg);
            let pose = Cell::new(x, y);
            let seen = revealed_cells(&truth, &scan_once(&mut sensor, &truth, pose));
            prop_assert_eq!(seen, disc(&truth, pose, range));
        }
    }
}
