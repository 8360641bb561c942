//! The `attend` command line.

mod info;
mod output;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use attend_scene::{Shot, demo::demo_shot, load_shot, shot::check_resolution};
use attend_trace::{Camera, FlatBvh, preview};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "attend",
    version,
    about = "Selective rendering driven by the viewer's task (Cater, Chalmers & Ward 2003)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render the built-in demo (an office with five teapots) and say where the output is.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
    },
    /// Print what a scene or shot file holds: objects (the names a task refers to),
    /// triangles, materials, lights, cameras, animation clips and warnings.
    Info {
        /// A .gltf, .glb, .obj or shot .toml file (or `builtin:demo`).
        file: String,
    },
    /// A quick eye-light preview of one frame (no shadows, no indirect light).
    Preview {
        /// A .gltf, .glb, .obj or shot .toml file (or `builtin:demo`).
        file: String,
        /// Scene time in seconds (default: the shot's first frame).
        #[arg(long)]
        time: Option<f32>,
        /// Image size as WIDTHxHEIGHT (default: the shot's resolution).
        #[arg(long, value_parser = parse_size)]
        size: Option<[u32; 2]>,
        /// Output PNG.
        #[arg(long, default_value = "preview.png")]
        out: PathBuf,
    },
}

fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("\"{s}\": expected WIDTHxHEIGHT, e.g. 640x480"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|e| format!("width \"{w}\": {e}"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|e| format!("height \"{h}\": {e}"))?;
    check_resolution([w, h])?;
    Ok([w, h])
}

fn open(file: &str) -> Result<Shot> {
    if file == "builtin:demo" {
        return Ok(demo_shot());
    }
    Ok(load_shot(Path::new(file))?)
}

fn render_preview(shot: &Shot, time: f32, size: [u32; 2], out: &Path) -> Result<()> {
    let view = shot.camera_at(time)?;
    let at = shot.scene.at(time, 0.0);
    let bvh = FlatBvh::build(&shot.scene, &at);
    let camera = Camera::new(view, size);
    let img = preview(&shot.scene, &at, &bvh, &camera);
    output::write_png(out, &img, size, 0.0)
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Info { file } => {
            let shot = open(&file)?;
            print!("{}", info::describe(&shot));
        }
        Command::Preview {
            file,
            time,
            size,
            out,
        } => {
            let shot = open(&file)?;
            let t = time.unwrap_or(shot.frames.start);
            if !t.is_finite() {
                bail!("--time must be a finite number of seconds");
            }
            let size = size.unwrap_or(shot.resolution);
            let start = Instant::now();
            render_preview(&shot, t, size, &out)?;
            println!(
                "wrote {} ({}×{}, t = {t} s) in {:.2} s",
                out.display(),
                size[0],
                size[1],
                start.elapsed().as_secs_f64()
            );
        }
        Command::Demo { out } => {
            let start = Instant::now();
            let shot = demo_shot();
            std::fs::create_dir_all(&out)
                .with_context(|| format!("cannot create output folder {}", out.display()))?;
            let summary = info::describe(&shot);
            output::write_atomic(&out.join("scene.txt"), summary.as_bytes())?;
            print!("{summary}");
            let n = shot.frames.count;
            for (label, frame) in [("first", 0), ("middle", n / 2), ("last", n - 1)] {
                let path = out.join(format!("preview_{label}.png"));
                render_preview(&shot, shot.frames.time(frame), shot.resolution, &path)?;
            }
            println!(
                "\nwrote {0}/scene.txt and {0}/preview_{{first,middle,last}}.png in {1:.2} s",
                out.display(),
                start.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
