//! Unit tests of `dme eval`: the suites' plans (and the real maps they load), CSV rows and
//! resume, statistics against hand-computed values, rankings, Markdown bolding.

use super::aggregate::{Lookup, Ranking, Results};
use super::args::EvalArgs;
use super::plan::{Experiment, Plan, PlanInput, PlanSizes, RowKey, RunKey};
use super::report::{TableCell, bold_smallest, markdown_table, short_name};
use super::rows::{self, Metrics, Outcome, Row, format_record, parse_record};
use super::setup::{Setup, check_maps};
use super::suite::{
    NO_ROUND_LIMIT, REAL_MAPS, REAL_TICKS_PER_CELL, Suite, SuiteMaps, VALIDATION_MAPS,
};
use crate::stats::{Summary, reduction, t_975};
use shared::config::{
    CommModel, MAX_EVAL_MAPS, MapDistribution, MapEncoding, PolicyKind, RECIPE_MAPS,
    SELECTION_SEED_BASE, VALIDATION_SEED_BASE, held_out_spec,
};
use shared::map::MapSpec;

const BASELINES: [PolicyKind; 4] = [
    PolicyKind::Rf,
    PolicyKind::Nf,
    PolicyKind::Utility,
    PolicyKind::NfSector,
];
const ALL_SIX: [PolicyKind; 6] = super::args::DEFAULT_POLICIES;

fn paper_quick() -> PlanSizes {
    Suite::Paper.definition().quick.clone()
}

fn paper_full() -> PlanSizes {
    Suite::Paper.definition().full.clone()
}

fn input(sizes: PlanSizes, policies: &[PolicyKind], comm: &[PolicyKind]) -> PlanInput {
    PlanInput {
        suite: Suite::Paper,
        sizes,
        policies: policies.to_vec(),
        comm_policies: comm.to_vec(),
        robots: 3,
        extra_maps: Vec::new(),
    }
}

#[track_caller]
fn check_plan(plan_input: PlanInput, episodes: usize, rows: usize) {
    let plan = Plan::build(plan_input);
    assert_eq!(
        (plan.episodes.len(), plan.n_rows()),
        (episodes, rows),
        "(episodes, rows)"
    );
}

#[test]
fn quick_plan_without_checkpoints_runs_34_episodes_for_58_rows() {
    check_plan(input(paper_quick(), &BASELINES, &[PolicyKind::Nf]), 34, 58);
}

#[test]
fn quick_plan_with_both_checkpoints_stays_under_60_episodes() {
    check_plan(
        input(
            paper_quick(),
            &ALL_SIX,
            &[PolicyKind::DmeDrl, PolicyKind::Nf],
        ),
        56,
        92,
    );
}

#[test]
fn full_plan_sizes_match_the_help_text() {
    check_plan(
        input(paper_full(), &BASELINES, &[PolicyKind::Nf]),
        3300,
        4100,
    );
    check_plan(
        input(
            paper_full(),
            &ALL_SIX,
            &[PolicyKind::DmeDrl, PolicyKind::Nf],
        ),
        5200,
        6400,
    );
}

#[test]
fn shared_episodes_are_attributed_to_every_experiment_that_needs_them() {
    let plan = Plan::build(input(paper_quick(), &[PolicyKind::Nf], &[]));
    let first = &plan.episodes[0];
    assert_eq!(first.run.map, held_out_spec(0));
    assert_eq!(first.run.robots, 3);
    assert_eq!(
        first.experiments,
        vec![Experiment::Distance, Experiment::Time, Experiment::Scaling]
    );
    let one_robot = plan
        .episodes
        .iter()
        .find(|e| e.run.robots == 1)
        .expect("the quick scaling experiment has a 1-robot team");
    assert_eq!(one_robot.experiments, vec![Experiment::Scaling]);
}

#[test]
fn extra_maps_come_first_in_every_experiment_and_held_out_maps_alternate_families() {
    let mut plan_input = input(paper_quick(), &[PolicyKind::Nf], &[PolicyKind::Nf]);
    plan_input.extra_maps = vec!["maps/ros/intel_lab.yaml".to_string()];
    let plan = Plan::build(plan_input);
    for experiment in Experiment::ALL {
        assert_eq!(plan.maps[&experiment][0].spec, "maps/ros/intel_lab.yaml");
        assert_eq!(plan.maps[&experiment][0].id, 0);
    }
    let comm: Vec<&str> = plan.maps[&Experiment::Comm]
        .iter()
        .map(|m| m.spec.as_str())
        .collect();
    assert_eq!(comm, ["maps/ros/intel_lab.yaml", "gen:office:seed=1000002"]);
    assert_eq!(held_out_spec(1), "gen:house:seed=1000001");
    let ids: Vec<usize> = plan.all_maps.iter().map(|m| m.id).collect();
    assert_eq!(ids, [0, 1, 2, 3]);
}

fn metrics(distance_m: f64, ticks: u64, reached_95: bool, bytes_total: u64) -> Metrics {
    Metrics {
        explored_fraction: if reached_95 { 0.95 } else { 0.5 },
        reached_95,
        ticks,
        distance_cells: distance_m * 20.0,
        distance_m,
        bytes_map: bytes_total,
        bytes_position: 0,
        bytes_total,
        messages_map: 3,
        messages_position: 4,
        overlap: 0.125,
        decisions: 9,
        rounds: 7,
        end_reason: "coverage".to_string(),
        failed_robots: 0,
        wall_time_s: 0.25,
    }
}

fn run_key(map: &str, policy: PolicyKind, start: u32) -> RunKey {
    RunKey {
        map: map.to_string(),
        policy,
        comm: CommModel::Lc,
        encoding: MapEncoding::Full,
        robots: 3,
        start,
    }
}

fn ok_row(experiment: Experiment, run: RunKey, m: Metrics) -> Row {
    Row {
        key: RowKey { experiment, run },
        seed: 1,
        outcome: Outcome::Ok(m),
    }
}

/// A finished episode of `experiment` (3 robots, LC) that reached 95 % after walking
/// `distance_m`.
fn walked(
    experiment: Experiment,
    map: &str,
    policy: PolicyKind,
    start: u32,
    distance_m: f64,
) -> Row {
    ok_row(
        experiment,
        run_key(map, policy, start),
        metrics(distance_m, 100, true, 0),
    )
}

#[track_caller]
fn check_record(fields: &[&str], line: &str) {
    let fields: Vec<String> = fields.iter().map(|f| f.to_string()).collect();
    assert_eq!(format_record(&fields), line);
    assert_eq!(parse_record(line).expect("parses"), fields);
}

#[test]
fn csv_fields_with_commas_and_quotes_round_trip() {
    check_record(&["a", "b", ""], "a,b,");
    check_record(&["x,y", "say \"hi\""], "\"x,y\",\"say \"\"hi\"\"\"");
    check_record(&[""], "");
    assert!(parse_record("\"open").is_err());
}

#[test]
fn rows_round_trip_through_csv_fields() {
    let ok = ok_row(
        Experiment::Scaling,
        run_key("maps/a,b.yaml", PolicyKind::NfSector, 4),
        metrics(86.5625, 785, true, 1_126_000),
    );
    let failed = Row {
        key: RowKey {
            experiment: Experiment::Comm,
            run: RunKey {
                comm: CommModel::Cc,
                encoding: MapEncoding::Delta,
                ..run_key("gen:house:seed=1000001", PolicyKind::DmeDrl, 0)
            },
        },
        seed: 7,
        outcome: Outcome::Failed("the world server failed\nsee above, \"really\"".to_string()),
    };
    for row in [ok, failed] {
        let line = format_record(&row.to_fields());
        assert_eq!(row.to_fields().len(), rows::HEADER.len());
        let back = Row::from_fields(&parse_record(&line).expect("parses")).expect("row");
        match (&row.outcome, &back.outcome) {
            (Outcome::Failed(_), Outcome::Failed(e)) => {
                assert_eq!(e, "the world server failed | see above, \"really\"");
                assert_eq!(back.key, row.key);
            }
            _ => assert_eq!(back, row),
        }
    }
}

#[test]
fn resume_skips_done_rows_copies_shared_episodes_and_retries_failures() {
    let plan = Plan::build(input(paper_quick(), &[PolicyKind::Nf], &[]));
    let first = plan.episodes[0].run.clone();
    let second = plan.episodes[1].run.clone();
    let existing = vec![
        // Done for distance only: time and scaling get copies.
        ok_row(
            Experiment::Distance,
            first.clone(),
            metrics(10.0, 100, true, 5),
        ),
        // Failed: runs again.
        Row {
            key: RowKey {
                experiment: Experiment::Distance,
                run: second.clone(),
            },
            seed: 1,
            outcome: Outcome::Failed("boom".to_string()),
        },
    ];
    let work = rows::resume(&plan.episodes, &existing);
    assert_eq!(work.done, 1);
    let copied: Vec<Experiment> = work.to_copy.iter().map(|r| r.key.experiment).collect();
    assert_eq!(copied, [Experiment::Time, Experiment::Scaling]);
    assert!(work.to_copy.iter().all(|r| r.key.run == first));
    assert_eq!(work.to_run.len(), plan.episodes.len() - 1);
    assert_eq!(work.to_run[0].run, second);
    let nothing_yet = rows::resume(&plan.episodes, &[]);
    assert_eq!(nothing_yet.to_run.len(), plan.episodes.len());
}

#[test]
fn latest_row_per_key_prefers_success_over_a_later_failure() {
    let run = run_key("m", PolicyKind::Nf, 0);
    let good = ok_row(Experiment::Time, run.clone(), metrics(1.0, 10, true, 0));
    let bad = Row {
        outcome: Outcome::Failed("late".to_string()),
        ..good.clone()
    };
    let newer = ok_row(Experiment::Time, run, metrics(2.0, 20, true, 0));
    let latest = rows::latest_by_key(&[good.clone(), bad.clone()]);
    assert_eq!(latest[&good.key], good);
    let latest = rows::latest_by_key(&[bad, good.clone(), newer.clone()]);
    assert_eq!(latest[&good.key], newer);
}

#[test]
fn a_partial_last_line_is_cut_off_and_appending_continues_cleanly() {
    let dir = std::env::temp_dir().join(format!("dme-eval-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("episodes.csv");
    let _ = std::fs::remove_file(&path);
    let row = ok_row(
        Experiment::Distance,
        run_key("m", PolicyKind::Rf, 1),
        metrics(3.5, 40, false, 9),
    );
    {
        let mut writer = rows::CsvWriter::open(&path).expect("open");
        writer.append(&row).expect("append");
    }
    let mut text = std::fs::read_to_string(&path).expect("read");
    text.push_str("distance,m,nf,lc,fu");
    std::fs::write(&path, &text).expect("write");
    let loaded = rows::load(&path).expect("load");
    assert!(loaded.truncated_tail);
    assert_eq!(loaded.rows, vec![row.clone()]);
    {
        let mut writer = rows::CsvWriter::open(&path).expect("reopen");
        writer.append(&row).expect("append");
    }
    let loaded = rows::load(&path).expect("load again");
    assert!(!loaded.truncated_tail);
    assert!(loaded.bad_lines.is_empty());
    assert_eq!(loaded.rows.len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[track_caller]
fn check_close(got: f64, want: f64) {
    assert!((got - want).abs() < 1e-6, "got {got}, want {want}");
}

#[test]
fn summary_matches_hand_computed_mean_sd_and_t_interval() {
    // numpy: x = [1, 2, 3, 4]; x.mean() = 2.5; x.std(ddof=1) = 1.2909944487358056;
    // with the tabulated t(0.975, 3) = 3.1824: 3.1824 * 1.2909944487358056 / 2
    // = 2.054230366828414 (scipy's exact t gives 2.0542602568, 3e-5 away).
    let s = Summary::of(&[1.0, 2.0, 3.0, 4.0]).expect("non-empty");
    assert_eq!(s.n, 4);
    check_close(s.mean, 2.5);
    check_close(s.sd, 1.290_994_448_7);
    check_close(s.ci95.expect("n >= 2"), 2.054_230_366_8);

    let one = Summary::of(&[7.0]).expect("non-empty");
    assert_eq!((one.mean, one.sd, one.ci95), (7.0, 0.0, None));
    assert_eq!(Summary::of(&[]), None);
}

#[test]
fn t_quantiles_match_the_table_and_the_expansion_beyond_it() {
    check_close(t_975(1), 12.7062);
    check_close(t_975(9), 2.2622);
    check_close(t_975(30), 2.0423);
    // scipy.stats.t.ppf(0.975, 31) = 2.0395134464; ppf(0.975, 99) = 1.9842169516
    assert!((t_975(31) - 2.039_513_446_4).abs() < 1e-5);
    assert!((t_975(99) - 1.984_216_951_6).abs() < 1e-6);
    assert!(t_975(0).is_infinite());
}

/// The paper's figures the reports quote next to ours are what the report's own formulas
/// give on the paper's Table III averages (CC 0.211 MB, LC 0.047 MB; distance CC 1124.5,
/// LC 1245.7): the constants and the formulas agree.
#[test]
fn the_quoted_paper_comm_figures_follow_from_its_table_iii_by_our_formulas() {
    use super::report::{PAPER_LC_EXTRA_DISTANCE, PAPER_LC_SAVED};
    let saved = reduction(0.047, 0.211).expect("cc > 0");
    check_close((saved * 1e4).round() / 1e4, PAPER_LC_SAVED);
    let extra = -reduction(1245.7, 1124.5).expect("cc > 0");
    check_close((extra * 1e4).round() / 1e4, PAPER_LC_EXTRA_DISTANCE);
}

#[test]
fn ranking_averages_common_maps_counts_wins_and_reduces_against_the_second() {
    let policies = [PolicyKind::DmeDrl, PolicyKind::Rf, PolicyKind::Nf];
    let per_map = vec![
        vec![Some(90.0), Some(120.0), Some(100.0)],
        vec![Some(110.0), Some(120.0), Some(100.0)],
        // Not common: rf has no value here.
        vec![Some(1.0), None, Some(500.0)],
    ];
    let r = Ranking::of(&policies, &per_map);
    assert_eq!(r.common_maps, 2);
    assert_eq!(
        r.averages,
        vec![
            (PolicyKind::DmeDrl, 100.0),
            (PolicyKind::Nf, 100.0),
            (PolicyKind::Rf, 120.0)
        ]
    );
    assert_eq!(
        r.wins,
        vec![
            (PolicyKind::DmeDrl, 1),
            (PolicyKind::Rf, 0),
            (PolicyKind::Nf, 1)
        ]
    );
    check_close(r.reduction.expect("two methods"), 0.0);

    let r = Ranking::of(&policies[..2], &per_map[..1]);
    check_close(r.reduction.expect("two methods"), 1.0 - 90.0 / 120.0);
    assert_eq!(r.best_two(), Some((PolicyKind::DmeDrl, PolicyKind::Rf)));
}

#[test]
fn the_smallest_shown_value_is_bold_and_ties_are_all_bold() {
    let cells = bold_smallest(
        vec!["1.04".into(), "1.0".into(), "–".into(), "2.0".into()],
        &[Some(1.04), Some(0.96), None, Some(2.0)],
        1,
    );
    let bold: Vec<bool> = cells.iter().map(|c| c.bold).collect();
    // 1.04 and 0.96 both show as 1.0.
    assert_eq!(bold, [true, true, false, false]);
    let table = markdown_table(
        &["Map".to_string(), "nf".to_string()],
        &[vec![TableCell::plain("0"), cells[0].clone()]],
    );
    assert_eq!(table, "| Map | nf |\n| --- | --- |\n| 0 | **1.04** |\n");
}

#[test]
fn short_names_of_generated_and_file_maps() {
    assert_eq!(
        short_name("gen:office:seed=1000000:size=200x200", "whatever"),
        "office 1000000"
    );
    assert_eq!(
        short_name("maps/ros/intel_lab.yaml", "intel_lab"),
        "intel_lab"
    );
    assert_eq!(
        short_name(
            "maps/houseexpo/0004d52d1aeeb8ae6de39d6bd993e992.json:resolution=0.05",
            "0004d52d1aeeb8ae6de39d6bd993e992"
        ),
        "houseexpo 0004d52d"
    );
}

#[test]
fn time_only_counts_episodes_that_reached_95_percent() {
    let plan = Plan::build(input(paper_quick(), &[PolicyKind::Nf, PolicyKind::Rf], &[]));
    let map = held_out_spec(0);
    let rows = vec![
        ok_row(
            Experiment::Time,
            run_key(&map, PolicyKind::Nf, 0),
            metrics(1.0, 100, true, 0),
        ),
        ok_row(
            Experiment::Time,
            run_key(&map, PolicyKind::Nf, 1),
            metrics(1.0, 900, false, 0),
        ),
        ok_row(
            Experiment::Time,
            run_key(&map, PolicyKind::Rf, 0),
            metrics(1.0, 300, true, 0),
        ),
        ok_row(
            Experiment::Time,
            run_key(&map, PolicyKind::Rf, 1),
            metrics(1.0, 500, true, 0),
        ),
    ];
    let lookup = Lookup::new(&plan, rows::latest_by_key(&rows));
    let results = Results::compute(&lookup);
    let time = results
        .time
        .expect("the paper suite has the time experiment");
    let nf = &time.cells[0][0];
    assert_eq!((nf.reached, nf.finished), (1, 2));
    check_close(nf.summary.expect("one reached").mean, 100.0);
    let rf = &time.cells[0][1];
    check_close(rf.summary.expect("two reached").mean, 400.0);
    assert_eq!(
        time.not_reached,
        vec![(PolicyKind::Nf, 1), (PolicyKind::Rf, 0)]
    );
    // Map 1 has no rows, so the ranking rests on map 0 alone.
    let reached: Vec<(usize, usize)> = time
        .reached
        .iter()
        .map(|(_, r)| (r.reached, r.finished))
        .collect();
    assert_eq!(reached, [(1, 2), (2, 2)]);
    assert_eq!(time.ranking.common_maps, 1);
    check_close(time.ranking.reduction.expect("two"), 1.0 - 100.0 / 400.0);
}

fn settings_with(seed: u64, checkpoints: &[(&str, &str)]) -> super::setup::EpisodeSettings {
    super::setup::EpisodeSettings {
        format: super::setup::SETTINGS_FORMAT,
        suite: Suite::Paper,
        seed,
        schedule: shared::config::Schedule::Rounds,
        max_ticks: Some(20_000),
        ticks_per_reachable_cell: None,
        max_rounds: Some(100),
        d1: 20.0,
        d2: 60.0,
        comm_period: 20,
        coverage_target: 0.95,
        sensor: shared::sensor::SensorConfig::default(),
        checkpoints: checkpoints
            .iter()
            .map(|(policy, hash)| {
                (
                    policy.to_string(),
                    super::setup::CheckpointId {
                        path: format!("/ckpt/{policy}"),
                        weights_fnv1a64: hash.to_string(),
                    },
                )
            })
            .collect(),
    }
}

#[test]
fn resuming_accepts_the_same_weights_found_at_another_path() {
    let theirs = settings_with(1, &[("maddpg", "aa")]);
    let mut ours = theirs.clone();
    for id in ours.checkpoints.values_mut() {
        id.path = "assets/checkpoints/maddpg".to_string();
    }
    assert_eq!(super::resume::merge_settings(&theirs, &ours), Ok(ours));
}

#[test]
fn resuming_accepts_a_new_checkpoint_but_not_a_changed_one_or_another_seed() {
    let old = settings_with(1, &[("maddpg", "aa")]);
    let with_new = settings_with(1, &[("maddpg", "aa"), ("dme-drl", "bb")]);
    let merged = super::resume::merge_settings(&old, &with_new).expect("a new policy is fine");
    assert_eq!(merged.checkpoints.len(), 2);
    assert_eq!(
        super::resume::merge_settings(&with_new, &old),
        Ok(with_new.clone())
    );

    let changed = settings_with(1, &[("maddpg", "cc")]);
    let why = super::resume::merge_settings(&old, &changed).expect_err("changed weights");
    assert!(why.contains("maddpg checkpoint"), "{why}");

    let why = super::resume::merge_settings(&old, &settings_with(2, &[])).expect_err("other seed");
    assert_eq!(why, "seed: 1 there, 2 now");
}

#[test]
fn methods_are_compared_with_nf_over_the_same_episodes_only() {
    let plan = Plan::build(input(paper_quick(), &[PolicyKind::Nf, PolicyKind::Rf], &[]));
    let map = plan.maps[&Experiment::Scaling][0].spec.clone();
    let row = |policy, start, d| walked(Experiment::Scaling, &map, policy, start, d);
    // rf has no result for start 1, so only start 0 pairs: nf 10 m, rf 8 m.
    let rows = vec![
        row(PolicyKind::Nf, 0, 10.0),
        row(PolicyKind::Nf, 1, 20.0),
        row(PolicyKind::Rf, 0, 8.0),
    ];
    let lookup = Lookup::new(&plan, rows::latest_by_key(&rows));
    let s = Results::compute(&lookup)
        .scaling
        .expect("the paper suite has the scaling experiment");
    let three = s
        .robot_counts
        .iter()
        .position(|&n| n == 3)
        .expect("the quick plan has 3 robots");
    assert!(
        s.vs_nf[three][0].is_none(),
        "nf is not compared with itself"
    );
    let rf = s.vs_nf[three][1].expect("one pair");
    assert_eq!(rf.saved.n, 1);
    check_close(rf.base_mean, 10.0);
    let (pct, ci) = rf.percent();
    check_close(pct, 20.0);
    assert!(ci.is_none());
    // Two pairs: savings 2 and 6 m over nf's 10 and 20 m.
    let rows = vec![
        row(PolicyKind::Nf, 0, 10.0),
        row(PolicyKind::Nf, 1, 20.0),
        row(PolicyKind::Rf, 0, 8.0),
        row(PolicyKind::Rf, 1, 14.0),
    ];
    let lookup = Lookup::new(&plan, rows::latest_by_key(&rows));
    let rf =
        Results::compute(&lookup).scaling.expect("scaling").vs_nf[three][1].expect("two pairs");
    let (pct, ci) = rf.percent();
    check_close(pct, 4.0 / 15.0 * 100.0);
    let half = t_975(1) * 8f64.sqrt() / 2f64.sqrt();
    check_close(ci.expect("two pairs"), half / 15.0 * 100.0);
}

/// `dme eval ARGS` as the command line parses them.
fn eval_args(args: &[&str]) -> EvalArgs {
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        eval: EvalArgs,
    }
    let argv = std::iter::once("eval").chain(args.iter().copied());
    <Cli as clap::Parser>::try_parse_from(argv)
        .expect("valid arguments")
        .eval
}

/// The plan `dme eval ARGS` would run.
fn plan_of(args: &[&str]) -> (Setup, Plan) {
    let setup = Setup::from_args(&eval_args(args)).expect("setup");
    let plan = Plan::build(setup.input.clone());
    (setup, plan)
}

#[test]
fn the_suite_flag_selects_different_plans() {
    let common = [
        "--out",
        "unused",
        "--policies",
        "nf,rf",
        "--comm-policies",
        "nf",
    ];
    let (_, paper) = plan_of(&[&["--suite", "paper"], &common[..]].concat());
    let (_, real) = plan_of(&[&["--suite", "real"], &common[..]].concat());
    let (_, default) = plan_of(&common);
    assert_eq!(
        default.episodes, paper.episodes,
        "paper is the default suite"
    );
    assert_eq!(paper.input.sizes.experiment_list(), Experiment::ALL);
    assert_eq!(
        real.input.sizes.experiment_list(),
        [Experiment::Distance, Experiment::Time]
    );
    assert!(paper.all_maps.iter().all(|m| m.spec.starts_with("gen:")));
    assert!(real.all_maps.iter().all(|m| m.spec.starts_with("maps/")));
    // Distance and time play the same episodes, so every real episode is reported twice.
    assert_eq!(
        (real.episodes.len(), real.n_rows()),
        (REAL_MAPS.len() * 10 * 2, REAL_MAPS.len() * 10 * 2 * 2)
    );
    assert!(
        real.input.comm_policies.is_empty(),
        "no communication experiment"
    );
}

#[test]
fn the_real_suite_plays_every_real_map_at_100_to_500_cells_a_side_with_tick_budgets() {
    let (setup, plan) = plan_of(&["--suite", "real", "--out", "unused", "--policies", "nf"]);
    let specs: Vec<String> = plan.all_maps.iter().map(|m| m.spec.clone()).collect();
    let want: Vec<String> = REAL_MAPS.iter().map(|f| f.spec()).collect();
    assert_eq!(specs, want);
    for file in REAL_MAPS {
        assert!(std::path::Path::new(file.path).is_file(), "{}", file.path);
    }
    let facts = check_maps(&plan, &setup).expect("every real map loads and holds 3 robots");
    let mut reachable = Vec::new();
    for m in &facts {
        for side in [m.width, m.height] {
            assert!((100..=500).contains(&side), "{}: {side} cells", m.spec);
        }
        let budget = (REAL_TICKS_PER_CELL * m.reachable_cells as f64).ceil() as u64;
        assert_eq!(m.limits.max_ticks, budget, "{}", m.spec);
        assert_eq!(m.limits.max_rounds, NO_ROUND_LIMIT, "{}", m.spec);
        assert_eq!(m.experiments, ["distance", "time"]);
        reachable.push(m.reachable_cells);
        let run = &plan
            .episodes
            .iter()
            .find(|e| e.map_id == m.id)
            .expect("episodes on every map")
            .run;
        let cfg = setup.episode_config(run, m.limits);
        assert_eq!((cfg.max_ticks, cfg.max_rounds), (budget, NO_ROUND_LIMIT));
    }
    assert!(
        reachable.windows(2).all(|w| w[0] <= w[1]),
        "smallest first, so --quick takes the smallest: {reachable:?}"
    );
    let (_, quick) = plan_of(&[
        "--suite",
        "real",
        "--quick",
        "--out",
        "unused",
        "--policies",
        "nf,rf",
    ]);
    let quick_maps: Vec<&str> = quick.all_maps.iter().map(|m| m.spec.as_str()).collect();
    assert_eq!(quick_maps, [want[0].as_str(), want[1].as_str()]);
    assert_eq!((quick.episodes.len(), quick.n_rows()), (8, 16));
}

#[test]
fn fixed_limits_replace_the_real_suites_budget_when_given() {
    let args = [
        "--suite",
        "real",
        "--out",
        "unused",
        "--policies",
        "nf",
        "--max-ticks",
        "777",
        "--max-rounds",
        "9",
    ];
    let (setup, _) = plan_of(&args);
    let limits = setup.limits.on_map(1_000_000);
    assert_eq!((limits.max_ticks, limits.max_rounds), (777, 9));
    assert!(!setup.limits.per_map());
    assert_eq!(setup.settings.max_ticks, Some(777));
    assert_eq!(setup.settings.ticks_per_reachable_cell, None);
}

#[test]
fn suites_list_the_same_experiments_full_and_quick_within_their_maps() {
    for suite in Suite::ALL {
        let def = suite.definition();
        assert_eq!(
            def.full.experiment_list(),
            def.quick.experiment_list(),
            "{}",
            def.name
        );
        if let SuiteMaps::Files(files) = def.maps {
            assert!(def.full.n_suite_maps() <= files.len(), "{}", def.name);
        }
        for sizes in [&def.full, &def.quick] {
            assert!(sizes.starts > 0);
            assert_eq!(
                sizes.has(Experiment::Scaling),
                !sizes.robot_counts.is_empty(),
                "{}: robot counts only with the scaling experiment",
                def.name
            );
        }
    }
}

#[test]
fn the_validation_suite_draws_generated_maps_no_run_trains_or_validates_on() {
    let maps = &Suite::Validation.definition().maps;
    let recipe = MapDistribution::parse(RECIPE_MAPS).expect("the recipe parses");
    let mut resolutions = Vec::new();
    for k in 0..VALIDATION_MAPS as usize {
        let spec = maps.spec(k).expect("a map per index");
        assert_eq!(
            maps.spec(k).as_deref(),
            Some(spec.as_str()),
            "deterministic"
        );
        let MapSpec::Generated(g) = MapSpec::parse(&spec).expect("a valid spec") else {
            panic!("{spec}: not generated");
        };
        assert_eq!(g.seed, SELECTION_SEED_BASE + k as u64, "{spec}");
        assert!(!recipe.contains_seed(g.seed), "{spec}: a training seed");
        let in_run = VALIDATION_SEED_BASE..VALIDATION_SEED_BASE + u64::from(MAX_EVAL_MAPS);
        assert!(
            !in_run.contains(&g.seed),
            "{spec}: an in-run validation seed"
        );
        assert_ne!(spec, held_out_spec(k));
        resolutions.push(g.resolution);
    }
    assert_eq!(maps.spec(VALIDATION_MAPS as usize), None);
    let range = recipe.resolution.expect("the recipe draws resolutions");
    let lo = resolutions.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = resolutions.iter().copied().fold(0.0, f64::max);
    assert_eq!((lo, hi), range, "the maps span the recipe's resolutions");
}

#[test]
fn the_plan_help_describes_every_suite_with_its_episode_counts() {
    let help = super::args::plan_help();
    let words = help.split_whitespace().collect::<Vec<_>>().join(" ");
    for needle in [
        "--suite paper",
        "--suite real",
        "--suite validation",
        "800 episodes, 1600 rows",
        "3300 episodes, 4100 rows",
        "5200 episodes, 6400 rows",
        "34 episodes, 58 rows",
        "56 episodes, 92 rows",
        "240 episodes, 480 rows",
        "360 episodes, 720 rows",
        "max_ticks = ceil(0.5 x reachable cells) ticks and no round limit",
        "at most 100 rounds and 20000 ticks",
    ] {
        assert!(words.contains(needle), "{needle:?} missing from:\n{help}");
    }
    for file in REAL_MAPS {
        assert!(help.contains(&file.spec()), "{}", file.spec());
    }
    assert!(
        help.lines().all(|l| l.chars().count() <= 92),
        "a line is longer than the help width:\n{help}"
    );
}

#[test]
fn settings_written_before_suites_resume_as_the_paper_suite() {
    // settings.json of docs/results/paper before suites existed (no suite, fixed limits).
    let old = r#"{
      "format": 1, "seed": 1, "schedule": "rounds", "max_ticks": 20000, "max_rounds": 100,
      "d1": 20.0, "d2": 60.0, "comm_period": 20, "coverage_target": 0.95,
      "sensor": { "range": 40, "beams": 360, "fov_deg": 360.0, "noise_std": 0.0 },
      "checkpoints": {}
    }"#;
    let theirs: super::setup::EpisodeSettings = serde_json::from_str(old).expect("parses");
    let (paper, _) = plan_of(&[
        "--out",
        "unused",
        "--policies",
        "nf",
        "--comm-policies",
        "nf",
    ]);
    assert_eq!(
        super::resume::merge_settings(&theirs, &paper.settings),
        Ok(paper.settings.clone())
    );
    let (real, _) = plan_of(&["--suite", "real", "--out", "unused", "--policies", "nf"]);
    let why = super::resume::merge_settings(&theirs, &real.settings).expect_err("other suite");
    for field in [
        "suite",
        "max_ticks",
        "max_rounds",
        "ticks_per_reachable_cell",
    ] {
        assert!(why.contains(field), "{field} in {why}");
    }
}

#[test]
fn distance_is_compared_with_nf_per_map_and_over_all_maps() {
    let plan = Plan::build(input(paper_quick(), &[PolicyKind::Nf, PolicyKind::Rf], &[]));
    let maps: Vec<String> = plan
        .maps_of(Experiment::Distance)
        .iter()
        .map(|m| m.spec.clone())
        .collect();
    let row = |map: &str, policy, start, d| walked(Experiment::Distance, map, policy, start, d);
    // Map 0: rf saves 2 m of 10 and 4 m of 20; map 1: rf walks 5 m more than nf's 10.
    let rows = vec![
        row(&maps[0], PolicyKind::Nf, 0, 10.0),
        row(&maps[0], PolicyKind::Nf, 1, 20.0),
        row(&maps[0], PolicyKind::Rf, 0, 8.0),
        row(&maps[0], PolicyKind::Rf, 1, 16.0),
        row(&maps[1], PolicyKind::Nf, 0, 10.0),
        row(&maps[1], PolicyKind::Rf, 0, 15.0),
    ];
    let lookup = Lookup::new(&plan, rows::latest_by_key(&rows));
    let d = Results::compute(&lookup).distance.expect("distance");
    assert!(
        d.vs_nf[0][0].is_none() && d.vs_nf_all[0].is_none(),
        "nf itself"
    );
    let (first, _) = d.vs_nf[0][1].expect("two pairs").percent();
    check_close(first, 6.0 / 30.0 * 100.0);
    let (second, ci) = d.vs_nf[1][1].expect("one pair").percent();
    check_close(second, -50.0);
    assert!(ci.is_none());
    let all = d.vs_nf_all[1].expect("three pairs");
    assert_eq!(all.saved.n, 3);
    check_close(all.percent().0, (2.0 + 4.0 - 5.0) / 40.0 * 100.0);
}

#[test]
fn dme_drl_is_compared_with_maddpg_over_the_same_episodes_without_nf() {
    let policies = [PolicyKind::DmeDrl, PolicyKind::Maddpg, PolicyKind::Rf];
    let plan = Plan::build(input(paper_quick(), &policies, &[]));
    let map = plan.maps[&Experiment::Scaling][0].spec.clone();
    let row = |policy, start, d| walked(Experiment::Scaling, &map, policy, start, d);
    // MADDPG 10 and 20 m, DME-DRL 9 and 16 m (start 2 has DME-DRL only: not a pair).
    let rows = vec![
        row(PolicyKind::Maddpg, 0, 10.0),
        row(PolicyKind::Maddpg, 1, 20.0),
        row(PolicyKind::DmeDrl, 0, 9.0),
        row(PolicyKind::DmeDrl, 1, 16.0),
        row(PolicyKind::DmeDrl, 2, 1.0),
    ];
    let lookup = Lookup::new(&plan, rows::latest_by_key(&rows));
    let s = Results::compute(&lookup).scaling.expect("scaling");
    assert!(
        s.vs_nf.iter().flatten().all(Option::is_none),
        "no nf, no comparison with it"
    );
    assert_eq!(s.head_to_head.len(), 1);
    let h = &s.head_to_head[0];
    assert_eq!((h.method, h.base), (PolicyKind::DmeDrl, PolicyKind::Maddpg));
    assert_eq!(h.rows.len(), s.robot_counts.len());
    let three = s
        .robot_counts
        .iter()
        .position(|&n| n == 3)
        .expect("the quick plan has 3 robots");
    let p = h.rows[three].expect("two pairs");
    assert_eq!(p.saved.n, 2);
    check_close(p.base_mean, 15.0);
    check_close(p.percent().0, 5.0 / 2.0 / 15.0 * 100.0);
    let ctx = super::report::TableContext {
        maps: &[],
        starts: 3,
        robots: 3,
    };
    let section = super::report::scaling_section(&s, 1, ctx);
    assert!(
        section.contains("dme-drl against maddpg") && section.contains("3 robots 16.7 ± "),
        "{section}"
    );

    let without = Plan::build(input(
        paper_quick(),
        &[PolicyKind::DmeDrl, PolicyKind::Rf],
        &[],
    ));
    let lookup = Lookup::new(&without, rows::latest_by_key(&rows));
    let s = Results::compute(&lookup).scaling.expect("scaling");
    assert!(s.head_to_head.is_empty(), "MADDPG did not run");
}

#[test]
fn the_distance_section_tabulates_each_methods_team_overlap() {
    let plan = Plan::build(input(paper_quick(), &[PolicyKind::Nf, PolicyKind::Rf], &[]));
    let map = plan.maps_of(Experiment::Distance)[0].spec.clone();
    let row = |policy, start, overlap| {
        let mut m = metrics(10.0, 100, true, 0);
        m.overlap = overlap;
        ok_row(Experiment::Distance, run_key(&map, policy, start), m)
    };
    let rows = vec![
        row(PolicyKind::Nf, 0, 0.5),
        row(PolicyKind::Nf, 1, 0.75),
        row(PolicyKind::Rf, 0, 1.5),
    ];
    let lookup = Lookup::new(&plan, rows::latest_by_key(&rows));
    let d = Results::compute(&lookup).distance.expect("distance");
    let nf = d.overlap[0][0].expect("two episodes");
    assert_eq!(nf.n, 2);
    check_close(nf.mean, 0.625);
    check_close(d.overlap[0][1].expect("one episode").mean, 1.5);
    assert!(d.overlap[1].iter().all(Option::is_none), "no rows on map 1");
    let ctx = super::report::TableContext {
        maps: &[],
        starts: 2,
        robots: 3,
    };
    let section = super::report::distance_section(&d, ctx);
    assert!(section.contains("Team overlap"), "{section}");
    assert!(
        section.contains("| 0.62 ± ") || section.contains("| 0.63 ± "),
        "{section}"
    );
    assert!(section.contains("| 1.50 |"), "{section}");
    let solo = super::report::TableContext { robots: 1, ..ctx };
    assert!(!super::report::distance_section(&d, solo).contains("Team overlap"));
}
