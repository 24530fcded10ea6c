/* From a Bvh2 or WideBvh (nodes + references) to what traversal reads: the traversal nodes (interior nodes
 * only) and the leaves' triangles in packs of TRIANGLE_PACK (1: one by one), each leaf starting a new pack.
 * Leaf triangles are placed by lanes: lane_ref[pack * TRIANGLE_PACK + lane] = the reference position in that
 * lane (BVHKIT_INVALID: padding), which the layouts' kernels fill and gather_leaves reads. */
#include "bvhkit/types.h"
#include "shared/mesh_input.h"

#ifndef TRIANGLE_PACK
#define TRIANGLE_PACK 1
#endif
inline uint pack_count(uint triangles) { return (triangles + TRIANGLE_PACK - 1) / TRIANGLE_PACK; }

/* packs_at[first reference of a leaf] = the leaf's packs (the buffer is zero elsewhere); its exclusive
 * scan pack_of gives each leaf's first pack. */
__kernel void leaf_pack_counts(__global const BvhNode* nodes, uint n, __global uint* packs_at) {
  uint i = get_global_id(0);
  if (i < n && is_leaf(nodes[i])) packs_at[nodes[i].left] = pack_count(leaf_count(nodes[i]));
}

/* The lanes of every leaf's packs: its references in order, then padding. */
__kernel void leaf_lanes(__global const BvhNode* nodes, uint n, __global const uint* pack_of, __global uint* lane_ref) {
  uint i = get_global_id(0);
  if (i >= n || !is_leaf(nodes[i])) return;
  uint first = nodes[i].left, count = leaf_count(nodes[i]), at = pack_of[first] * TRIANGLE_PACK;
  for (uint k = 0; k < pack_count(count) * TRIANGLE_PACK; ++k) lane_ref[at + k] = k < count ? first + k : BVHKIT_INVALID;
}

/* The leaf triangles lane by lane. TRIANGLE_PACK 1: out[3*i + k] = vertex k of lane i's triangle, the first
 * vertex's w its id. Packs: pack p's floats [(3 * vertex + axis) * P + lane], then the ids [9 * P + lane];
 * padding lanes get zero vertices and id BVHKIT_INVALID (traversal never tests them). */
__kernel void gather_leaves(__global const uint* refs, __global const uint* lane_ref, uint lanes,
                            __global const float* positions, __global const uint* indices, uint vertex_count,
                            __global float* out, __global uint* errors) {
  uint i = get_global_id(0);
  if (i >= lanes) return;
  uint at = lane_ref[i], t = at == BVHKIT_INVALID ? BVHKIT_INVALID : refs[at];
  float3 v[3] = {(float3)(0.0f), (float3)(0.0f), (float3)(0.0f)};
  if (t != BVHKIT_INVALID) {
    uint flag = 0;
    uint3 idx = checked_indices(indices, t, vertex_count, &flag);
    if (flag) atomic_or(errors, flag); /* the Tracer throws */
    v[0] = vload3(idx.x, positions);
    v[1] = vload3(idx.y, positions);
    v[2] = vload3(idx.z, positions);
  }
#if TRIANGLE_PACK > 1
  __global float* pack = out + (i / TRIANGLE_PACK) * (BVHKIT_PACK_ROWS * TRIANGLE_PACK);
  uint lane = i % TRIANGLE_PACK;
  for (int k = 0; k < 3; ++k) {
    pack[(3 * k) * TRIANGLE_PACK + lane] = v[k].x;
    pack[(3 * k + 1) * TRIANGLE_PACK + lane] = v[k].y;
    pack[(3 * k + 2) * TRIANGLE_PACK + lane] = v[k].z;
  }
  pack[9 * TRIANGLE_PACK + lane] = as_float(t);
#else
  __global float4* tris = (__global float4*)out;
  tris[3 * i] = (float4)(v[0], as_float(t));
  tris[3 * i + 1] = (float4)(v[1], 0.0f);
  tris[3 * i + 2] = (float4)(v[2], 0.0f);
#endif
}

__kernel void interior_flags(__global const BvhNode* nodes, uint n, __global uint* flags) {
  uint i = get_global_id(0);
  if (i < n) flags[i] = (nodes[i].right & BVHKIT_LEAF_BIT) ? 0u : 1u;
}

/* new_index: exclusive scan of interior_flags (the root, node 0, stays 0); pack_of: each leaf's first pack. */
__kernel void traversal_nodes(__global const BvhNode* nodes, uint n, __global const uint* new_index,
                              __global const uint* pack_of, __global TraversalNode* out) {
  uint i = get_global_id(0);
  if (i >= n || (nodes[i].right & BVHKIT_LEAF_BIT)) return;
  TraversalNode t;
  for (int c = 0; c < 2; ++c) {
    __global const BvhNode* child = nodes + (c ? nodes[i].right : nodes[i].left);
    for (int k = 0; k < 3; ++k) {
      t.bounds[k][0][c] = child->lo[k];
      t.bounds[k][1][c] = child->hi[k];
    }
    bool leaf = (child->right & BVHKIT_LEAF_BIT) != 0;
    t.child[c] = leaf ? pack_of[child->left] : new_index[c ? nodes[i].right : nodes[i].left];
    t.count[c] = leaf ? (child->right & ~BVHKIT_LEAF_BIT) : 0u;
  }
  out[new_index[i]] = t;
}

/* ---- Wide layouts (compile with -DWIDTH=4 or 8), from a WideBvh: children of interior node p are the
 * nodes p.left .. p.left + p.right - 1. ---- */
#ifdef WIDTH

#if WIDTH == 4
typedef WideNode4 WideNode;
#else
typedef WideNode8 WideNode;
#endif

/* Slots of the children of every interior node p: 8 wide, by octant (slot bit k set: the child's centre
 * lies toward +axis k from p's centre), assigned greedily, the best remaining (child, slot) pair first;
 * 4 wide, in child order. slot_of[child] = its slot; leaf_packs[p] = the packs of p's leaf children
 * (0 for leaves). */
__kernel void wide_slots(__global const BvhNode* nodes, uint n, __global uint* slot_of, __global uint* leaf_packs) {
  uint p = get_global_id(0);
  if (p >= n) return;
  BvhNode parent = nodes[p];
  if (is_leaf(parent)) {
    leaf_packs[p] = 0;
    return;
  }
  uint nc = parent.right, packs = 0;
  for (uint c = 0; c < nc; ++c) {
    BvhNode child = nodes[parent.left + c];
    packs += is_leaf(child) ? pack_count(leaf_count(child)) : 0u;
  }
  leaf_packs[p] = packs;
  if (WIDTH != 8) {
    for (uint c = 0; c < nc; ++c) slot_of[parent.left + c] = c;
    return;
  }
  float offset[8][3];
  for (uint c = 0; c < nc; ++c) {
    BvhNode child = nodes[parent.left + c];
    for (int k = 0; k < 3; ++k)
      offset[c][k] = 0.5f * (child.lo[k] + child.hi[k]) - 0.5f * (parent.lo[k] + parent.hi[k]);
  }
  uint child_done = 0, slot_done = 0;
  for (uint round = 0; round < nc; ++round) {
    float best = INFINITY;
    uint best_c = 0, best_s = 0;
    for (uint c = 0; c < nc; ++c) {
      if (child_done & (1u << c)) continue;
      for (uint s = 0; s < 8; ++s) {
        if (slot_done & (1u << s)) continue;
        float away = 0.0f; /* how far the child lies away from the slot's octant direction */
        for (int k = 0; k < 3; ++k) away -= (s >> k & 1u) ? offset[c][k] : -offset[c][k];
        if (away < best || best == INFINITY) {
          best = away;
          best_c = c;
          best_s = s;
        }
      }
    }
    child_done |= 1u << best_c;
    slot_done |= 1u << best_s;
    slot_of[parent.left + best_c] = best_s;
  }
}

/* Full-precision wide nodes: interior node p goes to new_index[p] (the scan of interior_flags); empty slots
 * get an empty box and BVHKIT_INVALID; a leaf child's index is its first pack (pack_of). */
__kernel void wide_nodes(__global const BvhNode* nodes, uint n, __global const uint* new_index,
                         __global const uint* slot_of, __global const uint* pack_of, __global WideNode* out) {
  uint p = get_global_id(0);
  if (p >= n || is_leaf(nodes[p])) return;
  BvhNode parent = nodes[p];
  WideNode w;
  for (uint s = 0; s < WIDTH; ++s) {
    for (int k = 0; k < 3; ++k) {
      w.lo[k][s] = INFINITY;
      w.hi[k][s] = -INFINITY;
    }
    w.child[s] = BVHKIT_INVALID;
    w.count[s] = 0;
  }
  for (uint c = 0; c < parent.right; ++c) {
    uint i = parent.left + c, s = slot_of[i];
    BvhNode child = nodes[i];
    for (int k = 0; k < 3; ++k) {
      w.lo[k][s] = child.lo[k];
      w.hi[k][s] = child.hi[k];
    }
    bool leaf = is_leaf(child);
    w.child[s] = leaf ? pack_of[child.left] : new_index[i];
    w.count[s] = leaf ? leaf_count(child) : 0u;
  }
  out[new_index[p]] = w;
}

#if WIDTH == 8
/* Compressed node numbering: interior children of each node in slot order from the index its first interior
 * child has in the interior scan (sibling blocks stay contiguous); the root stays 0. */
__kernel void compressed_index(__global const BvhNode* nodes, uint n, __global const uint* interior_index,
                               __global const uint* slot_of, __global uint* new_index) {
  uint p = get_global_id(0);
  if (p >= n) return;
  if (p == 0) new_index[0] = 0;
  BvhNode parent = nodes[p];
  if (is_leaf(parent)) return;
  uint base = BVHKIT_INVALID;
  for (uint c = 0; c < parent.right && base == BVHKIT_INVALID; ++c)
    if (!is_leaf(nodes[parent.left + c])) base = interior_index[parent.left + c];
  for (uint c = 0; c < parent.right; ++c) {
    uint i = parent.left + c, rank = 0;
    if (is_leaf(nodes[i])) continue;
    for (uint d = 0; d < parent.right; ++d)
      rank += !is_leaf(nodes[parent.left + d]) && slot_of[parent.left + d] < slot_of[i];
    new_index[i] = base + rank;
  }
}

/* plane = origin + scale * q, exactly as traversal decodes it (no fused multiply-add, see types.h). */
inline float decode_plane(float origin, float scale, uint q) { return origin + scale * (float)q; }

/* The compressed node of interior node p at new_index[p], and the lanes of its leaf children's packs, leaf
 * by leaf in slot order from pack triangle_base[p] (the scan of wide_slots' leaf_packs). */
__kernel void compressed_nodes(__global const BvhNode* nodes, uint n, __global const uint* new_index,
                               __global const uint* interior_index, __global const uint* slot_of,
                               __global const uint* triangle_base, __global CompressedNode* out,
                               __global uint* lane_ref) {
  uint p = get_global_id(0);
  if (p >= n || is_leaf(nodes[p])) return;
  BvhNode parent = nodes[p];
  CompressedNode c;
  uchar q[6][8], counts[8], exponent[3], interior = 0;
  float scale[3];
  for (int k = 0; k < 3; ++k) {
    c.origin[k] = parent.lo[k];
    float extent = parent.hi[k] - parent.lo[k];
    int e = extent > 0.0f ? (int)ceil(log2(extent / 255.0f)) : -126;
    e = clamp(e, -126, 127);
    while (e < 127 && decode_plane(parent.lo[k], as_float((uint)(e + 127) << 23), 255u) < parent.hi[k]) ++e;
    exponent[k] = (uchar)(e + 127);
    scale[k] = as_float((uint)(e + 127) << 23);
  }
  for (uint s = 0; s < 8; ++s) {
    counts[s] = 0;
    for (int a = 0; a < 3; ++a) {
      q[a][s] = 255; /* an empty slot: lo above hi (and neither in the interior mask nor counted) */
      q[3 + a][s] = 0;
    }
  }
  uint child_base = 0, first_interior = 1;
  for (uint ci = 0; ci < parent.right; ++ci) {
    uint i = parent.left + ci, s = slot_of[i];
    BvhNode child = nodes[i];
    for (int k = 0; k < 3; ++k) {
      float lo_q = floor((child.lo[k] - parent.lo[k]) / scale[k]);
      float hi_q = ceil((child.hi[k] - parent.lo[k]) / scale[k]);
      uint lo = (uint)clamp(lo_q, 0.0f, 255.0f), hi = (uint)clamp(hi_q, 0.0f, 255.0f);
      while (lo > 0 && decode_plane(parent.lo[k], scale[k], lo) > child.lo[k]) --lo; /* outward, never inward */
      while (hi < 255 && decode_plane(parent.lo[k], scale[k], hi) < child.hi[k]) ++hi;
      q[k][s] = (uchar)lo;
      q[3 + k][s] = (uchar)hi;
    }
    if (is_leaf(child)) {
      counts[s] = (uchar)leaf_count(child);
    } else {
      interior |= (uchar)(1u << s);
      if (first_interior) child_base = interior_index[i];
      first_interior = 0;
    }
  }
  c.meta = (uint)exponent[0] | (uint)exponent[1] << 8 | (uint)exponent[2] << 16 | (uint)interior << 24;
  c.child_base = child_base;
  c.triangle_base = triangle_base[p];
  c.counts[0] = c.counts[1] = 0;
  for (uint s = 0; s < 8; ++s) c.counts[s / 4] |= (uint)counts[s] << (8 * (s % 4));
  for (uint a = 0; a < 12; ++a) c.q[a] = 0;
  for (uint a = 0; a < 6; ++a)
    for (uint s = 0; s < 8; ++s) c.q[2 * a + s / 4] |= (uint)q[a][s] << (8 * (s % 4));
  out[new_index[p]] = c;
  uint at = triangle_base[p] * TRIANGLE_PACK;
  for (uint s = 0; s < 8; ++s)
    for (uint ci = 0; ci < parent.right; ++ci) {
      uint i = parent.left + ci;
      BvhNode child = nodes[i];
      if (slot_of[i] != s || !is_leaf(child)) continue;
      uint count = leaf_count(child);
      for (uint r = 0; r < pack_count(count) * TRIANGLE_PACK; ++r) lane_ref[at++] = r < count ? child.left + r : BVHKIT_INVALID;
    }
}
#endif

#endif
