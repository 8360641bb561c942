//! The scene at a time t: animated node transforms flattened into instances, cameras and
//! lights placed in the world, and emissive triangles with their power.

use glam::{Mat4, Vec3};

use crate::anim::Trs;
use crate::model::{LightKind, LocalTransform, MeshId, ObjectId, Projection, Scene};

/// One placement of a mesh at a time t, as a renderer consumes it: the per-mesh
/// acceleration structure is built once, instances are re-placed every frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Instance {
    /// The task-level entity it belongs to.
    pub object: ObjectId,
    /// The mesh it places.
    pub mesh: MeshId,
    /// Object space → world space at t.
    pub transform: Mat4,
    /// Object space → world space at t − Δt (for motion vectors).
    pub prev_transform: Mat4,
}

/// A camera placed in the world at t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraView {
    /// Camera space → world space (camera looks down −Z, +Y up).
    pub camera_to_world: Mat4,
    /// Projection.
    pub projection: Projection,
}

impl CameraView {
    /// A perspective camera at `eye` looking at `target` with vertical field of view
    /// `yfov` (radians). Returns `None` when eye and target coincide or `up` is parallel
    /// to the view direction.
    pub fn look_at(eye: Vec3, target: Vec3, up: Vec3, yfov: f32) -> Option<Self> {
        let dir = target - eye;
        if dir.length_squared() < 1e-12 || dir.cross(up).length_squared() < 1e-12 {
            return None;
        }
        let f = dir.normalize();
        let r = f.cross(up).normalize();
        let u = r.cross(f);
        Some(Self {
            camera_to_world: Mat4::from_cols(
                r.extend(0.0),
                u.extend(0.0),
                (-f).extend(0.0),
                eye.extend(1.0),
            ),
            projection: Projection::Perspective { yfov, aspect: None },
        })
    }

    /// Camera position in world space.
    pub fn eye(&self) -> Vec3 {
        self.camera_to_world.w_axis.truncate()
    }

    /// Unit view direction in world space.
    pub fn forward(&self) -> Vec3 {
        (-self.camera_to_world.z_axis.truncate()).normalize()
    }
}

/// A punctual light placed in the world at t.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedLight {
    /// Index into [`Scene::lights`].
    pub light: usize,
    /// Kind.
    pub kind: LightKind,
    /// Linear RGB colour × intensity (candela for point/spot, lux for directional).
    pub intensity: Vec3,
    /// Range cut-off.
    pub range: Option<f32>,
    /// Position (unused for directional lights).
    pub position: Vec3,
    /// Unit direction the light shines in (node −Z).
    pub direction: Vec3,
}

/// An emissive triangle of an instance, in world space at t, with its emitted power, for
/// light selection proportional to power.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emitter {
    /// Index into [`SceneAt::instances`].
    pub instance: usize,
    /// Triangle index within the instance's mesh.
    pub triangle: usize,
    /// Emitted radiance (W·sr⁻¹·m⁻²; the material's factor, textures not included).
    pub radiance: Vec3,
    /// World-space area in m² (scene units²).
    pub area: f32,
    /// Power π · area · luminance(radiance) (one side; doubled for double-sided).
    pub power: f32,
}

/// Everything a renderer needs of the scene at one time.
#[derive(Clone, Debug)]
pub struct SceneAt {
    /// The time, in seconds.
    pub time: f32,
    /// Mesh placements.
    pub instances: Vec<Instance>,
    /// The scene's cameras, placed (same order as [`Scene::cameras`]).
    pub cameras: Vec<CameraView>,
    /// The scene's punctual lights, placed (same order as [`Scene::lights`]).
    pub lights: Vec<PlacedLight>,
}

/// Rec. 709 luminance of a linear RGB colour.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

impl Scene {
    /// Local transforms of all nodes at scene time `t`, with every enabled clip applied.
    pub fn local_transforms_at(&self, t: f32) -> Vec<Mat4> {
        let mut trs: Vec<Option<Trs>> = self
            .nodes
            .iter()
            .map(|n| match n.local {
                LocalTransform::Trs {
                    translation,
                    rotation,
                    scale,
                } => Some(Trs {
                    translation,
                    rotation,
                    scale,
                }),
                LocalTransform::Matrix(_) => None,
            })
            .collect();
        for clip in self.clips.iter().filter(|c| c.enabled) {
            let lt = clip.local_time(t);
            for ch in &clip.channels {
                if let Some(Some(node)) = trs.get_mut(ch.node) {
                    node.apply(ch.property, ch.sample(lt));
                }
            }
        }
        self.nodes
            .iter()
            .zip(trs)
            .map(|(n, t)| match t {
                Some(t) => {
                    Mat4::from_scale_rotation_translation(t.scale, t.rotation, t.translation)
                }
                None => n.local.matrix(),
            })
            .collect()
    }

    /// Per node: whether an enabled clip moves it, itself or through an ancestor. A node
    /// that is not moved has the same world transform at every time.
    pub fn animated_nodes(&self) -> Vec<bool> {
        let mut driven = vec![false; self.nodes.len()];
        for ch in self
            .clips
            .iter()
            .filter(|c| c.enabled)
            .flat_map(|c| &c.channels)
        {
            if let Some(d) = driven.get_mut(ch.node) {
                *d = true;
            }
        }
        let mut animated = vec![false; self.nodes.len()];
        let mut stack: Vec<(usize, bool)> = self.roots.iter().map(|&r| (r, false)).collect();
        while let Some((n, parent)) = stack.pop() {
            let moved = parent || driven[n];
            animated[n] = moved;
            stack.extend(self.nodes[n].children.iter().map(|&c| (c, moved)));
        }
        animated
    }

    /// World transforms of all nodes at scene time `t`.
    pub fn world_transforms_at(&self, t: f32) -> Vec<Mat4> {
        let local = self.local_transforms_at(t);
        let mut world = vec![Mat4::IDENTITY; self.nodes.len()];
        let mut stack: Vec<(usize, Mat4)> = self
            .roots
            .iter()
            .rev()
            .map(|&r| (r, Mat4::IDENTITY))
            .collect();
        while let Some((n, parent)) = stack.pop() {
            world[n] = parent * local[n];
            for &c in self.nodes[n].children.iter().rev() {
                stack.push((c, world[n]));
            }
        }
        world
    }

    /// The scene at time `t`, with previous transforms taken at `t − dt` (use the frame
    /// interval; `dt = 0` gives zero motion).
    pub fn at(&self, t: f32, dt: f32) -> SceneAt {
        let world = self.world_transforms_at(t);
        let prev = if dt == 0.0 {
            world.clone()
        } else {
            self.world_transforms_at(t - dt)
        };
        let instances = self
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| Instance {
                object: i,
                mesh: o.mesh,
                transform: world[o.node],
                prev_transform: prev[o.node],
            })
            .collect();
        let cameras = self
            .cameras
            .iter()
            .map(|c| CameraView {
                camera_to_world: rigid(world[c.node]),
                projection: c.projection,
            })
            .collect();
        let lights = self
            .lights
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let m = world[l.node];
                PlacedLight {
                    light: i,
                    kind: l.kind,
                    intensity: l.color * l.intensity,
                    range: l.range,
                    position: m.w_axis.truncate(),
                    direction: m
                        .transform_vector3(Vec3::NEG_Z)
                        .try_normalize()
                        .unwrap_or(Vec3::NEG_Z),
                }
            })
            .collect();
        SceneAt {
            time: t,
            instances,
            cameras,
            lights,
        }
    }

    /// Emissive triangles of `at`'s instances, with world-space area and power.
    pub fn emitters(&self, at: &SceneAt) -> Vec<Emitter> {
        let mut out = Vec::new();
        for (ii, inst) in at.instances.iter().enumerate() {
            let mesh = &self.meshes[inst.mesh];
            for (ti, (tri, &m)) in mesh
                .triangles
                .iter()
                .zip(&mesh.triangle_materials)
                .enumerate()
            {
                let mat = &self.materials[m];
                if !mat.is_emissive() {
                    continue;
                }
                let p = tri.map(|i| inst.transform.transform_point3(mesh.positions[i as usize]));
                let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
                let sides = if mat.double_sided { 2.0 } else { 1.0 };
                let power = std::f32::consts::PI * area * luminance(mat.emissive) * sides;
                if power > 0.0 && power.is_finite() {
                    out.push(Emitter {
                        instance: ii,
                        triangle: ti,
                        radiance: mat.emissive,
                        area,
                        power,
                    });
                }
            }
        }
        out
    }

    /// World-space bounding box of the scene at `t`, `None` if it has no geometry.
    pub fn bounds_at(&self, t: f32) -> Option<(Vec3, Vec3)> {
        let world = self.world_transforms_at(t);
        let mut acc: Option<(Vec3, Vec3)> = None;
        for o in &self.objects {
            let Some((lo, hi)) = self.meshes[o.mesh].bounds() else {
                continue;
            };
            for c in 0..8 {
                let corner = Vec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                let p = world[o.node].transform_point3(corner);
                acc = Some(match acc {
                    None => (p, p),
                    Some((a, b)) => (a.min(p), b.max(p)),
                });
            }
        }
        acc
    }
}

/// Removes scale from a camera's node transform (the glTF specification says camera
/// nodes should not be scaled; when they are, the view must still be orthonormal).
fn rigid(m: Mat4) -> Mat4 {
    let (_, rot, trans) = m.to_scale_rotation_translation();
    let rot = if rot.is_finite() {
        rot.normalize()
    } else {
        glam::Quat::IDENTITY
    };
    Mat4::from_rotation_translation(rot, trans)
}

#[cfg(test)]
mod tests {
    use glam::{Vec3, Vec4};

    use crate::anim::{Channel, Clip, Interpolation, Property, Wrap};
    use crate::build::trs;
    use crate::model::{Material, Scene};
    use crate::shapes::cuboid;

    /// Three boxes: `mover` slid by a clip, `rider` its child, `still` on its own. The
    /// mover and its child are animated, the other is not and stays in place; with the
    /// clip disabled nothing is animated.
    #[test]
    fn animated_nodes_are_those_that_move() {
        let mut s = Scene::default();
        let m = s.add_material(Material::diffuse("g", Vec3::ONE));
        let b = s.add_mesh(cuboid("b", Vec3::ONE, m));
        let place = |x: f32| trs(Vec3::new(x, 0.0, 0.0), Vec3::ZERO, Vec3::ONE);
        let mover = s.add_object("mover", b, place(0.0));
        let rider = s.add_object("rider", b, place(1.0));
        let still = s.add_object("still", b, place(-3.0));
        let (mn, rn, sn) = (
            s.objects[mover].node,
            s.objects[rider].node,
            s.objects[still].node,
        );
        s.roots.retain(|&r| r != rn);
        s.nodes[rn].parent = Some(mn);
        s.nodes[mn].children.push(rn);
        s.clips.push(Clip {
            name: "slide".into(),
            channels: vec![Channel {
                node: mn,
                property: Property::Translation,
                interpolation: Interpolation::Linear,
                times: vec![0.0, 1.0],
                values: vec![Vec4::ZERO, Vec4::new(0.0, 0.0, 2.0, 0.0)],
            }],
            enabled: true,
            wrap: Wrap::Clamp,
            start: 0.0,
            speed: 1.0,
        });
        let animated = s.animated_nodes();
        assert!(
            animated[mn] && animated[rn] && !animated[sn],
            "{animated:?}"
        );
        let (w0, w1) = (s.world_transforms_at(0.0), s.world_transforms_at(0.5));
        assert_ne!(w0[rn], w1[rn], "the child moves with its parent");
        assert_eq!(w0[sn], w1[sn]);
        s.clips[0].enabled = false;
        assert!(s.animated_nodes().iter().all(|&a| !a));
    }
}
