//! The Markdown side of the evaluation: one table file per experiment (best per row in
//! bold) and `report.md`, which states the setup and embeds the tables and figures.

use super::aggregate::{
    CommTable, DistanceResults, HeadToHead, Paired, Ranking, Reached, Results, ScalingResults,
    TimeResults,
};
use super::plan::{Experiment, FIG_DISTANCE, FIG_SCALING, encoding_name};
use super::suite::{Limits, NO_ROUND_LIMIT};
use crate::stats::{Summary, smallest};
use serde::Serialize;
use shared::config::PolicyKind;
use std::fmt::Write;

/// The paper's reduction in distance of DME-DRL against the second method (IV.A).
pub const PAPER_DISTANCE_REDUCTION: f64 = 0.1084;
/// The paper's time saving of DME-DRL against the second method, NF (IV.B).
pub const PAPER_TIME_REDUCTION: f64 = 0.0327;
/// The paper's data saved by LC against CC (IV.C).
pub const PAPER_LC_SAVED: f64 = 0.7773;
/// How much farther LC travelled than CC in the paper (IV.C).
pub const PAPER_LC_EXTRA_DISTANCE: f64 = 0.1078;

/// Decimals of distances (m) and times (ticks) in the tables.
const DECIMALS_DISTANCE: usize = 1;
/// Decimals of megabytes in the tables.
const DECIMALS_MB: usize = 3;
/// Decimals of the team overlap.
const DECIMALS_OVERLAP: usize = 2;
/// Failed episodes listed in full in the report; the rest are counted.
const MAX_FAILED_LISTED: usize = 20;

/// One cell of a Markdown table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TableCell {
    /// The text.
    pub text: String,
    /// Set in bold.
    pub bold: bool,
}

impl TableCell {
    /// A plain cell.
    pub fn plain(text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            bold: false,
        }
    }
}

/// A Markdown table with a header row; cells marked bold are wrapped in `**`.
pub fn markdown_table(header: &[String], rows: &[Vec<TableCell>]) -> String {
    let mut out = String::new();
    let line = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    out.push_str(&line(header.to_vec()));
    out.push_str(&line(header.iter().map(|_| "---".to_string()).collect()));
    for row in rows {
        out.push_str(&line(
            row.iter()
                .map(|c| {
                    if c.bold && !c.text.is_empty() {
                        format!("**{}**", c.text)
                    } else {
                        c.text.clone()
                    }
                })
                .collect(),
        ));
    }
    out
}

/// Rounds to `decimals` so that bolding compares what the table shows.
fn rounded(v: f64, decimals: usize) -> f64 {
    let scale = 10f64.powi(decimals as i32);
    (v * scale).round() / scale
}

/// Cells for `texts`, the smallest of `values` (rounded as shown) in bold.
pub fn bold_smallest(
    texts: Vec<String>,
    values: &[Option<f64>],
    decimals: usize,
) -> Vec<TableCell> {
    let shown: Vec<Option<f64>> = values
        .iter()
        .map(|v| v.map(|v| rounded(v, decimals)))
        .collect();
    texts
        .into_iter()
        .zip(smallest(&shown))
        .map(|(text, bold)| TableCell { text, bold })
        .collect()
}

/// `mean ± ci` (or the mean alone without an interval), `–` for no value.
fn mean_ci(s: Option<&Summary>, decimals: usize) -> String {
    match s {
        None => "–".to_string(),
        Some(s) => match s.ci95 {
            Some(ci) => format!("{:.*} ± {:.*}", decimals, s.mean, decimals, ci),
            None => format!("{:.*}", decimals, s.mean),
        },
    }
}

/// Appends `(k/n)` when only k of the n episodes reached 95 % coverage.
fn with_reached(text: String, r: Reached) -> String {
    if r.incomplete() {
        format!("{text} ({}/{})", r.reached, r.finished)
    } else {
        text
    }
}

/// What `(k/n)` after a distance means.
const REACHED_NOTE: &str = "`(k/n)`: only k of the n episodes reached 95 % before the round or \
    tick limit; the others count with the distance walked up to the limit, which makes an \
    incomplete exploration look cheap.";

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.decimals$}"))
}

fn percent(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{:.1} %", 100.0 * v))
}

/// A number the paper reports, with its two decimals.
fn paper_percent(v: f64) -> String {
    format!("{:.2} %", 100.0 * v)
}

/// Facts about one map of the suite, for the map table.
#[derive(Debug, Clone, Serialize)]
pub struct MapFacts {
    /// Id in tables and figures.
    pub id: usize,
    /// Map spec.
    pub spec: String,
    /// Short name.
    pub name: String,
    /// Width in cells.
    pub width: u32,
    /// Height in cells.
    pub height: u32,
    /// Metres per cell.
    pub resolution: f64,
    /// Reachable free cells.
    pub reachable_cells: usize,
    /// The limits of its episodes.
    pub limits: Limits,
    /// Experiments that use it.
    pub experiments: Vec<&'static str>,
}

/// Characters of a HouseExpo id (32 hex digits) kept in a short name.
const HOUSEEXPO_ID_SHOWN: usize = 8;

/// A short name of a map spec: `office 1000000` for a generated map, `houseexpo 0004d52d`
/// for a HouseExpo plan (named by its 32-digit id), else the map's name.
pub fn short_name(spec: &str, loaded_name: &str) -> String {
    let houseexpo_id =
        loaded_name.len() == 32 && loaded_name.chars().all(|c| c.is_ascii_hexdigit());
    if houseexpo_id && !spec.starts_with("gen:") {
        return format!("houseexpo {}", &loaded_name[..HOUSEEXPO_ID_SHOWN]);
    }
    match spec.strip_prefix("gen:") {
        Some(rest) => {
            let mut parts = rest.split(':');
            let family = parts.next().unwrap_or_default();
            let seed = parts
                .find_map(|p| p.strip_prefix("seed="))
                .unwrap_or_default();
            format!("{family} {seed}").trim().to_string()
        }
        None => loaded_name.to_string(),
    }
}

/// Names and map facts the tables need.
#[derive(Debug, Clone, Copy)]
pub struct TableContext<'a> {
    /// Every map of the suite.
    pub maps: &'a [MapFacts],
    /// Start configurations per map.
    pub starts: u32,
    /// Team size of experiments 1 to 3.
    pub robots: u32,
}

impl TableContext<'_> {
    fn name(&self, id: usize) -> String {
        self.maps
            .iter()
            .find(|m| m.id == id)
            .map_or_else(String::new, |m| m.name.clone())
    }
}

fn policy_header(first: &[&str], policies: &[PolicyKind]) -> Vec<String> {
    first
        .iter()
        .map(|s| s.to_string())
        .chain(policies.iter().map(|p| p.name().to_string()))
        .collect()
}

fn ranking_sentence(r: &Ranking, what: &str, unit: &str, paper: &str) -> String {
    let Some((best, second)) = r.best_two() else {
        return format!("Fewer than two methods have {what} on a common map; no ranking.\n");
    };
    let avg = |p: PolicyKind| r.averages.iter().find(|a| a.0 == p).map_or(0.0, |a| a.1);
    let wins = |p: PolicyKind| r.wins.iter().find(|w| w.0 == p).map_or(0, |w| w.1);
    format!(
        "Best on average: **{}** ({:.1} {unit}, best on {} of {} maps), second {} ({:.1} {unit}): \
         a reduction of **{}** (1 - best / second, of the averages over the {} maps where every \
         method has a value). {paper}\n",
        best.name(),
        avg(best),
        wins(best),
        r.common_maps,
        second.name(),
        avg(second),
        r.reduction
            .map_or_else(|| "–".to_string(), |v| format!("{:.2} %", 100.0 * v)),
        r.common_maps
    )
}

/// Experiment 1's table and summary (the body of `distance.md`).
pub fn distance_section(d: &DistanceResults, ctx: TableContext<'_>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Total distance travelled by the team in metres, {} robots, mean ± 95 % CI over {} start \
         configurations per map (LC, full maps). Best per row in bold.\n",
        ctx.robots, ctx.starts
    );
    let _ = writeln!(out, "![Distance travelled per map]({FIG_DISTANCE})\n");
    let mut rows = Vec::new();
    for (i, &id) in d.map_ids.iter().enumerate() {
        let texts = d.cells[i]
            .iter()
            .zip(&d.reached[i])
            .map(|(c, r)| with_reached(mean_ci(c.as_ref(), DECIMALS_DISTANCE), *r))
            .collect();
        let means: Vec<Option<f64>> = d.cells[i].iter().map(|c| c.map(|s| s.mean)).collect();
        let mut row = vec![
            TableCell::plain(id.to_string()),
            TableCell::plain(ctx.name(id)),
        ];
        row.extend(bold_smallest(texts, &means, DECIMALS_DISTANCE));
        rows.push(row);
    }
    rows.push(average_row(&d.policies, &d.ranking, DECIMALS_DISTANCE));
    rows.push(wins_row(&d.policies, &d.ranking));
    out.push_str(&markdown_table(
        &policy_header(&["Map", "Name"], &d.policies),
        &rows,
    ));
    out.push('\n');
    if d.reached.iter().flatten().any(Reached::incomplete) {
        let _ = writeln!(out, "{REACHED_NOTE}\n");
    }
    out.push_str(&ranking_sentence(
        &d.ranking,
        "a distance",
        "m",
        &format!(
            "(Paper: DME-DRL {} below the second.)",
            paper_percent(PAPER_DISTANCE_REDUCTION)
        ),
    ));
    if d.vs_nf_all.iter().any(Option::is_some) {
        let _ = writeln!(
            out,
            "\nDistance saved against nf, paired by start configuration on each map and by \
             (map, start configuration) over all maps: {PAIRED_NOTE}:\n"
        );
        let mut labels: Vec<[String; 2]> = d
            .map_ids
            .iter()
            .map(|&id| [id.to_string(), ctx.name(id)])
            .collect();
        labels.push(["All maps".to_string(), format!("{} maps", d.map_ids.len())]);
        let rows: Vec<Vec<Option<Paired>>> = d
            .vs_nf
            .iter()
            .cloned()
            .chain(std::iter::once(d.vs_nf_all.clone()))
            .collect();
        out.push_str(&vs_nf_table(&["Map", "Name"], &labels, &d.policies, &rows));
    }
    let all = [format!("over all {} maps", d.map_ids.len())];
    out.push_str(&head_to_head_lines(&d.head_to_head, &all));
    if ctx.robots > 1 {
        out.push_str(&overlap_table(d, ctx));
    }
    if d.failed > 0 {
        let _ = writeln!(out, "\n{} episodes failed and are not counted.", d.failed);
    }
    out
}

fn average_row(policies: &[PolicyKind], r: &Ranking, decimals: usize) -> Vec<TableCell> {
    let values: Vec<Option<f64>> = policies
        .iter()
        .map(|p| r.averages.iter().find(|a| a.0 == *p).map(|a| a.1))
        .collect();
    let texts = values.iter().map(|v| opt(*v, decimals)).collect();
    let mut row = vec![
        TableCell::plain("Average"),
        TableCell::plain(format!("{} maps", r.common_maps)),
    ];
    row.extend(bold_smallest(texts, &values, decimals));
    row
}

/// `Reached 95 %`: how many of each method's successful episodes reached 95 %, over every
/// map of the table.
fn reached_row(policies: &[PolicyKind], reached: &[(PolicyKind, Reached)]) -> Vec<TableCell> {
    let mut row = vec![TableCell::plain("Reached 95 %"), TableCell::plain("")];
    row.extend(policies.iter().map(|p| {
        let r = reached
            .iter()
            .find(|r| r.0 == *p)
            .map_or_else(Reached::default, |r| r.1);
        TableCell::plain(format!("{}/{}", r.reached, r.finished))
    }));
    row
}

fn wins_row(policies: &[PolicyKind], r: &Ranking) -> Vec<TableCell> {
    let mut row = vec![TableCell::plain("Best on"), TableCell::plain("")];
    row.extend(policies.iter().map(|p| {
        let wins = r.wins.iter().find(|w| w.0 == *p).map_or(0, |w| w.1);
        TableCell::plain(format!("{wins}/{}", r.common_maps))
    }));
    row
}

/// Experiment 2's table and summary (the body of `time.md`).
pub fn time_section(t: &TimeResults, ctx: TableContext<'_>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Ticks until the team had sensed 95 % of the reachable free cells, {} robots, mean over \
         the start configurations that reached 95 % (of {} per map; `(k/n)` when only k of the n \
         finished episodes did). Best per row in bold.\n",
        ctx.robots, ctx.starts
    );
    let mut rows = Vec::new();
    for (i, &id) in t.map_ids.iter().enumerate() {
        let texts = t.cells[i]
            .iter()
            .map(|c| {
                let mean = opt(c.summary.map(|s| s.mean), DECIMALS_DISTANCE);
                if c.reached < c.finished {
                    format!("{mean} ({}/{})", c.reached, c.finished)
                } else {
                    mean
                }
            })
            .collect();
        let means: Vec<Option<f64>> = t.cells[i]
            .iter()
            .map(|c| c.summary.map(|s| s.mean))
            .collect();
        let mut row = vec![
            TableCell::plain(id.to_string()),
            TableCell::plain(ctx.name(id)),
        ];
        row.extend(bold_smallest(texts, &means, DECIMALS_DISTANCE));
        rows.push(row);
    }
    rows.push(average_row(&t.policies, &t.ranking, DECIMALS_DISTANCE));
    rows.push(wins_row(&t.policies, &t.ranking));
    rows.push(reached_row(&t.policies, &t.reached));
    out.push_str(&markdown_table(
        &policy_header(&["Map", "Name"], &t.policies),
        &rows,
    ));
    out.push('\n');
    out.push_str(&ranking_sentence(
        &t.ranking,
        "a time",
        "ticks",
        &format!(
            "(Paper: DME-DRL {} below NF, the second.)",
            paper_percent(PAPER_TIME_REDUCTION)
        ),
    ));
    let not: Vec<String> = t
        .not_reached
        .iter()
        .map(|(p, n)| format!("{} {n}", p.name()))
        .collect();
    let total: usize = t.not_reached.iter().map(|(_, n)| n).sum();
    let _ = writeln!(
        out,
        "\nEpisodes that did not reach 95 % within the limits (not counted above; the row \
         `Reached 95 %` counts those that did): {total} ({}).",
        not.join(", ")
    );
    if t.failed > 0 {
        let _ = writeln!(out, "\n{} episodes failed and are not counted.", t.failed);
    }
    out
}

fn comm_table(t: &CommTable, ctx: TableContext<'_>) -> String {
    let header: Vec<String> = [
        "Map",
        "Name",
        "Distance NC (m)",
        "Distance CC (m)",
        "Distance LC (m)",
        "Data CC (MB)",
        "Data LC (MB)",
        "LC saved",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut rows = Vec::new();
    for r in t.rows.iter().chain(std::iter::once(&t.average)) {
        let mut row = match r.map_id {
            Some(id) => vec![
                TableCell::plain(id.to_string()),
                TableCell::plain(ctx.name(id)),
            ],
            None => vec![TableCell::plain("Average"), TableCell::plain("")],
        };
        row.extend(bold_smallest(
            r.distance
                .iter()
                .map(|v| opt(*v, DECIMALS_DISTANCE))
                .collect(),
            &r.distance,
            DECIMALS_DISTANCE,
        ));
        row.extend(bold_smallest(
            r.mb.iter().map(|v| opt(*v, DECIMALS_MB)).collect(),
            &r.mb,
            DECIMALS_MB,
        ));
        row.push(TableCell::plain(percent(r.saved)));
        rows.push(row);
    }
    markdown_table(&header, &rows)
}

/// Experiment 3's tables and summary (the body of `comm.md`).
pub fn comm_section(tables: &[CommTable], ctx: TableContext<'_>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Distance travelled (m) and data sent peer to peer (MB = 1e6 bytes, map and position \
         messages with their headers) under no communication (NC), complete communication (CC: \
         maps within D2) and layered communication (LC: maps within D1, positions within D2), \
         {} robots, means over {} start configurations. NC sends nothing, so it is run once and \
         shown in both encodings' tables. LC saved = 1 - MB(LC) / MB(CC). Best distance and \
         smallest data per row in bold.\n",
        ctx.robots, ctx.starts
    );
    if tables.is_empty() {
        out.push_str("No method of --comm-policies is available; nothing to show.\n");
    }
    for t in tables {
        let _ = writeln!(
            out,
            "### {}, {} map encoding\n",
            t.policy.name(),
            encoding_name(t.encoding)
        );
        out.push_str(&comm_table(t, ctx));
        let _ = writeln!(
            out,
            "\nLC saved **{}** of the data CC sent and travelled {} more than CC (of the \
             averages). (Paper, DME-DRL with full maps: {} saved, {} more.)\n",
            percent(t.saved),
            percent(t.extra_distance),
            paper_percent(PAPER_LC_SAVED),
            paper_percent(PAPER_LC_EXTRA_DISTANCE)
        );
        if t.failed > 0 {
            let _ = writeln!(out, "{} episodes failed and are not counted.\n", t.failed);
        }
    }
    out
}

/// One scaling table: a row per team size, a column per method.
fn scaling_table(s: &ScalingResults, cells: &[Vec<Option<Summary>>]) -> String {
    let rows: Vec<Vec<TableCell>> = s
        .robot_counts
        .iter()
        .zip(cells.iter().zip(&s.reached))
        .map(|(robots, (cells, reached))| {
            let texts = cells
                .iter()
                .zip(reached)
                .map(|(c, r)| with_reached(mean_ci(c.as_ref(), DECIMALS_DISTANCE), *r))
                .collect();
            let means: Vec<Option<f64>> = cells.iter().map(|c| c.map(|s| s.mean)).collect();
            let mut row = vec![TableCell::plain(robots.to_string())];
            row.extend(bold_smallest(texts, &means, DECIMALS_DISTANCE));
            row
        })
        .collect();
    markdown_table(&policy_header(&["Robots"], &s.policies), &rows)
}

/// What the paired comparison with nf shows.
const PAIRED_NOTE: &str = "the mean of nf's distance minus the method's over the same \
    episodes, ± its 95 % CI, as a percentage of nf's mean (positive: the method walks less; \
    a CI that does not contain 0 is a difference the sample resolves)";

/// The paired comparison with nf: a row per entry of `rows` (labelled by the cells of
/// `labels`, under the headers `first`), a column per method that has a comparison.
fn vs_nf_table<const N: usize>(
    first: &[&str; N],
    labels: &[[String; N]],
    policies: &[PolicyKind],
    rows: &[Vec<Option<Paired>>],
) -> String {
    let columns: Vec<usize> = (0..policies.len())
        .filter(|&j| rows.iter().any(|row| row[j].is_some()))
        .collect();
    let shown: Vec<PolicyKind> = columns.iter().map(|&j| policies[j]).collect();
    let rows: Vec<Vec<TableCell>> = labels
        .iter()
        .zip(rows)
        .map(|(label, row)| {
            let mut cells: Vec<TableCell> = label.iter().map(TableCell::plain).collect();
            cells.extend(
                columns
                    .iter()
                    .map(|&j| TableCell::plain(paired_text(row[j], "-"))),
            );
            cells
        })
        .collect();
    markdown_table(&policy_header(first, &shown), &rows)
}

/// The team overlap per map and method (the cells sensed twice that the distance pays for).
fn overlap_table(d: &DistanceResults, ctx: TableContext<'_>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\nTeam overlap, mean ± 95 % CI over the start configurations: each robot's sensed \
         cells summed over the team's, minus 1 (0: no cell sensed by two robots; lower: less \
         ground covered twice).\n"
    );
    let rows: Vec<Vec<TableCell>> = d
        .map_ids
        .iter()
        .zip(&d.overlap)
        .map(|(&id, row)| {
            let mut cells = vec![
                TableCell::plain(id.to_string()),
                TableCell::plain(ctx.name(id)),
            ];
            cells.extend(
                row.iter()
                    .map(|c| TableCell::plain(mean_ci(c.as_ref(), DECIMALS_OVERLAP))),
            );
            cells
        })
        .collect();
    out.push_str(&markdown_table(
        &policy_header(&["Map", "Name"], &d.policies),
        &rows,
    ));
    out
}

/// A paired saving as `m ± h %` (or `m %` from one pair), `none` without pairs.
fn paired_text(p: Option<Paired>, none: &str) -> String {
    p.map_or_else(
        || none.to_string(),
        |p| match p.percent() {
            (m, Some(h)) => format!("{m:.1} ± {h:.1} %"),
            (m, None) => format!("{m:.1} %"),
        },
    )
}

/// The learned methods against each other (see `aggregate::HEAD_TO_HEAD`): a sentence per
/// pair, a paired saving per row labelled by `labels`; empty when no pair ran.
fn head_to_head_lines(pairs: &[HeadToHead], labels: &[String]) -> String {
    let mut out = String::new();
    for h in pairs {
        let values: Vec<String> = labels
            .iter()
            .zip(&h.rows)
            .map(|(label, row)| format!("{label} {}", paired_text(*row, "no pairs")))
            .collect();
        let _ = writeln!(
            out,
            "\n{} against {}, paired the same way (the mean of {}'s distance minus {}'s, as a \
             percentage of {}'s mean; positive: {} walks less): {}.",
            h.method.name(),
            h.base.name(),
            h.base.name(),
            h.method.name(),
            h.base.name(),
            h.method.name(),
            values.join("; ")
        );
    }
    out
}

/// Experiment 4's tables (the body of `scaling.md`).
pub fn scaling_section(s: &ScalingResults, n_maps: usize, ctx: TableContext<'_>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Total distance travelled (m) against the number of robots, mean ± 95 % CI over every \
         (map, start configuration) episode: {n_maps} map{} x {} start configurations (LC, \
         full maps). Best per row in bold.\n",
        if n_maps == 1 { "" } else { "s" },
        ctx.starts
    );
    let _ = writeln!(
        out,
        "![Distance against the number of robots]({FIG_SCALING})\n"
    );
    out.push_str(&scaling_table(s, &s.cells));
    let _ = writeln!(
        out,
        "\nPer robot (the team's distance divided by its size; the paper's \"average distance \
         travelled\" may mean this):\n"
    );
    out.push_str(&scaling_table(s, &s.per_robot));
    if s.vs_nf.iter().flatten().any(Option::is_some) {
        let _ = writeln!(
            out,
            "\nDistance saved against nf, paired by (map, start configuration): {PAIRED_NOTE}:\n"
        );
        let labels: Vec<[String; 1]> = s.robot_counts.iter().map(|r| [r.to_string()]).collect();
        out.push_str(&vs_nf_table(&["Robots"], &labels, &s.policies, &s.vs_nf));
    }
    let counts: Vec<String> = s
        .robot_counts
        .iter()
        .map(|&r| format!("{r} robot{}", if r == 1 { "" } else { "s" }))
        .collect();
    out.push_str(&head_to_head_lines(&s.head_to_head, &counts));
    if s.reached.iter().flatten().any(Reached::incomplete) {
        let _ = writeln!(out, "\n{REACHED_NOTE}");
    }
    if s.failed > 0 {
        let _ = writeln!(out, "\n{} episodes failed and are not counted.", s.failed);
    }
    out
}

/// The Markdown sections of the experiments the suite runs, in report order.
#[derive(Debug, Clone)]
pub struct Sections {
    /// (experiment, body).
    sections: Vec<Section>,
}

/// One experiment's Markdown.
#[derive(Debug, Clone)]
struct Section {
    experiment: Experiment,
    body: String,
}

/// The title of an experiment's section.
fn title(experiment: Experiment) -> &'static str {
    match experiment {
        Experiment::Distance => "1. Distance travelled (Figure 2)",
        Experiment::Time => "2. Time to 95 % coverage (Table II)",
        Experiment::Comm => "3. Communication: NC, CC, LC (Table III)",
        Experiment::Scaling => "4. Scaling with the number of robots (Figure 3)",
    }
}

impl Sections {
    /// Renders the section of every experiment with results.
    pub fn render(results: &Results, n_scaling_maps: usize, ctx: TableContext<'_>) -> Self {
        let mut sections = Vec::new();
        let mut push = |experiment, body| sections.push(Section { experiment, body });
        if let Some(d) = &results.distance {
            push(Experiment::Distance, distance_section(d, ctx));
        }
        if let Some(t) = &results.time {
            push(Experiment::Time, time_section(t, ctx));
        }
        if let Some(c) = &results.comm {
            push(Experiment::Comm, comm_section(&c.tables, ctx));
        }
        if let Some(s) = &results.scaling {
            push(Experiment::Scaling, scaling_section(s, n_scaling_maps, ctx));
        }
        Self { sections }
    }

    /// (experiment, title, body) of every section, in report order.
    pub fn iter(&self) -> impl Iterator<Item = (Experiment, &'static str, &str)> {
        self.sections
            .iter()
            .map(|s| (s.experiment, title(s.experiment), s.body.as_str()))
    }
}

/// What `report.md` states besides the results.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    /// What the suite reproduces (the title after "DME-DRL evaluation: ").
    pub title: &'a str,
    /// The map table shows each map's tick and round limits (they differ by map).
    pub limits_per_map: bool,
    /// The command line.
    pub command: &'a str,
    /// Lines describing the setup, one bullet each.
    pub setup: Vec<String>,
    /// Policies skipped and why.
    pub skipped: &'a [String],
    /// Warnings (training-range maps, unreadable CSV lines, ...).
    pub warnings: &'a [String],
    /// The maps.
    pub maps: &'a [MapFacts],
    /// Lines describing the episodes run, resumed and failed.
    pub episodes: Vec<String>,
    /// Failed episodes: (description, error).
    pub failed: Vec<(String, String)>,
}

/// `report.md`.
pub fn report_md(input: &ReportInput<'_>, sections: &Sections) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# DME-DRL evaluation: {}\n", input.title);
    let _ = writeln!(out, "Command: `{}`\n", input.command);
    let _ = writeln!(out, "## Setup\n");
    for line in &input.setup {
        let _ = writeln!(out, "- {line}");
    }
    out.push('\n');
    if !input.skipped.is_empty() {
        let _ = writeln!(out, "Skipped policies:\n");
        for line in input.skipped {
            let _ = writeln!(out, "- {line}");
        }
        out.push('\n');
    }
    if !input.warnings.is_empty() {
        let _ = writeln!(out, "Warnings:\n");
        for line in input.warnings {
            let _ = writeln!(out, "- {line}");
        }
        out.push('\n');
    }
    let _ = writeln!(out, "Episodes:\n");
    for line in &input.episodes {
        let _ = writeln!(out, "- {line}");
    }
    out.push('\n');
    let _ = writeln!(out, "### Maps\n");
    let mut header: Vec<String> = [
        "Id",
        "Spec",
        "Name",
        "Size (cells)",
        "m/cell",
        "Reachable cells",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if input.limits_per_map {
        header.push("Max ticks".to_string());
        header.push("Max rounds".to_string());
    }
    header.push("Experiments".to_string());
    let rows: Vec<Vec<TableCell>> = input
        .maps
        .iter()
        .map(|m| {
            let mut row = vec![
                TableCell::plain(m.id.to_string()),
                TableCell::plain(format!("`{}`", m.spec)),
                TableCell::plain(m.name.clone()),
                TableCell::plain(format!("{}x{}", m.width, m.height)),
                TableCell::plain(m.resolution.to_string()),
                TableCell::plain(m.reachable_cells.to_string()),
            ];
            if input.limits_per_map {
                row.push(TableCell::plain(m.limits.max_ticks.to_string()));
                row.push(TableCell::plain(if m.limits.max_rounds == NO_ROUND_LIMIT {
                    "none".to_string()
                } else {
                    m.limits.max_rounds.to_string()
                }));
            }
            row.push(TableCell::plain(m.experiments.join(", ")));
            row
        })
        .collect();
    out.push_str(&markdown_table(&header, &rows));
    out.push('\n');
    for (_, title, body) in sections.iter() {
        let _ = writeln!(out, "## {title}\n");
        out.push_str(body);
        out.push('\n');
    }
    if !input.failed.is_empty() {
        let _ = writeln!(out, "## Failed episodes\n");
        for (what, error) in input.failed.iter().take(MAX_FAILED_LISTED) {
            let _ = writeln!(out, "- {what}: `{error}`");
        }
        if input.failed.len() > MAX_FAILED_LISTED {
            let _ = writeln!(
                out,
                "- and {} more (see episodes.csv, status `failed`)",
                input.failed.len() - MAX_FAILED_LISTED
            );
        }
    }
    out
}

/// A standalone table file: a title, the section, and a pointer to the report.
pub fn table_file(title: &str, body: &str) -> String {
    format!("# {title}\n\n{body}\nSetup, maps and seed: see [report.md](report.md).\n")
}
