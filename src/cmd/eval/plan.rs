//! The plan of an evaluation suite: which maps each experiment uses, and the list of
//! episodes to run, deduplicated across experiments.
//!
//! Everything here is pure: the plan is a function of the suite sizes, the policy sets and
//! the extra maps, so a rerun with the same arguments plans exactly the same episodes (the
//! resume logic relies on it).

use shared::config::EVAL_SEED_BASE;
use shared::config::{CommModel, MapEncoding, PolicyKind};
use std::collections::HashMap;

/// Generator families of the held-out maps, alternating with the map index.
pub const HELD_OUT_FAMILIES: [&str; 2] = ["office", "house"];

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

/// How big each experiment is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlanSizes {
    /// Generated maps of the distance experiment (held-out indices `0..n`).
    pub distance_maps: usize,
    /// Generated maps of the time experiment (indices `0..n`, a superset of the distance
    /// experiment's, so those episodes are shared).
    pub time_maps: usize,
    /// Generated maps of the communication experiment.
    pub comm_maps: usize,
    /// First held-out index of the communication maps ("10 other maps" in the paper).
    pub comm_map_offset: usize,
    /// Generated maps of the scaling experiment (indices `0..n`).
    pub scaling_maps: usize,
    /// Start configurations per map.
    pub starts: u32,
    /// Robot counts of the scaling experiment.
    pub robot_counts: Vec<u32>,
}

/// Start configurations per map in the full suite (the paper's 10 runs).
pub const FULL_STARTS: u32 = 10;
/// Start configurations per map with `--quick`.
pub const QUICK_STARTS: u32 = 2;
/// The largest team of the scaling experiment (the paper's Figure 3 goes to 6).
pub const MAX_SCALING_ROBOTS: u32 = 6;

impl PlanSizes {
    /// The paper's sizes: 10 maps (distance), 20 maps (time), 10 other maps (comm), 10 maps
    /// with 1 to 6 robots (scaling), 10 start configurations each.
    pub fn full() -> Self {
        Self {
            distance_maps: 10,
            time_maps: 20,
            comm_maps: 10,
            comm_map_offset: 20,
            scaling_maps: 10,
            starts: FULL_STARTS,
            robot_counts: (1..=MAX_SCALING_ROBOTS).collect(),
        }
    }

    /// The `--quick` sizes: 2 maps for distance and time (the same two), 1 other map for
    /// comm, 1 map with 1 and 3 robots for scaling, 2 start configurations each.
    pub fn quick() -> Self {
        Self {
            distance_maps: 2,
            time_maps: 2,
            comm_maps: 1,
            comm_map_offset: 2,
            scaling_maps: 1,
            starts: QUICK_STARTS,
            robot_counts: vec![1, 3],
        }
    }

    /// The held-out indices of each experiment's generated maps.
    fn generated(&self, experiment: Experiment) -> std::ops::Range<usize> {
        match experiment {
            Experiment::Distance => 0..self.distance_maps,
            Experiment::Time => 0..self.time_maps,
            Experiment::Comm => self.comm_map_offset..self.comm_map_offset + self.comm_maps,
            Experiment::Scaling => 0..self.scaling_maps,
        }
    }
}

/// The spec of held-out generated map `k`: seeds from [`EVAL_SEED_BASE`] (never drawn in
/// training), families alternating office, house.
pub fn held_out_spec(k: usize) -> String {
    let family = HELD_OUT_FAMILIES[k % HELD_OUT_FAMILIES.len()];
    format!("gen:{family}:seed={}", EVAL_SEED_BASE + k as u64)
}

/// A map of the suite with its id in tables and plots.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapEntry {
    /// The id shown in tables and figures: extra maps first, then held-out map `k` as
    /// `extra + k`.
    pub id: usize,
    /// Map spec.
    pub spec: String,
}

/// Everything the plan is built from.
#[derive(Debug, Clone)]
pub struct PlanInput {
    /// Experiment sizes.
    pub sizes: PlanSizes,
    /// Available policies of the distance, time and scaling experiments.
    pub policies: Vec<PolicyKind>,
    /// Available policies of the communication experiment.
    pub comm_policies: Vec<PolicyKind>,
    /// Team size of the distance, time and communication experiments.
    pub robots: u32,
    /// Extra maps (`--maps`), added to every experiment before the generated ones.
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
        for experiment in Experiment::ALL {
            let mut list: Vec<MapEntry> = all_maps[..extra].to_vec();
            for k in input.sizes.generated(experiment) {
                let entry = MapEntry {
                    id: extra + k,
                    spec: held_out_spec(k),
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
        for experiment in Experiment::ALL {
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
            Experiment::Scaling => (&input.policies, &lc_full, &input.sizes.robot_counts),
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
