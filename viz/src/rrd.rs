//! Recordings on disk: merging the processes' parts into one `.rrd`, and reading a
//! recording back into a summary (for tests and `dme` itself).

use crate::{MergeStats, VizError, entity};
use re_log_encoding::{Decoder, Encoder, EncodingOptions};
use re_sdk::log::{Chunk, LogMsg};
use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

fn rrd_error(path: &Path, e: impl std::fmt::Display) -> VizError {
    VizError::Rrd {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

fn io_error(path: &Path, source: std::io::Error) -> VizError {
    VizError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Every `.rrd` file under `dir` (one level of recording directories, then the parts), in
/// name order.
fn parts_under(dir: &Path) -> Result<Vec<PathBuf>, VizError> {
    let mut parts = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).map_err(|e| io_error(&d, e))? {
            let path = entry.map_err(|e| io_error(&d, e))?.path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|x| x == "rrd") {
                parts.push(path);
            }
        }
    }
    parts.sort();
    Ok(parts)
}

/// Decodes the messages of one `.rrd` file; a decoding error, or bytes left over at the
/// end (a file cut short while a message was written), ends the file: the messages before
/// it are returned with what went wrong.
fn decode(path: &Path) -> Result<(Vec<LogMsg>, Option<String>), VizError> {
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    let len = file.metadata().map_err(|e| io_error(path, e))?.len();
    let mut msgs = Vec::new();
    let mut decoder = match Decoder::<LogMsg>::decode_eager(BufReader::new(file)) {
        Ok(d) => d,
        Err(e) => return Ok((msgs, Some(e.to_string()))),
    };
    for msg in decoder.by_ref() {
        match msg {
            Ok(m) => msgs.push(m),
            Err(e) => return Ok((msgs, Some(e.to_string()))),
        }
    }
    let read = decoder.num_bytes_processed();
    if read < len {
        let left = len - read;
        return Ok((
            msgs,
            Some(format!(
                "{left} bytes at the end do not decode (cut short?)"
            )),
        ));
    }
    Ok((msgs, None))
}

/// Merges every part under `parts_dir` into the one recording file `out` (each
/// recording's store information once, then every data message in part order), and
/// removes `parts_dir`. A damaged part is merged up to its damage and reported.
pub fn merge(parts_dir: &Path, out: &Path) -> Result<MergeStats, VizError> {
    let parts = parts_under(parts_dir)?;
    let tmp = out.with_extension("rrd.tmp");
    let file = std::fs::File::create(&tmp).map_err(|e| io_error(&tmp, e))?;
    let mut encoder = Encoder::new_eager(
        re_log_encoding::CrateVersion::LOCAL,
        EncodingOptions::PROTOBUF_COMPRESSED,
        BufWriter::new(file),
    )
    .map_err(|e| rrd_error(&tmp, e))?;
    let mut stats = MergeStats {
        parts: parts.len(),
        ..MergeStats::default()
    };
    let mut stores = HashSet::new();
    for part in &parts {
        let (msgs, damage) = decode(part)?;
        for msg in msgs {
            if let LogMsg::SetStoreInfo(info) = &msg
                && !stores.insert(info.info.store_id.clone())
            {
                continue;
            }
            encoder.append(&msg).map_err(|e| rrd_error(&tmp, e))?;
            stats.messages += 1;
        }
        if let Some(reason) = damage {
            stats.damaged.push((part.clone(), reason));
        }
    }
    encoder.finish().map_err(|e| rrd_error(&tmp, e))?;
    drop(encoder);
    std::fs::rename(&tmp, out).map_err(|e| io_error(out, e))?;
    std::fs::remove_dir_all(parts_dir).map_err(|e| io_error(parts_dir, e))?;
    Ok(stats)
}

/// What one entity path holds in a recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EntityStats {
    /// Rows logged on the tick timeline (one per log call).
    pub rows: usize,
    /// Rows logged as static data.
    pub static_rows: usize,
    /// The ticks of the timeline rows, sorted.
    pub ticks: Vec<i64>,
    /// For scalar plots, the value at the latest tick.
    pub last_scalar: Option<f64>,
}

/// A recording file read back: its recordings and what each entity path holds (over all of
/// them).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// The recording ids in the file.
    pub recordings: BTreeSet<String>,
    /// Per entity path (without the leading `/`).
    pub entities: BTreeMap<String, EntityStats>,
}

/// Reads the recording file `path` into a [`Summary`].
pub fn summary(path: &Path) -> Result<Summary, VizError> {
    let (msgs, damage) = decode(path)?;
    if let Some(reason) = damage {
        return Err(rrd_error(path, reason));
    }
    let timeline = re_sdk::TimelineName::from_static_str(entity::TIMELINE);
    let scalar = re_sdk_types::archetypes::Scalars::descriptor_scalars().component;
    let mut out = Summary::default();
    let mut last_scalar_tick: BTreeMap<String, i64> = BTreeMap::new();
    for msg in msgs {
        let (store, arrow) = match msg {
            LogMsg::ArrowMsg(store, arrow) => (store, arrow),
            LogMsg::SetStoreInfo(info) => {
                if info.info.store_id.is_recording() {
                    out.recordings
                        .insert(info.info.store_id.recording_id().to_string());
                }
                continue;
            }
            LogMsg::BlueprintActivationCommand(_) => continue,
        };
        if !store.is_recording() {
            // The viewer layout (a blueprint store), not data.
            continue;
        }
        out.recordings.insert(store.recording_id().to_string());
        let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| rrd_error(path, e))?;
        let name = chunk.entity_path().to_string();
        let name = name.trim_start_matches('/').to_string();
        let stats = out.entities.entry(name.clone()).or_default();
        if chunk.is_static() {
            stats.static_rows += chunk.num_rows();
            continue;
        }
        let Some(times) = chunk.timelines().get(&timeline) else {
            continue;
        };
        let ticks = times.times_raw();
        stats.rows += chunk.num_rows();
        stats.ticks.extend_from_slice(ticks);
        for (&t, values) in ticks.iter().zip(chunk.iter_slices::<f64>(scalar)) {
            let newer = last_scalar_tick.get(&name).is_none_or(|&last| t >= last);
            if newer && let Some(&v) = values.first() {
                stats.last_scalar = Some(v);
                last_scalar_tick.insert(name.clone(), t);
            }
        }
    }
    for stats in out.entities.values_mut() {
        stats.ticks.sort_unstable();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{EpisodeRecording, Recorder, Role, VizConfig};
    use shared::grid::{Belief, Cell, Truth};

    fn temp(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("viz-rrd-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    fn config(parts: &Path) -> VizConfig {
        VizConfig {
            connect: None,
            parts_dir: Some(parts.to_path_buf()),
            map_every: 3,
            recording_prefix: "t".into(),
            eval_every: 0,
        }
    }

    /// Two processes' parts of one recording, and a part of a second recording.
    fn record(parts: &Path) {
        let cfg = config(parts);
        let ep = |k: &str| EpisodeRecording {
            recording_id: cfg.recording_id(k),
            log: true,
        };
        let mut server = Recorder::open(&cfg, &ep("a"), Role::Server).expect("server");
        server.tick(0);
        server.truth(2, 1, &[Truth::Free, Truth::Occupied]);
        for t in 0..4 {
            server.tick(t);
            server.pose(0, Cell::new(0, 0), true);
            server.metrics(0.25 * t as f64, t as f64, 10 * t);
        }
        server.finish().expect("server flush");
        let mut robot = Recorder::open(&cfg, &ep("a"), Role::Robot(0)).expect("robot");
        for t in 0..7 {
            robot.tick(t);
            if robot.map_due(t) {
                robot.belief(
                    0,
                    2,
                    1,
                    &[Belief::Free, Belief::Unknown],
                    Cell::new(0, 0),
                    std::iter::empty(),
                );
            }
        }
        robot.finish().expect("robot flush");
        let mut other = Recorder::open(&cfg, &ep("b"), Role::Server).expect("other");
        other.tick(5);
        other.pose(0, Cell::new(1, 0), false);
        other.finish().expect("other flush");
    }

    #[test]
    fn parts_merge_into_one_file_that_reads_back() {
        let dir = temp("merge");
        let parts = dir.join("x.rrd.parts");
        record(&parts);
        let out = dir.join("x.rrd");
        let stats = merge(&parts, &out).expect("merge");
        assert_eq!(stats.parts, 3);
        assert!(stats.damaged.is_empty(), "{:?}", stats.damaged);
        assert!(!parts.exists(), "parts removed");
        let s = summary(&out).expect("summary");
        let ids: Vec<&str> = s.recordings.iter().map(String::as_str).collect();
        assert_eq!(ids, ["t-a", "t-b"]);
        assert_eq!(s.entities[entity::TRUTH].static_rows, 1);
        assert_eq!(s.entities[&entity::pose(0)].ticks, vec![0, 1, 2, 3, 5]);
        assert_eq!(s.entities[entity::COVERAGE].last_scalar, Some(0.75));
        assert_eq!(s.entities[entity::BYTES].last_scalar, Some(30.0));
        // A map at ticks 0, 3 and 6: every 3 ticks.
        assert_eq!(s.entities[&entity::belief(0)].ticks, vec![0, 3, 6]);
        std::fs::remove_dir_all(&dir).expect("clean");
    }

    #[test]
    fn a_truncated_part_is_merged_up_to_its_damage_and_reported() {
        let dir = temp("trunc");
        let parts = dir.join("y.rrd.parts");
        record(&parts);
        let victim = parts.join("t-a").join(Role::Robot(0).part_name());
        let bytes = std::fs::read(&victim).expect("part");
        std::fs::write(&victim, &bytes[..bytes.len() * 2 / 3]).expect("truncate");
        let out = dir.join("y.rrd");
        let stats = merge(&parts, &out).expect("merge");
        assert_eq!(stats.damaged.len(), 1, "{stats:?}");
        assert_eq!(stats.damaged[0].0, victim);
        let s = summary(&out).expect("the merged file is whole");
        assert_eq!(s.entities[&entity::pose(0)].ticks, vec![0, 1, 2, 3, 5]);
        std::fs::remove_dir_all(&dir).expect("clean");
    }

    #[test]
    fn a_file_that_is_not_a_recording_is_an_error() {
        let dir = temp("bad");
        let bad = dir.join("bad.rrd");
        std::fs::write(&bad, b"not an rrd at all").expect("write");
        assert!(matches!(summary(&bad), Err(VizError::Rrd { .. })));
        std::fs::remove_dir_all(&dir).expect("clean");
    }
}
