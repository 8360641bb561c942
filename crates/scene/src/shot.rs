//! Shot files (TOML): a scene plus what the scene file lacks — camera, extra models and
//! lights, frames, resolution, viewing conditions and the task. See the README's shot
//! file reference for every key.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use serde::Deserialize;

use crate::anim::Wrap;
use crate::build::{Placed, trs};
use crate::error::{Result, SceneError};
use crate::eval::CameraView;
use crate::model::{
    Environment, EnvironmentMap, Light, LightKind, LocalTransform, Material, Scene,
};
use crate::task::{Task, TaskSpec};

/// Image size used when a shot gives none, in pixels (the paper's 640×480 animation).
pub const DEFAULT_RESOLUTION: [u32; 2] = [640, 480];
/// Largest accepted width or height, in pixels.
pub const MAX_RESOLUTION_SIDE: u32 = 16_384;
/// Largest accepted pixel count (64 Mpx).
pub const MAX_PIXELS: u64 = 1 << 26;
/// Frame rate when a shot gives none (SPEC §1: 24 fps).
pub const DEFAULT_FPS: f32 = 24.0;
/// Largest accepted frame rate, frames per second.
pub const MAX_FPS: f32 = 1000.0;
/// Largest accepted number of frames in one shot.
pub const MAX_FRAMES: u32 = 1_000_000;
/// Vertical field of view of a keyframed camera that gives none, in degrees.
pub const DEFAULT_YFOV_DEG: f32 = 50.0;
/// Prefix of the models compiled into attend.
pub const BUILTIN_PREFIX: &str = "builtin:";

/// Viewing conditions as the shot states them (the perception model turns them into
/// pixels per degree).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ViewingSpec {
    /// A physical screen: its width and the viewer's distance, in metres.
    Screen {
        /// Visible width of the image on the screen, metres.
        width_m: f64,
        /// Eye-to-screen distance, metres.
        distance_m: f64,
    },
    /// Pixels per degree of visual angle, given directly.
    PixelsPerDegree(f64),
}

impl Default for ViewingSpec {
    /// The paper's set-up: a 17-inch 4:3 monitor (34.5 cm wide) viewed from 45 cm.
    fn default() -> Self {
        Self::Screen {
            width_m: 0.345,
            distance_m: 0.45,
        }
    }
}

/// One key of a keyframed camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraKey {
    /// Time in seconds.
    pub time: f32,
    /// Eye position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Up direction.
    pub up: Vec3,
    /// Vertical field of view in radians.
    pub yfov: f32,
}

/// Where the shot's camera comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraRig {
    /// A camera of the scene (index into [`Scene::cameras`]), animated with its node.
    Scene(usize),
    /// Keyframes: Catmull-Rom through eye and target positions, linear up and field of view.
    Keys(Vec<CameraKey>),
}

/// Which frames a shot covers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frames {
    /// Frames per second.
    pub fps: f32,
    /// Scene time of frame 0, seconds.
    pub start: f32,
    /// Number of frames.
    pub count: u32,
    /// Shutter open fraction of the frame interval, for motion blur (0 = none).
    pub shutter: f32,
}

impl Frames {
    /// Scene time of frame `i`.
    pub fn time(&self, i: u32) -> f32 {
        self.start + i as f32 / self.fps
    }

    /// Seconds between frames.
    pub fn interval(&self) -> f32 {
        1.0 / self.fps
    }

    /// The frame nearest to scene time `t`, within the shot's frames.
    pub fn nearest(&self, t: f32) -> u32 {
        let f = ((t - self.start) * self.fps).round();
        if f.is_finite() {
            (f.max(0.0) as u32).min(self.count.saturating_sub(1))
        } else {
            0
        }
    }
}

/// Default noticeable difference of the error-conspicuity formula, in JNDs (SPEC §5).
pub const DEFAULT_JND: f64 = 2.0;

/// The shot's `[budget]` section: per-frame limits of the progressive renderer (command
/// line options override them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BudgetSpec {
    /// Samples per frame.
    pub samples_per_frame: Option<u64>,
    /// Rays per frame.
    pub rays_per_frame: Option<u64>,
    /// Wall-clock seconds per frame.
    pub seconds_per_frame: Option<f64>,
    /// Stop a frame once no error is conspicuous.
    pub until_invisible: bool,
    /// Carry a frame's unspent budget to the next frame (SPEC §6; ranimove does).
    pub carry_over: bool,
    /// Noticeable difference ND of EC = S·max(E·CSF/ND − 1, 0), in JNDs.
    pub jnd: f64,
    /// Every this many frames a key frame (frames 0, N, 2N, …) starts afresh, like a
    /// video codec's I-frame: no pixels reused from the frame before and no budget
    /// carried into it, so that a render cut at key frames (`attend cluster`) gives
    /// the frames one uninterrupted run gives. `None`: only the first frame rendered.
    pub keyframe_every: Option<u32>,
}

impl BudgetSpec {
    /// Whether frame `f` is a key frame.
    pub fn is_keyframe(&self, f: u32) -> bool {
        self.keyframe_every.is_some_and(|n| f % n == 0)
    }
}

impl Default for BudgetSpec {
    fn default() -> Self {
        Self {
            samples_per_frame: None,
            rays_per_frame: None,
            seconds_per_frame: None,
            until_invisible: false,
            carry_over: false,
            jnd: DEFAULT_JND,
            keyframe_every: None,
        }
    }
}

/// A loaded shot: what `attend` renders.
#[derive(Clone, Debug)]
pub struct Shot {
    /// The shot file (or a description of a built-in shot).
    pub path: PathBuf,
    /// The composed scene.
    pub scene: Scene,
    /// The camera, `None` if neither the shot nor the scene has one.
    pub camera: Option<CameraRig>,
    /// Frames.
    pub frames: Frames,
    /// Image size `[width, height]` in pixels.
    pub resolution: [u32; 2],
    /// Viewing conditions.
    pub viewing: ViewingSpec,
    /// The task, resolved against the scene's object names.
    pub task: Task,
    /// Per-frame budget of the progressive renderer.
    pub budget: BudgetSpec,
    /// The perceptual model that drives refinement.
    pub model: ModelSpec,
    /// How the path tracer draws its numbers (`sampler`).
    pub sampler: SamplerSpec,
}

/// How the path tracer draws its numbers (`sampler`; the path tracer takes it as it is,
/// as `attend_trace::Sampler`, which says how each draws them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SamplerSpec {
    /// Every pixel its own Owen-scrambled Sobol sequence: white-noise error.
    #[default]
    Owen,
    /// Neighbouring pixels' samples kept apart by a blue-noise mask: the error of a few
    /// samples a pixel moves to high spatial frequencies, a finer grain.
    BlueNoise,
}

/// Which model a shot's `[model]` section starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelPreset {
    /// attend's model: the unbiased pilot estimator, pooled visible error, equal passes
    /// first, eccentricity from the task objects, pursuit of the nearest one.
    #[default]
    Attend,
    /// The paper's model exactly (SPEC §3–§6).
    Paper,
}

/// The error estimate (`estimator`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorSpec {
    /// Noise learnt from the first-order pixels, never from a pixel's own samples.
    Pilot,
    /// Each pixel's σ/μ from its own samples (biased).
    Paper,
}

/// How pixels are ranked (`ranking`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RankingSpec {
    /// By the visible error one more sample removes.
    Gain,
    /// By the error conspicuity itself (the paper).
    Level,
}

/// How sensitivity falls away from the task objects (`eccentricity`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EccentricitySpec {
    /// Foveal everywhere (the paper).
    None,
    /// Geisler & Perry (1998).
    GeislerPerry,
    /// Cortical magnification, fitted to FovVideoVDP's foveated CSF.
    Magnification,
}

/// What the eye follows (`pursuit`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PursuitSpec {
    /// The nearest task object.
    TaskObject,
    /// Each region in proportion to its saliency (the paper's eq. 3).
    Saliency,
}

/// Which CSF formula (`csf`; SPEC §9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CsfSpec {
    /// Daly's, as the paper prints it.
    Paper,
    /// Radiance ranimove's code (natural log, no v_R factor).
    Ranimove,
}

/// Which pixels around a task object share its importance (`saliency`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SaliencySpec {
    /// Every pixel within half a cell of it.
    Disc,
    /// The paper's 4-neighbour check.
    Cross,
}

/// How image-based reuse judges an old estimate (`reuse_check`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReuseCheckSpec {
    /// Neighbourhoods compared, misregistration counted (attend's default).
    Pooled,
    /// SPEC §4: the old pixel against the nearest current sample.
    Paper,
}

/// The first-order pattern (`first_order`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
pub enum FirstOrderSpec {
    /// ranimove's 1 pixel in 8.
    #[serde(rename = "1/8")]
    OneInEight,
    /// The paper's 1 in 16.
    #[serde(rename = "1/16")]
    OneInSixteen,
}

/// The shot's `[model]` section: a preset and any of its terms changed. Every key left
/// out takes the preset's value.
#[derive(Clone, Copy, Debug, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// The starting point (default `attend`).
    #[serde(default)]
    pub preset: ModelPreset,
    /// The error estimate.
    pub estimator: Option<EstimatorSpec>,
    /// The ranking.
    pub ranking: Option<RankingSpec>,
    /// β of the pooled visible error Σ EC^β (≥ 1).
    pub pooling: Option<f64>,
    /// Share of plain rendering's samples the equal passes first bring every pixel to, in
    /// [0, 1).
    pub equal_share: Option<f64>,
    /// Whether that share falls with eccentricity from the task objects (task mode).
    pub equal_falloff: Option<bool>,
    /// The eccentricity model.
    pub eccentricity: Option<EccentricitySpec>,
    /// Geisler & Perry's α (> 0).
    pub eccentricity_alpha: Option<f64>,
    /// Geisler & Perry's e₂ in degrees (> 0).
    pub eccentricity_e2_deg: Option<f64>,
    /// The cortical-magnification fall-off's c (> 0).
    pub eccentricity_c: Option<f64>,
    /// The cortical-magnification fall-off's q (> 0).
    pub eccentricity_q: Option<f64>,
    /// What the eye follows.
    pub pursuit: Option<PursuitSpec>,
    /// Floor the retinal velocity at the eye's drift.
    pub drift_floor: Option<bool>,
    /// The CSF formula.
    pub csf: Option<CsfSpec>,
    /// EC cell size in degrees (> 0; the paper's 2, ranimove's 1).
    pub cell_deg: Option<f64>,
    /// Which pixels around a task object share its importance.
    pub saliency: Option<SaliencySpec>,
    /// The first-order pattern.
    pub first_order: Option<FirstOrderSpec>,
    /// Samples per first-order pixel (1..=16; the pilot estimator needs 2 or more).
    pub pilot_samples: Option<u32>,
    /// How image-based reuse judges an old estimate.
    pub reuse_check: Option<ReuseCheckSpec>,
    /// Weight of bottom-up saliency (the spectral residual of the first-order image) in
    /// the importance map, in [0, 1]; 0 (the default) leaves the task map as it is.
    pub bottom_up: Option<f32>,
}

impl ModelSpec {
    fn check(self) -> std::result::Result<Self, String> {
        let positive = |name: &str, v: Option<f64>| match v {
            Some(x) if !(x > 0.0 && x.is_finite()) => {
                Err(format!("{name} = {x}: expected a positive number"))
            }
            _ => Ok(()),
        };
        positive("eccentricity_alpha", self.eccentricity_alpha)?;
        positive("eccentricity_e2_deg", self.eccentricity_e2_deg)?;
        positive("eccentricity_c", self.eccentricity_c)?;
        positive("eccentricity_q", self.eccentricity_q)?;
        positive("cell_deg", self.cell_deg)?;
        if let Some(b) = self.pooling
            && !(b >= 1.0 && b.is_finite())
        {
            return Err(format!("pooling = {b}: expected an exponent of at least 1"));
        }
        if let Some(e) = self.equal_share
            && !(0.0..1.0).contains(&e)
        {
            return Err(format!("equal_share = {e}: expected a share in [0, 1)"));
        }
        if let Some(w) = self.bottom_up
            && !(0.0..=1.0).contains(&w)
        {
            return Err(format!("bottom_up = {w}: expected a weight in [0, 1]"));
        }
        if let Some(k) = self.pilot_samples
            && !(1..=16).contains(&k)
        {
            return Err(format!("pilot_samples = {k}: expected 1 to 16"));
        }
        let pilot = match self.estimator {
            Some(e) => e == EstimatorSpec::Pilot,
            None => self.preset == ModelPreset::Attend,
        };
        if pilot && self.pilot_samples == Some(1) {
            return Err(
                "pilot_samples = 1: the pilot estimator learns each region's noise from 2 or more samples per first-order pixel"
                    .into(),
            );
        }
        Ok(self)
    }
}

impl Shot {
    /// A shot for a bare scene file: its first camera, the default resolution, frames
    /// covering its longest animation clip (at least one frame), no task.
    pub fn from_scene(scene: Scene) -> Self {
        let camera = (!scene.cameras.is_empty()).then_some(CameraRig::Scene(0));
        let duration = scene
            .clips
            .iter()
            .filter(|c| c.enabled)
            .map(|c| c.duration())
            .fold(0.0, f32::max);
        let count = ((duration * DEFAULT_FPS).round() as u32).max(1);
        let task = Task::uniform(scene.objects.len());
        Self {
            path: scene.source.clone(),
            scene,
            camera,
            frames: Frames {
                fps: DEFAULT_FPS,
                start: 0.0,
                count,
                shutter: 0.0,
            },
            resolution: DEFAULT_RESOLUTION,
            viewing: ViewingSpec::default(),
            task,
            budget: BudgetSpec::default(),
            model: ModelSpec::default(),
            sampler: SamplerSpec::default(),
        }
    }

    /// Loads a shot file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::io(path, e))?;
        Self::from_toml(&text, path)
    }

    /// Parses shot TOML; relative paths are resolved against `path`'s folder.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        let raw: RawShot =
            toml::from_str(text).map_err(|e| SceneError::shot(path, e.to_string().trim_end()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let err = |m: String| SceneError::shot(path, m);

        let model = |key: &str, file: &str| {
            load_model(file, dir).map_err(|e| err(format!("{key} = \"{file}\": {e}")))
        };
        let mut scene = model("scene", &raw.scene)?;
        let mut placed: HashMap<String, (Scene, Placed)> = HashMap::new();
        for (i, inst) in raw.instances.iter().enumerate() {
            let local = inst
                .transform()
                .map_err(|m| err(format!("instances[{i}]: {m}")))?;
            let name = inst.name.clone().unwrap_or_else(|| model_stem(&inst.file));
            if let Some((model, p)) = placed.get(&inst.file) {
                scene.add_scene(model, &name, local, Some(*p));
            } else {
                let m = model(&format!("instances[{i}].file"), &inst.file)?;
                let p = scene.add_scene(&m, &name, local, None);
                placed.insert(inst.file.clone(), (m, p));
            }
        }
        let mut environment = None;
        for (i, l) in raw.lights.iter().enumerate() {
            let light: RawLight = toml::Value::Table(l.get_ref().clone())
                .try_into()
                .map_err(|e| err(light_error(text, l.span(), i, &e)))?;
            if let RawLight::Environment { .. } = light {
                if let Some(j) = environment {
                    return Err(err(format!(
                        "lights[{i}]: a second environment light (lights[{j}] is one): a scene has one environment"
                    )));
                }
                environment = Some(i);
            }
            light
                .add_to(&mut scene, i, dir)
                .map_err(|m| err(format!("lights[{i}]: {m}")))?;
        }
        if let Some(a) = &raw.animation {
            a.apply(&mut scene)
                .map_err(|m| err(format!("animation: {m}")))?;
        }
        let camera = match &raw.camera {
            None => (!scene.cameras.is_empty()).then_some(CameraRig::Scene(0)),
            Some(c) => Some(c.rig(&scene).map_err(|m| err(format!("camera: {m}")))?),
        };
        let resolution = raw.resolution.unwrap_or(DEFAULT_RESOLUTION);
        check_resolution(resolution).map_err(|m| err(format!("resolution: {m}")))?;
        let frames = raw
            .frames
            .unwrap_or_default()
            .resolve(&scene, camera.as_ref())
            .map_err(|m| err(format!("frames: {m}")))?;
        let viewing = raw
            .viewing
            .map(RawViewing::resolve)
            .transpose()
            .map_err(|m| err(format!("viewing: {m}")))?
            .unwrap_or_default();
        let task = match &raw.task {
            Some(spec) => spec
                .resolve(&scene)
                .map_err(|m| err(format!("task: {m}")))?,
            None => Task::uniform(scene.objects.len()),
        };
        let budget = raw
            .budget
            .map(RawBudget::resolve)
            .transpose()
            .map_err(|m| err(format!("budget: {m}")))?
            .unwrap_or_default();
        let model = raw
            .model
            .map(ModelSpec::check)
            .transpose()
            .map_err(|m| err(format!("model: {m}")))?
            .unwrap_or_default();
        Ok(Self {
            path: path.to_path_buf(),
            scene,
            camera,
            frames,
            resolution,
            viewing,
            task,
            budget,
            model,
            sampler: raw.sampler.unwrap_or_default(),
        })
    }

    /// The camera at scene time `t`, or an error that says how to add one.
    pub fn camera_at(&self, t: f32) -> Result<CameraView> {
        match &self.camera {
            Some(CameraRig::Scene(i)) => {
                let at = self.scene.at(t, 0.0);
                Ok(at.cameras[*i])
            }
            Some(CameraRig::Keys(keys)) => Ok(camera_from_keys(keys, t)),
            None => Err(SceneError::shot(
                &self.path,
                "the scene has no camera: add one to a shot file, e.g.\n  [camera]\n  keys = [{ time = 0.0, eye = [0, 1.5, 5], target = [0, 1, 0] }]",
            )),
        }
    }

    /// Width / height of the image.
    pub fn aspect(&self) -> f32 {
        self.resolution[0] as f32 / self.resolution[1] as f32
    }
}

/// Checks an image size against the accepted range.
pub fn check_resolution([w, h]: [u32; 2]) -> std::result::Result<(), String> {
    if w == 0 || h == 0 {
        return Err(format!(
            "{w}×{h}: width and height must be at least 1 pixel"
        ));
    }
    if w > MAX_RESOLUTION_SIDE || h > MAX_RESOLUTION_SIDE || (w as u64) * (h as u64) > MAX_PIXELS {
        return Err(format!(
            "{w}×{h}: at most {MAX_RESOLUTION_SIDE} pixels a side and {MAX_PIXELS} pixels in all"
        ));
    }
    Ok(())
}

/// A `[[lights]]` table read through its `type` (which picks the fields): serde reads
/// such a table as a whole, so an unknown key is reported here at the key itself, found
/// between the table's header (`span`, in the shot's `text`) and the next table's; other
/// errors at the header.
fn light_error(text: &str, span: std::ops::Range<usize>, i: usize, e: &toml::de::Error) -> String {
    let message = format!("lights[{i}]: {}", e.message().trim_end());
    let field = e
        .message()
        .strip_prefix("unknown field `")
        .and_then(|r| r.split('`').next());
    let key = field.and_then(|f| key_after(text, span.start, f).map(|at| (at, f)));
    let (at, width) = match key {
        Some((at, f)) => (at, f.chars().count()),
        None => (span.start, 1),
    };
    let line = text[..at].matches('\n').count() + 1;
    let start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let column = text[start..at].chars().count() + 1;
    let source = text[start..].lines().next().unwrap_or("");
    let pad = " ".repeat(line.to_string().len());
    format!(
        "TOML parse error at line {line}, column {column}\n{pad} |\n{line} | {source}\n{pad} | {}{}\n{message}",
        " ".repeat(column - 1),
        "^".repeat(width),
    )
}

/// Where the key `field` of the table whose header starts at `header` in `text` starts:
/// the first key of that name after the header and before the next table's.
fn key_after(text: &str, header: usize, field: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    // Keys named `field` and the starts of tables (a header's span, or an inline table's).
    fn table(t: &DeTable, f: &str, keys: &mut Vec<usize>, tables: &mut Vec<usize>) {
        for (k, v) in t.iter() {
            if k.get_ref().as_ref() == f {
                keys.push(k.span().start);
            }
            value(v, f, keys, tables);
        }
    }
    fn value(v: &toml::Spanned<DeValue>, f: &str, keys: &mut Vec<usize>, tables: &mut Vec<usize>) {
        match v.get_ref() {
            DeValue::Table(t) => {
                tables.push(v.span().start);
                table(t, f, keys, tables);
            }
            DeValue::Array(a) => a.iter().for_each(|v| value(v, f, keys, tables)),
            _ => {}
        }
    }
    let doc = DeTable::parse(text).ok()?;
    let (mut keys, mut tables) = (Vec::new(), Vec::new());
    table(doc.get_ref(), field, &mut keys, &mut tables);
    let end = tables
        .into_iter()
        .filter(|&t| t > header)
        .min()
        .unwrap_or(text.len());
    keys.into_iter().filter(|&k| k > header && k < end).min()
}

fn camera_from_keys(keys: &[CameraKey], t: f32) -> CameraView {
    let n = keys.len();
    let k = if t <= keys[0].time {
        None
    } else if t >= keys[n - 1].time {
        Some(n - 1)
    } else {
        Some(keys.partition_point(|k| k.time <= t) - 1)
    };
    let (eye, target, up, yfov) = match k {
        None => (keys[0].eye, keys[0].target, keys[0].up, keys[0].yfov),
        Some(k) if k == n - 1 => (keys[k].eye, keys[k].target, keys[k].up, keys[k].yfov),
        Some(k) => {
            let (a, b) = (keys[k], keys[k + 1]);
            let u = (t - a.time) / (b.time - a.time);
            let prev = keys[k.saturating_sub(1)];
            let next = keys[(k + 2).min(n - 1)];
            let eye = catmull_rom(prev, a, b, next, u, |k| k.eye);
            let target = catmull_rom(prev, a, b, next, u, |k| k.target);
            (
                eye,
                target,
                a.up.lerp(b.up, u),
                a.yfov + (b.yfov - a.yfov) * u,
            )
        }
    };
    CameraView::look_at(eye, target, up, yfov).unwrap_or_else(|| {
        // Degenerate interpolated frame (validated keys make this rare): keep looking
        // along −Z from the eye.
        CameraView::look_at(eye, eye + Vec3::NEG_Z, Vec3::Y, yfov)
            .expect("−Z and +Y are never parallel")
    })
}

/// Cubic Hermite through keys a and b with Catmull-Rom tangents scaled by the key times
/// (so uneven key spacing does not overshoot); end keys use one-sided differences.
fn catmull_rom(
    p: CameraKey,
    a: CameraKey,
    b: CameraKey,
    n: CameraKey,
    u: f32,
    f: impl Fn(&CameraKey) -> Vec3,
) -> Vec3 {
    let dt = b.time - a.time;
    let tangent = |x: &CameraKey, y: &CameraKey| {
        if y.time > x.time {
            (f(y) - f(x)) / (y.time - x.time)
        } else {
            Vec3::ZERO
        }
    };
    let ma = if p.time < a.time {
        tangent(&p, &b)
    } else {
        tangent(&a, &b)
    } * dt;
    let mb = if n.time > b.time {
        tangent(&a, &n)
    } else {
        tangent(&a, &b)
    } * dt;
    let (u2, u3) = (u * u, u * u * u);
    f(&a) * (2.0 * u3 - 3.0 * u2 + 1.0)
        + ma * (u3 - 2.0 * u2 + u)
        + f(&b) * (-2.0 * u3 + 3.0 * u2)
        + mb * (u3 - u2)
}

/// Loads a model file or a built-in model (`builtin:office`, `builtin:teapot`).
pub fn load_model(file: &str, dir: &Path) -> Result<Scene> {
    if file.starts_with(BUILTIN_PREFIX) {
        return crate::load_scene(Path::new(file));
    }
    crate::load_scene(&dir.join(file))
}

fn model_stem(file: &str) -> String {
    let f = file.strip_prefix(BUILTIN_PREFIX).unwrap_or(file);
    Path::new(f)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("model")
        .to_owned()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawShot {
    scene: String,
    resolution: Option<[u32; 2]>,
    frames: Option<RawFrames>,
    camera: Option<RawCamera>,
    animation: Option<RawAnimation>,
    #[serde(default)]
    instances: Vec<RawInstance>,
    /// Read one by one (see [`light_error`]).
    #[serde(default)]
    lights: Vec<toml::Spanned<toml::Table>>,
    viewing: Option<RawViewing>,
    task: Option<TaskSpec>,
    budget: Option<RawBudget>,
    model: Option<ModelSpec>,
    sampler: Option<SamplerSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBudget {
    samples_per_frame: Option<u64>,
    rays_per_frame: Option<u64>,
    seconds_per_frame: Option<f64>,
    until_invisible: Option<bool>,
    carry_over: Option<bool>,
    jnd: Option<f64>,
    keyframe_every: Option<u32>,
}

impl RawBudget {
    fn resolve(self) -> std::result::Result<BudgetSpec, String> {
        if self.samples_per_frame == Some(0) || self.rays_per_frame == Some(0) {
            return Err("samples_per_frame and rays_per_frame must be at least 1".into());
        }
        if self
            .seconds_per_frame
            .is_some_and(|s| !(s > 0.0 && s.is_finite()))
        {
            return Err("seconds_per_frame must be a positive number of seconds".into());
        }
        let jnd = self.jnd.unwrap_or(DEFAULT_JND);
        if !(jnd > 0.0 && jnd.is_finite()) {
            return Err(format!("jnd = {jnd}: expected a positive number of JNDs"));
        }
        if self.keyframe_every == Some(0) {
            return Err("keyframe_every = 0: expected a key frame every 1 or more frames".into());
        }
        Ok(BudgetSpec {
            samples_per_frame: self.samples_per_frame,
            rays_per_frame: self.rays_per_frame,
            seconds_per_frame: self.seconds_per_frame,
            until_invisible: self.until_invisible.unwrap_or(false),
            carry_over: self.carry_over.unwrap_or(false),
            jnd,
            keyframe_every: self.keyframe_every,
        })
    }
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawFrames {
    fps: Option<f32>,
    start: Option<f32>,
    end: Option<f32>,
    duration: Option<f32>,
    count: Option<u32>,
    shutter: Option<f32>,
}

impl RawFrames {
    fn resolve(
        self,
        scene: &Scene,
        camera: Option<&CameraRig>,
    ) -> std::result::Result<Frames, String> {
        let fps = self.fps.unwrap_or(DEFAULT_FPS);
        if !(fps > 0.0 && fps <= MAX_FPS) {
            return Err(format!("fps = {fps}: expected a rate in (0, {MAX_FPS}]"));
        }
        let start = self.start.unwrap_or(0.0);
        if !start.is_finite() {
            return Err("start must be a finite time in seconds".into());
        }
        let given = [
            self.end.is_some(),
            self.duration.is_some(),
            self.count.is_some(),
        ]
        .iter()
        .filter(|&&b| b)
        .count();
        if given > 1 {
            return Err("give at most one of end, duration and count".into());
        }
        let count = if let Some(c) = self.count {
            c
        } else {
            let duration = match (self.end, self.duration) {
                (Some(e), _) => e - start,
                (_, Some(d)) => d,
                _ => {
                    let clips = scene
                        .clips
                        .iter()
                        .filter(|c| c.enabled)
                        .map(|c| c.duration())
                        .fold(0.0, f32::max);
                    let keys = match camera {
                        Some(CameraRig::Keys(k)) => k.last().map_or(0.0, |k| k.time),
                        _ => 0.0,
                    };
                    (clips.max(keys) - start).max(0.0)
                }
            };
            if !duration.is_finite() || duration < 0.0 {
                return Err(format!(
                    "duration {duration} s: expected a finite, non-negative time"
                ));
            }
            let c = (duration * fps).round();
            if c > MAX_FRAMES as f32 {
                return Err(format!("{c} frames: at most {MAX_FRAMES}"));
            }
            c as u32
        };
        if count == 0 && given > 0 {
            return Err("the shot covers no frame".into());
        }
        if count > MAX_FRAMES {
            return Err(format!("count = {count}: at most {MAX_FRAMES}"));
        }
        let shutter = self.shutter.unwrap_or(0.0);
        if !(0.0..=1.0).contains(&shutter) {
            return Err(format!(
                "shutter = {shutter}: expected a fraction of the frame interval in [0, 1]"
            ));
        }
        Ok(Frames {
            fps,
            start,
            count: count.max(1),
            shutter,
        })
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    name: Option<String>,
    keys: Option<Vec<RawKey>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawKey {
    time: f32,
    eye: [f32; 3],
    target: [f32; 3],
    up: Option<[f32; 3]>,
    yfov: Option<f32>,
}

impl RawCamera {
    fn rig(&self, scene: &Scene) -> std::result::Result<CameraRig, String> {
        match (&self.name, &self.keys) {
            (Some(_), Some(_)) => Err("give either name or keys, not both".into()),
            (None, None) => Err("give name (a camera of the scene) or keys".into()),
            (Some(n), None) => scene
                .cameras
                .iter()
                .position(|c| &c.name == n)
                .map(CameraRig::Scene)
                .ok_or_else(|| {
                    let names: Vec<&str> = scene.cameras.iter().map(|c| c.name.as_str()).collect();
                    if names.is_empty() {
                        format!("no camera \"{n}\": the scene has no cameras; use keys")
                    } else {
                        format!("no camera \"{n}\" (the scene has: {})", names.join(", "))
                    }
                }),
            (None, Some(keys)) => {
                if keys.is_empty() {
                    return Err("keys is empty".into());
                }
                let mut out = Vec::with_capacity(keys.len());
                for (i, k) in keys.iter().enumerate() {
                    let key = CameraKey {
                        time: k.time,
                        eye: Vec3::from(k.eye),
                        target: Vec3::from(k.target),
                        up: Vec3::from(k.up.unwrap_or([0.0, 1.0, 0.0])),
                        yfov: k.yfov.unwrap_or(DEFAULT_YFOV_DEG).to_radians(),
                    };
                    let finite = key.time.is_finite()
                        && key.eye.is_finite()
                        && key.target.is_finite()
                        && key.up.is_finite();
                    if !finite {
                        return Err(format!("keys[{i}]: values must be finite"));
                    }
                    if !(key.yfov > 0.0 && key.yfov < std::f32::consts::PI) {
                        return Err(format!("keys[{i}]: yfov must be in (0, 180) degrees"));
                    }
                    if CameraView::look_at(key.eye, key.target, key.up, key.yfov).is_none() {
                        return Err(format!(
                            "keys[{i}]: eye equals target, or up is parallel to the view"
                        ));
                    }
                    if out.last().is_some_and(|p: &CameraKey| p.time >= key.time) {
                        return Err(format!("keys[{i}]: key times must increase"));
                    }
                    out.push(key);
                }
                Ok(CameraRig::Keys(out))
            }
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAnimation {
    clips: Option<Vec<String>>,
    wrap: Option<String>,
    speed: Option<f32>,
}

impl RawAnimation {
    fn apply(&self, scene: &mut Scene) -> std::result::Result<(), String> {
        let wrap = match self.wrap.as_deref() {
            None | Some("clamp") => Wrap::Clamp,
            Some("loop") => Wrap::Loop,
            Some(w) => return Err(format!("wrap = \"{w}\": expected \"clamp\" or \"loop\"")),
        };
        let speed = self.speed.unwrap_or(1.0);
        if !speed.is_finite() {
            return Err("speed must be finite".into());
        }
        if let Some(names) = &self.clips {
            for n in names {
                if !scene.clips.iter().any(|c| &c.name == n) {
                    let all: Vec<&str> = scene.clips.iter().map(|c| c.name.as_str()).collect();
                    return Err(if all.is_empty() {
                        format!("no clip \"{n}\": the scene has no animation clips")
                    } else {
                        format!("no clip \"{n}\" (the scene has: {})", all.join(", "))
                    });
                }
            }
        }
        for c in &mut scene.clips {
            c.enabled = self.clips.as_ref().is_none_or(|n| n.contains(&c.name));
            c.wrap = wrap;
            c.speed = speed;
        }
        Ok(())
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawScale {
    Uniform(f32),
    PerAxis([f32; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInstance {
    file: String,
    name: Option<String>,
    translate: Option<[f32; 3]>,
    rotate: Option<[f32; 3]>,
    scale: Option<RawScale>,
}

impl RawInstance {
    fn transform(&self) -> std::result::Result<LocalTransform, String> {
        let t = Vec3::from(self.translate.unwrap_or_default());
        let r = Vec3::from(self.rotate.unwrap_or_default());
        let s = match self.scale {
            None => Vec3::ONE,
            Some(RawScale::Uniform(s)) => Vec3::splat(s),
            Some(RawScale::PerAxis(s)) => Vec3::from(s),
        };
        if !(t.is_finite() && r.is_finite() && s.is_finite()) || s.abs().min_element() == 0.0 {
            return Err("translate, rotate and scale must be finite, scale non-zero".into());
        }
        Ok(trs(t, r, s))
    }
}

#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum RawLight {
    Point {
        name: Option<String>,
        position: [f32; 3],
        color: Option<[f32; 3]>,
        intensity: f32,
    },
    Spot {
        name: Option<String>,
        position: [f32; 3],
        direction: [f32; 3],
        color: Option<[f32; 3]>,
        intensity: f32,
        inner_deg: Option<f32>,
        outer_deg: Option<f32>,
    },
    Directional {
        name: Option<String>,
        direction: [f32; 3],
        color: Option<[f32; 3]>,
        intensity: f32,
    },
    Quad {
        name: Option<String>,
        corner: [f32; 3],
        edge_u: [f32; 3],
        edge_v: [f32; 3],
        radiance: [f32; 3],
        two_sided: Option<bool>,
    },
    Environment {
        color: Option<[f32; 3]>,
        map: Option<String>,
        intensity: Option<f32>,
        rotation_deg: Option<f32>,
    },
}

fn finite_nonneg(v: Vec3, what: &str) -> std::result::Result<Vec3, String> {
    if v.is_finite() && v.min_element() >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{what} must be finite and non-negative"))
    }
}

impl RawLight {
    fn add_to(&self, scene: &mut Scene, i: usize, dir: &Path) -> std::result::Result<(), String> {
        let punctual = |scene: &mut Scene,
                        name: &Option<String>,
                        kind: LightKind,
                        pos: Vec3,
                        direction: Vec3,
                        color: Option<[f32; 3]>,
                        intensity: f32|
         -> std::result::Result<(), String> {
            let color = finite_nonneg(Vec3::from(color.unwrap_or([1.0; 3])), "color")?;
            if !(intensity.is_finite() && intensity >= 0.0) {
                return Err("intensity must be finite and non-negative".into());
            }
            if !pos.is_finite() {
                return Err("position must be finite".into());
            }
            let d = direction
                .try_normalize()
                .ok_or("direction must be a non-zero vector")?;
            let name = name.clone().unwrap_or_else(|| format!("light[{i}]"));
            let node = scene.add_root_node(
                &name,
                LocalTransform::Trs {
                    translation: pos,
                    rotation: Quat::from_rotation_arc(Vec3::NEG_Z, d),
                    scale: Vec3::ONE,
                },
            );
            scene.nodes[node].light = Some(scene.lights.len());
            scene.lights.push(Light {
                name,
                kind,
                color,
                intensity,
                range: None,
                node,
            });
            Ok(())
        };
        match self {
            RawLight::Point {
                name,
                position,
                color,
                intensity,
            } => punctual(
                scene,
                name,
                LightKind::Point,
                Vec3::from(*position),
                Vec3::NEG_Z,
                *color,
                *intensity,
            ),
            RawLight::Spot {
                name,
                position,
                direction,
                color,
                intensity,
                inner_deg,
                outer_deg,
            } => {
                let inner = inner_deg.unwrap_or(0.0).to_radians();
                let outer = outer_deg.unwrap_or(45.0).to_radians();
                if !(inner >= 0.0 && inner < outer && outer <= std::f32::consts::FRAC_PI_2) {
                    return Err("need 0 ≤ inner_deg < outer_deg ≤ 90".into());
                }
                punctual(
                    scene,
                    name,
                    LightKind::Spot {
                        inner_cone: inner,
                        outer_cone: outer,
                    },
                    Vec3::from(*position),
                    Vec3::from(*direction),
                    *color,
                    *intensity,
                )
            }
            RawLight::Directional {
                name,
                direction,
                color,
                intensity,
            } => punctual(
                scene,
                name,
                LightKind::Directional,
                Vec3::ZERO,
                Vec3::from(*direction),
                *color,
                *intensity,
            ),
            RawLight::Quad {
                name,
                corner,
                edge_u,
                edge_v,
                radiance,
                two_sided,
            } => {
                let (c, u, v) = (
                    Vec3::from(*corner),
                    Vec3::from(*edge_u),
                    Vec3::from(*edge_v),
                );
                if !(c.is_finite() && u.is_finite() && v.is_finite()) || u.cross(v).length() < 1e-12
                {
                    return Err("corner and edges must be finite, edges not parallel".into());
                }
                let radiance = finite_nonneg(Vec3::from(*radiance), "radiance")?;
                let name = name.clone().unwrap_or_else(|| format!("light[{i}]"));
                let mut mat = Material::emitter(&name, radiance);
                mat.double_sided = two_sided.unwrap_or(false);
                let m = scene.add_material(mat);
                let mesh = scene.add_mesh(crate::shapes::quad(&name, c, u, v, m));
                scene.add_object(&name, mesh, LocalTransform::default());
                Ok(())
            }
            RawLight::Environment {
                color,
                map,
                intensity,
                rotation_deg,
            } => {
                let intensity = intensity.unwrap_or(1.0);
                if !(intensity.is_finite() && intensity >= 0.0) {
                    return Err("intensity must be finite and non-negative".into());
                }
                scene.environment = match (color, map) {
                    (Some(_), Some(_)) => return Err("give color or map, not both".into()),
                    (None, None) => return Err("give color or map".into()),
                    (Some(c), None) => {
                        Environment::Constant(finite_nonneg(Vec3::from(*c), "color")? * intensity)
                    }
                    (None, Some(m)) => {
                        let p = dir.join(m);
                        let radiance = p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                            e.eq_ignore_ascii_case("hdr") || e.eq_ignore_ascii_case("exr")
                        });
                        if !radiance {
                            return Err(format!(
                                "map = \"{m}\": expected a .hdr or .exr file (radiance; an 8-bit image holds none)"
                            ));
                        }
                        let texture =
                            crate::texture::load_image(&p, false).map_err(|e| e.to_string())?;
                        Environment::Map(Box::new(EnvironmentMap {
                            path: p,
                            texture,
                            intensity,
                            rotation: rotation_deg.unwrap_or(0.0).to_radians(),
                        }))
                    }
                };
                Ok(())
            }
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawViewing {
    screen_width_cm: Option<f64>,
    distance_cm: Option<f64>,
    ppd: Option<f64>,
}

impl RawViewing {
    fn resolve(self) -> std::result::Result<ViewingSpec, String> {
        match (self.screen_width_cm, self.distance_cm, self.ppd) {
            (None, None, Some(p)) if p.is_finite() && p > 0.0 && p < 10_000.0 => {
                Ok(ViewingSpec::PixelsPerDegree(p))
            }
            (None, None, Some(p)) => Err(format!(
                "ppd = {p}: expected a positive number of pixels per degree"
            )),
            (w, d, None) if w.is_some() || d.is_some() => {
                let w = w.unwrap_or(34.5);
                let d = d.unwrap_or(45.0);
                if !(w.is_finite() && d.is_finite() && w > 0.0 && d > 0.0) {
                    return Err("screen_width_cm and distance_cm must be positive".into());
                }
                Ok(ViewingSpec::Screen {
                    width_m: w / 100.0,
                    distance_m: d / 100.0,
                })
            }
            (None, None, None) => Ok(ViewingSpec::default()),
            _ => Err("give ppd, or screen_width_cm and distance_cm, not both".into()),
        }
    }
}
