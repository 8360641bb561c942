//! `attend eval compare`: a test image (or folder of frames) against a reference from any
//! renderer, region by region, with the judges of `attend-eval`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use attend_eval::{Comparison, Display, Image, Region, Regions, compare_sequence};
use attend_perception::viewing::Viewing;
use attend_scene::Shot;
use attend_trace::MeshBvhs;

use crate::output;
use crate::render::{traced_frame, viewing};

/// Where the task objects come from.
pub enum Mask {
    /// None: the whole frame only.
    None,
    /// A shot's task at each frame (frame numbers from `frame_NNNN.exr` names, else
    /// `frame` for a single image).
    Shot {
        /// The shot.
        shot: Box<Shot>,
        /// The frame of a single image.
        frame: u32,
    },
    /// The `task` channel of `attend render --maps` EXRs (a file, or a folder of them
    /// named like the frames).
    Maps(PathBuf),
}

/// What `attend eval compare` does.
pub struct CompareJob {
    /// The reference: an EXR, or a folder of them.
    pub reference: PathBuf,
    /// The test: an EXR, or a folder with the same file names.
    pub test: PathBuf,
    /// The task objects.
    pub mask: Mask,
    /// Pixels per degree (without a shot: the paper's screen at the image's width).
    pub ppd: Option<f64>,
    /// Frames per second of a sequence.
    pub fps: Option<f32>,
    /// Print JSON instead of a table.
    pub json: bool,
    /// Write FLIP and JOD heat maps (PNG), the images and `report.html` into this folder.
    pub maps: Option<PathBuf>,
}

/// The frame number of a `frame_NNNN.exr` name.
fn frame_number(path: &Path) -> Option<u32> {
    path.file_stem()?
        .to_str()?
        .strip_prefix("frame_")?
        .parse()
        .ok()
}

/// The EXR files to compare: `(reference, test)` pairs, in name order.
fn pairs(reference: &Path, test: &Path) -> Result<Vec<(PathBuf, PathBuf)>> {
    match (reference.is_dir(), test.is_dir()) {
        (false, false) => {
            for p in [reference, test] {
                if !p.is_file() {
                    bail!("{}: no such file or folder", p.display());
                }
            }
            Ok(vec![(reference.to_path_buf(), test.to_path_buf())])
        }
        (true, true) => {
            let list = |dir: &Path| -> Result<Vec<PathBuf>> {
                let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
                    .with_context(|| format!("cannot list {}", dir.display()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("exr")))
                    .collect();
                v.sort();
                Ok(v)
            };
            let refs = list(reference)?;
            if refs.is_empty() {
                bail!(
                    "{}: no .exr frames in the reference folder",
                    reference.display()
                );
            }
            let mut out = Vec::new();
            for r in refs {
                let name = r.file_name().expect("listed files have names");
                let t = test.join(name);
                if !t.is_file() {
                    bail!(
                        "{}: the test folder has no {} (frames are matched by name)",
                        test.display(),
                        name.to_string_lossy()
                    );
                }
                out.push((r, t));
            }
            Ok(out)
        }
        _ => bail!(
            "{} and {}: compare two EXR files or two folders of frames, not one of each",
            reference.display(),
            test.display()
        ),
    }
}

/// Runs the comparison and returns its report (a table, or JSON).
pub fn compare(job: &CompareJob) -> Result<String> {
    let pairs = pairs(&job.reference, &job.test)?;
    let read = |p: &Path| Image::read_exr(p).map_err(anyhow::Error::from);
    let mut references = Vec::with_capacity(pairs.len());
    let mut tests = Vec::with_capacity(pairs.len());
    for (r, t) in &pairs {
        let (r, t) = (read(r)?, read(t)?);
        r.check_size(
            &format!("{}", pairs[tests.len()].1.display()),
            t.width,
            t.height,
        )?;
        references.push(r);
        tests.push(t);
    }
    let (w, h) = (references[0].width, references[0].height);
    for (k, r) in references.iter().enumerate() {
        references[0].check_size(&format!("{}", pairs[k].0.display()), r.width, r.height)?;
    }
    let (ppd, fps) = match &job.mask {
        Mask::Shot { shot, .. } => {
            if shot.resolution != [w as u32, h as u32] {
                bail!(
                    "the images are {w}×{h} pixels, the shot renders {}×{}",
                    shot.resolution[0],
                    shot.resolution[1]
                );
            }
            (viewing(shot).ppd, shot.frames.fps)
        }
        _ => (Viewing::paper(w as u32).ppd, 24.0),
    };
    let ppd = job.ppd.unwrap_or(ppd);
    let fps = job.fps.unwrap_or(fps);
    if !(ppd.is_finite() && ppd > 0.0) {
        bail!("--ppd {ppd}: expected a positive number of pixels per degree");
    }
    if !(fps.is_finite() && fps > 0.0) {
        bail!("--fps {fps}: expected a positive frame rate");
    }
    let regions: Option<Vec<Regions>> = match &job.mask {
        Mask::None => None,
        Mask::Shot { shot, frame } => {
            let meshes = MeshBvhs::build(&shot.scene);
            let mut out = Vec::new();
            for (r, _) in &pairs {
                let f = if pairs.len() == 1 {
                    *frame
                } else {
                    frame_number(r).with_context(|| {
                        format!(
                            "{}: with --shot, frames must be named frame_NNNN.exr",
                            r.display()
                        )
                    })?
                };
                if f >= shot.frames.count {
                    bail!("frame {f}: the shot has frames 0..{}", shot.frames.count);
                }
                let importance = shot.task.at_frame(f);
                let maps =
                    attend_framework::Maps::build(&traced_frame(shot, &meshes, f, 0)?, &importance);
                out.push(Regions::from_importance(&maps.task, w, h, ppd)?);
            }
            Some(out)
        }
        Mask::Maps(path) => {
            let files: Vec<PathBuf> = if path.is_dir() {
                pairs
                    .iter()
                    .map(|(r, _)| path.join(r.file_name().expect("listed files have names")))
                    .collect()
            } else {
                vec![path.clone()]
            };
            let mut out = Vec::new();
            for f in &files {
                let (mw, mh, task) = Image::read_exr_channel(f, "task")?;
                references[0].check_size(&format!("{} (task mask)", f.display()), mw, mh)?;
                out.push(Regions::from_importance(&task, w, h, ppd)?);
            }
            Some(out)
        }
    };
    let display = Display::office(ppd);
    let c = compare_sequence(&tests, &references, regions.as_deref(), &display, fps)?;
    if let Some(dir) = &job.maps {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        for (name, map) in [("flip.png", &c.flip_ldr_map), ("jod.png", &c.jod_map)] {
            if map.len() == w * h {
                let png = crate::output::false_colour_png(map, [w as u32, h as u32], Some(1.0))?;
                output::write_atomic(&dir.join(name), &png)?;
            }
        }
        // The last frame of each, as shown, and the task region: what the maps are of.
        let size = [w as u32, h as u32];
        let shown = |img: &Image| -> Vec<glam::Vec3> {
            img.pixels.iter().map(|&p| glam::Vec3::from(p)).collect()
        };
        let last = pairs.len() - 1;
        output::write_png(
            &dir.join("reference.png"),
            &shown(&references[last]),
            size,
            0.0,
        )?;
        output::write_png(&dir.join("test.png"), &shown(&tests[last]), size, 0.0)?;
        let mask = regions.as_ref().map(|r| r[r.len() - 1].mask(Region::Task));
        if let Some(mask) = &mask {
            crate::report::write_mask_png(&dir.join("task.png"), mask, size)?;
        }
        let header = crate::report::Header {
            title: format!(
                "attend eval compare: {} against {}",
                job.test.display(),
                job.reference.display()
            ),
            lines: vec![format!(
                "{} frame{}, {w}×{h} px, {ppd:.1} px/° on an office display (100 cd/m², 1000:1, 250 lux){}",
                pairs.len(),
                if pairs.len() == 1 { "" } else { "s" },
                if pairs.len() > 1 {
                    format!(" at {fps} fps; images and maps of the last frame")
                } else {
                    String::new()
                }
            )],
            command: std::env::args().collect::<Vec<_>>().join(" "),
        };
        crate::report::write_compare_report(&dir.join("report.html"), &header, &c, mask.is_some())?;
    }
    if job.json {
        return Ok(serde_json::to_string_pretty(&c)? + "\n");
    }
    Ok(table(&c, &pairs, ppd, fps))
}

fn table(c: &Comparison, pairs: &[(PathBuf, PathBuf)], ppd: f64, fps: f32) -> String {
    let mut s = String::new();
    let what = if pairs.len() == 1 {
        format!("{} against {}", pairs[0].1.display(), pairs[0].0.display())
    } else {
        format!("{} frames at {fps} fps", pairs.len())
    };
    let _ = writeln!(
        s,
        "{what}; office display (100 cd/m², 1000:1, 250 lux) at {ppd:.1} px/°"
    );
    let seq = c.frames > 1;
    let _ = writeln!(
        s,
        "  {:<6} {:>9} {:>10} {:>9} {:>9} {:>7}{}",
        "region",
        "pixels",
        "relMSE",
        "LDR-FLIP",
        "HDR-FLIP",
        "JOD",
        if seq {
            "   frame change test / ref"
        } else {
            ""
        }
    );
    for r in &c.regions {
        let _ = writeln!(
            s,
            "  {:<6} {:>9} {:>10.5} {:>9.4} {:>9.4} {:>7}{}",
            r.region.name(),
            r.pixels,
            r.relmse,
            r.flip_ldr,
            r.flip_hdr,
            r.jod.map_or("-".into(), |j| format!("{j:.3}")),
            r.frame_change
                .map_or(String::new(), |[t, f]| format!("   {t:.4} / {f:.4}"))
        );
    }
    if let Some(f) = c.foveated_flip_ldr {
        let _ = writeln!(
            s,
            "  foveated LDR-FLIP (fixating the nearest task object): {f:.4}"
        );
    }
    let m = c.means_ratio;
    let _ = writeln!(
        s,
        "  channel means over the reference's: {:.4}, {:.4}, {:.4}",
        m[0], m[1], m[2]
    );
    if c.region(Region::Task).is_none() {
        let _ = writeln!(
            s,
            "  (no task region: give --shot or --mask for the task objects and the rest)"
        );
    }
    s
}
