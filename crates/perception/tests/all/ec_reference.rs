//! The optimised EC map against a plain recursive reading of SPEC §5, on random frames.

use attend_perception::{
    Accuracy, Csf, EcParams, FrameBuffers, Neighbourhood, Tracking, Viewing, ec_map,
};
use proptest::prelude::*;

/// SPEC §5 read literally: recursive quadtree per cell, f64 pooling, max over nodes.
fn reference(b: &FrameBuffers, v: Viewing, p: &EcParams) -> Vec<f32> {
    let (w, h) = (b.width, b.height);
    let ppd = v.ppd;
    let d = ((p.cell_deg * 0.5 * ppd).round() as usize).max(1);
    let imp = |x: usize, y: usize| b.importance[y * w + x];
    let sal: Vec<f32> = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if imp(x, y) <= 0.0 {
                return 0.0;
            }
            let mut s = imp(x, y);
            if x >= d {
                s = s.max(imp(x - d, y));
            }
            if x + d < w {
                s = s.max(imp(x + d, y));
            }
            if y >= d {
                s = s.max(imp(x, y - d));
            }
            if y + d < h {
                s = s.max(imp(x, y + d));
            }
            s
        })
        .collect();
    let s_max = Tracking::default().s_max(b.importance.iter().copied().fold(0.0, f32::max) as f64);
    let mut out = vec![0.0f32; w * h];
    let cell = ((p.cell_deg * ppd).round() as usize).max(1);
    /// What every node of the frame reads.
    struct Frame<'a> {
        b: &'a FrameBuffers<'a>,
        sal: &'a [f32],
        p: &'a EcParams,
        ppd: f64,
        s_max: f64,
    }
    /// The node (x, y, width, height), below ancestors whose largest EC is `above`.
    fn node(f: &Frame, (x, y, nw, nh): (usize, usize, usize, usize), above: f64, out: &mut [f32]) {
        let Frame {
            b,
            sal,
            p,
            ppd,
            s_max,
        } = *f;
        let (mut s, mut s2, mut n, mut es, mut en, mut m, mut smax, mut px) = (
            [0.0f64; 3],
            [0.0f64; 3],
            0.0f64,
            0.0f64,
            0u32,
            [0.0f64; 2],
            0.0f32,
            0.0f64,
        );
        for yy in y..y + nh {
            for xx in x..x + nw {
                let i = yy * b.width + xx;
                px += 1.0;
                m[0] += b.motion[i][0] as f64;
                m[1] += b.motion[i][1] as f64;
                smax = smax.max(sal[i]);
                let e = match b.accuracy[i] {
                    Accuracy::Exact => continue,
                    Accuracy::Estimated(e) => e as f64,
                    Accuracy::Unknown => 1.0,
                };
                for c in 0..3 {
                    s[c] += b.sum[i][c] as f64;
                    s2[c] += b.sum_sq[i][c] as f64;
                }
                n += b.count[i] as f64;
                es += e;
                en += 1;
            }
        }
        let mut ec = 0.0;
        let rad2 = ((nw * nw + nh * nh) as f64) / 8.0;
        let rho = ppd / rad2.sqrt();
        let speed = ((m[0] / px).powi(2) + (m[1] / px).powi(2)).sqrt();
        let blurred = p.shutter > 0.0 && (p.shutter * speed).powi(2) >= 4.0 * rad2;
        if smax > 0.0 && en > 0 && rho <= p.max_cpd && !blurred {
            let e = if n >= p.min_pooled_samples as f64 {
                let mut var: f64 = 0.0;
                let mut lum = 0.0;
                let wts = [0.2126, 0.7152, 0.0722];
                for c in 0..3 {
                    let mean = s[c] / n;
                    var = var.max((s2[c] - s[c] * mean) / (n - 1.0));
                    lum += wts[c] * mean;
                }
                if lum < 1e-14 {
                    1.0
                } else {
                    (var.max(0.0) / n).sqrt() / lum
                }
            } else {
                es / en as f64
            };
            if e > 0.0 {
                let v_i = speed * p.fps / ppd;
                let v_r = Tracking::default()
                    .retinal_velocity(v_i, smax as f64, s_max)
                    .max(1e-6);
                let csf = Csf::default().sensitivity(rho, v_r);
                ec = smax as f64 * (e * csf / p.nd - 1.0).max(0.0);
            }
        }
        let here = above.max(ec as f32 as f64);
        if nw == 1 && nh == 1 {
            let i = y * b.width + x;
            out[i] = if b.importance[i] <= 0.0 || here < p.ec_floor {
                0.0
            } else {
                here as f32
            };
            return;
        }
        let (w0, h0) = (nw.div_ceil(2), nh.div_ceil(2));
        for (cx, cw) in [(x, w0), (x + w0, nw - w0)] {
            for (cy, ch) in [(y, h0), (y + h0, nh - h0)] {
                if cw > 0 && ch > 0 {
                    node(f, (cx, cy, cw, ch), here, out);
                }
            }
        }
    }
    let frame = Frame {
        b,
        sal: &sal,
        p,
        ppd,
        s_max,
    };
    for y0 in (0..h).step_by(cell) {
        for x0 in (0..w).step_by(cell) {
            let rect = (x0, y0, cell.min(w - x0), cell.min(h - y0));
            node(&frame, rect, 0.0, &mut out);
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, .. ProptestConfig::default() })]

    #[test]
    fn optimised_map_matches_reference(
        w in 1usize..70, h in 1usize..50, ppd in 3.0f64..40.0, shutter in 0.0f64..1.0,
        seed in any::<u64>(),
    ) {
        let n = w * h;
        let mut st = seed | 1;
        let mut rnd = move || {
            st ^= st << 13;
            st ^= st >> 7;
            st ^= st << 17;
            (st >> 11) as f32 / (1u64 << 53) as f32
        };
        let mut sum = vec![[0.0f32; 3]; n];
        let mut sum_sq = vec![[0.0f32; 3]; n];
        let mut count = vec![0u32; n];
        let mut accuracy = vec![Accuracy::Unknown; n];
        let mut motion = vec![[0.0f32; 2]; n];
        let mut importance = vec![1.0f32; n];
        for i in 0..n {
            let k = (rnd() * 4.0) as u32;
            for _ in 0..k {
                let v = rnd();
                for c in 0..3 {
                    let vc = v * (0.5 + 0.5 * c as f32);
                    sum[i][c] += vc;
                    sum_sq[i][c] += vc * vc;
                }
            }
            count[i] = k;
            accuracy[i] = match (rnd() * 10.0) as u32 {
                0 => Accuracy::Exact,
                1 => Accuracy::Unknown,
                _ => Accuracy::Estimated(rnd() * 0.5),
            };
            motion[i] = [(rnd() - 0.5) * 20.0, (rnd() - 0.5) * 4.0];
            importance[i] = [0.0, 1.0, 1.0, 2.0, 3.0][(rnd() * 5.0) as usize % 5];
        }
        let b = FrameBuffers {
            width: w, height: h, sum: &sum, sum_sq: &sum_sq, count: &count,
            accuracy: &accuracy, motion: &motion, importance: &importance,
        };
        // SPEC §5's 4-neighbour saliency (the disc is checked on its own in ec_map.rs).
        let p = EcParams { shutter, saliency: Neighbourhood::Cross, ..EcParams::default() };
        let v = Viewing::from_ppd(ppd);
        let fast = ec_map(&b, v, &p).unwrap();
        let slow = reference(&b, v, &p);
        for (i, (a, r)) in fast.ec.iter().zip(&slow).enumerate() {
            // Base-level pooling runs in f32: allow a relative difference of 1e-4.
            prop_assert!((a - r).abs() <= 1e-4 * r.abs().max(1.0), "pixel {i}: {a} vs {r}");
        }
    }
}
