//! ROS map_server maps: a yaml file naming an image (pgm or png) plus its interpretation.
//!
//! Honoured keys: `image` (relative to the yaml's folder unless absolute), `resolution`,
//! `negate`, `occupied_thresh`, `free_thresh` and `mode`. With p = (255 - v) / 255 for a
//! pixel value v (or v / 255 when `negate` is set), a cell is occupied if
//! p > occupied_thresh, free if p < free_thresh and unknown otherwise, as in map_server's
//! trinary mode. Unknown cells are not part of the world to explore: they become walls.
//! `mode: scale` is read the same way (its intermediate values are unknown, hence walls);
//! `mode: raw` reads v in 0..=100 as p = v / 100 and anything above as unknown. `origin`
//! and other keys are ignored. `negate` defaults to 0 and `mode` to trinary; `image`,
//! `resolution`, `occupied_thresh` and `free_thresh` are required. Colour images are read
//! as the mean of their colour channels, as map_server does.
//!
//! Image row 0 is the top of the map, which is also row 0 of the grid, so no flip is needed.

use super::raster::{self, check_size};
use super::{FileSpec, MapError, WorldMap};
use crate::grid::{Grid, Truth, TruthGrid};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Largest pixel value of an 8-bit image.
const MAX_PIXEL: f64 = 255.0;

/// Largest occupancy value of a `mode: raw` image.
const RAW_MAX_OCCUPANCY: u8 = 100;

/// The yaml keys this loader reads; every one is optional here so that a missing key is
/// reported by name rather than as a generic parse error.
#[derive(Debug, Deserialize)]
struct RosMapYaml {
    image: Option<String>,
    resolution: Option<f64>,
    negate: Option<Negate>,
    occupied_thresh: Option<f64>,
    free_thresh: Option<f64>,
    mode: Option<String>,
}

/// map_server accepts `negate: 0/1`; yaml users also write `true/false`.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Negate {
    Flag(bool),
    Number(i64),
}

/// How pixel values become occupancy probabilities.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Trinary or scale: p from the grey value.
    Grey,
    /// Raw: the value is an occupancy percentage.
    Raw,
}

/// The validated interpretation of a map image.
#[derive(Debug, Clone, Copy)]
/// `occupied_thresh` is validated but not kept: occupied and unknown cells are both walls.
struct Interpretation {
    negate: bool,
    free_thresh: f64,
    mode: Mode,
}

impl Interpretation {
    /// The ground truth of a pixel with mean colour value `value`; unknown becomes a wall.
    fn truth(&self, value: u8) -> Truth {
        let p = match self.mode {
            Mode::Raw if value > RAW_MAX_OCCUPANCY => return Truth::Occupied,
            Mode::Raw => f64::from(value) / f64::from(RAW_MAX_OCCUPANCY),
            Mode::Grey if self.negate => f64::from(value) / MAX_PIXEL,
            Mode::Grey => (MAX_PIXEL - f64::from(value)) / MAX_PIXEL,
        };
        if p < self.free_thresh {
            Truth::Free
        } else {
            // Occupied (p > occupied_thresh) and unknown (in between) both become walls.
            Truth::Occupied
        }
    }
}

/// Loads a ROS map yaml and its image.
pub(super) fn load(spec: &FileSpec) -> Result<WorldMap, MapError> {
    let path = spec.path.as_path();
    let text = std::fs::read_to_string(path).map_err(|e| MapError::Read {
        path: path.to_path_buf(),
        source: Arc::new(e),
    })?;
    from_parts(spec, &text, |image_path| {
        std::fs::read(image_path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::NotFound {
                MapError::ImageNotFound {
                    path: path.to_path_buf(),
                    image: image_path.to_path_buf(),
                }
            } else {
                MapError::Read {
                    path: image_path.to_path_buf(),
                    source: Arc::new(e),
                }
            }
        })
    })
}

/// Parses the yaml `text` of the file `spec.path` names and decodes the image whose bytes
/// `read_image_file` returns for the image path the yaml gives (the fuzz tests feed
/// arbitrary text and bytes here).
pub(crate) fn from_parts(
    spec: &FileSpec,
    text: &str,
    read_image_file: impl FnOnce(&Path) -> Result<Vec<u8>, MapError>,
) -> Result<WorldMap, MapError> {
    let path = spec.path.as_path();
    let yaml: RosMapYaml = serde_yaml_ng::from_str(text).map_err(|e| MapError::Yaml {
        path: path.to_path_buf(),
        source: Arc::new(e),
    })?;
    let image_name = yaml.image.clone().ok_or_else(|| missing(path, "image"))?;
    let source_res = yaml.resolution.ok_or_else(|| missing(path, "resolution"))?;
    if !(source_res.is_finite() && source_res > 0.0) {
        return Err(invalid(
            path,
            "resolution",
            format!("{source_res} is not a positive number of metres per cell"),
        ));
    }
    let interpretation = interpretation(path, &yaml)?;
    let image_path = resolve_image(path, &image_name);
    let label = path.display().to_string();
    let bytes = read_image_file(&image_path)?;
    let truth = read_image(path, &image_path, &bytes, interpretation)?;
    let (truth, res) = match spec.resolution {
        Some(target) => {
            let factor = target / source_res;
            let (w, h) = raster::resampled_size(truth.width(), truth.height(), factor);
            check_size(&label, u64::from(w), u64::from(h))?;
            (raster::resample(&truth, source_res, target), target)
        }
        None => (truth, source_res),
    };
    raster::finish(
        &display_name(path),
        path,
        &truth,
        res,
        Vec::new(),
        spec.margin,
    )
}

/// Validates thresholds, `negate` and `mode`.
fn interpretation(path: &Path, yaml: &RosMapYaml) -> Result<Interpretation, MapError> {
    let occupied_thresh = yaml
        .occupied_thresh
        .ok_or_else(|| missing(path, "occupied_thresh"))?;
    let free_thresh = yaml
        .free_thresh
        .ok_or_else(|| missing(path, "free_thresh"))?;
    let in_unit = |t: f64| (0.0..=1.0).contains(&t);
    if !in_unit(occupied_thresh) {
        return Err(invalid(
            path,
            "occupied_thresh",
            format!("{occupied_thresh} is outside 0..=1"),
        ));
    }
    if !in_unit(free_thresh) {
        return Err(invalid(
            path,
            "free_thresh",
            format!("{free_thresh} is outside 0..=1"),
        ));
    }
    if free_thresh >= occupied_thresh {
        return Err(invalid(
            path,
            "free_thresh",
            format!("free_thresh {free_thresh} must be below occupied_thresh {occupied_thresh}"),
        ));
    }
    let negate = match yaml.negate {
        None | Some(Negate::Flag(false)) | Some(Negate::Number(0)) => false,
        Some(Negate::Flag(true)) | Some(Negate::Number(1)) => true,
        Some(Negate::Number(n)) => {
            return Err(invalid(path, "negate", format!("{n} is neither 0 nor 1")));
        }
    };
    let mode = match yaml.mode.as_deref() {
        None | Some("trinary") | Some("scale") => Mode::Grey,
        Some("raw") => Mode::Raw,
        Some(other) => {
            return Err(invalid(
                path,
                "mode",
                format!("`{other}` is not one of trinary, scale, raw"),
            ));
        }
    };
    Ok(Interpretation {
        negate,
        free_thresh,
        mode,
    })
}

/// The image path: absolute as given, otherwise relative to the yaml's folder.
fn resolve_image(yaml_path: &Path, image: &str) -> PathBuf {
    let image = Path::new(image);
    if image.is_absolute() {
        image.to_path_buf()
    } else {
        yaml_path
            .parent()
            .unwrap_or_else(|| Path::new(""))
            .join(image)
    }
}

/// Reads and decodes the image and classifies every pixel.
fn read_image(
    yaml_path: &Path,
    image_path: &Path,
    bytes: &[u8],
    interpretation: Interpretation,
) -> Result<TruthGrid, MapError> {
    let decode_error = |e| MapError::ImageDecode {
        path: yaml_path.to_path_buf(),
        image: image_path.to_path_buf(),
        source: Arc::new(e),
    };
    let label = image_path.display().to_string();
    // The size the image's header claims is checked before anything is decoded, so a
    // header that claims a huge image allocates nothing.
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| decode_error(image::ImageError::IoError(e)))?;
    let (width, height) = reader.into_dimensions().map_err(decode_error)?;
    check_size(&label, u64::from(width), u64::from(height))?;
    let decoded = image::load_from_memory(bytes).map_err(decode_error)?;
    let rgb = decoded.to_rgb8();
    let cells = rgb
        .pixels()
        .map(|px| {
            let sum: u16 = px.0.iter().map(|&c| u16::from(c)).sum();
            // The mean of three u8 values fits in a u8.
            let mean = u8::try_from(sum / 3).unwrap_or(u8::MAX);
            interpretation.truth(mean)
        })
        .collect();
    Grid::from_vec(rgb.width(), rgb.height(), cells).ok_or_else(|| MapError::InvalidValue {
        path: image_path.to_path_buf(),
        key: "image",
        reason: "decoded pixel count does not match the image size".to_string(),
    })
}

/// The map name: the yaml's file stem.
fn display_name(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

fn missing(path: &Path, key: &'static str) -> MapError {
    MapError::MissingKey {
        path: path.to_path_buf(),
        key,
    }
}

fn invalid(path: &Path, key: &'static str, reason: String) -> MapError {
    MapError::InvalidValue {
        path: path.to_path_buf(),
        key,
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(negate: bool) -> Interpretation {
        Interpretation {
            negate,
            free_thresh: 0.196,
            mode: Mode::Grey,
        }
    }

    #[test]
    fn trinary_thresholds_follow_map_server() {
        let i = grey(false);
        assert_eq!(i.truth(254), Truth::Free);
        assert_eq!(i.truth(205), Truth::Occupied); // unknown grey of gmapping maps
        assert_eq!(i.truth(0), Truth::Occupied);
        // p = (255 - 206) / 255 = 0.192 < 0.196: free; 204 gives 0.2: unknown.
        assert_eq!(i.truth(206), Truth::Free);
        assert_eq!(i.truth(204), Truth::Occupied);
    }

    #[test]
    fn negate_flips_the_grey_scale() {
        let i = grey(true);
        assert_eq!(i.truth(0), Truth::Free);
        assert_eq!(i.truth(254), Truth::Occupied);
    }

    #[test]
    fn raw_mode_reads_percentages() {
        let i = Interpretation {
            mode: Mode::Raw,
            ..grey(false)
        };
        assert_eq!(i.truth(0), Truth::Free);
        assert_eq!(i.truth(100), Truth::Occupied);
        assert_eq!(i.truth(255), Truth::Occupied);
    }

    #[test]
    fn image_paths_resolve_against_the_yaml_folder() {
        let yaml = Path::new("maps/ros/x.yaml");
        assert_eq!(
            resolve_image(yaml, "x.pgm"),
            PathBuf::from("maps/ros/x.pgm")
        );
        assert_eq!(
            resolve_image(yaml, "/abs/x.pgm"),
            PathBuf::from("/abs/x.pgm")
        );
    }
}
