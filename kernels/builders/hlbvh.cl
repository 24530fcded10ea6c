/* HLBVH (Garanzha et al. 2011): the LBVH's radix tree (lbvh.cl) keeps its subtrees below the clusters,
 * the runs of keys that share their top TOP_BITS bits (cells of a grid, 32^3 for 15 bits); the levels
 * above them are rebuilt by binned SAH over the clusters, one level of tasks at a time, with the grid's
 * cells as bins. The radix tree has exactly (clusters - 1) nodes above the clusters, one at each split
 * between two clusters; the new top reuses their indices (a task splitting its cluster range before
 * position s takes the (s-1)-th of them), so the node count does not change and the numbering is
 * deterministic. Compile-time: TOP_BITS. */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "builders/leaf_cost.h"
#include "builders/attach.h"

#define TOP_SHIFT (60 - TOP_BITS)
#define BINS 32 /* cells per axis, at most 2^5 for 15 bits */

inline bool is_top(__global const ulong* keys, uint i) { return (keys[i] >> TOP_SHIFT) != (keys[i + 1] >> TOP_SHIFT); }

/* marks[i] = (split i is above the clusters) << 32 | (a cluster starts at position i), for one scan. */
__kernel void cluster_marks(__global const ulong* keys, uint n, __global ulong* marks) {
  uint i = get_global_id(0);
  if (i >= n) return;
  ulong top = i + 1 < n && is_top(keys, i);
  uint starts = i == 0 || is_top(keys, i - 1);
  marks[i] = top << 32 | starts;
}

/* Each cluster's subtree root (the highest node below a top split, found by climbing from its first leaf),
 * box, reference count and grid cell (coordinates packed 10 bits each); each top split's node index in
 * top_nodes, in order. */
__kernel void cluster_info(__global const ulong* keys, uint n, __global const ulong* marks,
                           __global const ulong* scanned, __global const BvhNode* nodes,
                           __global const uint* parents, __global const uint* sizes, __global uint* cl_root,
                           __global float4* cl_lo, __global float4* cl_hi, __global uint* cl_cell,
                           __global uint* top_nodes) {
  uint i = get_global_id(0);
  if (i >= n) return;
  ulong m = marks[i], s = scanned[i];
  if (m >> 32) top_nodes[(uint)(s >> 32)] = i;
  if (!(uint)m) return;
  uint c = (uint)s, node = n - 1 + i;
  for (uint p = parents[node]; p != BVHKIT_INVALID && !is_top(keys, p); p = parents[p]) node = p;
  cl_root[c] = node;
  cl_lo[c] = (float4)(node_lo(nodes + node).xyz, as_float(sizes[node]));
  cl_hi[c] = node_hi(nodes + node);
  uint cell[3] = {0, 0, 0};
  ulong key = keys[i];
  for (int t = 0; t < TOP_BITS; ++t) cell[t % 3] = cell[t % 3] << 1 | (uint)((key >> (59 - t)) & 1);
  cl_cell[c] = cell[0] | cell[1] << 10 | cell[2] << 20;
}

inline uint cell_on(uint packed, int axis) { return (packed >> (10 * axis)) & 1023u; }

/* One work-item per task (uint4: first, end of its cluster range in `order`, parent node, side) of this
 * level: bins the range's clusters by cell on each axis, takes the split between cells with the least
 * A(L) N(L) + A(R) N(R) (N = references), partitions the range stably into out_order, and queues the
 * children that hold more than one cluster. */
__kernel void top_level(__global const uint4* tasks, uint task_count, __global uint4* next_tasks,
                        __global uint* next_count, __global const uint* order, __global uint* out_order,
                        __global const uint* cl_root, __global const float4* cl_lo, __global const float4* cl_hi,
                        __global const uint* cl_cell, __global const uint* top_nodes, __global BvhNode* nodes,
                        __global uint* parents, __global uint* root) {
  uint k = get_global_id(0);
  if (k >= task_count) return;
  uint4 task = tasks[k];
  uint first = task.x, end = task.y;
  float best_cost = INFINITY;
  int best_axis = -1;
  uint best_cell = 0, spread_axis = 0, spread_cell = 0;
  for (int axis = 0; axis < 3; ++axis) {
    uint count[BINS];
    float4 lo[BINS], hi[BINS];
    for (int b = 0; b < BINS; ++b) {
      count[b] = 0;
      lo[b] = (float4)(INFINITY);
      hi[b] = (float4)(-INFINITY);
    }
    uint lowest = BINS, highest = 0;
    for (uint i = first; i < end; ++i) {
      uint c = order[i], b = cell_on(cl_cell[c], axis);
      lowest = min(lowest, b);
      highest = max(highest, b);
      count[b] += as_uint(cl_lo[c].w);
      lo[b] = fmin(lo[b], cl_lo[c]);
      hi[b] = fmax(hi[b], cl_hi[c]);
    }
    if (lowest < highest) {  /* a split that leaves neither side empty, whatever the costs */
      spread_axis = axis;
      spread_cell = lowest;
    }
    /* right-to-left prefix areas, then the left-to-right sweep */
    float right_area[BINS];
    uint right_count[BINS];
    float4 rlo = (float4)(INFINITY), rhi = (float4)(-INFINITY);
    uint rc = 0;
    for (int b = BINS - 1; b >= 0; --b) {
      rlo = fmin(rlo, lo[b]);
      rhi = fmax(rhi, hi[b]);
      rc += count[b];
      right_area[b] = box_area(rlo, rhi);
      right_count[b] = rc;
    }
    float4 llo = (float4)(INFINITY), lhi = (float4)(-INFINITY);
    uint lc = 0;
    for (int b = 0; b + 1 < BINS; ++b) {
      llo = fmin(llo, lo[b]);
      lhi = fmax(lhi, hi[b]);
      lc += count[b];
      if (lc == 0 || right_count[b + 1] == 0) continue;
      float cost = box_area(llo, lhi) * (float)lc + right_area[b + 1] * (float)right_count[b + 1];
      if (cost < best_cost) {
        best_cost = cost;
        best_axis = axis;
        best_cell = (uint)b;
      }
    }
  }
  /* Distinct clusters differ in some cell, so a split exists; only non-finite boxes (bad input, reported
   * when the build ends) leave every cost unusable. */
  if (best_axis < 0) {
    best_axis = spread_axis;
    best_cell = spread_cell;
  }
  /* stable partition: cells <= best_cell to the left, both sides non-empty */
  uint split = first;
  for (uint i = first; i < end; ++i)
    if (cell_on(cl_cell[order[i]], best_axis) <= best_cell) out_order[split++] = order[i];
  for (uint i = first, r = split; i < end; ++i)
    if (cell_on(cl_cell[order[i]], best_axis) > best_cell) out_order[r++] = order[i];
  uint node = top_nodes[split - 1];
  attach(nodes, parents, root, task.z, task.w, node);
  uint2 range[2] = {(uint2)(first, split), (uint2)(split, end)};
  for (uint side = 0; side < 2; ++side) {
    uint b = range[side].x, e = range[side].y;
    if (e - b == 1)
      attach(nodes, parents, root, node, side, cl_root[out_order[b]]);
    else
      next_tasks[atomic_inc(next_count)] = (uint4)(b, e, node, side);
  }
}

/* Boxes and leaf-collapse costs of the new top: one work-item per cluster climbs from its subtree's root
 * while it is the second child to arrive (counters zeroed). */
__kernel void top_bottom_up(__global const uint* cl_root, uint clusters, __global BvhNode* nodes,
                            __global const uint* parents, __global uint* counters, __global uint* sizes,
                            __global float* costs, __global uint* flags, float ct, float ci, uint max_leaf) {
  uint c = get_global_id(0);
  if (c >= clusters) return;
  LeafCost lc = {sizes, costs, flags, ct, ci, max_leaf};
  for (uint p = parents[cl_root[c]]; p != BVHKIT_INVALID; p = parents[p]) {
    if (!second_to_arrive(&counters[p])) return;
    finish_interior(nodes, p, lc);
  }
}
