//! `import attend`: the renderer from Python. Shots load by name, frames come out as
//! NumPy arrays with their diagnostic maps and statistics, importance per pixel can come
//! from any Python callable (gaze, a saliency model, a model of one's own), and the
//! perceptual model's functions work on arrays. The GIL is released while rendering.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use attend_framework::{Combine, FrameSettings, Maps, Mode, NO_OBJECT, PixelImportance};
use attend_perception::{Csf, CsfVariant, Tracking};
use attend_pipeline::budget::{FrameBudget, Naming, SampleBudget, check_spp};
use attend_pipeline::{Sequence, frame_settings, output, stats};
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

pyo3::create_exception!(
    attend,
    AttendError,
    PyException,
    "A shot, scene or file that attend cannot use; the message says what and where."
);

fn attend_error(e: impl std::fmt::Display) -> PyErr {
    AttendError::new_err(e.to_string())
}

/// A shot: a scene, its camera and frames, the viewing conditions and the task.
#[pyclass(module = "attend", frozen)]
struct Shot {
    inner: Arc<attend_scene::Shot>,
}

#[pymethods]
impl Shot {
    /// The objects as dicts: `id`, `name`, and the task `importance` at the first frame.
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let importance = self.inner.task.at_frame(0);
        let list = PyList::empty(py);
        for (i, o) in self.inner.scene.objects.iter().enumerate() {
            let d = PyDict::new(py);
            d.set_item("id", i)?;
            d.set_item("name", &o.name)?;
            d.set_item("importance", importance.get(i).copied().unwrap_or(1.0))?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// Number of frames.
    #[getter]
    fn frames(&self) -> u32 {
        self.inner.frames.count
    }

    /// Frames per second.
    #[getter]
    fn fps(&self) -> f32 {
        self.inner.frames.fps
    }

    /// Scene time of each frame, seconds.
    fn time(&self, frame: u32) -> f32 {
        self.inner.frames.time(frame)
    }

    /// `(width, height)` in pixels.
    #[getter]
    fn resolution(&self) -> (u32, u32) {
        let [w, h] = self.inner.resolution;
        (w, h)
    }

    /// Pixels per degree of visual angle under the shot's viewing conditions.
    #[getter]
    fn pixels_per_degree(&self) -> f64 {
        attend_pipeline::viewing(&self.inner).ppd
    }

    /// The task: its description and each object's importance by name (objects at the
    /// default importance 1 left out).
    #[getter]
    fn task<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("description", self.inner.task.description.clone())?;
        let importance = PyDict::new(py);
        for (o, v) in self
            .inner
            .scene
            .objects
            .iter()
            .zip(self.inner.task.at_frame(0))
        {
            if v != 1.0 {
                importance.set_item(&o.name, v)?;
            }
        }
        d.set_item("importance", importance)?;
        Ok(d)
    }

    /// The same shot at another resolution (viewing conditions scale with it).
    fn resized(&self, width: u32, height: u32) -> PyResult<Shot> {
        check_size(width, height)?;
        let mut shot = (*self.inner).clone();
        shot.resolution = [width, height];
        Ok(Shot {
            inner: Arc::new(shot),
        })
    }

    /// Renders frames in order as `attend render` does (each reusing the one before),
    /// yielding a `Frame` each. Budget per frame: `spp` (average samples per pixel),
    /// `samples_per_frame`, `rays_per_frame`, `seconds_per_frame` (the first limit
    /// reached stops a frame), `until_invisible`; none given: the shot's `[budget]`, or
    /// 4 spp. `mode` is "task", "adaptive" or "uniform". `importance(frame, maps)`
    /// returns an H×W array of importance per pixel, combined with the task map by
    /// `importance_combine` ("multiply" or "replace"). `gaze(frame)` returns where the
    /// viewer looks in that frame — an N×2 array of (x, y) pixels, or None — and the
    /// model's eccentricity and pursuit then follow it instead of the nearest task
    /// object. `progress(info)` is called before every refinement round. With `out`, the frames, their maps and `stats.jsonl` are
    /// written there as the CLI writes them.
    #[pyo3(signature = (
        frames=None, *, spp=None, samples_per_frame=None, rays_per_frame=None,
        seconds_per_frame=None, until_invisible=None, mode="task", seed=0, out=None,
        progress=None, importance=None, importance_combine="multiply", gaze=None
    ))]
    #[allow(clippy::too_many_arguments)]
    fn render(
        &self,
        frames: Option<&Bound<'_, PyAny>>,
        spp: Option<f64>,
        samples_per_frame: Option<i64>,
        rays_per_frame: Option<i64>,
        seconds_per_frame: Option<f64>,
        until_invisible: Option<bool>,
        mode: &str,
        seed: u64,
        out: Option<PathBuf>,
        progress: Option<Py<PyAny>>,
        importance: Option<Py<PyAny>>,
        importance_combine: &str,
        gaze: Option<Py<PyAny>>,
    ) -> PyResult<Render> {
        let shot = &self.inner;
        let frames: Vec<u32> = match frames {
            None => (0..shot.frames.count).collect(),
            Some(f) => f
                .try_iter()?
                .map(|i| i.and_then(|i| i.extract::<u32>()))
                .collect::<PyResult<_>>()?,
        };
        if let Some(&bad) = frames.iter().find(|&&f| f >= shot.frames.count) {
            return Err(PyValueError::new_err(format!(
                "frame {bad}: the shot has frames 0..{} (the last not included)",
                shot.frames.count
            )));
        }
        let mode = match mode {
            "task" => Mode::Task,
            "adaptive" => Mode::Adaptive,
            "uniform" => Mode::Uniform,
            other => {
                return Err(PyValueError::new_err(format!(
                    "mode={other:?}: expected \"task\", \"adaptive\" or \"uniform\""
                )));
            }
        };
        let combine = match importance_combine {
            "multiply" => Combine::Multiply,
            "replace" => Combine::Replace,
            other => {
                return Err(PyValueError::new_err(format!(
                    "importance_combine={other:?}: expected \"multiply\" or \"replace\""
                )));
            }
        };
        let b = &shot.budget;
        let base = frame_settings(shot, shot.frames.shutter, b.jnd);
        let given = FrameBudget {
            samples: match (spp, samples_per_frame) {
                (Some(_), Some(_)) => {
                    return Err(PyValueError::new_err(
                        "give spp or samples_per_frame, not both",
                    ));
                }
                (Some(s), None) => Some(SampleBudget::PerPixel(s)),
                (None, Some(n)) => Some(SampleBudget::PerFrame(n)),
                (None, None) => None,
            },
            rays: rays_per_frame,
            seconds: seconds_per_frame,
        };
        let (budget, naming) = given.or_shot(shot, Naming::Keywords);
        let (samples, rays, seconds_per_frame) = budget
            .resolve(shot.resolution, &base, naming)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let settings = FrameSettings {
            samples,
            rays,
            seconds: seconds_per_frame,
            until_invisible: until_invisible.unwrap_or(b.until_invisible),
            mode,
            ..base
        };
        if let Some(dir) = &out {
            std::fs::create_dir_all(dir.join("maps"))
                .map_err(|e| attend_error(format!("cannot create {}: {e}", dir.display())))?;
        }
        Ok(Render {
            sequence: Sequence::new(shot.clone(), seed),
            frames,
            next: 0,
            settings,
            out,
            records: Vec::new(),
            progress,
            importance: importance.map(|i| (i, combine)),
            gaze,
        })
    }

    fn __repr__(&self) -> String {
        let [w, h] = self.inner.resolution;
        format!(
            "Shot({:?}, {} frames at {} fps, {w}×{h}, {} objects)",
            self.inner.path.display().to_string(),
            self.inner.frames.count,
            self.inner.frames.fps,
            self.inner.scene.objects.len()
        )
    }
}

fn check_size(width: u32, height: u32) -> PyResult<()> {
    if !(1..=16384).contains(&width) || !(1..=16384).contains(&height) {
        return Err(PyValueError::new_err(format!(
            "{width}×{height}: expected 1 to 16384 pixels each way"
        )));
    }
    Ok(())
}

/// The frames of one `Shot.render` call, rendered one by one as they are asked for.
#[pyclass(module = "attend")]
struct Render {
    sequence: Sequence<Arc<attend_scene::Shot>>,
    frames: Vec<u32>,
    next: usize,
    settings: FrameSettings,
    out: Option<PathBuf>,
    records: Vec<stats::FrameRecord>,
    progress: Option<Py<PyAny>>,
    importance: Option<(Py<PyAny>, Combine)>,
    gaze: Option<Py<PyAny>>,
}

/// A rendered frame: what `Render` yields.
#[pyclass(module = "attend", frozen)]
struct Frame {
    /// The frame's number in the shot.
    #[pyo3(get)]
    index: u32,
    /// H×W×3 float32, linear RGB.
    #[pyo3(get)]
    image: Py<PyAny>,
    /// The diagnostic maps, each H×W (motion H×W×2): task, objects, depth, motion,
    /// error, ec, spp, ibr.
    #[pyo3(get)]
    maps: Py<PyAny>,
    /// The frame's `stats.jsonl` record.
    #[pyo3(get)]
    stats: Py<PyAny>,
}

#[pymethods]
impl Frame {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let shape = self.image.bind(py).getattr("shape")?.repr()?.to_string();
        Ok(format!("Frame({}, image {shape})", self.index))
    }
}

/// An H×W array of `values`, moved into NumPy without a copy.
fn array2<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    [w, h]: [usize; 2],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(values.into_pyarray(py).reshape([h, w])?.into_any())
}

/// The maps the importance callable sees, before the frame is rendered.
fn maps_dict<'py>(py: Python<'py>, m: &Maps) -> PyResult<Bound<'py, PyDict>> {
    let size = [m.width, m.height];
    let d = PyDict::new(py);
    d.set_item("task", array2(py, m.task.clone(), size)?)?;
    d.set_item("objects", array2(py, object_ids(m), size)?)?;
    d.set_item("depth", array2(py, m.depth.clone(), size)?)?;
    d.set_item("motion", motion(py, m)?)?;
    Ok(d)
}

/// Object id per pixel, −1 on the background.
fn object_ids(m: &Maps) -> Vec<i32> {
    m.object
        .iter()
        .map(|&o| if o == NO_OBJECT { -1 } else { o as i32 })
        .collect()
}

fn motion<'py>(py: Python<'py>, m: &Maps) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f32> = m.motion.iter().flatten().copied().collect();
    Ok(flat
        .into_pyarray(py)
        .reshape([m.height, m.width, 2])?
        .into_any())
}

/// Where `gaze(frame)` says the viewer looks: an N×2 array of (x, y) pixels, or None.
fn gaze_points(py: Python<'_>, gaze: &Py<PyAny>, frame: u32) -> PyResult<Option<Vec<[f32; 2]>>> {
    let value = gaze.call1(py, (frame,))?;
    if value.is_none(py) {
        return Ok(None);
    }
    let numpy = py.import("numpy")?;
    let array = numpy.call_method1("asarray", (value, "float32"))?;
    let shape: Vec<usize> = array.getattr("shape")?.extract()?;
    let points = match shape[..] {
        [2] => array.call_method1("reshape", ((1usize, 2usize),))?,
        [_, 2] => array,
        _ => {
            return Err(PyValueError::new_err(format!(
                "gaze({frame}) returned a {shape:?} array: expected N×2 points (x, y) in pixels, or None"
            )));
        }
    };
    let flat: Vec<f32> = points.call_method0("ravel")?.extract()?;
    Ok(Some(flat.chunks_exact(2).map(|p| [p[0], p[1]]).collect()))
}

/// Importance per pixel from a Python callable, called with the GIL taken back; its first
/// error is kept to be raised once the frame is done (the framework then renders the
/// frame with the task map alone).
struct FromPython<'a> {
    callable: &'a Py<PyAny>,
    frame: u32,
    error: &'a Mutex<Option<PyErr>>,
}

impl PixelImportance for FromPython<'_> {
    fn importance(&self, maps: &Maps) -> Vec<f32> {
        let result = Python::attach(|py| -> PyResult<Vec<f32>> {
            let value = self
                .callable
                .call1(py, (self.frame, maps_dict(py, maps)?))?;
            let numpy = py.import("numpy")?;
            let array = numpy.call_method1("ascontiguousarray", (value, "float32"))?;
            let array: PyReadonlyArray2<f32> = array.extract().map_err(|_| {
                PyValueError::new_err(format!(
                    "importance({}, maps) returned an array of {} dimensions: expected H×W = {}×{}",
                    self.frame,
                    array.getattr("ndim").map_or("?".into(), |n| n.to_string()),
                    maps.height,
                    maps.width
                ))
            })?;
            if array.shape() != [maps.height, maps.width] {
                return Err(PyValueError::new_err(format!(
                    "importance({}, maps) returned a ({}) array: expected H×W = ({}, {})",
                    self.frame,
                    array
                        .shape()
                        .iter()
                        .map(|n| n.to_string())
                        .collect::<Vec<_>>()
                        .join(", "),
                    maps.height,
                    maps.width
                )));
            }
            let values = array.as_slice()?.to_vec();
            attend_framework::attention::check(&values, maps.width, maps.height).map_err(|e| {
                PyValueError::new_err(format!("importance({}, maps): {e}", self.frame))
            })?;
            Ok(values)
        });
        result.unwrap_or_else(|e| {
            let mut kept = self.error.lock().unwrap_or_else(|p| p.into_inner());
            kept.get_or_insert(e);
            Vec::new()
        })
    }
}

#[pymethods]
impl Render {
    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __len__(&self) -> usize {
        self.frames.len() - self.next
    }

    fn __next__(mut slf: PyRefMut<'_, Self>, py: Python<'_>) -> PyResult<Option<Frame>> {
        let Some(&f) = slf.frames.get(slf.next) else {
            return Ok(None);
        };
        slf.next += 1;
        let this = &mut *slf;
        let fixations = match &this.gaze {
            Some(gaze) => gaze_points(py, gaze, f)?,
            None => None,
        };
        let error: Mutex<Option<PyErr>> = Mutex::new(None);
        let progress = this.progress.as_ref();
        let from_python = this.importance.as_ref().map(|(callable, combine)| {
            (
                FromPython {
                    callable,
                    frame: f,
                    error: &error,
                },
                *combine,
            )
        });
        let settings = this.settings;
        let sequence = &mut this.sequence;
        let start = std::time::Instant::now();
        let rendered = py.detach(|| {
            let report = |p: attend_framework::Progress<'_>| {
                let Some(callable) = progress else { return };
                Python::attach(|py| {
                    let info = PyDict::new(py);
                    let call = info
                        .set_item("frame", f)
                        .and_then(|_| info.set_item("samples", p.samples))
                        .and_then(|_| info.set_item("budget", p.budget))
                        .and_then(|_| info.set_item("round", p.round))
                        .and_then(|_| callable.call1(py, (info,)).map(drop));
                    if let Err(e) = call {
                        let mut kept = error.lock().unwrap_or_else(|p| p.into_inner());
                        kept.get_or_insert(e);
                    }
                })
            };
            let outside = from_python
                .as_ref()
                .map(|(p, c)| (p as &dyn PixelImportance, *c));
            sequence.render(f, &settings, outside, fixations.as_deref(), &report)
        });
        let (frame, scene_s) = rendered.map_err(attend_error)?;
        if let Some(e) = error.into_inner().unwrap_or_else(|p| p.into_inner()) {
            return Err(e);
        }
        let shot = this.sequence.shot();
        let size = shot.resolution;
        let output_start = std::time::Instant::now();
        if let Some(dir) = &this.out {
            let dir = dir.clone();
            py.detach(|| {
                output::write_frame(&dir, f, &frame, size)?;
                output::write_maps(&dir.join("maps"), f, &frame, size)
            })
            .map_err(attend_error)?;
        }
        let record = stats::FrameRecord::new(
            f,
            shot.frames.time(f),
            stats::BudgetRecord {
                samples: settings.samples,
                rays: settings.rays,
                seconds: settings.seconds,
            },
            (
                scene_s,
                output_start.elapsed().as_secs_f64(),
                start.elapsed().as_secs_f64(),
            ),
            &frame.stats,
        );
        if let Some(dir) = &this.out {
            this.records.push(record.clone());
            let lines: String = this.records.iter().map(|r| r.line() + "\n").collect();
            output::write_atomic(&dir.join(stats::FILE), lines.as_bytes()).map_err(attend_error)?;
        }
        let json = py.import("json")?;
        let stats = json.call_method1("loads", (record.line(),))?;
        let [w, h] = [size[0] as usize, size[1] as usize];
        let image: Vec<f32> = frame.pixels.iter().flatten().copied().collect();
        let image = image.into_pyarray(py).reshape([h, w, 3])?.into_any();
        let m = &frame.maps;
        let maps = maps_dict(py, m)?;
        maps.set_item("error", array2(py, output::error_map(&frame), [w, h])?)?;
        maps.set_item("ec", array2(py, frame.ec.ec.clone(), [w, h])?)?;
        maps.set_item("spp", array2(py, frame.samples.count.clone(), [w, h])?)?;
        maps.set_item("ibr", array2(py, frame.reused.clone(), [w, h])?)?;
        let out = Frame {
            index: f,
            image: image.unbind(),
            maps: maps.into_any().unbind(),
            stats: stats.unbind(),
        };
        this.sequence.keep(f, frame);
        Ok(Some(out))
    }
}

/// Loads a shot: `builtin:demo`, a scene file (.gltf, .glb, .obj, or a .zip holding one)
/// or a shot .toml.
#[pyfunction]
fn load_shot(py: Python<'_>, name: PathBuf) -> PyResult<Shot> {
    let name = name.to_string_lossy().into_owned();
    let shot = py
        .detach(|| attend_pipeline::open_shot(&name))
        .map_err(attend_error)?;
    Ok(Shot {
        inner: Arc::new(shot),
    })
}

/// A plain still of `shot` at `time` (default its first frame's): `spp` samples per
/// pixel, fractional rates allowed, as `attend still --spp`. H×W×3 float32, linear RGB.
#[pyfunction]
#[pyo3(signature = (shot, spp=16.0, *, seed=0, time=None))]
fn still<'py>(
    py: Python<'py>,
    shot: &Shot,
    spp: f64,
    seed: u64,
    time: Option<f32>,
) -> PyResult<Bound<'py, PyAny>> {
    check_spp(spp, Naming::Keywords).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let time = time.unwrap_or(shot.inner.frames.start);
    if !time.is_finite() {
        return Err(PyValueError::new_err(
            "time must be a finite number of seconds",
        ));
    }
    let inner = shot.inner.clone();
    let image = py
        .detach(|| attend_pipeline::still(&inner, time, spp, seed))
        .map_err(attend_error)?;
    let [w, h] = image.size;
    let flat: Vec<f32> = image.pixels.iter().flat_map(|p| p.to_array()).collect();
    Ok(flat
        .into_pyarray(py)
        .reshape([h as usize, w as usize, 3])?
        .into_any())
}

/// Applies `f` elementwise over `a` and `b` broadcast together (NumPy's rules); returns
/// a float64 array of their shape, or a float for two scalars.
fn broadcast<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    f: impl Fn(f64, f64) -> f64,
) -> PyResult<Bound<'py, PyAny>> {
    let numpy = py.import("numpy")?;
    let shape = numpy.call_method1(
        "broadcast_shapes",
        (
            numpy.call_method1("shape", (a,))?,
            numpy.call_method1("shape", (b,))?,
        ),
    )?;
    let flat = |x: &Bound<'py, PyAny>| -> PyResult<Vec<f64>> {
        let x = numpy.call_method1("asarray", (x, "float64"))?;
        numpy
            .call_method1("broadcast_to", (x, &shape))?
            .call_method0("ravel")?
            .extract()
    };
    let (xs, ys) = (flat(a)?, flat(b)?);
    let out: Vec<f64> = xs.iter().zip(&ys).map(|(&x, &y)| f(x, y)).collect();
    if shape.len()? == 0 {
        return Ok(out[0].into_pyobject(py)?.into_any());
    }
    out.into_pyarray(py).call_method1("reshape", (shape,))
}

/// Daly's spatiotemporal contrast sensitivity (SPEC §5, the paper's eq. 2) at spatial
/// frequency `rho` (cycles/degree) and retinal velocity `v` (deg/s), scalars or arrays
/// broadcast together; `variant` "paper" or "ranimove" (Radiance's code, SPEC §9).
#[pyfunction]
#[pyo3(signature = (rho, v, *, variant="paper"))]
fn csf<'py>(
    py: Python<'py>,
    rho: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    variant: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let variant = match variant {
        "paper" => CsfVariant::Paper,
        "ranimove" => CsfVariant::Ranimove,
        other => {
            return Err(PyValueError::new_err(format!(
                "variant={other:?}: expected \"paper\" or \"ranimove\""
            )));
        }
    };
    let c = Csf::with_variant(variant);
    broadcast(py, rho, v, |rho, v| c.sensitivity(rho, v))
}

/// Retinal velocity (deg/s) of regions with image velocity `v_image` (deg/s) and task
/// saliency `saliency` under the paper's eye-tracking model (eq. 3): v_R = |v_I −
/// min(v_I·S/S_max + v_min, v_max)|, S_max = max(1/0.82, `s_max`); with `drift_floor`
/// at least the eye's drift v_min (attend's default, Daly 1998).
#[pyfunction]
#[pyo3(signature = (v_image, saliency, *, s_max=1.0, drift_floor=true))]
fn retinal_velocity<'py>(
    py: Python<'py>,
    v_image: &Bound<'py, PyAny>,
    saliency: &Bound<'py, PyAny>,
    s_max: f64,
    drift_floor: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let tracking = Tracking {
        drift_floor,
        ..Tracking::paper()
    };
    let s_max = tracking.s_max(s_max);
    broadcast(py, v_image, saliency, |v, s| {
        tracking.retinal_velocity(v, s, s_max)
    })
}

/// Bottom-up saliency of an H×W luminance image by the spectral residual (Hou & Zhang
/// 2007), computed at 64 pixels wide and brought back to H×W, scaled to 0..1: the term
/// `[model] bottom_up` blends into the task map.
#[pyfunction]
fn spectral_saliency<'py>(
    py: Python<'py>,
    luminance: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let (values, [w, h]) = image_of(py, "luminance", luminance, None)?;
    let s =
        py.detach(|| attend_perception::spectral::saliency_map(&values, &vec![true; w * h], w, h));
    array2(py, s, [w, h])
}

/// An H×W×C float32 array as a flat vector and its (H, W), C checked.
fn image_of(
    py: Python<'_>,
    what: &str,
    value: &Bound<'_, PyAny>,
    channels: Option<usize>,
) -> PyResult<(Vec<f32>, [usize; 2])> {
    let numpy = py.import("numpy")?;
    let array = numpy.call_method1("ascontiguousarray", (value, "float32"))?;
    let shape: Vec<usize> = array.getattr("shape")?.extract()?;
    let ok = match channels {
        None => shape.len() == 2,
        Some(c) => shape.len() == 3 && shape[2] == c,
    };
    if !ok || shape[0] == 0 || shape[1] == 0 {
        let want = match channels {
            None => "H×W".to_string(),
            Some(c) => format!("H×W×{c}"),
        };
        return Err(PyValueError::new_err(format!(
            "{what}: a {shape:?} array, expected a non-empty {want} one"
        )));
    }
    let values: Vec<f32> = array.call_method0("ravel")?.extract()?;
    Ok((values, [shape[1], shape[0]]))
}

/// The error-conspicuity map (SPEC §5) of a frame given per pixel as `mean` (H×W×3,
/// linear RGB), per-sample `variance` (H×W×3) over `count` samples (H×W), task
/// `importance` (H×W) and `motion` (H×W×2, pixels per frame; default still), seen at
/// `ppd` pixels per degree and `fps`: H×W, 0 where no error is visible. `error` is each
/// pixel's relative error (H×W; default: the largest channel's standard error over the
/// mean luminance; 0 is exact, ∞ unknown); `jnd` the noticeable difference ND.
#[pyfunction]
#[pyo3(signature = (mean, variance, count, importance, *, motion=None, error=None, ppd, fps=24.0, jnd=None))]
#[allow(clippy::too_many_arguments)]
fn ec_map<'py>(
    py: Python<'py>,
    mean: &Bound<'py, PyAny>,
    variance: &Bound<'py, PyAny>,
    count: &Bound<'py, PyAny>,
    importance: &Bound<'py, PyAny>,
    motion: Option<&Bound<'py, PyAny>>,
    error: Option<&Bound<'py, PyAny>>,
    ppd: f64,
    fps: f64,
    jnd: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    use attend_perception::ec::{LUMINANCE_FLOOR, luminance};
    use attend_perception::{Accuracy, EcParams, FrameBuffers, Viewing};
    let (mean, size) = image_of(py, "mean", mean, Some(3))?;
    let [w, h] = size;
    let same = |what: &str, got: [usize; 2]| -> PyResult<()> {
        if got != size {
            return Err(PyValueError::new_err(format!(
                "{what}: {}×{} pixels, expected the mean's {w}×{h}",
                got[0], got[1]
            )));
        }
        Ok(())
    };
    let (variance, s) = image_of(py, "variance", variance, Some(3))?;
    same("variance", s)?;
    let (count, s) = image_of(py, "count", count, None)?;
    same("count", s)?;
    let (importance, s) = image_of(py, "importance", importance, None)?;
    same("importance", s)?;
    let motion = match motion {
        Some(m) => {
            let (m, s) = image_of(py, "motion", m, Some(2))?;
            same("motion", s)?;
            m
        }
        None => vec![0.0; 2 * w * h],
    };
    let error = match error {
        Some(e) => {
            let (e, s) = image_of(py, "error", e, None)?;
            same("error", s)?;
            Some(e)
        }
        None => None,
    };
    if !(ppd > 0.0 && ppd.is_finite() && fps > 0.0 && fps.is_finite()) {
        return Err(PyValueError::new_err(
            "ppd and fps must be positive numbers",
        ));
    }
    let n = w * h;
    let count: Vec<u32> = count.iter().map(|&c| c.max(0.0).round() as u32).collect();
    let triple = |v: &[f32], i: usize| [v[3 * i], v[3 * i + 1], v[3 * i + 2]];
    let sum: Vec<[f32; 3]> = (0..n)
        .map(|i| triple(&mean, i).map(|m| m * count[i] as f32))
        .collect();
    // Σc² from the sample variance s² = (Σc² − n·μ²)/(n − 1).
    let sum_sq: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let (m, v, k) = (triple(&mean, i), triple(&variance, i), count[i] as f32);
            std::array::from_fn(|c| v[c] * (k - 1.0).max(0.0) + k * m[c] * m[c])
        })
        .collect();
    let accuracy: Vec<Accuracy> = (0..n)
        .map(|i| {
            let e = match &error {
                Some(e) => e[i],
                None => {
                    let sem = triple(&variance, i)
                        .iter()
                        .map(|&v| (v.max(0.0) / count[i].max(1) as f32).sqrt())
                        .fold(0.0, f32::max);
                    sem / (luminance(triple(&mean, i)).max(LUMINANCE_FLOOR) as f32)
                }
            };
            if e == 0.0 {
                Accuracy::Exact
            } else if e.is_finite() {
                Accuracy::Estimated(e)
            } else {
                Accuracy::Unknown
            }
        })
        .collect();
    let motion: Vec<[f32; 2]> = (0..n).map(|i| [motion[2 * i], motion[2 * i + 1]]).collect();
    let mut params = EcParams {
        fps,
        ..EcParams::default()
    };
    if let Some(nd) = jnd {
        params.nd = nd;
    }
    let buffers = FrameBuffers {
        width: w,
        height: h,
        sum: &sum,
        sum_sq: &sum_sq,
        count: &count,
        accuracy: &accuracy,
        motion: &motion,
        importance: &importance,
    };
    let map = py
        .detach(|| attend_perception::ec_map(&buffers, Viewing::from_ppd(ppd), &params))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    array2(py, map.ec, size)
}

/// attend: selective rendering driven by what a viewer doing a task will look at.
#[pymodule]
fn attend(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("AttendError", m.py().get_type::<AttendError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Shot>()?;
    m.add_class::<Render>()?;
    m.add_class::<Frame>()?;
    m.add_function(wrap_pyfunction!(load_shot, m)?)?;
    m.add_function(wrap_pyfunction!(still, m)?)?;
    m.add_function(wrap_pyfunction!(csf, m)?)?;
    m.add_function(wrap_pyfunction!(retinal_velocity, m)?)?;
    m.add_function(wrap_pyfunction!(spectral_saliency, m)?)?;
    m.add_function(wrap_pyfunction!(ec_map, m)?)?;
    Ok(())
}
