//! From rows to the numbers of the paper's tables and figures: per (map, policy)
//! summaries, rankings with the reduction of the best method against the second, each
//! method's distance against nf over the same episodes, the episodes that reached 95 %,
//! the data LC saves against CC, and distance against team size. Only the experiments of
//! the plan are aggregated.

use super::plan::{COMM_SETTINGS, Experiment, MapEntry, Plan, RowKey, RunKey};
use super::rows::{Metrics, Row};
use crate::stats::{Summary, mean, reduction, smallest};
use serde::Serialize;
use shared::config::{CommModel, MapEncoding, PolicyKind};
use std::collections::HashMap;

/// The rows of the plan, looked up by key.
#[derive(Debug)]
pub struct Lookup<'a> {
    plan: &'a Plan,
    rows: HashMap<RowKey, Row>,
}

/// The values of one metric over the start configurations of one cell of a table.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Sample {
    /// Values of the successful episodes that qualify.
    pub values: Vec<f64>,
    /// Successful episodes that did not qualify (time: did not reach 95 %).
    pub excluded: usize,
    /// Episodes that failed with an error.
    pub failed: usize,
    /// Episodes without any row (not run yet).
    pub missing: usize,
}

/// One start configuration's value of a metric.
#[derive(Debug, Clone, Copy, PartialEq)]
enum StartValue {
    /// No row yet.
    Missing,
    /// The episode failed with an error.
    Failed,
    /// The episode does not qualify.
    Excluded,
    /// The value.
    Value(f64),
}

impl StartValue {
    fn value(self) -> Option<f64> {
        match self {
            Self::Value(v) => Some(v),
            _ => None,
        }
    }
}

/// A method against a baseline (nearest frontier, or see [`HEAD_TO_HEAD`]) over the same
/// episodes (same maps, same starts).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Paired {
    /// `baseline - method` per episode pair, in metres: positive when the method walks less.
    pub saved: Summary,
    /// The baseline's (nf's, unless said otherwise) mean over the same pairs, the base of
    /// the percentages.
    pub base_mean: f64,
}

impl Paired {
    /// The mean saving as a percentage of the baseline's mean, and its 95 % CI half-width.
    pub fn percent(&self) -> (f64, Option<f64>) {
        let scale = 100.0 / self.base_mean;
        (self.saved.mean * scale, self.saved.ci95.map(|h| h * scale))
    }
}

/// The learned methods compared with each other, paired like the comparison with nf: the
/// full network against raw MADDPG (does the map CNN and the GRU add anything?).
pub const HEAD_TO_HEAD: [(PolicyKind, PolicyKind); 1] = [(PolicyKind::DmeDrl, PolicyKind::Maddpg)];

/// One method against another over the same episodes (see [`HEAD_TO_HEAD`]).
#[derive(Debug, Clone, Serialize)]
pub struct HeadToHead {
    /// The method.
    pub method: PolicyKind,
    /// The baseline it is compared with.
    pub base: PolicyKind,
    /// One comparison per row of the table it belongs to (team size, or all maps).
    pub rows: Vec<Option<Paired>>,
}

/// The [`HEAD_TO_HEAD`] pairs whose two methods both run, each with `rows` from `pair`.
fn head_to_head(
    policies: &[PolicyKind],
    mut pair: impl FnMut(PolicyKind, PolicyKind) -> Vec<Option<Paired>>,
) -> Vec<HeadToHead> {
    HEAD_TO_HEAD
        .iter()
        .filter(|(m, b)| policies.contains(m) && policies.contains(b))
        .map(|&(method, base)| HeadToHead {
            method,
            base,
            rows: pair(method, base),
        })
        .collect()
}

/// Which episodes of one experiment a sample draws from.
#[derive(Debug, Clone, Copy)]
struct Selection<'s> {
    experiment: Experiment,
    map: &'s str,
    policy: PolicyKind,
    comm: CommModel,
    encoding: MapEncoding,
    robots: u32,
}

impl<'a> Lookup<'a> {
    /// Indexes the latest row of every key.
    pub fn new(plan: &'a Plan, rows: HashMap<RowKey, Row>) -> Self {
        Self { plan, rows }
    }

    /// The values `metric` gives over the start configurations of `sel`; `metric`
    /// returns `None` for an episode that does not qualify.
    fn sample(&self, sel: Selection<'_>, metric: impl Fn(&Metrics) -> Option<f64>) -> Sample {
        let mut sample = Sample::default();
        for value in self.by_start(sel, metric) {
            match value {
                StartValue::Missing => sample.missing += 1,
                StartValue::Failed => sample.failed += 1,
                StartValue::Excluded => sample.excluded += 1,
                StartValue::Value(v) => sample.values.push(v),
            }
        }
        sample
    }

    /// What `metric` gives for each start configuration of `sel`, in start order.
    fn by_start(
        &self,
        sel: Selection<'_>,
        metric: impl Fn(&Metrics) -> Option<f64>,
    ) -> Vec<StartValue> {
        (0..self.plan.input.sizes.starts)
            .map(|start| {
                let key = RowKey {
                    experiment: sel.experiment,
                    run: RunKey {
                        map: sel.map.to_string(),
                        policy: sel.policy,
                        comm: sel.comm,
                        encoding: sel.encoding,
                        robots: sel.robots,
                        start,
                    },
                };
                match self.rows.get(&key) {
                    None => StartValue::Missing,
                    Some(row) => match row.metrics() {
                        None => StartValue::Failed,
                        Some(m) => metric(m).map_or(StartValue::Excluded, StartValue::Value),
                    },
                }
            })
            .collect()
    }

    /// How many episodes of `sel` reached 95 %.
    fn reached(&self, sel: Selection<'_>) -> Reached {
        let sample = self.sample(sel, |m| m.reached_95.then_some(1.0));
        Reached {
            reached: sample.values.len(),
            finished: sample.values.len() + sample.excluded,
        }
    }

    /// The failed rows of the plan, in plan order.
    pub fn failed_rows(&self) -> Vec<&Row> {
        let mut failed = Vec::new();
        for episode in &self.plan.episodes {
            for &experiment in &episode.experiments {
                let key = RowKey {
                    experiment,
                    run: episode.run.clone(),
                };
                if let Some(row) = self.rows.get(&key)
                    && row.metrics().is_none()
                {
                    failed.push(row);
                }
            }
        }
        failed
    }

    /// Rows of the plan that are present (successful or failed).
    pub fn n_present(&self) -> usize {
        self.plan
            .episodes
            .iter()
            .flat_map(|e| {
                e.experiments.iter().map(|&experiment| RowKey {
                    experiment,
                    run: e.run.clone(),
                })
            })
            .filter(|k| self.rows.contains_key(k))
            .count()
    }
}

/// How many of a cell's successful episodes reached 95 % coverage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Reached {
    /// Episodes that reached 95 %.
    pub reached: usize,
    /// Successful episodes (reached or not).
    pub finished: usize,
}

impl Reached {
    /// Adds another cell's counts.
    fn add(&mut self, other: Reached) {
        self.reached += other.reached;
        self.finished += other.finished;
    }

    /// True if some episode ended at a limit before 95 %.
    pub fn incomplete(&self) -> bool {
        self.reached < self.finished
    }
}

/// Which method is best on average, and by how much.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ranking {
    /// Maps on which every method has a value; the averages are over these.
    pub common_maps: usize,
    /// Average of the per-map means over the common maps, by method, best (smallest) first.
    pub averages: Vec<(PolicyKind, f64)>,
    /// Number of common maps on which each method is best (ties count for each), in the
    /// methods' table order.
    pub wins: Vec<(PolicyKind, usize)>,
    /// `1 - best / second` of the averages (0.1 = the best is 10 % below the second).
    pub reduction: Option<f64>,
}

impl Ranking {
    /// Ranks methods from their per-map means, `per_map[map][method]`.
    pub fn of(policies: &[PolicyKind], per_map: &[Vec<Option<f64>>]) -> Self {
        let common: Vec<&Vec<Option<f64>>> = per_map
            .iter()
            .filter(|row| row.iter().all(Option::is_some))
            .collect();
        let mut averages: Vec<(PolicyKind, f64)> = policies
            .iter()
            .enumerate()
            .filter_map(|(j, &p)| {
                let values: Vec<f64> = common.iter().filter_map(|row| row[j]).collect();
                mean(&values).map(|m| (p, m))
            })
            .collect();
        averages.sort_by(|a, b| a.1.total_cmp(&b.1));
        let mut wins: Vec<(PolicyKind, usize)> = policies.iter().map(|&p| (p, 0)).collect();
        for row in &common {
            for (j, best) in smallest(row).into_iter().enumerate() {
                if best {
                    wins[j].1 += 1;
                }
            }
        }
        let reduction = match averages.as_slice() {
            [best, second, ..] => reduction(best.1, second.1),
            _ => None,
        };
        Self {
            common_maps: common.len(),
            averages,
            wins,
            reduction,
        }
    }

    /// The best and the second-best method.
    pub fn best_two(&self) -> Option<(PolicyKind, PolicyKind)> {
        match self.averages.as_slice() {
            [best, second, ..] => Some((best.0, second.0)),
            _ => None,
        }
    }
}

/// Experiment 1 (Figure 2): distance travelled in metres per map and method.
#[derive(Debug, Clone, Serialize)]
pub struct DistanceResults {
    /// Map ids, in table order.
    pub map_ids: Vec<usize>,
    /// Methods, in column order.
    pub policies: Vec<PolicyKind>,
    /// `cells[map][method]`: distance in metres over the start configurations.
    pub cells: Vec<Vec<Option<Summary>>>,
    /// `reached[map][method]`: episodes that reached 95 % (the others stopped at a limit).
    pub reached: Vec<Vec<Reached>>,
    /// `overlap[map][method]`: the team's sensing overlap over the start configurations
    /// (each robot's sensed cells summed over the team's, minus 1: 0 when no cell was
    /// sensed by two robots).
    pub overlap: Vec<Vec<Option<Summary>>>,
    /// Ranking by the average distance.
    pub ranking: Ranking,
    /// `vs_nf[map][method]`: the method against nf on that map, paired by start
    /// configuration; `None` for nf itself, or when nf is not among the methods.
    pub vs_nf: Vec<Vec<Option<Paired>>>,
    /// `vs_nf_all[method]`: the same over every (map, start configuration) pair.
    pub vs_nf_all: Vec<Option<Paired>>,
    /// The learned methods against each other over every pair (one row).
    pub head_to_head: Vec<HeadToHead>,
    /// Episodes that failed.
    pub failed: usize,
}

/// One cell of the time table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeCell {
    /// Ticks to 95 % of the episodes that reached it.
    pub summary: Option<Summary>,
    /// Episodes that reached 95 %.
    pub reached: usize,
    /// Successful episodes (reached or not).
    pub finished: usize,
}

/// Experiment 2 (Table II): ticks to 95 % coverage per map and method.
#[derive(Debug, Clone, Serialize)]
pub struct TimeResults {
    /// Map ids, in table order.
    pub map_ids: Vec<usize>,
    /// Methods, in column order.
    pub policies: Vec<PolicyKind>,
    /// `cells[map][method]`.
    pub cells: Vec<Vec<TimeCell>>,
    /// Ranking by the average time (maps where every method reached 95 % at least once).
    pub ranking: Ranking,
    /// Successful episodes that did not reach 95 %, by method.
    pub not_reached: Vec<(PolicyKind, usize)>,
    /// Episodes that reached 95 % of the successful ones, by method, over every map.
    pub reached: Vec<(PolicyKind, Reached)>,
    /// Episodes that failed.
    pub failed: usize,
}

/// One map (or the average) of a communication table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CommRow {
    /// Map id (`None` for the average row).
    pub map_id: Option<usize>,
    /// Mean distance in metres under NC, CC and LC.
    pub distance: [Option<f64>; 3],
    /// Mean megabytes sent under CC and LC.
    pub mb: [Option<f64>; 2],
    /// `1 - MB(LC) / MB(CC)`.
    pub saved: Option<f64>,
}

/// Experiment 3 (Table III) for one method and one map encoding.
#[derive(Debug, Clone, Serialize)]
pub struct CommTable {
    /// The method.
    pub policy: PolicyKind,
    /// The map encoding of CC and LC (NC sends nothing).
    pub encoding: MapEncoding,
    /// One row per map.
    pub rows: Vec<CommRow>,
    /// Averages over the maps where every column has a value.
    pub average: CommRow,
    /// `MB(LC) / MB(CC)`-based saving of the averages, as `average.saved`.
    pub saved: Option<f64>,
    /// How much farther LC travelled than CC: `distance(LC) / distance(CC) - 1`.
    pub extra_distance: Option<f64>,
    /// Episodes that failed.
    pub failed: usize,
}

/// Experiment 3: one table per method and encoding.
#[derive(Debug, Clone, Serialize)]
pub struct CommResults {
    /// The communication models' order in `distance`.
    pub models: [CommModel; 3],
    /// The tables.
    pub tables: Vec<CommTable>,
}

/// Experiment 4 (Figure 3): distance against team size.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingResults {
    /// Team sizes, in row order.
    pub robot_counts: Vec<u32>,
    /// Methods, in column order.
    pub policies: Vec<PolicyKind>,
    /// `cells[count][method]`: distance in metres over every (map, start) episode.
    pub cells: Vec<Vec<Option<Summary>>>,
    /// `per_robot[count][method]`: the team's distance divided by its size.
    pub per_robot: Vec<Vec<Option<Summary>>>,
    /// `reached[count][method]`: episodes that reached 95 %.
    pub reached: Vec<Vec<Reached>>,
    /// `vs_nf[count][method]`: the method against nf over the (map, start) pairs where both
    /// have a result; `None` for nf itself, or when nf is not among the methods.
    pub vs_nf: Vec<Vec<Option<Paired>>>,
    /// The learned methods against each other, one row per team size.
    pub head_to_head: Vec<HeadToHead>,
    /// Episodes that failed.
    pub failed: usize,
}

/// Every aggregated number of the suite; `None` for an experiment it does not run.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// Experiment 1.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance: Option<DistanceResults>,
    /// Experiment 2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<TimeResults>,
    /// Experiment 3.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comm: Option<CommResults>,
    /// Experiment 4.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scaling: Option<ScalingResults>,
}

fn map_ids(maps: &[MapEntry]) -> Vec<usize> {
    maps.iter().map(|m| m.id).collect()
}

fn distance_m(m: &Metrics) -> Option<f64> {
    Some(m.distance_m)
}

impl Results {
    /// Aggregates the rows of the plan.
    pub fn compute(lookup: &Lookup<'_>) -> Self {
        let has = |e| lookup.plan.has(e);
        Self {
            distance: has(Experiment::Distance).then(|| distance(lookup)),
            time: has(Experiment::Time).then(|| time(lookup)),
            comm: has(Experiment::Comm).then(|| comm(lookup)),
            scaling: has(Experiment::Scaling).then(|| scaling(lookup)),
        }
    }
}

fn lc_full(experiment: Experiment, map: &str, policy: PolicyKind, robots: u32) -> Selection<'_> {
    Selection {
        experiment,
        map,
        policy,
        comm: CommModel::Lc,
        encoding: MapEncoding::Full,
        robots,
    }
}

fn distance(lookup: &Lookup<'_>) -> DistanceResults {
    let plan = lookup.plan;
    let maps = plan.maps_of(Experiment::Distance);
    let policies = plan.input.policies.clone();
    let mut failed = 0;
    let mut reached = Vec::new();
    let mut overlap = Vec::new();
    let mut cells: Vec<Vec<Option<Summary>>> = Vec::new();
    for map in maps {
        let mut cell_row = Vec::new();
        let mut reached_row = Vec::new();
        let mut overlap_row = Vec::new();
        for &p in &policies {
            let sel = lc_full(Experiment::Distance, &map.spec, p, plan.input.robots);
            let sample = lookup.sample(sel, distance_m);
            failed += sample.failed;
            cell_row.push(Summary::of(&sample.values));
            reached_row.push(lookup.reached(sel));
            overlap_row.push(Summary::of(&lookup.sample(sel, |m| Some(m.overlap)).values));
        }
        cells.push(cell_row);
        reached.push(reached_row);
        overlap.push(overlap_row);
    }
    let means: Vec<Vec<Option<f64>>> = cells
        .iter()
        .map(|row| row.iter().map(|c| c.map(|s| s.mean)).collect())
        .collect();
    let robots = plan.input.robots;
    let vs_nf = maps
        .iter()
        .map(|map| {
            policies
                .iter()
                .map(|&p| {
                    paired_with_nf(
                        lookup,
                        Experiment::Distance,
                        std::slice::from_ref(map),
                        p,
                        robots,
                    )
                })
                .collect()
        })
        .collect();
    let vs_nf_all = policies
        .iter()
        .map(|&p| paired_with_nf(lookup, Experiment::Distance, maps, p, robots))
        .collect();
    let head_to_head = head_to_head(&policies, |m, b| {
        vec![paired(lookup, Experiment::Distance, maps, m, b, robots)]
    });
    DistanceResults {
        map_ids: map_ids(maps),
        ranking: Ranking::of(&policies, &means),
        policies,
        cells,
        reached,
        overlap,
        vs_nf,
        vs_nf_all,
        head_to_head,
        failed,
    }
}

fn time(lookup: &Lookup<'_>) -> TimeResults {
    let plan = lookup.plan;
    let maps = plan.maps_of(Experiment::Time);
    let policies = plan.input.policies.clone();
    let mut failed = 0;
    let mut not_reached: Vec<(PolicyKind, usize)> = policies.iter().map(|&p| (p, 0)).collect();
    let mut reached: Vec<(PolicyKind, Reached)> =
        policies.iter().map(|&p| (p, Reached::default())).collect();
    let cells: Vec<Vec<TimeCell>> = maps
        .iter()
        .map(|map| {
            policies
                .iter()
                .enumerate()
                .map(|(j, &p)| {
                    let sel = lc_full(Experiment::Time, &map.spec, p, plan.input.robots);
                    let sample = lookup.sample(sel, |m| m.reached_95.then_some(m.ticks as f64));
                    failed += sample.failed;
                    not_reached[j].1 += sample.excluded;
                    reached[j].1.add(Reached {
                        reached: sample.values.len(),
                        finished: sample.values.len() + sample.excluded,
                    });
                    TimeCell {
                        summary: Summary::of(&sample.values),
                        reached: sample.values.len(),
                        finished: sample.values.len() + sample.excluded,
                    }
                })
                .collect()
        })
        .collect();
    let means: Vec<Vec<Option<f64>>> = cells
        .iter()
        .map(|row| row.iter().map(|c| c.summary.map(|s| s.mean)).collect())
        .collect();
    TimeResults {
        map_ids: map_ids(maps),
        ranking: Ranking::of(&policies, &means),
        policies,
        cells,
        not_reached,
        reached,
        failed,
    }
}

/// The models of the communication table's distance columns.
const COMM_MODELS: [CommModel; 3] = [CommModel::Nc, CommModel::Cc, CommModel::Lc];
/// The models of the communication table's data columns.
const COMM_DATA_MODELS: [CommModel; 2] = [CommModel::Cc, CommModel::Lc];

/// The encoding a communication run of `model` uses in the table of `encoding`.
fn run_encoding(model: CommModel, encoding: MapEncoding) -> MapEncoding {
    match model {
        CommModel::Nc => COMM_SETTINGS[0].1,
        CommModel::Cc | CommModel::Lc => encoding,
    }
}

/// `1 - lc / cc` when both exist.
fn saved(cc: Option<f64>, lc: Option<f64>) -> Option<f64> {
    reduction(lc?, cc?)
}

fn comm(lookup: &Lookup<'_>) -> CommResults {
    let plan = lookup.plan;
    let maps = plan.maps_of(Experiment::Comm);
    let mut tables = Vec::new();
    for encoding in [MapEncoding::Full, MapEncoding::Delta] {
        for &policy in &plan.input.comm_policies {
            let mut failed = 0;
            let mut rows = Vec::new();
            for map in maps {
                let cell = |model: CommModel, metric: fn(&Metrics) -> Option<f64>| {
                    let sel = Selection {
                        experiment: Experiment::Comm,
                        map: &map.spec,
                        policy,
                        comm: model,
                        encoding: run_encoding(model, encoding),
                        robots: plan.input.robots,
                    };
                    let sample = lookup.sample(sel, metric);
                    (mean(&sample.values), sample.failed)
                };
                let mut distance = [None; 3];
                for (slot, model) in distance.iter_mut().zip(COMM_MODELS) {
                    let (value, n_failed) = cell(model, distance_m);
                    *slot = value;
                    failed += n_failed;
                }
                let mut mb = [None; 2];
                for (slot, model) in mb.iter_mut().zip(COMM_DATA_MODELS) {
                    *slot = cell(model, |m| Some(m.mb_total())).0;
                }
                rows.push(CommRow {
                    map_id: Some(map.id),
                    distance,
                    mb,
                    saved: saved(mb[0], mb[1]),
                });
            }
            let complete: Vec<&CommRow> = rows
                .iter()
                .filter(|r| r.distance.iter().chain(&r.mb).all(Option::is_some))
                .collect();
            let column = |f: &dyn Fn(&CommRow) -> Option<f64>| {
                mean(&complete.iter().filter_map(|r| f(r)).collect::<Vec<_>>())
            };
            let average_distance = [0, 1, 2].map(|i| column(&|r| r.distance[i]));
            let average_mb = [0, 1].map(|i| column(&|r| r.mb[i]));
            let average = CommRow {
                map_id: None,
                distance: average_distance,
                mb: average_mb,
                saved: saved(average_mb[0], average_mb[1]),
            };
            let extra_distance = match (average_distance[1], average_distance[2]) {
                (Some(cc), Some(lc)) if cc != 0.0 => Some(lc / cc - 1.0),
                _ => None,
            };
            tables.push(CommTable {
                policy,
                encoding,
                saved: average.saved,
                extra_distance,
                rows,
                average,
                failed,
            });
        }
    }
    CommResults {
        models: COMM_MODELS,
        tables,
    }
}

fn scaling(lookup: &Lookup<'_>) -> ScalingResults {
    let plan = lookup.plan;
    let maps = plan.maps_of(Experiment::Scaling);
    let policies = plan.input.policies.clone();
    let robot_counts = plan.input.sizes.robot_counts.to_vec();
    let mut failed = 0;
    let mut cells = Vec::new();
    let mut per_robot = Vec::new();
    let mut reached = Vec::new();
    let mut vs_nf = Vec::new();
    for &robots in &robot_counts {
        let mut cell_row = Vec::new();
        let mut per_robot_row = Vec::new();
        let mut reached_row = Vec::new();
        let mut vs_nf_row = Vec::new();
        for &p in &policies {
            vs_nf_row.push(paired_with_nf(lookup, Experiment::Scaling, maps, p, robots));
            let mut values = Vec::new();
            let mut counts = Reached::default();
            for map in maps {
                let sel = lc_full(Experiment::Scaling, &map.spec, p, robots);
                let sample = lookup.sample(sel, distance_m);
                failed += sample.failed;
                values.extend(sample.values);
                counts.add(lookup.reached(sel));
            }
            let shares: Vec<f64> = values.iter().map(|v| v / f64::from(robots)).collect();
            cell_row.push(Summary::of(&values));
            per_robot_row.push(Summary::of(&shares));
            reached_row.push(counts);
        }
        cells.push(cell_row);
        per_robot.push(per_robot_row);
        reached.push(reached_row);
        vs_nf.push(vs_nf_row);
    }
    let head_to_head = head_to_head(&policies, |m, b| {
        robot_counts
            .iter()
            .map(|&robots| paired(lookup, Experiment::Scaling, maps, m, b, robots))
            .collect()
    });
    ScalingResults {
        robot_counts,
        policies,
        cells,
        per_robot,
        reached,
        vs_nf,
        head_to_head,
        failed,
    }
}

/// Method `p` against nf with `robots` robots over the `maps` of `experiment`, paired by
/// (map, start configuration): only pairs where both episodes have a result count.
fn paired_with_nf(
    lookup: &Lookup<'_>,
    experiment: Experiment,
    maps: &[MapEntry],
    p: PolicyKind,
    robots: u32,
) -> Option<Paired> {
    if p == PolicyKind::Nf || !lookup.plan.input.policies.contains(&PolicyKind::Nf) {
        return None;
    }
    paired(lookup, experiment, maps, p, PolicyKind::Nf, robots)
}

/// Method `p` against `base` with `robots` robots over the `maps` of `experiment`, paired
/// by (map, start configuration): only pairs where both episodes have a result count.
fn paired(
    lookup: &Lookup<'_>,
    experiment: Experiment,
    maps: &[MapEntry],
    p: PolicyKind,
    base: PolicyKind,
    robots: u32,
) -> Option<Paired> {
    let mut saved = Vec::new();
    let mut base_values = Vec::new();
    for map in maps {
        let method = lookup.by_start(lc_full(experiment, &map.spec, p, robots), distance_m);
        let other = lookup.by_start(lc_full(experiment, &map.spec, base, robots), distance_m);
        for (m, b) in method.iter().zip(&other) {
            if let (Some(m), Some(b)) = (m.value(), b.value()) {
                saved.push(b - m);
                base_values.push(b);
            }
        }
    }
    Some(Paired {
        saved: Summary::of(&saved)?,
        base_mean: mean(&base_values)?,
    })
}
