//! A test image (or frame sequence) against its reference, region by region.

use serde::Serialize;

use crate::display::Display;
use crate::error::{EvalError, Result};
use crate::image::Image;
use crate::metrics::{
    FOVEATED_BETA, Jod, channel_means, flip_hdr, flip_ldr, foveated_sums, pooled, relmse,
};
use crate::regions::{Region, Regions};

/// The scores of one region.
#[derive(Clone, Debug, Serialize)]
pub struct RegionScores {
    /// Which region.
    pub region: Region,
    /// Its pixels (per frame, summed over a sequence's frames).
    pub pixels: usize,
    /// relMSE of the linear values.
    pub relmse: f64,
    /// Mean LDR-FLIP of what the display shows.
    pub flip_ldr: f64,
    /// Mean HDR-FLIP of the linear values.
    pub flip_hdr: f64,
    /// ColorVideoVDP of the test with only this region's pixels taken from it (the rest
    /// from the reference): what a viewer would judge if only this region differed.
    /// `None` for an empty region.
    pub jod: Option<f32>,
    /// Mean absolute frame-to-frame change of the displayed (sRGB) values, test and
    /// reference (sequences only): flicker the test adds shows as a larger first value.
    pub frame_change: Option<[f64; 2]>,
}

/// How a test compares with its reference.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// Whole frame, task region and the rest (the last two only with regions).
    pub regions: Vec<RegionScores>,
    /// LDR-FLIP pooled for a viewer fixating the nearest task object
    /// ([`crate::metrics::foveated`]); `None` without task objects.
    pub foveated_flip_ldr: Option<f64>,
    /// Test's channel means over the reference's (R, G, B).
    pub means_ratio: [f64; 3],
    /// Frames compared.
    pub frames: usize,
    /// LDR-FLIP per pixel (of the last frame).
    #[serde(skip)]
    pub flip_ldr_map: Vec<f32>,
    /// ColorVideoVDP's per-pixel map (of the last frame), `1 − JOD/10`.
    #[serde(skip)]
    pub jod_map: Vec<f32>,
}

impl Comparison {
    /// The scores of `region`, if reported.
    pub fn region(&self, region: Region) -> Option<&RegionScores> {
        self.regions.iter().find(|r| r.region == region)
    }
}

/// `test` where `mask` is set, `reference` elsewhere.
fn splice(test: &Image, reference: &Image, mask: &[bool]) -> Image {
    Image {
        width: reference.width,
        height: reference.height,
        pixels: test
            .pixels
            .iter()
            .zip(&reference.pixels)
            .zip(mask)
            .map(|((t, r), &m)| if m { *t } else { *r })
            .collect(),
    }
}

fn frame_change(frames: &[Image], mask: &[Vec<bool>]) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (t, pair) in frames.windows(2).enumerate() {
        let (a, b) = (pair[0].to_srgb(), pair[1].to_srgb());
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            if mask[t + 1][i] {
                sum += x
                    .iter()
                    .zip(y)
                    .map(|(u, v)| (u - v).abs() as f64)
                    .sum::<f64>();
                n += 3;
            }
        }
    }
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// Compares one image with its reference; `regions` adds the task region and the rest.
pub fn compare(
    test: &Image,
    reference: &Image,
    regions: Option<&Regions>,
    display: &Display,
) -> Result<Comparison> {
    compare_sequence(
        std::slice::from_ref(test),
        std::slice::from_ref(reference),
        regions.map(std::slice::from_ref),
        display,
        0.0,
    )
}

/// Compares a frame sequence shown at `fps` with its reference: relMSE and FLIP pooled
/// over every frame's pixels, ColorVideoVDP over the sequence as a video, and the
/// frame-to-frame change of each. `regions` holds one entry per frame (or one for all).
pub fn compare_sequence(
    tests: &[Image],
    references: &[Image],
    regions: Option<&[Regions]>,
    display: &Display,
    fps: f32,
) -> Result<Comparison> {
    display.check()?;
    let first = references
        .first()
        .ok_or_else(|| EvalError::Cvvdp("no frames to compare".into()))?;
    if tests.len() != references.len() {
        return Err(EvalError::Cvvdp(format!(
            "{} test frames against {} reference frames",
            tests.len(),
            references.len()
        )));
    }
    let (w, h) = (first.width, first.height);
    for (t, r) in tests.iter().zip(references) {
        first.check_size("a reference frame", r.width, r.height)?;
        first.check_size("a test frame", t.width, t.height)?;
    }
    let region_of = |f: usize| -> Option<&Regions> {
        regions.map(|rs| if rs.len() == 1 { &rs[0] } else { &rs[f] })
    };
    if let Some(rs) = regions {
        if rs.len() != 1 && rs.len() != tests.len() {
            return Err(EvalError::Cvvdp(format!(
                "{} task masks for {} frames",
                rs.len(),
                tests.len()
            )));
        }
        for r in rs {
            first.check_size("the task mask", r.size().0, r.size().1)?;
        }
    }
    let jod = Jod::new(display, w, h, true)?;
    let (mut ldr_maps, mut hdr_maps) = (Vec::new(), Vec::new());
    for (t, r) in tests.iter().zip(references) {
        ldr_maps.push(flip_ldr(t, r, display)?);
        hdr_maps.push(flip_hdr(t, r, display)?);
    }
    let listed: &[Region] = if regions.is_some() {
        &Region::ALL
    } else {
        &[Region::Whole]
    };
    let mut out = Vec::new();
    let mut jod_map = Vec::new();
    for &region in listed {
        let masks: Vec<Vec<bool>> = (0..tests.len())
            .map(|f| match region_of(f) {
                Some(r) => r.mask(region),
                None => vec![true; w * h],
            })
            .collect();
        let pixels: usize = masks.iter().map(|m| m.iter().filter(|&&b| b).count()).sum();
        let (mut se, mut ldr, mut hdr) = (0.0, 0.0, 0.0);
        for f in 0..tests.len() {
            let k = masks[f].iter().filter(|&&b| b).count() as f64;
            se += k * relmse(&tests[f].pixels, &references[f].pixels, Some(&masks[f]));
            ldr += k * pooled(&ldr_maps[f], Some(&masks[f]), None);
            hdr += k * pooled(&hdr_maps[f], Some(&masks[f]), None);
        }
        let norm = (pixels as f64).max(1.0);
        let score = if pixels == 0 {
            None
        } else {
            let spliced: Vec<Image> = (0..tests.len())
                .map(|f| splice(&tests[f], &references[f], &masks[f]))
                .collect();
            let s = jod.sequence(&spliced, references, fps)?;
            if region == Region::Whole {
                jod_map = s.map.unwrap_or_default();
            }
            Some(s.jod)
        };
        let frame_change = (tests.len() > 1).then(|| {
            [
                frame_change(tests, &masks),
                frame_change(references, &masks),
            ]
        });
        out.push(RegionScores {
            region,
            pixels,
            relmse: se / norm,
            flip_ldr: ldr / norm,
            flip_hdr: hdr / norm,
            jod: score,
            frame_change,
        });
    }
    let foveated_flip_ldr = regions.and_then(|_| {
        let (mut sum, mut total) = (0.0f64, 0.0f64);
        let mut any = false;
        for (f, map) in ldr_maps.iter().enumerate() {
            let r = region_of(f).expect("regions are given");
            if r.count(Region::Task) == 0 {
                continue;
            }
            any = true;
            let (s, t) = foveated_sums(map, &r.foveated_weights());
            sum += s;
            total += t;
        }
        (any && total > 0.0).then(|| (sum / total).powf(1.0 / FOVEATED_BETA))
    });
    let means = |imgs: &[Image]| -> [f64; 3] {
        let all: Vec<[f32; 3]> = imgs.iter().flat_map(|i| i.pixels.iter().copied()).collect();
        channel_means(&all)
    };
    let (mt, mr) = (means(tests), means(references));
    Ok(Comparison {
        regions: out,
        foveated_flip_ldr,
        means_ratio: std::array::from_fn(|c| if mr[c] > 0.0 { mt[c] / mr[c] } else { 1.0 }),
        frames: tests.len(),
        flip_ldr_map: ldr_maps.pop().unwrap_or_default(),
        jod_map,
    })
}
