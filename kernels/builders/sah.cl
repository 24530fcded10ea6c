/* Full-sweep SAH (object splits, every position on all three axes, as in Stich et al.'s SBVH with spatial
 * splits off), breadth-first: one level of nodes at a time over all references at once. The references
 * are kept in three orders, by centroid on each axis, partitioned stably level by level, so every node is
 * a segment [start, end) of positions, the same in all three orders; seg[i] holds position i's segment.
 * Per level: segmented prefix and suffix unions of the boxes along each order give every split's cost
 * A(L)|L| + A(R)|R| (the split after position i of [s, e)); each segment takes its cheapest split
 * (equal costs: the most balanced, so identical triangles give a balanced tree); each order is
 * partitioned by a segmented scan of the left flags. Segmented scans run as contiguous chunks per
 * work-item, a serial pass over the chunks' carries, and a final pass (the fast form on PoCL).
 * The node splitting [s, e) before position m is node m-1 (unique, as in Karras' numbering); leaf p is
 * node n-1+p. */
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable /* 64-bit atom_min/atom_max */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "builders/attach.h"

#ifndef SMALL
#define SMALL 32
#endif
#include "builders/segments.h"

/* Centroid keys that sort as the floats do (-0 folded into +0, so the host's float order agrees). */
__kernel void centroid_keys(__global const float4* prim_lo, __global const float4* prim_hi, uint n, int axis,
                            __global ulong* keys, __global uint* values) {
  uint t = get_global_id(0);
  if (t >= n) return;
  float4 c = 0.5f * (prim_lo[t] + prim_hi[t]) + 0.0f;
  float v = axis == 0 ? c.x : axis == 1 ? c.y : c.z;
  uint u = as_uint(v);
  keys[t] = u ^ ((u >> 31) ? 0xffffffffu : 0x80000000u);
  values[t] = t;
}

/* Pass 1 of the sweeps, per chunk and axis: the union of the chunk's boxes after its last segment start
 * (fwd_tail) and before its first segment end (bwd_head), for the carries. */
__kernel void sweep_chunks(uint n, uint chunk, __global const uint2* seg, __global const float4* olo,
                           __global const float4* ohi, __global float4* carry) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  float4 flo, fhi, blo, bhi;
  empty_box(&flo, &fhi);
  empty_box(&blo, &bhi);
  for (uint i = begin; i < end; ++i) {
    if (is_start(seg, i)) empty_box(&flo, &fhi);
    if (is_large(seg[i])) grow_box(&flo, &fhi, olo[a * n + i], ohi[a * n + i]);
  }
  for (uint i = end; i-- > begin;) {
    if (is_end(seg, i)) empty_box(&blo, &bhi);
    if (is_large(seg[i])) grow_box(&blo, &bhi, olo[a * n + i], ohi[a * n + i]);
  }
  __global float4* k = carry + 4 * (3 * c + a);
  k[0] = flo;
  k[1] = fhi;
  k[2] = blo;
  k[3] = bhi;
}

/* Pass 2, one work-item: each chunk's carry-in from the chunks before it (forward) and after it
 * (backward), up to the segment boundary. */
__kernel void sweep_carries(uint n, uint chunk, uint chunks, __global const uint2* seg, __global float4* carry,
                            __global float4* carry_in) {
  if (get_global_id(0) != 0) return;
  for (uint a = 0; a < 3; ++a) {
    float4 lo, hi;
    empty_box(&lo, &hi);
    for (uint c = 0; c < chunks; ++c) {
      uint begin = c * chunk;
      if (begin >= n) break;
      if (is_start(seg, begin)) empty_box(&lo, &hi);
      carry_in[4 * (3 * c + a)] = lo;
      carry_in[4 * (3 * c + a) + 1] = hi;
      /* the union up to this chunk's end: its tail alone if a segment starts inside it */
      uint end = min(n, begin + chunk);
      bool restarted = seg[end - 1].x > begin;
      __global float4* k = carry + 4 * (3 * c + a);
      lo = restarted ? k[0] : min4(lo, k[0]);
      hi = restarted ? k[1] : max4(hi, k[1]);
    }
    empty_box(&lo, &hi);
    for (uint c = chunks; c-- > 0;) {
      uint begin = c * chunk;
      if (begin >= n) continue;
      uint end = min(n, begin + chunk);
      if (is_end(seg, end - 1)) empty_box(&lo, &hi);
      carry_in[4 * (3 * c + a) + 2] = lo;
      carry_in[4 * (3 * c + a) + 3] = hi;
      bool restarted = seg[begin].y < end;
      __global float4* k = carry + 4 * (3 * c + a);
      lo = restarted ? k[2] : min4(lo, k[2]);
      hi = restarted ? k[3] : max4(hi, k[3]);
    }
  }
}


/* Pass 3, per chunk and axis: the prefix areas forward (left_area[i] = area of [s, i]) and suffix areas
 * backward (right of the split after i: area of [i+1, e)), and each segment's cheapest split, taken with
 * a 64-bit atomic min into best[s] once per segment part in the chunk. */
__kernel void sweep_costs(uint n, uint chunk, __global const uint2* seg, __global const float4* olo,
                          __global const float4* ohi, __global const float4* carry_in, __global float* left_area,
                          __global ulong* best) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  __global const float4* k = carry_in + 4 * (3 * c + a);
  __global float* area = left_area + a * n;
  float4 lo = k[0], hi = k[1];
  for (uint i = begin; i < end; ++i) {
    if (is_start(seg, i)) empty_box(&lo, &hi);
    if (!is_large(seg[i])) continue;
    grow_box(&lo, &hi, olo[a * n + i], ohi[a * n + i]);
    area[i] = box_area(lo, hi);
  }
  lo = k[2];
  hi = k[3];
  ulong part_best = ULONG_MAX;  /* the cheapest split of the current segment's part in this chunk */
  for (uint i = end; i-- > begin;) {
    uint2 s = seg[i];
    if (!is_large(s)) continue;
    if (is_end(seg, i))
      empty_box(&lo, &hi);
    else  /* lo, hi: the union of [i+1, e), the right side of the split after i */
      part_best = min(part_best, split_key(area[i], box_area(lo, hi), s.x, s.y, i, a));
    grow_box(&lo, &hi, olo[a * n + i], ohi[a * n + i]);
    if (i == begin || s.x == i) {
      if (part_best != ULONG_MAX) atom_min(&best[s.x], part_best);
      part_best = ULONG_MAX;
    }
  }
}

/* Each reference's side of its segment's chosen split (segments of two or more references). */
__kernel void mark_sides(__global const uint* order, uint n, __global const uint2* seg,
                         __global const ulong* best, __global uchar* left) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (!is_large(s)) return;
  ulong key = best[s.x];
  uint a = split_axis(key), m = split_of(key, s.x, s.y);
  left[order[a * n + i]] = i < m;
}

/* Pass 1 of the partition, per chunk and axis: how many left references the chunk's last segment part has
 * (for the carries of the segmented scan). */
__kernel void partition_chunks(__global const uint* order, uint n, uint chunk, __global const uint2* seg,
                               __global const uchar* left, __global uint* carry) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint count = 0;
  for (uint i = begin; i < end; ++i) {
    if (is_start(seg, i)) count = 0;
    if (is_large(seg[i])) count += left[order[a * n + i]];
  }
  carry[3 * c + a] = count;
}

/* Pass 2, one work-item: left references before each chunk within its segment. */
__kernel void partition_carries(uint n, uint chunk, uint chunks, __global const uint2* seg,
                                __global const uint* carry, __global uint* carry_in) {
  if (get_global_id(0) != 0) return;
  for (uint a = 0; a < 3; ++a) {
    uint count = 0;
    for (uint c = 0; c < chunks && c * chunk < n; ++c) {
      uint begin = c * chunk, end = min(n, begin + chunk);
      if (is_start(seg, begin)) count = 0;
      carry_in[3 * c + a] = count;
      count = seg[end - 1].x > begin ? carry[3 * c + a] : count + carry[3 * c + a];
    }
  }
}

/* Pass 3, per chunk and axis: stable partition of each segment [s, e) at its split m: left references to
 * s.., right ones to m.., in order; finished segments (one reference) stay. */
__kernel void partition_scatter(__global const uint* order, __global const float4* olo, __global const float4* ohi,
                                uint n, uint chunk, __global const uint2* seg, __global const ulong* best,
                                __global const uchar* left, __global const uint* carry_in, __global uint* out_order,
                                __global float4* out_lo, __global float4* out_hi) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint before = carry_in[3 * c + a];
  for (uint i = begin; i < end; ++i) {
    uint2 s = seg[i];
    uint t = order[a * n + i];
    if (is_start(seg, i)) before = 0;
    uint at = i, l = 0;
    if (is_large(s)) {
      uint m = split_of(best[s.x], s.x, s.y);
      l = left[t];
      at = l ? s.x + before : m + (i - s.x - before);
    }
    out_order[a * n + at] = t;  /* each reference moves with its box, so the sweeps read them in order */
    out_lo[a * n + at] = olo[a * n + i];
    out_hi[a * n + at] = ohi[a * n + i];
    before += l;
  }
}

/* Makes the nodes of this level: the large segment [s, e) split at m is node m-1, hung below the node
 * recorded for s (or the root); a child of one reference is leaf n-1+s, a larger one records its parent
 * for the next level or for finish_small (count: how many large ones there are). Every position moves
 * into its child segment. */
__kernel void split_nodes(uint n, __global uint2* seg, __global const ulong* best, __global uint2* parent_at,
                          __global BvhNode* nodes, __global uint* parents, __global uint* root,
                          __global uint* count) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (!is_large(s)) return;
  uint m = split_of(best[s.x], s.x, s.y);
  seg[i] = i < m ? (uint2)(s.x, m) : (uint2)(m, s.y);
  if (i != s.x) return;
  uint p = m - 1;
  uint2 up = parent_at[s.x];
  attach(nodes, parents, root, up.x, up.y, p);
  uint2 child[2] = {(uint2)(s.x, m), (uint2)(m, s.y)};
  for (uint side = 0; side < 2; ++side) {
    uint b = child[side].x, e = child[side].y;
    if (e - b == 1) {
      attach(nodes, parents, root, p, side, n - 1 + b);
    } else {
      parent_at[b] = (uint2)(p, side);
      if (is_large(child[side])) atomic_inc(count);
    }
  }
}

/* Leaf p references position p of the final order; best[] reset for the next level's segment starts. */
__kernel void finish_leaves(uint n, __global BvhNode* nodes, __global uint* leaves) {
  uint p = get_global_id(0);
  if (p >= n) return;
  nodes[n - 1 + p].left = p;
  nodes[n - 1 + p].right = BVHKIT_LEAF_BIT | 1u;
  leaves[p] = n - 1 + p;
}

/* The sorted triangle ids of one axis, and their boxes, into its third of the orders. */
__kernel void store_order(__global const uint* sorted, uint n, uint axis, __global const float4* prim_lo,
                          __global const float4* prim_hi, __global uint* order, __global float4* olo,
                          __global float4* ohi) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint t = sorted[i];
  order[axis * n + i] = t;
  olo[axis * n + i] = prim_lo[t];
  ohi[axis * n + i] = prim_hi[t];
}

/* Level 0: one segment of all n references, below no node. */
__kernel void init_segments(uint n, __global uint2* seg, __global uint2* parent_at) {
  uint i = get_global_id(0);
  if (i >= n) return;
  seg[i] = (uint2)(0, n);
  if (i == 0) parent_at[0] = (uint2)(BVHKIT_INVALID, 0);
}

/* A segment of 2..SMALL references [s, e), to single references, in one work-item: the same full sweep
 * (split_key) and stable partitions as the levels, on local copies, recursing with a small stack; then
 * the final order, with the boxes, back into the first axis's order (the boxes of a position: the SBVH's
 * clipped references have no box per triangle). Slots index the segment's references. */
__kernel void finish_small(uint n, __global const uint2* seg, __global const uint2* parent_at,
                           __global float4* olo, __global float4* ohi, __global uint* order,
                           __global BvhNode* nodes, __global uint* parents, __global uint* root) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  uint k = s.y - s.x;
  if (s.x != i || k < 2 || k > SMALL) return;
  uint ref[SMALL];
  float4 lo[SMALL], hi[SMALL];
  uchar ord[3][SMALL], tmp[SMALL], left[SMALL];
  for (uint j = 0; j < k; ++j) {
    ref[j] = order[s.x + j];
    lo[j] = olo[s.x + j];
    hi[j] = ohi[s.x + j];
    ord[0][j] = (uchar)j;
  }
  for (uint a = 1; a < 3; ++a)
    for (uint j = 0; j < k; ++j) {
      uint t = order[a * n + s.x + j], q = 0;
      while (ref[q] != t) ++q;
      ord[a][j] = (uchar)q;
    }
  uint4 stack[SMALL];  /* (first, end, parent, side) in slots relative to s.x */
  uint top = 0;
  uint2 up = parent_at[s.x];
  stack[top++] = (uint4)(0, k, up.x, up.y);
  float right_area[SMALL];
  while (top > 0) {
    uint4 r = stack[--top];
    uint b = r.x, e = r.y, first = s.x + b, last = s.x + e;
    ulong best = ULONG_MAX;
    for (uint a = 0; a < 3; ++a) {
      float4 l = (float4)(INFINITY), h = (float4)(-INFINITY);
      for (uint j = e; j-- > b;) {
        right_area[j] = box_area(l, h);  /* [j+1, e): the right side of the split after j */
        l = min4(l, lo[ord[a][j]]);
        h = max4(h, hi[ord[a][j]]);
      }
      l = (float4)(INFINITY);
      h = (float4)(-INFINITY);
      for (uint j = b; j + 1 < e; ++j) {
        l = min4(l, lo[ord[a][j]]);
        h = max4(h, hi[ord[a][j]]);
        best = min(best, split_key(box_area(l, h), right_area[j], first, last, s.x + j, a));
      }
    }
    uint axis = split_axis(best), m = split_of(best, first, last) - s.x;
    for (uint j = b; j < e; ++j) left[ord[axis][j]] = j < m;
    for (uint a = 0; a < 3; ++a) {
      uint w = b;
      for (uint j = b; j < e; ++j) if (left[ord[a][j]]) tmp[w++] = ord[a][j];
      for (uint j = b; j < e; ++j) if (!left[ord[a][j]]) tmp[w++] = ord[a][j];
      for (uint j = b; j < e; ++j) ord[a][j] = tmp[j];
    }
    uint p = s.x + m - 1;
    attach(nodes, parents, root, r.z, r.w, p);
    uint2 child[2] = {(uint2)(b, m), (uint2)(m, e)};
    for (uint side = 0; side < 2; ++side) {
      if (child[side].y - child[side].x == 1)
        attach(nodes, parents, root, p, side, n - 1 + s.x + child[side].x);
      else
        stack[top++] = (uint4)(child[side].x, child[side].y, p, side);
    }
  }
  for (uint j = 0; j < k; ++j) {
    order[s.x + j] = ref[ord[0][j]];
    olo[s.x + j] = lo[ord[0][j]];
    ohi[s.x + j] = hi[ord[0][j]];
  }
}
