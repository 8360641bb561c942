//! glTF 2.0 (`.gltf` with embedded or external buffers, `.glb`) through the `gltf` crate.

use std::collections::HashMap;
use std::path::Path;

use glam::{Mat4, Quat, Vec2, Vec3, Vec4};
use gltf::mesh::Mode;

use crate::anim::{Channel, Clip, Interpolation, Property};
use crate::error::{Result, SceneError};
use crate::model::{
    AlphaMode, Camera, Light, LightKind, LocalTransform, Material, Mesh, Node, Projection, Scene,
    Texture, TextureRef, Warning,
};
use crate::names::NameTable;
use crate::texture::{decode_srgb8, srgb_to_linear};

/// Extensions whose content this loader reads (the rest are reported as warnings).
const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_emissive_strength",
    "KHR_materials_specular",
    "KHR_materials_ior",
];

/// Loads a glTF 2.0 file from disk.
pub fn load(path: &Path) -> Result<Scene> {
    let bytes = std::fs::read(path).map_err(|e| SceneError::io(path, e))?;
    let base = path.parent().unwrap_or(Path::new("."));
    load_bytes(&bytes, path, Some(base))
}

/// Loads a glTF 2.0 document from memory; `base` resolves external URIs (none allowed
/// when `None`).
///
/// Never panics: a panic inside the `gltf` crate on malformed input (fuzzing found
/// one in its validator) becomes a [`SceneError::Malformed`].
pub fn load_bytes(bytes: &[u8], path: &Path, base: Option<&Path>) -> Result<Scene> {
    crate::guard(path, || load_unguarded(bytes, path, base))
}

fn load_unguarded(bytes: &[u8], path: &Path, base: Option<&Path>) -> Result<Scene> {
    let gerr = |e: gltf::Error| SceneError::Gltf {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let gltf::Gltf { document, blob } = gltf::Gltf::from_slice(bytes).map_err(gerr)?;
    let buffers = gltf::import_buffers(&document, base, blob).map_err(gerr)?;
    let mut loader = Loader {
        path,
        base,
        doc: &document,
        buffers: &buffers,
        scene: Scene {
            source: path.to_path_buf(),
            ..Scene::default()
        },
        textures: HashMap::new(),
        materials: HashMap::new(),
        meshes: HashMap::new(),
        node_map: HashMap::new(),
        names: NameTable::default(),
    };
    loader.check_extensions();
    loader.load_nodes()?;
    loader.load_animations()?;
    Ok(loader.scene)
}

struct Loader<'a> {
    path: &'a Path,
    base: Option<&'a Path>,
    doc: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    scene: Scene,
    /// (glTF image index, sRGB?) → our texture.
    textures: HashMap<(usize, bool), Option<usize>>,
    /// glTF material index (None = default material) → our material.
    materials: HashMap<Option<usize>, usize>,
    /// glTF mesh index → our mesh.
    meshes: HashMap<usize, usize>,
    /// glTF node index → our node.
    node_map: HashMap<usize, usize>,
    names: NameTable,
}

impl<'a> Loader<'a> {
    fn warn(&mut self, msg: String) {
        self.scene.warnings.push(Warning(msg));
    }

    fn malformed(&self, what: impl Into<String>, msg: impl Into<String>) -> SceneError {
        SceneError::malformed(self.path, what, msg)
    }

    fn check_extensions(&mut self) {
        let used: Vec<String> = self
            .doc
            .extensions_used()
            .filter(|e| !SUPPORTED_EXTENSIONS.contains(e))
            .map(str::to_owned)
            .collect();
        for e in used {
            let required = self.doc.extensions_required().any(|r| r == e);
            self.warn(format!(
                "extension {e}{} is not supported and was ignored",
                if required {
                    " (required by the file)"
                } else {
                    ""
                }
            ));
        }
    }

    fn load_nodes(&mut self) -> Result<()> {
        let roots: Vec<gltf::Node> = match self
            .doc
            .default_scene()
            .or_else(|| self.doc.scenes().next())
        {
            Some(s) => s.nodes().collect(),
            None => {
                // No scene: every node that is nobody's child is a root.
                let mut is_child = vec![false; self.doc.nodes().len()];
                for n in self.doc.nodes() {
                    for c in n.children() {
                        is_child[c.index()] = true;
                    }
                }
                self.doc.nodes().filter(|n| !is_child[n.index()]).collect()
            }
        };
        for r in roots {
            let id = self.load_node(&r, None)?;
            self.scene.roots.push(id);
        }
        Ok(())
    }

    fn load_node(&mut self, node: &gltf::Node, parent: Option<usize>) -> Result<usize> {
        if self.node_map.contains_key(&node.index()) {
            return Err(self.malformed(
                format!("node {}", node.index()),
                "appears twice in the hierarchy (the node graph must be a forest)",
            ));
        }
        let id = self.scene.nodes.len();
        self.node_map.insert(node.index(), id);
        let local = match node.transform() {
            gltf::scene::Transform::Matrix { matrix } => {
                LocalTransform::Matrix(Mat4::from_cols_array_2d(&matrix))
            }
            gltf::scene::Transform::Decomposed {
                translation,
                rotation,
                scale,
            } => LocalTransform::Trs {
                translation: Vec3::from(translation),
                rotation: Quat::from_array(rotation).normalize(),
                scale: Vec3::from(scale),
            },
        };
        if !local.matrix().is_finite() {
            return Err(self.malformed(format!("node {}", node.index()), "transform is not finite"));
        }
        let node_name = node
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("node[{}]", node.index()));
        self.scene.nodes.push(Node {
            name: node_name.clone(),
            parent,
            local,
            ..Node::default()
        });
        if node.skin().is_some() {
            self.warn(format!(
                "node \"{node_name}\": skinning is not supported; the mesh is drawn in its bind pose"
            ));
        }
        if let Some(mesh) = node.mesh() {
            let mesh_id = self.load_mesh(&mesh)?;
            self.scene.nodes[id].mesh = Some(mesh_id);
            let name = node
                .name()
                .or(mesh.name())
                .map(str::to_owned)
                .unwrap_or_else(|| format!("node[{}]/mesh[{}]", node.index(), mesh.index()));
            let name = self.names.unique(&name);
            self.scene.objects.push(crate::model::Object {
                name,
                node: id,
                mesh: mesh_id,
            });
        }
        if let Some(cam) = node.camera() {
            let projection = match cam.projection() {
                gltf::camera::Projection::Perspective(p) => Projection::Perspective {
                    yfov: p.yfov(),
                    aspect: p.aspect_ratio(),
                },
                gltf::camera::Projection::Orthographic(o) => Projection::Orthographic {
                    xmag: o.xmag(),
                    ymag: o.ymag(),
                },
            };
            let ok = match projection {
                Projection::Perspective { yfov, aspect } => {
                    yfov > 0.0 && yfov < std::f32::consts::PI && aspect.is_none_or(|a| a > 0.0)
                }
                Projection::Orthographic { xmag, ymag } => xmag != 0.0 && ymag != 0.0,
            };
            if !ok {
                return Err(self.malformed(
                    format!("camera {}", cam.index()),
                    "field of view or extent out of range",
                ));
            }
            let name = cam
                .name()
                .map(str::to_owned)
                .unwrap_or_else(|| node_name.clone());
            self.scene.nodes[id].camera = Some(self.scene.cameras.len());
            self.scene.cameras.push(Camera {
                name,
                projection,
                node: id,
            });
        }
        if let Some(light) = node.light() {
            use gltf::khr_lights_punctual::Kind;
            let kind = match light.kind() {
                Kind::Directional => LightKind::Directional,
                Kind::Point => LightKind::Point,
                Kind::Spot {
                    inner_cone_angle,
                    outer_cone_angle,
                } => LightKind::Spot {
                    inner_cone: inner_cone_angle,
                    outer_cone: outer_cone_angle,
                },
            };
            let name = light
                .name()
                .map(str::to_owned)
                .unwrap_or_else(|| node_name.clone());
            self.scene.nodes[id].light = Some(self.scene.lights.len());
            self.scene.lights.push(Light {
                name,
                kind,
                color: Vec3::from(light.color()),
                intensity: light.intensity(),
                range: light.range(),
                node: id,
            });
        }
        for child in node.children() {
            let c = self.load_node(&child, Some(id))?;
            self.scene.nodes[id].children.push(c);
        }
        Ok(id)
    }

    fn load_mesh(&mut self, mesh: &gltf::Mesh) -> Result<usize> {
        if let Some(&id) = self.meshes.get(&mesh.index()) {
            return Ok(id);
        }
        let mesh_name = mesh
            .name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("mesh[{}]", mesh.index()));
        let mut out = Mesh {
            name: mesh_name.clone(),
            ..Mesh::default()
        };
        let mut parts: Vec<Part> = Vec::new();
        for prim in mesh.primitives() {
            let what = format!("mesh \"{mesh_name}\" primitive {}", prim.index());
            if prim.morph_targets().len() > 0 {
                self.warn(format!(
                    "{what}: morph targets are not supported and were ignored"
                ));
            }
            let mode = prim.mode();
            if !matches!(
                mode,
                Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
            ) {
                self.warn(format!("{what}: {mode:?} primitives are not rendered"));
                continue;
            }
            for acc in prim.attributes().map(|(_, a)| a).chain(prim.indices()) {
                self.check_accessor(&acc, &what)?;
            }
            let reader = prim.reader(|b| self.buffers.get(b.index()).map(|d| d.0.as_slice()));
            let positions: Vec<Vec3> = reader
                .read_positions()
                .ok_or_else(|| self.malformed(&what, "has no readable POSITION attribute"))?
                .map(Vec3::from)
                .collect();
            let normals: Option<Vec<Vec3>> =
                reader.read_normals().map(|n| n.map(Vec3::from).collect());
            let uvs: Option<Vec<Vec2>> = reader
                .read_tex_coords(0)
                .map(|t| t.into_f32().map(Vec2::from).collect());
            let tangents: Option<Vec<Vec4>> =
                reader.read_tangents().map(|t| t.map(Vec4::from).collect());
            let n = positions.len() as u32;
            let indices: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None if prim.indices().is_some() => {
                    return Err(self.malformed(&what, "index accessor cannot be read"));
                }
                None => (0..n).collect(),
            };
            let tris = assemble(mode, &indices);
            let material = self.load_material(prim.material())?;
            parts.push(Part {
                positions,
                normals,
                uvs,
                tangents,
                tris,
                material,
                what,
            });
        }
        let complete = |f: &dyn Fn(&Part) -> bool| !parts.is_empty() && parts.iter().all(f);
        let with_normals = complete(&|p: &Part| {
            p.normals
                .as_ref()
                .is_some_and(|v| v.len() == p.positions.len())
        });
        let with_uvs =
            complete(&|p: &Part| p.uvs.as_ref().is_some_and(|v| v.len() == p.positions.len()));
        let with_tangents = complete(&|p: &Part| {
            p.tangents
                .as_ref()
                .is_some_and(|v| v.len() == p.positions.len())
        });
        out.normals = with_normals.then(Vec::new);
        out.uvs = with_uvs.then(Vec::new);
        out.tangents = with_tangents.then(Vec::new);
        for p in parts {
            let base = out.positions.len() as u32;
            let n = p.positions.len();
            if let Some(bad) = p.tris.iter().flatten().find(|&&i| i as usize >= n) {
                return Err(
                    self.malformed(&p.what, format!("index {bad} out of range ({n} vertices)"))
                );
            }
            if p.positions.iter().any(|v| !v.is_finite()) {
                return Err(self.malformed(&p.what, "POSITION holds a non-finite value"));
            }
            extend_some(&mut out.normals, p.normals);
            extend_some(&mut out.uvs, p.uvs);
            extend_some(&mut out.tangents, p.tangents);
            out.positions.extend(p.positions);
            out.triangles
                .extend(p.tris.iter().map(|t| t.map(|i| i + base)));
            out.triangle_materials
                .extend(std::iter::repeat_n(p.material, p.tris.len()));
        }
        if out.sanitize_normals() {
            self.warn(format!(
                "mesh \"{mesh_name}\": some normals are zero or not finite; using face normals"
            ));
        }
        out.validate(self.scene.materials.len())
            .map_err(|m| self.malformed(format!("mesh \"{mesh_name}\""), m))?;
        let id = self.scene.meshes.len();
        self.scene.meshes.push(out);
        self.meshes.insert(mesh.index(), id);
        Ok(id)
    }

    /// Bounds-checks an accessor against its buffer view and buffer, so that a truncated
    /// or lying file is an error rather than a short read.
    fn check_accessor(&self, acc: &gltf::Accessor, what: &str) -> Result<()> {
        if acc.count() == 0 {
            return Err(self.malformed(what, format!("accessor {} has count 0", acc.index())));
        }
        if acc.sparse().is_some() {
            return Ok(());
        }
        let Some(view) = acc.view() else {
            return Ok(());
        };
        let elem = acc.size();
        let stride = view.stride().unwrap_or(elem);
        let need = acc
            .offset()
            .checked_add(stride.saturating_mul(acc.count() - 1))
            .and_then(|x| x.checked_add(elem));
        let buffer_len = self
            .buffers
            .get(view.buffer().index())
            .map_or(0, |b| b.len());
        let view_end = view.offset().checked_add(view.length());
        match (need, view_end) {
            (Some(need), Some(end)) if need <= view.length() && end <= buffer_len => Ok(()),
            _ => Err(self.malformed(
                what,
                format!(
                    "accessor {} reaches past the end of buffer view {} or its buffer",
                    acc.index(),
                    view.index()
                ),
            )),
        }
    }

    fn load_material(&mut self, m: gltf::Material) -> Result<usize> {
        if let Some(&id) = self.materials.get(&m.index()) {
            return Ok(id);
        }
        let pbr = m.pbr_metallic_roughness();
        let name = m
            .name()
            .map(str::to_owned)
            .or_else(|| m.index().map(|i| format!("material[{i}]")))
            .unwrap_or_else(|| "default".into());
        let strength = m.emissive_strength().unwrap_or(1.0);
        let (specular_factor, specular_color) = match m.specular() {
            Some(s) => {
                if s.specular_texture().is_some() || s.specular_color_texture().is_some() {
                    self.warn(format!(
                        "material \"{name}\": specular textures are ignored"
                    ));
                }
                (s.specular_factor(), Vec3::from(s.specular_color_factor()))
            }
            None => (1.0, Vec3::ONE),
        };
        if m.normal_texture().is_some() {
            self.warn(format!("material \"{name}\": normal maps are ignored"));
        }
        let base_color_texture = self.texture_ref(pbr.base_color_texture(), true, &name);
        let metallic_roughness_texture =
            self.texture_ref(pbr.metallic_roughness_texture(), false, &name);
        let emissive_texture = self.texture_ref(m.emissive_texture(), true, &name);
        let mat = Material {
            name,
            base_color: Vec4::from(pbr.base_color_factor()),
            base_color_texture,
            metallic: pbr.metallic_factor().clamp(0.0, 1.0),
            roughness: pbr.roughness_factor().clamp(0.0, 1.0),
            metallic_roughness_texture,
            emissive: Vec3::from(m.emissive_factor()) * strength,
            emissive_texture,
            specular_factor,
            specular_color,
            ior: m.ior().unwrap_or(1.5),
            alpha_mode: match m.alpha_mode() {
                gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
                gltf::material::AlphaMode::Mask => AlphaMode::Mask,
                gltf::material::AlphaMode::Blend => AlphaMode::Blend,
            },
            alpha_cutoff: m.alpha_cutoff().unwrap_or(0.5),
            double_sided: m.double_sided(),
        };
        let finite = mat.base_color.is_finite()
            && mat.emissive.is_finite()
            && mat.metallic.is_finite()
            && mat.roughness.is_finite()
            && mat.specular_factor.is_finite();
        if !finite {
            return Err(self.malformed(format!("material \"{}\"", mat.name), "non-finite factor"));
        }
        let id = self.scene.materials.len();
        self.scene.materials.push(mat);
        self.materials.insert(m.index(), id);
        Ok(id)
    }

    fn texture_ref(
        &mut self,
        info: Option<gltf::texture::Info>,
        srgb: bool,
        material: &str,
    ) -> Option<TextureRef> {
        let info = info?;
        if info.tex_coord() != 0 {
            self.warn(format!(
                "material \"{material}\": texture uses TEXCOORD_{}; only set 0 is loaded",
                info.tex_coord()
            ));
            return None;
        }
        let image = info.texture().source();
        let key = (image.index(), srgb);
        if let Some(&t) = self.textures.get(&key) {
            return t.map(|texture| TextureRef { texture, uv_set: 0 });
        }
        let decoded = gltf::image::Data::from_source(image.source(), self.base, self.buffers);
        let t = match decoded {
            Ok(data) => match convert_image(&data, srgb) {
                Some(texels) => {
                    let id = self.scene.textures.len();
                    self.scene.textures.push(Texture {
                        name: image
                            .name()
                            .map(str::to_owned)
                            .unwrap_or_else(|| format!("image[{}]", image.index())),
                        width: data.width,
                        height: data.height,
                        texels,
                    });
                    Some(id)
                }
                None => {
                    self.warn(format!("image {}: unsupported pixel format", image.index()));
                    None
                }
            },
            Err(e) => {
                self.warn(format!(
                    "image {}: cannot be decoded ({e}); material \"{material}\" uses its factor only",
                    image.index()
                ));
                None
            }
        };
        self.textures.insert(key, t);
        t.map(|texture| TextureRef { texture, uv_set: 0 })
    }

    fn load_animations(&mut self) -> Result<()> {
        for anim in self.doc.animations() {
            let clip_name = anim
                .name()
                .map(str::to_owned)
                .unwrap_or_else(|| format!("animation[{}]", anim.index()));
            let mut channels = Vec::new();
            for ch in anim.channels() {
                let what = format!("animation \"{clip_name}\" channel {}", ch.index());
                let target = ch.target();
                let Some(&node) = self.node_map.get(&target.node().index()) else {
                    continue; // Node outside the loaded scene.
                };
                let property = match target.property() {
                    gltf::animation::Property::Translation => Property::Translation,
                    gltf::animation::Property::Rotation => Property::Rotation,
                    gltf::animation::Property::Scale => Property::Scale,
                    gltf::animation::Property::MorphTargetWeights => {
                        self.warn(format!("{what}: morph-target weights are not supported"));
                        continue;
                    }
                };
                let sampler = ch.sampler();
                self.check_accessor(&sampler.input(), &what)?;
                self.check_accessor(&sampler.output(), &what)?;
                let interpolation = match sampler.interpolation() {
                    gltf::animation::Interpolation::Linear => Interpolation::Linear,
                    gltf::animation::Interpolation::Step => Interpolation::Step,
                    gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
                };
                let reader = ch.reader(|b| self.buffers.get(b.index()).map(|d| d.0.as_slice()));
                let times: Vec<f32> = reader
                    .read_inputs()
                    .ok_or_else(|| self.malformed(&what, "key times cannot be read"))?
                    .collect();
                use gltf::animation::util::ReadOutputs;
                let values: Vec<Vec4> = match reader.read_outputs() {
                    Some(ReadOutputs::Translations(it)) | Some(ReadOutputs::Scales(it)) => {
                        it.map(|v| Vec3::from(v).extend(0.0)).collect()
                    }
                    Some(ReadOutputs::Rotations(it)) => it.into_f32().map(Vec4::from).collect(),
                    _ => return Err(self.malformed(&what, "key values cannot be read")),
                };
                let channel = Channel {
                    node,
                    property,
                    interpolation,
                    times,
                    values,
                };
                channel.validate().map_err(|m| self.malformed(&what, m))?;
                if let LocalTransform::Matrix(m) = self.scene.nodes[node].local {
                    // glTF forbids animating matrix nodes; decompose rather than fail.
                    let (scale, rotation, translation) = m.to_scale_rotation_translation();
                    self.scene.nodes[node].local = LocalTransform::Trs {
                        translation,
                        rotation,
                        scale,
                    };
                    let name = self.scene.nodes[node].name.clone();
                    self.warn(format!(
                        "node \"{name}\" has a matrix but is animated; the matrix was decomposed"
                    ));
                }
                channels.push(channel);
            }
            self.scene.clips.push(Clip::new(clip_name, channels));
        }
        Ok(())
    }
}

/// One glTF primitive, read but not yet merged into its mesh.
struct Part {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    uvs: Option<Vec<Vec2>>,
    tangents: Option<Vec<Vec4>>,
    tris: Vec<[u32; 3]>,
    material: usize,
    what: String,
}

/// Appends an attribute when the mesh keeps it (every primitive has it).
fn extend_some<T>(dst: &mut Option<Vec<T>>, src: Option<Vec<T>>) {
    if let (Some(d), Some(s)) = (dst.as_mut(), src) {
        d.extend(s);
    }
}

/// Triangles from an index list in the given topology (degenerate triangles dropped).
fn assemble(mode: Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    let tris: Vec<[u32; 3]> = match mode {
        Mode::TriangleStrip => (2..idx.len())
            .map(|i| {
                if i % 2 == 0 {
                    [idx[i - 2], idx[i - 1], idx[i]]
                } else {
                    [idx[i - 1], idx[i - 2], idx[i]]
                }
            })
            .collect(),
        Mode::TriangleFan => (2..idx.len())
            .map(|i| [idx[0], idx[i - 1], idx[i]])
            .collect(),
        _ => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    };
    tris.into_iter()
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect()
}

/// Decoded glTF image → linear RGBA texels (`srgb` for colour textures).
fn convert_image(data: &gltf::image::Data, srgb: bool) -> Option<Vec<Vec4>> {
    use gltf::image::Format::*;
    let (channels, bytes): (usize, usize) = match data.format {
        R8 => (1, 1),
        R8G8 => (2, 1),
        R8G8B8 => (3, 1),
        R8G8B8A8 => (4, 1),
        R16 => (1, 2),
        R16G16 => (2, 2),
        R16G16B16 => (3, 2),
        R16G16B16A16 => (4, 2),
        R32G32B32FLOAT => (3, 4),
        R32G32B32A32FLOAT => (4, 4),
    };
    let px = channels * bytes;
    let count = data.width as usize * data.height as usize;
    if data.pixels.len() < count * px {
        return None;
    }
    let lut = decode_srgb8();
    let read = |chunk: &[u8], c: usize, is_alpha: bool| -> f32 {
        let b = &chunk[c * bytes..(c + 1) * bytes];
        match bytes {
            1 if srgb && !is_alpha => lut[b[0] as usize],
            1 => b[0] as f32 / 255.0,
            2 => {
                let v = u16::from_le_bytes([b[0], b[1]]) as f32 / 65535.0;
                if srgb && !is_alpha {
                    srgb_to_linear(v)
                } else {
                    v
                }
            }
            _ => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        }
    };
    Some(
        data.pixels
            .chunks_exact(px)
            .take(count)
            .map(|ch| match channels {
                1 => {
                    let v = read(ch, 0, false);
                    Vec4::new(v, v, v, 1.0)
                }
                2 => {
                    let v = read(ch, 0, false);
                    Vec4::new(v, v, v, read(ch, 1, true))
                }
                3 => Vec4::new(
                    read(ch, 0, false),
                    read(ch, 1, false),
                    read(ch, 2, false),
                    1.0,
                ),
                _ => Vec4::new(
                    read(ch, 0, false),
                    read(ch, 1, false),
                    read(ch, 2, false),
                    read(ch, 3, true),
                ),
            })
            .collect(),
    )
}
