//! The recorder of one process for one episode, over the Rerun SDK.
//!
//! Methods do not fail: the first error the SDK reports is kept and returned by
//! [`Recorder::finish`], so a viewer that goes away never stops a run.

use crate::{APPLICATION_ID, EpisodeRecording, Role, VizConfig, VizError, entity, paint};
use re_sdk::external::re_uri::RedapUri;
use re_sdk::log::TimeColumn;
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{BarChart, Image, LineStrips2D, Points2D, Scalars, TextLog};
use re_sdk_types::components::Color;
use shared::grid::{Belief, Cell, Truth};
use shared::msg::LinkFlags;
use std::cell::RefCell;

/// Radius of a robot's pose marker, in cells.
const POSE_RADIUS: f32 = 1.5;
/// Radius of a target marker, in cells.
const TARGET_RADIUS: f32 = 1.0;
/// Radius of a frontier cell's marker, in cells.
const FRONTIER_RADIUS: f32 = 0.5;
/// Half-width of trails, paths and links, in cells.
const LINE_RADIUS: f32 = 0.3;
/// How often the per-tick data (poses, links, metrics) is sent: a chunk per entity per
/// flush, as Rerun's own batcher does (a chunk per tick would cost more than the episode).
const COLUMN_FLUSH: std::time::Duration = std::time::Duration::from_millis(200);
/// The longest an episode's end waits for its data to reach the sinks.
const FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// One process's share of one episode's recording.
pub struct Recorder {
    rec: RecordingStream,
    map_every: u64,
    last_map: Option<u64>,
    first_error: RefCell<Option<String>>,
    scratch: Vec<u8>,
    /// The per-tick data (poses, links, metrics) since the last flush, sent as columns:
    /// one chunk per entity every `map_every` ticks instead of a row per entity and tick.
    columns: Columns,
    /// The tick set last.
    current: std::cell::Cell<i64>,
    /// When the buffered columns were last sent.
    flushed: std::time::Instant,
}

/// One robot's poses waiting to be sent.
#[derive(Debug, Default)]
struct PoseColumn {
    ticks: Vec<i64>,
    positions: Vec<[f32; 2]>,
    colours: Vec<Color>,
}

/// Per-tick data waiting to be sent, one entry per tick for each entity.
#[derive(Debug, Default)]
struct Columns {
    /// Per robot, its poses.
    poses: Vec<PoseColumn>,
    /// The ticks of the links rows, and per row how many links it has.
    link_ticks: Vec<i64>,
    link_lens: Vec<usize>,
    link_strips: Vec<Vec<[f32; 2]>>,
    link_colours: Vec<Color>,
    link_radii: Vec<f32>,
    /// The ticks of the metrics rows and the three series.
    metric_ticks: Vec<i64>,
    coverage: Vec<f64>,
    distance: Vec<f64>,
    bytes: Vec<f64>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("map_every", &self.map_every)
            .finish_non_exhaustive()
    }
}

fn rerun_error(e: impl std::fmt::Display) -> VizError {
    VizError::Rerun(e.to_string())
}

fn tick_of(tick: u64) -> i64 {
    i64::try_from(tick).unwrap_or(i64::MAX)
}

fn colour([r, g, b]: [u8; 3]) -> Color {
    Color::from_rgb(r, g, b)
}

impl Recorder {
    /// Opens `role`'s share of `episode`'s recording with the sinks of `cfg`: the viewer at
    /// `cfg.connect`, a part file under `cfg.parts_dir`, or both.
    pub fn open(cfg: &VizConfig, episode: &EpisodeRecording, role: Role) -> Result<Self, VizError> {
        let builder = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_id(episode.recording_id.clone())
            .default_enabled(true);
        let rec = builder.buffered().map_err(rerun_error)?;
        let mut sinks: Vec<Box<dyn re_sdk::sink::LogSink>> = Vec::new();
        if let Some(url) = &cfg.connect {
            let bad = |why: String| {
                VizError::Rerun(format!(
                    "{url:?} is not a viewer's gRPC address ({why}); expected rerun+http://HOST:PORT/proxy"
                ))
            };
            let parsed: RedapUri = url.parse().map_err(|e| bad(format!("{e}")))?;
            let RedapUri::Proxy(uri) = parsed else {
                return Err(bad("not a proxy endpoint".into()));
            };
            sinks.push(Box::new(re_sdk::sink::GrpcSink::new(uri)));
        }
        if let Some(dir) = &cfg.parts_dir {
            let dir = dir.join(&episode.recording_id);
            std::fs::create_dir_all(&dir).map_err(|source| VizError::Io {
                path: dir.display().to_string(),
                source,
            })?;
            let path = dir.join(role.part_name());
            let sink = re_sdk::sink::FileSink::new(&path)
                .map_err(|e| VizError::Rerun(format!("{}: {e}", path.display())))?;
            sinks.push(Box::new(sink));
        }
        if sinks.is_empty() {
            return Err(VizError::Rerun(
                "neither a viewer address nor a file to record to".into(),
            ));
        }
        rec.set_sinks(sinks);
        Ok(Self {
            rec,
            map_every: u64::from(cfg.map_every.max(1)),
            last_map: None,
            first_error: RefCell::new(None),
            scratch: Vec::new(),
            columns: Columns::default(),
            current: std::cell::Cell::new(0),
            flushed: std::time::Instant::now(),
        })
    }

    fn keep<T, E: std::fmt::Display>(&self, r: Result<T, E>) {
        if let Err(e) = r {
            let mut first = self.first_error.borrow_mut();
            if first.is_none() {
                *first = Some(e.to_string());
            }
        }
    }

    /// Sends the viewer layout for a team of `robots`: the world with the true poses,
    /// trails, targets, paths and links on the left; each robot's own view, the metric plots,
    /// the messages and (learned policies) the sector probabilities on the right.
    pub fn layout(&self, robots: usize) {
        use re_sdk::blueprint::{
            BarChartView, Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Grid,
            Horizontal, SelectionPanel, Spatial2DView, TextLogView, TimePanel, TimeSeriesView,
            Vertical,
            components::{PanelState, PlayState},
        };
        let world: ContainerLike = Spatial2DView::new("world (truth)")
            .with_origin("/world")
            .with_contents(["/world/**"])
            .into();
        let mates: Vec<ContainerLike> = (0..robots)
            .map(|i| {
                Spatial2DView::new(format!("robot {i} (belief)"))
                    .with_origin(format!("/robot/{i}"))
                    .with_contents([
                        format!("/robot/{i}/belief"),
                        format!("/robot/{i}/pose"),
                        format!("/robot/{i}/frontier"),
                    ])
                    .into()
            })
            .collect();
        let sectors: Vec<ContainerLike> = (0..robots)
            .map(|i| {
                BarChartView::new(format!("robot {i} sectors"))
                    .with_origin(entity::sectors(i))
                    .into()
            })
            .collect();
        let plots: Vec<ContainerLike> = [entity::COVERAGE, entity::DISTANCE, entity::BYTES]
            .into_iter()
            .map(|p| {
                TimeSeriesView::new(p.trim_start_matches("metrics/"))
                    .with_origin(p)
                    .into()
            })
            .collect();
        let right = Vertical::new([
            Grid::new(mates).into(),
            Horizontal::new(plots).into(),
            Horizontal::new(
                std::iter::once(
                    TextLogView::new("messages")
                        .with_origin(entity::MESSAGES)
                        .into(),
                )
                .chain(sectors),
            )
            .into(),
        ])
        .with_row_shares([3.0, 1.0, 1.0]);
        let root = Horizontal::new([world, right.into()]).with_column_shares([1.0, 1.2]);
        // Follow the newest tick: live, the view keeps up with the run; a recording opens
        // at its end (scrub the tick timeline to replay).
        let time = TimePanel::new()
            .with_timeline(entity::TIMELINE)
            .with_play_state(PlayState::Following);
        let blueprint = Blueprint::new(root)
            .with_auto_views(false)
            .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
            .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
            .with_time_panel(time);
        let activation = BlueprintActivation {
            make_active: true,
            make_default: true,
        };
        self.keep(blueprint.send(&self.rec, activation));
    }

    /// Sets the tick of everything logged next.
    pub fn tick(&self, tick: u64) {
        self.current.set(tick_of(tick));
        self.rec.set_time_sequence(entity::TIMELINE, tick_of(tick));
    }

    /// The tick set last.
    fn now(&self) -> i64 {
        self.current.get()
    }

    /// Sends the per-tick data buffered since the last flush if [`COLUMN_FLUSH`] has passed
    /// since (a viewer then lags the run by at most that much).
    pub fn flush_columns_if_due(&mut self) {
        if self.flushed.elapsed() >= COLUMN_FLUSH {
            self.flush_columns();
        }
    }

    /// Sends the per-tick data buffered since the last flush, one chunk per entity.
    pub fn flush_columns(&mut self) {
        self.flushed = std::time::Instant::now();
        let c = std::mem::take(&mut self.columns);
        let timeline = |ticks: Vec<i64>| TimeColumn::new_sequence(entity::TIMELINE, ticks);
        for (
            i,
            PoseColumn {
                ticks,
                positions,
                colours,
            },
        ) in c.poses.into_iter().enumerate()
        {
            if ticks.is_empty() {
                continue;
            }
            let cols = Points2D::update_fields()
                .with_positions(positions)
                .with_colors(colours)
                .columns_of_unit_batches();
            self.send(entity::pose(i), timeline(ticks), cols);
        }
        if !c.link_ticks.is_empty() {
            let cols = LineStrips2D::update_fields()
                .with_strips(c.link_strips)
                .with_colors(c.link_colours)
                .with_radii(c.link_radii)
                .columns(c.link_lens);
            self.send(entity::LINKS, timeline(c.link_ticks), cols);
        }
        if !c.metric_ticks.is_empty() {
            for (path, values) in [
                (entity::COVERAGE, c.coverage),
                (entity::DISTANCE, c.distance),
                (entity::BYTES, c.bytes),
            ] {
                let cols = Scalars::new(values).columns_of_unit_batches();
                self.send(path, timeline(c.metric_ticks.clone()), cols);
            }
        }
    }

    fn send<I: IntoIterator<Item = re_sdk::SerializedComponentColumn>>(
        &self,
        path: impl Into<re_sdk::EntityPath>,
        ticks: TimeColumn,
        cols: Result<I, re_sdk::SerializationError>,
    ) {
        match cols {
            Ok(cols) => self.keep(self.rec.send_columns(path, [ticks], cols)),
            Err(e) => self.keep::<(), _>(Err(e)),
        }
    }

    /// True if a belief map is due at `tick` (the first, then every `map_every` ticks);
    /// marks it logged.
    pub fn map_due(&mut self, tick: u64) -> bool {
        let due = self
            .last_map
            .is_none_or(|last| tick >= last.saturating_add(self.map_every));
        if due {
            self.last_map = Some(tick);
        }
        due
    }

    /// The ground truth, once per episode.
    pub fn truth(&self, width: u32, height: u32, cells: &[Truth]) {
        let img = Image::from_l8(paint::truth_l8(cells), [width, height]);
        self.keep(self.rec.log_static(entity::TRUTH, &img));
    }

    /// Robot `i`'s true pose at the current tick (buffered: see [`Recorder::flush_columns`]).
    pub fn pose(&mut self, i: usize, pose: Cell, alive: bool) {
        if self.columns.poses.len() <= i {
            self.columns.poses.resize_with(i + 1, Default::default);
            // Size and name do not change: logged once, for every tick.
            let style = Points2D::update_fields()
                .with_radii([POSE_RADIUS])
                .with_labels([format!("r{i}")]);
            self.keep(self.rec.log_static(entity::pose(i), &style));
        }
        let rgb = if alive {
            paint::robot_rgb(i)
        } else {
            [90, 90, 90]
        };
        let now = self.now();
        let column = &mut self.columns.poses[i];
        column.ticks.push(now);
        column.positions.push(paint::centre(pose));
        column.colours.push(colour(rgb));
    }

    /// Robot `i`'s trail so far.
    pub fn trail(&self, i: usize, cells: &[Cell]) {
        let strip: Vec<[f32; 2]> = cells.iter().map(|&c| paint::centre(c)).collect();
        let s = LineStrips2D::new([strip])
            .with_radii([LINE_RADIUS])
            .with_colors([colour(paint::robot_rgb(i))]);
        self.keep(self.rec.log(entity::trail(i), &s));
    }

    /// Robot `i`'s committed target (none: cleared) and the path it planned to it.
    pub fn commitment(&self, i: usize, target: Option<Cell>, path: &[Cell]) {
        let rgb = colour(paint::robot_rgb(i));
        let targets: Vec<[f32; 2]> = target.into_iter().map(paint::centre).collect();
        let t = Points2D::new(targets)
            .with_radii([TARGET_RADIUS])
            .with_colors([rgb]);
        self.keep(self.rec.log(entity::target(i), &t));
        let strip: Vec<[f32; 2]> = path.iter().map(|&c| paint::centre(c)).collect();
        let strips = if strip.len() >= 2 {
            vec![strip]
        } else {
            Vec::new()
        };
        let p = LineStrips2D::new(strips)
            .with_radii([LINE_RADIUS * 0.6])
            .with_colors([rgb]);
        self.keep(self.rec.log(entity::path(i), &p));
    }

    /// The radio links between every pair of live robots at the current tick: `(a, b,
    /// flags)`, `flags` empty when they are out of range or the link is down (buffered).
    pub fn links(&mut self, poses: &[Cell], links: &[(usize, usize, LinkFlags)]) {
        let now = self.now();
        let c = &mut self.columns;
        c.link_ticks.push(now);
        c.link_lens.push(links.len());
        for &(a, b, f) in links {
            c.link_strips
                .push(vec![paint::centre(poses[a]), paint::centre(poses[b])]);
            c.link_colours.push(colour(paint::link_rgb(f)));
            // A link that carries nothing is drawn thin: it only says who is out of range.
            c.link_radii.push(if f.is_empty() {
                LINE_RADIUS * 0.4
            } else {
                LINE_RADIUS
            });
        }
    }

    /// Robot `from` sent messages in this phase: `maps` map messages and `positions`
    /// position messages to the robots of `to`, `bytes` bytes in all.
    pub fn message(&self, from: usize, to: &[usize], maps: u32, positions: u32, bytes: u64) {
        let to: Vec<String> = to.iter().map(|j| format!("r{j}")).collect();
        let text = format!(
            "r{from} -> {}: {maps} map, {positions} position message(s), {bytes} B",
            to.join(",")
        );
        let log = TextLog::new(text).with_color(colour(paint::robot_rgb(from)));
        self.keep(self.rec.log(entity::MESSAGES, &log));
    }

    /// The team's metrics at the current tick: coverage (fraction), distance walked
    /// (cells), bytes sent (buffered).
    pub fn metrics(&mut self, coverage: f64, distance: f64, bytes: u64) {
        let now = self.now();
        let c = &mut self.columns;
        c.metric_ticks.push(now);
        c.coverage.push(coverage);
        c.distance.push(distance);
        c.bytes.push(bytes as f64);
    }

    /// Robot `i`'s belief map, its pose and its frontier cells, in its own view.
    pub fn belief(
        &mut self,
        i: usize,
        width: u32,
        height: u32,
        cells: &[Belief],
        pose: Cell,
        frontier: impl Iterator<Item = Cell>,
    ) {
        let mut bytes = std::mem::take(&mut self.scratch);
        paint::belief_l8(cells, &mut bytes);
        let img = Image::from_l8(bytes.clone(), [width, height]);
        self.scratch = bytes;
        self.keep(self.rec.log(entity::belief(i), &img));
        let rgb = colour(paint::robot_rgb(i));
        let p = Points2D::new([paint::centre(pose)])
            .with_radii([POSE_RADIUS])
            .with_colors([rgb]);
        self.keep(self.rec.log(entity::own_pose(i), &p));
        let f: Vec<[f32; 2]> = frontier.map(paint::centre).collect();
        let f = Points2D::new(f)
            .with_radii([FRONTIER_RADIUS])
            .with_colors([Color::from_rgb(30, 120, 255)]);
        self.keep(self.rec.log(entity::frontier(i), &f));
    }

    /// Robot `i`'s sector probabilities at a decision.
    pub fn sectors(&self, i: usize, probs: &[f32]) {
        let chart = BarChart::new(probs.to_vec()).with_color(colour(paint::robot_rgb(i)));
        self.keep(self.rec.log(entity::sectors(i), &chart));
    }

    /// Flushes everything to the sinks and closes the recording; the first error of the
    /// episode, if any.
    pub fn finish(mut self) -> Result<(), VizError> {
        self.flush_columns();
        // Bounded: a viewer that went away (or never came) must not hold the run.
        let flushed = self.rec.flush_with_timeout(FLUSH_TIMEOUT);
        self.rec.disconnect();
        if let Some(e) = self.first_error.into_inner() {
            return Err(VizError::Rerun(e));
        }
        flushed.map_err(rerun_error)
    }
}

/// The gRPC address for `addr`: a full `rerun+http://HOST:PORT/proxy` address as it is, or
/// `HOST:PORT`; an error if it is neither.
pub fn check_connect(addr: &str) -> Result<String, VizError> {
    let url = if addr.contains("://") {
        addr.to_string()
    } else {
        format!("rerun+http://{addr}/proxy")
    };
    match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(_)) => Ok(url),
        Ok(_) => Err(VizError::Rerun(format!(
            "{addr:?} is not a viewer's address (expected HOST:PORT or rerun+http://HOST:PORT/proxy)"
        ))),
        Err(e) => Err(VizError::Rerun(format!(
            "{addr:?} is not a viewer's address (expected HOST:PORT or rerun+http://HOST:PORT/proxy): {e}"
        ))),
    }
}

/// Starts a Rerun viewer listening on `port` (the `rerun` executable on `PATH`; a viewer
/// already listening there is used as it is) and returns its gRPC address. The viewer runs
/// on its own, in its own process group and without the launcher's standard streams, so it
/// outlives the run and never holds a pipe the launcher's output goes to.
pub fn spawn_viewer(port: u16) -> Result<String, VizError> {
    use std::net::{SocketAddr, TcpStream};
    use std::os::unix::process::CommandExt;
    use std::time::{Duration, Instant};
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    let listening = || TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok();
    let url = crate::grpc_url("127.0.0.1", port);
    if listening() {
        return Ok(url);
    }
    let exe = re_sdk::SpawnOptions::default().executable_path();
    std::process::Command::new(&exe)
        .arg(format!("--port={port}"))
        .arg("--memory-limit=75%")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .process_group(0)
        .spawn()
        .map_err(|e| {
            VizError::Rerun(format!(
                "could not start the viewer `{exe}` ({e}); install it with `pip install rerun-sdk=={}`, or give --rerun-connect",
                crate::RERUN_VERSION
            ))
        })?;
    let deadline = Instant::now() + Duration::from_secs(20);
    while !listening() {
        if Instant::now() > deadline {
            return Err(VizError::Rerun(format!(
                "the viewer `{exe}` started but does not listen on port {port} after 20 s"
            )));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(url)
}
