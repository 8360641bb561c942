//! Sensitivity away from the point of gaze. A viewer doing a task fixates and follows the
//! task objects (paper §2–3: the eye goes where the task sends it), so a pixel's
//! eccentricity is its angular distance from the nearest task object, and contrast
//! sensitivity falls with it, fastest at high spatial frequencies.
//!
//! ```
//! use attend_perception::eccentricity::{Eccentricity, eccentricity_deg};
//!
//! // A 9×1 strip whose middle pixel is the task object, at 2 pixels per degree.
//! let importance = [1.0, 1.0, 1.0, 1.0, 3.0, 1.0, 1.0, 1.0, 1.0];
//! let e = eccentricity_deg(&importance, 9, 1, 2.0).unwrap();
//! assert_eq!(e[4], 0.0);
//! assert_eq!(e[0], 2.0); // 4 pixels away = 2 degrees
//! // Geisler & Perry: at 2.3° and 1 cycle/degree sensitivity falls by exp(−0.106).
//! let gp = Eccentricity::geisler_perry();
//! assert!((gp.factor(1.0, 2.3) - (-0.106f64).exp()).abs() < 1e-12);
//! ```

/// Geisler & Perry's (1998) α in CT(f, e) = CT₀·exp(α·f·(e + e₂)/e₂): how fast the contrast
/// threshold rises with spatial frequency f (cycles/degree) and eccentricity e, fitted to
/// the detection data of Robson & Graham (1981) and others (Geisler & Perry, "A real-time
/// foveated multiresolution system for low-bandwidth video communication", SPIE 3299).
pub const GEISLER_PERRY_ALPHA: f64 = 0.106;
/// Geisler & Perry's half-resolution eccentricity e₂, degrees (same source).
pub const GEISLER_PERRY_E2_DEG: f64 = 2.3;
/// c of the cortical-magnification fall-off S(ρ, e)/S(ρ, 0) = 1/(1 + c·e·ρ^q) (e in
/// degrees, ρ in cycles/degree): fitted by us to the foveated CSF of FovVideoVDP 1.2
/// (Mantiuk et al. 2021, "FovVideoVDP: a visible difference predictor for wide
/// field-of-view video"), whose ratios it matches within about 15 % for 2–16 cycles/degree,
/// 1–20° and 10–50 cd/m² (BENCHMARKS.md lists the comparison).
pub const MAGNIFICATION_C: f64 = 0.1;
/// q of the cortical-magnification fall-off (see [`MAGNIFICATION_C`]).
pub const MAGNIFICATION_Q: f64 = 0.72;

/// Importance above which an object is a task object, the viewer's point of gaze (SPEC
/// §1: 1 is an ordinary object, 1.5–3 task-relevant).
pub const TASK_IMPORTANCE: f32 = 1.0;

/// How contrast sensitivity falls with eccentricity.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Eccentricity {
    /// No fall-off: every pixel is seen foveally (the paper's model).
    #[default]
    None,
    /// Geisler & Perry (1998): the CSF at eccentricity e is the foveal one times
    /// exp(−α·ρ·e/e₂). Steep at high frequencies: at 8 cycles/degree and 10° it leaves
    /// 2.5 % of the foveal sensitivity where FovVideoVDP's CSF leaves 16–19 %.
    GeislerPerry {
        /// α (default [`GEISLER_PERRY_ALPHA`]).
        alpha: f64,
        /// e₂ in degrees (default [`GEISLER_PERRY_E2_DEG`]).
        e2_deg: f64,
    },
    /// Cortical magnification: the foveal CSF times 1/(1 + c·e·ρ^q), sensitivity falling
    /// with eccentricity, faster at high frequencies, as FovVideoVDP's does.
    Magnification {
        /// c (default [`MAGNIFICATION_C`]).
        c: f64,
        /// q (default [`MAGNIFICATION_Q`]).
        q: f64,
    },
}

impl Eccentricity {
    /// Geisler & Perry with their published constants.
    pub fn geisler_perry() -> Self {
        Self::GeislerPerry {
            alpha: GEISLER_PERRY_ALPHA,
            e2_deg: GEISLER_PERRY_E2_DEG,
        }
    }

    /// The cortical-magnification fall-off with its fitted constants.
    pub fn magnification() -> Self {
        Self::Magnification {
            c: MAGNIFICATION_C,
            q: MAGNIFICATION_Q,
        }
    }

    /// Sensitivity at eccentricity `e_deg` relative to the fovea, at `rho` cycles/degree:
    /// CT(ρ, 0) / CT(ρ, e), in (0, 1].
    pub fn factor(&self, rho: f64, e_deg: f64) -> f64 {
        let e = e_deg.max(0.0);
        match *self {
            Self::None => 1.0,
            Self::GeislerPerry { alpha, e2_deg } => (-alpha * rho * e / e2_deg).exp(),
            Self::Magnification { c, q } => 1.0 / (1.0 + c * e * rho.max(0.0).powf(q)),
        }
    }
}

/// Where the viewer looks from each pixel: the nearest pixel of a task object
/// (importance above [`TASK_IMPORTANCE`]) and how far it is.
#[derive(Clone, Debug, PartialEq)]
pub struct Fixation {
    /// Per pixel, the angle in degrees to the nearest task-object pixel (0 on task
    /// objects).
    pub eccentricity_deg: Vec<f32>,
    /// Per pixel, the index of that task-object pixel.
    pub nearest: Vec<u32>,
}

impl Fixation {
    /// The fixation map of a task map at `ppd` pixels per degree; `None` when no task
    /// object is in view (nothing tells where the viewer looks).
    pub fn new(importance: &[f32], width: usize, height: usize, ppd: f64) -> Option<Self> {
        let seeds: Vec<bool> = importance.iter().map(|&s| s > TASK_IMPORTANCE).collect();
        if !seeds.iter().any(|&s| s) {
            return None;
        }
        Some(Self::from_seeds(&seeds, width, height, ppd))
    }

    /// The fixation map of a viewer known to look at `points` (pixels from the top
    /// left, e.g. recorded gaze); `None` when none of them falls in the frame.
    pub fn at_points(points: &[[f32; 2]], width: usize, height: usize, ppd: f64) -> Option<Self> {
        let mut seeds = vec![false; width * height];
        let mut any = false;
        for &[x, y] in points {
            if x >= 0.0 && y >= 0.0 && (x as usize) < width && (y as usize) < height {
                seeds[y as usize * width + x as usize] = true;
                any = true;
            }
        }
        any.then(|| Self::from_seeds(&seeds, width, height, ppd))
    }

    /// Where the viewer looks: at `points` where they are given and one falls in the
    /// frame, else at the nearest task object of `importance`.
    pub fn of_viewer(
        points: Option<&[[f32; 2]]>,
        importance: &[f32],
        width: usize,
        height: usize,
        ppd: f64,
    ) -> Option<Self> {
        points
            .and_then(|p| Self::at_points(p, width, height, ppd))
            .or_else(|| Self::new(importance, width, height, ppd))
    }

    fn from_seeds(seeds: &[bool], width: usize, height: usize, ppd: f64) -> Self {
        let (d2, nearest) = nearest_seed(seeds, width, height);
        Self {
            eccentricity_deg: d2.iter().map(|&d| (d.sqrt() / ppd) as f32).collect(),
            nearest,
        }
    }
}

/// Per pixel, the angle in degrees from the nearest pixel of a task object at `ppd`
/// pixels per degree (see [`Fixation`]).
pub fn eccentricity_deg(
    importance: &[f32],
    width: usize,
    height: usize,
    ppd: f64,
) -> Option<Vec<f32>> {
    Fixation::new(importance, width, height, ppd).map(|f| f.eccentricity_deg)
}

/// Exact squared Euclidean distance, in pixels², from every pixel to the nearest `true`
/// pixel (∞ without any); see [`nearest_seed`].
pub fn squared_distance(seeds: &[bool], width: usize, height: usize) -> Vec<f64> {
    nearest_seed(seeds, width, height).0
}

/// Per pixel, the squared Euclidean distance to the nearest `true` pixel and that pixel's
/// index (∞ and `u32::MAX` without any), exactly: the lower envelope of parabolas along
/// columns, then along rows (Felzenszwalb & Huttenlocher 2012, "Distance transforms of
/// sampled functions"). Ties go to the nearest seed found first along columns, then rows.
pub fn nearest_seed(seeds: &[bool], width: usize, height: usize) -> (Vec<f64>, Vec<u32>) {
    use rayon::prelude::*;
    let n = width * height;
    let mut d: Vec<f64> = seeds
        .iter()
        .map(|&s| if s { 0.0 } else { f64::INFINITY })
        .collect();
    let mut nearest = vec![u32::MAX; n];
    if width == 0 || height == 0 {
        return (d, nearest);
    }
    // Columns: transpose, transform the rows of the transpose (keeping the row of the
    // chosen seed), transpose back.
    let mut t = vec![0.0; n];
    for (i, &v) in d.iter().enumerate() {
        t[(i % width) * height + i / width] = v;
    }
    let mut rows = vec![0u32; n];
    t.par_chunks_mut(height)
        .zip(rows.par_chunks_mut(height))
        .for_each_init(Envelope::default, |e, (col, arg)| e.transform(col, arg));
    let mut seed_row = vec![0u32; n];
    for j in 0..n {
        let (x, y) = (j / height, j % height);
        d[y * width + x] = t[j];
        seed_row[y * width + x] = rows[j];
    }
    // Rows: the chosen column's seed row gives the seed.
    let mut cols = vec![0u32; n];
    d.par_chunks_mut(width)
        .zip(cols.par_chunks_mut(width))
        .for_each_init(Envelope::default, |e, (row, arg)| e.transform(row, arg));
    nearest
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, out)| {
            for (x, o) in out.iter_mut().enumerate() {
                let i = y * width + x;
                if d[i].is_finite() {
                    let c = cols[i] as usize;
                    *o = seed_row[y * width + c] * width as u32 + c as u32;
                }
            }
        });
    (d, nearest)
}

/// Working memory of the 1-D transform.
#[derive(Default)]
struct Envelope {
    /// Positions of the parabolas of the lower envelope.
    v: Vec<usize>,
    /// Where each parabola of the envelope starts to be the lowest.
    z: Vec<f64>,
    /// The input.
    f: Vec<f64>,
}

impl Envelope {
    /// Replaces `row` (f) by d(q) = min_p (q − p)² + f(p), and sets `arg[q]` to that p.
    fn transform(&mut self, row: &mut [f64], arg: &mut [u32]) {
        self.f.clear();
        self.f.extend_from_slice(row);
        self.v.clear();
        self.z.clear();
        let f = &self.f;
        // The envelope holds the finite parabolas only; none: the row stays ∞.
        for q in 0..f.len() {
            if !f[q].is_finite() {
                continue;
            }
            loop {
                let Some(&p) = self.v.last() else {
                    self.v.push(q);
                    self.z.push(f64::NEG_INFINITY);
                    break;
                };
                let s =
                    ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
                if s <= *self.z.last().expect("z and v have one entry each") {
                    self.v.pop();
                    self.z.pop();
                } else {
                    self.v.push(q);
                    self.z.push(s);
                    break;
                }
            }
        }
        if self.v.is_empty() {
            return;
        }
        let mut k = 0;
        for (q, (out, a)) in row.iter_mut().zip(arg).enumerate() {
            while k + 1 < self.v.len() && self.z[k + 1] < q as f64 {
                k += 1;
            }
            let p = self.v[k];
            let dq = q as f64 - p as f64;
            *out = dq * dq + f[p];
            *a = p as u32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute(seeds: &[bool], w: usize, h: usize) -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                (0..w * h)
                    .filter(|&j| seeds[j])
                    .map(|j| {
                        let (a, b) = ((j % w) as f64, (j / w) as f64);
                        (a - x) * (a - x) + (b - y) * (b - y)
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    proptest! {
        /// The transform equals the brute-force nearest seed, on any image, and the seed
        /// it names is a seed at that distance.
        #[test]
        fn distance_transform_is_exact(
            w in 1usize..24, h in 1usize..24, bits in proptest::collection::vec(0u8..20, 576)
        ) {
            let seeds: Vec<bool> = (0..w * h).map(|i| bits[i] == 0).collect();
            let (d2, nearest) = nearest_seed(&seeds, w, h);
            prop_assert_eq!(&d2, &brute(&seeds, w, h));
            for (i, (&d, &s)) in d2.iter().zip(&nearest).enumerate() {
                if d.is_finite() {
                    let s = s as usize;
                    prop_assert!(seeds[s]);
                    let (dx, dy) = ((s % w) as f64 - (i % w) as f64, (s / w) as f64 - (i / w) as f64);
                    prop_assert_eq!(dx * dx + dy * dy, d);
                } else {
                    prop_assert_eq!(s, u32::MAX);
                }
            }
        }
    }

    #[test]
    fn no_task_object_no_eccentricity() {
        assert_eq!(eccentricity_deg(&[1.0; 6], 3, 2, 10.0), None);
        assert_eq!(squared_distance(&[false; 4], 2, 2), vec![f64::INFINITY; 4]);
    }

    /// The cortical-magnification fall-off by hand: at 8 cycles/degree and 10°,
    /// 1/(1 + 0.1·10·8^0.72) = 1/(1 + 4.4691) = 0.182845 (FovVideoVDP 1.2's CSF gives
    /// 0.158 at 10 cd/m² and 0.191 at 50 cd/m² there).
    #[test]
    fn magnification_by_hand() {
        let m = Eccentricity::magnification();
        assert!(
            (m.factor(8.0, 10.0) - 0.182_845).abs() < 1e-5,
            "{}",
            m.factor(8.0, 10.0)
        );
        assert_eq!(m.factor(8.0, 0.0), 1.0);
    }

    /// Geisler & Perry's threshold ratio by hand: at 10 cycles/degree and 4.6° (twice e₂),
    /// CT(f, 0)/CT(f, e) = exp(−0.106·10·2) = exp(−2.12) = 0.120032.
    #[test]
    fn geisler_perry_by_hand() {
        let gp = Eccentricity::geisler_perry();
        assert!((gp.factor(10.0, 4.6) - 0.120_032).abs() < 1e-6);
        assert_eq!(gp.factor(10.0, 0.0), 1.0);
        assert_eq!(Eccentricity::None.factor(10.0, 4.6), 1.0);
    }
}
