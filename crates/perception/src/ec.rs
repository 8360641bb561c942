//! The error-conspicuity (EC) map of a frame (SPEC §5): how visible each pixel's
//! remaining rendering error is to a viewer doing the task.
//!
//! The image is cut into cells of `cell_deg` degrees; inside each cell a quadtree runs
//! down to single pixels. Every node pools its pixels' samples and evaluates
//! `EC = S · max(E · CSF(ρ, v_R) / ND − 1, 0)` with ρ from the node's size, E the
//! relative standard error of its pooled mean, v_R from its mean motion and saliency S.
//! A pixel's EC is the largest over the nodes that cover it.

use rayon::prelude::*;

use crate::csf::Csf;
use crate::tracking::Tracking;
use crate::viewing::Viewing;

/// Cell size, degrees of visual angle (SPEC §5: the 2° fovea; ranimove uses 1°).
pub const CELL_DEG: f64 = 2.0;
/// Noticeable difference: EC counts error beyond ND just-noticeable differences
/// (SPEC §5: ND = 2 JND).
pub const ND_JND: f64 = 2.0;
/// Nodes whose spatial frequency exceeds this are skipped, cycles/degree (SPEC §5).
pub const MAX_CPD: f64 = 30.0;
/// EC values below this count as zero (SPEC §5).
pub const EC_FLOOR: f64 = 0.01;
/// A node with fewer samples than this takes its pixels' own error estimates instead of
/// the pooled standard error (SPEC §5, the neighbour rule of §3).
pub const MIN_POOLED_SAMPLES: u64 = 5;
/// Mean luminance below which a relative error is taken as 1 (SPEC §3: floor 1e-14).
pub const LUMINANCE_FLOOR: f64 = 1e-14;
/// Smallest retinal velocity fed to the CSF, deg/s: k(v) has log(v) in it, so v_R = 0
/// (possible when pursuit exactly cancels image motion less drift) would give NaN.
pub const MIN_RETINAL_VELOCITY: f64 = 1e-6;
/// Relative error assumed for a pixel whose error is unknown: 100 %, which keeps it
/// conspicuous until it is sampled.
pub const UNKNOWN_RELATIVE_ERROR: f64 = 1.0;

/// Rec. 709 luminance weights, used to turn a colour's error into a relative one.
pub const LUMINANCE_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];

/// How well a pixel's value is known.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Accuracy {
    /// No estimate yet (no samples, no same-object neighbours).
    #[default]
    Unknown,
    /// Relative error estimated (from own samples or same-object neighbours).
    Estimated(f32),
    /// Known exactly (e.g. a ray that escaped to a constant background).
    Exact,
}

/// Per-pixel buffers of a frame, all `width × height` long, row-major from the top-left.
#[derive(Clone, Copy, Debug)]
pub struct FrameBuffers<'a> {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Σc per pixel (linear RGB).
    pub sum: &'a [[f32; 3]],
    /// Σc² per pixel, per channel.
    pub sum_sq: &'a [[f32; 3]],
    /// Number of samples per pixel.
    pub count: &'a [u32],
    /// Per-pixel accuracy (the framework's estimate, SPEC §3).
    pub accuracy: &'a [Accuracy],
    /// Image motion in pixels per frame (zero where unknown).
    pub motion: &'a [[f32; 2]],
    /// Task importance S(x) (SPEC §2: the task map).
    pub importance: &'a [f32],
}

/// Parameters of the EC map; `Default` gives SPEC §5's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EcParams {
    /// Cell size in degrees.
    pub cell_deg: f64,
    /// ND in JNDs.
    pub nd: f64,
    /// Spatial-frequency cut-off, cycles/degree.
    pub max_cpd: f64,
    /// EC below this is zero.
    pub ec_floor: f64,
    /// Fewest samples for the pooled error.
    pub min_pooled_samples: u64,
    /// Motion-blur shutter fraction in [0, 1] (0: no blur masking).
    pub shutter: f64,
    /// Frame rate, frames per second (image velocity = motion · fps / ppd).
    pub fps: f64,
    /// The CSF.
    pub csf: Csf,
    /// The eye-tracking model.
    pub tracking: Tracking,
}

impl Default for EcParams {
    fn default() -> Self {
        Self {
            cell_deg: CELL_DEG,
            nd: ND_JND,
            max_cpd: MAX_CPD,
            ec_floor: EC_FLOOR,
            min_pooled_samples: MIN_POOLED_SAMPLES,
            shutter: 0.0,
            fps: 24.0,
            csf: Csf::default(),
            tracking: Tracking::default(),
        }
    }
}

/// Why an EC map cannot be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PerceptionError {
    /// A buffer's length is not width × height.
    #[error("buffer {name} has {len} entries, expected {expected} (width × height)")]
    BufferSize {
        /// Which buffer.
        name: &'static str,
        /// Its length.
        len: usize,
        /// width × height.
        expected: usize,
    },
    /// A parameter is out of range.
    #[error("parameter {name} = {value} is out of range: {expected}")]
    Parameter {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range.
        expected: &'static str,
    },
}

/// Error conspicuity per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct EcMap {
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// EC per pixel (0 where invisible).
    pub ec: Vec<f32>,
}

impl EcMap {
    /// Whether no error is conspicuous anywhere (the "until invisible" stop rule).
    pub fn is_zero(&self) -> bool {
        self.ec.iter().all(|&e| e == 0.0)
    }

    /// Largest EC.
    pub fn max(&self) -> f32 {
        self.ec.iter().copied().fold(0.0, f32::max)
    }

    /// Mean EC over all pixels.
    pub fn mean(&self) -> f64 {
        if self.ec.is_empty() {
            return 0.0;
        }
        self.ec.iter().map(|&e| e as f64).sum::<f64>() / self.ec.len() as f64
    }
}

impl FrameBuffers<'_> {
    fn check(&self) -> Result<(), PerceptionError> {
        let expected = self.width * self.height;
        let lens = [
            ("sum", self.sum.len()),
            ("sum_sq", self.sum_sq.len()),
            ("count", self.count.len()),
            ("accuracy", self.accuracy.len()),
            ("motion", self.motion.len()),
            ("importance", self.importance.len()),
        ];
        for (name, len) in lens {
            if len != expected {
                return Err(PerceptionError::BufferSize {
                    name,
                    len,
                    expected,
                });
            }
        }
        Ok(())
    }
}

impl EcParams {
    fn check(&self, viewing: &Viewing) -> Result<(), PerceptionError> {
        let checks: [(&'static str, f64, bool, &'static str); 6] = [
            (
                "ppd",
                viewing.ppd,
                viewing.ppd > 0.0 && viewing.ppd.is_finite(),
                "> 0",
            ),
            (
                "cell_deg",
                self.cell_deg,
                self.cell_deg > 0.0 && self.cell_deg.is_finite(),
                "> 0",
            ),
            ("nd", self.nd, self.nd > 0.0 && self.nd.is_finite(), "> 0"),
            (
                "fps",
                self.fps,
                self.fps > 0.0 && self.fps.is_finite(),
                "> 0",
            ),
            (
                "shutter",
                self.shutter,
                (0.0..=1.0).contains(&self.shutter),
                "[0, 1]",
            ),
            ("max_cpd", self.max_cpd, self.max_cpd > 0.0, "> 0"),
        ];
        for (name, value, ok, expected) in checks {
            if !ok {
                return Err(PerceptionError::Parameter {
                    name,
                    value,
                    expected,
                });
            }
        }
        Ok(())
    }
}

/// Per-pixel saliency: the largest importance of the pixel and of the pixels `d` pixels
/// up, down, left and right (SPEC §5, d = cell_deg/2 in pixels). A pixel of importance 0
/// stays 0: such regions are removed from the map entirely.
pub fn saliency(importance: &[f32], width: usize, height: usize, d: usize) -> Vec<f32> {
    let mut out = vec![0.0; importance.len()];
    out.par_chunks_mut(width.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let i = y * width + x;
                let own = importance[i];
                if own <= 0.0 {
                    continue;
                }
                let mut s = own;
                if x >= d {
                    s = s.max(importance[i - d]);
                }
                if x + d < width {
                    s = s.max(importance[i + d]);
                }
                if y >= d {
                    s = s.max(importance[i - d * width]);
                }
                if y + d < height {
                    s = s.max(importance[i + d * width]);
                }
                *o = s;
            }
        });
    out
}

/// Pooled statistics of a quadtree node.
#[derive(Clone, Copy, Default)]
struct Agg {
    sum: [f64; 3],
    sum_sq: [f64; 3],
    n: u64,
    err_sum: f64,
    err_n: u32,
    motion: [f64; 2],
    pixels: u32,
    sal: f32,
}

impl Agg {
    fn add(&mut self, o: &Agg) {
        for c in 0..3 {
            self.sum[c] += o.sum[c];
            self.sum_sq[c] += o.sum_sq[c];
        }
        self.n += o.n;
        self.err_sum += o.err_sum;
        self.err_n += o.err_n;
        self.motion[0] += o.motion[0];
        self.motion[1] += o.motion[1];
        self.pixels += o.pixels;
        self.sal = self.sal.max(o.sal);
    }
}

struct Ctx<'a> {
    b: &'a FrameBuffers<'a>,
    sal: &'a [f32],
    p: &'a EcParams,
    ppd: f64,
    s_max: f64,
    leaf_beyond_cutoff: bool,
}

impl Ctx<'_> {
    /// Adds pixel (x, y) to `a`.
    #[inline(always)]
    fn add_pixel(&self, a: &mut Agg, x: usize, y: usize) {
        let i = y * self.b.width + x;
        let m = self.b.motion[i];
        a.motion[0] += m[0] as f64;
        a.motion[1] += m[1] as f64;
        a.pixels += 1;
        a.sal = a.sal.max(self.sal[i]);
        let err = match self.b.accuracy[i] {
            Accuracy::Exact => return,
            Accuracy::Estimated(e) => e as f64,
            Accuracy::Unknown => UNKNOWN_RELATIVE_ERROR,
        };
        let (s, s2) = (self.b.sum[i], self.b.sum_sq[i]);
        a.sum[0] += s[0] as f64;
        a.sum[1] += s[1] as f64;
        a.sum[2] += s[2] as f64;
        a.sum_sq[0] += s2[0] as f64;
        a.sum_sq[1] += s2[1] as f64;
        a.sum_sq[2] += s2[2] as f64;
        a.n += self.b.count[i] as u64;
        a.err_sum += err;
        a.err_n += 1;
    }

    /// Relative error of a node: pooled standard error of the mean when it has enough
    /// samples, else the mean of its pixels' own estimates.
    fn relative_error(&self, a: &Agg) -> f64 {
        if a.n >= self.p.min_pooled_samples {
            let n = a.n as f64;
            let mut max_var = 0.0f64;
            let mut lum = 0.0;
            for ((s, s2), wt) in a.sum.iter().zip(&a.sum_sq).zip(LUMINANCE_WEIGHTS) {
                let mean = s / n;
                let var = ((s2 - s * mean) / (n - 1.0)).max(0.0);
                max_var = max_var.max(var);
                lum += wt * mean;
            }
            if lum < LUMINANCE_FLOOR {
                return 1.0;
            }
            (max_var / n).sqrt() / lum
        } else if a.err_n > 0 {
            a.err_sum / a.err_n as f64
        } else {
            0.0
        }
    }

    fn node_ec(&self, a: &Agg, w: usize, h: usize, cache: &mut CsfCache) -> f32 {
        if a.sal <= 0.0 || a.err_n == 0 {
            return 0.0;
        }
        let rad2 = ((w * w + h * h) as f64) / 8.0;
        let rho = self.ppd / rad2.sqrt();
        if rho > self.p.max_cpd {
            return 0.0;
        }
        let px = a.pixels as f64;
        let (mx, my) = (a.motion[0] / px, a.motion[1] / px);
        let speed = (mx * mx + my * my).sqrt();
        let streak = self.p.shutter * speed;
        if self.p.shutter > 0.0 && streak * streak >= 4.0 * rad2 {
            return 0.0;
        }
        let e = self.relative_error(a);
        if e <= 0.0 {
            return 0.0;
        }
        let v_i = speed * self.p.fps / self.ppd;
        let v_r = self
            .p
            .tracking
            .retinal_velocity(v_i, a.sal as f64, self.s_max)
            .max(MIN_RETINAL_VELOCITY);
        let csf = cache.get(&self.p.csf, rho, v_r);
        crate::error_conspicuity(a.sal as f64, e, csf, self.p.nd) as f32
    }

    /// Bottom-up pass: pools statistics into `parent`, records each node's EC in
    /// pre-order (children in the order top-left, bottom-left, top-right, bottom-right).
    fn up(&self, x: usize, y: usize, w: usize, h: usize, parent: &mut Agg, sc: &mut Scratch) {
        let slot = sc.ecs.len();
        sc.ecs.push(0.0);
        let mut a = Agg::default();
        if w <= 2 && h <= 2 {
            // Children are single pixels: pool them without recursing.
            let single = w == 1 && h == 1;
            for cx in x..x + w {
                for cy in y..y + h {
                    if self.leaf_beyond_cutoff {
                        self.add_pixel(&mut a, cx, cy);
                        if !single {
                            sc.ecs.push(0.0);
                        }
                    } else {
                        let mut l = Agg::default();
                        self.add_pixel(&mut l, cx, cy);
                        if !single {
                            let e = self.node_ec(&l, 1, 1, &mut sc.cache);
                            sc.ecs.push(e);
                        }
                        a.add(&l);
                    }
                }
            }
        } else {
            let (w0, h0) = (w.div_ceil(2), h.div_ceil(2));
            for (cx, cw) in [(x, w0), (x + w0, w - w0)] {
                for (cy, ch) in [(y, h0), (y + h0, h - h0)] {
                    if cw > 0 && ch > 0 {
                        self.up(cx, cy, cw, ch, &mut a, sc);
                    }
                }
            }
        }
        sc.ecs[slot] = self.node_ec(&a, w, h, &mut sc.cache);
        parent.add(&a);
    }

    fn write_pixel(&self, x: usize, y: usize, here: f32, out: &mut [f32], band_y: usize) {
        let w = self.b.width;
        let own = self.b.importance[y * w + x];
        out[(y - band_y) * w + x] = if own <= 0.0 || (here as f64) < self.p.ec_floor {
            0.0
        } else {
            here
        };
    }

    /// Top-down pass in the same pre-order: each pixel gets the largest EC above it.
    #[allow(clippy::too_many_arguments)]
    fn down(
        &self,
        x: usize,
        y: usize,
        w: usize,
        h: usize,
        above: f32,
        ecs: &[f32],
        k: &mut usize,
        out: &mut [f32],
        band_y: usize,
    ) {
        let here = above.max(ecs[*k]);
        *k += 1;
        if w == 1 && h == 1 {
            self.write_pixel(x, y, here, out, band_y);
            return;
        }
        if w <= 2 && h <= 2 {
            for cx in x..x + w {
                for cy in y..y + h {
                    self.write_pixel(cx, cy, here.max(ecs[*k]), out, band_y);
                    *k += 1;
                }
            }
            return;
        }
        let (w0, h0) = (w.div_ceil(2), h.div_ceil(2));
        for (cx, cw) in [(x, w0), (x + w0, w - w0)] {
            for (cy, ch) in [(y, h0), (y + h0, h - h0)] {
                if cw > 0 && ch > 0 {
                    self.down(cx, cy, cw, ch, here, ecs, k, out, band_y);
                }
            }
        }
    }
}

/// Number of entries of the per-thread CSF memo (direct-mapped).
const CSF_CACHE_SIZE: usize = 64;

/// Remembers recent CSF values: neighbouring nodes often share ρ (their size) and v_R
/// (every still region has v_R = v_min exactly), and the CSF costs a log and an exp.
struct CsfCache {
    entries: [(u64, u64, f64); CSF_CACHE_SIZE],
}

impl CsfCache {
    fn new() -> Self {
        Self {
            entries: [(u64::MAX, u64::MAX, 0.0); CSF_CACHE_SIZE],
        }
    }

    fn get(&mut self, csf: &Csf, rho: f64, v_r: f64) -> f64 {
        let (kr, kv) = (rho.to_bits(), v_r.to_bits());
        let slot = ((kr ^ kv.rotate_left(17)).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 58) as usize;
        let e = &mut self.entries[slot % CSF_CACHE_SIZE];
        if e.0 != kr || e.1 != kv {
            *e = (kr, kv, csf.sensitivity(rho, v_r));
        }
        e.2
    }
}

/// Per-thread working memory of the EC map.
struct Scratch {
    ecs: Vec<f32>,
    cache: CsfCache,
}

/// Computes the EC map of a frame. Runs in parallel over bands of cells; the result does
/// not depend on the thread count.
pub fn ec_map(
    buffers: &FrameBuffers,
    viewing: Viewing,
    params: &EcParams,
) -> Result<EcMap, PerceptionError> {
    buffers.check()?;
    params.check(&viewing)?;
    let (w, h) = (buffers.width, buffers.height);
    let mut ec = vec![0.0f32; w * h];
    if w == 0 || h == 0 {
        return Ok(EcMap {
            width: w,
            height: h,
            ec,
        });
    }
    let ppd = viewing.ppd;
    let half_cell = ((params.cell_deg * 0.5 * ppd).round() as usize).max(1);
    let sal = saliency(buffers.importance, w, h, half_cell);
    let highest = buffers.importance.iter().copied().fold(0.0f32, f32::max) as f64;
    let ctx = Ctx {
        b: buffers,
        sal: &sal,
        p: params,
        ppd,
        s_max: params.tracking.s_max(highest),
        // A 1×1 node has rad² = 1/4, so ρ = 2·ppd.
        leaf_beyond_cutoff: 2.0 * ppd > params.max_cpd,
    };
    let cell = ((params.cell_deg * ppd).round() as usize).max(1);
    ec.par_chunks_mut(cell * w).enumerate().for_each_init(
        || Scratch {
            ecs: Vec::new(),
            cache: CsfCache::new(),
        },
        |sc, (band, out)| {
            let y0 = band * cell;
            let ch = cell.min(h - y0);
            let mut x0 = 0;
            while x0 < w {
                let cw = cell.min(w - x0);
                sc.ecs.clear();
                ctx.up(x0, y0, cw, ch, &mut Agg::default(), sc);
                let mut k = 0;
                ctx.down(x0, y0, cw, ch, 0.0, &sc.ecs, &mut k, out, y0);
                x0 += cell;
            }
        },
    );
    Ok(EcMap {
        width: w,
        height: h,
        ec,
    })
}
