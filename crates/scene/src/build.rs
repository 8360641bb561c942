//! Building and composing scenes in code: adding meshes and objects, and placing one
//! loaded scene inside another (the shot file's `[[instances]]`).

use glam::{Mat4, Quat, Vec3};

use crate::model::{
    Camera, LocalTransform, Material, MaterialId, Mesh, MeshId, Node, NodeId, Object, ObjectId,
    Projection, Scene,
};
use crate::names::NameTable;

/// Where the parts of a scene placed with [`Scene::add_scene`] landed, so that the same
/// model can be placed again sharing its meshes, materials and textures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Placed {
    /// Offset of the placed scene's meshes.
    pub mesh_offset: usize,
    /// Offset of its materials.
    pub material_offset: usize,
    /// Offset of its textures.
    pub texture_offset: usize,
}

impl Scene {
    /// Adds a material and returns its id.
    pub fn add_material(&mut self, m: Material) -> MaterialId {
        self.materials.push(m);
        self.materials.len() - 1
    }

    /// Adds a mesh and returns its id.
    pub fn add_mesh(&mut self, m: Mesh) -> MeshId {
        self.meshes.push(m);
        self.meshes.len() - 1
    }

    fn names(&self) -> NameTable {
        NameTable::with_names(self.objects.iter().map(|o| o.name.as_str()))
    }

    /// Adds a root node.
    pub fn add_root_node(&mut self, name: &str, local: LocalTransform) -> NodeId {
        let id = self.nodes.len();
        self.nodes.push(Node {
            name: name.into(),
            local,
            ..Node::default()
        });
        self.roots.push(id);
        id
    }

    /// Places `mesh` as a new object under a new root node; the name is made unique.
    pub fn add_object(&mut self, name: &str, mesh: MeshId, local: LocalTransform) -> ObjectId {
        let name = self.names().unique(name);
        let node = self.add_root_node(&name, local);
        self.nodes[node].mesh = Some(mesh);
        self.objects.push(Object { name, node, mesh });
        self.objects.len() - 1
    }

    /// Adds a perspective camera at a fixed place.
    pub fn add_camera(&mut self, name: &str, camera_to_world: Mat4, yfov: f32) -> usize {
        let (scale, rotation, translation) = camera_to_world.to_scale_rotation_translation();
        let node = self.add_root_node(
            name,
            LocalTransform::Trs {
                translation,
                rotation,
                scale,
            },
        );
        let id = self.cameras.len();
        self.nodes[node].camera = Some(id);
        self.cameras.push(Camera {
            name: name.into(),
            projection: Projection::Perspective { yfov, aspect: None },
            node,
        });
        id
    }

    /// Places all of `other` (its node hierarchy, objects, cameras, lights and clips)
    /// under a new root node with transform `local`. Object names become
    /// `prefix/name`, or just `prefix` when `other` has exactly one object. With
    /// `reuse = Some(p)` (from an earlier placement of the same `other`), meshes,
    /// materials and textures are shared rather than copied.
    pub fn add_scene(
        &mut self,
        other: &Scene,
        prefix: &str,
        local: LocalTransform,
        reuse: Option<Placed>,
    ) -> Placed {
        let placed = reuse.unwrap_or_else(|| {
            let p = Placed {
                mesh_offset: self.meshes.len(),
                material_offset: self.materials.len(),
                texture_offset: self.textures.len(),
            };
            let shift = |t: &mut Option<crate::model::TextureRef>| {
                if let Some(t) = t {
                    t.texture += p.texture_offset;
                }
            };
            self.textures.extend(other.textures.iter().cloned());
            self.materials
                .extend(other.materials.iter().cloned().map(|mut m| {
                    shift(&mut m.base_color_texture);
                    shift(&mut m.metallic_roughness_texture);
                    shift(&mut m.emissive_texture);
                    m
                }));
            self.meshes
                .extend(other.meshes.iter().cloned().map(|mut m| {
                    for id in &mut m.triangle_materials {
                        *id += p.material_offset;
                    }
                    m
                }));
            p
        });
        let root = self.add_root_node(prefix, local);
        let node_offset = self.nodes.len();
        let light_offset = self.lights.len();
        let camera_offset = self.cameras.len();
        for n in &other.nodes {
            self.nodes.push(Node {
                name: format!("{prefix}/{}", n.name),
                parent: Some(n.parent.map_or(root, |p| p + node_offset)),
                children: n.children.iter().map(|c| c + node_offset).collect(),
                local: n.local,
                mesh: n.mesh.map(|m| m + placed.mesh_offset),
                camera: n.camera.map(|c| c + camera_offset),
                light: n.light.map(|l| l + light_offset),
            });
        }
        self.nodes[root]
            .children
            .extend(other.roots.iter().map(|r| r + node_offset));
        let mut names = self.names();
        let single = other.objects.len() == 1;
        for o in &other.objects {
            let base = if single {
                prefix.to_owned()
            } else {
                format!("{prefix}/{}", o.name)
            };
            self.objects.push(Object {
                name: names.unique(&base),
                node: o.node + node_offset,
                mesh: o.mesh + placed.mesh_offset,
            });
        }
        self.cameras.extend(other.cameras.iter().map(|c| Camera {
            name: format!("{prefix}/{}", c.name),
            projection: c.projection,
            node: c.node + node_offset,
        }));
        self.lights.extend(other.lights.iter().map(|l| {
            let mut l = l.clone();
            l.name = format!("{prefix}/{}", l.name);
            l.node += node_offset;
            l
        }));
        self.clips.extend(other.clips.iter().map(|c| {
            let mut c = c.clone();
            c.name = format!("{prefix}/{}", c.name);
            for ch in &mut c.channels {
                ch.node += node_offset;
            }
            c
        }));
        self.warnings.extend(
            other
                .warnings
                .iter()
                .map(|w| crate::model::Warning(format!("{prefix}: {}", w.0))),
        );
        placed
    }
}

/// A TRS transform from translation, Euler angles in degrees (applied X, then Y, then Z)
/// and per-axis scale.
pub fn trs(translate: Vec3, rotate_deg: Vec3, scale: Vec3) -> LocalTransform {
    let r = rotate_deg * (std::f32::consts::PI / 180.0);
    LocalTransform::Trs {
        translation: translate,
        rotation: Quat::from_euler(glam::EulerRot::ZYX, r.z, r.y, r.x),
        scale,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::cuboid;

    #[test]
    fn placing_twice_shares_meshes_and_names_uniquely() {
        let mut part = Scene::default();
        let m = part.add_material(Material::diffuse("grey", Vec3::splat(0.5)));
        let mesh = part.add_mesh(cuboid("box", Vec3::ONE, m));
        part.add_object("box", mesh, LocalTransform::default());

        let mut s = Scene::default();
        let p = s.add_scene(&part, "teapot", trs(Vec3::X, Vec3::ZERO, Vec3::ONE), None);
        let p2 = s.add_scene(
            &part,
            "teapot",
            trs(Vec3::Y, Vec3::ZERO, Vec3::ONE),
            Some(p),
        );
        assert_eq!(p, p2);
        assert_eq!(s.meshes.len(), 1);
        let names: Vec<_> = s.objects.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["teapot", "teapot#2"]);
        let at = s.at(0.0, 0.0);
        assert_eq!(at.instances[0].transform.w_axis.truncate(), Vec3::X);
        assert_eq!(at.instances[1].transform.w_axis.truncate(), Vec3::Y);
    }

    #[test]
    fn euler_order_is_x_then_y_then_z() {
        // Rotating +Y by 90° about X gives +Z; then 90° about Y turns +Z into +X.
        let t = trs(Vec3::ZERO, Vec3::new(90.0, 90.0, 0.0), Vec3::ONE).matrix();
        let v = t.transform_vector3(Vec3::Y);
        assert!((v - Vec3::X).length() < 1e-5, "{v}");
    }
}
