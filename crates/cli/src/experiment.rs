//! `attend experiment prepare | serve | analyze`: the paper's inattentional-blindness study
//! (§3) on any scene, run in a browser.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use attend_study::config::{Level, Stimuli, Study, Task, resolve_shot};
use attend_study::manifest::{
    self, DATABASE_FILE, IMAGES_DIR, MANIFEST_VERSION, Manifest, image_file_name,
};
use attend_trace::{Camera, MeshBvhs, PathTracer, TraceSettings};

use crate::{output, stills};

/// Folder of the SQ masks inside a study folder.
pub const MASKS_DIR: &str = "masks";

/// Renders every image `study_file` needs into `out` and writes its manifest. Returns the
/// report printed to the user.
pub fn prepare(study_file: &Path, out: &Path) -> Result<String> {
    let study = Study::load(study_file)?;
    let db = out.join(DATABASE_FILE);
    if db.exists() {
        bail!(
            "{} holds responses: preparing again would change the images they answered; prepare into a new folder",
            db.display()
        );
    }
    // Every shot loads before anything is written: a bad one leaves no folders behind.
    let shots = study
        .scenes
        .iter()
        .map(|scene| {
            let shot_path = resolve_shot(study_file, &scene.shot);
            crate::open(&shot_path.to_string_lossy())
                .with_context(|| format!("{}: scene {:?}", study_file.display(), scene.name))
        })
        .collect::<Result<Vec<_>>>()?;
    for d in [out.to_path_buf(), out.join(IMAGES_DIR), out.join(MASKS_DIR)] {
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    }
    let needed = study.images_needed();
    let mut images = Vec::new();
    let mut answers = Vec::new();
    let mut report = match study.stimuli {
        Stimuli::Resolution => "stimuli: resolution (the paper's) — a level's rate is primary rays per pixel, every pixel the same light paths, so levels differ in spatial sampling, not noise\n",
        Stimuli::Noise => "stimuli: noise — a level's rate is path samples per pixel, so lower levels are also noisier (not the paper's; `stimuli = \"resolution\"` is)\n",
    }
    .to_string();
    // Samples and seconds per level, over the scenes.
    let mut per_level: Vec<(String, u64, f64)> = Vec::new();
    for (scene, shot) in study.scenes.iter().zip(&shots) {
        let t = shot.frames.start;
        let size = study.size.unwrap_or(shot.resolution);
        let meshes = MeshBvhs::build(&shot.scene);
        let tracer = PathTracer::new(
            &shot.scene,
            &meshes,
            shot.scene.at(t, 0.0),
            Camera::new(shot.camera_at(t)?, size),
            TraceSettings {
                seed: study.seed,
                ..TraceSettings::default()
            },
            0,
        );
        let centres = stills::task_centres(&tracer, &shot.task.at_frame(0));
        answers.push(match study.task {
            Task::Free => None,
            Task::Count => Some(scene.answer.unwrap_or(centres.len() as u32)),
        });
        if study.task == Task::Count && centres.is_empty() && scene.answer.is_none() {
            bail!(
                "{}: scene {:?} shows no task object (importance > 1) to count; give its [task] or an `answer`",
                study_file.display(),
                scene.name
            );
        }
        for (s, level_name) in &needed {
            if s != &scene.name {
                continue;
            }
            let level: &Level = &study.levels[level_name];
            let start = Instant::now();
            let kind = stills::Kind {
                stimuli: study.stimuli,
                paths: study.paths_per_pixel,
            };
            let rendered = stills::render_level(&tracer, shot, level, 0, kind)?;
            let seconds = start.elapsed().as_secs_f64();
            let file = image_file_name(&scene.name, level_name);
            output::write_png(
                &out.join(IMAGES_DIR).join(&file),
                &rendered.still.pixels,
                size,
                0.0,
            )?;
            if let Some(mask) = &rendered.mask {
                stills::write_mask(&out.join(MASKS_DIR).join(&file), mask, size)?;
            }
            report.push_str(&format!(
                "{:<12} {:<6} {:>12} samples ({:>6.3} per pixel) {:>8.2} s\n",
                scene.name,
                level_name,
                rendered.still.samples,
                rendered.still.samples as f64 / (size[0] as f64 * size[1] as f64),
                seconds
            ));
            match per_level.iter_mut().find(|l| &l.0 == level_name) {
                Some(l) => {
                    l.1 += rendered.still.samples;
                    l.2 += seconds;
                }
                None => per_level.push((level_name.clone(), rendered.still.samples, seconds)),
            }
            images.push(manifest::Image {
                scene: scene.name.clone(),
                level: level_name.clone(),
                file,
                size,
                samples: rendered.still.samples,
                seconds,
            });
        }
    }
    let manifest = Manifest {
        version: MANIFEST_VERSION,
        study,
        answers,
        images,
    };
    output::write_atomic(
        &out.join(manifest::MANIFEST_FILE),
        manifest.to_json().as_bytes(),
    )?;
    let text = std::fs::read(study_file)?;
    output::write_atomic(&out.join("study.toml"), &text)?;
    if let Some(hq) = per_level.iter().find(|l| l.0 == "HQ") {
        report.push_str("cost relative to HQ (the paper: HQ 8.6 h, LQ 4.3 h, SQ 5.4 h):\n");
        for (name, samples, seconds) in &per_level {
            report.push_str(&format!(
                "  {name:<6} {:>6.3} × the samples, {:>6.3} × the time\n",
                *samples as f64 / hq.1.max(1) as f64,
                seconds / hq.2.max(1e-9)
            ));
        }
    }
    report.push_str(&format!(
        "wrote {} images and {} (serve it with `attend experiment serve {}`)\n",
        manifest.images.len(),
        out.join(manifest::MANIFEST_FILE).display(),
        out.display()
    ));
    Ok(report)
}

/// Serves the study folder until the process is stopped.
pub fn serve(dir: &Path, bind: SocketAddr) -> Result<()> {
    let running = attend_study::server::serve(dir, bind)?;
    if !bind.ip().is_loopback() {
        eprintln!(
            "warning: serving on {} is reachable from other machines; participants' answers travel unencrypted",
            bind.ip()
        );
    }
    println!(
        "serving {} on http://{}/ (answers go to {}; Ctrl-C stops)",
        dir.display(),
        running.addr(),
        dir.join(DATABASE_FILE).display()
    );
    use std::io::Write;
    std::io::stdout().flush()?;
    running.wait()?;
    Ok(())
}

/// The report's formats.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Format {
    /// A Markdown table.
    #[value(name = "md", alias = "markdown")]
    Markdown,
    /// Comma-separated values.
    Csv,
    /// JSON.
    Json,
}

/// The responses database of a study folder, which must exist.
fn responses(dir: &Path) -> Result<attend_study::db::Responses> {
    let db_path = dir.join(DATABASE_FILE);
    if !db_path.is_file() {
        bail!(
            "{}: no responses yet (run `attend experiment serve {}` and take part)",
            db_path.display(),
            dir.display()
        );
    }
    Ok(attend_study::db::Responses::open(&db_path)?)
}

/// Every participant's raw answers as CSV.
pub fn export(dir: &Path) -> Result<String> {
    Manifest::load(dir)?;
    Ok(attend_study::analysis::raw_csv(&responses(dir)?.records()?))
}

/// Analyses the responses of a study folder; writes the bar chart to `chart` (default
/// `DIR/results.png`) and returns the report.
pub fn analyze(dir: &Path, format: Format, chart: Option<PathBuf>) -> Result<String> {
    let manifest = Manifest::load(dir)?;
    let db = responses(dir)?;
    let report = attend_study::analysis::analyze(&manifest, &db.records()?);
    let chart = chart.unwrap_or_else(|| dir.join("results.png"));
    output::write_atomic(&chart, &attend_study::chart::bar_chart_png(&report))?;
    let mut text = match format {
        Format::Markdown => report.to_markdown(),
        Format::Csv => report.to_csv(),
        Format::Json => report.to_json(),
    };
    if !text.ends_with('\n') {
        text.push('\n');
    }
    if matches!(format, Format::Markdown) {
        text.push_str(&format!("\nchart: {}\n", chart.display()));
    }
    Ok(text)
}
