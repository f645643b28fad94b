//! Unit tests of the tick loop with scripted transports (no processes).

use super::*;
use shared::config::CommModel;
use shared::msg::{IntentHeader, WakeView};

/// A 30 x 12 map: two rooms joined by a door in a wall at x = 15.
fn two_rooms() -> WorldMap {
    two_rooms_of(30, 12)
}

/// A `width` x `height` map: two rooms joined by a two-cell door in the middle of a wall
/// at x = width / 2 (the fuzz harness uses it too).
pub(super) fn two_rooms_of(width: i32, height: i32) -> WorldMap {
    let door = (height / 2 - 1)..=(height / 2);
    let rows: Vec<String> = (0..height)
        .map(|y| {
            (0..width)
                .map(|x| {
                    let border = x == 0 || y == 0 || x == width - 1 || y == height - 1;
                    let wall = x == width / 2 && !door.contains(&y);
                    if border || wall { '#' } else { '.' }
                })
                .collect()
        })
        .collect();
    WorldMap::from_ascii(&rows.join("\n"), 0.05).expect("valid map")
}

/// Decodes every wake-up (as a robot would) and answers it with what `answer` returns for
/// it; the scripted transports of these tests and of the fuzz harness.
pub(super) fn answer_each(
    wakes: &[Wake<'_>],
    answers: &mut Vec<(usize, Answer)>,
    mut answer: impl FnMut(&Wake<'_>, &WakeView<'_>) -> Answer,
) -> Result<(), TransportError> {
    for w in wakes {
        let view = WakeView::decode(&w.header, w.words)?;
        answers.push((w.robot, answer(w, &view)));
    }
    Ok(())
}

/// Replies to every wake-up with what `script` returns (path words, idle).
struct Scripted<F: FnMut(usize, &WakeHeader, &WakeView<'_>) -> (Vec<u32>, bool)> {
    script: F,
    fail: Vec<usize>,
    seen_links: Vec<Vec<Link>>,
}

impl<F: FnMut(usize, &WakeHeader, &WakeView<'_>) -> (Vec<u32>, bool)> Transport for Scripted<F> {
    fn exchange(
        &mut self,
        wakes: &[Wake<'_>],
        answers: &mut Vec<(usize, Answer)>,
    ) -> Result<(), TransportError> {
        answer_each(wakes, answers, |w, view| {
            if self.fail.contains(&w.robot) {
                return Answer::Failed;
            }
            if self.seen_links.len() <= w.robot {
                self.seen_links.resize(w.robot + 1, Vec::new());
            }
            self.seen_links[w.robot] = view.links.clone();
            let (path, idle) = (self.script)(w.robot, &w.header, view);
            let header = IntentHeader {
                seq: w.header.seq,
                robot: RobotId::from_index(w.robot),
                kind: IntentKind::Commit as u32,
                flags: if idle {
                    IntentFlags::IDLE
                } else {
                    IntentFlags::NONE
                },
                n_path: path.len() as u32,
                ..IntentHeader::default()
            };
            Answer::Reply(Reply {
                header,
                words: path,
            })
        })
    }
}

fn idle_everywhere() -> Scripted<impl FnMut(usize, &WakeHeader, &WakeView<'_>) -> (Vec<u32>, bool)>
{
    Scripted {
        script: |_, _, _| (Vec::new(), true),
        fail: Vec::new(),
        seen_links: Vec::new(),
    }
}

#[test]
fn line_of_sight_is_blocked_by_walls_and_clear_in_a_room() {
    let map = two_rooms();
    assert!(line_of_sight(&map.truth, Cell::new(2, 2), Cell::new(12, 9)));
    assert!(!line_of_sight(
        &map.truth,
        Cell::new(5, 2),
        Cell::new(25, 2)
    ));
    // Through the door.
    assert!(line_of_sight(
        &map.truth,
        Cell::new(10, 5),
        Cell::new(20, 6)
    ));
}

#[test]
fn start_poses_are_distinct_reachable_and_seeded() {
    let map = two_rooms();
    let cfg = |seed| RunConfig {
        robots: 6,
        seed,
        ..RunConfig::default()
    };
    let a = start_poses(&map, &cfg(3));
    assert_eq!(a, start_poses(&map, &cfg(3)));
    assert_ne!(a, start_poses(&map, &cfg(4)));
    let mut sorted = a.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), 6);
    assert!(a.iter().all(|&c| map.is_reachable(c)));
}

#[test]
fn too_many_robots_is_a_setup_error() {
    let map = WorldMap::from_ascii("#####\n#...#\n#####", 0.05).expect("map");
    let cfg = RunConfig {
        robots: 4,
        ..RunConfig::default()
    };
    assert!(matches!(
        World::new(map, cfg),
        Err(WorldSetupError::TooManyRobots {
            cells: 3,
            robots: 4,
            ..
        })
    ));
}

#[test]
fn a_step_into_a_wall_is_rejected_and_counted() {
    let map = two_rooms();
    let cfg = RunConfig {
        robots: 1,
        max_ticks: 20,
        ..RunConfig::default()
    };
    let world = World::new(map, cfg).expect("world");
    let start = world.starts()[0];
    // Robot 0 is told to step onto the outer wall at row 0 above it, once.
    let mut sent = false;
    let mut t = Scripted {
        script: move |_, _, _| {
            if sent {
                (Vec::new(), true)
            } else {
                sent = true;
                // Jump straight to the border (more than one cell away, and a wall).
                (vec![start.x as u32], false)
            }
        },
        fail: Vec::new(),
        seen_links: Vec::new(),
    };
    let out = world.run(&mut t).expect("runs");
    assert_eq!(out.result.rejected_intents, 1);
    assert_eq!(out.result.distance_cells, 0.0);
    assert!(out.trails[0].iter().all(|&c| c == start));
}

/// A scripted walk of three orthogonal and two diagonal steps: the path length counts a
/// diagonal as sqrt(2), the moves count every step as one (the reference's measure).
#[test]
fn moves_count_steps_and_distance_counts_diagonals_as_sqrt2() {
    let map = two_rooms();
    let width = map.truth.width() as i32;
    let cfg = RunConfig {
        robots: 1,
        max_ticks: 30,
        ..RunConfig::default()
    };
    let world = World::new(map, cfg).expect("world");
    let start = world.starts()[0];
    // Stay inside the robot's room (x 1..=14 or 16..=28, y 1..=10): four steps along x
    // and three along y, away from the nearer walls.
    let room_left = if start.x < 15 { 1 } else { 16 };
    let dx = if start.x - room_left >= 4 { -1 } else { 1 };
    let dy = if start.y > 3 { -1 } else { 1 };
    let steps = [(dx, 0), (dx, 0), (dx, dy), (0, dy), (dx, dy)];
    let mut cells = Vec::new();
    let mut at = start;
    for (sx, sy) in steps {
        at = Cell::new(at.x + sx, at.y + sy);
        cells.push((at.y * width + at.x) as u32);
    }
    let mut sent = false;
    let mut t = Scripted {
        script: move |_, _, _| {
            if sent {
                (Vec::new(), true)
            } else {
                sent = true;
                (cells.clone(), false)
            }
        },
        fail: Vec::new(),
        seen_links: Vec::new(),
    };
    let out = world.run(&mut t).expect("runs");
    assert_eq!(
        out.result.rejected_intents, 0,
        "from {start:?}: {:?}",
        out.trails[0]
    );
    let robot = &out.result.per_robot[0];
    assert_eq!(robot.moves, 5);
    assert_eq!(out.result.moves, 5);
    let expected = 3.0 + 2.0 * std::f64::consts::SQRT_2;
    assert!(
        (robot.distance_cells - expected).abs() < 1e-9,
        "{}",
        robot.distance_cells
    );
    assert_eq!(out.trails[0].last(), Some(&at));
}

/// Whether robots `d` apart have any link (map or position) under `comm`.
fn want_listed(comm: CommModel, d: f64, d1: f64, d2: f64) -> bool {
    match comm {
        CommModel::Nc => false,
        CommModel::Cc => d <= d2,
        CommModel::Lc => d <= d1 || d <= d2,
    }
}

#[test]
fn links_follow_the_layered_model() {
    // Two robots placed by seed; compute the distance and check the flags.
    for comm in [CommModel::Lc, CommModel::Cc, CommModel::Nc] {
        for (d1, d2) in [(1.0, 100.0), (100.0, 100.0), (0.5, 1.0)] {
            let cfg = RunConfig {
                robots: 2,
                comm,
                d1,
                d2,
                max_ticks: 1,
                seed: 5,
                ..RunConfig::default()
            };
            let world = World::new(two_rooms(), cfg.clone()).expect("world");
            let s = world.starts();
            let d = s[0].dist(s[1]);
            let mut t = idle_everywhere();
            world.run(&mut t).expect("runs");
            // Robot 0 must have been woken (else the check below would pass on nothing);
            // a link that carries nothing is not listed.
            let links = t.seen_links.first().expect("robot 0 got a wake-up");
            let flags = links.first().map_or(LinkFlags::NONE, |l| l.flags);
            if want_listed(comm, d, d1, d2) {
                assert_eq!(links.len(), 1, "{comm:?} d1 {d1} d2 {d2} dist {d}");
            }
            let want = match comm {
                CommModel::Nc => LinkFlags::NONE,
                CommModel::Cc if d <= d2 => LinkFlags::MAP | LinkFlags::POSITION,
                CommModel::Lc if d <= d1 => LinkFlags::MAP | LinkFlags::POSITION,
                CommModel::Lc if d <= d2 => LinkFlags::POSITION,
                _ => LinkFlags::NONE,
            };
            assert_eq!(flags, want, "{comm:?} d1 {d1} d2 {d2} dist {d}");
        }
    }
}

#[test]
fn full_dropout_cuts_every_link() {
    let cfg = RunConfig {
        robots: 3,
        d1: 100.0,
        d2: 100.0,
        dropout: 1.0,
        max_ticks: 1,
        ..RunConfig::default()
    };
    let world = World::new(two_rooms(), cfg).expect("world");
    let mut t = idle_everywhere();
    world.run(&mut t).expect("runs");
    // Every robot was woken and none saw a link.
    assert_eq!(t.seen_links.len(), 3);
    assert!(t.seen_links.iter().all(Vec::is_empty));
}

#[test]
fn a_failed_robot_is_reported_and_the_episode_goes_on() {
    let cfg = RunConfig {
        robots: 2,
        max_ticks: 500,
        ..RunConfig::default()
    };
    let map = two_rooms();
    let width = map.truth.width();
    let world = World::new(map, cfg).expect("world");
    let start = world.starts()[0];
    // Robot 0 keeps walking one cell left and right of its start; robot 1 fails at once.
    let side = if start.x > 1 && start.x != 16 { -1 } else { 1 };
    let there = Cell::new(start.x + side, start.y);
    let index = |c: Cell| (c.y as usize * width as usize + c.x as usize) as u32;
    let mut t = Scripted {
        script: move |_, _, view: &WakeView<'_>| {
            let pose = view.records.last().map_or(start, |r| r.pose);
            let next = if pose == start { there } else { start };
            (vec![index(next)], false)
        },
        fail: vec![1],
        seen_links: Vec::new(),
    };
    let out = world.run(&mut t).expect("runs");
    assert_eq!(out.result.failed_robots, vec![RobotId::new(1)]);
    assert_eq!(out.result.per_robot[1].failed_at_tick, Some(0));
    // The episode went on without robot 1: robot 0 walked until the tick limit.
    assert_eq!(out.result.end_reason, EndReason::TickLimit);
    assert_eq!(out.result.ticks, 500);
    assert!(
        out.result.per_robot[0].distance_cells > 400.0,
        "robot 0 walked {}",
        out.result.per_robot[0].distance_cells
    );
    assert_eq!(out.result.per_robot[1].distance_cells, 0.0);
}

#[test]
fn records_count_the_cells_each_robot_sensed_first_in_the_team() {
    let map = two_rooms();
    let width = map.truth.width();
    let reachable = (0..map.truth.len())
        .filter(|&i| {
            let c = Cell::new((i % width as usize) as i32, (i / width as usize) as i32);
            map.is_reachable(c)
        })
        .count();
    let cfg = RunConfig {
        robots: 3,
        max_ticks: 60,
        ..RunConfig::default()
    };
    let world = World::new(map, cfg).expect("world");
    let starts = world.starts().to_vec();
    let index = |c: Cell| (c.y as usize * width as usize + c.x as usize) as u32;
    let mut team_new = [0u64; 3];
    let mut bad_records = 0;
    let mut t = Scripted {
        script: |robot: usize, _: &WakeHeader, view: &WakeView<'_>| {
            for r in &view.records {
                team_new[robot] += u64::from(r.team_new);
                let free = r
                    .cells
                    .iter()
                    .filter(|&&w| shared::msg::unpack_cell(w).1 == Belief::Free)
                    .count();
                if r.team_new as usize > free {
                    bad_records += 1;
                }
            }
            // Each robot walks back and forth along its row.
            let start = starts[robot];
            let pose = view.records.last().map_or(start, |r| r.pose);
            let side = if start.x > 1 && start.x != 16 { -1 } else { 1 };
            let there = Cell::new(start.x + side, start.y);
            let next = if pose == start { there } else { start };
            (vec![index(next)], false)
        },
        fail: Vec::new(),
        seen_links: Vec::new(),
    };
    let out = world.run(&mut t).expect("runs");
    assert_eq!(
        bad_records, 0,
        "a record counted more team-new cells than it sensed"
    );
    assert!(team_new.iter().all(|&n| n > 0), "{team_new:?}");
    let team: u64 = team_new.iter().sum();
    let known = (out.result.explored_fraction * reachable as f64).round() as u64;
    assert_eq!(
        team, known,
        "every cell the team knows was new to exactly one robot"
    );
}

#[test]
fn skipping_scans_that_report_nothing_changes_no_wake_up_and_no_result() {
    use shared::sensor::SensorConfig;
    let short = SensorConfig {
        range: 4,
        ..SensorConfig::default()
    };
    for (sensor, skips) in [
        (short, true),
        (SensorConfig::default(), true),
        (
            SensorConfig {
                noise_std: 0.4,
                ..short
            },
            false,
        ),
        (
            SensorConfig {
                fov_deg: 180.0,
                ..short
            },
            false,
        ),
    ] {
        let cfg = RunConfig {
            robots: 2,
            max_ticks: 60,
            sensor,
            ..RunConfig::default()
        };
        let play = |skip: bool| {
            let world = World::new(two_rooms(), cfg.clone()).expect("world");
            assert_eq!(world.may_skip_scans(), skips, "{sensor:?}");
            let world = if skip {
                world
            } else {
                world.without_scan_skip()
            };
            assert_eq!(world.may_skip_scans(), skip && skips);
            let starts = world.starts();
            let mut log = Vec::new();
            // Every robot walks back and forth between its start and the next cell of its
            // row (again at each arrival); every wake-up delivered is logged.
            let mut t = Scripted {
                script: |robot, header: &WakeHeader, view: &WakeView<'_>| {
                    log.push(format!("{robot} {header:?} {view:?}"));
                    let s = starts[robot];
                    // Every start lies inside a room, away from its right wall or its left one.
                    let step = if s.x % 15 < 13 { 1 } else { -1 };
                    let next = Cell::new(s.x + step, s.y);
                    let path = [next, s, next, s]
                        .iter()
                        .map(|c| (c.y * 30 + c.x) as u32)
                        .collect();
                    (path, false)
                },
                fail: Vec::new(),
                seen_links: Vec::new(),
            };
            let out = world.run(&mut t).expect("runs");
            drop(t);
            (out, log)
        };
        let (skipped, log_skipped) = play(true);
        let (scanned, log_scanned) = play(false);
        assert_eq!(log_skipped, log_scanned, "{sensor:?}");
        assert_eq!(skipped.trails, scanned.trails);
        assert_eq!(skipped.coverage, scanned.coverage);
        assert_eq!(skipped.team.cells(), scanned.team.cells());
        assert_eq!(scanned.scans_skipped, 0);
        // Pacing between two cells, the robots scan again and again from where they were.
        assert_eq!(skipped.scans_skipped > 0, skips, "{sensor:?}");
    }
}
