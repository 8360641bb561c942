//! `attend render --importance`: a gaze trace or a folder of maps moves the samples, and
//! every bad input is an error naming the file, the line or the size.

use std::path::Path;

use crate::common::{Temp, attend_env, temp_in};

const SIZE: &str = "80x60";
const W: usize = 80;

fn temp(tag: &str) -> Temp {
    temp_in("importance", tag)
}

/// The `spp` layer of a frame's maps.
fn spp(maps: &Path) -> Vec<f32> {
    let image = exr::prelude::read_all_flat_layers_from_file(maps).unwrap();
    let layer = image
        .layer_data
        .iter()
        .find(|l| {
            l.attributes
                .layer_name
                .as_ref()
                .map(|n| n.to_string())
                .as_deref()
                == Some("spp")
        })
        .expect("an spp layer");
    layer.channel_data.list[0]
        .sample_data
        .values_as_f32()
        .collect()
}

/// Writes a one-channel (`Y`) OpenEXR map.
fn write_map(path: &Path, [w, h]: [usize; 2], values: Vec<f32>) {
    use exr::prelude::*;
    let mut channels = SmallVec::new();
    channels.push(AnyChannel::new("Y", FlatSamples::F32(values)));
    Image::from_channels((w, h), AnyChannels::sort(channels))
        .write()
        .to_file(path)
        .unwrap();
}

fn render(out: &Path, extra: &[&str]) -> (bool, String, String) {
    let out = out.to_str().unwrap();
    let mut args = vec![
        "render",
        "builtin:demo",
        "--frames",
        "0..1",
        "--spp",
        "6",
        "--size",
        SIZE,
        "--maps",
        "--out",
        out,
    ];
    args.extend_from_slice(extra);
    attend_env(&args, &[])
}

fn mean_where(values: &[f32], inside: impl Fn(usize, usize) -> bool) -> f64 {
    let (mut s, mut n) = (0.0, 0.0);
    for (i, &v) in values.iter().enumerate() {
        if inside(i % W, i / W) {
            s += v as f64;
            n += 1.0;
        }
    }
    s / n
}

#[test]
fn a_gaze_trace_draws_the_samples_to_where_the_eye_looked() {
    let t = temp("gaze");
    let gaze = t.join("gaze.csv");
    // The eye rests near the top-left corner for the whole first frame.
    std::fs::write(&gaze, "time,x,y\n0.0,12,10\n0.02,13,11\n").unwrap();
    let (ok, _, err) = render(&t.join("plain"), &[]);
    assert!(ok, "{err}");
    let (ok, _, err) = render(
        &t.join("gaze"),
        &[
            "--importance",
            gaze.to_str().unwrap(),
            "--importance-combine",
            "replace",
        ],
    );
    assert!(ok, "{err}");
    let near = |x: usize, y: usize| (x as f64 - 12.5).hypot(y as f64 - 10.5) < 6.0;
    let plain = spp(&t.join("plain/maps/frame_0000.exr"));
    let looked = spp(&t.join("gaze/maps/frame_0000.exr"));
    let (before, after) = (mean_where(&plain, near), mean_where(&looked, near));
    assert!(
        after > 1.5 * before,
        "{before:.2} spp near the gaze without it, {after:.2} with"
    );
    let sum = |v: &[f32]| v.iter().map(|&c| c as f64).sum::<f64>();
    assert_eq!(sum(&plain), sum(&looked), "the same budget");
}

#[test]
fn a_folder_of_maps_marks_what_it_says() {
    let t = temp("maps");
    let dir = t.join("importance");
    std::fs::create_dir_all(&dir).unwrap();
    // Right half important, left half not: one channel named Y.
    let values = (0..W * 60)
        .map(|i| if i % W >= W / 2 { 4.0 } else { 0.25 })
        .collect();
    write_map(&dir.join("frame_0000.exr"), [W, 60], values);
    let (ok, _, err) = render(&t.join("out"), &["--importance", dir.to_str().unwrap()]);
    assert!(ok, "{err}");
    let s = spp(&t.join("out/maps/frame_0000.exr"));
    let (right, left) = (
        mean_where(&s, |x, _| x >= W / 2),
        mean_where(&s, |x, _| x < W / 2),
    );
    assert!(right > 1.3 * left, "{right:.2} spp marked, {left:.2} not");
}

#[test]
fn bad_importance_inputs_are_named_errors() {
    let t = temp("bad");
    let out = t.join("out");
    let cases: Vec<(String, &str)> = {
        let csv = t.join("gaze.csv");
        std::fs::write(&csv, "0,1,2\n0.1;5;6\n").unwrap();
        let empty = t.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let small = t.join("small");
        std::fs::create_dir_all(&small).unwrap();
        write_map(&small.join("frame_0000.exr"), [10, 10], vec![1.0; 100]);
        vec![
            (
                csv.display().to_string(),
                "gaze.csv:2: expected three numbers time,x,y (seconds, pixels), found \"0.1;5;6\"",
            ),
            (empty.display().to_string(), "frame_0000.exr"),
            (
                small.display().to_string(),
                "a 10×10 importance map for a 80×60 shot",
            ),
            (
                t.join("gaze.txt").display().to_string(),
                "expected a folder of frame_NNNN.exr importance maps or a .csv gaze trace",
            ),
        ]
    };
    for (path, expected) in &cases {
        let (ok, _, err) = render(&out, &["--importance", path]);
        assert!(!ok, "{path} was accepted");
        assert!(err.contains(expected), "{path}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (ok, _, err) = render(&out, &["--importance-combine", "replace"]);
    assert!(!ok && err.contains("--importance"), "{err}");
}
