//! The `attend` binary end to end: info, preview, demo, and clear errors for bad input.

use std::path::PathBuf;
use std::process::Command;

use crate::common::{Temp, attend_env};

fn attend(args: &[&str]) -> (bool, String, String) {
    attend_env(args, &[])
}

fn temp(tag: &str) -> Temp {
    crate::common::temp_in("cli", tag)
}

#[test]
fn info_lists_demo_objects() {
    let (ok, out, err) = attend(&["info", "builtin:demo"]);
    assert!(ok, "{err}");
    for needle in [
        "teapot_1",
        "teapot_5",
        "desk_top",
        "vase_tall",
        "task: Count the teapots",
        "48 frames",
    ] {
        assert!(out.contains(needle), "info output lacks {needle:?}:\n{out}");
    }
}

#[test]
fn info_on_shared_scenes_reports_warnings_not_failures() {
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes");
    if !shared.is_dir() {
        println!(
            "skipping info_on_shared_scenes_reports_warnings_not_failures: {} is absent",
            shared.display()
        );
        return;
    }
    let fox = shared.join("gltf/Fox.glb");
    let (ok, out, err) = attend(&["info", fox.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("skinning is not supported"), "{out}");
    assert!(
        out.contains("Survey") && out.contains("Walk") && out.contains("Run"),
        "{out}"
    );
    let boxes = shared.join("gltf/BoxAnimated.gltf");
    let (ok, out, _) = attend(&["info", boxes.to_str().unwrap()]);
    assert!(ok);
    assert!(out.contains("3.708 s"), "{out}");
}

#[test]
fn preview_and_demo_write_pngs() {
    let d = temp("preview");
    let png = d.join("p.png");
    let (ok, out, err) = attend(&[
        "preview",
        "builtin:demo",
        "--size",
        "48x36",
        "--time",
        "0.5",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("48×36"));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let demo = d.join("demo");
    let (ok, out, err) = attend(&[
        "demo",
        "--spp",
        "1",
        "--frames",
        "0..2",
        "--out",
        demo.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("frames:") && out.contains("time per stage"),
        "{out}"
    );
    // A short summary on the terminal (the task's objects named), the full one in
    // scene.txt.
    assert!(
        out.contains("task objects at frame 0: teapot_1 (3)"),
        "{out}"
    );
    assert!(!out.contains("book_7") && out.lines().count() < 25, "{out}");
    let full = std::fs::read_to_string(demo.join("scene.txt")).unwrap();
    assert!(full.contains("book_7"), "{full}");
    for f in [
        "scene.txt",
        "preview.png",
        "frame_0000.exr",
        "frame_0001.png",
        "stats.jsonl",
        "maps/frame_0001_ec.png",
    ] {
        assert!(demo.join(f).is_file(), "{f} missing");
    }
    // No temporary files are left behind by the atomic writes.
    let leftovers: Vec<_> = std::fs::read_dir(&demo)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn bad_input_gives_clear_errors() {
    let d = temp("bad");
    let missing = d.join("missing.gltf");
    let (ok, _, err) = attend(&["info", missing.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("missing.gltf") && err.contains("cannot read"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(
        err.matches("os error 2").count(),
        1,
        "the cause once: {err}"
    );

    let shot = d.join("bad.toml");
    std::fs::write(
        &shot,
        "scene = \"builtin:office\"\nresolution = [640, 480]\n[frames]\nfsp = 24\n",
    )
    .unwrap();
    let (ok, _, err) = attend(&["info", shot.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("bad.toml") && err.contains("fsp") && err.contains("line 4"),
        "{err}"
    );

    for size in ["0x10", "10", "99999x99999", "axb"] {
        let (ok, _, err) = attend(&["preview", "builtin:demo", "--size", size]);
        assert!(!ok, "--size {size} must be refused");
        assert!(err.contains("--size"), "{err}");
    }

    let nocam = d.join("nocam.obj");
    std::fs::write(&nocam, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let (ok, _, err) = attend(&[
        "preview",
        nocam.to_str().unwrap(),
        "--out",
        d.join("x.png").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("no camera") && err.contains("[camera]"),
        "{err}"
    );
}

#[test]
fn still_is_bit_identical_across_thread_counts() {
    let d = temp("still");
    let (a, b) = (d.join("one.exr"), d.join("two.exr"));
    for (path, threads) in [(&a, "1"), (&b, "2")] {
        let (ok, out, err) = attend_env(
            &[
                "still",
                "builtin:demo",
                "--size",
                "40x30",
                "--spp",
                "2",
                "--seed",
                "3",
                "--out",
                path.to_str().unwrap(),
            ],
            &[("RAYON_NUM_THREADS", threads)],
        );
        assert!(ok, "{err}");
        assert!(
            out.contains("M rays/s") && out.contains("2400 samples"),
            "{out}"
        );
    }
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let png = d.join("x.png");
    let (ok, _, err) = attend(&[
        "still",
        "builtin:demo",
        "--size",
        "16x12",
        "--spp",
        "1",
        "--exposure",
        "-1",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}

/// `still --spp` takes what `render --spp` and `bench --spp` take: 2.5 is two samples a
/// pixel and a third on half of them; 0.25 is the LQ still's coarser image (20×15 here).
#[test]
fn still_takes_fractional_rates() {
    let d = temp("still-fraction");
    for (spp, low, high) in [("2.5", 2970, 3030), ("0.25", 300, 300)] {
        let out = d.join(format!("{spp}.exr"));
        let (ok, stdout, err) = attend(&[
            "still",
            "builtin:demo",
            "--size",
            "40x30",
            "--spp",
            spp,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        let samples: u64 = stdout
            .split(", ")
            .find_map(|part| part.strip_suffix(" samples")?.parse().ok())
            .unwrap_or_else(|| panic!("no sample count in {stdout}"));
        assert!((low..=high).contains(&samples), "--spp {spp}: {stdout}");
        assert!(stdout.contains(&format!("{spp} spp")), "{stdout}");
        assert!(out.exists());
    }
}

#[test]
fn still_refuses_bad_arguments() {
    let d = temp("still-bad");
    let out = d.join("x.exr");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["still", "builtin:demo", "--spp", "0", "--out", o],
            "--spp",
        ),
        (
            vec![
                "still",
                "builtin:demo",
                "--spp",
                "1",
                "--out",
                d.join("x.jpg").to_str().unwrap(),
            ],
            ".exr or .png",
        ),
        (
            vec![
                "still",
                "builtin:demo",
                "--spp",
                "1",
                "--camera",
                "nope",
                "--out",
                o,
            ],
            "no such camera",
        ),
        (
            vec![
                "still",
                "builtin:demo",
                "--spp",
                "1",
                "--clamp",
                "-3",
                "--out",
                o,
            ],
            "--clamp",
        ),
    ] {
        let (ok, _, err) = attend(&args);
        assert!(!ok, "{args:?} must fail");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert!(!out.exists(), "a refused run writes nothing");
}

#[test]
fn render_writes_frames_maps_and_stats_deterministically() {
    let d = temp("render");
    let run = |dir: &std::path::Path, threads: &str| {
        attend_env(
            &[
                "render",
                "--demo",
                "--frames",
                "2..4",
                "--samples-per-frame",
                "30000",
                "--maps",
                "--out",
                dir.to_str().unwrap(),
            ],
            &[("RAYON_NUM_THREADS", threads)],
        )
    };
    let (a, b) = (d.join("a"), d.join("b"));
    let (ok, out, err) = run(&a, "1");
    assert!(ok, "{err}");
    assert!(out.contains("time per stage"), "{out}");
    let (ok, _, err) = run(&b, "2");
    assert!(ok, "{err}");
    for f in ["frame_0002.exr", "frame_0003.exr", "frame_0003.png"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
    for m in ["task", "objects", "depth", "motion", "error", "ec", "spp"] {
        assert!(
            a.join(format!("maps/frame_0003_{m}.png")).is_file(),
            "{m} map missing"
        );
    }
    // The same maps as layers of one EXR per frame.
    let layered =
        exr::prelude::read_all_flat_layers_from_file(a.join("maps/frame_0003.exr")).unwrap();
    let names: Vec<String> = layered
        .layer_data
        .iter()
        .map(|l| {
            l.attributes
                .layer_name
                .as_ref()
                .map(|n| n.to_string())
                .unwrap_or_default()
        })
        .collect();
    for m in [
        "task", "object", "depth", "motion.x", "motion.y", "error", "ec", "spp", "ibr",
    ] {
        assert!(
            names.iter().any(|n| n == m),
            "layer {m} missing from {names:?}"
        );
    }
    let stats = std::fs::read_to_string(a.join("stats.jsonl")).unwrap();
    let lines: Vec<&str> = stats.lines().collect();
    assert_eq!(lines.len(), 2);
    assert!(
        lines[1].starts_with("{\"frame\":3,") && lines[1].contains("\"samples\":30000"),
        "{}",
        lines[1]
    );
    // Bad requests are refused with a reason.
    for (args, needle) in [
        (
            vec!["render", "--demo", "--frames", "40..99"],
            "the shot has frames 0..48",
        ),
        (vec!["render", "--demo", "--frames", "5..5"], "empty"),
        (
            vec!["render", "--demo", "--mode", "fast"],
            "possible values: task, adaptive, uniform",
        ),
        (vec!["render"], "--demo"),
    ] {
        let (ok, _, err) = attend(&args);
        assert!(!ok && err.contains(needle), "{args:?}: {err}");
    }
}

/// A run extended from its checkpoint renders the frames an uninterrupted run renders,
/// byte for byte: the checkpoint keeps what image-based reuse reads, the estimates
/// reused from the frame before included (a pixel's prior is part of its mean).
#[test]
fn a_run_extended_from_its_checkpoint_renders_what_one_run_does() {
    let d = temp("extend");
    let run = |dir: &std::path::Path, frames: &str| {
        let (ok, _, err) = attend(&[
            "render",
            "--demo",
            "--frames",
            frames,
            "--spp",
            "4",
            "--size",
            "80x60",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
    };
    let (whole, extended) = (d.join("whole"), d.join("extended"));
    run(&whole, "0..4");
    run(&extended, "0..2");
    run(&extended, "0..4");
    for f in 0..4 {
        let name = format!("frame_{f:04}.exr");
        assert!(
            std::fs::read(whole.join(&name)).unwrap()
                == std::fs::read(extended.join(&name)).unwrap(),
            "{name} differs after resuming"
        );
    }
}

#[test]
fn a_killed_render_resumes_to_identical_frames() {
    let d = temp("resume");
    let (reference, resumed) = (d.join("reference"), d.join("resumed"));
    let args = |dir: &std::path::Path| {
        vec![
            "render".to_string(),
            "--demo".into(),
            "--frames".into(),
            "0..4".into(),
            "--samples-per-frame".into(),
            "150000".into(),
            "--out".into(),
            dir.to_str().unwrap().into(),
        ]
    };
    let out = Command::new(env!("CARGO_BIN_EXE_attend"))
        .args(args(&reference))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Kill a second run (SIGKILL) while it renders frame 2, then run it again.
    let mut child = Command::new(env!("CARGO_BIN_EXE_attend"))
        .args(args(&resumed))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !resumed.join("frame_0001.exr").exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // Whatever the kill interrupted, no half-written frame is left under a final name.
    for e in std::fs::read_dir(&resumed).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".exr") {
            assert!(exr_ok(&e.path()), "{name} is damaged");
        }
    }
    let out = Command::new(env!("CARGO_BIN_EXE_attend"))
        .args(args(&resumed))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in 0..4 {
        let name = format!("frame_{f:04}.exr");
        assert_eq!(
            std::fs::read(reference.join(&name)).unwrap(),
            std::fs::read(resumed.join(&name)).unwrap(),
            "{name} differs after resuming"
        );
    }
    let stats = std::fs::read_to_string(resumed.join("stats.jsonl")).unwrap();
    assert_eq!(stats.lines().count(), 4);
}

/// Whether an EXR file decodes completely (a truncated file does not).
fn exr_ok(path: &std::path::Path) -> bool {
    exr::prelude::read_first_rgba_layer_from_file(
        path,
        |_, _| (),
        |_: &mut (), _, _: (f32, f32, f32, f32)| {},
    )
    .is_ok()
}

/// The experiment's stills of both kinds: noise (a rate is path samples per pixel) and
/// resolution (a rate is primary rays per pixel, each pixel the same light paths).
#[test]
fn experiment_stills_hq_lq_sq() {
    let d = temp("stills");
    for (stimuli, paths) in [("noise", 1u64), ("resolution", 18)] {
        let mut samples = Vec::new();
        for q in ["hq", "lq", "sq"] {
            let out = d.join(format!("{q}.exr"));
            let paths_arg = paths.to_string();
            let mut args = vec![
                "still",
                "builtin:demo",
                "--quality",
                q,
                "--size",
                "64x48",
                "--lq-spp",
                "0.5625",
                "--stimuli",
                stimuli,
                "--paths-per-pixel",
                &paths_arg,
                "--out",
                out.to_str().unwrap(),
            ];
            if q == "sq" {
                args.push("--maps");
            }
            let (ok, stdout, err) = attend(&args);
            assert!(ok, "{err}");
            // "… HQ still, 64×48, 27648 samples (9.000 per pixel), … s"
            let words: Vec<&str> = stdout.split_whitespace().collect();
            let k = words
                .iter()
                .position(|w| *w == "samples")
                .expect("a sample count");
            let n: u64 = words[k - 1].parse().unwrap();
            samples.push(n);
        }
        if stimuli == "noise" {
            // HQ: 9 spp on 64×48; LQ: one sample per pixel of a 48×36 image (rate 0.5625).
            assert_eq!(samples[0], 9 * 64 * 48);
            assert_eq!(samples[1], 48 * 36);
        } else {
            // 18 paths a pixel whatever the level: HQ's 9 rays 2 each; LQ's coarse pixel
            // one ray with 18.
            assert_eq!(samples[0], 18 * 64 * 48);
            assert_eq!(samples[1], 18 * 48 * 36);
        }
        assert!(
            samples[2] > samples[1] && samples[2] < samples[0],
            "{stimuli}: {samples:?}"
        );
    }
    assert!(d.join("sq_sq_mask.png").is_file());
    let (ok, _, err) = attend(&[
        "still",
        "builtin:demo",
        "--quality",
        "mq",
        "--out",
        d.join("x.png").to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("hq, lq or sq"), "{err}");
}

#[test]
fn frame_time_bench_reports_the_spread_around_the_budget() {
    let (ok, out, err) = attend(&[
        "bench",
        "frame-time",
        "--seconds-per-frame",
        "0.2",
        "--frames",
        "0..3",
    ]);
    assert!(ok, "{err}");
    assert_eq!(
        out.lines().filter(|l| l.starts_with("frame ")).count(),
        3,
        "{out}"
    );
    let summary = out.lines().last().unwrap();
    assert!(
        summary.starts_with("budget 0.200 s per frame over 3 frames: mean"),
        "{summary}"
    );
    let (ok, _, err) = attend(&["bench", "frame-time", "--frames", "40..99"]);
    assert!(!ok && err.contains("--frames 40..99"), "{err}");
    let (ok, _, err) = attend(&["bench", "frame-time", "--seconds-per-frame", "0"]);
    assert!(!ok && err.contains("--seconds-per-frame"), "{err}");
    let (ok, _, err) = attend(&["bench", "sideways"]);
    assert!(
        !ok && err.contains("[possible values: speedup, frame-time]"),
        "{err}"
    );
}

/// `bench speedup` on a tiny frame of the demo: every mode's errors by region, the
/// equal-spp curve, the matching budget confirmed by a render, the saving; a saved
/// reference read back gives the same report; bad requests are refused.
#[test]
fn speedup_bench_measures_every_mode_against_plain_rendering() {
    let d = temp("speedup");
    let reference = d.join("reference.exr");
    let base = [
        "bench", "speedup", "--size", "48x36", "--spp", "2", "--seeds", "2", "--frame", "24",
    ];
    let mut args = base.to_vec();
    let r = reference.to_str().unwrap();
    args.extend(["--reference-spp", "32", "--save-reference", r]);
    let (ok, out, err) = attend(&args);
    assert!(ok, "{err}");
    for needle in [
        "uniform ",
        "adaptive ",
        "task ",
        "equal spp, task relMSE:",
        "saving at equal task quality:",
        "under 1024 spp",
    ] {
        assert!(out.contains(needle), "missing {needle:?} in\n{out}");
    }
    assert!(reference.exists());
    let mut again = base.to_vec();
    again.extend(["--reference", r]);
    let (ok, out2, err) = attend(&again);
    assert!(ok, "{err}");
    // The errors are the same against the reference read back (only timings differ).
    let curve = |s: &str| {
        s.lines()
            .find(|l| l.contains("equal spp, task relMSE:"))
            .map(str::to_owned)
    };
    assert_eq!(curve(&out), curve(&out2));
    for (bad, needle) in [
        (vec!["bench", "speedup", "--seeds", "0"], "--seeds"),
        (vec!["bench", "speedup", "--spp", "0"], "--spp 0"),
        (
            vec!["bench", "speedup", "--size", "32x24", "--reference", r],
            "48×36 pixels",
        ),
    ] {
        let (ok, _, err) = attend(&bad);
        assert!(!ok && err.contains(needle), "{bad:?}: {err}");
    }
}

/// `bench speedup --frames`: a sequence, each mode rendering it with reuse from frame to
/// frame and a task mode without reuse beside; the reference is a folder of frames, saved
/// and read back to the same errors (with `--skip`, without the rows it names); a single
/// reference image for several frames, or a range past the shot, is refused.
#[test]
fn speedup_bench_over_a_sequence_measures_reuse_apart() {
    let d = temp("speedup_frames");
    let folder = d.join("reference");
    let r = folder.to_str().unwrap();
    let base = [
        "bench", "speedup", "--size", "48x36", "--spp", "2", "--seeds", "1", "--frames", "3..6",
    ];
    let mut args = base.to_vec();
    args.extend(["--reference-spp", "16", "--save-reference", r]);
    let (ok, out, err) = attend(&args);
    assert!(ok, "{err}");
    assert!(out.contains("frames 3..6 (each mode with reuse"), "{out}");
    let row = |s: &str, name: &str| {
        s.lines()
            .find(|l| l.trim_start().starts_with(name))
            .unwrap_or_else(|| panic!("no {name:?} row in\n{s}"))
            .to_owned()
    };
    // The reused share is the column before the channel means: none without reuse, some
    // with it (frames 4 and 5 see much of what frame 3 and 4 saw).
    let reused = |line: &str| -> f64 {
        let cell = line.split_whitespace().find(|c| c.ends_with('%')).unwrap();
        cell.trim_end_matches('%').parse().unwrap()
    };
    assert_eq!(reused(&row(&out, "uniform")), 0.0, "{out}");
    assert_eq!(reused(&row(&out, "task, no reuse")), 0.0, "{out}");
    assert!(reused(&row(&out, "task  ")) > 10.0, "{out}");
    assert!(out.contains("saving at equal task quality:"), "{out}");
    for f in 3..6 {
        assert!(folder.join(format!("frame_{f:04}.exr")).is_file());
    }
    let mut again = base.to_vec();
    again.extend(["--reference", r, "--skip", "adaptive,no-reuse"]);
    let (ok, out2, err) = attend(&again);
    assert!(ok, "{err}");
    assert_eq!(row(&out, "equal spp"), row(&out2, "equal spp"));
    let errors = |line: String| {
        line.split_whitespace()
            .take(10)
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert_eq!(errors(row(&out, "task  ")), errors(row(&out2, "task  ")));
    for skipped in ["adaptive", "task, no reuse"] {
        assert!(
            !out2.lines().any(|l| l.trim_start().starts_with(skipped)),
            "{skipped} measured in\n{out2}"
        );
    }
    let one = folder.join("frame_0003.exr");
    for (bad, needle) in [
        (
            vec![
                "bench",
                "speedup",
                "--frames",
                "3..5",
                "--reference",
                one.to_str().unwrap(),
            ],
            "a folder of frame_NNNN.exr",
        ),
        (
            vec!["bench", "speedup", "--frames", "40..60"],
            "--frames 40..60",
        ),
        (
            vec!["bench", "speedup", "--frames", "1..3", "--frame", "2"],
            "cannot be used with",
        ),
        (
            vec!["bench", "frame-time", "--skip", "adaptive"],
            "--skip is speedup's",
        ),
        (vec!["bench", "speedup", "--skip", "task"], "invalid value"),
    ] {
        let (ok, _, err) = attend(&bad);
        assert!(!ok && err.contains(needle), "{bad:?}: {err}");
    }
}

/// Issue #18 items 1, 3 and 5: a per-pixel `--spp`, budgets too small for the first-order
/// pass refused before anything is written, a command-line budget replacing the shot's,
/// and negative numbers reaching the range checks.
#[test]
fn render_budgets_are_checked_and_replace_the_shots() {
    let d = temp("budget");
    let shot = d.join("small.toml");
    // 40×30 = 1200 pixels: the 1-in-8 first-order pattern has 150, two pilot samples
    // each, so the first-order pass takes 300 samples.
    std::fs::write(
        &shot,
        "scene = \"builtin:office\"\nresolution = [40, 30]\n[frames]\ncount = 2\n\
         [camera]\nkeys = [{ time = 0.0, eye = [0, 1.5, 2.5], target = [0, 0.9, -1.6] }]\n[task.importance]\n\"teapot_*\" = 3\n[budget]\nsamples_per_frame = 600\nuntil_invisible = true\n",
    )
    .unwrap();
    let shot = shot.to_str().unwrap();
    let out = d.join("out");
    let out_s = out.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["--samples-per-frame", "4"],
            "--samples-per-frame 4: the first-order pass alone takes 300 samples at 40×30",
        ),
        (
            vec!["--spp", "0.1"],
            "--spp 0.1: the first-order pass alone takes 300 samples",
        ),
        (
            vec!["--rays-per-frame", "100"],
            "--rays-per-frame 100: the first-order pass alone takes 300 rays at least",
        ),
        (vec!["--spp", "0"], "--spp 0: expected an average above 0"),
        (
            vec!["--samples-per-frame", "-5"],
            "--samples-per-frame -5: expected 1 to",
        ),
        (
            vec!["--seconds-per-frame", "-1"],
            "--seconds-per-frame -1: expected a positive number of seconds",
        ),
        (
            vec!["--shutter", "-0.5"],
            "--shutter -0.5: expected a fraction in [0, 1]",
        ),
    ] {
        let mut a = vec!["render", shot, "--frames", "0..1", "--out", out_s];
        a.extend(args.iter());
        let (ok, _, err) = attend(&a);
        assert!(!ok, "{args:?} must be refused");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(
            !out.join("frame_0000.exr").exists(),
            "{args:?} wrote a frame"
        );
    }
    let stats =
        |o: &std::path::Path| -> String { std::fs::read_to_string(o.join("stats.jsonl")).unwrap() };
    // The shot's budget: 600 samples, stopping early once nothing is conspicuous.
    let (ok, _, err) = attend(&["render", shot, "--frames", "0..1", "--out", out_s]);
    assert!(ok, "{err}");
    let s = stats(&out);
    assert!(
        s.contains("\"samples\":") && !s.contains("\"samples\":0,"),
        "{s}"
    );
    // `--spp 1.5` replaces it (1800 samples) and `--no-until-invisible` spends them all.
    let out2 = d.join("out2");
    let (ok, _, err) = attend(&[
        "render",
        shot,
        "--frames",
        "0..1",
        "--spp",
        "1.5",
        "--no-until-invisible",
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let s = stats(&out2);
    assert!(s.contains("\"samples\":1800,"), "{s}");
    assert!(s.contains("\"stop\":\"samples\""), "{s}");
    // A time budget on the command line drops the shot's sample budget of 600.
    let out3 = d.join("out3");
    let (ok, _, err) = attend(&[
        "render",
        shot,
        "--frames",
        "0..1",
        "--seconds-per-frame",
        "0.2",
        "--no-until-invisible",
        "--out",
        out3.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let s = stats(&out3);
    assert!(s.contains("\"stop\":\"time\""), "{s}");
}

/// Issue #18 item 4: outputs are checked before the work, and written in the format
/// their extension names.
#[test]
fn outputs_are_checked_before_rendering() {
    let d = temp("outputs");
    let file = d.join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let blocked = file.join("x.png");
    for cmd in [
        vec!["still", "builtin:demo", "--spp", "1", "--size", "16x12"],
        vec!["preview", "builtin:demo", "--size", "16x12"],
    ] {
        let mut a = cmd.clone();
        a.extend(["--out", blocked.to_str().unwrap()]);
        let (ok, out, err) = attend(&a);
        assert!(!ok, "{cmd:?}: {out}");
        assert!(err.contains("cannot create its folder"), "{cmd:?}: {err}");
        assert!(!out.contains("wrote"), "{cmd:?}: {out}");
        let jpg = d.join("x.jpg");
        let mut a = cmd.clone();
        a.extend(["--out", jpg.to_str().unwrap()]);
        let (ok, _, err) = attend(&a);
        assert!(
            !ok && err.contains("expected an .exr or .png"),
            "{cmd:?}: {err}"
        );
        assert!(!jpg.exists());
    }
    let exr = d.join("p.exr");
    let (ok, _, err) = attend(&[
        "preview",
        "builtin:demo",
        "--size",
        "16x12",
        "--out",
        exr.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // OpenEXR's magic number.
    assert_eq!(std::fs::read(&exr).unwrap()[..4], [0x76, 0x2f, 0x31, 0x01]);
    assert!(exr_ok(&exr));
}

/// A checkpoint continues only the render it was written for: after the shot's camera
/// and task change, extending the run is refused with what changed named, the frame
/// already written stays as it was, and `--restart` renders again with the new shot;
/// another seed or sampler is refused too.
#[test]
fn resume_refuses_an_edited_shot() {
    let d = temp("edited");
    let shot = d.join("edited.toml");
    let write = |eye_x: f32, importance: u32| {
        std::fs::write(
            &shot,
            format!(
                "scene = \"builtin:office\"\nresolution = [40, 30]\n[frames]\ncount = 3\n\
                 [camera]\nkeys = [{{ time = 0.0, eye = [{eye_x}, 1.5, 2.5], target = [0, 0.9, -1.6] }}]\n\
                 [task.importance]\n\"teapot_*\" = {importance}\n"
            ),
        )
        .unwrap();
    };
    write(0.0, 3);
    let shot_s = shot.to_str().unwrap();
    let out = d.join("out");
    let out_s = out.to_str().unwrap();
    let render = |frames: &str, extra: &[&str]| {
        let mut args = vec![
            "render", shot_s, "--frames", frames, "--spp", "2", "--out", out_s,
        ];
        args.extend(extra);
        attend(&args)
    };
    let (ok, _, err) = render("0..1", &[]);
    assert!(ok, "{err}");
    let first = std::fs::read(out.join("frame_0000.exr")).unwrap();
    write(0.5, 2);
    let (ok, _, err) = render("0..2", &[]);
    assert!(!ok, "an edited shot was resumed");
    for needle in [
        "different render",
        "the camera changed",
        "the task changed",
        "--restart",
    ] {
        assert!(err.contains(needle), "{needle:?} not in: {err}");
    }
    assert!(!err.contains("scene changed"), "{err}");
    assert!(!out.join("frame_0001.exr").exists());
    assert_eq!(std::fs::read(out.join("frame_0000.exr")).unwrap(), first);
    // A setting on the command line is named with both values.
    write(0.0, 3);
    let (ok, _, err) = render("0..2", &["--seed", "7"]);
    assert!(!ok && err.contains("seed 0 then, 7 now"), "{err}");
    // So is another sampler (the default's checkpoint records none).
    let (ok, _, err) = render("0..2", &["--sampler", "blue-noise"]);
    assert!(!ok && err.contains("sampler not recorded then"), "{err}");
    // The unchanged shot resumes; --restart renders the edited one from frame 0.
    let (ok, _, err) = render("0..2", &[]);
    assert!(ok, "{err}");
    assert_eq!(std::fs::read(out.join("frame_0000.exr")).unwrap(), first);
    write(0.5, 2);
    let (ok, _, err) = render("0..2", &["--restart"]);
    assert!(ok, "{err}");
    assert_ne!(std::fs::read(out.join("frame_0000.exr")).unwrap(), first);
    let stats = std::fs::read_to_string(out.join("stats.jsonl")).unwrap();
    assert_eq!(stats.lines().count(), 2, "{stats}");
}

/// The README's shot example is `shots/example.toml`, word for word, and it renders.
#[test]
fn the_readme_example_shot_renders() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let example = std::fs::read_to_string(root.join("shots/example.toml")).unwrap();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(
        readme.contains(&format!("```toml\n{example}```")),
        "README.md's shot example differs from shots/example.toml"
    );
    let d = temp("example");
    let out = d.join("out");
    let shot = root.join("shots/example.toml");
    let (ok, stdout, err) = attend(&[
        "render",
        shot.to_str().unwrap(),
        "--frames",
        "0..2",
        "--spp",
        "1",
        "--size",
        "160x120",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("rendered frames 0..2"), "{stdout}");
    for f in ["frame_0000.exr", "frame_0001.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}

/// What shots accept, `info` accepts; counts read as English; the demo refuses frames it
/// does not have before writing anything.
#[test]
fn info_reads_the_built_in_models_and_the_demo_checks_frames_first() {
    let (ok, out, err) = attend(&["info", "builtin:teapot"]);
    assert!(ok, "{err}");
    assert!(
        out.contains("1 mesh)") && out.contains("(0.000 W total)"),
        "{out}"
    );
    let (ok, out, err) = attend(&["info", "builtin:office"]);
    assert!(ok && out.contains("teapot_5"), "{err}");
    let (ok, _, err) = attend(&["info", "builtin:kettle"]);
    assert!(
        !ok && err.contains("expected one of: office, teapot"),
        "{err}"
    );
    let (ok, help, _) = attend(&["info", "--help"]);
    assert!(
        ok && help.contains(".zip") && help.contains("builtin:office"),
        "{help}"
    );
    let d = temp("demo-frames");
    let out = d.join("out");
    let (ok, _, err) = attend(&["demo", "--frames", "0..100", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("the shot has frames 0..48"), "{err}");
    assert!(!out.exists(), "the refused demo wrote {}", out.display());
}

/// Options that would be ignored are refused, saying what they belong to.
#[test]
fn options_that_would_be_ignored_are_refused() {
    let d = temp("ignored");
    let o = d.join("x.png");
    let o = o.to_str().unwrap();
    for (args, needle) in [
        (
            vec!["still", "builtin:demo", "--spp", "-3", "--out", o],
            "--spp -3: expected an average above 0",
        ),
        (
            vec!["still", "builtin:demo", "--spp", "4", "--maps", "--out", o],
            "--maps writes the SQ mask: it needs --quality sq",
        ),
        (
            vec!["bench", "speedup", "--seconds-per-frame", "2"],
            "is frame-time's",
        ),
        // A misspelt --out gets a suggestion (--output is its alias), not a tip about --.
        (
            vec!["still", "builtin:demo", "--spp", "1", "--ouput", o],
            "a similar argument exists: '--output'",
        ),
    ] {
        let (ok, _, err) = attend(&args);
        assert!(!ok && err.contains(needle), "{args:?}: {err}");
        assert!(!std::path::Path::new(o).exists());
    }
}

/// The SQ circles are around the objects that are task objects at the still's time:
/// the teapots matter at frame 0 and not from frame 10 on, the camera stays, so the SQ
/// still at frame 11's time has no circles (and says so) while frame 0's has.
#[test]
fn sq_circles_follow_the_task_at_the_stills_time() {
    let d = temp("sq-time");
    let shot = d.join("shot.toml");
    std::fs::write(
        &shot,
        "scene = \"builtin:office\"\nresolution = [80, 60]\n[frames]\nfps = 24\ncount = 12\n\
         [camera]\nkeys = [{ time = 0.0, eye = [-1.3, 1.45, 2.6], target = [-0.6, 0.85, -1.6] }]\n\
         [task.importance]\n\"teapot*\" = [{ frame = 0, value = 3 }, { frame = 10, value = 1 }]\n",
    )
    .unwrap();
    let mut masks = Vec::new();
    for (time, circles) in [("0", true), ("0.4583", false)] {
        let out = d.join(format!("sq_{time}.png"));
        let (ok, _, err) = attend(&[
            "still",
            shot.to_str().unwrap(),
            "--quality",
            "sq",
            "--hq-spp",
            "1",
            "--lq-spp",
            "1",
            "--time",
            time,
            "--maps",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        assert_eq!(
            !err.contains("no task object"),
            circles,
            "time {time}: {err}"
        );
        masks.push(std::fs::read(d.join(format!("sq_{time}_sq_mask.png"))).unwrap());
    }
    assert_ne!(masks[0], masks[1]);
}

/// `render --size` renders at that size; its help names every map; an SQ still with no
/// task object in view says it is the LQ still.
#[test]
fn render_size_maps_help_and_an_sq_still_without_a_task() {
    let d = temp("size");
    let out = d.join("out");
    let (ok, _, err) = attend(&[
        "render",
        "--demo",
        "--frames",
        "0..1",
        "--spp",
        "1",
        "--size",
        "40x30",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let png = std::fs::read(out.join("frame_0000.png")).unwrap();
    // The PNG header's width and height (big-endian, bytes 16..24).
    assert_eq!(&png[16..24], &[0, 0, 0, 40, 0, 0, 0, 30]);
    let (ok, help, _) = attend(&["render", "--help"]);
    assert!(ok && help.contains("IBR reuse"), "{help}");
    let sq = d.join("sq.png");
    // The office with a camera and no task: every object ordinary.
    let free = d.join("free.toml");
    std::fs::write(
        &free,
        "scene = \"builtin:office\"\n[camera]\nkeys = [{ time = 0.0, eye = [0, 1.5, 2.5], target = [0, 0.9, -1.6] }]\n",
    )
    .unwrap();
    let (ok, _, err) = attend(&[
        "still",
        free.to_str().unwrap(),
        "--quality",
        "sq",
        "--size",
        "32x24",
        "--out",
        sq.to_str().unwrap(),
    ]);
    assert!(ok && err.contains("it is the LQ still"), "{err}");
}

#[test]
fn eval_compare_scores_regions_of_frames_and_refuses_mismatches() {
    let dir = temp("eval");
    let (a, b, small) = (dir.join("a"), dir.join("b"), dir.join("small"));
    for (out, spp, size) in [
        (&a, "2", "64x48"),
        (&b, "16", "64x48"),
        (&small, "1", "32x24"),
    ] {
        let (ok, _, err) = attend(&[
            "render",
            "--demo",
            "--frames",
            "0..2",
            "--size",
            size,
            "--spp",
            spp,
            "--maps",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
    }
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let (ok, out, err) = attend(&[
        "eval",
        "compare",
        &s(&b),
        &s(&a),
        "--mask",
        &s(&a.join("maps")),
        "--ppd",
        "20",
        "--json",
        "--maps",
        &s(&dir.join("heat")),
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["frames"], 2);
    let regions = v["regions"].as_array().unwrap();
    let names: Vec<&str> = regions
        .iter()
        .map(|r| r["region"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["whole", "task", "rest"]);
    let px = |k: usize| regions[k]["pixels"].as_u64().unwrap();
    assert_eq!(px(0), 2 * 64 * 48);
    assert_eq!(px(1) + px(2), px(0));
    assert!(px(1) > 0, "the demo's teapots make a task region");
    for r in regions {
        // 2 spp against 16 spp: visibly different, worse than the reference's own change.
        assert!(r["relmse"].as_f64().unwrap() > 0.0);
        assert!(r["jod"].as_f64().unwrap() < 10.0);
        let change = r["frame_change"].as_array().unwrap();
        assert!(change[0].as_f64().unwrap() > change[1].as_f64().unwrap());
    }
    for f in ["flip", "jod", "reference", "test", "task"] {
        assert!(dir.join(format!("heat/{f}.png")).is_file(), "{f}.png");
    }
    let html = std::fs::read_to_string(dir.join("heat/report.html")).unwrap();
    // The three regions' rows and the task mask's switch.
    assert_eq!(html.matches("<tr><td>").count(), 3, "{html}");
    assert!(html.contains("id=\"showmask\"") && html.contains("src=\"task.png\""));
    // The same image against itself: no error anywhere.
    let f0 = s(&a.join("frame_0000.exr"));
    let (ok, out, err) = attend(&["eval", "compare", &f0, &f0, "--json", "--ppd", "20"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["regions"][0]["relmse"], 0.0);
    assert_eq!(v["regions"][0]["jod"], 10.0);
    // A file against a folder, a smaller image, a file without a task map.
    let (ok, _, err) = attend(&["eval", "compare", &f0, &s(&b)]);
    assert!(!ok && err.contains("two folders"), "{err}");
    let (ok, _, err) = attend(&["eval", "compare", &f0, &s(&small.join("frame_0000.exr"))]);
    assert!(
        !ok && err.contains("32×24") && err.contains("64×48"),
        "{err}"
    );
    let (ok, _, err) = attend(&["eval", "compare", &f0, &f0, "--mask", &f0]);
    assert!(!ok && err.contains("no layer or channel \"task\""), "{err}");
    let (ok, _, err) = attend(&["eval", "compare", &f0, &f0]);
    assert!(!ok && err.contains("pixels per degree"), "{err}");
}

/// Issue 15.6: a glTF that trips the `gltf` crate's own indexing (a panic inside it) is
/// one clear error line, with no panic message or backtrace printed before it.
#[test]
fn a_parser_panic_prints_only_the_error() {
    let d = temp("parser_panic");
    let path = d.join("bad.gltf");
    std::fs::write(
        &path,
        r#"{"asset":{"version":"2.0"},"meshes":[{"primitives":[{"attributes":{"POSITION":7}}]}]}"#,
    )
    .unwrap();
    let (ok, _, err) = attend_env(
        &["info", path.to_str().unwrap()],
        &[("RUST_BACKTRACE", "1")],
    );
    assert!(!ok);
    assert!(
        err.contains("bad.gltf") && err.contains("malformed input"),
        "{err}"
    );
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

/// A reader of standard output that closes early (`attend info … | head`) ends the
/// process without a panic: the output pipe is closed before the binary writes.
#[cfg(unix)]
#[test]
fn a_closed_output_pipe_ends_the_process_quietly() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_attend"))
        .args(["info", "builtin:demo"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary runs");
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("it ends");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Nothing on stderr: no panic, and no error that would pass without a write.
    assert!(stderr.is_empty(), "{stderr}");
    use std::os::unix::process::ExitStatusExt;
    assert!(
        // Killed by SIGPIPE (13 on Linux and the BSDs), or done before the pipe closed.
        out.status.success() || out.status.signal() == Some(13),
        "{:?}",
        out.status
    );
}
