//! `dme maps`: list the generator families and file formats, render a map to a PNG, and
//! print a map's statistics (size, resolution, free and reachable cells, rooms).

use anyhow::Context;
use serde::Serialize;
use shared::map::{self, MapSpec, WorldMap};
use shared::render;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

/// The `dme maps` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum MapsCommand {
    /// List the floor-plan generator families and the supported map file formats.
    List,
    /// Render a map to a PNG: reachable free space white, walls black, unreachable free
    /// space light grey. A ROS map's unknown cells are walls of the world and drawn black;
    /// unknown (mid grey) appears in belief maps, e.g. an explore run's final.png.
    Show {
        /// Map spec: `gen:FAMILY[:seed=N][:size=WxH][:resolution=R][:KNOB=F...]` (realism
        /// knobs, see `dme maps list`), or a ROS map `.yaml` or HouseExpo `.json` path with
        /// optional `:resolution=R` and `:margin=M`.
        spec: String,
        /// Where to write the PNG.
        #[arg(long)]
        png: PathBuf,
        /// Pixels per cell; 0 picks a scale that makes the image about 800 pixels wide.
        #[arg(long, default_value_t = 0)]
        scale: u32,
    },
    /// Print a map's size, resolution, free and reachable cells, and rooms.
    Stats {
        /// Map spec: `gen:FAMILY[:seed=N][:size=WxH][:resolution=R][:KNOB=F...]` (realism
        /// knobs, see `dme maps list`), or a ROS map `.yaml` or HouseExpo `.json` path with
        /// optional `:resolution=R` and `:margin=M`.
        spec: String,
        /// Print the statistics as one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Runs a `dme maps` subcommand, printing to standard output.
pub fn run(cmd: MapsCommand) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    run_to(cmd, &mut out)
}

/// Runs a `dme maps` subcommand, writing its report to `out`.
pub fn run_to(cmd: MapsCommand, out: &mut dyn Write) -> anyhow::Result<()> {
    match cmd {
        MapsCommand::List => out.write_all(list_text().as_bytes())?,
        MapsCommand::Show { spec, png, scale } => {
            let world = load(&spec)?;
            let scale = render::resolve_scale(world.width(), world.height(), scale);
            let img = render::render_truth(&world, scale);
            render::save_png(&img, &png).with_context(|| format!("rendering map {spec}"))?;
            writeln!(
                out,
                "wrote {} ({}x{} px, {} px per cell) for {}",
                png.display(),
                img.width(),
                img.height(),
                scale,
                world.name
            )?;
        }
        MapsCommand::Stats { spec, json } => {
            let world = load(&spec)?;
            let stats = MapStats::of(&spec, &world);
            if json {
                serde_json::to_writer_pretty(&mut *out, &stats)?;
                writeln!(out)?;
            } else {
                out.write_all(stats.text().as_bytes())?;
            }
        }
    }
    Ok(())
}

/// Loads a spec with the spec in the error context.
fn load(spec: &str) -> anyhow::Result<WorldMap> {
    map::load(spec).with_context(|| format!("loading map {spec}"))
}

/// The knobbed example spec `dme maps list` shows.
const REALISM_EXAMPLE: &str =
    "gen:office:seed=3:size=400x300:resolution=0.1:clutter=0.5:ragged=0.5:pillars=0.5:outline=1";

/// The text of `dme maps list`.
fn list_text() -> String {
    let mut text = String::from(
        "Generator families (spec: gen:FAMILY[:seed=N][:size=WxH][:resolution=R][:KNOB=F...]):\n",
    );
    for family in map::families() {
        text.push_str(&format!(
            "  {:<10} {}x{} cells  {}\n  {:<10} example: {}\n",
            family.name,
            family.default_width,
            family.default_height,
            family.description,
            "",
            family.example_spec()
        ));
    }
    text.push_str(&format!(
        "\nSizes are {}..={} cells per side; resolution {}..={} m/cell (default 0.05); \
         the layout is metric, so a coarser resolution gives a bigger building.\n",
        map::generator::MIN_SIZE_CELLS,
        map::generator::MAX_SIZE_CELLS,
        map::generator::MIN_RESOLUTION_M,
        map::generator::MAX_RESOLUTION_M,
    ));
    text.push_str(
        "\nRealism knobs (intensity F in 0..=1, default 0; each draws from its own random stream, \
         so with every knob at 0 a map is exactly the knob-free one):\n",
    );
    for knob in map::Knob::ALL {
        text.push_str(&format!("  {:<10} {}\n", knob.name(), knob.description()));
    }
    text.push_str(&format!("  {:<10} example: {REALISM_EXAMPLE}\n", ""));
    text.push_str(
        "\nMap files (spec: PATH[:resolution=R][:margin=M]):\n  \
         .yaml  ROS map_server map (yaml + pgm/png image; negate, occupied_thresh, free_thresh \
         honoured; unknown cells become walls)\n  \
         .json  HouseExpo floor plan (free-space polygon in metres, rasterised at 0.05 m/cell \
         unless :resolution is given)\n  \
         Files are cropped to their reachable free space plus M cells of wall (default 2); \
         :resolution=R resamples conservatively (walls never vanish).\n",
    );
    text.push_str(&format!("\nDefault map: {}\n", map::DEFAULT_MAP_SPEC));
    text
}

/// What `dme maps stats` reports.
#[derive(Debug, Serialize)]
struct MapStats {
    /// The spec as given.
    spec: String,
    /// The canonical spec, if it parses (it does whenever the map loaded).
    canonical_spec: String,
    /// The map's name.
    name: String,
    /// Width in cells.
    width_cells: u32,
    /// Height in cells.
    height_cells: u32,
    /// Width in metres.
    width_m: f64,
    /// Height in metres.
    height_m: f64,
    /// Metres per cell.
    resolution_m: f64,
    /// Free cells, reachable or not.
    free_cells: usize,
    /// Free cells of the explorable component.
    reachable_cells: usize,
    /// Reachable free area in square metres.
    reachable_m2: f64,
    /// Number of rooms the source knows.
    n_rooms: usize,
    /// Rooms per kind.
    rooms_by_kind: BTreeMap<String, usize>,
}

impl MapStats {
    fn of(spec: &str, world: &WorldMap) -> MapStats {
        let (width_m, height_m) = world.size_metres();
        let mut rooms_by_kind = BTreeMap::new();
        for room in &world.rooms {
            *rooms_by_kind.entry(room.name.clone()).or_insert(0) += 1;
        }
        MapStats {
            spec: spec.to_string(),
            canonical_spec: MapSpec::parse(spec)
                .map(|s| s.to_string())
                .unwrap_or_else(|_| spec.to_string()),
            name: world.name.clone(),
            width_cells: world.width(),
            height_cells: world.height(),
            width_m,
            height_m,
            resolution_m: world.resolution,
            free_cells: world.n_free(),
            reachable_cells: world.n_reachable,
            reachable_m2: world.n_reachable as f64 * world.resolution * world.resolution,
            n_rooms: world.rooms.len(),
            rooms_by_kind,
        }
    }

    fn text(&self) -> String {
        let mut text = format!(
            "map:        {}\nspec:       {}\nsize:       {}x{} cells, {:.2} x {:.2} m\n\
             resolution: {} m/cell\nfree:       {} cells\nreachable:  {} cells ({:.1} m2, {:.1}% of free)\n",
            self.name,
            self.canonical_spec,
            self.width_cells,
            self.height_cells,
            self.width_m,
            self.height_m,
            self.resolution_m,
            self.free_cells,
            self.reachable_cells,
            self.reachable_m2,
            100.0 * self.reachable_cells as f64 / self.free_cells.max(1) as f64,
        );
        if self.n_rooms == 0 {
            text.push_str("rooms:      unknown (the source has no room labels)\n");
        } else {
            let kinds: Vec<String> = self
                .rooms_by_kind
                .iter()
                .map(|(kind, n)| format!("{kind} {n}"))
                .collect();
            text.push_str(&format!(
                "rooms:      {} ({})\n",
                self.n_rooms,
                kinds.join(", ")
            ));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_string(cmd: MapsCommand) -> String {
        let mut out = Vec::new();
        run_to(cmd, &mut out).expect("command succeeds");
        String::from_utf8(out).expect("utf-8 output")
    }

    #[test]
    fn list_names_every_family_and_format() {
        let text = run_string(MapsCommand::List);
        for family in map::families() {
            assert!(text.contains(family.name), "{text}");
            assert!(text.contains(&family.example_spec()), "{text}");
        }
        assert!(text.contains(".yaml") && text.contains(".json"), "{text}");
        for knob in map::Knob::ALL {
            assert!(text.contains(knob.name()), "{text}");
        }
        map::load(REALISM_EXAMPLE).expect("the knobbed example loads");
    }

    #[test]
    fn stats_reports_size_and_rooms() {
        let text = run_string(MapsCommand::Stats {
            spec: map::DEFAULT_MAP_SPEC.to_string(),
            json: false,
        });
        assert!(text.contains("200x200 cells, 10.00 x 10.00 m"), "{text}");
        assert!(text.contains("corridor"), "{text}");
        let json = run_string(MapsCommand::Stats {
            spec: map::DEFAULT_MAP_SPEC.to_string(),
            json: true,
        });
        let value: serde_json::Value = serde_json::from_str(&json).expect("valid json");
        assert_eq!(value["width_cells"], 200);
        assert_eq!(value["free_cells"], value["reachable_cells"]);
    }

    #[test]
    fn show_writes_a_png() {
        let path = std::env::temp_dir().join(format!("dme-maps-show-{}.png", std::process::id()));
        let text = run_string(MapsCommand::Show {
            spec: "gen:house:seed=4".to_string(),
            png: path.clone(),
            scale: 0,
        });
        assert!(text.contains("800x800 px"), "{text}");
        let img = image::open(&path).expect("png written");
        assert_eq!(img.width(), 800);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn bad_specs_fail_with_the_spec_in_the_message() {
        let mut out = Vec::new();
        let err = run_to(
            MapsCommand::Stats {
                spec: "gen:castle".to_string(),
                json: false,
            },
            &mut out,
        )
        .expect_err("unknown family");
        let msg = format!("{err:#}");
        assert!(
            msg.contains("gen:castle") && msg.contains("office"),
            "{msg}"
        );
    }
}
