/* LBVH: 60-bit Morton codes of the primitives' box centres (primitives.cl) and the binary radix tree over
 * the sorted codes (Karras 2012's tree, built bottom-up in Apetrei 2014's single pass together with the
 * boxes and the leaf collapse's costs). collapse_leaves.cl then chooses the final leaves. */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/morton.h"
#include "shared/prefetch.h"
#include "builders/leaf_cost.h"
#include "builders/radix_tree.h"

/* The sort word of a triangle: its code's high MORTON_ID_BITS bits above its id (morton_sort in lbvh.cpp
 * sorts by the high half). */
#define MORTON_ID_BITS 32

/* Morton code of each box centre over the centre bounds, and the word the sort orders by: the code's high
 * 32 bits above the triangle id, so that the sort moves one word per triangle over half the passes;
 * morton_runs then orders the runs of equal high bits. Each work-item codes eight triangles in vectors
 * (the last group reads its last triangle again for the missing ones and writes only its own). */
__kernel void morton_codes(__global const float4* prim_lo, __global const float4* prim_hi, uint n,
                           __global const float4* bounds, uint cube_cells, __global ulong* keys,
                           __global ulong* order) {
  uint first = get_global_id(0) * 8;
  if (first >= n) return;
  float4 lo = bounds[0], extent = bounds[1] - bounds[0];
  if (cube_cells) extent = (float4)(fmax(extent.x, fmax(extent.y, extent.z))); /* see MortonCells (raw_tree.hpp) */
  float4 inv = select((float4)(0.0f), 1.0f / extent, extent > (float4)(0.0f));
  float x[8], y[8], z[8];
  for (uint k = 0; k < 8; ++k) {
    uint t = min(first + k, n - 1);
    float4 c = 0.5f * (prim_lo[t] + prim_hi[t]);
    x[k] = c.x;
    y[k] = c.y;
    z[k] = c.z;
  }
  ulong8 code = morton_code8(vload8(0, x), vload8(0, y), vload8(0, z), lo, inv);
  ulong8 ids = convert_ulong8((uint8)(first) + (uint8)(0, 1, 2, 3, 4, 5, 6, 7));
  ulong8 word = (code >> (60 - MORTON_ID_BITS)) << MORTON_ID_BITS | ids;
  if (first + 8 <= n) {
    vstore8(code, 0, keys + first);
    vstore8(word, 0, order + first);
    return;
  }
  ulong c8[8], w8[8];
  vstore8(code, 0, c8);
  vstore8(word, 0, w8);
  for (uint k = 0; first + k < n; ++k) {
    keys[first + k] = c8[k];
    order[first + k] = w8[k];
  }
}

/* (key a, id a) before (key b, id b): the order of a stable sort by key over ids in order. */
inline bool code_before(__global const ulong* k, __global const uint* r, uint a, uint b) {
  return k[a] < k[b] || (k[a] == k[b] && r[a] < r[b]);
}
inline void swap_codes(__global ulong* k, __global uint* r, uint a, uint b) {
  ulong ka = k[a];
  uint ra = r[a];
  k[a] = k[b];
  r[a] = r[b];
  k[b] = ka;
  r[b] = ra;
}
/* Heapsort's sift: the entry at root moves down the max-heap (k, r)[0 .. end) to its place. */
inline void sift_down(__global ulong* k, __global uint* r, uint root, uint end) {
  for (uint child = 2 * root + 1; child < end; root = child, child = 2 * root + 1) {
    if (child + 1 < end && code_before(k, r, child, child + 1)) ++child;
    if (!code_before(k, r, root, child)) return;
    swap_codes(k, r, root, child);
  }
}
/* (k, r)[0 .. count) in place: by insertion when short, else heapsort (no extra memory, O(L log L)). */
inline void sort_codes(__global ulong* k, __global uint* r, uint count) {
  if (count <= 32) {
    for (uint j = 1; j < count; ++j)
      for (uint p = j; p > 0 && code_before(k, r, p, p - 1); --p) swap_codes(k, r, p, p - 1);
    return;
  }
  for (uint first = count / 2; first-- > 0;) sift_down(k, r, first, count);
  for (uint end = count - 1; end > 0; --end) {
    swap_codes(k, r, 0, end);
    sift_down(k, r, 0, end);
  }
}

/* After the sort by the codes' high 32 bits (ties in id order), each run of equal high bits (a cell of
 * 2^32 in the grid: a few triangles) is gathered and sorted by (code, id): the order a stable sort by the
 * whole codes gives. Each work-item takes the runs that start in its chunk. A run longer than MAX_RUN is
 * gathered in id order and its length noted in *long_run; the host then sorts everything by the whole codes
 * (radix_sort is stable). Writes the sorted codes and ids. */
#define MAX_RUN 65536u
__kernel void morton_runs(__global const ulong* order, __global const ulong* keys, uint n, uint chunk,
                          __global ulong* sorted_keys, __global uint* refs, __global uint* long_run) {
  uint begin = get_global_id(0) * chunk, end = min(n, begin + chunk), i = begin;
  if (begin >= end) return;
  if (begin > 0) /* the run that started in the chunk before is that chunk's */
    while (i < end && order[i] >> MORTON_ID_BITS == order[begin - 1] >> MORTON_ID_BITS) ++i;
  while (i < end) {
    ulong high = order[i] >> MORTON_ID_BITS;
    uint stop = i;
    for (; stop < n && order[stop] >> MORTON_ID_BITS == high; ++stop) {
#if defined(BVHKIT_PREFETCH_BUILTIN)
      if (stop + 16 < n) __builtin_prefetch(keys + (uint)order[stop + 16]); /* the gather's misses, ahead */
#endif
      uint id = (uint)order[stop];
      sorted_keys[stop] = keys[id];
      refs[stop] = id;
    }
    if (stop - i > MAX_RUN)
      atomic_max(long_run, stop - i);
    else
      sort_codes(sorted_keys + i, refs + i, stop - i);
    i = stop;
  }
}

/* Leaf i of the radix tree (node n-1+i, sorted position i) with its triangle's box, finished for the
 * bottom-up pass: one streaming pass over the gathered boxes is much cheaper than the same random reads
 * inside the pass's dependent climb. */
__kernel void leaf_nodes(__global const uint* refs, uint n, __global const float4* prim_lo,
                         __global const float4* prim_hi, __global BvhNode* nodes, __global uint* sizes,
                         __global float* costs, __global uint* flags, float ct, float ci, uint max_leaf) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint t = refs[i], node = n - 1 + i;
  prefetch_sorted_box(refs, i, n, prim_lo, prim_hi);
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  finish_leaf(nodes, node, i, prim_lo[t], prim_hi[t], 1u, c);
}

/* Apetrei 2014: the binary radix tree over the sorted keys built bottom-up in one pass, fused with the
 * leaf collapse's bottom-up rule (leaf_cost.h). Internal node i splits between keys i and i+1; leaf i is
 * node n-1+i and references sorted position i. A node covering [l, r] hangs below the neighbouring split
 * with the longer common prefix (split r as its left child, else split l-1 as its right child); it records
 * its far end in the parent with an atomic exchange: the first child to arrive stops, the second knows the
 * parent's whole range and continues. No work-item ever waits for another. The leaves come from
 * leaf_nodes. */
__kernel void hierarchy_bottom_up(__global const ulong* keys, uint n, __global BvhNode* nodes,
                                  __global uint* parents, __global uint* ends, __global uint* root,
                                  __global uint* sizes, __global float* costs, __global uint* flags, float ct,
                                  float ci, uint max_leaf) {
  uint i = get_global_id(0);
  if (i >= n) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  uint node = n - 1 + i; /* finished by leaf_nodes */
  uint l = i, r = i;
  while (l != 0 || r != n - 1) {
    uint parent, other;
    if (parent_is_right_split(keys, n, l, r)) {
      parent = r;
      handoff_store(&nodes[parent].left, node);
      parents[node] = parent;
      other = handoff_exchange(&ends[parent], l);  /* our node is complete before the sibling sees it */
      if (other == BVHKIT_INVALID) return;
      r = other;
    } else {
      parent = l - 1;
      handoff_store(&nodes[parent].right, node);
      parents[node] = parent;
      other = handoff_exchange(&ends[parent], r);
      if (other == BVHKIT_INVALID) return;
      l = other;
    }
    finish_interior(nodes, parent, c);
    node = parent;
  }
  parents[node] = BVHKIT_INVALID;
  root[0] = node;
}
