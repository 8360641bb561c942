//! Wavefront OBJ + MTL through `tobj`.
//!
//! Each OBJ object or group (`o`/`g`) becomes one named object; `tobj` splits a group at
//! every material change, and the parts are merged back under the group's name with
//! per-triangle materials. Quads and polygons are fan-triangulated, negative indices are
//! resolved by `tobj`, CRLF line endings are accepted. There is no hierarchy, camera or
//! light in OBJ (emissive `Ke` materials become area lights).
//!
//! MTL → metallic-roughness mapping (documented choices, no standard exists):
//! * `Kd` → base colour (default 0.8 grey), `map_Kd` → base-colour texture (sRGB);
//! * `Ks` → specular reflectance at normal incidence: `specular_color = Ks / F0_DIELECTRIC`
//!   with `specular_factor = 1`, so F0 = Ks exactly; `Ks = 0` gives a purely Lambertian
//!   surface (`specular_factor = 0`);
//! * `Ns` (Blinn-Phong exponent) → GGX roughness via the Beckmann equivalence
//!   α = √(2 / (Ns + 2)), roughness = √α (Walter et al. 2007, §5.2);
//! * `Ke` → emitted radiance; `d` < 1 → alpha, recorded as blend mode;
//! * surfaces are double-sided (OBJ has no notion of a back face).

use std::collections::HashMap;
use std::io::BufReader;
use std::path::Path;

use glam::{Vec2, Vec3, Vec4};

use crate::error::{Result, SceneError};
use crate::model::{AlphaMode, Material, Mesh, Node, Object, Scene, TextureRef, Warning};
use crate::names::NameTable;
use crate::texture::load_image;

/// Reflectance at normal incidence of a dielectric of IOR 1.5: ((1.5−1)/(1.5+1))² = 0.04
/// (glTF 2.0 specification, Appendix B).
pub const F0_DIELECTRIC: f32 = 0.04;

/// Base colour used when an MTL material has no `Kd` (the MTL format's own default is
/// 0.8 grey for Kd in the Alias|Wavefront documentation).
pub const DEFAULT_KD: f32 = 0.8;

/// Loads an OBJ file (and the MTL files it names, relative to the OBJ's folder).
pub fn load(path: &Path) -> Result<Scene> {
    let file = std::fs::File::open(path).map_err(|e| SceneError::io(path, e))?;
    let mut reader = BufReader::new(file);
    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    load_reader(&mut reader, path, |mtl| tobj::load_mtl(dir.join(mtl)))
}

/// Loads OBJ text from memory, with no MTL files (every group gets the default grey).
pub fn load_str(text: &str, name: &Path) -> Result<Scene> {
    let mut reader = BufReader::new(text.as_bytes());
    load_reader(&mut reader, name, |_| Err(tobj::LoadError::OpenFileFailed))
}

fn load_reader<B, ML>(reader: &mut B, path: &Path, mtl: ML) -> Result<Scene>
where
    B: std::io::BufRead,
    ML: Fn(&Path) -> tobj::MTLLoadResult,
{
    crate::guard(path, || load_unguarded(reader, path, mtl))
}

fn load_unguarded<B, ML>(reader: &mut B, path: &Path, mtl: ML) -> Result<Scene>
where
    B: std::io::BufRead,
    ML: Fn(&Path) -> tobj::MTLLoadResult,
{
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // The libraries that failed to load, to name them in the warning (tobj's error does
    // not).
    let failed = std::cell::RefCell::new(Vec::new());
    let mtl = |p: &Path| {
        let r = mtl(p);
        if r.is_err() {
            failed.borrow_mut().push(p.display().to_string());
        }
        r
    };
    let (models, mats) = tobj::load_obj_buf(reader, &opts, mtl).map_err(|e| SceneError::Obj {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut scene = Scene {
        source: path.to_path_buf(),
        ..Scene::default()
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    let tobj_mats = match mats {
        Ok(m) => m,
        Err(e) => {
            if !models.is_empty() {
                let failed = failed.borrow();
                let which = if failed.is_empty() {
                    String::new()
                } else {
                    format!(" {}", failed.join(", "))
                };
                scene.warnings.push(Warning(format!(
                    "material library{which} not loaded ({e}), relative to {}; using the default grey",
                    dir.display()
                )));
            }
            Vec::new()
        }
    };
    let mut textures: HashMap<String, Option<usize>> = HashMap::new();
    for m in &tobj_mats {
        let mat = convert_material(m, dir, &mut scene, &mut textures)?;
        scene.materials.push(mat);
    }
    let default_material = scene.materials.len();
    scene
        .materials
        .push(Material::diffuse("default", Vec3::splat(DEFAULT_KD)));

    // Merge tobj's per-material parts back into their groups, in order of appearance.
    let mut order: Vec<String> = Vec::new();
    let mut groups: HashMap<String, Mesh> = HashMap::new();
    let mut all_normals: HashMap<String, bool> = HashMap::new();
    let mut all_uvs: HashMap<String, bool> = HashMap::new();
    for model in models {
        let m = &model.mesh;
        let what = format!("group \"{}\"", model.name);
        if m.positions.len() % 3 != 0 || m.indices.len() % 3 != 0 {
            return Err(SceneError::malformed(
                path,
                &what,
                "incomplete vertex or face data",
            ));
        }
        let n = m.positions.len() / 3;
        if m.indices.iter().any(|&i| i as usize >= n) {
            return Err(SceneError::malformed(
                path,
                &what,
                "face refers to a missing vertex",
            ));
        }
        let material = match m.material_id {
            Some(id) if id < tobj_mats.len() => id,
            _ => default_material,
        };
        let mesh = groups.entry(model.name.clone()).or_insert_with(|| {
            order.push(model.name.clone());
            Mesh {
                name: model.name.clone(),
                ..Mesh::default()
            }
        });
        let base = mesh.positions.len() as u32;
        let has_n = m.normals.len() == m.positions.len();
        let has_uv = m.texcoords.len() / 2 == n && !m.texcoords.is_empty();
        *all_normals.entry(model.name.clone()).or_insert(true) &= has_n;
        *all_uvs.entry(model.name.clone()).or_insert(true) &= has_uv;
        mesh.positions.extend(
            m.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        let normals = mesh.normals.get_or_insert_with(Vec::new);
        if has_n {
            normals.extend(
                m.normals
                    .chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2])),
            );
        } else {
            normals.extend(std::iter::repeat_n(Vec3::ZERO, n));
        }
        let uvs = mesh.uvs.get_or_insert_with(Vec::new);
        if has_uv {
            // OBJ's v axis points up; glTF's (and ours) points down.
            uvs.extend(
                m.texcoords
                    .chunks_exact(2)
                    .map(|t| Vec2::new(t[0], 1.0 - t[1])),
            );
        } else {
            uvs.extend(std::iter::repeat_n(Vec2::ZERO, n));
        }
        let tris: Vec<[u32; 3]> = m
            .indices
            .chunks_exact(3)
            .map(|t| [t[0] + base, t[1] + base, t[2] + base])
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        mesh.triangle_materials
            .extend(std::iter::repeat_n(material, tris.len()));
        mesh.triangles.extend(tris);
    }
    let mut names = NameTable::default();
    for name in order {
        let mut mesh = groups
            .remove(&name)
            .expect("every ordered group was inserted");
        if !all_normals[&name] {
            mesh.normals = None;
        }
        if !all_uvs[&name] {
            mesh.uvs = None;
        }
        if mesh.triangles.is_empty() {
            continue;
        }
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return Err(SceneError::malformed(
                path,
                format!("group \"{name}\""),
                "vertex position is not finite",
            ));
        }
        if mesh.sanitize_normals() {
            scene.warnings.push(Warning(format!(
                "group \"{name}\": some normals are zero or not finite; using face normals"
            )));
        }
        mesh.validate(scene.materials.len())
            .map_err(|m| SceneError::malformed(path, format!("group \"{name}\""), m))?;
        let mesh_id = scene.meshes.len();
        scene.meshes.push(mesh);
        let node = scene.nodes.len();
        let unique = names.unique(&name);
        scene.nodes.push(Node {
            name: unique.clone(),
            mesh: Some(mesh_id),
            ..Node::default()
        });
        scene.roots.push(node);
        scene.objects.push(Object {
            name: unique,
            node,
            mesh: mesh_id,
        });
    }
    Ok(scene)
}

fn convert_material(
    m: &tobj::Material,
    dir: &Path,
    scene: &mut Scene,
    textures: &mut HashMap<String, Option<usize>>,
) -> Result<Material> {
    let kd = m.diffuse.map(Vec3::from).unwrap_or(Vec3::splat(DEFAULT_KD));
    let ks = m.specular.map(Vec3::from).unwrap_or(Vec3::ZERO);
    let ke = m.emissive.map(Vec3::from).unwrap_or(Vec3::ZERO);
    let alpha = m.dissolve.unwrap_or(1.0).clamp(0.0, 1.0);
    let (specular_factor, specular_color) = if ks.max_element() > 0.0 {
        (1.0, ks / F0_DIELECTRIC)
    } else {
        (0.0, Vec3::ONE)
    };
    let ns = m.shininess.unwrap_or(0.0).max(0.0);
    let alpha_ggx = (2.0 / (ns + 2.0)).sqrt();
    let base_color_texture = match &m.diffuse_texture {
        Some(file) => {
            let file = file.trim().to_owned();
            let t = match textures.get(&file) {
                Some(t) => *t,
                None => {
                    let t = match load_image(&dir.join(&file), true) {
                        Ok(tex) => {
                            scene.textures.push(tex);
                            Some(scene.textures.len() - 1)
                        }
                        Err(e) => {
                            scene.warnings.push(Warning(format!(
                                "material \"{}\": texture not loaded: {e}",
                                m.name
                            )));
                            None
                        }
                    };
                    textures.insert(file, t);
                    t
                }
            };
            t.map(|texture| TextureRef { texture, uv_set: 0 })
        }
        None => None,
    };
    let mat = Material {
        name: m.name.clone(),
        base_color: Vec4::new(kd.x, kd.y, kd.z, alpha),
        base_color_texture,
        metallic: 0.0,
        roughness: alpha_ggx.sqrt(),
        emissive: ke,
        specular_factor,
        specular_color,
        alpha_mode: if alpha < 1.0 {
            AlphaMode::Blend
        } else {
            AlphaMode::Opaque
        },
        double_sided: true,
        ..Material::default()
    };
    if !(mat.base_color.is_finite() && mat.emissive.is_finite() && mat.specular_color.is_finite()) {
        return Err(SceneError::malformed(
            &scene.source,
            format!("material \"{}\"", m.name),
            "non-finite colour",
        ));
    }
    Ok(mat)
}
