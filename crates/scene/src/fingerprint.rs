//! A stable fingerprint of what a scene renders, so that work saved for one scene (a
//! render's checkpoint) is never continued with another: geometry, materials, textures,
//! the node tree and its animation, cameras and lights, the environment. The same scene
//! gives the same number on every run, machine and build (FNV-1a over little-endian
//! bytes); any change to what it renders almost surely changes it.

use std::fmt::{self, Write as _};
use std::hash::Hasher;

use fnv::FnvHasher;

use crate::model::{Environment, Scene, Texture};

/// A hasher fed bytes, floats by their bits, and the `Debug` text of small values.
struct Fingerprint(FnvHasher);

impl Fingerprint {
    fn bytes(&mut self, b: &[u8]) {
        self.0.write(b);
    }

    fn len(&mut self, n: usize) {
        self.bytes(&(n as u64).to_le_bytes());
    }

    /// A list of vectors, `parts` giving each one's components.
    fn vectors<T: Copy, const N: usize>(&mut self, v: &[T], parts: impl Fn(T) -> [f32; N]) {
        self.len(v.len());
        for &x in v {
            for c in parts(x) {
                self.bytes(&c.to_bits().to_le_bytes());
            }
        }
    }

    fn text(&mut self, v: &dyn fmt::Debug) {
        write!(self, "{v:?}").expect("hashing never fails");
        self.bytes(&[0]);
    }

    fn texture(&mut self, t: &Texture) {
        self.text(&(&t.name, t.width, t.height));
        self.vectors(&t.texels, |v| v.to_array());
    }
}

impl fmt::Write for Fingerprint {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        self.bytes(s.as_bytes());
        Ok(())
    }
}

impl Scene {
    /// The scene's fingerprint (see the module documentation). Where it came from and
    /// what was ignored while loading do not count.
    pub fn fingerprint(&self) -> u64 {
        let mut f = Fingerprint(FnvHasher::default());
        f.len(self.meshes.len());
        for m in &self.meshes {
            f.text(&m.name);
            f.vectors(&m.positions, |p| p.to_array());
            if let Some(normals) = &m.normals {
                f.vectors(normals, |n| n.to_array());
            }
            if let Some(uvs) = &m.uvs {
                f.vectors(uvs, |uv| uv.to_array());
            }
            if let Some(tangents) = &m.tangents {
                f.vectors(tangents, |t| t.to_array());
            }
            f.text(&(m.normals.is_some(), m.uvs.is_some(), m.tangents.is_some()));
            f.len(m.triangles.len());
            for (t, &material) in m.triangles.iter().zip(&m.triangle_materials) {
                for v in t {
                    f.bytes(&v.to_le_bytes());
                }
                f.bytes(&(material as u64).to_le_bytes());
            }
        }
        f.len(self.textures.len());
        for t in &self.textures {
            f.texture(t);
        }
        f.text(&self.materials);
        f.text(&self.nodes);
        f.text(&self.roots);
        f.text(&self.objects);
        f.text(&self.cameras);
        f.text(&self.lights);
        f.text(&self.clips);
        match &self.environment {
            Environment::Map(map) => {
                f.text(&(&map.path, map.intensity, map.rotation));
                f.texture(&map.texture);
            }
            other => f.text(other),
        }
        f.0.finish()
    }
}

impl crate::Shot {
    /// Fingerprints of what the shot's frames depend on besides its budget, named as a
    /// message to the user would name them: the scene (with what the shot adds to it),
    /// the camera, the frames' timing (fps and start), the viewing conditions, the task, the
    /// model, and the sampler where it is not the default (so that checkpoints written
    /// before the shot had a sampler, whose frames the default still renders bit for
    /// bit, stay valid).
    pub fn fingerprints(&self) -> Vec<(&'static str, u64)> {
        let of = |v: &dyn fmt::Debug| {
            let mut f = Fingerprint(FnvHasher::default());
            f.text(v);
            f.0.finish()
        };
        let mut all = vec![
            ("scene", self.scene.fingerprint()),
            ("camera", of(&self.camera)),
            // When frames fall (not how many there are: a run may be extended).
            ("timing", of(&(self.frames.fps, self.frames.start))),
            ("viewing", of(&self.viewing)),
            ("task", of(&self.task.importance)),
            ("model", of(&self.model)),
        ];
        if self.sampler != crate::SamplerSpec::default() {
            all.push(("sampler", of(&self.sampler)));
        }
        all
    }
}

#[cfg(test)]
mod tests {
    use crate::demo::demo_shot;

    #[test]
    fn the_same_scene_gives_the_same_fingerprint_and_any_edit_another() {
        let a = demo_shot();
        let b = demo_shot();
        assert_eq!(a.scene.fingerprint(), b.scene.fingerprint());
        assert_eq!(a.fingerprints(), b.fingerprints());
        let mut moved = demo_shot();
        moved.scene.meshes[0].positions[0].x += 1e-3;
        assert_ne!(moved.scene.fingerprint(), a.scene.fingerprint());
        let mut tinted = demo_shot();
        tinted.scene.materials[0].base_color.x *= 0.5;
        assert_ne!(tinted.scene.fingerprint(), a.scene.fingerprint());
        // Where the scene came from does not count.
        let mut renamed = demo_shot();
        renamed.scene.source = "elsewhere.gltf".into();
        assert_eq!(renamed.scene.fingerprint(), a.scene.fingerprint());
    }
}
