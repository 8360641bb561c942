//! Loading real and synthetic files: every shared scene loads, animation matches
//! hand-checked values, malformed input gives errors, never panics.

use crate::common;

use std::path::{Path, PathBuf};

use attend_scene::gltf_load::load_bytes;
use attend_scene::{Scene, SceneError, load_scene};
use common::*;
use glam::{Vec3, Vec4};
use proptest::prelude::*;

fn names_unique(s: &Scene) {
    let mut n: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
    let before = n.len();
    n.sort();
    n.dedup();
    assert_eq!(before, n.len(), "object names must be unique");
}

/// An empty temporary folder, removed when the guard drops.
fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("attend-scene-test-{tag}-"))
        .tempdir()
        .unwrap()
}

/// The warnings each shared file is documented to give (everything else must load clean).
fn expected_warning(file: &str, w: &str) -> bool {
    match file {
        // Fox is skinned: rendered in bind pose; its clips animate joints, which load.
        "Fox.glb" => w.contains("skinning is not supported"),
        // The Cornell-box scenes reference no unsupported features.
        _ => false,
    }
}

#[test]
fn every_shared_gltf_and_obj_loads() {
    let Some(root) = shared_scenes("every_shared_gltf_and_obj_loads") else {
        return;
    };
    let mut files: Vec<PathBuf> = Vec::new();
    for sub in ["gltf", "obj/cornell", "teapot", "reference/cbox"] {
        for e in std::fs::read_dir(root.join(sub)).unwrap() {
            let p = e.unwrap().path();
            let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
            if matches!(ext, "gltf" | "glb" | "obj") {
                files.push(p);
            }
        }
    }
    assert!(files.len() >= 12, "found only {files:?}");
    for f in files {
        let s = load_scene(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let file = f.file_name().unwrap().to_str().unwrap();
        for w in &s.warnings {
            assert!(
                expected_warning(file, &w.0),
                "{file}: unexpected warning: {w}"
            );
        }
        assert!(!s.objects.is_empty(), "{file}: no objects");
        names_unique(&s);
        for m in &s.meshes {
            m.validate(s.materials.len()).unwrap();
        }
    }
}

#[test]
fn conference_room_loads_with_its_groups() {
    let Some(root) = shared_scenes("conference_room_loads_with_its_groups") else {
        return;
    };
    let zip = std::fs::File::open(root.join("obj/conference/conference.zip")).unwrap();
    let tmp = temp_dir("conference");
    let dir = tmp.path();
    zip::ZipArchive::new(zip).unwrap().extract(dir).unwrap();
    let s = load_scene(&dir.join("conference.obj")).unwrap();
    let tris: usize = s
        .objects
        .iter()
        .map(|o| s.meshes[o.mesh].triangle_count())
        .sum();
    // README: 331,179 triangles (342 quads already split), 41 groups.
    assert_eq!(tris, 331_179);
    assert_eq!(s.objects.len(), 41);
    assert!(s.cameras.is_empty() && s.lights.is_empty());
    let (lo, hi) = s.bounds_at(0.0).unwrap();
    // README bbox (−1020, −2.8, −1056)–(1686, 650, 668).
    assert!(
        (lo - Vec3::new(-1020.0, -2.8, -1056.0)).abs().max_element() < 1.0,
        "{lo}"
    );
    assert!(
        (hi - Vec3::new(1686.0, 650.0, 668.0)).abs().max_element() < 1.0,
        "{hi}"
    );
    for g in ["mesh23", "Shape001", "Object001"] {
        assert!(s.objects.iter().any(|o| o.name == g), "group {g} missing");
    }
    names_unique(&s);
}

#[test]
fn cornell_reference_materials_and_camera() {
    let Some(root) = shared_scenes("cornell_reference_materials_and_camera") else {
        return;
    };
    let s = load_scene(&root.join("reference/cbox/cbox.gltf")).unwrap();
    let light = s.materials.iter().find(|m| m.is_emissive()).unwrap();
    // README: emissiveFactor 1 × KHR_materials_emissive_strength 18 = radiance 18.
    assert_eq!(light.emissive, Vec3::splat(18.0));
    let white = s.materials.iter().find(|m| m.name == "white").unwrap();
    assert_eq!(white.specular_factor, 0.0);
    assert_eq!(s.cameras.len(), 1);
    let at = s.at(0.0, 0.0);
    assert_eq!(at.cameras[0].eye(), Vec3::new(0.0, 1.0, 3.5));
    let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
    assert!(
        names.contains(&"sphere") && names.contains(&"light"),
        "{names:?}"
    );
    // The 0.5 × 0.5 m light, double-sided: power = π · 0.25 · 18 · 2.
    let p: f32 = s.emitters(&at).iter().map(|e| e.power).sum();
    assert!(
        (p - std::f32::consts::PI * 0.25 * 18.0 * 2.0).abs() < 0.05,
        "{p}"
    );
}

/// World position of an object's local point at scene time t.
fn world_point(s: &Scene, object: usize, t: f32, p: Vec3) -> Vec3 {
    s.at(t, 0.0).instances[object].transform.transform_point3(p)
}

fn world_vector(s: &Scene, object: usize, t: f32, v: Vec3) -> Vec3 {
    s.at(t, 0.0).instances[object]
        .transform
        .transform_vector3(v)
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-3
}

#[test]
fn box_animated_on_one_clock() {
    let Some(root) = shared_scenes("box_animated_on_one_clock") else {
        return;
    };
    let s = load_scene(&root.join("gltf/BoxAnimated.gltf")).unwrap();
    assert_eq!(s.clips.len(), 1);
    // Translation keys run to 3.7083 s, rotation keys end at 2.5 s: one clock, 3.7083 s.
    assert!((s.clips[0].duration() - 3.708_333).abs() < 1e-4);
    // Nodes are unnamed, so objects take their mesh names. glTF node 2 ("inner_box")
    // sits under node 0 (translated) and node 1.
    let inner = s
        .objects
        .iter()
        .position(|o| o.name == "inner_box")
        .unwrap();
    assert!(s.objects.iter().any(|o| o.name == "outer_box"));
    // Hand-checked from the file's keys (translation of node 0: 0 → (0,2.52,0) over
    // 0–1.25 s, held to 2.5 s, back to 0 at 3.7083 s; rotation of node 2: identity until
    // 1.25 s, slerp to 180° about X at 2.5 s, held after). The keys are exactly
    // (0,0,0,−1) and (1,0,0,4.49e-11): their dot product is −4.5e-11 < 0, so the
    // shortest-path slerp the glTF spec asks for goes through +90° about X, taking +Y
    // to +Z at the midpoint 1.875 s.
    let cases = [
        // (t, origin, image of +Y)
        (0.0, Vec3::ZERO, Vec3::Y),
        (0.625, Vec3::new(0.0, 1.26, 0.0), Vec3::Y),
        (1.875, Vec3::new(0.0, 2.52, 0.0), Vec3::Z),
        (2.5, Vec3::new(0.0, 2.52, 0.0), Vec3::NEG_Y),
        (3.104_166, Vec3::new(0.0, 1.26, 0.0), Vec3::NEG_Y),
        (3.708_333, Vec3::ZERO, Vec3::NEG_Y),
        (10.0, Vec3::ZERO, Vec3::NEG_Y),
    ];
    for (t, origin, up) in cases {
        let o = world_point(&s, inner, t, Vec3::ZERO);
        let u = world_vector(&s, inner, t, Vec3::Y);
        assert!(close(o, origin), "t={t}: origin {o}, expected {origin}");
        assert!(close(u, up), "t={t}: +Y → {u}, expected {up}");
    }
}

#[test]
fn animated_triangle_rotation() {
    let Some(root) = shared_scenes("animated_triangle_rotation") else {
        return;
    };
    let s = load_scene(&root.join("gltf/AnimatedTriangle.gltf")).unwrap();
    assert!((s.clips[0].duration() - 1.0).abs() < 1e-6);
    let h = std::f32::consts::FRAC_1_SQRT_2;
    // Keys: 0°, 90°, 180°, 270°, 360° about Z at 0, 0.25, 0.5, 0.75, 1 s.
    let cases = [
        (0.0, Vec3::X),
        (0.125, Vec3::new(h, h, 0.0)),
        (0.25, Vec3::Y),
        (0.5, Vec3::NEG_X),
        (0.875, Vec3::new(h, -h, 0.0)),
        (1.0, Vec3::X),
        (1.5, Vec3::X),
    ];
    for (t, x) in cases {
        let v = world_vector(&s, 0, t, Vec3::X);
        assert!(close(v, x), "t={t}: {v} expected {x}");
    }
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn cubicspline_tangents_are_applied() {
    // Translation keys at t = 0 and 1 with values 0 and 1 along X; out-tangent of key 0
    // is 3, in-tangent of key 1 is 0 (glTF stores in-tangent, value, out-tangent).
    // Hermite (glTF spec, Appendix C) at u = 0.5: 0.5·1 + 0.125·3 − 0.125·0 = 0.875,
    // whereas LINEAR would give 0.5.
    let mut bin = f32_bytes(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let times_at = bin.len();
    bin.extend(f32_bytes(&[0.0, 1.0]));
    let vals_at = bin.len();
    bin.extend(f32_bytes(&[
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, // key 0: in, value, out
        0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, // key 1
    ]));
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0,"name":"mover"}}],
        "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}}],
        "animations":[{{"name":"slide","channels":[{{"sampler":0,"target":{{"node":0,"path":"translation"}}}}],
          "samplers":[{{"input":1,"output":2,"interpolation":"CUBICSPLINE"}}]}}],
        "buffers":[{{"byteLength":{len}}}],
        "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":{times_at},"byteLength":8}},{{"buffer":0,"byteOffset":{vals_at},"byteLength":72}}],
        "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
          {{"bufferView":1,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]}},
          {{"bufferView":2,"componentType":5126,"count":6,"type":"VEC3"}}]}}"#,
        len = bin.len()
    );
    let s = load_bytes(&glb(&json, &bin), Path::new("cubic.glb"), None).unwrap();
    assert_eq!(s.clips[0].name, "slide");
    let x = |t| world_point(&s, 0, t, Vec3::ZERO).x;
    assert!((x(0.5) - 0.875).abs() < 1e-5, "{}", x(0.5));
    assert_eq!(x(0.0), 0.0);
    assert_eq!(x(1.0), 1.0);
    assert_eq!(x(2.0), 1.0);
}

fn expect_malformed(r: Result<Scene, SceneError>, needle: &str) {
    match r {
        Ok(_) => panic!("expected an error mentioning {needle:?}"),
        Err(e) => {
            let m = e.to_string();
            assert!(m.contains(needle), "error {m:?} should mention {needle:?}");
        }
    }
}

#[test]
fn malformed_gltf_gives_errors() {
    let good = triangle_glb([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [0, 1, 2]);
    let p = Path::new("t.glb");
    let s = load_bytes(&good, p, None).unwrap();
    assert_eq!(s.objects[0].name, "tri");
    assert_eq!(s.meshes[0].triangle_count(), 1);

    // Index out of range.
    let bad = triangle_glb([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [0, 1, 7]);
    expect_malformed(load_bytes(&bad, p, None), "out of range");
    // NaN in positions.
    let nan = triangle_glb(
        [0.0, f32::NAN, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
        [0, 1, 2],
    );
    expect_malformed(load_bytes(&nan, p, None), "non-finite");
    // Truncated file.
    expect_malformed(load_bytes(&good[..good.len() - 20], p, None), "t.glb");
    // Broken JSON.
    expect_malformed(
        load_bytes(b"{\"asset\": {\"version\": ", Path::new("b.gltf"), None),
        "b.gltf",
    );
    // Missing external buffer.
    let tmp = temp_dir("missing-buffer");
    let dir = tmp.path();
    let gltf = r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"nowhere.bin","byteLength":12}]}"#;
    let path = write(dir, "m.gltf", gltf.as_bytes());
    expect_malformed(load_scene(&path), "m.gltf");
    // Missing file.
    expect_malformed(load_scene(&dir.join("absent.glb")), "absent.glb");
    // Unknown extension.
    expect_malformed(load_scene(&dir.join("x.fbx")), "unknown scene format");
}

#[test]
fn obj_features_crlf_negative_indices_polygons() {
    let tmp = temp_dir("obj");
    let dir = tmp.path();
    let obj = "mtllib m.mtl\r\nv 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\nv 0.5 1.5 0\r\n\
               o quad\r\nusemtl red\r\nf 1 2 3 4\r\no pent\r\nusemtl glow\r\nf -5 -4 -3 -1 -2\r\n";
    let mtl = "newmtl red\r\nKd 0.8 0.1 0.1\r\nKs 0 0 0\r\nnewmtl glow\r\nKd 0 0 0\r\nKe 5 5 5\r\nNs 98\r\nKs 0.04 0.04 0.04\r\n";
    write(dir, "m.mtl", mtl.as_bytes());
    let p = write(dir, "x.obj", obj.as_bytes());
    let s = load_scene(&p).unwrap();
    let names: Vec<&str> = s.objects.iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["quad", "pent"]);
    assert_eq!(s.meshes[0].triangle_count(), 2);
    assert_eq!(s.meshes[1].triangle_count(), 3);
    assert!(s.meshes[0].normals.is_none(), "no vn lines: face normals");
    let red = &s.materials[s.meshes[0].triangle_materials[0]];
    assert_eq!(red.base_color, Vec4::new(0.8, 0.1, 0.1, 1.0));
    assert_eq!(red.specular_factor, 0.0);
    let glow = &s.materials[s.meshes[1].triangle_materials[0]];
    assert_eq!(glow.emissive, Vec3::splat(5.0));
    // Ns 98 → α = √(2/100) = 0.1414, roughness = √α = 0.376; Ks 0.04 → F0 = 0.04.
    assert!((glow.roughness - 0.376).abs() < 1e-3, "{}", glow.roughness);
    assert!(
        (glow.specular_color * 0.04 - Vec3::splat(0.04))
            .abs()
            .max_element()
            < 1e-6
    );

    // Missing MTL: a warning, the geometry still loads.
    let p2 = write(
        dir,
        "nomtl.obj",
        b"mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    );
    let s2 = load_scene(&p2).unwrap();
    assert_eq!(s2.objects.len(), 1);
    assert!(
        s2.warnings.iter().any(|w| w.0.contains("gone.mtl")),
        "the warning names the missing library: {:?}",
        s2.warnings
    );
    // A face referring to a vertex that does not exist.
    let p3 = write(dir, "bad.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 9\n");
    assert!(load_scene(&p3).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, failure_persistence: None, .. ProptestConfig::default() })]

    /// Mutated GLB bytes never panic the loader (errors are fine).
    #[test]
    fn mutated_glb_never_panics(flips in proptest::collection::vec((0usize..400, any::<u8>()), 1..8)) {
        let mut bytes = triangle_glb([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], [0, 1, 2]);
        for (i, b) in flips {
            let n = bytes.len();
            bytes[i % n] = b;
        }
        let _ = load_bytes(&bytes, Path::new("fuzz.glb"), None);
    }

    /// Mutated OBJ text never panics the loader.
    #[test]
    fn mutated_obj_never_panics(text in "(v( -?[0-9]{1,2}(\\.[0-9])?){3}\n|f( -?[0-9]{1,2}){3,5}\n|vn 0 0 1\n|vt 0.5 0.5\n|o [a-z]{1,3}\n|g\n){0,24}") {
        let _ = attend_scene::obj_load::load_str(&text, Path::new("fuzz.obj"));
    }
}

fn write_zip(path: &std::path::Path, files: &[(&str, &str)]) {
    use std::io::Write;
    let mut z = zip::ZipWriter::new(std::fs::File::create(path).unwrap());
    for (name, text) in files {
        z.start_file(*name, zip::write::SimpleFileOptions::default())
            .unwrap();
        z.write_all(text.as_bytes()).unwrap();
    }
    z.finish().unwrap();
}

#[test]
fn a_zip_archive_loads_as_the_scene_inside_it() {
    let tmp = temp_dir("zip");
    let dir = tmp.path();
    let obj = "mtllib box.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\ng tri\nusemtl red\nf 1 2 3\n";
    let mtl = "newmtl red\nKd 0.8 0.1 0.1\n";
    let good = dir.join("scene.zip");
    write_zip(&good, &[("scene/box.obj", obj), ("scene/box.mtl", mtl)]);
    let s = load_scene(&good).unwrap();
    assert_eq!(s.objects.len(), 1);
    assert_eq!(s.objects[0].name, "tri");
    // The material came from the .mtl beside it in the archive.
    assert!((s.materials.last().unwrap().base_color[0] - 0.8).abs() < 1e-6);
    // Loading again reuses the unpacked copy.
    assert_eq!(load_scene(&good).unwrap().objects.len(), 1);

    let none = dir.join("none.zip");
    write_zip(&none, &[("readme.txt", "hello")]);
    let e = load_scene(&none).unwrap_err().to_string();
    assert!(e.contains("none.zip") && e.contains("no .obj"), "{e}");
    let two = dir.join("two.zip");
    write_zip(&two, &[("a.obj", obj), ("b.obj", obj)]);
    let e = load_scene(&two).unwrap_err().to_string();
    assert!(e.contains("several") && e.contains("a.obj"), "{e}");
    let broken = dir.join("broken.zip");
    std::fs::write(&broken, b"PK\x03\x04 not really").unwrap();
    let e = load_scene(&broken).unwrap_err().to_string();
    assert!(e.contains("broken.zip") && e.contains("zip"), "{e}");
}
