//! The study file (`study.toml`): what the participants see and in which conditions.
//!
//! ```toml
//! title = "Counting teapots"
//! task = "count"              # or "free" (free viewing: no count is asked)
//! object = "teapots"          # what is counted, for the instructions and the question
//! display_seconds = 2.0       # paper §3: each image shown for 2 s
//! fixation_seconds = 1.0      # the blank screen with a fixation cross before each image
//! size = [1024, 1024]         # display resolution of the stills (default: the shot's)
//! stimuli = "resolution"      # the paper's: a rate is primary rays per pixel, every pixel
//!                             # the same light paths; "noise": a rate is path samples
//! paths_per_pixel = 256       # resolution stimuli: light paths per display pixel
//!
//! [[scenes]]                  # one or two: the first image shows the first scene,
//! name = "office_a"           # the second image the second (paper: two arrangements
//! shot = "office_a.toml"      # of one office); one scene serves both images
//! answer = 5                  # the correct count (default: the visible task objects)
//!
//! [levels]                    # merged into the defaults HQ, LQ and SQ below
//! LQ768 = { spp = 0.5625 }
//!
//! conditions = ["HQ/HQ", "HQ/LQ", "LQ/HQ", "HQ/SQ", "SQ/HQ"]  # or { pair = "HQ/HQ", weight = 2 }
//! forced_choice = ["HQ", "LQ"]
//! ```
//!
//! The defaults are the paper's (§3, SPEC §10): HQ = 9 samples per pixel (3072² samples
//! on a 1024² display), LQ = 1 (1024²), SQ = LQ with HQ inside a 2° circle around each
//! task object; the conditions HQ/HQ (weight 2: the paper ran 32 participants in it and
//! 16 in each other condition), HQ/LQ, LQ/HQ, HQ/SQ and SQ/HQ.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Error;

/// Seconds each image is displayed by default (paper §3: "Each image was displayed for
/// 2 seconds", the time its pre-study found viewers needed to count five teapots).
pub const DEFAULT_DISPLAY_SECONDS: f64 = 2.0;
/// Seconds of the fixation screen before each image (the paper does not give one; long
/// enough to settle the eyes on the centre).
pub const DEFAULT_FIXATION_SECONDS: f64 = 1.0;
/// HQ sampling rate, samples per display pixel: the paper's 3072² samples on a 1024²
/// display (paper §3, Table 1).
pub const PAPER_HQ_SPP: f64 = 9.0;
/// LQ sampling rate: the paper's 1024² samples on a 1024² display (paper §3, Table 1).
pub const PAPER_LQ_SPP: f64 = 1.0;
/// Diameter of the SQ circles in degrees of visual angle: the fovea (paper §3).
pub const PAPER_FOVEAL_DEG: f64 = 2.0;
/// Longest accepted display or fixation time in seconds (a study screen is not a movie).
pub const MAX_SCREEN_SECONDS: f64 = 60.0;
/// Longest accepted text (title, instruction, consent) in characters.
pub const MAX_TEXT_CHARS: usize = 20_000;

/// The viewer's task during the display.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    /// Count the task objects; the count is asked after each image.
    Count,
    /// Free viewing; nothing is asked after each image.
    Free,
}

/// What a level's sampling rate buys (`stimuli` in the study file).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stimuli {
    /// The paper's: a rate is primary rays per display pixel (stratified, n×n for n²;
    /// below one, a coarser image reconstructed), each primary hit's shading converged,
    /// so that levels differ only in spatial sampling — aliasing and lost detail — as the
    /// paper's Radiance renders at 3072² and 1024² did.
    #[default]
    Resolution,
    /// A rate is path samples per pixel: the lower levels are also noisier, which the
    /// paper's participants never saw.
    Noise,
}

impl Stimuli {
    /// What studies prepared before the choice existed used.
    pub fn before_the_choice() -> Stimuli {
        Stimuli::Noise
    }
}

/// How one quality level is rendered.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Level {
    /// The same sampling rate everywhere (HQ, LQ).
    Uniform {
        /// Samples per display pixel; fractional rates are rendered on a coarser grid.
        spp: f64,
    },
    /// A base rate everywhere but circles around the task objects at a higher rate (SQ).
    Selective {
        /// Samples per display pixel outside the circles.
        spp: f64,
        /// Samples per display pixel inside the circles.
        foveal_spp: f64,
        /// Diameter of each circle in degrees of visual angle.
        foveal_deg: f64,
    },
}

impl Level {
    /// The rate outside any circle: what covers most of the image.
    pub fn base_spp(&self) -> f64 {
        match *self {
            Level::Uniform { spp } | Level::Selective { spp, .. } => spp,
        }
    }
}

/// One condition: the levels of the first and second image and its share of participants.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Condition {
    /// Level of the first image.
    pub first: String,
    /// Level of the second image.
    pub second: String,
    /// Relative number of participants assigned to it.
    pub weight: u32,
}

impl Condition {
    /// The condition's name as the paper writes it, e.g. `HQ/LQ`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.first, self.second)
    }
}

/// One scene of the study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Identifier used in file names and the data (letters, digits, `_`, `-`).
    pub name: String,
    /// The shot file (a path relative to the study file, or `builtin:demo`).
    pub shot: String,
    /// The correct count, if given in the study file.
    pub answer: Option<u32>,
}

/// A study, with every default filled in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// Shown on the consent page.
    pub title: String,
    /// Counting or free viewing.
    pub task: Task,
    /// What is counted ("teapots").
    pub object: String,
    /// The instruction page's text.
    pub instruction: String,
    /// The consent page's text.
    pub consent: String,
    /// Seconds each image is displayed.
    pub display_seconds: f64,
    /// Seconds of the fixation screen before each image.
    pub fixation_seconds: f64,
    /// Display size of the stills (None: the shot's resolution).
    pub size: Option<[u32; 2]>,
    /// Seed of the renderer's sample streams.
    pub seed: u64,
    /// One or two scenes.
    pub scenes: Vec<Scene>,
    /// Quality levels by name.
    pub levels: BTreeMap<String, Level>,
    /// The conditions participants are assigned to.
    pub conditions: Vec<Condition>,
    /// The two levels shown side by side in the forced choice (high first).
    pub forced_choice: [String; 2],
    /// What the levels' rates buy.
    #[serde(default = "Stimuli::before_the_choice")]
    pub stimuli: Stimuli,
    /// Light paths per display pixel of resolution stimuli, shared among its primary
    /// rays.
    #[serde(default = "default_paths_per_pixel")]
    pub paths_per_pixel: u32,
}

/// Light paths per display pixel of resolution stimuli when the study file gives none.
pub const DEFAULT_PATHS_PER_PIXEL: u32 = 256;

fn default_paths_per_pixel() -> u32 {
    DEFAULT_PATHS_PER_PIXEL
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStudy {
    title: Option<String>,
    task: Option<Task>,
    object: Option<String>,
    instruction: Option<String>,
    consent: Option<String>,
    display_seconds: Option<f64>,
    fixation_seconds: Option<f64>,
    size: Option<[u32; 2]>,
    seed: Option<u64>,
    scenes: Vec<RawScene>,
    #[serde(default)]
    levels: BTreeMap<String, RawLevel>,
    conditions: Option<Vec<RawCondition>>,
    forced_choice: Option<[String; 2]>,
    stimuli: Option<Stimuli>,
    paths_per_pixel: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScene {
    name: String,
    shot: String,
    answer: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLevel {
    spp: f64,
    foveal_spp: Option<f64>,
    foveal_deg: Option<f64>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawCondition {
    Pair(String),
    Weighted { pair: String, weight: u32 },
}

/// The paper's levels: HQ, LQ and SQ.
pub fn paper_levels() -> BTreeMap<String, Level> {
    BTreeMap::from([
        ("HQ".to_string(), Level::Uniform { spp: PAPER_HQ_SPP }),
        ("LQ".to_string(), Level::Uniform { spp: PAPER_LQ_SPP }),
        (
            "SQ".to_string(),
            Level::Selective {
                spp: PAPER_LQ_SPP,
                foveal_spp: PAPER_HQ_SPP,
                foveal_deg: PAPER_FOVEAL_DEG,
            },
        ),
    ])
}

/// The paper's conditions (Table 1), HQ/HQ with twice the participants of the others.
pub fn paper_conditions() -> Vec<Condition> {
    [
        ("HQ", "HQ", 2),
        ("HQ", "LQ", 1),
        ("LQ", "HQ", 1),
        ("HQ", "SQ", 1),
        ("SQ", "HQ", 1),
    ]
    .into_iter()
    .map(|(a, b, w)| Condition {
        first: a.into(),
        second: b.into(),
        weight: w,
    })
    .collect()
}

/// A name usable in file names and URLs.
pub fn is_identifier(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

impl Study {
    /// Reads and checks a study file.
    pub fn load(path: &Path) -> Result<Study, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Study::parse(&text).map_err(|message| Error::Study {
            path: path.to_path_buf(),
            message,
        })
    }

    /// Parses and checks a study file's text; the error names the key and what was expected.
    pub fn parse(text: &str) -> Result<Study, String> {
        let raw: RawStudy = toml::from_str(text).map_err(|e| e.to_string())?;
        let task = raw.task.unwrap_or(Task::Count);
        let object = raw.object.unwrap_or_else(|| "teapots".to_string());
        let display_seconds = raw.display_seconds.unwrap_or(DEFAULT_DISPLAY_SECONDS);
        let fixation_seconds = raw.fixation_seconds.unwrap_or(DEFAULT_FIXATION_SECONDS);
        for (key, v, min) in [
            ("display_seconds", display_seconds, 0.05),
            ("fixation_seconds", fixation_seconds, 0.0),
        ] {
            if !(v.is_finite() && v >= min && v <= MAX_SCREEN_SECONDS) {
                return Err(format!(
                    "{key} = {v}: expected seconds between {min} and {MAX_SCREEN_SECONDS}"
                ));
            }
        }
        if let Some(p) = raw.paths_per_pixel
            && !(1..=65536).contains(&p)
        {
            return Err(format!(
                "paths_per_pixel = {p}: expected 1 to 65536 light paths per pixel"
            ));
        }
        if let Some([w, h]) = raw.size
            && (!(1..=16384).contains(&w) || !(1..=16384).contains(&h))
        {
            return Err(format!(
                "size = [{w}, {h}]: expected a width and height between 1 and 16384"
            ));
        }
        if raw.scenes.is_empty() || raw.scenes.len() > 2 {
            return Err(format!(
                "scenes: {} given, expected one or two [[scenes]] (first and second image)",
                raw.scenes.len()
            ));
        }
        let mut scenes = Vec::new();
        for (i, s) in raw.scenes.into_iter().enumerate() {
            if !is_identifier(&s.name) {
                return Err(format!(
                    "scenes[{i}].name = {:?}: expected 1 to 64 letters, digits, '_' or '-'",
                    s.name
                ));
            }
            if scenes.iter().any(|o: &Scene| o.name == s.name) {
                return Err(format!("scenes[{i}].name = {:?}: used twice", s.name));
            }
            scenes.push(Scene {
                name: s.name,
                shot: s.shot,
                answer: s.answer,
            });
        }
        let mut levels = paper_levels();
        for (name, l) in raw.levels {
            if !is_identifier(&name) {
                return Err(format!(
                    "levels.{name}: expected a name of letters, digits, '_' or '-'"
                ));
            }
            let rate_ok = |v: f64| v.is_finite() && v > 0.0 && v <= 65536.0;
            if !rate_ok(l.spp) {
                return Err(format!(
                    "levels.{name}.spp = {}: expected samples per pixel in (0, 65536]",
                    l.spp
                ));
            }
            let level = match (l.foveal_spp, l.foveal_deg) {
                (None, None) => Level::Uniform { spp: l.spp },
                (Some(f), d) => {
                    if !(rate_ok(f) && f >= 1.0) {
                        return Err(format!(
                            "levels.{name}.foveal_spp = {f}: expected at least 1 sample per pixel"
                        ));
                    }
                    let d = d.unwrap_or(PAPER_FOVEAL_DEG);
                    if !(d.is_finite() && d > 0.0 && d <= 180.0) {
                        return Err(format!(
                            "levels.{name}.foveal_deg = {d}: expected degrees in (0, 180]"
                        ));
                    }
                    Level::Selective {
                        spp: l.spp,
                        foveal_spp: f,
                        foveal_deg: d,
                    }
                }
                (None, Some(_)) => {
                    return Err(format!(
                        "levels.{name}: foveal_deg needs foveal_spp (the rate inside the circles)"
                    ));
                }
            };
            levels.insert(name, level);
        }
        let known = |name: &str, key: &str| -> Result<String, String> {
            if levels.contains_key(name) {
                Ok(name.to_string())
            } else {
                Err(format!(
                    "{key}: unknown level {name:?} (levels: {})",
                    levels.keys().cloned().collect::<Vec<_>>().join(", ")
                ))
            }
        };
        let conditions = match raw.conditions {
            None => paper_conditions(),
            Some(list) => {
                if list.is_empty() {
                    return Err("conditions: expected at least one condition".into());
                }
                let mut out: Vec<Condition> = Vec::new();
                for (i, c) in list.into_iter().enumerate() {
                    let (pair, weight) = match c {
                        RawCondition::Pair(p) => (p, 1),
                        RawCondition::Weighted { pair, weight } => (pair, weight),
                    };
                    let key = format!("conditions[{i}]");
                    let Some((a, b)) = pair.split_once('/') else {
                        return Err(format!(
                            "{key} = {pair:?}: expected FIRST/SECOND, e.g. \"HQ/LQ\""
                        ));
                    };
                    if !(1..=1000).contains(&weight) {
                        return Err(format!("{key}.weight = {weight}: expected 1 to 1000"));
                    }
                    let c = Condition {
                        first: known(a.trim(), &key)?,
                        second: known(b.trim(), &key)?,
                        weight,
                    };
                    if out.iter().any(|o| o.label() == c.label()) {
                        return Err(format!("{key} = {pair:?}: listed twice"));
                    }
                    out.push(c);
                }
                out
            }
        };
        let forced_choice = match raw.forced_choice {
            None => ["HQ".to_string(), "LQ".to_string()],
            Some([a, b]) => {
                let a = known(&a, "forced_choice")?;
                let b = known(&b, "forced_choice")?;
                if a == b {
                    return Err(format!(
                        "forced_choice = [{a:?}, {b:?}]: expected two different levels"
                    ));
                }
                [a, b]
            }
        };
        let what = match task {
            Task::Count => format!("count the {object} in it"),
            Task::Free => "simply look at it".to_string(),
        };
        let instruction = raw.instruction.unwrap_or_else(|| {
            format!(
                "You will see two images, one after the other, each for {display_seconds} seconds. \
                 Before each image a cross appears in the centre of the screen: look at it. \
                 While an image is shown, {what}.{}",
                if task == Task::Count {
                    " After each image you will be asked how many you counted."
                } else {
                    ""
                }
            )
        });
        let consent = raw.consent.unwrap_or_else(|| {
            "This study is about how people look at computer-generated images. It takes about \
             three minutes. Your answers are stored, with your browser's name and screen size, \
             under a random identifier; no name, e-mail or network address is recorded. You \
             may stop at any time by closing the page."
                .to_string()
        });
        let title = raw.title.unwrap_or_else(|| "A study of images".to_string());
        for (key, t) in [
            ("title", &title),
            ("instruction", &instruction),
            ("consent", &consent),
            ("object", &object),
        ] {
            if t.chars().count() > MAX_TEXT_CHARS {
                return Err(format!("{key}: longer than {MAX_TEXT_CHARS} characters"));
            }
        }
        Ok(Study {
            title,
            task,
            object,
            instruction,
            consent,
            display_seconds,
            fixation_seconds,
            size: raw.size,
            seed: raw.seed.unwrap_or(0),
            scenes,
            levels,
            conditions,
            forced_choice,
            stimuli: raw.stimuli.unwrap_or_default(),
            paths_per_pixel: raw.paths_per_pixel.unwrap_or(DEFAULT_PATHS_PER_PIXEL),
        })
    }

    /// The scene of image `position` (1 or 2).
    pub fn scene_for(&self, position: u8) -> &Scene {
        if position <= 1 {
            &self.scenes[0]
        } else {
            self.scenes.last().expect("a study has at least one scene")
        }
    }

    /// Every (scene, level) image the study shows: both images of every condition and
    /// the forced choice's pair for each scene.
    pub fn images_needed(&self) -> Vec<(String, String)> {
        let mut out: Vec<(String, String)> = Vec::new();
        let mut add = |scene: &str, level: &str| {
            let k = (scene.to_string(), level.to_string());
            if !out.contains(&k) {
                out.push(k);
            }
        };
        for c in &self.conditions {
            add(&self.scene_for(1).name, &c.first);
            add(&self.scene_for(2).name, &c.second);
        }
        for p in [1, 2] {
            for l in &self.forced_choice {
                add(&self.scene_for(p).name, l);
            }
        }
        out
    }

    /// The forced-choice level a participant who saw `shown` should pick: the level
    /// itself when offered, else the offered level with the closest base rate (SQ is
    /// LQ outside its circles, so its answer is LQ).
    pub fn forced_choice_answer(&self, shown: &str) -> &str {
        if let Some(l) = self.forced_choice.iter().find(|l| *l == shown) {
            return l;
        }
        let rate = |name: &str| self.levels.get(name).map_or(1.0, Level::base_spp);
        let target = rate(shown).ln();
        let [a, b] = &self.forced_choice;
        if (rate(a).ln() - target).abs() <= (rate(b).ln() - target).abs() {
            a
        } else {
            b
        }
    }
}

/// Resolves a scene's shot path against the study file's folder.
pub fn resolve_shot(study_file: &Path, shot: &str) -> PathBuf {
    if shot.starts_with("builtin:") {
        return PathBuf::from(shot);
    }
    let p = Path::new(shot);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        study_file.parent().unwrap_or(Path::new(".")).join(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = "[[scenes]]\nname = \"a\"\nshot = \"a.toml\"\n";

    #[test]
    fn defaults_are_the_papers() {
        let s = Study::parse(MINIMAL).unwrap();
        assert_eq!(s.display_seconds, 2.0);
        assert_eq!(s.conditions.len(), 5);
        assert_eq!(s.conditions[0].label(), "HQ/HQ");
        assert_eq!(s.conditions[0].weight, 2);
        assert_eq!(s.levels["HQ"], Level::Uniform { spp: 9.0 });
        assert_eq!(s.forced_choice_answer("SQ"), "LQ");
        assert_eq!(s.forced_choice_answer("HQ"), "HQ");
        // One scene serves both images; HQ, LQ and SQ of it are needed.
        assert_eq!(s.images_needed().len(), 3);
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (format!("{MINIMAL}colour = 1\n"), "colour"),
            (
                format!("conditions = [\"HQ/XQ\"]\n{MINIMAL}"),
                "unknown level \"XQ\"",
            ),
            (
                format!("display_seconds = -1\n{MINIMAL}"),
                "display_seconds",
            ),
            (
                format!("conditions = [\"HQ\"]\n{MINIMAL}"),
                "expected FIRST/SECOND",
            ),
            ("scenes = []\n".to_string(), "one or two"),
            (MINIMAL.replace("\"a\"\n", "\"../x\"\n"), "scenes[0].name"),
            (
                format!("{MINIMAL}[levels]\nQ = {{ spp = 0 }}\n"),
                "levels.Q.spp",
            ),
            (format!("size = [0, 10]\n{MINIMAL}"), "size"),
            (
                format!("forced_choice = [\"HQ\", \"HQ\"]\n{MINIMAL}"),
                "two different",
            ),
        ];
        for (text, needle) in cases {
            let e = Study::parse(&text).unwrap_err();
            assert!(e.contains(needle), "{e:?} should mention {needle:?}");
        }
    }

    #[test]
    fn custom_levels_merge_with_the_defaults() {
        let s = Study::parse(&format!(
            "conditions = [{{ pair = \"HQ/LQ768\", weight = 3 }}]\n{MINIMAL}[levels]\nLQ768 = {{ spp = 0.5625 }}\n"
        ))
        .unwrap();
        assert_eq!(s.conditions[0].weight, 3);
        assert_eq!(s.levels.len(), 4);
        assert_eq!(s.forced_choice_answer("LQ768"), "LQ");
    }
}
