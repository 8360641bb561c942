//! The study folder: `manifest.json` (the resolved study and every image with its cost),
//! `images/` (the stills), `masks/` (the SQ circles) and `responses.sqlite` (the answers).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::config::Study;

/// Version of the manifest format.
pub const MANIFEST_VERSION: u32 = 1;
/// File name of the manifest inside a study folder.
pub const MANIFEST_FILE: &str = "manifest.json";
/// File name of the response database inside a study folder.
pub const DATABASE_FILE: &str = "responses.sqlite";
/// Folder of the stills inside a study folder.
pub const IMAGES_DIR: &str = "images";

/// One rendered still.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// The scene's name.
    pub scene: String,
    /// The level's name (HQ, LQ, SQ, ...).
    pub level: String,
    /// File name inside `images/`.
    pub file: String,
    /// Pixel size.
    pub size: [u32; 2],
    /// Samples the renderer took.
    pub samples: u64,
    /// Seconds it took to render.
    pub seconds: f64,
}

/// Everything `serve` and `analyze` need, written by `prepare`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_VERSION`].
    pub version: u32,
    /// The study with its defaults filled in.
    pub study: Study,
    /// The correct count of each scene, in the study's scene order (None: free viewing
    /// or unknown).
    pub answers: Vec<Option<u32>>,
    /// Every still.
    pub images: Vec<Image>,
}

impl Manifest {
    /// Reads `DIR/manifest.json` and checks that it is complete.
    pub fn load(dir: &Path) -> Result<Manifest, Error> {
        let path = dir.join(MANIFEST_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| Error::Io {
            path: path.clone(),
            source: e,
        })?;
        let bad = |message: String| Error::Study {
            path: path.clone(),
            message,
        };
        let m: Manifest = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        if m.version != MANIFEST_VERSION {
            return Err(bad(format!(
                "manifest version {}: this attend reads version {MANIFEST_VERSION}; run `attend experiment prepare` again",
                m.version
            )));
        }
        if m.answers.len() != m.study.scenes.len() {
            return Err(bad("answers: one per scene expected".into()));
        }
        for (scene, level) in m.study.images_needed() {
            let img = m.image(&scene, &level).ok_or_else(|| {
                bad(format!(
                    "no image of scene {scene:?} at level {level:?}; run `attend experiment prepare` again"
                ))
            })?;
            if !crate::server::is_safe_file_name(&img.file) {
                return Err(bad(format!(
                    "image file name {:?} is not a plain name",
                    img.file
                )));
            }
            let file = dir.join(IMAGES_DIR).join(&img.file);
            if !file.is_file() {
                return Err(bad(format!(
                    "{} is missing; run `attend experiment prepare` again",
                    file.display()
                )));
            }
        }
        Ok(m)
    }

    /// The manifest as the JSON text of `DIR/manifest.json` (the writer of the study
    /// folder stores it, atomically).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a manifest serialises")
    }

    /// The still of `scene` at `level`.
    pub fn image(&self, scene: &str, level: &str) -> Option<&Image> {
        self.images
            .iter()
            .find(|i| i.scene == scene && i.level == level)
    }

    /// The correct count for image `position` (1 or 2).
    pub fn answer_for(&self, position: u8) -> Option<u32> {
        let i = if position <= 1 {
            0
        } else {
            self.answers.len() - 1
        };
        self.answers[i]
    }
}

/// The file name of a still: `SCENE_LEVEL.png`.
pub fn image_file_name(scene: &str, level: &str) -> String {
    format!("{scene}_{level}.png")
}
