//! The task: which objects matter to the viewer and how much (the paper's *geometric
//! entity ranking*, SPEC §1), as a shot file states it and as resolved per object.
//!
//! ```toml
//! [task]
//! description = "Count the teapots"
//! [task.importance]
//! "teapot*" = 3.0                                   # glob over object names
//! "floor" = 0.5
//! "chair" = [{ frame = 0, value = 1.0 }, { frame = 48, value = 3.0 }]   # keyed
//! ```
//!
//! Objects not matched keep [`DEFAULT_IMPORTANCE`]. When several patterns match an object
//! the last one in the file wins. A pattern that matches no object is an error that lists
//! the closest names.

use serde::Deserialize;

use crate::model::Scene;

/// Importance of an object the task does not mention (SPEC §1: 1 = ordinary object).
pub const DEFAULT_IMPORTANCE: f32 = 1.0;
/// Largest importance accepted (SPEC §1 uses 0–3; headroom for other rankings).
pub const MAX_IMPORTANCE: f32 = 100.0;

/// The task section of a shot file, before resolution against a scene.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// What the viewer is asked to do (shown to participants of the experiment).
    pub description: Option<String>,
    /// Object-name glob → importance.
    #[serde(default)]
    pub importance: toml::Table,
}

/// One key of a keyed importance.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportanceKey {
    /// Frame number.
    pub frame: u32,
    /// Importance from that frame on (linear to the next key).
    pub value: f32,
}

/// An importance constant over the shot or keyed by frame.
#[derive(Clone, Debug, PartialEq)]
pub enum Importance {
    /// The same in every frame.
    Constant(f32),
    /// Piecewise linear through keys (held before the first and after the last).
    Keyed(Vec<ImportanceKey>),
}

impl Importance {
    /// The value at frame `f`.
    pub fn at(&self, f: u32) -> f32 {
        match self {
            Self::Constant(v) => *v,
            Self::Keyed(k) => {
                let i = k.partition_point(|k| k.frame <= f);
                match i {
                    0 => k[0].value,
                    i if i == k.len() => k[i - 1].value,
                    i => {
                        let (a, b) = (k[i - 1], k[i]);
                        let u = (f - a.frame) as f32 / (b.frame - a.frame) as f32;
                        a.value + (b.value - a.value) * u
                    }
                }
            }
        }
    }
}

/// A task resolved against a scene: an importance for every object.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    /// What the viewer does, if stated.
    pub description: Option<String>,
    /// Importance of each object (indexed like [`Scene::objects`]).
    pub importance: Vec<Importance>,
}

impl Task {
    /// Every object ordinary (importance 1): free viewing.
    pub fn uniform(objects: usize) -> Self {
        Self {
            description: None,
            importance: vec![Importance::Constant(DEFAULT_IMPORTANCE); objects],
        }
    }

    /// Per-object importance at frame `f`.
    pub fn at_frame(&self, f: u32) -> Vec<f32> {
        self.importance.iter().map(|i| i.at(f)).collect()
    }
}

fn parse_importance(key: &str, v: &toml::Value) -> Result<Importance, String> {
    let check = |x: f32| {
        if x.is_finite() && (0.0..=MAX_IMPORTANCE).contains(&x) {
            Ok(x)
        } else {
            Err(format!(
                "importance.\"{key}\" = {x}: expected a number in [0, {MAX_IMPORTANCE}]"
            ))
        }
    };
    match v {
        toml::Value::Integer(i) => Ok(Importance::Constant(check(*i as f32)?)),
        toml::Value::Float(f) => Ok(Importance::Constant(check(*f as f32)?)),
        toml::Value::Array(_) => {
            let keys: Vec<ImportanceKey> = v
                .clone()
                .try_into()
                .map_err(|e| format!("importance.\"{key}\": {e}"))?;
            if keys.is_empty() {
                return Err(format!("importance.\"{key}\": no keys"));
            }
            if keys.windows(2).any(|w| w[1].frame <= w[0].frame) {
                return Err(format!("importance.\"{key}\": key frames must increase"));
            }
            for k in &keys {
                check(k.value)?;
            }
            Ok(Importance::Keyed(keys))
        }
        other => Err(format!(
            "importance.\"{key}\": expected a number or a list of {{ frame, value }}, found {}",
            other.type_str()
        )),
    }
}

impl TaskSpec {
    /// Resolves the patterns against the scene's object names.
    pub fn resolve(&self, scene: &Scene) -> Result<Task, String> {
        let mut task = Task::uniform(scene.objects.len());
        task.description = self.description.clone();
        // The table keeps file order (toml's `preserve_order`), so later rules override.
        for (pattern, value) in &self.importance {
            let imp = parse_importance(pattern, value)?;
            let glob = globset::GlobBuilder::new(pattern)
                .literal_separator(false)
                .build()
                .map_err(|e| format!("importance.\"{pattern}\": {e}"))?
                .compile_matcher();
            let mut matched = false;
            for (i, o) in scene.objects.iter().enumerate() {
                if glob.is_match(&o.name) {
                    task.importance[i] = imp.clone();
                    matched = true;
                }
            }
            if !matched {
                return Err(format!(
                    "importance.\"{pattern}\" matches no object; closest names: {}",
                    closest_names(pattern, scene.objects.iter().map(|o| o.name.as_str()), 5)
                        .join(", ")
                ));
            }
        }
        Ok(task)
    }
}

/// The `n` names nearest to `query` by edit distance (case-insensitive).
pub fn closest_names<'a>(
    query: &str,
    names: impl Iterator<Item = &'a str>,
    n: usize,
) -> Vec<String> {
    let q = query.to_lowercase();
    let mut scored: Vec<(usize, &str)> = names
        .map(|name| (strsim::levenshtein(&q, &name.to_lowercase()), name))
        .collect();
    scored.sort();
    scored
        .into_iter()
        .take(n)
        .map(|(_, s)| format!("\"{s}\""))
        .collect()
}
