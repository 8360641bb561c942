//! `attend info`: a human-readable summary of a scene or shot.

use std::fmt::Write;

use attend_scene::{CameraRig, Environment, LightKind, Projection, Shot, ViewingSpec};

/// Describes a shot (or a bare scene loaded as one).
pub fn describe(shot: &Shot) -> String {
    let s = &shot.scene;
    let mut o = String::new();
    let tris: usize = s
        .objects
        .iter()
        .map(|ob| s.meshes[ob.mesh].triangle_count())
        .sum();
    let _ = writeln!(o, "file: {}", shot.path.display());
    let _ = writeln!(
        o,
        "objects: {} ({} placed, {})",
        s.objects.len(),
        crate::output::count(tris as u64, "triangle", "triangles"),
        crate::output::count(s.meshes.len() as u64, "mesh", "meshes")
    );
    let importance = shot.task.at_frame(0);
    let width = s
        .objects
        .iter()
        .map(|ob| ob.name.len())
        .max()
        .unwrap_or(4)
        .max(4);
    let _ = writeln!(
        o,
        "  {:<width$}  {:>9}  importance  materials",
        "name", "triangles"
    );
    for (i, ob) in s.objects.iter().enumerate() {
        let mesh = &s.meshes[ob.mesh];
        let mut mats: Vec<usize> = mesh.triangle_materials.clone();
        mats.sort_unstable();
        mats.dedup();
        let names: Vec<&str> = mats.iter().map(|&m| s.materials[m].name.as_str()).collect();
        let _ = writeln!(
            o,
            "  {:<width$}  {:>9}  {:>10}  {}",
            ob.name,
            mesh.triangle_count(),
            importance[i],
            names.join(", ")
        );
    }
    let _ = writeln!(o, "materials: {}", s.materials.len());
    for m in &s.materials {
        let c = m.base_color;
        let _ = write!(
            o,
            "  {}: base ({:.3}, {:.3}, {:.3}) metallic {:.2} roughness {:.2} specular {:.2}",
            m.name, c.x, c.y, c.z, m.metallic, m.roughness, m.specular_factor
        );
        if m.is_emissive() {
            let e = m.emissive;
            let _ = write!(o, " emissive ({:.3}, {:.3}, {:.3})", e.x, e.y, e.z);
        }
        if m.base_color_texture.is_some() {
            let _ = write!(o, " textured");
        }
        let _ = writeln!(o);
    }
    let at = s.at(shot.frames.start, 0.0);
    let emitters = s.emitters(&at);
    // (A sum of no floats is −0.0; adding 0 prints it as 0.)
    let power: f32 = emitters.iter().map(|e| e.power).sum::<f32>() + 0.0;
    let _ = writeln!(
        o,
        "lights: {} punctual, {} emissive triangles ({:.3} W total), environment: {}",
        s.lights.len(),
        emitters.len(),
        power,
        match &s.environment {
            Environment::None => "none".to_string(),
            Environment::Constant(c) => format!("constant ({:.3}, {:.3}, {:.3})", c.x, c.y, c.z),
            Environment::Map(m) => format!("map {} ×{}", m.path.display(), m.intensity),
        }
    );
    for l in &s.lights {
        let kind = match l.kind {
            LightKind::Point => "point (cd)".to_string(),
            LightKind::Spot {
                inner_cone,
                outer_cone,
            } => format!(
                "spot {:.1}°–{:.1}° (cd)",
                inner_cone.to_degrees(),
                outer_cone.to_degrees()
            ),
            LightKind::Directional => "directional (lux)".to_string(),
        };
        let _ = writeln!(o, "  {}: {kind} intensity {}", l.name, l.intensity);
    }
    let _ = writeln!(o, "cameras: {}", s.cameras.len());
    for c in &s.cameras {
        let p = match c.projection {
            Projection::Perspective { yfov, aspect } => format!(
                "perspective yfov {:.2}°{}",
                yfov.to_degrees(),
                aspect
                    .map(|a| format!(" aspect {a:.3}"))
                    .unwrap_or_default()
            ),
            Projection::Orthographic { xmag, ymag } => format!("orthographic {xmag} × {ymag}"),
        };
        let _ = writeln!(o, "  {}: {p}", c.name);
    }
    let _ = writeln!(o, "animation clips: {}", s.clips.len());
    for c in &s.clips {
        let _ = writeln!(
            o,
            "  {}: {:.3} s, {} channels{}",
            c.name,
            c.duration(),
            c.channels.len(),
            if c.enabled { "" } else { " (disabled)" }
        );
    }
    let _ = writeln!(
        o,
        "shot: {}×{}, {} at {} fps from {} s, camera: {}",
        shot.resolution[0],
        shot.resolution[1],
        crate::output::count(shot.frames.count, "frame", "frames"),
        shot.frames.fps,
        shot.frames.start,
        match &shot.camera {
            None => "none (add [camera] keys in a shot file)".to_string(),
            Some(CameraRig::Scene(i)) => format!("scene camera \"{}\"", s.cameras[*i].name),
            Some(CameraRig::Keys(k)) =>
                crate::output::count(k.len() as u64, "keyframe", "keyframes"),
        }
    );
    let _ = writeln!(
        o,
        "viewing: {}",
        match shot.viewing {
            ViewingSpec::Screen {
                width_m,
                distance_m,
            } => format!(
                "screen {:.1} cm wide at {:.1} cm",
                width_m * 100.0,
                distance_m * 100.0
            ),
            ViewingSpec::PixelsPerDegree(p) => format!("{p} pixels per degree"),
        }
    );
    if let Some(d) = &shot.task.description {
        let _ = writeln!(o, "task: {d}");
    }
    if !s.warnings.is_empty() {
        let _ = writeln!(o, "warnings: {}", s.warnings.len());
        for w in &s.warnings {
            let _ = writeln!(o, "  - {w}");
        }
    }
    o
}

/// The short form of [`describe`]: its headline lines without the per-object and
/// per-material listings, and which objects the task marks (what `demo` prints; the full
/// summary goes to a file).
pub fn brief(shot: &Shot) -> String {
    let mut o: String = describe(shot)
        .lines()
        .filter(|l| !l.starts_with(' '))
        .map(|l| format!("{l}\n"))
        .collect();
    let importance = shot.task.at_frame(0);
    let marked: Vec<String> = shot
        .scene
        .objects
        .iter()
        .zip(&importance)
        .filter(|(_, i)| **i != 1.0)
        .map(|(ob, i)| format!("{} ({i})", ob.name))
        .collect();
    let _ = writeln!(
        o,
        "task objects at frame 0: {}",
        if marked.is_empty() {
            "none".to_string()
        } else {
            marked.join(", ")
        }
    );
    o
}
