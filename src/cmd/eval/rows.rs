//! `episodes.csv`: one row per episode and experiment, written as soon as the episode ends,
//! read back to resume an interrupted evaluation.
//!
//! The format is plain CSV (RFC 4180 quoting, one record per line) with a fixed header.
//! A row is keyed by [`RowKey`]; when a key appears more than once (a failed episode that
//! a later run retried) the last successful row wins.

use super::plan::{Experiment, PlannedEpisode, RowKey, RunKey, encoding_name};
use anyhow::{Context, Result, bail};
use shared::config::{CommModel, MapEncoding, PolicyKind};
use shared::metrics::EpisodeResult;
use std::collections::{HashMap, HashSet};
use std::io::Write;
use std::path::Path;

/// The header of `episodes.csv`.
pub const HEADER: [&str; 26] = [
    "experiment",
    "map",
    "policy",
    "comm",
    "encoding",
    "robots",
    "start",
    "seed",
    "status",
    "explored_fraction",
    "reached_95",
    "ticks",
    "distance_cells",
    "distance_m",
    "bytes_map",
    "bytes_position",
    "bytes_total",
    "messages_map",
    "messages_position",
    "overlap",
    "decisions",
    "rounds",
    "end_reason",
    "failed_robots",
    "wall_time_s",
    "error",
];

/// Columns that identify the row and the run (experiment to seed).
const KEY_COLUMNS: usize = 8;
/// Metric columns between `status` and `error`.
const METRIC_COLUMNS: usize = HEADER.len() - KEY_COLUMNS - 2;

/// Status of a successful episode.
const STATUS_OK: &str = "ok";
/// Status of an episode that failed with an error.
const STATUS_FAILED: &str = "failed";

/// The metrics of a finished episode that the evaluation keeps.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// Fraction of reachable free cells the team sensed.
    pub explored_fraction: f64,
    /// True if the team reached 95 % coverage.
    pub reached_95: bool,
    /// Ticks played.
    pub ticks: u64,
    /// Cells walked by all robots.
    pub distance_cells: f64,
    /// Metres walked by all robots.
    pub distance_m: f64,
    /// Bytes of map messages.
    pub bytes_map: u64,
    /// Bytes of position messages.
    pub bytes_position: u64,
    /// All bytes sent peer to peer.
    pub bytes_total: u64,
    /// Map messages sent.
    pub messages_map: u64,
    /// Position messages sent.
    pub messages_position: u64,
    /// Sensing overlap.
    pub overlap: f64,
    /// Decisions taken.
    pub decisions: u64,
    /// Rounds played.
    pub rounds: u32,
    /// Why the episode ended (`coverage`, `round-limit`, ...).
    pub end_reason: String,
    /// Number of robots that failed.
    pub failed_robots: usize,
    /// Launcher wall time of the episode, seconds.
    pub wall_time_s: f64,
}

impl Metrics {
    /// The metrics of an episode result.
    pub fn from_result(r: &EpisodeResult) -> Self {
        let end_reason = serde_json::to_value(r.end_reason)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default();
        Self {
            explored_fraction: r.explored_fraction,
            reached_95: r.reached_95,
            ticks: r.ticks,
            distance_cells: r.distance_cells,
            distance_m: r.distance_m,
            bytes_map: r.bytes_map,
            bytes_position: r.bytes_position,
            bytes_total: r.bytes_total,
            messages_map: r.messages_map,
            messages_position: r.messages_position,
            overlap: r.overlap,
            decisions: r.decisions,
            rounds: r.rounds,
            end_reason,
            failed_robots: r.failed_robots.len(),
            wall_time_s: r.timing.launcher_wall_time_s,
        }
    }

    /// Megabytes (1e6 bytes) sent in total.
    pub fn mb_total(&self) -> f64 {
        self.bytes_total as f64 / 1e6
    }
}

/// How an episode ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// It ran to its end.
    Ok(Metrics),
    /// It failed with this error (one line).
    Failed(String),
}

/// One row of `episodes.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Experiment and episode.
    pub key: RowKey,
    /// The suite seed the episode ran with.
    pub seed: u64,
    /// Its metrics or its error.
    pub outcome: Outcome,
}

impl Row {
    /// The metrics of a successful row.
    pub fn metrics(&self) -> Option<&Metrics> {
        match &self.outcome {
            Outcome::Ok(m) => Some(m),
            Outcome::Failed(_) => None,
        }
    }

    /// The row as CSV fields, in [`HEADER`] order.
    pub fn to_fields(&self) -> Vec<String> {
        let run = &self.key.run;
        let mut fields = vec![
            self.key.experiment.name().to_string(),
            run.map.clone(),
            run.policy.name().to_string(),
            run.comm.name().to_string(),
            encoding_name(run.encoding).to_string(),
            run.robots.to_string(),
            run.start.to_string(),
            self.seed.to_string(),
        ];
        match &self.outcome {
            Outcome::Ok(m) => fields.extend([
                STATUS_OK.to_string(),
                m.explored_fraction.to_string(),
                m.reached_95.to_string(),
                m.ticks.to_string(),
                m.distance_cells.to_string(),
                m.distance_m.to_string(),
                m.bytes_map.to_string(),
                m.bytes_position.to_string(),
                m.bytes_total.to_string(),
                m.messages_map.to_string(),
                m.messages_position.to_string(),
                m.overlap.to_string(),
                m.decisions.to_string(),
                m.rounds.to_string(),
                m.end_reason.clone(),
                m.failed_robots.to_string(),
                m.wall_time_s.to_string(),
                String::new(),
            ]),
            Outcome::Failed(error) => {
                fields.push(STATUS_FAILED.to_string());
                fields.extend(std::iter::repeat_n(String::new(), METRIC_COLUMNS));
                fields.push(one_line(error));
            }
        }
        fields
    }

    /// Parses the fields of a CSV record (in [`HEADER`] order).
    pub fn from_fields(fields: &[String]) -> Result<Self> {
        if fields.len() != HEADER.len() {
            bail!("expected {} fields, found {}", HEADER.len(), fields.len());
        }
        let field = |name: &str| -> &str {
            HEADER
                .iter()
                .position(|h| *h == name)
                .map_or("", |i| fields[i].as_str())
        };
        let experiment = Experiment::from_name(field("experiment"))
            .with_context(|| format!("unknown experiment {:?}", field("experiment")))?;
        let run = RunKey {
            map: field("map").to_string(),
            policy: parse_policy(field("policy"))?,
            comm: parse_comm(field("comm"))?,
            encoding: parse_encoding(field("encoding"))?,
            robots: parse_num(field("robots"), "robots")?,
            start: parse_num(field("start"), "start")?,
        };
        let seed = parse_num(field("seed"), "seed")?;
        let outcome = match field("status") {
            STATUS_OK => Outcome::Ok(Metrics {
                explored_fraction: parse_num(field("explored_fraction"), "explored_fraction")?,
                reached_95: parse_num(field("reached_95"), "reached_95")?,
                ticks: parse_num(field("ticks"), "ticks")?,
                distance_cells: parse_num(field("distance_cells"), "distance_cells")?,
                distance_m: parse_num(field("distance_m"), "distance_m")?,
                bytes_map: parse_num(field("bytes_map"), "bytes_map")?,
                bytes_position: parse_num(field("bytes_position"), "bytes_position")?,
                bytes_total: parse_num(field("bytes_total"), "bytes_total")?,
                messages_map: parse_num(field("messages_map"), "messages_map")?,
                messages_position: parse_num(field("messages_position"), "messages_position")?,
                overlap: parse_num(field("overlap"), "overlap")?,
                decisions: parse_num(field("decisions"), "decisions")?,
                rounds: parse_num(field("rounds"), "rounds")?,
                end_reason: field("end_reason").to_string(),
                failed_robots: parse_num(field("failed_robots"), "failed_robots")?,
                wall_time_s: parse_num(field("wall_time_s"), "wall_time_s")?,
            }),
            STATUS_FAILED => Outcome::Failed(field("error").to_string()),
            other => bail!("unknown status {other:?}"),
        };
        Ok(Self {
            key: RowKey { experiment, run },
            seed,
            outcome,
        })
    }
}

fn parse_num<T: std::str::FromStr>(text: &str, name: &str) -> Result<T> {
    text.parse()
        .map_err(|_| anyhow::anyhow!("column {name}: cannot parse {text:?}"))
}

fn parse_policy(name: &str) -> Result<PolicyKind> {
    <PolicyKind as shared::choice::Choice>::from_name(name)
        .ok_or(())
        .map_err(|_| anyhow::anyhow!("unknown policy {name:?}"))
}

fn parse_comm(name: &str) -> Result<CommModel> {
    <CommModel as shared::choice::Choice>::from_name(name)
        .ok_or(())
        .map_err(|_| anyhow::anyhow!("unknown communication model {name:?}"))
}

fn parse_encoding(name: &str) -> Result<MapEncoding> {
    <MapEncoding as shared::choice::Choice>::from_name(name)
        .ok_or(())
        .map_err(|_| anyhow::anyhow!("unknown map encoding {name:?}"))
}

/// Replaces line breaks so that an error message fits one CSV record.
fn one_line(text: &str) -> String {
    text.split(['\n', '\r'])
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join(" | ")
}

/// Quotes a CSV field if it needs it (RFC 4180).
pub fn escape_field(field: &str) -> String {
    if field.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", field.replace('"', "\"\""))
    } else {
        field.to_string()
    }
}

/// Formats one CSV record (without the line break).
pub fn format_record(fields: &[String]) -> String {
    fields
        .iter()
        .map(|f| escape_field(f))
        .collect::<Vec<_>>()
        .join(",")
}

/// Splits one CSV record (a line without its line break) into fields.
pub fn parse_record(line: &str) -> Result<Vec<String>> {
    let mut fields = Vec::new();
    let mut field = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    let mut at_field_start = true;
    while let Some(c) = chars.next() {
        if quoted {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    field.push('"');
                    chars.next();
                }
                '"' => quoted = false,
                _ => field.push(c),
            }
        } else {
            match c {
                '"' if at_field_start => {
                    quoted = true;
                    at_field_start = false;
                }
                ',' => {
                    fields.push(std::mem::take(&mut field));
                    at_field_start = true;
                }
                _ => {
                    field.push(c);
                    at_field_start = false;
                }
            }
        }
    }
    if quoted {
        bail!("unterminated quoted field");
    }
    fields.push(field);
    Ok(fields)
}

/// What `episodes.csv` held when the evaluation started.
#[derive(Debug, Default)]
pub struct Loaded {
    /// The rows that parsed, in file order.
    pub rows: Vec<Row>,
    /// Lines that did not parse (line number, reason); their episodes run again.
    pub bad_lines: Vec<(usize, String)>,
    /// True if the last line was cut off (the process died while writing) and was removed.
    pub truncated_tail: bool,
}

/// Reads `episodes.csv`, if it exists, and cuts off a partial last line so that appending
/// continues on a fresh line.
pub fn load(path: &Path) -> Result<Loaded> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Loaded::default()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let mut loaded = Loaded::default();
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    if complete.len() < text.len() {
        loaded.truncated_tail = true;
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        file.set_len(complete.len() as u64)
            .with_context(|| format!("truncating the partial last line of {}", path.display()))?;
    }
    let mut lines = complete.lines().enumerate();
    match lines.next() {
        None => return Ok(loaded),
        Some((_, header)) => {
            if header != HEADER.join(",") {
                bail!(
                    "{} has a different header than this version of dme eval writes; use another --out",
                    path.display()
                );
            }
        }
    }
    for (i, line) in lines {
        match parse_record(line).and_then(|fields| Row::from_fields(&fields)) {
            Ok(row) => loaded.rows.push(row),
            Err(e) => loaded.bad_lines.push((i + 1, format!("{e:#}"))),
        }
    }
    Ok(loaded)
}

/// Replaces `episodes.csv` with the header and `rows` (written beside it, then renamed
/// over it, so that an interruption leaves either the old file or the new one).
pub fn rewrite(path: &Path, rows: &[Row]) -> Result<()> {
    let tmp = path.with_extension("csv.tmp");
    match std::fs::remove_file(&tmp) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(e).with_context(|| format!("removing {}", tmp.display()));
        }
        _ => {}
    }
    let mut writer = CsvWriter::open(&tmp)?;
    for row in rows {
        writer.append(row)?;
    }
    drop(writer);
    std::fs::rename(&tmp, path)
        .with_context(|| format!("replacing {} with {}", path.display(), tmp.display()))
}

/// Appends rows to `episodes.csv`, one flushed line per row.
#[derive(Debug)]
pub struct CsvWriter {
    file: std::fs::File,
}

impl CsvWriter {
    /// Opens `path` for appending, writing the header if the file is new or empty.
    pub fn open(path: &Path) -> Result<Self> {
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        let len = file
            .metadata()
            .with_context(|| format!("reading the size of {}", path.display()))?
            .len();
        if len == 0 {
            writeln!(file, "{}", HEADER.join(","))
                .with_context(|| format!("writing {}", path.display()))?;
            file.flush()?;
        }
        Ok(Self { file })
    }

    /// Appends one row and flushes it to the file.
    pub fn append(&mut self, row: &Row) -> Result<()> {
        writeln!(self.file, "{}", format_record(&row.to_fields()))
            .and_then(|()| self.file.flush())
            .context("appending to episodes.csv")
    }
}

/// The rows of the current plan, one per key: the last successful row, else the last failed.
pub fn latest_by_key(rows: &[Row]) -> HashMap<RowKey, Row> {
    let mut latest: HashMap<RowKey, Row> = HashMap::new();
    for row in rows {
        let keep_old = latest
            .get(&row.key)
            .is_some_and(|old| old.metrics().is_some() && row.metrics().is_none());
        if !keep_old {
            latest.insert(row.key.clone(), row.clone());
        }
    }
    latest
}

/// What a resumed evaluation still has to do.
#[derive(Debug, Default)]
pub struct ResumeWork {
    /// Episodes to run, each with only the experiments that still lack a row.
    pub to_run: Vec<PlannedEpisode>,
    /// Rows to add without running anything: the episode already ran (successfully) for
    /// another experiment, so its row is attributed to this one too.
    pub to_copy: Vec<Row>,
    /// Rows of the plan already present.
    pub done: usize,
}

/// Splits the plan into what is done, what can be copied and what must run. Only
/// successful rows count as done: failed episodes are retried.
pub fn resume(plan: &[PlannedEpisode], existing: &[Row]) -> ResumeWork {
    let mut ok_keys: HashSet<&RowKey> = HashSet::new();
    let mut ok_runs: HashMap<&RunKey, &Row> = HashMap::new();
    for row in existing {
        if row.metrics().is_some() {
            ok_keys.insert(&row.key);
            ok_runs.insert(&row.key.run, row);
        }
    }
    let mut work = ResumeWork::default();
    for episode in plan {
        let missing: Vec<Experiment> = episode
            .experiments
            .iter()
            .copied()
            .filter(|&experiment| {
                !ok_keys.contains(&RowKey {
                    experiment,
                    run: episode.run.clone(),
                })
            })
            .collect();
        work.done += episode.experiments.len() - missing.len();
        if missing.is_empty() {
            continue;
        }
        match ok_runs.get(&episode.run) {
            Some(row) => work
                .to_copy
                .extend(missing.into_iter().map(|experiment| Row {
                    key: RowKey {
                        experiment,
                        run: episode.run.clone(),
                    },
                    ..(*row).clone()
                })),
            None => work.to_run.push(PlannedEpisode {
                experiments: missing,
                ..episode.clone()
            }),
        }
    }
    work
}
