//! Built-in models and the built-in demo shot: an office in the spirit of the paper's
//! experiment (desk, shelves of books, vases, props, a ceiling light) with **five
//! teapots** — Newell's Bézier teapot tessellated here — and a short camera move.

use std::path::PathBuf;

use glam::{Quat, Vec2, Vec3};

use crate::build::trs;
use crate::model::{LocalTransform, Material, MaterialId, Scene};
use crate::shapes::{cuboid, lathe, quad, teapot};
use crate::shot::{CameraKey, CameraRig, Frames, Shot, ViewingSpec};
use crate::task::{Importance, Task};

/// Names accepted after `builtin:` in shot files.
pub const BUILTINS: &[&str] = &["office", "teapot"];

/// Patches are tessellated at this many steps per side for the built-in teapot
/// (32 patches × 12² × 2 ≈ 9,000 triangles: smooth silhouettes at demo resolutions).
pub const TEAPOT_TESSELLATION: usize = 12;

/// Height of Newell's teapot in its own units (base at 0, knob at 3.15).
pub const NEWELL_TEAPOT_HEIGHT: f32 = 3.15;

/// Height of the demo's teapots in metres.
pub const DEMO_TEAPOT_HEIGHT: f32 = 0.22;

/// A built-in model by name.
pub fn builtin(name: &str) -> Option<Scene> {
    match name {
        "office" => Some(office()),
        "teapot" => Some(teapot_model()),
        _ => None,
    }
}

fn teapot_model() -> Scene {
    let mut s = Scene {
        source: PathBuf::from("builtin:teapot"),
        ..Scene::default()
    };
    let m = s.add_material(porcelain());
    let mesh = s.add_mesh(teapot("teapot", TEAPOT_TESSELLATION, m));
    s.add_object("teapot", mesh, LocalTransform::default());
    s
}

fn porcelain() -> Material {
    Material::glossy("porcelain", Vec3::new(0.80, 0.78, 0.72), 0.25)
}

/// Deterministic pseudo-random numbers for prop placement (SplitMix64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next()
    }
}

struct Office {
    s: Scene,
}

impl Office {
    fn mat(&mut self, m: Material) -> MaterialId {
        self.s.add_material(m)
    }

    fn block(&mut self, name: &str, size: Vec3, centre: Vec3, yaw_deg: f32, m: MaterialId) {
        let mesh = self.s.add_mesh(cuboid(name, size, m));
        self.s.add_object(
            name,
            mesh,
            trs(centre, Vec3::new(0.0, yaw_deg, 0.0), Vec3::ONE),
        );
    }

    fn turned(&mut self, name: &str, profile: &[[f32; 2]], base: Vec3, m: MaterialId) {
        let p: Vec<Vec2> = profile.iter().map(|&p| Vec2::from(p)).collect();
        let mesh = self.s.add_mesh(lathe(name, &p, 48, m));
        self.s
            .add_object(name, mesh, trs(base, Vec3::ZERO, Vec3::ONE));
    }
}

/// Room extents in metres: x and z in [−ROOM_HALF, ROOM_HALF], y in [0, ROOM_HEIGHT].
const ROOM_HALF: f32 = 3.0;
const ROOM_HEIGHT: f32 = 2.8;

/// The office scene (metres, Y up). Object names: walls, `floor`, `ceiling`, `desk…`,
/// `chair…`, `shelf…`, `book_…`, `vase_…`, `teapot_1` … `teapot_5`, props and
/// `ceiling_light_…`.
pub fn office() -> Scene {
    let mut o = Office {
        s: Scene {
            source: PathBuf::from("builtin:office"),
            ..Scene::default()
        },
    };
    let (h, ht) = (ROOM_HALF, ROOM_HEIGHT);
    let wall = o.mat(Material::diffuse("wall", Vec3::new(0.70, 0.68, 0.62)));
    let accent = o.mat(Material::diffuse(
        "accent_wall",
        Vec3::new(0.45, 0.55, 0.62),
    ));
    let floor = o.mat(Material::glossy(
        "floor_wood",
        Vec3::new(0.36, 0.24, 0.14),
        0.55,
    ));
    let ceiling = o.mat(Material::diffuse("ceiling", Vec3::splat(0.80)));
    let wood = o.mat(Material::glossy(
        "desk_wood",
        Vec3::new(0.50, 0.33, 0.18),
        0.45,
    ));
    let dark = o.mat(Material::glossy("dark_metal", Vec3::splat(0.08), 0.35));
    let fabric = o.mat(Material::diffuse(
        "chair_fabric",
        Vec3::new(0.12, 0.20, 0.38),
    ));
    let shelf_mat = o.mat(Material::diffuse("shelf_white", Vec3::splat(0.75)));
    let rug = o.mat(Material::diffuse("rug", Vec3::new(0.55, 0.12, 0.10)));
    let glaze = o.mat(Material::glossy(
        "vase_glaze",
        Vec3::new(0.20, 0.42, 0.50),
        0.2,
    ));
    let clay = o.mat(Material::glossy(
        "vase_clay",
        Vec3::new(0.62, 0.36, 0.22),
        0.4,
    ));
    let pot = o.mat(porcelain());
    let frame_mat = o.mat(Material::glossy("frame", Vec3::new(0.15, 0.10, 0.06), 0.4));
    let picture = o.mat(Material::diffuse("picture", Vec3::new(0.30, 0.50, 0.25)));
    let screen = o.mat(Material::glossy("monitor_screen", Vec3::splat(0.02), 0.1));
    let light = o.mat(Material::emitter("ceiling_light", Vec3::splat(20.0)));

    // Shell: inward-facing quads.
    let quads = [
        (
            "floor",
            Vec3::new(-h, 0.0, h),
            Vec3::new(2.0 * h, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -2.0 * h),
            floor,
        ),
        (
            "ceiling",
            Vec3::new(-h, ht, -h),
            Vec3::new(2.0 * h, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 2.0 * h),
            ceiling,
        ),
        (
            "wall_back",
            Vec3::new(-h, 0.0, -h),
            Vec3::new(2.0 * h, 0.0, 0.0),
            Vec3::new(0.0, ht, 0.0),
            accent,
        ),
        (
            "wall_front",
            Vec3::new(h, 0.0, h),
            Vec3::new(-2.0 * h, 0.0, 0.0),
            Vec3::new(0.0, ht, 0.0),
            wall,
        ),
        (
            "wall_left",
            Vec3::new(-h, 0.0, h),
            Vec3::new(0.0, 0.0, -2.0 * h),
            Vec3::new(0.0, ht, 0.0),
            wall,
        ),
        (
            "wall_right",
            Vec3::new(h, 0.0, -h),
            Vec3::new(0.0, 0.0, 2.0 * h),
            Vec3::new(0.0, ht, 0.0),
            wall,
        ),
    ];
    for (name, c, u, v, m) in quads {
        let mesh = o.s.add_mesh(quad(name, c, u, v, m));
        o.s.add_object(name, mesh, LocalTransform::default());
    }
    // Two ceiling panels facing down.
    for (i, x) in [-1.0f32, 1.0].into_iter().enumerate() {
        let name = format!("ceiling_light_{}", i + 1);
        let c = Vec3::new(x - 0.4, ht - 0.01, -0.6);
        let mesh = o.s.add_mesh(quad(
            &name,
            c,
            Vec3::new(0.8, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 0.8),
            light,
        ));
        o.s.add_object(&name, mesh, LocalTransform::default());
    }

    // Desk against the back wall.
    let desk_c = Vec3::new(0.3, 0.0, -2.2);
    o.block(
        "desk_top",
        Vec3::new(1.8, 0.05, 0.8),
        desk_c + Vec3::new(0.0, 0.75, 0.0),
        0.0,
        wood,
    );
    for (i, (dx, dz)) in [(-0.85, -0.35), (0.85, -0.35), (-0.85, 0.35), (0.85, 0.35)]
        .into_iter()
        .enumerate()
    {
        o.block(
            &format!("desk_leg_{}", i + 1),
            Vec3::new(0.05, 0.725, 0.05),
            desk_c + Vec3::new(dx, 0.3625, dz),
            0.0,
            dark,
        );
    }
    // Monitor on the desk.
    o.block(
        "monitor",
        Vec3::new(0.6, 0.38, 0.03),
        desk_c + Vec3::new(-0.2, 1.05, -0.2),
        0.0,
        screen,
    );
    o.block(
        "monitor_stand",
        Vec3::new(0.08, 0.22, 0.08),
        desk_c + Vec3::new(-0.2, 0.885, -0.22),
        0.0,
        dark,
    );
    // Chair in front of the desk, turned a little.
    let chair_c = Vec3::new(0.1, 0.0, -1.35);
    o.block(
        "chair_seat",
        Vec3::new(0.5, 0.08, 0.5),
        chair_c + Vec3::new(0.0, 0.46, 0.0),
        12.0,
        fabric,
    );
    o.block(
        "chair_back",
        Vec3::new(0.5, 0.5, 0.06),
        chair_c + Vec3::new(-0.05, 0.8, 0.24),
        12.0,
        fabric,
    );
    o.block(
        "chair_post",
        Vec3::new(0.06, 0.42, 0.06),
        chair_c + Vec3::new(0.0, 0.21, 0.0),
        0.0,
        dark,
    );
    o.block(
        "chair_base",
        Vec3::new(0.55, 0.04, 0.55),
        chair_c + Vec3::new(0.0, 0.02, 0.0),
        45.0,
        dark,
    );

    // Bookcase along the left wall.
    let shelf_x = -h + 0.2;
    let shelf_z = -1.2;
    for (i, dz) in [-0.6f32, 0.6].into_iter().enumerate() {
        o.block(
            &format!("shelf_side_{}", i + 1),
            Vec3::new(0.35, 1.9, 0.03),
            Vec3::new(shelf_x, 0.95, shelf_z + dz),
            0.0,
            shelf_mat,
        );
    }
    let boards = [0.05f32, 0.5, 0.95, 1.4, 1.88];
    for (i, y) in boards.into_iter().enumerate() {
        o.block(
            &format!("shelf_board_{}", i + 1),
            Vec3::new(0.35, 0.03, 1.2),
            Vec3::new(shelf_x, y, shelf_z),
            0.0,
            shelf_mat,
        );
    }
    // Books on the lower three boards; a gap on board 2 and 3 for a vase and a teapot.
    let mut rng = Rng(2003);
    let mut book = 0;
    for (b, &y) in boards[..4].iter().enumerate() {
        let mut z = shelf_z - 0.57;
        let limit = if b == 1 || b == 2 {
            shelf_z + 0.05
        } else {
            shelf_z + 0.57
        };
        while z < limit - 0.03 {
            let t = rng.range(0.025, 0.06);
            let height = rng.range(0.2, 0.36);
            let depth = rng.range(0.18, 0.26);
            let color = Vec3::new(
                rng.range(0.1, 0.7),
                rng.range(0.08, 0.5),
                rng.range(0.06, 0.45),
            );
            book += 1;
            let m = o.mat(Material::diffuse(&format!("book_{book}"), color));
            let lean = if rng.next() < 0.1 { 8.0 } else { 0.0 };
            let mesh = o.s.add_mesh(cuboid(
                &format!("book_{book}"),
                Vec3::new(depth, height, t),
                m,
            ));
            o.s.add_object(
                &format!("book_{book}"),
                mesh,
                trs(
                    Vec3::new(shelf_x + 0.02, y + 0.015 + height * 0.5, z + t * 0.5),
                    Vec3::new(lean, 0.0, 0.0),
                    Vec3::ONE,
                ),
            );
            z += t + 0.004;
        }
    }

    // Side table with a vase, right of the camera path.
    let table = Vec3::new(2.1, 0.0, -0.4);
    o.turned(
        "side_table_leg",
        &[
            [0.18, 0.0],
            [0.04, 0.04],
            [0.03, 0.3],
            [0.03, 0.55],
            [0.2, 0.58],
        ],
        table,
        dark,
    );
    o.block(
        "side_table_top",
        Vec3::new(0.7, 0.03, 0.7),
        table + Vec3::new(0.0, 0.595, 0.0),
        20.0,
        wood,
    );
    // Low cabinet along the right wall.
    o.block(
        "cabinet",
        Vec3::new(0.45, 0.7, 1.4),
        Vec3::new(h - 0.25, 0.35, -2.0),
        0.0,
        shelf_mat,
    );

    // Vases: lathe solids of roughly a teapot's size.
    let vase_tall = [
        [0.0, 0.0],
        [0.05, 0.0],
        [0.07, 0.04],
        [0.09, 0.12],
        [0.07, 0.22],
        [0.035, 0.29],
        [0.045, 0.32],
        [0.04, 0.32],
    ];
    let vase_round = [
        [0.0, 0.0],
        [0.05, 0.0],
        [0.09, 0.05],
        [0.1, 0.1],
        [0.08, 0.16],
        [0.04, 0.19],
        [0.05, 0.21],
        [0.045, 0.21],
    ];
    o.turned(
        "vase_tall",
        &vase_tall,
        table + Vec3::new(-0.12, 0.61, 0.1),
        glaze,
    );
    o.turned(
        "vase_round",
        &vase_round,
        Vec3::new(shelf_x, boards[1] + 0.015, shelf_z + 0.35),
        clay,
    );
    o.turned(
        "vase_floor",
        &vase_tall.map(|[r, y]| [r * 2.2, y * 2.2]),
        Vec3::new(-2.4, 0.0, 1.6),
        clay,
    );
    o.turned(
        "mug",
        &[
            [0.0, 0.0],
            [0.04, 0.0],
            [0.04, 0.1],
            [0.036, 0.1],
            [0.036, 0.01],
            [0.0, 0.01],
        ],
        desk_c + Vec3::new(0.55, 0.775, 0.15),
        glaze,
    );
    // Desk lamp.
    o.turned(
        "lamp",
        &[
            [0.0, 0.0],
            [0.09, 0.0],
            [0.09, 0.02],
            [0.012, 0.03],
            [0.012, 0.4],
            [0.06, 0.4],
            [0.13, 0.55],
            [0.0, 0.55],
        ],
        desk_c + Vec3::new(0.75, 0.775, -0.25),
        dark,
    );

    // Picture on the back wall, rug on the floor.
    o.block(
        "picture_frame",
        Vec3::new(0.9, 0.62, 0.03),
        Vec3::new(-1.5, 1.6, -h + 0.02),
        0.0,
        frame_mat,
    );
    let pic = o.s.add_mesh(quad(
        "picture",
        Vec3::new(-1.9, 1.33, -h + 0.036),
        Vec3::new(0.8, 0.0, 0.0),
        Vec3::new(0.0, 0.54, 0.0),
        picture,
    ));
    o.s.add_object("picture", pic, LocalTransform::default());
    o.block(
        "rug",
        Vec3::new(2.2, 0.01, 1.5),
        Vec3::new(0.2, 0.005, -0.3),
        8.0,
        rug,
    );

    // Five teapots around the room: desk, bookcase, side table, floor, cabinet.
    let s = DEMO_TEAPOT_HEIGHT / NEWELL_TEAPOT_HEIGHT;
    let tp = o.s.add_mesh(teapot("teapot", TEAPOT_TESSELLATION, pot));
    let places = [
        (desk_c + Vec3::new(0.3, 0.775, 0.05), 200.0),
        (Vec3::new(shelf_x, boards[2] + 0.015, shelf_z + 0.3), 90.0),
        (table + Vec3::new(0.15, 0.61, -0.1), 320.0),
        (Vec3::new(-0.55, 0.01, 0.05), 30.0),
        (Vec3::new(h - 0.25, 0.7, -2.3), 180.0),
    ];
    for (i, (p, yaw)) in places.into_iter().enumerate() {
        o.s.add_object(
            &format!("teapot_{}", i + 1),
            tp,
            LocalTransform::Trs {
                translation: p,
                rotation: Quat::from_rotation_y((yaw as f32).to_radians()),
                scale: Vec3::splat(s),
            },
        );
    }
    o.s
}

/// Camera keys of the demo: a slow sideways dolly across the room, looking at the desk.
fn demo_camera() -> Vec<CameraKey> {
    let key = |time: f32, eye: [f32; 3], target: [f32; 3]| CameraKey {
        time,
        eye: Vec3::from(eye),
        target: Vec3::from(target),
        up: Vec3::Y,
        yfov: 60f32.to_radians(),
    };
    vec![
        key(0.0, [-1.3, 1.45, 2.6], [-0.6, 0.85, -1.6]),
        key(1.0, [-0.2, 1.5, 2.5], [0.2, 0.85, -1.7]),
        key(2.0, [1.0, 1.45, 2.6], [0.1, 0.85, -1.6]),
    ]
}

/// Importance of the demo's task objects (SPEC §1: 3 = must be followed closely).
pub const DEMO_TEAPOT_IMPORTANCE: f32 = 3.0;

/// The built-in demo shot: the office, five teapots to count, 2 s at 24 fps, 320×240.
pub fn demo_shot() -> Shot {
    let scene = office();
    let importance = scene
        .objects
        .iter()
        .map(|o| {
            Importance::Constant(if o.name.starts_with("teapot") {
                DEMO_TEAPOT_IMPORTANCE
            } else {
                crate::task::DEFAULT_IMPORTANCE
            })
        })
        .collect();
    Shot {
        path: PathBuf::from("builtin:demo"),
        scene,
        camera: Some(CameraRig::Keys(demo_camera())),
        frames: Frames {
            fps: 24.0,
            start: 0.0,
            count: 48,
            shutter: 0.0,
        },
        resolution: [320, 240],
        viewing: ViewingSpec::default(),
        task: Task {
            description: Some("Count the teapots".into()),
            importance,
        },
        budget: crate::shot::BudgetSpec::default(),
        model: crate::shot::ModelSpec::default(),
        sampler: crate::shot::SamplerSpec::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn office_has_five_teapots_and_unique_names() {
        let s = office();
        let teapots = s
            .objects
            .iter()
            .filter(|o| o.name.starts_with("teapot_"))
            .count();
        assert_eq!(teapots, 5);
        let mut names: Vec<_> = s.objects.iter().map(|o| &o.name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), s.objects.len());
        for m in &s.meshes {
            m.validate(s.materials.len()).unwrap();
        }
        // The teapots share one mesh (instancing).
        let meshes: std::collections::HashSet<_> = s
            .objects
            .iter()
            .filter(|o| o.name.starts_with("teapot_"))
            .map(|o| o.mesh)
            .collect();
        assert_eq!(meshes.len(), 1);
        // Everything lies inside the room.
        let (lo, hi) = s.bounds_at(0.0).unwrap();
        assert!(lo.cmpge(Vec3::new(-3.0, 0.0, -3.0) - 1e-4).all(), "{lo}");
        assert!(hi.cmple(Vec3::new(3.0, 2.8, 3.0) + 1e-4).all(), "{hi}");
        assert!(!s.emitters(&s.at(0.0, 0.0)).is_empty());
    }

    #[test]
    fn demo_shot_cameras_are_valid_and_move() {
        let shot = demo_shot();
        let a = shot.camera_at(0.0).unwrap();
        let b = shot
            .camera_at(shot.frames.time(shot.frames.count - 1))
            .unwrap();
        assert!((a.eye() - b.eye()).length() > 1.0);
        assert_eq!(shot.task.importance.len(), shot.scene.objects.len());
    }
}
