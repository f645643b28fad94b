//! Episode outputs: `result.json`, the per-tick trajectory CSV, `final.png` (each robot's
//! path in its own colour over the explored map) and the optional animated GIF.

use crate::world::EpisodeOutputs;
use anyhow::{Context, Result};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame as GifFrame, RgbImage, RgbaImage};
use shared::grid::{BeliefGrid, Cell};
use shared::render;
use std::io::Write;
use std::path::Path;

/// File names inside the output directory.
pub const RESULT_FILE: &str = "result.json";
/// Per-tick trajectory CSV.
pub const TRAJECTORY_FILE: &str = "trajectory.csv";
/// Final picture.
pub const FINAL_PNG: &str = "final.png";
/// Animation.
pub const GIF_FILE: &str = "episode.gif";

/// Milliseconds per GIF frame.
const GIF_FRAME_MS: u32 = 60;

/// Writes every output of an episode into `dir`.
pub fn write_all(dir: &Path, out: &EpisodeOutputs) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = serde_json::to_string_pretty(&out.result).context("serialising the result")?;
    let path = dir.join(RESULT_FILE);
    std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
    if out.result.config.result_only {
        return Ok(());
    }
    write_trajectory(&dir.join(TRAJECTORY_FILE), out)?;
    let img = picture(&out.team, &out.trails, usize::MAX);
    let path = dir.join(FINAL_PNG);
    render::save_png(&img, &path).with_context(|| format!("writing {}", path.display()))?;
    if !out.frames.is_empty() {
        write_gif(&dir.join(GIF_FILE), out)?;
    }
    Ok(())
}

fn write_trajectory(path: &Path, out: &EpisodeOutputs) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(file);
    writeln!(w, "tick,robot,x,y,distance_cells,team_coverage")?;
    for (robot, trail) in out.trails.iter().enumerate() {
        let mut dist = 0.0;
        for (tick, &c) in trail.iter().enumerate() {
            if tick > 0 {
                dist += trail[tick - 1].step_length(c);
            }
            let cov = out.coverage.get(tick).copied().unwrap_or(f64::NAN);
            writeln!(w, "{tick},{robot},{},{},{dist:.3},{cov:.5}", c.x, c.y)?;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// The explored map with each robot's path up to `upto` ticks, a hollow square at its
/// start and a disc at its position.
pub fn picture(team: &BeliefGrid, trails: &[Vec<Cell>], upto: usize) -> RgbImage {
    let scale = render::resolve_scale(team.width(), team.height(), 0);
    let mut img = render::render_belief(team, scale);
    for (i, trail) in trails.iter().enumerate() {
        let end = trail.len().min(upto.saturating_add(1));
        let colour = render::robot_colour(i);
        render::draw_path(&mut img, &trail[..end], scale, colour);
        if let Some(&first) = trail.first() {
            render::draw_start(&mut img, first, scale, colour);
        }
        if let Some(&last) = trail[..end].last() {
            render::draw_marker(&mut img, last, scale, colour);
        }
    }
    img
}

fn write_gif(path: &Path, out: &EpisodeOutputs) -> Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
    enc.set_repeat(Repeat::Infinite)
        .context("configuring the GIF encoder")?;
    for frame in &out.frames {
        let rgb = picture(&frame.team, &out.trails, frame.tick as usize);
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(rgb).into_rgba8();
        enc.encode_frame(GifFrame::from_parts(
            rgba,
            0,
            0,
            Delay::from_numer_denom_ms(GIF_FRAME_MS, 1),
        ))
        .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
