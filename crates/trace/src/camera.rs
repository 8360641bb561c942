//! Pinhole camera: pixel positions to world-space rays.

use attend_scene::{CameraView, Projection};
use glam::{Vec2, Vec3};

/// A camera fitted to an image size.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    /// The placed camera.
    pub view: CameraView,
    /// Image width and height in pixels.
    pub size: [u32; 2],
    /// Half extents of the image plane at distance 1 (perspective) or in world units
    /// (orthographic).
    half: Vec2,
}

impl Camera {
    /// A camera for an image of `size` pixels. A perspective camera keeps its vertical
    /// field of view and takes the image's aspect ratio.
    pub fn new(view: CameraView, size: [u32; 2]) -> Self {
        let aspect = size[0] as f32 / size[1].max(1) as f32;
        let half = match view.projection {
            Projection::Perspective { yfov, .. } => {
                let h = (yfov * 0.5).tan();
                Vec2::new(h * aspect, h)
            }
            Projection::Orthographic { ymag, .. } => Vec2::new(ymag.abs() * aspect, ymag.abs()),
        };
        Self { view, size, half }
    }

    /// The ray through image position `p` (pixels, origin top-left, `(0.5, 0.5)` = centre
    /// of the first pixel): origin and unit direction in world space.
    pub fn ray(&self, p: Vec2) -> (Vec3, Vec3) {
        let ndc = Vec2::new(
            2.0 * p.x / self.size[0] as f32 - 1.0,
            1.0 - 2.0 * p.y / self.size[1] as f32,
        );
        let m = self.view.camera_to_world;
        match self.view.projection {
            Projection::Perspective { .. } => {
                let d = Vec3::new(ndc.x * self.half.x, ndc.y * self.half.y, -1.0);
                (m.w_axis.truncate(), m.transform_vector3(d).normalize())
            }
            Projection::Orthographic { .. } => {
                let o = Vec3::new(ndc.x * self.half.x, ndc.y * self.half.y, 0.0);
                (
                    m.transform_point3(o),
                    m.transform_vector3(Vec3::NEG_Z).normalize(),
                )
            }
        }
    }

    /// The distance along this camera's ray to a world-space point — what a primary hit
    /// there reports as its depth — or `None` behind the camera.
    pub fn depth_of(&self, world: Vec3) -> Option<f32> {
        let (o, d) = self.ray(self.project(world)?);
        Some((world - o).dot(d))
    }

    /// Where a world-space point lands on the image (pixels), or `None` behind the
    /// camera.
    pub fn project(&self, world: Vec3) -> Option<Vec2> {
        let c = self.view.camera_to_world.inverse().transform_point3(world);
        let ndc = match self.view.projection {
            Projection::Perspective { .. } => {
                if c.z >= 0.0 {
                    return None;
                }
                Vec2::new(c.x / (-c.z * self.half.x), c.y / (-c.z * self.half.y))
            }
            Projection::Orthographic { .. } => Vec2::new(c.x / self.half.x, c.y / self.half.y),
        };
        Some(Vec2::new(
            (ndc.x + 1.0) * 0.5 * self.size[0] as f32,
            (1.0 - ndc.y) * 0.5 * self.size[1] as f32,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_inverts_ray() {
        let view = CameraView::look_at(Vec3::new(1.0, 2.0, 5.0), Vec3::ZERO, Vec3::Y, 0.8).unwrap();
        let cam = Camera::new(view, [64, 48]);
        for p in [
            Vec2::new(0.5, 0.5),
            Vec2::new(32.0, 24.0),
            Vec2::new(60.3, 7.9),
        ] {
            let (o, d) = cam.ray(p);
            let q = cam.project(o + d * 3.7).unwrap();
            assert!((q - p).length() < 1e-3, "{p} → {q}");
            let t = cam.depth_of(o + d * 3.7).unwrap();
            assert!((t - 3.7).abs() < 1e-4, "depth {t}");
        }
        // The centre ray looks at the target.
        let (o, d) = cam.ray(Vec2::new(32.0, 24.0));
        assert!((d - (Vec3::ZERO - o).normalize()).length() < 1e-5);
    }
}
