//! Shot files: composition, cameras, lights, frames, task — and clear errors for bad input.

use crate::common;

use std::path::{Path, PathBuf};

use attend_scene::{CameraRig, Shot, ViewingSpec, load_shot};
use glam::Vec3;

/// An empty temporary folder, removed when the guard drops.
fn dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("attend-shot-test-{tag}-"))
        .tempdir()
        .unwrap()
}

fn shot(text: &str) -> Result<Shot, String> {
    Shot::from_toml(text, Path::new("/nowhere/test.toml")).map_err(|e| e.to_string())
}

fn err(text: &str) -> String {
    shot(text).expect_err("this shot must be rejected")
}

#[test]
fn builtin_office_with_extra_teapots_lights_and_task() {
    let s = shot(
        r#"
        scene = "builtin:office"
        resolution = [160, 120]
        [frames]
        fps = 10
        duration = 1.5
        [camera]
        keys = [
          { time = 0, eye = [0, 1.5, 2.5], target = [0, 1, -2] },
          { time = 1.5, eye = [1, 1.5, 2.5], target = [0, 1, -2], yfov = 40 },
        ]
        [[instances]]
        file = "builtin:teapot"
        name = "extra_teapot"
        translate = [0, 0, 1]
        scale = 0.05
        [[instances]]
        file = "builtin:teapot"
        name = "extra_teapot"
        translate = [1, 0, 1]
        rotate = [0, 90, 0]
        scale = [0.05, 0.05, 0.05]
        [[lights]]
        type = "point"
        position = [0, 2, 0]
        intensity = 50
        [[lights]]
        type = "quad"
        name = "window"
        corner = [-2.99, 1, -1]
        edge_u = [0, 0, 1]
        edge_v = [0, 1, 0]
        radiance = [3, 3, 3]
        [[lights]]
        type = "environment"
        color = [0.1, 0.1, 0.1]
        [viewing]
        ppd = 20
        [task]
        description = "Count the teapots"
        [task.importance]
        "*teapot*" = 3
        "floor" = 0
        "teapot_1" = 2
        "#,
    )
    .unwrap();
    assert_eq!(s.resolution, [160, 120]);
    assert_eq!(s.frames.count, 15);
    assert_eq!(s.viewing, ViewingSpec::PixelsPerDegree(20.0));
    let names: Vec<&str> = s.scene.objects.iter().map(|o| o.name.as_str()).collect();
    assert!(
        names.contains(&"extra_teapot") && names.contains(&"extra_teapot#2"),
        "{names:?}"
    );
    assert!(names.contains(&"window"));
    // The two extra teapots share one mesh.
    let a = s
        .scene
        .objects
        .iter()
        .find(|o| o.name == "extra_teapot")
        .unwrap();
    let b = s
        .scene
        .objects
        .iter()
        .find(|o| o.name == "extra_teapot#2")
        .unwrap();
    assert_eq!(a.mesh, b.mesh);
    assert_eq!(s.scene.lights.len(), 1);
    // Importance: later rules override earlier ones; unmatched objects keep 1.
    let imp = s.task.at_frame(0);
    let of = |n: &str| imp[s.scene.objects.iter().position(|o| o.name == n).unwrap()];
    assert_eq!(of("teapot_1"), 2.0);
    assert_eq!(of("teapot_2"), 3.0);
    assert_eq!(of("extra_teapot#2"), 3.0);
    assert_eq!(of("floor"), 0.0);
    assert_eq!(of("desk_top"), 1.0);
    // The camera passes through its keys and is smooth in between.
    let c0 = s.camera_at(0.0).unwrap();
    let c1 = s.camera_at(1.5).unwrap();
    assert!((c0.eye() - Vec3::new(0.0, 1.5, 2.5)).length() < 1e-5);
    assert!((c1.eye() - Vec3::new(1.0, 1.5, 2.5)).length() < 1e-5);
    let mid = s.camera_at(0.75).unwrap().eye();
    assert!((mid.x - 0.5).abs() < 1e-4, "{mid}");
}

#[test]
fn keyed_importance_interpolates_by_frame() {
    let s = shot(
        r#"
        scene = "builtin:teapot"
        [camera]
        keys = [{ time = 0, eye = [0, 2, 10], target = [0, 1, 0] }]
        [task.importance]
        teapot = [{ frame = 0, value = 1 }, { frame = 10, value = 3 }]
        "#,
    )
    .unwrap();
    assert_eq!(s.task.at_frame(0), [1.0]);
    assert_eq!(s.task.at_frame(5), [2.0]);
    assert_eq!(s.task.at_frame(99), [3.0]);
}

#[test]
fn bad_shots_name_the_problem() {
    let cases: &[(&str, &str)] = &[
        (
            "scene = \"builtin:office\"\nresolutoin = [1, 1]\n",
            "unknown field `resolutoin`",
        ),
        (
            "scene = \"builtin:office\"\nresolution = [0, 480]\n",
            "resolution",
        ),
        (
            "scene = \"builtin:office\"\nresolution = [100000, 480]\n",
            "at most",
        ),
        ("scene = \"builtin:office\"\n[frames]\nfps = 0\n", "fps"),
        (
            "scene = \"builtin:office\"\n[frames]\nend = 1\ncount = 3\n",
            "at most one of",
        ),
        ("scene = \"builtin:nothing\"\n", "unknown built-in model"),
        ("scene = \"missing.obj\"\n", "missing.obj"),
        (
            "scene = \"builtin:office\"\n[task.importance]\ntepot_1 = 3\n",
            "closest names: \"teapot_1\"",
        ),
        (
            "scene = \"builtin:office\"\n[task.importance]\nfloor = -1\n",
            "expected a number in",
        ),
        (
            "scene = \"builtin:office\"\n[camera]\nname = \"nope\"\n",
            "no camera \"nope\"",
        ),
        (
            "scene = \"builtin:office\"\n[camera]\nkeys = [{ time = 0, eye = [0,1,0], target = [0,1,0] }]\n",
            "eye equals target",
        ),
        (
            "scene = \"builtin:office\"\n[camera]\nkeys = [{ time = 1, eye = [0,1,5], target = [0,1,0] }, { time = 0, eye = [0,1,4], target = [0,1,0] }]\n",
            "must increase",
        ),
        (
            "scene = \"builtin:office\"\n[[lights]]\ntype = \"laser\"\n",
            "laser",
        ),
        (
            "scene = \"builtin:office\"\n[[lights]]\ntype = \"point\"\nposition = [0,1,0]\nintensity = 1\ncolour = [1,1,1]\n",
            "colour",
        ),
        (
            "scene = \"builtin:office\"\n[viewing]\nppd = 30\ndistance_cm = 45\n",
            "not both",
        ),
        (
            "scene = \"builtin:office\"\n[[instances]]\nfile = \"builtin:teapot\"\nscale = 0\n",
            "scale non-zero",
        ),
        (
            "scene = \"builtin:office\"\n[animation]\nclips = [\"walk\"]\n",
            "no clip \"walk\": the scene has no animation clips",
        ),
        (
            "scene = \"builtin:office\"\n[[lights]]\ntype = \"environment\"\ncolor = [1,1,1]\n[[lights]]\ntype = \"environment\"\ncolor = [0,0,1]\n",
            "lights[1]: a second environment light (lights[0] is one)",
        ),
        (
            "scene = \"builtin:office\"\n[[lights]]\ntype = \"environment\"\nmap = \"sky.png\"\n",
            "expected a .hdr or .exr file",
        ),
        ("scene = [1, 2]\n", "scene"),
        ("this is not toml", "line 1"),
    ];
    for (text, needle) in cases {
        let e = err(text);
        assert!(
            e.contains(needle),
            "for {text:?}: error {e:?} should mention {needle:?}"
        );
        assert!(
            e.contains("test.toml") || e.contains("missing.obj"),
            "error must name the file: {e}"
        );
    }
}

#[test]
fn unknown_key_error_gives_line() {
    let e = err("scene = \"builtin:office\"\n\n[frames]\nfsp = 24\n");
    assert!(e.contains("line 4"), "{e}");
    assert!(e.contains("fsp"), "{e}");
    // Inside a table whose `type` picks the fields, at the key too (not the header).
    let e = err(
        "scene = \"builtin:office\"\n\n[[lights]]\ntype = \"point\"\nposition = [0,1,0]\n\
         intensity = 1\ncolour = [1,1,1]\n",
    );
    assert!(e.contains("line 7, column 1"), "{e}");
    assert!(e.contains("unknown field `colour`, expected one of"), "{e}");
    // The second of two light tables.
    let e = err(
        "scene = \"builtin:office\"\n[[lights]]\ntype = \"point\"\nposition = [0,1,0]\nintensity = 1\n\
         [[lights]]\ntype = \"directional\"\ndirection = [0,-1,0]\nintensity = 1\nposition = [0,1,0]\n",
    );
    assert!(e.contains("line 10"), "{e}");
}

#[test]
fn shot_beside_a_real_scene_file() {
    let Some(root) = common::shared_scenes("shot_beside_a_real_scene_file") else {
        return;
    };
    let tmp = dir("real");
    let d = tmp.path();
    let cornell = root.join("obj/cornell/CornellBox-Original.obj");
    let text = format!(
        r#"
        scene = "{}"
        [camera]
        keys = [{{ time = 0, eye = [0, 1, 3.5], target = [0, 1, 0] }}]
        [frames]
        count = 2
        "#,
        cornell.display()
    );
    let p = d.join("cornell.toml");
    std::fs::write(&p, text).unwrap();
    let s = load_shot(&p).unwrap();
    assert_eq!(s.frames.count, 2);
    assert!(matches!(s.camera, Some(CameraRig::Keys(_))));
    // A bare scene without a camera loads as a shot whose camera is missing, and asking
    // for it explains how to add one.
    let bare = load_shot(&cornell).unwrap();
    let e = bare.camera_at(0.0).unwrap_err().to_string();
    assert!(e.contains("[camera]"), "{e}");
    // The glTF Cornell box carries its own camera.
    let g = load_shot(&root.join("gltf/CornellBox_with_camera.glb")).unwrap();
    assert!(g.camera_at(0.0).is_ok());
}

#[test]
fn repository_shots_load() {
    // The shot files the repository ships (benchmarks refer to them) stay valid.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shots");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            // Shots of the shared scenes (the conference room) need ../shared beside the
            // repository; without it they are skipped, with the reason printed.
            let text = std::fs::read_to_string(&p).unwrap();
            if text.contains("shared/scenes/")
                && common::shared_scenes(&format!("repository_shots_load ({})", p.display()))
                    .is_none()
            {
                continue;
            }
            let s = load_shot(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(s.camera_at(0.0).is_ok(), "{}", p.display());
            assert!(
                s.task.at_frame(0).iter().any(|&i| i > 1.0),
                "{} has no task",
                p.display()
            );
            n += 1;
        }
    }
    assert!(n >= 1);
}

/// The `[model]` section: a preset, any of its terms, and errors that name the key.
#[test]
fn model_section_selects_the_paper_or_any_term() {
    use attend_scene::shot::{
        EccentricitySpec, EstimatorSpec, FirstOrderSpec, ModelPreset, PursuitSpec,
    };
    let base = "scene = \"builtin:office\"\n";
    let s = shot(base).unwrap();
    assert_eq!(s.model, attend_scene::ModelSpec::default());
    let s = shot(&format!(
        "{base}[model]\npreset = \"paper\"\neccentricity = \"geisler-perry\"\neccentricity_e2_deg = 3.0\npursuit = \"saliency\"\nfirst_order = \"1/16\"\ncell_deg = 1.0\nequal_share = 0.5\nequal_falloff = true\n"
    ))
    .unwrap();
    assert_eq!(s.model.preset, ModelPreset::Paper);
    assert_eq!(s.model.eccentricity, Some(EccentricitySpec::GeislerPerry));
    assert_eq!(s.model.eccentricity_e2_deg, Some(3.0));
    assert_eq!(s.model.pursuit, Some(PursuitSpec::Saliency));
    assert_eq!(s.model.first_order, Some(FirstOrderSpec::OneInSixteen));
    assert_eq!(
        (s.model.cell_deg, s.model.equal_share, s.model.equal_falloff),
        (Some(1.0), Some(0.5), Some(true))
    );
    let s = shot(&format!(
        "{base}[model]\nestimator = \"paper\"\npilot_samples = 1\n"
    ))
    .unwrap();
    assert_eq!(s.model.estimator, Some(EstimatorSpec::Paper));
    for (body, needle) in [
        ("[model]\nestimatr = \"pilot\"\n", "estimatr"),
        ("[model]\neccentricity = \"steep\"\n", "steep"),
        ("[model]\nequal_share = 1.0\n", "equal_share = 1"),
        ("[model]\nequal_falloff = 1\n", "equal_falloff"),
        ("[model]\npooling = 0.5\n", "pooling = 0.5"),
        ("[model]\ncell_deg = -2\n", "cell_deg = -2"),
        ("[model]\npilot_samples = 1\n", "pilot estimator"),
        ("[model]\npilot_samples = 40\n", "pilot_samples = 40"),
    ] {
        let e = err(&format!("{base}{body}"));
        assert!(e.contains(needle) && e.contains("test.toml"), "{body}: {e}");
    }
}

/// The `sampler` key: owen by default, blue-noise where asked, an error naming the key
/// and the values it takes otherwise; and blue noise enters the shot's fingerprints (a
/// checkpoint of one sampler must not resume the other), the default not.
#[test]
fn sampler_key_chooses_the_path_tracers_numbers() {
    use attend_scene::SamplerSpec;
    let base = "scene = \"builtin:office\"\n";
    let owen = shot(base).unwrap();
    assert_eq!(owen.sampler, SamplerSpec::Owen);
    let blue = shot(&format!("sampler = \"blue-noise\"\n{base}")).unwrap();
    assert_eq!(blue.sampler, SamplerSpec::BlueNoise);
    assert_eq!(
        shot(&format!("sampler = \"owen\"\n{base}"))
            .unwrap()
            .sampler,
        SamplerSpec::Owen
    );
    let named = |s: &attend_scene::Shot| s.fingerprints().into_iter().find(|f| f.0 == "sampler");
    assert_eq!(
        named(&owen),
        None,
        "the default leaves old checkpoints valid"
    );
    assert!(named(&blue).is_some());
    let e = err(&format!("sampler = \"sobol\"\n{base}"));
    assert!(
        e.contains("sobol") && e.contains("blue-noise") && e.contains("test.toml"),
        "{e}"
    );
}
