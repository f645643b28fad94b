//! The evaluation suites as data. A [`SuiteDef`] says which experiments a suite runs on
//! which of its maps, how big its plan is (full and `--quick`) and how long an episode may
//! last; the tables and figures it produces are those of its experiments
//! ([`Experiment::table_file`], [`Experiment::figure_file`]). `paper`, `real` and
//! `validation` are three values of that type: the plan builder, the runner and the report
//! read nothing else.

use super::plan::{Experiment, ExperimentMaps, PlanSizes};
use serde::{Deserialize, Serialize};
use shared::config::{
    EVAL_SEED_BASE, HELD_OUT_FAMILIES, MapDistribution, RECIPE_MAPS, SELECTION_SEED_BASE,
    VALIDATION_SEED_BASE, held_out_spec,
};

/// Which suite to run (`--suite`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Suite {
    /// The paper's four experiments of section IV on held-out generated maps: distance per
    /// map (Figure 2), time to 95 % (Table II), NC / CC / LC communication (Table III),
    /// scaling with 1 to 6 robots (Figure 3).
    Paper,
    /// Experiments 1 and 2 (distance per map, time to 95 %) on the real ROS and HouseExpo
    /// maps in maps/, each at a resolution that gives 100 to 500 cells a side, with tick
    /// limits that scale with the map's reachable area.
    Real,
    /// Experiments 1 and 2 on generated validation maps spanning the training recipe's
    /// distribution (never training maps, never held out): for choosing among checkpoints
    /// of several runs (seeds, recipes) on the same episodes.
    Validation,
}

impl Suite {
    /// Every suite, in `--help` order.
    pub const ALL: [Suite; 3] = [Suite::Paper, Suite::Real, Suite::Validation];

    /// What the suite is.
    pub fn definition(self) -> &'static SuiteDef {
        match self {
            Suite::Paper => &PAPER,
            Suite::Real => &REAL,
            Suite::Validation => &VALIDATION,
        }
    }
}

/// One evaluation suite.
#[derive(Debug, Clone, PartialEq)]
pub struct SuiteDef {
    /// Its `--suite` name, also in `settings.json` and `eval.json`.
    pub name: &'static str,
    /// What it reproduces, for the report's title.
    pub title: &'static str,
    /// Where its maps come from: map `k` of the suite.
    pub maps: SuiteMaps,
    /// The plan without `--quick`.
    pub full: PlanSizes,
    /// The plan with `--quick` (CI and demos).
    pub quick: PlanSizes,
    /// How long an episode may last.
    pub limits: EpisodeLimits,
    /// Why the limits are what they are, for the report (empty: nothing to add).
    pub limits_note: &'static str,
}

impl SuiteDef {
    /// The plan sizes with or without `--quick`.
    pub fn sizes(&self, quick: bool) -> &PlanSizes {
        if quick { &self.quick } else { &self.full }
    }

    /// The experiments the suite reports, in report order.
    pub fn experiments(&self) -> impl Iterator<Item = Experiment> + '_ {
        self.full.experiments.iter().map(|e| e.experiment)
    }
}

/// Where a suite's maps come from.
#[derive(Debug, Clone, PartialEq)]
pub enum SuiteMaps {
    /// Held-out generated floor plans: map `k` is [`held_out_spec`]`(k)`, a seed that
    /// training and validation never draw.
    HeldOut,
    /// Map files of the repository, map `k` the `k`-th file at its resolution. They are
    /// test data: nothing in training or checkpoint selection reads them.
    Files(&'static [MapFile]),
    /// Generated maps spanning a training distribution: map `k` is the `k`-th of the `n`
    /// validation specs of `dist` ([`MapDistribution::validation_specs`]) with map seeds
    /// from `seed_base`.
    Drawn {
        /// The distribution (`dme train --maps` syntax).
        dist: &'static str,
        /// Map seed of map 0.
        seed_base: u64,
        /// How many maps span it.
        n: u32,
    },
}

impl SuiteMaps {
    /// The spec of map `k`; `None` past the end of a file list.
    pub fn spec(&self, k: usize) -> Option<String> {
        match self {
            SuiteMaps::HeldOut => Some(held_out_spec(k)),
            SuiteMaps::Files(files) => files.get(k).map(MapFile::spec),
            SuiteMaps::Drawn { dist, seed_base, n } => MapDistribution::parse(dist)
                .ok()?
                .validation_specs(*seed_base, *n)
                .into_iter()
                .nth(k),
        }
    }

    /// One sentence on what map `k` is, for `--help` and the report.
    pub fn describe(&self) -> String {
        match self {
            SuiteMaps::HeldOut => format!(
                "held-out generated floor plans: map k is gen:{}:seed={EVAL_SEED_BASE}+k for even k, gen:{}:seed={EVAL_SEED_BASE}+k for odd k (training only draws seeds below {EVAL_SEED_BASE}, validation seeds from {VALIDATION_SEED_BASE})",
                HELD_OUT_FAMILIES[0], HELD_OUT_FAMILIES[1]
            ),
            SuiteMaps::Drawn { dist, seed_base, n } => format!(
                "{n} generated validation floor plans spanning {dist} (families in turn; sides, resolutions and realism levels spread over their ranges), map k with seed {seed_base}+k: validation seeds, which training never draws and no run's own validation uses (those start at {VALIDATION_SEED_BASE}), disjoint from the held-out maps (seeds from {EVAL_SEED_BASE})"
            ),
            SuiteMaps::Files(_) => "the real maps in maps/ (sources and licences in maps/README.md), smallest reachable area first, each loaded at the resolution in its spec so that a side has 100 to 500 cells; they are test data, which nothing in training or checkpoint selection reads".to_string(),
        }
    }
}

/// A map file of a suite and the resolution it is loaded at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFile {
    /// Path relative to the repository root (and to the current directory when `dme eval`
    /// runs in a checkout).
    pub path: &'static str,
    /// Metres per cell it is resampled to.
    pub resolution: f64,
}

impl MapFile {
    /// Its map spec, `PATH:resolution=R`.
    pub fn spec(&self) -> String {
        format!("{}:resolution={}", self.path, self.resolution)
    }
}

/// How long an episode of a suite may last; it also ends at 95 % coverage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeLimits {
    /// The tick limit.
    pub ticks: TickLimit,
    /// The round limit of the rounds schedule; `None` for none.
    pub max_rounds: Option<u32>,
}

/// The tick limit of a suite's episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TickLimit {
    /// The same on every map.
    Fixed(u64),
    /// `ceil(B x reachable cells)` ticks on each map, with B this budget.
    PerReachableCell(f64),
}

/// The round limit given to an episode without one: a round lasts at least one tick, so
/// it can never end an episode before its tick limit does.
pub const NO_ROUND_LIMIT: u32 = u32::MAX;

/// The limits of the episodes on one map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Limits {
    /// Tick limit.
    pub max_ticks: u64,
    /// Round limit ([`NO_ROUND_LIMIT`] for none).
    pub max_rounds: u32,
}

impl EpisodeLimits {
    /// The limits on a map with `reachable_cells` reachable free cells.
    pub fn on_map(&self, reachable_cells: usize) -> Limits {
        let max_ticks = match self.ticks {
            TickLimit::Fixed(ticks) => ticks,
            TickLimit::PerReachableCell(budget) => {
                ((budget * reachable_cells as f64).ceil() as u64).max(1)
            }
        };
        Limits {
            max_ticks,
            max_rounds: self.max_rounds.unwrap_or(NO_ROUND_LIMIT),
        }
    }

    /// True if the tick limit differs from map to map.
    pub fn per_map(&self) -> bool {
        matches!(self.ticks, TickLimit::PerReachableCell(_))
    }

    /// The limits in words: `at most 100 rounds and 20000 ticks`, or `at most
    /// max_ticks = ceil(0.5 x reachable cells) ticks and no round limit`.
    pub fn describe(&self) -> String {
        let ticks = match self.ticks {
            TickLimit::Fixed(ticks) => format!("{ticks} ticks"),
            TickLimit::PerReachableCell(budget) => {
                format!("max_ticks = ceil({budget} x reachable cells) ticks")
            }
        };
        match self.max_rounds {
            Some(rounds) => format!("at most {rounds} rounds and {ticks}"),
            None => format!("at most {ticks} and no round limit"),
        }
    }
}

/// The paper suite: the paper's four experiments (section IV) on held-out generated maps,
/// 10 maps for distance, 20 for time (a superset, so the distance episodes are shared), 10
/// other maps for communication, 10 maps with 1 to 6 robots for scaling, 10 start
/// configurations each; the paper's 100 rounds, and 20000 ticks.
pub static PAPER: SuiteDef = SuiteDef {
    name: "paper",
    title: "the paper's experiments (section IV)",
    maps: SuiteMaps::HeldOut,
    full: PlanSizes {
        experiments: &[
            ExperimentMaps {
                experiment: Experiment::Distance,
                maps: 0..10,
            },
            ExperimentMaps {
                experiment: Experiment::Time,
                maps: 0..20,
            },
            ExperimentMaps {
                experiment: Experiment::Comm,
                maps: 20..30,
            },
            ExperimentMaps {
                experiment: Experiment::Scaling,
                maps: 0..10,
            },
        ],
        starts: 10,
        robot_counts: &[1, 2, 3, 4, 5, 6],
    },
    quick: PlanSizes {
        experiments: &[
            ExperimentMaps {
                experiment: Experiment::Distance,
                maps: 0..2,
            },
            ExperimentMaps {
                experiment: Experiment::Time,
                maps: 0..2,
            },
            ExperimentMaps {
                experiment: Experiment::Comm,
                maps: 2..3,
            },
            ExperimentMaps {
                experiment: Experiment::Scaling,
                maps: 0..1,
            },
        ],
        starts: 2,
        robot_counts: &[1, 3],
    },
    limits: EpisodeLimits {
        ticks: TickLimit::Fixed(20_000),
        max_rounds: Some(100),
    },
    limits_note: "",
};

/// Experiments 1 and 2 (distance and time, the same episodes) on suite maps `0..n`.
const fn distance_and_time(n: usize) -> [ExperimentMaps; 2] {
    [
        ExperimentMaps {
            experiment: Experiment::Distance,
            maps: 0..n,
        },
        ExperimentMaps {
            experiment: Experiment::Time,
            maps: 0..n,
        },
    ]
}

/// The `--quick` plan of the real and validation suites: their first 2 maps x 2 starts.
const QUICK_TWO_MAPS: PlanSizes = PlanSizes {
    experiments: &distance_and_time(2),
    starts: 2,
    robot_counts: &[],
};

/// Ticks per reachable cell the real suite gives an episode (B in
/// `max_ticks = ceil(B x reachable cells)`).
///
/// Measured with `dme explore --map SPEC --policy P --schedule rounds --episode S
/// --max-ticks 400000 --max-rounds 4000000` for every map of [`REAL_MAPS`], every classic
/// method P (rf, nf, nf-sector, utility) and the default starts S = 0..9 (seed 1, 3 robots,
/// LC): all 240 episodes reached 95 %, the slowest after 0.291 ticks per reachable cell
/// (nf-sector on intel_lab, 13090 ticks; rf's worst there was 0.228, on willow_garage 0.147,
/// on the four smaller maps at most 0.065). B = 0.5 leaves a margin of 1.7x over that
/// slowest episode (the shipped learned policies' slowest was 0.367, maddpg on intel_lab),
/// and is close to the paper suite's 20000 ticks on its 36 000-cell generated maps (0.56).
/// nf needed up to 434 rounds on intel_lab, which the paper's 100-round limit would have
/// cut off: hence no round limit.
pub const REAL_TICKS_PER_CELL: f64 = 0.5;

/// The real maps, smallest reachable area first (so that `--quick` takes the two smallest),
/// each at the resolution that gives 100 to 500 cells a side: the ROS maps at their own
/// 0.05 m except intel_lab (684x655 cells at 0.05 m, 341x317 at 0.1) and willow_garage
/// (1111x971 at 0.05 m, 372x325 at 0.15; at 0.1 it would be 555 cells wide), the HouseExpo
/// plans at the loader's default 0.05 m.
pub const REAL_MAPS: [MapFile; 6] = [
    // 113x106 cells, 7895 reachable: the TurtleBot3 arena.
    MapFile {
        path: "maps/ros/turtlebot3_world.yaml",
        resolution: 0.05,
    },
    // 205x165 cells, 22845 reachable.
    MapFile {
        path: "maps/houseexpo/0004d52d1aeeb8ae6de39d6bd993e992.json",
        resolution: 0.05,
    },
    // 341x317 cells, 44913 reachable.
    MapFile {
        path: "maps/ros/intel_lab.yaml",
        resolution: 0.1,
    },
    // 230x219 cells, 46897 reachable.
    MapFile {
        path: "maps/houseexpo/0a1b29dba355df2ab02630133187bfab.json",
        resolution: 0.05,
    },
    // 376x224 cells, 62316 reachable.
    MapFile {
        path: "maps/ros/aws_small_house.yaml",
        resolution: 0.05,
    },
    // 372x325 cells, 84272 reachable.
    MapFile {
        path: "maps/ros/willow_garage_gazebo.yaml",
        resolution: 0.15,
    },
];

/// The real suite: the paper's distance and time experiments (1 and 2, the same episodes)
/// on every real map, 10 start configurations each; `--quick` plays the two smallest maps
/// with 2 starts.
pub static REAL: SuiteDef = SuiteDef {
    name: "real",
    title: "experiments 1 and 2 on real maps",
    maps: SuiteMaps::Files(&REAL_MAPS),
    full: PlanSizes {
        experiments: &distance_and_time(REAL_MAPS.len()),
        starts: 10,
        robot_counts: &[],
    },
    quick: QUICK_TWO_MAPS,
    limits: EpisodeLimits {
        ticks: TickLimit::PerReachableCell(REAL_TICKS_PER_CELL),
        max_rounds: None,
    },
    limits_note: "B = 0.5: with 3 robots from the default starts, every classic method (rf, nf, nf-sector, utility) reached 95 % on every one of these maps within 0.29 ticks per reachable cell (nf-sector on intel_lab; `REAL_TICKS_PER_CELL` in src/cmd/eval/suite.rs), a margin of 1.7x; there is no round limit because nf needs up to 434 rounds on intel_lab, which the paper's 100 would cut off",
};

/// Maps of the validation suite.
pub const VALIDATION_MAPS: u32 = 40;

/// The validation suite: experiments 1 and 2 (the same episodes) on [`VALIDATION_MAPS`]
/// generated maps spanning the training recipe's distribution, 5 start configurations
/// each, with the real suite's limits (a tick budget per reachable cell, no round limit)
/// so that no method is cut off on the largest maps. Every candidate checkpoint meets the
/// same 100 episodes, unlike the validation inside `dme train`, whose start poses follow
/// the run's seed.
pub static VALIDATION: SuiteDef = SuiteDef {
    name: "validation",
    title: "experiments 1 and 2 on generated validation maps, to select checkpoints",
    maps: SuiteMaps::Drawn {
        dist: RECIPE_MAPS,
        seed_base: SELECTION_SEED_BASE,
        n: VALIDATION_MAPS,
    },
    full: PlanSizes {
        experiments: &distance_and_time(VALIDATION_MAPS as usize),
        starts: 5,
        robot_counts: &[],
    },
    quick: QUICK_TWO_MAPS,
    limits: EpisodeLimits {
        ticks: TickLimit::PerReachableCell(REAL_TICKS_PER_CELL),
        max_rounds: None,
    },
    limits_note: "the real suite's budget (B = 0.5, no round limit), so that no method is cut off on the largest generated maps either",
};
