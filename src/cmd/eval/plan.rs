//! The plan of an evaluation suite: which maps each experiment uses, and the list of
//! episodes to run, deduplicated across experiments.
//!
//! Everything here is pure: the plan is a function of the suite, its sizes, the policy sets
//! and the extra maps, so a rerun with the same arguments plans exactly the same episodes
//! (the resume logic relies on it).

use super::suite::Suite;
use shared::config::{CommModel, MapEncoding, PolicyKind};
use std::collections::HashMap;
use std::ops::Range;

/// File name of the distance figure.
pub const FIG_DISTANCE: &str = "fig_distance.png";
/// File name of the scaling figure.
pub const FIG_SCALING: &str = "fig_scaling.png";

/// One of the paper's four experiments (section IV).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Experiment {
    /// IV.A, Figure 2: distance travelled per map and method.
    Distance,
    /// IV.B, Table II: ticks to 95 % coverage per map and method.
    Time,
    /// IV.C, Table III: NC, CC and LC, distance and data transmitted.
    Comm,
    /// IV.D, Figure 3: distance against the number of robots.
    Scaling,
}

impl Experiment {
    /// Every experiment, in report order.
    pub const ALL: [Experiment; 4] = [
        Experiment::Distance,
        Experiment::Time,
        Experiment::Comm,
        Experiment::Scaling,
    ];

    /// The name used in `episodes.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Distance => "distance",
            Experiment::Time => "time",
            Experiment::Comm => "comm",
            Experiment::Scaling => "scaling",
        }
    }

    /// The experiment called `name` in `episodes.csv`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == name)
    }

    /// Its number in the paper's section IV (and in the reports of every suite).
    pub fn number(self) -> usize {
        match self {
            Experiment::Distance => 1,
            Experiment::Time => 2,
            Experiment::Comm => 3,
            Experiment::Scaling => 4,
        }
    }

    /// The Markdown table file it writes.
    pub fn table_file(self) -> &'static str {
        match self {
            Experiment::Distance => "distance.md",
            Experiment::Time => "time.md",
            Experiment::Comm => "comm.md",
            Experiment::Scaling => "scaling.md",
        }
    }

    /// The PNG figure it draws, if any.
    pub fn figure_file(self) -> Option<&'static str> {
        match self {
            Experiment::Distance => Some(FIG_DISTANCE),
            Experiment::Scaling => Some(FIG_SCALING),
            Experiment::Time | Experiment::Comm => None,
        }
    }
}

/// The communication settings compared in the communication experiment: NC once (it sends
/// nothing, so the encoding cannot matter; its rows carry `full`), CC and LC with both map
/// encodings.
pub const COMM_SETTINGS: [(CommModel, MapEncoding); 5] = [
    (CommModel::Nc, MapEncoding::Full),
    (CommModel::Cc, MapEncoding::Full),
    (CommModel::Cc, MapEncoding::Delta),
    (CommModel::Lc, MapEncoding::Full),
    (CommModel::Lc, MapEncoding::Delta),
];

/// The name of a map encoding in `episodes.csv`.
pub fn encoding_name(encoding: MapEncoding) -> &'static str {
    match encoding {
        MapEncoding::Full => "full",
        MapEncoding::Delta => "delta",
    }
}

/// What identifies one episode, apart from the experiment it is reported in.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RunKey {
    /// Map spec.
    pub map: String,
    /// Exploration policy.
    pub policy: PolicyKind,
    /// Communication model.
    pub comm: CommModel,
    /// Map message encoding.
    pub encoding: MapEncoding,
    /// Number of robots.
    pub robots: u32,
    /// Start configuration (the run's `episode` index).
    pub start: u32,
}

/// The key of one row of `episodes.csv`: an episode as reported in one experiment.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct RowKey {
    /// The experiment the row belongs to.
    pub experiment: Experiment,
    /// The episode.
    pub run: RunKey,
}

/// An experiment of a suite and the suite maps it plays on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExperimentMaps {
    /// The experiment.
    pub experiment: Experiment,
    /// Indices `k` of the suite's maps (see `SuiteMaps::spec`).
    pub maps: Range<usize>,
}

/// How big a suite's plan is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlanSizes {
    /// The experiments, in report order, with their maps. Maps shared by two experiments
    /// share their episodes where the two play the same runs (distance and time, and the
    /// scaling experiment's team of `--robots`).
    pub experiments: &'static [ExperimentMaps],
    /// Start configurations per map.
    pub starts: u32,
    /// Robot counts of the scaling experiment.
    pub robot_counts: &'static [u32],
}

impl PlanSizes {
    /// The suite maps of `experiment`; empty when the suite does not run it.
    pub fn maps_of(&self, experiment: Experiment) -> Range<usize> {
        self.experiments
            .iter()
            .find(|e| e.experiment == experiment)
            .map_or(0..0, |e| e.maps.clone())
    }

    /// True if the plan runs `experiment`.
    pub fn has(&self, experiment: Experiment) -> bool {
        self.experiments.iter().any(|e| e.experiment == experiment)
    }

    /// The experiments, in report order.
    pub fn experiment_list(&self) -> Vec<Experiment> {
        self.experiments.iter().map(|e| e.experiment).collect()
    }

    /// One past the largest suite map index any experiment uses.
    pub fn n_suite_maps(&self) -> usize {
        self.experiments
            .iter()
            .map(|e| e.maps.end)
            .max()
            .unwrap_or(0)
    }
}

/// A map of the suite with its id in tables and plots.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapEntry {
    /// The id shown in tables and figures: extra maps first, then suite map `k` as
    /// `extra + k`.
    pub id: usize,
    /// Map spec.
    pub spec: String,
}

/// Everything the plan is built from.
#[derive(Debug, Clone)]
pub struct PlanInput {
    /// The suite: where its maps come from.
    pub suite: Suite,
    /// Experiment sizes.
    pub sizes: PlanSizes,
    /// Available policies of the distance, time and scaling experiments.
    pub policies: Vec<PolicyKind>,
    /// Available policies of the communication experiment.
    pub comm_policies: Vec<PolicyKind>,
    /// Team size of the distance, time and communication experiments.
    pub robots: u32,
    /// Extra maps (`--maps`), added to every experiment before the suite's own.
    pub extra_maps: Vec<String>,
}

/// One episode to run and the experiments that report it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlannedEpisode {
    /// The episode.
    pub run: RunKey,
    /// Id of its map.
    pub map_id: usize,
    /// Experiments that need it, in report order.
    pub experiments: Vec<Experiment>,
}

/// The plan of a suite.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The maps of each experiment, in report order.
    pub maps: HashMap<Experiment, Vec<MapEntry>>,
    /// Every map of the suite, by id.
    pub all_maps: Vec<MapEntry>,
    /// The distinct episodes, in plan order.
    pub episodes: Vec<PlannedEpisode>,
    /// The input it was built from.
    pub input: PlanInput,
}

impl Plan {
    /// Builds the plan: every experiment's episodes, deduplicated by [`RunKey`].
    pub fn build(input: PlanInput) -> Self {
        let extra = input.extra_maps.len();
        let mut maps = HashMap::new();
        let mut all_maps: Vec<MapEntry> = input
            .extra_maps
            .iter()
            .enumerate()
            .map(|(id, spec)| MapEntry {
                id,
                spec: spec.clone(),
            })
            .collect();
        let suite_maps = &input.suite.definition().maps;
        for experiment in input.sizes.experiment_list() {
            let mut list: Vec<MapEntry> = all_maps[..extra].to_vec();
            for k in input.sizes.maps_of(experiment) {
                let Some(spec) = suite_maps.spec(k) else {
                    continue;
                };
                let entry = MapEntry {
                    id: extra + k,
                    spec,
                };
                if !all_maps.contains(&entry) {
                    all_maps.push(entry.clone());
                }
                list.push(entry);
            }
            maps.insert(experiment, list);
        }
        all_maps.sort_by_key(|m| m.id);

        let mut episodes: Vec<PlannedEpisode> = Vec::new();
        let mut index: HashMap<RunKey, usize> = HashMap::new();
        for experiment in input.sizes.experiment_list() {
            for map in &maps[&experiment] {
                for run in experiment_runs(&input, experiment, &map.spec) {
                    match index.get(&run) {
                        Some(&i) => episodes[i].experiments.push(experiment),
                        None => {
                            index.insert(run.clone(), episodes.len());
                            episodes.push(PlannedEpisode {
                                run,
                                map_id: map.id,
                                experiments: vec![experiment],
                            });
                        }
                    }
                }
            }
        }
        Self {
            maps,
            all_maps,
            episodes,
            input,
        }
    }

    /// Number of rows the plan reports (an episode shared by two experiments counts twice).
    pub fn n_rows(&self) -> usize {
        self.episodes.iter().map(|e| e.experiments.len()).sum()
    }

    /// Number of rows of one experiment.
    pub fn n_rows_of(&self, experiment: Experiment) -> usize {
        self.episodes
            .iter()
            .filter(|e| e.experiments.contains(&experiment))
            .count()
    }

    /// The maps of `experiment`, in report order; none when the plan does not run it.
    pub fn maps_of(&self, experiment: Experiment) -> &[MapEntry] {
        self.maps.get(&experiment).map_or(&[], Vec::as_slice)
    }

    /// True if the plan runs `experiment`.
    pub fn has(&self, experiment: Experiment) -> bool {
        self.input.sizes.has(experiment)
    }

    /// The id of a map spec of the plan.
    pub fn map_id(&self, spec: &str) -> Option<usize> {
        self.all_maps.iter().find(|m| m.spec == spec).map(|m| m.id)
    }

    /// The largest team that plays on map `spec`.
    pub fn max_robots_on(&self, spec: &str) -> u32 {
        self.episodes
            .iter()
            .filter(|e| e.run.map == spec)
            .map(|e| e.run.robots)
            .max()
            .unwrap_or(self.input.robots)
    }
}

/// The episodes experiment `experiment` plays on one map.
fn experiment_runs(input: &PlanInput, experiment: Experiment, map: &str) -> Vec<RunKey> {
    let lc_full = [(CommModel::Lc, MapEncoding::Full)];
    let robot_counts = [input.robots];
    let (policies, comms, teams): (&[PolicyKind], &[(CommModel, MapEncoding)], &[u32]) =
        match experiment {
            Experiment::Distance | Experiment::Time => (&input.policies, &lc_full, &robot_counts),
            Experiment::Comm => (&input.comm_policies, &COMM_SETTINGS, &robot_counts),
            Experiment::Scaling => (&input.policies, &lc_full, input.sizes.robot_counts),
        };
    let mut runs = Vec::new();
    for &policy in policies {
        for &(comm, encoding) in comms {
            for &robots in teams {
                for start in 0..input.sizes.starts {
                    runs.push(RunKey {
                        map: map.to_string(),
                        policy,
                        comm,
                        encoding,
                        robots,
                        start,
                    });
                }
            }
        }
    }
    runs
}
