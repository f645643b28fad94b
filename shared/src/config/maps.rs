//! The distribution of training maps: which generated floor plan each training episode
//! plays, and the validation maps that span the same distribution.
//!
//! Syntax (what `dme train --maps` takes, and what [`MapDistribution`] prints):
//! `FAMILY[,FAMILY...]:LO-HI[:size=WxH|:size=LO-HI][:resolution=R|:resolution=LO-HI][:realism=F]`,
//! options in any order. Map seeds are drawn from `LO..=HI` (below [`EVAL_SEED_BASE`]), each
//! side from `size=LO-HI` cells, the resolution from `resolution=LO-HI` metres per cell
//! (rounded to 0.001), and each realism knob from `[0, F]` (rounded down to 0.01).
//!
//! Every draw depends only on the run seed and the episode index, and every quantity draws
//! from its own stream, so a distribution without the newer options gives exactly the specs
//! it always gave.

use crate::map::generator::{self, Family, Knob, Realism};
use crate::rng::{Stream, derive_seed, splitmix64};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::fmt;

#[cfg(test)]
mod tests;

/// First map seed of the held-out evaluation maps; training seed ranges stay below it.
pub const EVAL_SEED_BASE: u64 = 1_000_000;

/// Option keys after the seed range.
const KEYS: &str = "size, resolution, realism";

/// Knob intensities drawn per episode are rounded down to this step.
const KNOB_STEP: f64 = 0.01;
/// Resolutions drawn per episode are rounded to this step (metres per cell).
const RESOLUTION_STEP: f64 = 0.001;

/// Salts of the per-episode draws, one stream per quantity.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
enum Draw {
    Size = 0x7369_7a65,
    Resolution = 0x7265_736f,
    Realism = 0x7265_616c,
}

/// The distribution of training maps: generated floor plans of the given families with map
/// seeds from an inclusive range and, optionally, drawn sizes, resolutions and realism.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapDistribution {
    /// Generator families (`office`, `house`, `hospital`).
    pub families: Vec<String>,
    /// Smallest map seed.
    pub seed_lo: u64,
    /// Largest map seed.
    pub seed_hi: u64,
    /// Optional `WxH` size for every map.
    pub size: Option<(u32, u32)>,
    /// Optional side range `(LO, HI)` in cells: each side of each map drawn uniformly from
    /// `LO..=HI` (takes precedence over `size`).
    #[serde(default)]
    pub side_range: Option<(u32, u32)>,
    /// Optional resolution range `(LO, HI)` in metres per cell, `LO == HI` for a fixed one.
    #[serde(default)]
    pub resolution: Option<(f64, f64)>,
    /// Realism: each generator knob drawn uniformly from `[0, realism]` per map (0: none).
    #[serde(default)]
    pub realism: f64,
}

/// Why a map distribution string could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MapDistributionParseError {
    /// No family before the first `:`.
    #[error("expected FAMILY[,FAMILY...]:LO-HI[:OPTION=VALUE...], found no family")]
    NoFamily,
    /// A family the generator does not know.
    #[error("unknown generator family {family:?} (known: {known}; see dme maps list)")]
    UnknownFamily {
        /// The name given.
        family: String,
        /// The known family names, comma-separated.
        known: String,
    },
    /// No `LO-HI` seed range after the families.
    #[error("expected a seed range LO-HI after the families")]
    MissingSeedRange,
    /// A number or range that does not parse or is out of range.
    #[error("bad {what} {value:?}: {reason}")]
    BadValue {
        /// What the value is (`LO`, `HI`, `size`, `resolution`, `realism`).
        what: &'static str,
        /// The value as given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The seed range is empty.
    #[error("seed range {lo}-{hi} is empty: need LO <= HI")]
    EmptySeedRange {
        /// The smallest seed given.
        lo: u64,
        /// The largest seed given.
        hi: u64,
    },
    /// The seed range reaches into the evaluation seeds.
    #[error("need HI < {EVAL_SEED_BASE}, got {hi} (evaluation seeds start there)")]
    SeedTooLarge {
        /// The largest seed given.
        hi: u64,
    },
    /// An option that is not `key=value`.
    #[error("option {piece:?} is not of the form key=value")]
    NotKeyValue {
        /// The option as given.
        piece: String,
    },
    /// An option key that does not exist.
    #[error("unknown option {key:?} (valid: {KEYS})")]
    UnknownOption {
        /// The key given.
        key: String,
    },
    /// An option given twice.
    #[error("option {key:?} given twice")]
    RepeatedOption {
        /// The key given twice.
        key: String,
    },
}

impl MapDistribution {
    /// Parses the syntax in the module docs.
    pub fn parse(text: &str) -> Result<MapDistribution, MapDistributionParseError> {
        let mut parts = text.split(':');
        let families: Vec<String> = parts
            .next()
            .unwrap_or_default()
            .split(',')
            .map(|f| f.trim().to_string())
            .filter(|f| !f.is_empty())
            .collect();
        if families.is_empty() {
            return Err(MapDistributionParseError::NoFamily);
        }
        if let Some(unknown) = families.iter().find(|f| Family::from_name(f).is_none()) {
            return Err(MapDistributionParseError::UnknownFamily {
                family: unknown.clone(),
                known: generator::families()
                    .iter()
                    .map(|f| f.name)
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let (lo, hi) = parts
            .next()
            .and_then(|range| range.split_once('-'))
            .ok_or(MapDistributionParseError::MissingSeedRange)?;
        let seed = |what: &'static str, value: &str| {
            value
                .trim()
                .parse::<u64>()
                .map_err(|_| bad(what, value, "not a non-negative integer"))
        };
        let (seed_lo, seed_hi) = (seed("LO", lo)?, seed("HI", hi)?);
        if seed_lo > seed_hi {
            return Err(MapDistributionParseError::EmptySeedRange {
                lo: seed_lo,
                hi: seed_hi,
            });
        }
        if seed_hi >= EVAL_SEED_BASE {
            return Err(MapDistributionParseError::SeedTooLarge { hi: seed_hi });
        }
        let mut out = MapDistribution {
            families,
            seed_lo,
            seed_hi,
            size: None,
            side_range: None,
            resolution: None,
            realism: 0.0,
        };
        let mut seen: Vec<&str> = Vec::new();
        for piece in parts {
            let (key, value) = piece
                .split_once('=')
                .map(|(k, v)| (k.trim(), v.trim()))
                .ok_or_else(|| MapDistributionParseError::NotKeyValue {
                    piece: piece.to_string(),
                })?;
            if seen.contains(&key) {
                return Err(MapDistributionParseError::RepeatedOption {
                    key: key.to_string(),
                });
            }
            seen.push(key);
            match key {
                "size" => parse_size(value, &mut out)?,
                "resolution" => out.resolution = Some(parse_resolution(value)?),
                "realism" => out.realism = parse_realism(value)?,
                _ => {
                    return Err(MapDistributionParseError::UnknownOption {
                        key: key.to_string(),
                    });
                }
            }
        }
        Ok(out)
    }

    /// The map spec of training episode `episode` of a run seeded with `seed`, and its map
    /// seed; a pure function of `(seed, episode)`.
    pub fn spec_for(&self, seed: u64, episode: u32) -> (String, u64) {
        let h = derive_seed(seed, Stream::TrainMaps, u64::from(episode));
        let family = &self.families[(h % self.families.len().max(1) as u64) as usize];
        let span = self.seed_hi.saturating_sub(self.seed_lo) + 1;
        let map_seed = self.seed_lo + splitmix64(h) % span;
        let mut spec = format!("gen:{family}:seed={map_seed}");
        if let Some((lo, hi)) = self.side_range {
            let mut rng = draw_rng(h, Draw::Size);
            let width = rng.random_range(lo..=hi);
            let height = rng.random_range(lo..=hi);
            spec.push_str(&format!(":size={width}x{height}"));
        } else if let Some((width, height)) = self.size {
            spec.push_str(&format!(":size={width}x{height}"));
        }
        if let Some((lo, hi)) = self.resolution {
            let res = if lo == hi {
                lo
            } else {
                let drawn = draw_rng(h, Draw::Resolution).random_range(lo..=hi);
                round_to(drawn, RESOLUTION_STEP).clamp(lo, hi)
            };
            spec.push_str(&format!(":resolution={res}"));
        }
        if self.realism > 0.0 {
            let mut rng = draw_rng(h, Draw::Realism);
            let mut realism = Realism::default();
            for knob in Knob::ALL {
                let drawn = rng.random_range(0.0..=self.realism);
                *realism.knob_mut(knob) = floor_to(drawn, KNOB_STEP);
            }
            spec.push_str(&realism.to_string());
        }
        (spec, map_seed)
    }

    /// `n` validation map specs that span the distribution: map seeds `base_seed + k`, the
    /// families in turn, and sides, resolutions and realism levels each spread evenly over
    /// their ranges (every value of the spread used once, in orders shifted against each
    /// other so that shapes vary and size does not follow resolution). Every knob of map
    /// `k` gets the same level. A distribution without ranges or realism gives the specs it
    /// always gave.
    pub fn validation_specs(&self, base_seed: u64, n: u32) -> Vec<String> {
        let spread = |k: u32, shift: u32| -> f64 {
            if n <= 1 {
                0.5
            } else {
                f64::from((k + shift) % n) / f64::from(n - 1)
            }
        };
        (0..n)
            .map(|k| {
                let family = &self.families[k as usize % self.families.len().max(1)];
                let mut spec = format!("gen:{family}:seed={}", base_seed + u64::from(k));
                if let Some((lo, hi)) = self.side_range {
                    let side = |t: f64| lo + (t * f64::from(hi - lo)).round() as u32;
                    let width = side(spread(k, 0));
                    let height = side(spread(k, n / 2));
                    spec.push_str(&format!(":size={width}x{height}"));
                } else if let Some((width, height)) = self.size {
                    spec.push_str(&format!(":size={width}x{height}"));
                }
                if let Some((lo, hi)) = self.resolution {
                    let res = if lo == hi {
                        lo
                    } else {
                        round_to(lo + spread(k, n / 3) * (hi - lo), RESOLUTION_STEP).clamp(lo, hi)
                    };
                    spec.push_str(&format!(":resolution={res}"));
                }
                if self.realism > 0.0 {
                    let level = floor_to(spread(k, (2 * n) / 3) * self.realism, KNOB_STEP);
                    spec.push_str(&Realism::uniform(level).to_string());
                }
                spec
            })
            .collect()
    }

    /// True if a map seed falls inside this distribution's range.
    pub fn contains_seed(&self, map_seed: u64) -> bool {
        (self.seed_lo..=self.seed_hi).contains(&map_seed)
    }
}

impl fmt::Display for MapDistribution {
    /// The canonical form: families, seed range, then size, resolution and realism where
    /// set (`office,house:1-100000:size=100-500:resolution=0.05-0.1:realism=1`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}-{}",
            self.families.join(","),
            self.seed_lo,
            self.seed_hi
        )?;
        if let Some((lo, hi)) = self.side_range {
            write!(f, ":size={lo}-{hi}")?;
        } else if let Some((width, height)) = self.size {
            write!(f, ":size={width}x{height}")?;
        }
        match self.resolution {
            Some((lo, hi)) if lo == hi => write!(f, ":resolution={lo}")?,
            Some((lo, hi)) => write!(f, ":resolution={lo}-{hi}")?,
            None => {}
        }
        if self.realism != 0.0 {
            write!(f, ":realism={}", self.realism)?;
        }
        Ok(())
    }
}

impl std::str::FromStr for MapDistribution {
    type Err = MapDistributionParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        MapDistribution::parse(s)
    }
}

/// The stream of one quantity drawn for the episode hashed to `h`.
fn draw_rng(h: u64, draw: Draw) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(splitmix64(h ^ draw as u64))
}

/// `x` rounded to a multiple of `step` (a whole number of steps divided by the steps per
/// unit, which prints short: 0.073, not 0.07300000000000001).
fn round_to(x: f64, step: f64) -> f64 {
    let per_unit = (1.0 / step).round();
    (x * per_unit).round() / per_unit
}

/// `x` rounded down to a multiple of `step`.
fn floor_to(x: f64, step: f64) -> f64 {
    let per_unit = (1.0 / step).round();
    (x * per_unit).floor() / per_unit
}

fn bad(what: &'static str, value: &str, reason: &str) -> MapDistributionParseError {
    MapDistributionParseError::BadValue {
        what,
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

/// `size=WxH` (fixed) or `size=LO-HI` (each side drawn), within the generator's range.
fn parse_size(value: &str, out: &mut MapDistribution) -> Result<(), MapDistributionParseError> {
    let range = generator::MIN_SIZE_CELLS..=generator::MAX_SIZE_CELLS;
    let reason = format!(
        "expected WxH or LO-HI, sides between {} and {} cells",
        range.start(),
        range.end()
    );
    let side = |s: &str| s.trim().parse::<u32>().ok().filter(|n| range.contains(n));
    if let Some((w, h)) = value.split_once(['x', 'X']) {
        let (Some(w), Some(h)) = (side(w), side(h)) else {
            return Err(bad("size", value, &reason));
        };
        out.size = Some((w, h));
    } else if let Some((lo, hi)) = value.split_once('-') {
        let (Some(lo), Some(hi)) = (side(lo), side(hi)) else {
            return Err(bad("size", value, &reason));
        };
        if lo > hi {
            return Err(bad("size", value, "empty range: need LO <= HI"));
        }
        out.side_range = Some((lo, hi));
    } else {
        return Err(bad("size", value, &reason));
    }
    Ok(())
}

/// `resolution=R` or `resolution=LO-HI`, within the generator's range.
fn parse_resolution(value: &str) -> Result<(f64, f64), MapDistributionParseError> {
    let range = generator::MIN_RESOLUTION_M..=generator::MAX_RESOLUTION_M;
    let reason = format!(
        "expected R or LO-HI metres per cell, between {} and {}",
        range.start(),
        range.end()
    );
    let number = |s: &str| s.trim().parse::<f64>().ok().filter(|r| range.contains(r));
    let (lo, hi) = match value.split_once('-') {
        Some((lo, hi)) => (number(lo), number(hi)),
        None => (number(value), number(value)),
    };
    let (Some(lo), Some(hi)) = (lo, hi) else {
        return Err(bad("resolution", value, &reason));
    };
    if lo > hi {
        return Err(bad("resolution", value, "empty range: need LO <= HI"));
    }
    Ok((lo, hi))
}

/// `realism=F` with `F` in [0, 1].
fn parse_realism(value: &str) -> Result<f64, MapDistributionParseError> {
    match value.parse::<f64>() {
        // Adding 0.0 turns -0 into 0, which prints as nothing.
        Ok(f) if (0.0..=1.0).contains(&f) => Ok(f + 0.0),
        _ => Err(bad("realism", value, "expected a number between 0 and 1")),
    }
}
