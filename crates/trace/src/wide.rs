//! An 8-wide BVH for CPU ray queries: `obvhs`'s binary BVH (PLOC, reinsertion, SAH leaf
//! collapse) collapsed into nodes of [`WIDTH`] children whose boxes are stored as
//! structure of arrays, so one ray meets all eight boxes in one pass of lane-wise
//! arithmetic; the leaves' triangles are packed eight to a [`TriPack`], tested together.
//!
//! Traversal is ordered (the nearest box is entered first, the others wait on a stack
//! with their entry distance and are dropped when a closer hit has been found) and
//! occlusion queries stop at the first hit. The arithmetic is plain `[f32; WIDTH]`
//! lanes that the compiler maps to SIMD: two SSE registers on the x86-64 baseline, one
//! AVX register where [`crate::accel`] runs its AVX2 version ([`crate::accel::Isa`]).
//! Eight lanes rather than four for that version: faster on diffuse and shadow rays, the
//! same on primary ones (BENCHMARKS.md, session 14).

use std::time::Duration;

use glam::Vec3A;
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::{build_bvh2, build_bvh2_from_tris};
use obvhs::triangle::Triangle;

/// Children per node, and triangles per leaf pack.
pub const WIDTH: usize = 8;

/// Most items a leaf holds (triangle packs or instances): its count is stored in three
/// bits.
const MAX_LEAF_ITEMS: usize = 8;

/// Most triangles under a node of a mesh's binary BVH that the collapse makes one leaf
/// of one [`TriPack`]: testing a pack's eight lanes costs about what testing a node's
/// eight boxes does, so splitting eight triangles further cannot pay, and `obvhs`'s
/// leaves of one or two triangles left packs mostly empty (the Cornell box's sphere's
/// 56 % full, its walls' 2 triangles in two packs under a node).
const MERGE_TRIANGLES: usize = WIDTH;

/// Build parameters of a mesh's BVH: `obvhs`'s "medium" preset (PLOC, reinsertion before
/// and after the leaf collapse; about Embree's build time, see its documentation), with
/// leaves of at most [`WIDTH`] triangles so that each leaf is one [`TriPack`].
pub const MESH_BUILD: BvhBuildParams = {
    let mut p = BvhBuildParams::medium_build();
    p.max_prims_per_leaf = WIDTH as u32;
    p
};

/// Build parameters of the static world ([`crate::accel`]): built once, over every
/// placed triangle of a scene whose large ones (walls, floors) overlap its small ones,
/// so `obvhs`'s slow preset, which splits large triangles' boxes before building.
pub const WORLD_BUILD: BvhBuildParams = BvhBuildParams::slow_build();

/// Build parameters of the top level: rebuilt every frame over a few instances, so the
/// fast preset; one instance per leaf (instances overlap; each is entered on its own).
pub const INSTANCE_BUILD: BvhBuildParams = {
    let mut p = BvhBuildParams::fast_build();
    p.max_prims_per_leaf = 1;
    p
};

/// What a traversal did, for weighing one structure against another by the work its
/// queries do (counted, not timed, so that the choice is the same on every run).
pub trait Tally {
    /// A node's boxes were tested.
    fn node(&mut self);
    /// `n` triangle packs were tested.
    fn packs(&mut self, n: usize);
}

/// Counting nothing: what the renderer's queries pass (compiled away).
impl Tally for () {
    #[inline(always)]
    fn node(&mut self) {}
    #[inline(always)]
    fn packs(&mut self, _: usize) {}
}

/// Nodes and packs tested.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Work {
    /// Nodes whose boxes were tested.
    pub nodes: u64,
    /// Triangle packs tested.
    pub packs: u64,
}

impl Tally for Work {
    fn node(&mut self) {
        self.nodes += 1;
    }
    fn packs(&mut self, n: usize) {
        self.packs += n as u64;
    }
}

/// A child reference: an inner node's index, or (top bit set) a leaf's first item and
/// item count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Child(u32);

impl Child {
    const LEAF: u32 = 1 << 31;
    const COUNT_SHIFT: u32 = 28;
    const FIRST_MASK: u32 = (1 << Self::COUNT_SHIFT) - 1;

    fn inner(index: u32) -> Self {
        debug_assert!(index < Self::LEAF);
        Self(index)
    }

    fn leaf(first: usize, count: usize) -> Self {
        assert!(
            (1..=MAX_LEAF_ITEMS).contains(&count),
            "leaf of {count} items"
        );
        assert!(
            first <= Self::FIRST_MASK as usize,
            "more leaf items than a BVH holds"
        );
        Self(Self::LEAF | ((count as u32 - 1) << Self::COUNT_SHIFT) | first as u32)
    }

    /// `Some((first, count))` for a leaf.
    #[inline(always)]
    fn as_leaf(self) -> Option<(usize, usize)> {
        (self.0 & Self::LEAF != 0).then(|| {
            (
                (self.0 & Self::FIRST_MASK) as usize,
                ((self.0 >> Self::COUNT_SHIFT) & (MAX_LEAF_ITEMS as u32 - 1)) as usize + 1,
            )
        })
    }
}

/// A node's children's boxes, one array per bound and axis; an empty slot has `lo = +∞`,
/// `hi = −∞`, which no ray enters.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Node {
    /// `[lo x, hi x, lo y, hi y, lo z, hi z]`, each per child.
    bounds: [[f32; WIDTH]; 6],
    child: [Child; WIDTH],
}

impl Node {
    const EMPTY: Node = Node {
        bounds: [
            [f32::INFINITY; WIDTH],
            [f32::NEG_INFINITY; WIDTH],
            [f32::INFINITY; WIDTH],
            [f32::NEG_INFINITY; WIDTH],
            [f32::INFINITY; WIDTH],
            [f32::NEG_INFINITY; WIDTH],
        ],
        child: [Child(0); WIDTH],
    };

    fn set(&mut self, k: usize, b: &Aabb, child: Child) {
        for axis in 0..3 {
            self.bounds[2 * axis][k] = b.min[axis];
            self.bounds[2 * axis + 1][k] = b.max[axis];
        }
        self.child[k] = child;
    }
}

/// A ray prepared for box tests.
#[derive(Clone, Copy, Debug)]
pub struct BoxRay {
    origin: Vec3A,
    dir: Vec3A,
    /// 1 / direction, with zero components replaced by a tiny value of their sign (no
    /// 0 · ∞ on a box's face).
    inv: [f32; 3],
    /// Per axis, whether the near plane is the box's upper one (the direction is
    /// negative): axis `a`'s near plane is [`Node::bounds`]`[2a + flip]`, its far plane
    /// the other (a bool keeps both indices provably in bounds).
    flip: [bool; 3],
    t_min: f32,
}

/// Pads the far distance of a box test for the rounding of its arithmetic (three
/// operations of relative error 2⁻²⁴ each, as pbrt's robust traversal takes
/// 1 + 2γ₃), so that a ray grazing a face is never lost.
const FAR_PAD: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

impl BoxRay {
    /// The ray `origin + t·dir`, `t ≥ t_min`.
    pub fn new(origin: Vec3A, dir: Vec3A, t_min: f32) -> Self {
        let safe = |d: f32| {
            if d.abs() < 1e-30 {
                1e-30f32.copysign(d)
            } else {
                d
            }
        };
        let inv = [1.0 / safe(dir.x), 1.0 / safe(dir.y), 1.0 / safe(dir.z)];
        let flip = inv.map(|i| i < 0.0);
        Self {
            origin,
            dir,
            inv,
            flip,
            t_min,
        }
    }

    /// The entry distance into each of the node's boxes, `+∞` for those the ray
    /// misses within `t_max`.
    #[inline(always)]
    fn enter(&self, node: &Node, t_max: f32) -> [f32; WIDTH] {
        let mut t0 = [self.t_min; WIDTH];
        let mut t1 = [t_max; WIDTH];
        for a in 0..3 {
            let (o, inv) = (self.origin[a], self.inv[a]);
            let flip = usize::from(self.flip[a]);
            let near = &node.bounds[2 * a + flip];
            let far = &node.bounds[2 * a + 1 - flip];
            for k in 0..WIDTH {
                let tn = (near[k] - o) * inv;
                let tf = (far[k] - o) * inv * FAR_PAD;
                t0[k] = if tn > t0[k] { tn } else { t0[k] };
                t1[k] = if tf < t1[k] { tf } else { t1[k] };
            }
        }
        std::array::from_fn(|k| if t0[k] <= t1[k] { t0[k] } else { f32::INFINITY })
    }
}

/// Entries a traversal stack holds without allocating: seven waiting siblings per level
/// of a tree 36 levels deep (an 8-wide tree of a billion leaves is 10). A deeper tree
/// traverses with a stack on the heap.
const STACK: usize = 256;

/// A wide BVH over items the caller holds (triangle packs or instances), numbered in
/// leaf order.
#[derive(Clone, Debug, Default)]
struct WideBvh {
    nodes: Vec<Node>,
    /// The root, unless the tree is empty.
    root: Option<Child>,
    /// Most entries a traversal can hold on its stack.
    stack_needed: usize,
}

impl WideBvh {
    /// Collapses `bvh2` (whose leaves index its `primitive_indices`); `leaf` is given each
    /// leaf's primitives (original indices) and returns the range of items it appended
    /// for them (more than [`MAX_LEAF_ITEMS`] become a tree of their own, see
    /// [`WideBvh::leaf_child`]). A subtree of at most `merge` primitives becomes one leaf
    /// (0: none but `bvh2`'s own leaves).
    fn collapse(bvh2: &Bvh2, merge: usize, mut leaf: impl FnMut(&[u32]) -> (usize, usize)) -> Self {
        let mut out = Self::default();
        let Some(root) = bvh2.nodes.first() else {
            return out;
        };
        if root.prim_count == 0 && root.is_leaf() {
            return out;
        }
        let tree = Subtrees::of(bvh2, merge);
        let mut depth = 1;
        if tree.is_leaf(0) {
            let (first, count) = leaf(&tree.prims(0));
            out.nodes.push(Node::EMPTY);
            let child = out.leaf_child(first, count, &root.aabb, 2, &mut depth);
            out.nodes[0].set(0, &root.aabb, child);
            out.root = Some(Child::inner(0));
            out.stack_needed = (WIDTH - 1) * (depth - 1) + 1;
            return out;
        }
        let root = out.collapse_inner(&tree, 0, 1, &mut depth, &mut leaf);
        out.root = Some(root);
        out.stack_needed = (WIDTH - 1) * depth + 1;
        out
    }

    /// Appends the wide node for bvh2's inner node `index` and those below it; `depth`
    /// becomes the deepest level reached.
    fn collapse_inner(
        &mut self,
        tree: &Subtrees,
        index: usize,
        level: usize,
        depth: &mut usize,
        leaf: &mut impl FnMut(&[u32]) -> (usize, usize),
    ) -> Child {
        *depth = (*depth).max(level);
        let nodes = &tree.bvh2.nodes;
        let first = nodes[index].first_index as usize;
        // Open the largest inner child until there are WIDTH (the greedy surface-area
        // collapse of Wald et al. 2008).
        let mut kids: Vec<usize> = vec![first, first + 1];
        while kids.len() < WIDTH {
            let widest = kids
                .iter()
                .enumerate()
                .filter(|&(_, &c)| !tree.is_leaf(c))
                .max_by(|a, b| {
                    let area = |c: usize| nodes[c].aabb.half_area();
                    area(*a.1).total_cmp(&area(*b.1))
                })
                .map(|(k, _)| k);
            let Some(k) = widest else { break };
            let c = nodes[kids[k]].first_index as usize;
            kids.splice(k..=k, [c, c + 1]);
        }
        let at = self.nodes.len();
        self.nodes.push(Node::EMPTY);
        for (k, &c) in kids.iter().enumerate() {
            let child = if tree.is_leaf(c) {
                let (f, count) = leaf(&tree.prims(c));
                self.leaf_child(f, count, &nodes[c].aabb, level + 1, depth)
            } else {
                self.collapse_inner(tree, c, level + 1, depth, leaf)
            };
            self.nodes[at].set(k, &nodes[c].aabb, child);
        }
        Child::inner(at as u32)
    }

    /// The child for a leaf of `count` items from `first` inside `aabb`: the leaf where
    /// they fit in one, else nodes at `level` and below whose boxes are all `aabb` over
    /// leaves of [`MAX_LEAF_ITEMS`] (a group of triangles sharing one box, which
    /// [`MeshBvh::build_with`] keeps out of `obvhs`'s build); `depth` becomes the deepest
    /// level they reach.
    fn leaf_child(
        &mut self,
        first: usize,
        count: usize,
        aabb: &Aabb,
        level: usize,
        depth: &mut usize,
    ) -> Child {
        if count <= MAX_LEAF_ITEMS {
            return Child::leaf(first, count);
        }
        *depth = (*depth).max(level);
        // Each of the node's (at most WIDTH) children holds `per` items.
        let mut per = MAX_LEAF_ITEMS;
        while per * WIDTH < count {
            per *= WIDTH;
        }
        let at = self.nodes.len();
        self.nodes.push(Node::EMPTY);
        for (k, start) in (first..first + count).step_by(per).enumerate() {
            let n = per.min(first + count - start);
            let child = self.leaf_child(start, n, aabb, level + 1, depth);
            self.nodes[at].set(k, aabb, child);
        }
        Child::inner(at as u32)
    }

    /// Approximate memory held, in bytes.
    fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
    }

    /// The leaf, where the tree is one node holding one leaf (as `collapse` stores a
    /// tree whose root is a leaf).
    fn sole_leaf(&self) -> Option<Child> {
        let [node] = self.nodes.as_slice() else {
            return None;
        };
        let empty = |k: usize| node.bounds[0][k] > node.bounds[1][k];
        (!empty(0) && (1..WIDTH).all(empty))
            .then_some(node.child[0])
            .filter(|c| c.as_leaf().is_some())
    }

    /// Visits the leaves the ray enters before `t_max`, nearest box first, calling
    /// `visit(first, count, t_max)` with the leaf's items; `visit` may lower `t_max` (a
    /// closer hit), which prunes what is left, and returns `true` to stop.
    #[inline(always)]
    fn traverse(
        &self,
        ray: &BoxRay,
        t_max: &mut f32,
        tally: &mut impl Tally,
        mut visit: impl FnMut(usize, usize, &mut f32) -> bool,
    ) {
        let Some(root) = self.root else { return };
        // Uninitialised: a zeroed stack would be written in full for every query, and
        // a path traverses one mesh BVH per instance its rays enter.
        let mut local = [std::mem::MaybeUninit::<(Child, f32)>::uninit(); STACK];
        let mut heap;
        let stack: &mut [std::mem::MaybeUninit<(Child, f32)>] = if self.stack_needed <= STACK {
            &mut local
        } else {
            heap = vec![std::mem::MaybeUninit::uninit(); self.stack_needed];
            &mut heap
        };
        let mut top = 0;
        let mut current = root;
        loop {
            if let Some((first, count)) = current.as_leaf() {
                if visit(first, count, t_max) {
                    return;
                }
            } else {
                let node = &self.nodes[current.0 as usize];
                tally.node();
                let t = ray.enter(node, *t_max);
                // The children entered, nearest last: the nearest is visited next, the
                // others wait on the stack, farthest deepest.
                let mut hits = [(Child(0), 0.0f32); WIDTH];
                let mut n = 0;
                for (k, &tk) in t.iter().enumerate() {
                    if tk < f32::INFINITY {
                        let mut j = n;
                        while j > 0 && hits[j - 1].1 < tk {
                            hits[j] = hits[j - 1];
                            j -= 1;
                        }
                        hits[j] = (node.child[k], tk);
                        n += 1;
                    }
                }
                if n > 0 {
                    for &h in &hits[..n - 1] {
                        stack[top].write(h);
                        top += 1;
                    }
                    current = hits[n - 1].0;
                    continue;
                }
            }
            // Next: the nearest waiting child still in front of the closest hit.
            loop {
                if top == 0 {
                    return;
                }
                top -= 1;
                // SAFETY: entries below `top` were all written above.
                let (child, t_enter) = unsafe { stack[top].assume_init() };
                if t_enter <= *t_max {
                    current = child;
                    break;
                }
            }
        }
    }
}

/// A binary BVH with each node's primitive count, and which nodes a collapse makes
/// leaves: `bvh2`'s own, and every subtree of at most `merge` primitives.
struct Subtrees<'b> {
    bvh2: &'b Bvh2,
    /// Primitives under each node.
    count: Vec<usize>,
    merge: usize,
}

impl<'b> Subtrees<'b> {
    fn of(bvh2: &'b Bvh2, merge: usize) -> Self {
        // Post-order with a stack of its own (a degenerate mesh's binary tree may be
        // deeper than a thread's stack would take recursion): a node is counted once
        // both its children are.
        let nodes = &bvh2.nodes;
        let mut counts = vec![0; nodes.len()];
        let mut stack: Vec<(usize, bool)> = Vec::new();
        if !nodes.is_empty() {
            stack.push((0, false));
        }
        while let Some((i, children_done)) = stack.pop() {
            let n = &nodes[i];
            let c = n.first_index as usize;
            if n.is_leaf() {
                counts[i] = n.prim_count as usize;
            } else if children_done {
                counts[i] = counts[c] + counts[c + 1];
            } else {
                stack.extend([(i, true), (c, false), (c + 1, false)]);
            }
        }
        Self {
            bvh2,
            count: counts,
            merge,
        }
    }

    fn is_leaf(&self, i: usize) -> bool {
        self.bvh2.nodes[i].is_leaf() || self.count[i] <= self.merge
    }

    /// The primitives under node `i`, in the tree's order.
    fn prims(&self, i: usize) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.count[i]);
        let mut stack = vec![i];
        while let Some(j) = stack.pop() {
            let n = &self.bvh2.nodes[j];
            if n.is_leaf() {
                let first = n.first_index as usize;
                out.extend_from_slice(
                    &self.bvh2.primitive_indices[first..first + n.prim_count as usize],
                );
            } else {
                // The right child pushed first: the left one's primitives come first.
                stack.extend([n.first_index as usize + 1, n.first_index as usize]);
            }
        }
        out
    }
}

/// [`WIDTH`] triangles, one array per coordinate of a vertex and two edges: the Möller–
/// Trumbore test of one ray against all of them at once. Unused lanes hold a degenerate
/// triangle, which no ray hits.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
pub struct TriPack {
    /// `[v0 x, y, z, e1 x, y, z, e2 x, y, z]` with e1 = v1 − v0, e2 = v2 − v0.
    c: [[f32; WIDTH]; 9],
    /// Each lane's triangle (an index the caller chose), `u32::MAX` where unused.
    pub ids: [u32; WIDTH],
}

impl TriPack {
    /// The pack of up to [`WIDTH`] triangles, each with the id it is reported by.
    fn new<'t>(tris: impl IntoIterator<Item = (u32, &'t Triangle)>) -> Self {
        let mut p = TriPack {
            c: [[0.0; WIDTH]; 9],
            ids: [u32::MAX; WIDTH],
        };
        for (k, (id, t)) in tris.into_iter().enumerate() {
            let (e1, e2) = (t.v1 - t.v0, t.v2 - t.v0);
            for a in 0..3 {
                p.c[a][k] = t.v0[a];
                p.c[3 + a][k] = e1[a];
                p.c[6 + a][k] = e2[a];
            }
            p.ids[k] = id;
        }
        p
    }

    /// Per lane, the hit distance within `[t_min, t_max]` and the barycentrics
    /// (weights of v1 and v2); `t = +∞` where the lane's triangle is missed. The same
    /// arithmetic as the scalar Möller–Trumbore test of [`crate::accel`].
    #[inline(always)]
    pub fn intersect(
        &self,
        o: Vec3A,
        d: Vec3A,
        t_min: f32,
        t_max: f32,
    ) -> ([f32; WIDTH], [f32; WIDTH], [f32; WIDTH]) {
        let c = &self.c;
        let mut t = [f32::INFINITY; WIDTH];
        let mut us = [0.0; WIDTH];
        let mut vs = [0.0; WIDTH];
        for k in 0..WIDTH {
            let (e1x, e1y, e1z) = (c[3][k], c[4][k], c[5][k]);
            let (e2x, e2y, e2z) = (c[6][k], c[7][k], c[8][k]);
            // p = d × e2
            let (px, py, pz) = (
                d.y * e2z - d.z * e2y,
                d.z * e2x - d.x * e2z,
                d.x * e2y - d.y * e2x,
            );
            let det = e1x * px + e1y * py + e1z * pz;
            let inv = 1.0 / det;
            let (sx, sy, sz) = (o.x - c[0][k], o.y - c[1][k], o.z - c[2][k]);
            let u = (sx * px + sy * py + sz * pz) * inv;
            // q = s × e1
            let (qx, qy, qz) = (
                sy * e1z - sz * e1y,
                sz * e1x - sx * e1z,
                sx * e1y - sy * e1x,
            );
            let v = (d.x * qx + d.y * qy + d.z * qz) * inv;
            let dist = (e2x * qx + e2y * qy + e2z * qz) * inv;
            let hit = det.abs() >= 1e-30
                && (0.0..=1.0).contains(&u)
                && v >= 0.0
                && u + v <= 1.0
                && dist >= t_min
                && dist <= t_max;
            t[k] = if hit { dist } else { f32::INFINITY };
            us[k] = u;
            vs[k] = v;
        }
        (t, us, vs)
    }
}

/// Most triangles sharing one bounding box (bit for bit) that go into `obvhs`'s build as
/// they are. Its PLOC build pairs each cluster with the neighbour whose union has the
/// least area, and where the areas tie (copies of one box) every cluster picks its
/// farthest candidate, so that one pair merges a pass: quadratic time (50,000 coincident
/// triangles took 68 s to build, 15,000 took 7 s).
const MAX_SHARED_BOX: usize = 16;

/// The triangles grouped by their bounding box, in order of first appearance, where
/// more than [`MAX_SHARED_BOX`] share one; `None` for any other mesh, which is built as
/// it is.
fn shared_boxes(tris: &[Triangle]) -> Option<Vec<Vec<u32>>> {
    let key = |t: &Triangle| {
        let b = t.aabb();
        [b.min, b.max].map(|v| [v.x, v.y, v.z].map(f32::to_bits))
    };
    let mut sorted: Vec<([[u32; 3]; 2], u32)> = tris
        .iter()
        .enumerate()
        .map(|(i, t)| (key(t), i as u32))
        .collect();
    sorted.sort_unstable();
    let largest = sorted
        .chunk_by(|a, b| a.0 == b.0)
        .map(<[_]>::len)
        .max()
        .unwrap_or(0);
    if largest <= MAX_SHARED_BOX {
        return None;
    }
    let mut groups: Vec<Vec<u32>> = sorted
        .chunk_by(|a, b| a.0 == b.0)
        .map(|g| g.iter().map(|&(_, i)| i).collect())
        .collect();
    groups.sort_unstable_by_key(|g| g[0]);
    Some(groups)
}

/// A mesh's triangles in a wide BVH.
#[derive(Clone, Debug, Default)]
pub struct MeshBvh {
    bvh: WideBvh,
    packs: Vec<TriPack>,
}

/// A hit on a mesh: distance, triangle (original index), barycentrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshHit {
    /// Distance along the ray (in units of its direction's length).
    pub t: f32,
    /// The triangle's index in the mesh.
    pub triangle: u32,
    /// Weight of the triangle's second vertex.
    pub u: f32,
    /// Weight of the triangle's third vertex.
    pub v: f32,
}

impl MeshBvh {
    /// Builds the BVH of `tris` (their order is the triangles' indices).
    pub fn build(tris: &[Triangle]) -> Self {
        Self::build_with(tris, MESH_BUILD)
    }

    /// Builds the BVH of `tris` with `params` (leaves of at most [`WIDTH`] triangles).
    pub fn build_with(tris: &[Triangle], params: BvhBuildParams) -> Self {
        if tris.is_empty() {
            return Self::default();
        }
        let params = BvhBuildParams {
            max_prims_per_leaf: params.max_prims_per_leaf.min(WIDTH as u32),
            ..params
        };
        let mut packs = Vec::new();
        let mut leaf = |prims: &[u32]| {
            let first = packs.len();
            for chunk in prims.chunks(WIDTH) {
                packs.push(TriPack::new(chunk.iter().map(|&i| (i, &tris[i as usize]))));
            }
            (first, packs.len() - first)
        };
        let bvh = match shared_boxes(tris) {
            None => {
                let bvh2 = build_bvh2_from_tris(tris, params, &mut Duration::default());
                WideBvh::collapse(&bvh2, MERGE_TRIANGLES, leaf)
            }
            Some(groups) => {
                // One triangle stands for each group in the build; a leaf then takes
                // every triangle of the groups it holds.
                let standing: Vec<Triangle> = groups.iter().map(|g| tris[g[0] as usize]).collect();
                let bvh2 = build_bvh2_from_tris(&standing, params, &mut Duration::default());
                WideBvh::collapse(&bvh2, MERGE_TRIANGLES, |prims| {
                    let members: Vec<u32> = prims
                        .iter()
                        .flat_map(|&g| groups[g as usize].iter().copied())
                        .collect();
                    leaf(&members)
                })
            }
        };
        Self { bvh, packs }
    }

    /// Approximate memory held, in bytes.
    pub fn memory_bytes(&self) -> usize {
        self.bvh.memory_bytes() + self.packs.len() * std::mem::size_of::<TriPack>()
    }

    /// One BVH over `parts`, meshes that share the caller's space (placed by the
    /// identity), each with its box and the offset added to its triangles' indices: a
    /// top level over the boxes whose leaves are the meshes' roots, so a ray passes from
    /// the top level into a mesh's nodes as from one node to the next, with no second
    /// traversal to set up. Each mesh keeps its own tree, so its hits are the ones its
    /// own BVH finds.
    pub fn stitch(parts: &[(&MeshBvh, Aabb, u32)]) -> Self {
        let boxes: Vec<Aabb> = parts.iter().map(|p| p.1).collect();
        let mut out = Self::default();
        if boxes.is_empty() {
            return out;
        }
        // The top level an instance per box would have.
        let BoxBvh { bvh: top, order } = BoxBvh::build(&boxes);
        let top_nodes = top.nodes.len();
        out.bvh.nodes = top.nodes;
        // Each part's root, as a child of the stitched tree.
        let mut roots = Vec::with_capacity(parts.len());
        let mut deepest = 0;
        for &(mesh, _, id_offset) in parts {
            let (node_offset, pack_offset) = (out.bvh.nodes.len(), out.packs.len());
            let moved = |c: Child| match c.as_leaf() {
                Some((first, count)) => Child::leaf(first + pack_offset, count),
                None => Child::inner(c.0 + node_offset as u32),
            };
            out.bvh.nodes.extend(mesh.bvh.nodes.iter().map(|n| Node {
                child: n.child.map(moved),
                ..*n
            }));
            out.packs.extend(mesh.packs.iter().map(|p| {
                TriPack {
                    ids: p
                        .ids
                        .map(|id| if id == u32::MAX { id } else { id + id_offset }),
                    ..*p
                }
            }));
            // A mesh of one leaf enters as that leaf: its one node would test the box
            // the top level has just tested.
            let root = match mesh.bvh.sole_leaf() {
                Some(leaf) => Some(leaf),
                None => mesh.bvh.root,
            };
            roots.push(root.map(moved));
            deepest = deepest.max(mesh.bvh.stack_needed);
        }
        // The top level's leaves (one part each) become the parts' roots; an empty
        // part's slot is emptied.
        let part_of = |c: Child| {
            c.as_leaf().map(|(first, count)| {
                assert_eq!(count, 1, "the top level's leaves hold one box each");
                order[first] as usize
            })
        };
        for n in 0..top_nodes {
            for k in 0..WIDTH {
                let node = &mut out.bvh.nodes[n];
                if node.bounds[0][k] > node.bounds[1][k] {
                    continue;
                }
                if let Some(part) = part_of(node.child[k]) {
                    match roots[part] {
                        Some(root) => node.child[k] = root,
                        None => node.set(k, &Aabb::empty(), Child(0)),
                    }
                }
            }
        }
        out.bvh.root = match top.root {
            Some(c) => match part_of(c) {
                Some(part) => roots[part],
                None => Some(c),
            },
            None => None,
        };
        out.bvh.stack_needed = top.stack_needed + deepest;
        out
    }

    /// The closest hit of `ray` before `*t_max`, lowering `*t_max` to it.
    #[inline(always)]
    pub fn closest(&self, ray: &BoxRay, t_max: &mut f32) -> Option<MeshHit> {
        self.closest_with(ray, t_max, &mut (), Isa::Baseline)
    }

    /// [`MeshBvh::closest`], counting its work in `tally`.
    pub fn closest_tallied(
        &self,
        ray: &BoxRay,
        t_max: &mut f32,
        tally: &mut impl Tally,
    ) -> Option<MeshHit> {
        self.closest_with(ray, t_max, tally, Isa::Baseline)
    }

    /// [`MeshBvh::closest`] with the leaves tested in `isa`'s instructions (the same
    /// answer, bit for bit), which the caller's CPU must have.
    #[inline(always)]
    pub fn closest_with(
        &self,
        ray: &BoxRay,
        t_max: &mut f32,
        tally: &mut impl Tally,
        isa: Isa,
    ) -> Option<MeshHit> {
        let mut best = None;
        let mut packs = 0;
        self.bvh.traverse(ray, t_max, tally, |first, count, t_max| {
            packs += count;
            let leaf = &self.packs[first..first + count];
            match isa {
                #[cfg(target_arch = "x86_64")]
                // SAFETY: the caller runs `Isa::Avx2` only where the CPU has AVX2.
                Isa::Avx2 => unsafe { closest_in_avx2(leaf, ray, t_max, &mut best) },
                _ => closest_in(leaf, ray, t_max, &mut best),
            }
            false
        });
        tally.packs(packs);
        best
    }

    /// Whether anything lies along `ray` before `t_max`.
    #[inline(always)]
    pub fn occluded(&self, ray: &BoxRay, t_max: f32) -> bool {
        self.occluded_with(ray, t_max, Isa::Baseline)
    }

    /// [`MeshBvh::occluded`] with the leaves tested in `isa`'s instructions, which the
    /// caller's CPU must have.
    #[inline(always)]
    pub fn occluded_with(&self, ray: &BoxRay, t_max: f32, isa: Isa) -> bool {
        let mut blocked = false;
        let mut t_max = t_max;
        self.bvh
            .traverse(ray, &mut t_max, &mut (), |first, count, t_max| {
                let leaf = &self.packs[first..first + count];
                blocked = match isa {
                    #[cfg(target_arch = "x86_64")]
                    // SAFETY: as in `closest_with`.
                    Isa::Avx2 => unsafe { blocks_avx2(leaf, ray, *t_max) },
                    _ => blocks(leaf, ray, *t_max),
                };
                blocked
            });
        blocked
    }
}

/// The closest hit in `packs` before `*t_max`, lowering `*t_max` to it and keeping it in
/// `best`.
#[inline(always)]
fn closest_in(packs: &[TriPack], ray: &BoxRay, t_max: &mut f32, best: &mut Option<MeshHit>) {
    for p in packs {
        let (t, u, v) = p.intersect(ray.origin, ray.dir, ray.t_min, *t_max);
        for k in 0..WIDTH {
            if t[k] < *t_max {
                *t_max = t[k];
                *best = Some(MeshHit {
                    t: t[k],
                    triangle: p.ids[k],
                    u: u[k],
                    v: v[k],
                });
            }
        }
    }
}

/// Whether a triangle of `packs` lies along `ray` before `t_max`.
#[inline(always)]
fn blocks(packs: &[TriPack], ray: &BoxRay, t_max: f32) -> bool {
    packs.iter().any(|p| {
        let (t, _, _) = p.intersect(ray.origin, ray.dir, ray.t_min, t_max);
        t.iter().any(|&t| t < f32::INFINITY)
    })
}

// The leaf tests compiled for AVX2: a pack's eight lanes in one register. They are
// called, not inlined, from the traversal (a leaf's tests are worth a call; inlining
// them into the traversal made it slower, BENCHMARKS.md session 14).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn closest_in_avx2(packs: &[TriPack], ray: &BoxRay, t_max: &mut f32, best: &mut Option<MeshHit>) {
    closest_in(packs, ray, t_max, best);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn blocks_avx2(packs: &[TriPack], ray: &BoxRay, t_max: f32) -> bool {
    blocks(packs, ray, t_max)
}

/// Which instructions the wide BVH's queries run with. Both give the same answers, bit
/// for bit (the same IEEE operations, lane by lane; tested in `tests/all/backends.rs`),
/// so frames do not depend on the machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The target's baseline (SSE2 on x86-64): a node's eight boxes in two registers.
    Baseline,
    /// AVX2 (x86-64): eight lanes in one instruction (what it gains: BENCHMARKS.md,
    /// sessions 14 and 15).
    Avx2,
}

impl Isa {
    /// The best this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Self::Avx2;
        }
        Self::Baseline
    }

    /// Whether this CPU runs it.
    pub fn supported(self) -> bool {
        self == Self::Baseline || Self::detect() == Self::Avx2
    }
}

/// A wide BVH over boxes (the top level: one per instance), each leaf one box.
#[derive(Clone, Debug, Default)]
pub struct BoxBvh {
    bvh: WideBvh,
    /// Each leaf item's box index.
    order: Vec<u32>,
}

impl BoxBvh {
    /// Builds the BVH of `boxes`.
    pub fn build(boxes: &[Aabb]) -> Self {
        if boxes.is_empty() {
            return Self::default();
        }
        let bvh2 = build_bvh2(boxes, INSTANCE_BUILD, &mut Duration::default());
        let mut order = Vec::with_capacity(boxes.len());
        let bvh = WideBvh::collapse(&bvh2, 0, |prims| {
            let first = order.len();
            order.extend_from_slice(prims);
            (first, prims.len())
        });
        Self { bvh, order }
    }

    /// Visits the boxes the ray enters before `*t_max`, nearest first; `visit(index,
    /// t_max)` may lower `t_max` and returns `true` to stop.
    #[inline(always)]
    pub fn traverse(
        &self,
        ray: &BoxRay,
        t_max: &mut f32,
        visit: impl FnMut(usize, &mut f32) -> bool,
    ) {
        self.traverse_tallied(ray, t_max, &mut (), visit);
    }

    /// [`BoxBvh::traverse`], counting its work in `tally`.
    #[inline(always)]
    pub fn traverse_tallied(
        &self,
        ray: &BoxRay,
        t_max: &mut f32,
        tally: &mut impl Tally,
        mut visit: impl FnMut(usize, &mut f32) -> bool,
    ) {
        self.bvh.traverse(ray, t_max, tally, |first, count, t_max| {
            self.order[first..first + count]
                .iter()
                .any(|&i| visit(i as usize, t_max))
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::vec3a;

    fn tri(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Triangle {
        Triangle {
            v0: a.into(),
            v1: b.into(),
            v2: c.into(),
        }
    }

    /// A grid of `n × n` unit squares (two triangles each) in the plane z = `z`.
    fn grid(n: usize, z: f32) -> Vec<Triangle> {
        let mut out = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f32, j as f32);
                out.push(tri([x, y, z], [x + 1.0, y, z], [x + 1.0, y + 1.0, z]));
                out.push(tri([x, y, z], [x + 1.0, y + 1.0, z], [x, y + 1.0, z]));
            }
        }
        out
    }

    /// Triangles under one node of the binary tree, up to a pack's worth, share one
    /// leaf: a mesh of eight is one pack under one node, and in a larger one every inner
    /// node has more than eight triangles beneath it.
    #[test]
    fn small_subtrees_are_one_pack() {
        let two = MeshBvh::build(&grid(2, 0.0));
        assert_eq!((two.bvh.nodes.len(), two.packs.len()), (1, 1));
        assert!(two.bvh.sole_leaf().is_some());
        let bvh = MeshBvh::build(&grid(20, 0.0));
        fn under(b: &MeshBvh, c: Child) -> usize {
            match c.as_leaf() {
                Some((first, count)) => b.packs[first..first + count]
                    .iter()
                    .map(|p| p.ids.iter().filter(|&&i| i != u32::MAX).count())
                    .sum(),
                None => {
                    let n = &b.bvh.nodes[c.0 as usize];
                    (0..WIDTH)
                        .filter(|&k| n.bounds[0][k] <= n.bounds[1][k])
                        .map(|k| {
                            let below = under(b, n.child[k]);
                            if n.child[k].as_leaf().is_none() {
                                assert!(below > MERGE_TRIANGLES, "an inner node over {below}");
                            }
                            below
                        })
                        .sum()
                }
            }
        }
        assert_eq!(under(&bvh, bvh.bvh.root.unwrap()), 800);
        let full = bvh
            .packs
            .iter()
            .flat_map(|p| p.ids)
            .filter(|&i| i != u32::MAX)
            .count();
        assert!(bvh.packs.len() * WIDTH < 2 * full, "packs under half full");
    }

    /// Many triangles in one place (a binary tree without spatial order to split
    /// them by) still build, and a ray finds them.
    #[test]
    fn coincident_triangles_build_and_are_found() {
        let t = tri([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let bvh = MeshBvh::build(&vec![t; 5_000]);
        let ray = BoxRay::new(vec3a(0.25, 0.25, 1.0), vec3a(0.0, 0.0, -1.0), 0.0);
        let hit = bvh.closest(&ray, &mut { f32::INFINITY }).expect("a hit");
        assert!(
            (hit.t - 1.0).abs() < 1e-6 && hit.triangle < 5_000,
            "{hit:?}"
        );
    }

    /// Against every triangle tested one by one: the nearest hit of rays at random
    /// through two stacked grids (many leaves, several levels of wide nodes), and
    /// what `t_min` and `t_max` cut off.
    #[test]
    fn closest_hits_equal_a_test_of_every_triangle() {
        let mut tris = grid(20, 0.0);
        tris.extend(grid(20, 2.0));
        assert!(shared_boxes(&tris).is_none());
        agrees_with_every_triangle(&tris);
    }

    /// Triangles sharing a box in large groups (a stack of 5,000 copies of one, 40 of
    /// another among a grid's) are built as one primitive per group and expanded into
    /// trees of their own, and the BVH answers as the triangles one by one do.
    #[test]
    fn stacks_of_one_box_answer_as_their_triangles() {
        let mut tris = grid(20, 0.0);
        tris.extend(grid(20, 2.0));
        let stacked = tri([3.2, 4.1, 1.0], [9.5, 4.3, 1.0], [5.0, 12.0, 1.0]);
        tris.extend(std::iter::repeat_n(stacked, 5_000));
        let copied = tris[123];
        tris.extend(std::iter::repeat_n(copied, 40));
        let groups = shared_boxes(&tris).expect("groups");
        assert_eq!(groups.iter().map(Vec::len).max(), Some(5_000));
        assert_eq!(groups.iter().map(Vec::len).sum::<usize>(), tris.len());
        agrees_with_every_triangle(&tris);
    }

    /// The test of [`closest_hits_equal_a_test_of_every_triangle`]: 2,000 rays at random
    /// through `tris` (in 0..20 × 0..20, below z = 5), closest and occluded.
    fn agrees_with_every_triangle(tris: &[Triangle]) {
        let bvh = MeshBvh::build(tris);
        let mut state = 12345u64;
        let mut rnd = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        for _ in 0..2000 {
            let o = vec3a(20.0 * rnd(), 20.0 * rnd(), 5.0 + 3.0 * rnd());
            let target = vec3a(20.0 * rnd(), 20.0 * rnd(), -1.0);
            let d = (target - o).normalize();
            let (t_min, t_max) = (4.0 * rnd(), 4.0 + 8.0 * rnd());
            let expected = tris
                .iter()
                .enumerate()
                .filter_map(|(i, t)| {
                    let p = TriPack::new([(i as u32, t)]);
                    let (ts, _, _) = p.intersect(o, d, t_min, t_max);
                    (ts[0] < f32::INFINITY).then_some(ts[0])
                })
                .min_by(f32::total_cmp);
            let mut t = t_max;
            let got = bvh.closest(&BoxRay::new(o, d, t_min), &mut t);
            assert_eq!(
                got.map(|h| h.t),
                expected,
                "ray {o} {d} in [{t_min}, {t_max}]"
            );
            if let Some(h) = got {
                assert_eq!(t, h.t, "t_max lowered to the hit");
                let p = tris[h.triangle as usize];
                let q = p.v0 * (1.0 - h.u - h.v) + p.v1 * h.u + p.v2 * h.v;
                assert!((q - (o + d * h.t)).length() < 1e-4);
            }
            assert_eq!(
                bvh.occluded(&BoxRay::new(o, d, t_min), t_max),
                expected.is_some()
            );
        }
    }

    /// `t_min` is honoured exactly: a surface 10⁻⁵ ahead is hit (`obvhs`'s traversal
    /// enters no box before 10⁻⁴), one just behind `t_min` is not.
    #[test]
    fn surfaces_just_ahead_are_hit() {
        let tris = grid(3, 0.0);
        let bvh = MeshBvh::build(&tris);
        let down = vec3a(0.0, 0.0, -1.0);
        let mut t = f32::INFINITY;
        let h = bvh
            .closest(&BoxRay::new(vec3a(1.3, 1.6, 1e-5), down, 0.0), &mut t)
            .expect("the grid just below");
        assert!((h.t - 1e-5).abs() < 1e-9, "{h:?}");
        let mut t = f32::INFINITY;
        assert!(
            bvh.closest(&BoxRay::new(vec3a(1.3, 1.6, 1e-5), down, 2e-5), &mut t)
                .is_none()
        );
    }

    /// Degenerate inputs: no triangles, one triangle (a root that is a leaf), rays
    /// along an axis (zero direction components) hitting a box face edge-on.
    #[test]
    fn small_and_edge_on_cases() {
        let empty = MeshBvh::build(&[]);
        let mut t = f32::INFINITY;
        let ray = BoxRay::new(vec3a(0.2, 0.2, 1.0), vec3a(0.0, 0.0, -1.0), 0.0);
        assert!(empty.closest(&ray, &mut t).is_none());
        assert!(!empty.occluded(&ray, f32::INFINITY));
        let one = MeshBvh::build(&[tri([0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])]);
        let h = one.closest(&ray, &mut t).expect("the one triangle");
        assert_eq!((h.triangle, h.t), (0, 1.0));
        // Along the plane's edge x = 0 (its box is flat in z and touches the ray).
        let mut t = f32::INFINITY;
        let along = BoxRay::new(vec3a(0.0, 0.5, 1.0), vec3a(0.0, 0.0, -1.0), 0.0);
        assert!(one.closest(&along, &mut t).is_some());
        let boxes = BoxBvh::build(&[]);
        let mut t = f32::INFINITY;
        let mut visited = 0;
        boxes.traverse(&ray, &mut t, |_, _| {
            visited += 1;
            false
        });
        assert_eq!(visited, 0);
    }

    /// The top level visits every box the ray crosses, nearest first, and stops when
    /// asked.
    #[test]
    fn boxes_are_visited_nearest_first() {
        let boxes: Vec<Aabb> = (0..40)
            .map(|i| {
                let x = i as f32 * 2.0;
                Aabb::new(vec3a(x, -1.0, -1.0), vec3a(x + 1.0, 1.0, 1.0))
            })
            .collect();
        let bvh = BoxBvh::build(&boxes);
        let ray = BoxRay::new(vec3a(-5.0, 0.0, 0.0), vec3a(1.0, 0.0, 0.0), 0.0);
        let mut seen = Vec::new();
        let mut t = f32::INFINITY;
        bvh.traverse(&ray, &mut t, |i, _| {
            seen.push(i);
            false
        });
        let mut sorted = seen.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..40).collect::<Vec<_>>());
        let mut first = Vec::new();
        bvh.traverse(&ray, &mut t, |i, _| {
            first.push(i);
            first.len() == 3
        });
        assert_eq!(first, [0, 1, 2], "nearest first, and stopped at the third");
    }
}
