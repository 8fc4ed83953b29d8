//! obvhs's 8-wide BVH with its child boxes decoded to `f32`, and our traversal of it: an
//! any-hit loop for shadow rays ([`WideBvh::any_hit`]), a closest-hit loop
//! ([`WideBvh::closest_hit`]), and both for packets of rays walking the tree together
//! ([`WideBvh::any_hit_packet`], [`WideBvh::closest_hit_packet`]).
//!
//! A `CwBvhNode` stores each child box as 8-bit offsets from the node's corner, so every
//! node visit converts 48 bytes to floats one lane at a time before any slab test; on a
//! million-triangle mesh that decoding was most of a shadow ray's cost. [`WideBvh`] keeps
//! obvhs's tree and leaf order but stores the boxes as floats, rounded outwards and padded
//! so each contains its quantised box, in a layout two 4-lane slab tests (or one 8-lane AVX
//! test) read directly: 256 bytes per node instead of 80. Each leaf's triangles (1 to 3)
//! are kept in place as nine rows of floats ([`TrianglePack`]), 36 bytes a reference plus
//! its 4-byte triangle index, so a ray tests a whole leaf at once in four lanes (a fixed
//! 4-lane pack per leaf took 160 bytes, 90 a triangle on a grid mesh, and the leaves were
//! most of the tree's memory). The loops keep their own stack, sized from the tree's depth,
//! so no tree can overflow it.

use super::{cross3, dot3, EdgeTriangle, EDGE_EPSILON, LOCAL_RADIUS};
use glam::{Vec3A, Vec4};
use obvhs::cwbvh::node::CwBvhNode;

/// One node: the boxes of up to 8 children and where each leads.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub struct WideNode {
    /// Child slab planes: `planes[2·axis + side][half]` holds, for children `4·half ..
    /// 4·half + 3`, the box's minimum (`side` 0) or maximum (`side` 1) along `axis`, in the
    /// BVH's normalised frame. An empty slot has the empty box `[+∞, −∞]`.
    pub planes: [[Vec4; 2]; 6],
    /// Per child: the index of an inner child's node, or a leaf's first reference (see
    /// [`WideBvh::leaves`]).
    pub child: [u32; 8],
    /// Per child: a leaf's primitive count (0 for inner children and empty slots).
    pub count: [u8; 8],
    /// Bit `c` set when child `c` is an inner node.
    pub inner: u8,
}

// `hit_children_avx` reads each `planes[k]` row, 8 floats, with one aligned 32-byte load:
// the layout must keep every row on a 32-byte boundary.
const _: () = assert!(std::mem::size_of::<[Vec4; 2]>() == 32);
const _: () = assert!(std::mem::align_of::<WideNode>() % 32 == 0);
const _: () = assert!(std::mem::offset_of!(WideNode, planes) % 32 == 0);

/// The triangles of one leaf (1 to 3), read in place from [`WideBvh::leaves`] for a
/// 4-lane test.
#[derive(Clone, Copy)]
pub struct TrianglePack<'a> {
    /// From the leaf's first float on: nine rows of `count` floats, the first corners' x,
    /// y, z, then the edges `v1 − v0` and `v2 − v0` by axis; lane `k` of every row is
    /// triangle `ids[k]`. A row is read four floats at a time, so a lane past `count` reads
    /// the next row (or the padding at the end), and is masked off.
    pub rows: &'a [f32],
    /// Per lane, the index of the triangle in the order the meshes were given (a triangle
    /// split over several leaves keeps its one index).
    pub ids: &'a [u32],
    /// The leaf's triangle count.
    pub count: usize,
}

/// Floats of padding at the end of [`WideBvh::leaves`], so a 4-float read of a leaf's last
/// row stays inside.
const LEAF_PAD: usize = 3;

/// Bits of a leaf's first reference in a closest-hit stack entry (the count and [`LEAF`]
/// take the top three).
const FIRST_BITS: u32 = 29;

/// The decoded tree; `nodes[0]` is the root.
pub struct WideBvh {
    /// Nodes in obvhs's order.
    pub nodes: Vec<WideNode>,
    /// Every leaf's triangles, 36 bytes a reference, at `9 · first` for the leaf of
    /// references `first .. first + count` (see [`TrianglePack::rows`]), then [`LEAF_PAD`]
    /// zeros.
    pub leaves: Vec<f32>,
    /// Per reference, the triangle's index in mesh order (obvhs's `primitive_indices`).
    pub ids: Vec<u32>,
    /// Traversal stack entries a loop can need: `7·depth + 1` (a visited node leaves at
    /// most 7 siblings behind per level).
    stack_need: usize,
}

/// Traversal stack held on the call stack; deeper trees get one on the heap.
const STACK: usize = 128;

/// Padding of every decoded box, normalised-frame units (10⁻⁶ of the scene's radius):
/// obvhs's pre-split clips triangles with rounded arithmetic, so a clipped box can end
/// half an ulp inside its piece of triangle; the pad also covers the [`EDGE_EPSILON`]
/// widening of the triangle test.
const BOX_PAD: f32 = 1e-6 * LOCAL_RADIUS;

/// A ray prepared for slab tests: origin, direction, reciprocal direction and which side
/// of each slab it enters first.
pub struct SlabRay {
    origin: [Vec4; 3],
    dir: [Vec4; 3],
    inv_dir: [Vec4; 3],
    near: [usize; 3],
}

impl SlabRay {
    /// Prepare `origin + t·dir` (normalised frame). The reciprocals are IEEE (`1/±0 =
    /// ±∞`), so a ray parallel to a slab is inside it for every `t` or for none; the `0·∞`
    /// of an origin exactly on such a slab's plane gives NaN, which the slab tests ignore
    /// (they keep the other operand), so the box counts as met — never a miss by rounding.
    #[inline(always)]
    pub fn new(origin: Vec3A, dir: Vec3A) -> SlabRay {
        let inv_dir = [1.0 / dir.x, 1.0 / dir.y, 1.0 / dir.z];
        SlabRay {
            origin: [Vec4::splat(origin.x), Vec4::splat(origin.y), Vec4::splat(origin.z)],
            dir: [Vec4::splat(dir.x), Vec4::splat(dir.y), Vec4::splat(dir.z)],
            inv_dir: inv_dir.map(Vec4::splat),
            near: [0, 1, 2].map(|a| 2 * a + inv_dir[a].is_sign_negative() as usize),
        }
    }
}

impl WideBvh {
    /// Decode an obvhs CWBVH (same tree) over `triangles`, whose leaves hold the references
    /// `order[first .. first + count]` (obvhs's `primitive_indices`: indices into
    /// `triangles`).
    pub fn from_cwbvh(nodes: &[CwBvhNode], triangles: &[EdgeTriangle], order: &[u32]) -> WideBvh {
        let nodes: Vec<WideNode> = nodes.iter().map(decode).collect();
        assert!(order.len() < 1 << FIRST_BITS, "{} triangle references: more than a closest-hit stack entry can name", order.len());
        // A CWBVH's leaves cover the references once each, as ranges.
        let mut leaves = vec![0.0f32; 9 * order.len() + LEAF_PAD];
        for n in &nodes {
            for c in (0..8).filter(|&c| n.inner >> c & 1 == 0 && n.count[c] > 0) {
                let (first, count) = (n.child[c] as usize, n.count[c] as usize);
                write_leaf(
                    &mut leaves[9 * first..9 * (first + count)],
                    order[first..first + count].iter().map(|&i| &triangles[i as usize]),
                );
            }
        }
        // Depth by a walk from the root, not relying on the order of the nodes.
        let (mut depth, mut todo) = (0usize, vec![(0u32, 1usize)]);
        while let Some((i, d)) = todo.pop() {
            depth = depth.max(d);
            let n = &nodes[i as usize];
            todo.extend((0..8).filter(|c| n.inner >> c & 1 == 1).map(|c| (n.child[c], d + 1)));
        }
        WideBvh { stack_need: 7 * depth + 1, nodes, leaves, ids: order.to_vec() }
    }

    /// The leaf of references `first .. first + count`.
    #[inline(always)]
    pub fn pack(&self, first: u32, count: usize) -> TrianglePack<'_> {
        let first = first as usize;
        TrianglePack { rows: &self.leaves[9 * first..9 * (first + count) + LEAF_PAD], ids: &self.ids[first..first + count], count }
    }

    /// True when `ray` hits a triangle in a leaf of the children `test` reports (a
    /// [`WideNode::hit_children`] mask): an any-hit query that stops at the first hit, in no
    /// particular order (which does not matter for a yes/no answer).
    #[inline(always)]
    pub fn any_hit(&self, ray: &SlabRay, test: impl Fn(&WideNode) -> u32) -> bool {
        let hit = |c: (u32, u8)| self.pack(c.0, c.1 as usize).hit(ray);
        if self.stack_need <= STACK {
            self.any_hit_in(&mut [0u32; STACK], test, hit)
        } else {
            self.any_hit_in(&mut vec![0u32; self.stack_need], test, hit)
        }
    }

    /// [`WideBvh::any_hit`] with a given stack of at least `stack_need` entries.
    #[inline(always)]
    fn any_hit_in(&self, stack: &mut [u32], test: impl Fn(&WideNode) -> u32, hit: impl Fn((u32, u8)) -> bool) -> bool {
        let mut top = 0usize;
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            let hits = test(n);
            let mut leaves = hits & !(n.inner as u32);
            while leaves != 0 {
                let c = leaves.trailing_zeros() as usize;
                leaves &= leaves - 1;
                if hit((n.child[c], n.count[c])) {
                    return true;
                }
            }
            push_each(stack, &mut top, hits & n.inner as u32, |c| n.child[c]);
            if top == 0 {
                return false;
            }
            top -= 1;
            node = stack[top];
        }
    }

    /// Which of `rays` (at most 32) hit a triangle: bit `k` of the answer is
    /// [`WideBvh::any_hit`] of `rays[k]` (`test` the same node test). The rays walk the tree
    /// together, each node fetched once for all the rays that reach it: a node is tested
    /// for every ray still live in the mask it was pushed with, and a child is pushed once
    /// with the mask of the rays that meet its box. Each ray meets the same boxes and
    /// triangles, with the same tests, as it would alone, so every bit is the single ray's
    /// answer; rays found occluded drop out of every mask.
    #[inline(always)]
    pub fn any_hit_packet(&self, rays: &[SlabRay], test: impl Fn(&WideNode, &SlabRay) -> u32) -> u32 {
        debug_assert!(rays.len() <= 32);
        let live = if rays.len() == 32 { u32::MAX } else { (1u32 << rays.len()) - 1 };
        if live == 0 {
            return 0;
        }
        if self.stack_need <= STACK {
            self.any_hit_packet_in(&mut [(0u32, 0u32); STACK], rays, live, test)
        } else {
            self.any_hit_packet_in(&mut vec![(0u32, 0u32); self.stack_need], rays, live, test)
        }
    }

    #[inline(always)]
    fn any_hit_packet_in(&self, stack: &mut [(u32, u32)], rays: &[SlabRay], live: u32, test: impl Fn(&WideNode, &SlabRay) -> u32) -> u32 {
        let (mut top, mut next, mut done) = (0usize, (0u32, live), 0u32);
        loop {
            let (node, mask) = (next.0, next.1 & !done);
            if mask != 0 {
                let n = &self.nodes[node as usize];
                let (meets, any) = children_met(mask, |r| test(n, &rays[r]));
                let mut leaves = any & !(n.inner as u32);
                while leaves != 0 {
                    let c = leaves.trailing_zeros() as usize;
                    leaves &= leaves - 1;
                    let pack = self.pack(n.child[c], n.count[c] as usize);
                    let mut todo = meets[c] & !done;
                    while todo != 0 {
                        let r = todo.trailing_zeros();
                        todo &= todo - 1;
                        if pack.hit(&rays[r as usize]) {
                            done |= 1 << r;
                        }
                    }
                }
                if done == live {
                    return done;
                }
                push_each(stack, &mut top, any & n.inner as u32, |c| (n.child[c], meets[c]));
            }
            if top == 0 {
                return done;
            }
            top -= 1;
            next = stack[top];
        }
    }

    /// The nearest hits of `rays` (at most 32) into `best`: `best[k]` becomes what
    /// [`WideBvh::closest_hit`] gives for `rays[k]` (`test` the same node test, here given
    /// each ray's nearest hit so far as `tmax`). The rays walk the tree together, a child
    /// pushed once with the mask of the rays that meet its box, children nearest first by
    /// the smallest entry of any of those rays. Each ray tests a box against its own
    /// nearest hit so far, and its answer, the nearest hit with ties to the lowest index,
    /// does not depend on the order it meets the triangles in, so every `best[k]` is the
    /// single ray's.
    #[inline(always)]
    pub fn closest_hit_packet(
        &self,
        rays: &[SlabRay],
        best: &mut [Option<(f32, usize)>],
        test: impl Fn(&WideNode, &SlabRay, f32) -> (u32, [f32; 8]),
    ) {
        debug_assert!(rays.len() <= 32 && best.len() >= rays.len());
        let live = if rays.len() == 32 { u32::MAX } else { (1u32 << rays.len()) - 1 };
        best[..rays.len()].fill(None);
        if live == 0 {
            return;
        }
        if self.stack_need <= STACK {
            self.closest_hit_packet_in(&mut [(0u32, 0u32); STACK], rays, best, live, test)
        } else {
            self.closest_hit_packet_in(&mut vec![(0u32, 0u32); self.stack_need], rays, best, live, test)
        }
    }

    #[inline(always)]
    fn closest_hit_packet_in(
        &self,
        stack: &mut [(u32, u32)],
        rays: &[SlabRay],
        best: &mut [Option<(f32, usize)>],
        live: u32,
        test: impl Fn(&WideNode, &SlabRay, f32) -> (u32, [f32; 8]),
    ) {
        let (mut top, mut next) = (0usize, (0u32, live));
        loop {
            let (node, mask) = next;
            if node & LEAF != 0 {
                let pack = self.pack(node & ((1 << FIRST_BITS) - 1), (node >> FIRST_BITS & 3) as usize);
                let mut todo = mask;
                while todo != 0 {
                    let r = todo.trailing_zeros() as usize;
                    todo &= todo - 1;
                    best[r] = pack.nearest(&rays[r], best[r]);
                }
            } else {
                let n = &self.nodes[node as usize];
                // Each child's key: the smallest entry of the rays that meet it.
                let mut key = [f32::INFINITY; 8];
                let (meets, any) = children_met(mask, |r| {
                    let (hits, entry) = test(n, &rays[r], best[r].map_or(f32::INFINITY, |b| b.0));
                    for (c, k) in key.iter_mut().enumerate() {
                        if hits >> c & 1 == 1 {
                            *k = k.min(entry[c]);
                        }
                    }
                    hits
                });
                push_nearest_last(stack, &mut top, any, &key, |c| (n.stack_entry(c), meets[c]));
            }
            if top == 0 {
                return;
            }
            top -= 1;
            next = stack[top];
        }
    }

    /// The nearest hit `(t, primitive)` along `ray` within `[0, ∞)`; among hits at exactly
    /// the same `t`, the lowest primitive index, so the answer does not depend on the order
    /// the tree is walked in (a packet walks it in another order and gives the same hit).
    /// Children, leaves and inner nodes alike, are visited nearest entry first; a child is
    /// skipped when its entry lies beyond the nearest hit so far, both when its parent is
    /// tested and again when it is popped. `test(node, tmax)` is
    /// [`WideNode::hit_children_entry`] or its AVX twin.
    #[inline(always)]
    pub fn closest_hit(&self, ray: &SlabRay, test: impl Fn(&WideNode, f32) -> (u32, [f32; 8])) -> Option<(f32, usize)> {
        if self.stack_need <= STACK {
            self.closest_hit_in(&mut [(0u32, 0.0f32); STACK], ray, test)
        } else {
            self.closest_hit_in(&mut vec![(0u32, 0.0f32); self.stack_need], ray, test)
        }
    }

    #[inline(always)]
    fn closest_hit_in(
        &self,
        stack: &mut [(u32, f32)],
        ray: &SlabRay,
        test: impl Fn(&WideNode, f32) -> (u32, [f32; 8]),
    ) -> Option<(f32, usize)> {
        // A stack entry is (node or leaf, entry distance), see `WideNode::stack_entry`.
        let mut top = 0usize;
        let mut next = (0u32, 0.0f32);
        let mut best: Option<(f32, usize)> = None;
        loop {
            let tmax = best.map_or(f32::INFINITY, |b| b.0);
            if next.1 <= tmax {
                if next.0 & LEAF != 0 {
                    best = self.pack(next.0 & ((1 << FIRST_BITS) - 1), (next.0 >> FIRST_BITS & 3) as usize).nearest(ray, best);
                } else {
                    let n = &self.nodes[next.0 as usize];
                    let (hits, entry) = test(n, tmax);
                    push_nearest_last(stack, &mut top, hits, &entry, |c| (n.stack_entry(c), entry[c]));
                }
            }
            if top == 0 {
                return best;
            }
            top -= 1;
            next = stack[top];
        }
    }
}

/// Push `entry(c)` for every set bit `c` of `bits`, farthest `key[c]` first (equal keys in
/// bit order), so the nearest is popped next.
#[inline(always)]
fn push_nearest_last<T>(stack: &mut [T], top: &mut usize, mut bits: u32, key: &[f32; 8], entry: impl Fn(usize) -> T) {
    let mut order = [(0.0f32, 0usize); 8];
    let mut count = 0;
    while bits != 0 {
        let c = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        let mut k = count;
        while k > 0 && order[k - 1].0 < key[c] {
            order[k] = order[k - 1];
            k -= 1;
        }
        order[k] = (key[c], c);
        count += 1;
    }
    for &(_, c) in &order[..count] {
        stack[*top] = entry(c);
        *top += 1;
    }
}

/// Push `entry(c)` for every set bit `c` of `bits`, lowest first.
#[inline(always)]
fn push_each<T>(stack: &mut [T], top: &mut usize, mut bits: u32, entry: impl Fn(usize) -> T) {
    while bits != 0 {
        let c = bits.trailing_zeros() as usize;
        bits &= bits - 1;
        stack[*top] = entry(c);
        *top += 1;
    }
}

/// Per child of a node, the rays of `mask` whose node test (`test(ray)`, a child mask)
/// reports it, and the union of the tests.
#[inline(always)]
fn children_met(mask: u32, mut test: impl FnMut(usize) -> u32) -> ([u32; 8], u32) {
    let (mut meets, mut any) = ([0u32; 8], 0u32);
    let mut todo = mask;
    while todo != 0 {
        let r = todo.trailing_zeros();
        todo &= todo - 1;
        let mut hits = test(r as usize);
        any |= hits;
        while hits != 0 {
            let c = hits.trailing_zeros() as usize;
            hits &= hits - 1;
            meets[c] |= 1 << r;
        }
    }
    (meets, any)
}

/// Marks a closest-hit stack entry as a leaf.
const LEAF: u32 = 1 << 31;

/// Write triangles (1 to 3) as a leaf's nine rows (see [`TrianglePack::rows`]).
fn write_leaf<'a>(out: &mut [f32], tris: impl ExactSizeIterator<Item = &'a EdgeTriangle>) {
    let count = tris.len();
    for (k, t) in tris.enumerate() {
        for (part, v) in [t.v0, t.e1, t.e2].into_iter().enumerate() {
            for axis in 0..3 {
                out[(3 * part + axis) * count + k] = v[axis];
            }
        }
    }
}

/// `p + extent·q` rounded down (`up == false`) or up, so the float box contains the
/// quantised one.
fn plane(p: f32, extent: f32, q: u8, up: bool) -> f32 {
    let exact = p as f64 + extent as f64 * q as f64;
    let v = exact as f32;
    match (up, (v as f64).partial_cmp(&exact)) {
        (false, Some(std::cmp::Ordering::Greater)) => v.next_down(),
        (true, Some(std::cmp::Ordering::Less)) => v.next_up(),
        _ => v,
    }
}

fn decode(n: &CwBvhNode) -> WideNode {
    let extent = n.e.map(|e| f32::from_bits((e as u32) << 23));
    let q = [[n.child_min_x, n.child_max_x], [n.child_min_y, n.child_max_y], [n.child_min_z, n.child_max_z]];
    let mut planes = [[Vec4::ZERO; 2]; 6];
    for axis in 0..3 {
        for side in 0..2 {
            let mut v = [0.0f32; 8];
            for (c, v) in v.iter_mut().enumerate() {
                *v = match (n.child_meta[c], side) {
                    (0, 0) => f32::INFINITY,
                    (0, _) => f32::NEG_INFINITY,
                    (_, 0) => plane(n.p[axis], extent[axis], q[axis][side][c], false) - BOX_PAD,
                    _ => plane(n.p[axis], extent[axis], q[axis][side][c], true) + BOX_PAD,
                };
            }
            planes[2 * axis + side] = [Vec4::from_slice(&v[..4]), Vec4::from_slice(&v[4..])];
        }
    }
    // obvhs's child metadata: an inner child's byte is `001·(24 + slot)` with its node at
    // `child_base_idx` + the number of inner slots before it; a leaf's byte holds its first
    // primitive (low 5 bits, from `primitive_base_idx`) and its count in unary (high 3).
    let (mut inner, mut child, mut count) = (0u8, [0u32; 8], [0u8; 8]);
    for (c, &meta) in n.child_meta.iter().enumerate() {
        if meta & 0x18 == 0x18 && meta >> 5 == 1 {
            let slot = (meta & 7) as u32;
            inner |= 1 << c;
            child[c] = n.child_base_idx + (n.imask as u32 & ((1 << slot) - 1)).count_ones();
        } else if meta != 0 {
            child[c] = n.primitive_base_idx + (meta & 0x1f) as u32;
            count[c] = (meta >> 5).count_ones() as u8;
        }
    }
    WideNode { planes, child, count, inner }
}

impl WideNode {
    /// Child `c` as a closest-hit stack entry: an inner child's node index, or a leaf's
    /// first reference with its count in bits 29–30 and [`LEAF`] set.
    #[inline(always)]
    fn stack_entry(&self, c: usize) -> u32 {
        if self.inner >> c & 1 == 1 {
            self.child[c]
        } else {
            LEAF | (self.count[c] as u32) << FIRST_BITS | self.child[c]
        }
    }

    /// Bit `c` set when `ray` meets child `c`'s box within `[0, tmax]`.
    #[inline(always)]
    pub fn hit_children(&self, ray: &SlabRay, tmax: f32) -> u32 {
        self.hit_children_entry(ray, tmax).0
    }

    /// [`WideNode::hit_children`] and each child's entry distance.
    #[inline(always)]
    pub fn hit_children_entry(&self, ray: &SlabRay, tmax: f32) -> (u32, [f32; 8]) {
        let (mut hits, mut entry) = (0u32, [0.0f32; 8]);
        for half in 0..2 {
            let mut t0 = Vec4::ZERO;
            let mut t1 = Vec4::splat(tmax);
            for axis in 0..3 {
                let near = self.planes[ray.near[axis]][half];
                let far = self.planes[ray.near[axis] ^ 1][half];
                // `x.max(t)` keeps `t` when `x` is NaN (see `SlabRay::new`).
                t0 = ((near - ray.origin[axis]) * ray.inv_dir[axis]).max(t0);
                t1 = ((far - ray.origin[axis]) * ray.inv_dir[axis]).min(t1);
            }
            hits |= (t0.cmple(t1).bitmask()) << (4 * half);
            entry[4 * half..4 * half + 4].copy_from_slice(&t0.to_array());
        }
        (hits, entry)
    }

    /// [`WideNode::hit_children`] for `t ∈ [0, ∞)`, all 8 children in one 8-lane test:
    /// the same operations, operand order and comparison, so the same answer.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    pub unsafe fn hit_children_avx(&self, ray: &SlabRay) -> u32 {
        use std::arch::x86_64::*;
        // `planes[k]` is two `Vec4`s: 8 floats, 32-byte aligned (the node is 64-aligned and
        // each row is 32 bytes).
        let row = |k: usize| unsafe { _mm256_load_ps(self.planes[k].as_ptr() as *const f32) };
        let mut t0 = _mm256_setzero_ps();
        let mut t1 = _mm256_set1_ps(f32::INFINITY);
        for axis in 0..3 {
            let o = _mm256_set1_ps(ray.origin[axis].x);
            let inv = _mm256_set1_ps(ray.inv_dir[axis].x);
            t0 = _mm256_max_ps(_mm256_mul_ps(_mm256_sub_ps(row(ray.near[axis]), o), inv), t0);
            t1 = _mm256_min_ps(_mm256_mul_ps(_mm256_sub_ps(row(ray.near[axis] ^ 1), o), inv), t1);
        }
        _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1)) as u32
    }

    /// [`WideNode::hit_children_entry`] in one 8-lane test: the same operations, operand
    /// order and comparison, so the same mask and entry distances.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    #[inline]
    pub unsafe fn hit_children_entry_avx(&self, ray: &SlabRay, tmax: f32) -> (u32, [f32; 8]) {
        use std::arch::x86_64::*;
        let row = |k: usize| unsafe { _mm256_load_ps(self.planes[k].as_ptr() as *const f32) };
        let mut t0 = _mm256_setzero_ps();
        let mut t1 = _mm256_set1_ps(tmax);
        for axis in 0..3 {
            let o = _mm256_set1_ps(ray.origin[axis].x);
            let inv = _mm256_set1_ps(ray.inv_dir[axis].x);
            t0 = _mm256_max_ps(_mm256_mul_ps(_mm256_sub_ps(row(ray.near[axis]), o), inv), t0);
            t1 = _mm256_min_ps(_mm256_mul_ps(_mm256_sub_ps(row(ray.near[axis] ^ 1), o), inv), t1);
        }
        let mut entry = [0.0f32; 8];
        _mm256_storeu_ps(entry.as_mut_ptr(), t0);
        (_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1)) as u32, entry)
    }
}

impl TrianglePack<'_> {
    /// Each lane's distance along `ray` and whether the ray meets that lane's triangle at
    /// all (any `t`): the test of [`super::intersect`] in four lanes, with every product,
    /// sum and comparison as it computes them (the same [`cross3`] and [`dot3`]), so a lane
    /// answers exactly as the scalar test does.
    #[inline(always)]
    fn lanes(&self, ray: &SlabRay) -> (glam::BVec4A, Vec4) {
        let row = |r: usize| Vec4::from_slice(&self.rows[r * self.count..r * self.count + 4]);
        let (v0, e1, e2) = ([row(0), row(1), row(2)], [row(3), row(4), row(5)], [row(6), row(7), row(8)]);
        let d = ray.dir;
        let p = cross3(d, e2);
        let det = dot3(e1, p);
        let lane = Vec4::new(0.0, 1.0, 2.0, 3.0).cmplt(Vec4::splat(self.count as f32));
        let valid = lane & det.cmpne(Vec4::ZERO) & det.abs().cmplt(Vec4::INFINITY);
        let (sign, abs_det) = (det.signum(), det.abs());
        let slack = Vec4::splat(EDGE_EPSILON) * abs_det;
        let s = [ray.origin[0] - v0[0], ray.origin[1] - v0[1], ray.origin[2] - v0[2]];
        let u = sign * dot3(s, p);
        let q = cross3(s, e1);
        let v = sign * dot3(d, q);
        let t = dot3(e2, q) / det;
        let outside = u.cmplt(-slack) | u.cmpgt(abs_det + slack) | v.cmplt(-slack) | (u + v).cmpgt(abs_det + slack);
        (valid & !outside, t)
    }

    /// True when `ray` (`t ∈ [0, ∞)`) hits one of the pack's triangles (the scalar test's
    /// `t = ∞` is its miss).
    #[inline(always)]
    pub fn hit(&self, ray: &SlabRay) -> bool {
        let (meets, t) = self.lanes(ray);
        (meets & t.cmpge(Vec4::ZERO) & t.cmplt(Vec4::INFINITY)).any()
    }

    /// `best` or a nearer hit among the pack's triangles: the nearest `(t, primitive)` with
    /// `t ∈ [0, ∞)`, on a tie in `t` the lowest primitive index.
    #[inline(always)]
    pub fn nearest(&self, ray: &SlabRay, best: Option<(f32, usize)>) -> Option<(f32, usize)> {
        let tmax = best.map_or(f32::INFINITY, |b| b.0);
        let (meets, t) = self.lanes(ray);
        let ok = meets & t.cmpge(Vec4::ZERO) & t.cmple(Vec4::splat(tmax)) & t.cmplt(Vec4::INFINITY);
        if !ok.any() {
            return best;
        }
        let t = Vec4::select(ok, t, Vec4::INFINITY).to_array();
        let mut best = best;
        for (k, &tk) in t.iter().enumerate().take(self.count) {
            let id = self.ids[k] as usize;
            if best.is_none_or(|(bt, bid)| tk < bt || (tk == bt && id < bid)) && tk < f32::INFINITY {
                best = Some((tk, id));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, uniform_f64};
    use obvhs::triangle::Triangle;

    #[test]
    fn a_pack_answers_as_the_scalar_test_of_each_triangle() {
        let mut rng = stream([9, 9, 9, 9]);
        let mut r = || uniform_f64(&mut rng) as f32 * 2.0 - 1.0;
        let (mut hits, mut misses) = (0, 0);
        for k in 0..20000 {
            let count = 1 + k % 3;
            let tris: Vec<EdgeTriangle> = (0..count)
                .map(|j| {
                    let a = Vec3A::new(r(), r(), r());
                    // Every 7th triangle degenerate (a sliver with a repeated corner).
                    let b = if (k + j) % 7 == 0 { a } else { Vec3A::new(r(), r(), r()) };
                    EdgeTriangle::new(&Triangle { v0: a, v1: b, v2: Vec3A::new(r(), r(), r()) })
                })
                .collect();
            // Rays aimed at a corner, an edge midpoint or a random point, from random origins.
            let o = Vec3A::new(r(), r(), r()) * 3.0;
            let t0 = tris[0];
            let aim = match k % 4 {
                0 => t0.v0,
                1 => t0.v0 + 0.5 * t0.e1,
                2 => t0.v0 + 0.5 * (t0.e1 + t0.e2),
                _ => Vec3A::new(r(), r(), r()),
            };
            let d = (aim - o).normalize_or(Vec3A::X);
            let want = tris.iter().any(|t| super::super::intersect(t, o, d, f32::INFINITY) < f32::INFINITY);
            let ids: Vec<u32> = (0..count as u32).collect();
            let mut rows = vec![0.0; 9 * count + LEAF_PAD];
            write_leaf(&mut rows, tris.iter());
            let pack = TrianglePack { rows: &rows, ids: &ids, count };
            let got = pack.hit(&SlabRay::new(o, d));
            assert_eq!(got, want, "case {k}");
            // The nearest hit, as a scalar loop keeping nearer hits (on a tie, the lower
            // index) finds it, starting from no hit or from one at t = 1.5 with an index
            // above every lane's (so a lane at exactly 1.5 replaces it).
            let start = if k % 5 == 0 { Some((1.5, usize::MAX)) } else { None };
            let mut scalar: Option<(f32, usize)> = start;
            for (i, t) in tris.iter().enumerate() {
                let ti = super::super::intersect(t, o, d, f32::INFINITY);
                if ti < f32::INFINITY && scalar.is_none_or(|(bt, bi)| ti < bt || (ti == bt && i < bi)) {
                    scalar = Some((ti, i));
                }
            }
            assert_eq!(pack.nearest(&SlabRay::new(o, d), start), scalar, "nearest, case {k}");
            if want {
                hits += 1;
            } else {
                misses += 1;
            }
        }
        assert!(hits > 5000 && misses > 5000, "{hits} hits, {misses} misses");
    }

    #[test]
    fn decoded_planes_contain_the_quantised_box() {
        // Corners at awkward magnitudes and exponents where p + extent·q rounds.
        for &p in &[-1024.0f32, -3.3, -1e-3, 0.0, 0.1, 7.77, 1000.123] {
            for e in [100u8, 115, 120, 127, 130] {
                let extent = f32::from_bits((e as u32) << 23);
                for q in [0u8, 1, 77, 128, 254, 255] {
                    let exact = p as f64 + extent as f64 * q as f64;
                    assert!((plane(p, extent, q, false) as f64) <= exact, "{p} {e} {q}");
                    assert!((plane(p, extent, q, true) as f64) >= exact, "{p} {e} {q}");
                    assert!(plane(p, extent, q, true) <= plane(p, extent, q, false).next_up().next_up());
                }
            }
        }
    }
}
