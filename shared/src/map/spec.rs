//! Map spec strings: parsing, validation and the canonical printed form.
//!
//! Two shapes:
//! - `gen:FAMILY[:seed=N][:size=WxH][:resolution=R][:KNOB=F...]`, options in any order,
//!   where each realism `KNOB` (`clutter`, `ragged`, `pillars`, `corridors`, `outline`; see
//!   [`Knob`]) takes an intensity `F` in [0, 1], default 0;
//! - `PATH[:resolution=R][:margin=M]` where `PATH` ends in `.yaml`/`.yml` (ROS map_server)
//!   or `.json` (HouseExpo). Options are only recognised at the end of the string, as
//!   `:key=value` pieces whose key is a lowercase word and whose value holds no path
//!   separator, so a path that itself contains `:` still parses.

pub use super::generator::{DEFAULT_RESOLUTION_M, DEFAULT_SEED, GenSpec};

use super::MapError;
use super::generator::{self, Family, Knob};
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

/// The prefix of generator specs.
const GEN_PREFIX: &str = "gen:";

/// Default crop margin of file maps, in cells of wall around the free space.
pub const DEFAULT_MARGIN_CELLS: u32 = 2;

/// Largest accepted crop margin, in cells.
const MAX_MARGIN_CELLS: u32 = 1000;

/// Option keys valid in a `gen:` spec.
const GEN_KEYS: &[&str] = &[
    "seed",
    "size",
    "resolution",
    "clutter",
    "ragged",
    "pillars",
    "corridors",
    "outline",
];

/// Option keys valid after a file path.
const FILE_KEYS: &[&str] = &["resolution", "margin"];

/// A parsed map spec.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSpec {
    /// A procedurally generated floor plan.
    Generated(GenSpec),
    /// A map file.
    File(FileSpec),
}

/// The format of a map file, from its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileFormat {
    /// ROS map_server yaml plus a pgm/png image.
    RosYaml,
    /// HouseExpo json floor plan.
    HouseExpoJson,
}

/// A map file plus loading options.
#[derive(Debug, Clone, PartialEq)]
pub struct FileSpec {
    /// Path of the yaml or json file.
    pub path: PathBuf,
    /// Format, from the extension.
    pub format: FileFormat,
    /// Target resolution in metres per cell; `None` keeps a ROS map's own resolution and
    /// rasterises HouseExpo at [`DEFAULT_RESOLUTION_M`].
    pub resolution: Option<f64>,
    /// Cells of wall kept around the bounding box of the reachable free space (at least 1
    /// is always kept, so that the border is occupied).
    pub margin: u32,
}

impl MapSpec {
    /// Parses a spec string; see the module docs for the syntax.
    pub fn parse(spec: &str) -> Result<MapSpec, MapError> {
        let trimmed = spec.trim();
        if trimmed.is_empty() {
            return Err(invalid(spec, "empty map spec"));
        }
        match trimmed.strip_prefix(GEN_PREFIX) {
            Some(rest) => parse_gen(spec, rest).map(MapSpec::Generated),
            None => parse_file(spec, trimmed).map(MapSpec::File),
        }
    }
}

impl FromStr for MapSpec {
    type Err = MapError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        MapSpec::parse(s)
    }
}

impl fmt::Display for MapSpec {
    /// The canonical form: generator specs list seed, size and resolution, then the
    /// non-zero realism knobs in [`Knob::ALL`] order
    /// (`gen:office:seed=1:size=200x200:resolution=0.05:clutter=0.3`); file specs print the
    /// path, the resolution if one was asked for, and the margin.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapSpec::Generated(g) => write!(f, "{g}"),
            MapSpec::File(file) => write!(f, "{file}"),
        }
    }
}

impl fmt::Display for GenSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{GEN_PREFIX}{}:seed={}:size={}x{}:resolution={}{}",
            self.family.name(),
            self.seed,
            self.width,
            self.height,
            self.resolution,
            self.realism
        )
    }
}

impl fmt::Display for FileSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some(res) = self.resolution {
            write!(f, ":resolution={res}")?;
        }
        write!(f, ":margin={}", self.margin)
    }
}

/// Parses the part of a generator spec after `gen:`.
fn parse_gen(spec: &str, rest: &str) -> Result<GenSpec, MapError> {
    let mut pieces = rest.split(':');
    let family_name = pieces.next().unwrap_or_default();
    if family_name.is_empty() {
        return Err(invalid(spec, "missing generator family after `gen:`"));
    }
    let family = Family::from_name(family_name).ok_or_else(|| MapError::UnknownFamily {
        spec: spec.to_string(),
        family: family_name.to_string(),
        known: generator::families()
            .iter()
            .map(|f| f.family.name())
            .collect::<Vec<_>>()
            .join(", "),
    })?;
    let mut out = GenSpec::new(family);
    let mut seen: Vec<&str> = Vec::new();
    for piece in pieces {
        let (key, value) = split_option(spec, piece)?;
        check_repeat(spec, &mut seen, key)?;
        match key {
            "seed" => out.seed = parse_number(spec, key, value)?,
            "size" => (out.width, out.height) = parse_size(spec, value)?,
            "resolution" => {
                out.resolution = parse_resolution(spec, value)?;
                check_gen_resolution(spec, value, out.resolution)?;
            }
            _ => match Knob::from_name(key) {
                Some(knob) => *out.realism.knob_mut(knob) = parse_intensity(spec, key, value)?,
                None => return Err(unknown_option(spec, key, GEN_KEYS)),
            },
        }
    }
    Ok(out)
}

/// Parses a file spec: a path with optional trailing `:key=value` options.
fn parse_file(spec: &str, text: &str) -> Result<FileSpec, MapError> {
    let mut path_part = text;
    let mut options: Vec<(&str, &str)> = Vec::new();
    while let Some(colon) = path_part.rfind(':') {
        let tail = &path_part[colon + 1..];
        let Some((key, value)) = tail.split_once('=') else {
            break;
        };
        if !looks_like_option(key, value) {
            break;
        }
        options.push((key, value));
        path_part = &path_part[..colon];
    }
    options.reverse();
    let path = PathBuf::from(path_part);
    let format =
        format_of(path_part).ok_or_else(|| MapError::UnsupportedFormat { path: path.clone() })?;
    let mut out = FileSpec {
        path,
        format,
        resolution: None,
        margin: DEFAULT_MARGIN_CELLS,
    };
    let mut seen: Vec<&str> = Vec::new();
    for (key, value) in options {
        check_repeat(spec, &mut seen, key)?;
        match key {
            "resolution" => out.resolution = Some(parse_resolution(spec, value)?),
            "margin" => {
                let margin: u32 = parse_number(spec, key, value)?;
                if margin > MAX_MARGIN_CELLS {
                    return Err(bad_option(
                        spec,
                        key,
                        value,
                        &format!("at most {MAX_MARGIN_CELLS} cells"),
                    ));
                }
                out.margin = margin;
            }
            _ => return Err(unknown_option(spec, key, FILE_KEYS)),
        }
    }
    Ok(out)
}

/// True if `key=value` (the text after the last `:`) is an option rather than part of a
/// path: the key is a lowercase word and the value holds no path separator.
fn looks_like_option(key: &str, value: &str) -> bool {
    let key_ok = !key.is_empty() && key.chars().all(|c| c.is_ascii_lowercase() || c == '_');
    let value_ok = !value.contains(['/', '\\']);
    key_ok && value_ok
}

/// The format for a path's extension, or `None` if unsupported.
fn format_of(path: &str) -> Option<FileFormat> {
    let lower = path.to_ascii_lowercase();
    if lower.ends_with(".yaml") || lower.ends_with(".yml") {
        Some(FileFormat::RosYaml)
    } else if lower.ends_with(".json") {
        Some(FileFormat::HouseExpoJson)
    } else {
        None
    }
}

/// Splits `key=value`; a piece without `=` is an error.
fn split_option<'a>(spec: &str, piece: &'a str) -> Result<(&'a str, &'a str), MapError> {
    piece
        .split_once('=')
        .filter(|(k, _)| !k.is_empty())
        .ok_or_else(|| {
            invalid(
                spec,
                &format!("option `{piece}` is not of the form key=value"),
            )
        })
}

/// Records `key` and fails if it was given before.
fn check_repeat<'a>(spec: &str, seen: &mut Vec<&'a str>, key: &'a str) -> Result<(), MapError> {
    if seen.contains(&key) {
        return Err(invalid(spec, &format!("option `{key}` given twice")));
    }
    seen.push(key);
    Ok(())
}

/// Parses an integer option.
fn parse_number<T: FromStr>(spec: &str, key: &str, value: &str) -> Result<T, MapError> {
    value
        .parse()
        .map_err(|_| bad_option(spec, key, value, "not a non-negative integer"))
}

/// Parses `WxH` and checks both against the generator's size range.
fn parse_size(spec: &str, value: &str) -> Result<(u32, u32), MapError> {
    let range = generator::MIN_SIZE_CELLS..=generator::MAX_SIZE_CELLS;
    let reason = format!(
        "expected WxH with both between {} and {} cells",
        range.start(),
        range.end()
    );
    let (w, h) = value
        .split_once(['x', 'X'])
        .ok_or_else(|| bad_option(spec, "size", value, &reason))?;
    let parse = |s: &str| s.parse::<u32>().ok().filter(|n| range.contains(n));
    match (parse(w), parse(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(bad_option(spec, "size", value, &reason)),
    }
}

/// Parses a resolution: a finite number of metres per cell, greater than zero.
fn parse_resolution(spec: &str, value: &str) -> Result<f64, MapError> {
    match value.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
        _ => Err(bad_option(
            spec,
            "resolution",
            value,
            "expected a positive number of metres per cell",
        )),
    }
}

/// Parses a realism knob's intensity: a number in [0, 1].
fn parse_intensity(spec: &str, key: &str, value: &str) -> Result<f64, MapError> {
    match value.parse::<f64>() {
        // Adding 0.0 turns -0 into 0, which prints as nothing.
        Ok(f) if (0.0..=1.0).contains(&f) => Ok(f + 0.0),
        _ => Err(bad_option(
            spec,
            key,
            value,
            "expected an intensity between 0 and 1",
        )),
    }
}

/// Checks a generator resolution against the range the generator supports.
fn check_gen_resolution(spec: &str, value: &str, res: f64) -> Result<(), MapError> {
    if (generator::MIN_RESOLUTION_M..=generator::MAX_RESOLUTION_M).contains(&res) {
        Ok(())
    } else {
        Err(bad_option(
            spec,
            "resolution",
            value,
            &format!(
                "generated maps support {} to {} metres per cell",
                generator::MIN_RESOLUTION_M,
                generator::MAX_RESOLUTION_M
            ),
        ))
    }
}

fn invalid(spec: &str, reason: &str) -> MapError {
    MapError::InvalidSpec {
        spec: spec.to_string(),
        reason: reason.to_string(),
    }
}

fn bad_option(spec: &str, key: &str, value: &str, reason: &str) -> MapError {
    MapError::BadOption {
        spec: spec.to_string(),
        key: key.to_string(),
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

fn unknown_option(spec: &str, key: &str, valid: &[&str]) -> MapError {
    MapError::UnknownOption {
        spec: spec.to_string(),
        key: key.to_string(),
        valid: valid.join(", "),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Realism;

    #[track_caller]
    fn check_canonical(input: &str, expect: &str) {
        let spec = MapSpec::parse(input).expect("spec parses");
        assert_eq!(spec.to_string(), expect);
        assert_eq!(MapSpec::parse(expect).expect("canonical parses"), spec);
    }

    #[test]
    fn gen_specs_fill_defaults_and_print_canonically() {
        check_canonical(
            "gen:office",
            "gen:office:seed=1:size=200x200:resolution=0.05",
        );
        check_canonical(
            "gen:house:resolution=0.1:seed=9",
            "gen:house:seed=9:size=200x200:resolution=0.1",
        );
        check_canonical(
            "gen:hospital:size=300x120",
            "gen:hospital:seed=1:size=300x120:resolution=0.05",
        );
    }

    #[test]
    fn realism_knobs_print_only_when_set_in_a_fixed_order() {
        check_canonical(
            "gen:office:ragged=0.5:seed=3:clutter=0.3:size=300x200:resolution=0.07",
            "gen:office:seed=3:size=300x200:resolution=0.07:clutter=0.3:ragged=0.5",
        );
        check_canonical(
            "gen:house:outline=1:corridors=0.25:pillars=0:clutter=0",
            "gen:house:seed=1:size=200x200:resolution=0.05:corridors=0.25:outline=1",
        );
        check_canonical(
            "gen:hospital:pillars=0.125:ragged=-0",
            "gen:hospital:seed=1:size=480x200:resolution=0.05:pillars=0.125",
        );
        let MapSpec::Generated(g) =
            MapSpec::parse("gen:office:clutter=0.3:outline=1").expect("parses")
        else {
            panic!("expected a generator spec")
        };
        assert_eq!(
            g.realism,
            Realism {
                clutter: 0.3,
                outline: 1.0,
                ..Realism::default()
            }
        );
    }

    #[test]
    fn out_of_range_knobs_are_bad_options() {
        for bad in ["1.5", "-0.1", "nan", "inf", "x", ""] {
            for knob in Knob::ALL {
                let spec = format!("gen:office:{}={bad}", knob.name());
                let err = MapSpec::parse(&spec).expect_err(&spec);
                assert!(
                    matches!(&err, MapError::BadOption { key, .. } if key == knob.name()),
                    "{spec}: {err:?}"
                );
                assert!(err.to_string().contains("between 0 and 1"), "{err}");
            }
        }
        assert!(matches!(
            MapSpec::parse("gen:office:clutter=0.2:clutter=0.3"),
            Err(MapError::InvalidSpec { .. })
        ));
        let msg = MapSpec::parse("gen:office:clutterr=0.2")
            .expect_err("unknown key")
            .to_string();
        assert!(msg.contains("clutter") && msg.contains("outline"), "{msg}");
    }

    #[test]
    fn file_specs_take_trailing_options_only() {
        check_canonical("maps/ros/a.yaml", "maps/ros/a.yaml:margin=2");
        check_canonical(
            "maps/x.json:margin=5:resolution=0.1",
            "maps/x.json:resolution=0.1:margin=5",
        );
        let spec = MapSpec::parse("/data/run:3/map.yaml:resolution=0.1").expect("parses");
        let MapSpec::File(f) = spec else {
            panic!("expected a file spec")
        };
        assert_eq!(f.path, PathBuf::from("/data/run:3/map.yaml"));
        assert_eq!(f.format, FileFormat::RosYaml);
        assert_eq!(f.resolution, Some(0.1));
    }

    #[test]
    fn bad_specs_give_the_matching_error() {
        let err = |s: &str| MapSpec::parse(s).expect_err(s);
        assert!(matches!(err(""), MapError::InvalidSpec { .. }));
        assert!(matches!(err("gen:"), MapError::InvalidSpec { .. }));
        assert!(matches!(err("gen:castle"), MapError::UnknownFamily { .. }));
        assert!(matches!(
            err("gen:office:colour=red"),
            MapError::UnknownOption { .. }
        ));
        assert!(matches!(
            err("gen:office:seed=-3"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:size=50x50"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:size=200"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:size=200x1001"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:resolution=0"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:resolution=nan"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:resolution=2"),
            MapError::BadOption { .. }
        ));
        assert!(matches!(
            err("gen:office:seed"),
            MapError::InvalidSpec { .. }
        ));
        assert!(matches!(
            err("gen:office:seed=1:seed=2"),
            MapError::InvalidSpec { .. }
        ));
        assert!(matches!(
            err("maps/a.png"),
            MapError::UnsupportedFormat { .. }
        ));
        assert!(matches!(
            err("a.yaml:seed=3"),
            MapError::UnknownOption { .. }
        ));
        assert!(matches!(err("a.yaml:margin=x"), MapError::BadOption { .. }));
        assert!(matches!(
            err("a.yaml:resolution=-1"),
            MapError::BadOption { .. }
        ));
    }

    #[test]
    fn error_messages_name_the_spec() {
        let msg = MapSpec::parse("gen:castle:seed=2")
            .expect_err("unknown family")
            .to_string();
        assert!(msg.contains("gen:castle:seed=2"), "{msg}");
        assert!(msg.contains("office"), "{msg}");
    }
}
