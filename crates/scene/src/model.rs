//! The scene model: meshes, materials, textures, nodes, objects, cameras, lights and the
//! environment, independent of the file format they came from.

use glam::{Mat4, Quat, Vec2, Vec3, Vec4};
use std::path::PathBuf;

use crate::anim::Clip;

/// Index of a mesh in [`Scene::meshes`].
pub type MeshId = usize;
/// Index of a material in [`Scene::materials`].
pub type MaterialId = usize;
/// Index of a texture in [`Scene::textures`].
pub type TextureId = usize;
/// Index of a node in [`Scene::nodes`].
pub type NodeId = usize;
/// Index of an object (a task-level entity) in [`Scene::objects`].
pub type ObjectId = usize;

/// An indexed triangle mesh in its own (object) space.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Name from the source file (glTF mesh name, OBJ object/group name).
    pub name: String,
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Per-vertex shading normals, unit length, or `None` when the file has none: the
    /// renderer then uses each triangle's geometric normal, which is exactly the flat
    /// shading the glTF 2.0 specification asks for when normals are missing.
    pub normals: Option<Vec<Vec3>>,
    /// Texture coordinates of set 0, if any.
    pub uvs: Option<Vec<Vec2>>,
    /// Tangents (xyz, w = bitangent sign), if the file has them.
    pub tangents: Option<Vec<Vec4>>,
    /// Triangles as vertex indices; every index is `< positions.len()` (checked on load).
    pub triangles: Vec<[u32; 3]>,
    /// Material of each triangle (same length as `triangles`).
    pub triangle_materials: Vec<MaterialId>,
}

impl Mesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Object-space bounding box `(min, max)`; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self.positions.iter();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))))
    }

    /// Checks the invariants the renderer relies on: indices in range, finite positions,
    /// attribute arrays as long as the position array, one material per triangle.
    pub fn validate(&self, materials: usize) -> Result<(), String> {
        let n = self.positions.len();
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!("vertex {i} has a non-finite position"));
        }
        if let Some(nrm) = &self.normals {
            if nrm.len() != n {
                return Err(format!("{} normals for {n} vertices", nrm.len()));
            }
        }
        if let Some(uv) = &self.uvs {
            if uv.len() != n {
                return Err(format!("{} texture coordinates for {n} vertices", uv.len()));
            }
        }
        if let Some(t) = &self.tangents {
            if t.len() != n {
                return Err(format!("{} tangents for {n} vertices", t.len()));
            }
        }
        if let Some((t, tri)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, tri)| tri.iter().any(|&i| i as usize >= n))
        {
            return Err(format!(
                "triangle {t} refers to vertex {} but the mesh has {n} vertices",
                tri.iter().max().copied().unwrap_or(0)
            ));
        }
        if self.triangle_materials.len() != self.triangles.len() {
            return Err("one material per triangle expected".into());
        }
        if let Some(m) = self.triangle_materials.iter().find(|&&m| m >= materials) {
            return Err(format!(
                "material {m} does not exist ({materials} materials)"
            ));
        }
        Ok(())
    }

    /// Replaces non-finite or zero-length shading normals with `None`-equivalent handling:
    /// the normal array is dropped entirely when any normal is unusable, so the renderer
    /// falls back to geometric normals rather than shading with garbage.
    pub(crate) fn sanitize_normals(&mut self) -> bool {
        let bad = self.normals.as_ref().is_some_and(|n| {
            n.iter()
                .any(|v| !v.is_finite() || v.length_squared() < 1e-12)
        });
        if bad {
            self.normals = None;
        } else if let Some(n) = &mut self.normals {
            for v in n.iter_mut() {
                *v = v.normalize();
            }
        }
        bad
    }
}

/// How a material's alpha is interpreted (glTF `alphaMode`); recorded, the path tracer
/// treats every surface as opaque for now.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum AlphaMode {
    /// Alpha ignored.
    #[default]
    Opaque,
    /// Alpha compared with a cut-off.
    Mask,
    /// Alpha blended.
    Blend,
}

/// A reference from a material to a texture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    /// The texture.
    pub texture: TextureId,
    /// Which texture-coordinate set it reads (only set 0 is loaded; others warn).
    pub uv_set: u32,
}

/// The glTF 2.0 metallic-roughness material, with the extensions this project reads.
/// OBJ materials are mapped onto it (see [`crate::obj_load`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name from the file.
    pub name: String,
    /// Linear base colour and alpha (glTF `baseColorFactor`).
    pub base_color: Vec4,
    /// Base-colour texture (sRGB-encoded in the file, stored linear).
    pub base_color_texture: Option<TextureRef>,
    /// Metalness in [0, 1].
    pub metallic: f32,
    /// Perceptual roughness in [0, 1] (GGX α = roughness²).
    pub roughness: f32,
    /// Metallic (blue) / roughness (green) texture.
    pub metallic_roughness_texture: Option<TextureRef>,
    /// Emitted radiance in W·sr⁻¹·m⁻² (glTF `emissiveFactor` × `KHR_materials_emissive_strength`).
    pub emissive: Vec3,
    /// Emissive texture (sRGB, stored linear), multiplied with `emissive`.
    pub emissive_texture: Option<TextureRef>,
    /// `KHR_materials_specular` `specularFactor`: scales the dielectric specular lobe;
    /// 0 makes the surface purely Lambertian. Default 1.
    pub specular_factor: f32,
    /// `KHR_materials_specular` `specularColorFactor`. Default white.
    pub specular_color: Vec3,
    /// Index of refraction (`KHR_materials_ior`), default 1.5.
    pub ior: f32,
    /// Alpha mode.
    pub alpha_mode: AlphaMode,
    /// Alpha cut-off for [`AlphaMode::Mask`].
    pub alpha_cutoff: f32,
    /// Whether back faces are shaded (glTF `doubleSided`).
    pub double_sided: bool,
}

impl Default for Material {
    /// The glTF 2.0 default material: white, fully metallic and rough, as the
    /// specification defines it for primitives without a material.
    fn default() -> Self {
        Self {
            name: "default".into(),
            base_color: Vec4::ONE,
            base_color_texture: None,
            metallic: 1.0,
            roughness: 1.0,
            metallic_roughness_texture: None,
            emissive: Vec3::ZERO,
            emissive_texture: None,
            specular_factor: 1.0,
            specular_color: Vec3::ONE,
            ior: 1.5,
            alpha_mode: AlphaMode::Opaque,
            alpha_cutoff: 0.5,
            double_sided: false,
        }
    }
}

impl Material {
    /// A plain diffuse (Lambertian) material of the given linear colour.
    pub fn diffuse(name: &str, color: Vec3) -> Self {
        Self {
            name: name.into(),
            base_color: color.extend(1.0),
            metallic: 0.0,
            roughness: 1.0,
            specular_factor: 0.0,
            double_sided: true,
            ..Self::default()
        }
    }

    /// A dielectric with a GGX specular lobe of the given roughness over a diffuse base.
    pub fn glossy(name: &str, color: Vec3, roughness: f32) -> Self {
        Self {
            roughness,
            specular_factor: 1.0,
            ..Self::diffuse(name, color)
        }
    }

    /// A black, one-sided surface emitting `radiance` (W·sr⁻¹·m⁻²) from its front face.
    pub fn emitter(name: &str, radiance: Vec3) -> Self {
        Self {
            emissive: radiance,
            double_sided: false,
            ..Self::diffuse(name, Vec3::ZERO)
        }
    }

    /// Whether the material emits light (non-zero emissive radiance).
    pub fn is_emissive(&self) -> bool {
        self.emissive.max_element() > 0.0
    }
}

/// A decoded texture: linear RGBA float texels, row 0 at the top (as in the image file).
#[derive(Clone, Debug)]
pub struct Texture {
    /// Name or source path.
    pub name: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width × height` texels, row-major, linear.
    pub texels: Vec<Vec4>,
}

impl Texture {
    /// Bilinear lookup with repeat wrapping; `uv` in glTF convention (v down).
    pub fn sample_bilinear(&self, uv: Vec2) -> Vec4 {
        if self.texels.is_empty() {
            return Vec4::ONE;
        }
        let (w, h) = (self.width as i64, self.height as i64);
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at = |xi: i64, yi: i64| {
            let xi = xi.rem_euclid(w) as usize;
            let yi = yi.rem_euclid(h) as usize;
            self.texels[yi * self.width as usize + xi]
        };
        let (xi, yi) = (x0 as i64, y0 as i64);
        let top = at(xi, yi).lerp(at(xi + 1, yi), fx);
        let bottom = at(xi, yi + 1).lerp(at(xi + 1, yi + 1), fx);
        top.lerp(bottom, fy)
    }
}

/// A node's local transform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LocalTransform {
    /// Translation, rotation, scale (animatable).
    Trs {
        /// Translation.
        translation: Vec3,
        /// Rotation (unit quaternion).
        rotation: Quat,
        /// Scale.
        scale: Vec3,
    },
    /// A fixed matrix (glTF `matrix`; not animatable).
    Matrix(Mat4),
}

impl Default for LocalTransform {
    fn default() -> Self {
        Self::Trs {
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
        }
    }
}

impl LocalTransform {
    /// The transform as a matrix.
    pub fn matrix(&self) -> Mat4 {
        match *self {
            Self::Trs {
                translation,
                rotation,
                scale,
            } => Mat4::from_scale_rotation_translation(scale, rotation, translation),
            Self::Matrix(m) => m,
        }
    }
}

/// A node of the scene hierarchy.
#[derive(Clone, Debug, Default)]
pub struct Node {
    /// Name (from the file, or generated).
    pub name: String,
    /// Parent node, `None` for a root.
    pub parent: Option<NodeId>,
    /// Child nodes.
    pub children: Vec<NodeId>,
    /// Local transform relative to the parent.
    pub local: LocalTransform,
    /// Mesh drawn at this node, if any.
    pub mesh: Option<MeshId>,
    /// Camera at this node, if any.
    pub camera: Option<usize>,
    /// Light at this node, if any.
    pub light: Option<usize>,
}

/// A task-level entity: one placement of a mesh, with the stable, unique, human-readable
/// name a task file refers to.
#[derive(Clone, Debug)]
pub struct Object {
    /// Unique name.
    pub name: String,
    /// The node that places it.
    pub node: NodeId,
    /// Its mesh.
    pub mesh: MeshId,
}

/// Camera projection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Perspective with vertical field of view `yfov` (radians); `aspect` = width/height if
    /// the file fixes it (otherwise the image's).
    Perspective {
        /// Vertical field of view in radians.
        yfov: f32,
        /// Aspect ratio, if given.
        aspect: Option<f32>,
    },
    /// Orthographic with half extents (recorded; rendered as perspective is not possible,
    /// the tracer supports it directly).
    Orthographic {
        /// Half width of the view volume.
        xmag: f32,
        /// Half height of the view volume.
        ymag: f32,
    },
}

/// A camera attached to a node; it looks down its node's −Z with +Y up (glTF convention).
#[derive(Clone, Debug)]
pub struct Camera {
    /// Name.
    pub name: String,
    /// Projection.
    pub projection: Projection,
    /// Node carrying it.
    pub node: NodeId,
}

/// Kind of a punctual light (`KHR_lights_punctual`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Point light; `intensity` in candela (lm/sr).
    Point,
    /// Spot light with cone angles in radians; `intensity` in candela.
    Spot {
        /// Angle where the falloff starts.
        inner_cone: f32,
        /// Angle where the light reaches zero.
        outer_cone: f32,
    },
    /// Directional light along the node's −Z; `intensity` in lux (lm/m²).
    Directional,
}

/// A punctual light attached to a node (position = node origin, direction = node −Z).
#[derive(Clone, Debug)]
pub struct Light {
    /// Name.
    pub name: String,
    /// Kind.
    pub kind: LightKind,
    /// Linear RGB colour.
    pub color: Vec3,
    /// Intensity in the unit of its kind (candela or lux).
    pub intensity: f32,
    /// Range cut-off, if any (glTF `range`, metres).
    pub range: Option<f32>,
    /// Node carrying it.
    pub node: NodeId,
}

/// An equirectangular environment image (latitude-longitude, +Y up).
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    /// Source path.
    pub path: PathBuf,
    /// The texels (linear radiance).
    pub texture: Texture,
    /// Radiance multiplier.
    pub intensity: f32,
    /// Rotation about +Y in radians.
    pub rotation: f32,
}

/// Light arriving from infinitely far away.
#[derive(Clone, Debug, Default)]
pub enum Environment {
    /// Black.
    #[default]
    None,
    /// Constant radiance from every direction.
    Constant(Vec3),
    /// An equirectangular radiance map.
    Map(Box<EnvironmentMap>),
}

/// A problem that did not stop loading: something recorded but not supported.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Warning(pub String);

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// A whole scene: everything loaded from one file (plus what a shot adds).
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Where it came from.
    pub source: PathBuf,
    /// Meshes in object space.
    pub meshes: Vec<Mesh>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Textures.
    pub textures: Vec<Texture>,
    /// The node hierarchy.
    pub nodes: Vec<Node>,
    /// Root nodes.
    pub roots: Vec<NodeId>,
    /// Task-level entities (mesh placements), uniquely named.
    pub objects: Vec<Object>,
    /// Cameras.
    pub cameras: Vec<Camera>,
    /// Punctual lights.
    pub lights: Vec<Light>,
    /// Environment light.
    pub environment: Environment,
    /// Animation clips.
    pub clips: Vec<Clip>,
    /// What was ignored while loading.
    pub warnings: Vec<Warning>,
}
