//! The judges against their reference implementations, on procedural images both sides
//! build bit for bit (integer-hash noise, f64 arithmetic rounded to f32): the expected
//! numbers are printed by `tools/eval_pins.py` with NVIDIA's `flip-evaluator` 1.7,
//! `cvvdp` 0.5.7 and `pyfvvdp` 1.2.2 (foveated, fixating the task square's centre).

use attend_eval::metrics::{Jod, flip_hdr, flip_ldr, foveated, pooled};
use attend_eval::{Display, Image, Regions};

const W: usize = 256;
const H: usize = 128;
const PPD: f64 = 20.0;
const FIXATION: (f64, f64) = (128.0, 64.0);
const PERIPHERY: (f64, f64) = (224.0, 64.0);

fn noise(x: usize, y: usize, k: u32) -> f64 {
    let mut h = (x as u32).wrapping_mul(0x8DA6_B343)
        ^ (y as u32).wrapping_mul(0xD816_3841)
        ^ k.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7FEB_352D);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846C_A68B);
    h ^= h >> 16;
    (h >> 8) as f64 / (1u32 << 24) as f64 - 0.5
}

fn reference() -> Vec<[f64; 3]> {
    (0..W * H)
        .map(|i| {
            let (x, y) = ((i % W) as f64, (i / W) as f64);
            if (100..103).contains(&(i % W)) && (8..11).contains(&(i / W)) {
                return [4.0; 3];
            }
            let checker = ((x / 8.0).floor() + (y / 8.0).floor()) % 2.0;
            [
                0.02 + 0.5 * x / W as f64 + 0.3 * checker,
                0.1 + 0.4 * y / H as f64,
                0.05 + 0.3 * ((x + y) % 32.0) / 32.0,
            ]
        })
        .collect()
}

fn image(px: Vec<[f64; 3]>) -> Image {
    Image::new(
        W,
        H,
        px.iter().map(|p| p.map(|v| v.max(0.0) as f32)).collect(),
    )
    .unwrap()
}

/// Noise of amplitude `a` (channels scaled 1, 0.9, 1.1) where `inside` holds.
fn noisy(r: &[[f64; 3]], a: f64, inside: impl Fn(f64, f64) -> bool) -> Image {
    image(
        r.iter()
            .enumerate()
            .map(|(i, p)| {
                let (x, y) = (i % W, i / W);
                let n = if inside(x as f64, y as f64) {
                    a * noise(x, y, 1)
                } else {
                    0.0
                };
                [p[0] + n, p[1] + 0.9 * n, p[2] + 1.1 * n]
            })
            .collect(),
    )
}

fn disc(c: (f64, f64)) -> impl Fn(f64, f64) -> bool {
    move |x, y| (x - c.0).powi(2) + (y - c.1).powi(2) <= 144.0
}

/// Name, test image, LDR-FLIP mean, HDR-FLIP mean, cvvdp JOD, FovVideoVDP JOD.
type Case = (&'static str, Image, f64, f64, f32, f32);

fn cases() -> (Image, Vec<Case>) {
    let r = reference();
    let cases = vec![
        (
            "fovea_strong",
            noisy(&r, 0.2, disc(FIXATION)),
            0.003315,
            0.004132,
            9.62620,
            9.5623,
        ),
        (
            "fovea_weak",
            noisy(&r, 0.07, disc(FIXATION)),
            0.001523,
            0.001910,
            9.90998,
            9.8930,
        ),
        (
            "periphery_strong",
            noisy(&r, 0.2, disc(PERIPHERY)),
            0.003136,
            0.003979,
            9.64707,
            9.8209,
        ),
        (
            "periphery_weak",
            noisy(&r, 0.07, disc(PERIPHERY)),
            0.001424,
            0.001774,
            9.92226,
            9.9623,
        ),
        (
            "everywhere_weak",
            noisy(&r, 0.03, |_, _| true),
            0.057655,
            0.079452,
            9.86712,
            9.8805,
        ),
        (
            "brighter",
            image(r.iter().map(|p| p.map(|v| v * 1.05)).collect()),
            0.100472,
            0.092185,
            9.99989,
            9.9888,
        ),
    ];
    (image(r), cases)
}

#[test]
fn flip_matches_nvidia_flip_evaluator() {
    let (reference, cases) = cases();
    let display = Display::office(PPD);
    for (name, test, ldr, hdr, _, _) in &cases {
        let got_ldr = pooled(&flip_ldr(test, &reference, &display).unwrap(), None, None);
        let got_hdr = pooled(&flip_hdr(test, &reference, &display).unwrap(), None, None);
        println!(
            "{name}: LDR-FLIP {got_ldr:.6} (flip-evaluator {ldr}), HDR-FLIP {got_hdr:.6} ({hdr})"
        );
        assert!(
            (got_ldr - ldr).abs() < 2e-6,
            "{name}: LDR-FLIP {got_ldr} against {ldr}"
        );
        assert!(
            (got_hdr - hdr).abs() < 2e-6,
            "{name}: HDR-FLIP {got_hdr} against {hdr}"
        );
    }
}

#[test]
fn cvvdp_matches_the_pytorch_reference() {
    let (reference, cases) = cases();
    let jod = Jod::new(&Display::office(PPD), W, H, false).unwrap();
    for (name, test, _, _, want, _) in &cases {
        let got = jod.image(test, &reference).unwrap().jod;
        println!("{name}: {got:.5} JOD (cvvdp {want})");
        assert!(
            (got - want).abs() < 1e-3,
            "{name}: {got} JOD against {want}"
        );
    }
}

/// The foveated pooling ranks the noise cases as FovVideoVDP's foveated mode does
/// (strong and weak noise in a 12-px disc at the fixation and 4.8° away, weak noise
/// everywhere: FovVideoVDP orders them fovea-strong, periphery-strong, everywhere-weak,
/// fovea-weak, periphery-weak, the middle three within 0.07 JOD). A
/// global 5 % brightening is left out: FLIP sees it (0.10) where JOD models it as
/// invisible (9.99) — a difference between the metrics, not between poolings.
#[test]
fn foveated_pooling_ranks_noise_as_fovvdp_does() {
    let (reference, cases) = cases();
    let display = Display::office(PPD);
    let task: Vec<bool> = (0..W * H)
        .map(|i| (120..136).contains(&(i % W)) && (56..72).contains(&(i / W)))
        .collect();
    let regions = Regions::new(&task, W, H, PPD).unwrap();
    let weights = regions.foveated_weights();
    let mut ours = Vec::new();
    for (name, test, _, _, _, fov) in cases.iter().filter(|c| c.0 != "brighter") {
        let map = flip_ldr(test, &reference, &display).unwrap();
        let f = foveated(&map, &weights);
        println!("{name}: foveated FLIP {f:.6}, FovVideoVDP {fov} JOD");
        ours.push((*name, f, *fov));
    }
    for a in &ours {
        for b in &ours {
            if a.2 < b.2 {
                assert!(
                    a.1 > b.1,
                    "{} is worse than {} for FovVideoVDP, not for us",
                    a.0,
                    b.0
                );
            }
        }
    }
}

/// [`attend_eval::JUDGES`] names the versions the workspace builds with.
#[test]
fn judges_name_the_locked_versions() {
    let lock = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.lock"))
        .expect("the workspace's Cargo.lock");
    for (name, claimed) in [("flip-rs", "0.1.2"), ("colorvideovdp", "0.1.1")] {
        let entry = format!("name = \"{name}\"\nversion = \"{claimed}\"");
        assert!(lock.contains(&entry), "Cargo.lock has no {name} {claimed}");
        assert!(attend_eval::JUDGES.contains(&format!("{name} {claimed}")));
    }
}
