/* PLOC (Meister & Bittner 2018) in the PLOC++ form (Benthin et al. 2022): clusters in Morton order; per
 * iteration each cluster finds its nearest neighbour within `radius` positions (distance = area of the
 * merged box), mutual nearest neighbours merge (the lower position keeps the new cluster), and the
 * survivors are compacted in order. One fused kernel does neighbours and merge decisions per work-group
 * (its chunk plus a halo staged in local memory), a scan of per-group counts and ploc_compact place the
 * survivors, and ploc_tail finishes the last TAIL clusters in one work-group without host round trips.
 * Merges create nodes downwards from n-2, so the root is node 0; each node gets its box and the leaf
 * collapse's costs when it is created (its children are complete), which replaces the generic bottom-up
 * pass. Equal distances are ordered too (candidate_keys): with that strict order on pairs the globally
 * closest pair is always mutual, so every iteration merges at least once and the loop always ends.
 * Compile-time: GROUP (ploc_step's local size), MAX_RADIUS, TAIL, TAIL_GROUP (ploc_tail's local size). */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "build/leaf_cost.h"

/* Local rows: the staged chunk with its halo, and the tail's clusters, each with the padding that
 * nearest() reads past the ends. */
#define STAGE (GROUP + 4 * MAX_RADIUS + 16)
#define PAD (MAX_RADIUS < 16 ? 16 : MAX_RADIUS)
#define TAIL_ROW (TAIL + 2 * PAD + 16)

/* Boxes here are finite, so plain comparisons replace the NaN-handling fmin/fmax. */
inline float4 min4(float4 a, float4 b) { return select(b, a, isless(a, b)); }
inline float4 max4(float4 a, float4 b) { return select(b, a, isgreater(a, b)); }
inline float16 min16(float16 a, float16 b) { return select(b, a, isless(a, b)); }
inline float16 max16(float16 a, float16 b) { return select(b, a, isgreater(a, b)); }

/* Clusters staged in local memory as eight rows (lo.x, lo.y, lo.z, hi.x, hi.y, hi.z, lo.w, hi.w) of
 * `stride` floats, so that 16 neighbours' coordinates load as one float16: PoCL does not vectorise this
 * loop across work-items, so each work-item tests 16 candidates at once instead. */
inline void stage_box(__local float* rows, int stride, int at, float4 lo, float4 hi) {
  rows[at] = lo.x;
  rows[stride + at] = lo.y;
  rows[2 * stride + at] = lo.z;
  rows[3 * stride + at] = hi.x;
  rows[4 * stride + at] = hi.y;
  rows[5 * stride + at] = hi.z;
  rows[6 * stride + at] = lo.w;
  rows[7 * stride + at] = hi.w;
}

inline float4 row_lo(__local const float* rows, int stride, int at) {
  return (float4)(rows[at], rows[stride + at], rows[2 * stride + at], rows[6 * stride + at]);
}
inline float4 row_hi(__local const float* rows, int stride, int at) {
  return (float4)(rows[3 * stride + at], rows[4 * stride + at], rows[5 * stride + at], rows[7 * stride + at]);
}

/* Keys of 16 candidates at offsets k0 .. k0+15 from the cluster at position p (stored at `at`):
 * half the merged box's area << 32 | tie rank << 16 | (offset + 256). Candidates outside [-radius, radius],
 * at offset 0 or outside [0, count) get ULONG_MAX. Areas >= 0 order as their bits. Ties follow one strict
 * order on pairs: the nearer offset first, then the pair whose lower position is even, so that equal
 * distances (duplicate triangles) pair up (0,1), (2,3), ... instead of merging one pair per iteration. */
__attribute__((always_inline)) inline ulong16 candidate_keys(__local const float* rows, int stride, int at, int p,
                                                              int k0, int radius, int count, float4 lo, float4 hi) {
  const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  int16 k = k0 + lane, j = p + k;
  int s = at + k0;
  float16 dx = max16((float16)(hi.x), vload16(0, rows + 3 * stride + s)) - min16((float16)(lo.x), vload16(0, rows + s));
  float16 dy = max16((float16)(hi.y), vload16(0, rows + 4 * stride + s)) -
               min16((float16)(lo.y), vload16(0, rows + stride + s));
  float16 dz = max16((float16)(hi.z), vload16(0, rows + 5 * stride + s)) -
               min16((float16)(lo.z), vload16(0, rows + 2 * stride + s));
  float16 area = dx * dy + dy * dz + dz * dx;
  /* of the two pairs at distance |k|, (p-|k|, p) comes first when its lower position's parity, j & 1
   * (the same for both), is not above p's */
  int16 left_first = (j & 1) <= (p & 1);
  int16 rank = select(left_first & 1, ~left_first & 1, k < 0);
  uint16 tie = as_uint16((as_int16(abs(k)) << 1 | rank) << 16 | (k + 256));
  ulong16 key = convert_ulong16(as_uint16(area)) << 32 | convert_ulong16(tie);
  int16 valid = (k != 0) & (k >= -radius) & (k <= radius) & (j >= 0) & (j < count);
  return select((ulong16)(ULONG_MAX), key, convert_long16(valid));
}

/* The nearest neighbour of the cluster at position p (stored at `at`) among positions p-radius ..
 * p+radius inside [0, count); p itself when there is none. The rows must be readable from at-radius to
 * at+radius+15. */
inline uint nearest(__local const float* rows, int stride, int at, int p, int radius, int count) {
  float4 lo = row_lo(rows, stride, at), hi = row_hi(rows, stride, at);
  ulong16 best = (ulong16)(ULONG_MAX);
  for (int k0 = -radius; k0 < 0; k0 += 16) best = min(best, candidate_keys(rows, stride, at, p, k0, radius, count, lo, hi));
  for (int k0 = 1; k0 <= radius; k0 += 16) best = min(best, candidate_keys(rows, stride, at, p, k0, radius, count, lo, hi));
  ulong8 b8 = min(best.lo, best.hi);
  ulong4 b4 = min(b8.lo, b8.hi);
  ulong2 b2 = min(b4.lo, b4.hi);
  ulong b = min(b2.x, b2.y);
  return b == ULONG_MAX ? (uint)p : (uint)(p + (int)(b & 0xffffu) - 256);
}

/* The search radius at `count` of n clusters: `radius`, doubled each time the clusters have quartered, up to
 * max_radius (= radius when not adaptive). */
inline int radius_at(uint count, uint n, int radius, int max_radius) {
  for (ulong c = count; c * 4 <= n && radius * 2 <= max_radius; c *= 4) radius *= 2;
  return radius;
}

/* Clusters carry their node's cost in lo.w and reference count in hi.w (as bits), so a merge needs no
 * reads of the node arrays. Merges clusters a and b (boxes and nodes) into the new node p: children,
 * parent links, box and the leaf collapse's size, cost and decision; returns the merged cluster's box. */
inline void create_node(__global BvhNode* nodes, __global uint* parents, uint p, uint node_a, uint node_b,
                        float4* lo, float4* hi, float4 lo_b, float4 hi_b, LeafCost c) {
  nodes[p].left = node_a;
  nodes[p].right = node_b;
  parents[node_a] = p;
  parents[node_b] = p;
  float4 l = min4(*lo, lo_b), h = max4(*hi, hi_b);
  set_node_box(nodes + p, l, h);
  uint size = as_uint(hi->w) + as_uint(hi_b.w), may_be_leaf;
  float cost = interior_cost(box_area((float4)(l.xyz, 0.0f), (float4)(h.xyz, 0.0f)), size, lo->w + lo_b.w, c,
                             &may_be_leaf);
  c.sizes[p] = size;
  c.flags[p] = may_be_leaf;
  *lo = (float4)(l.xyz, cost);
  *hi = (float4)(h.xyz, as_float(size));
}

/* Leaf clusters: sorted position k is leaf node n-1+k referencing refs[k]; state = {count n, merges 0}. */
__kernel void ploc_init(__global const uint* refs, uint n, __global const float4* prim_lo,
                        __global const float4* prim_hi, __global float4* c_lo, __global float4* c_hi,
                        __global uint* c_node, __global BvhNode* nodes, __global uint* parents,
                        __global uint* sizes, __global float* costs, __global uint* flags, float ct, float ci,
                        uint max_leaf, __global uint* state, __global uint* root) {
  uint k = get_global_id(0);
  if (k >= n) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  uint t = refs[k], node = n - 1 + k;
  float4 lo = prim_lo[t], hi = prim_hi[t];
  nodes[node].left = k;
  nodes[node].right = BVHKIT_LEAF_BIT | 1u;
  finish_leaf(nodes, node, lo, hi, 1u, c);
  c_lo[k] = (float4)(lo.xyz, c.costs[node]);
  c_hi[k] = (float4)(hi.xyz, as_float(1u));
  c_node[k] = node;
  if (k == 0) {
    state[0] = n;
    state[1] = 0;
    root[0] = 0;
    parents[0] = BVHKIT_INVALID;  /* node 0 is the root: the last merge's node, or the only leaf */
  }
}

/* One iteration's neighbours and merge decisions for positions g*GROUP .. g*GROUP+GROUP-1. Stages the
 * chunk with 2*radius clusters on each side, finds neighbours for the chunk with radius on each side (so
 * that every partner's own neighbour is known), then per position: partner[i] = its mutual neighbour or
 * INVALID, offsets[i] = (merges before i in the group) << 16 | (survivors before i in the group), and
 * group_counts[g] = merges << 32 | survivors. */
__kernel __attribute__((reqd_work_group_size(GROUP, 1, 1)))
void ploc_step(__global const uint* state, uint n, int base_radius, int max_radius, __global const float4* c_lo, __global const float4* c_hi,
               __global uint* partner, __global uint* offsets, __global ulong* group_counts) {
  __local float rows[8 * STAGE];
  __local uint nn[GROUP + 2 * MAX_RADIUS];
  __local uint survives[GROUP], merges[GROUP];
  int count = (int)state[0], radius = radius_at(count, n, base_radius, max_radius);
  int g = get_group_id(0), lid = get_local_id(0), base = g * GROUP;
  if (base >= count) {  /* the whole group: the grid is sized by an upper bound of count */
    if (lid == 0) group_counts[g] = 0;
    return;
  }
  int first = base - 2 * radius, span = GROUP + 4 * radius;
  for (int s = lid; s < span; s += GROUP) {
    int i = clamp(first + s, 0, count - 1);  /* out-of-range slots hold a valid box that is never chosen */
    stage_box(rows, STAGE, s, c_lo[i], c_hi[i]);
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  /* positions base-radius .. base+GROUP+radius-1 (position base-radius+q is staged at q+radius) */
  for (int q = lid; q < GROUP + 2 * radius; q += GROUP)
    nn[q] = nearest(rows, STAGE, q + radius, base - radius + q, radius, count);
  barrier(CLK_LOCAL_MEM_FENCE);
  int i = base + lid;
  uint j = nn[lid + radius];
  uint mutual = i < count && count > 1 && j != (uint)i && nn[(int)j - base + radius] == (uint)i;
  survives[lid] = i < count && !(mutual && j < (uint)i);
  merges[lid] = mutual && j > (uint)i;
  barrier(CLK_LOCAL_MEM_FENCE);
  if (lid == 0) {  /* a serial scan of GROUP flags is cheap next to the neighbour search */
    uint s = 0, m = 0;
    for (int k = 0; k < GROUP; ++k) {
      uint sk = survives[k], mk = merges[k];
      survives[k] = s;
      merges[k] = m;
      s += sk;
      m += mk;
    }
    group_counts[g] = (ulong)m << 32 | s;
  }
  barrier(CLK_LOCAL_MEM_FENCE);
  if (i < count) {
    partner[i] = mutual ? j : BVHKIT_INVALID;
    offsets[i] = merges[lid] << 16 | survives[lid];
  }
}

/* Places each survivor at its compacted position, creating the node of each merge (node n-2-m for the
 * m-th merge overall), and writes the next state {survivors, merges so far} to state_out. */
__kernel void ploc_compact(__global const uint* state, __global uint* state_out, __global const uint* partner,
                           __global const uint* offsets, __global const ulong* group_counts,
                           __global const ulong* group_offsets, __global const float4* c_lo,
                           __global const float4* c_hi, __global const uint* c_node, __global float4* out_lo,
                           __global float4* out_hi, __global uint* out_node, __global BvhNode* nodes,
                           __global uint* parents, uint n, __global uint* sizes, __global float* costs,
                           __global uint* flags, float ct, float ci, uint max_leaf) {
  uint i = get_global_id(0), count = state[0], merged = state[1];
  if (i >= count) return;
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  uint g = i / GROUP;
  ulong before = group_offsets[g];
  if (i == count - 1) {
    ulong total = before + group_counts[g];
    state_out[0] = (uint)total;
    state_out[1] = merged + (uint)(total >> 32);
  }
  uint j = partner[i];
  if (j != BVHKIT_INVALID && j < i) return;  /* merged into its partner */
  uint at = (uint)before + (offsets[i] & 0xffffu);
  if (j == BVHKIT_INVALID) {
    out_lo[at] = c_lo[i];
    out_hi[at] = c_hi[i];
    out_node[at] = c_node[i];
    return;
  }
  uint p = n - 2 - (merged + (uint)(before >> 32) + (offsets[i] >> 16));
  float4 lo = c_lo[i], hi = c_hi[i];
  create_node(nodes, parents, p, c_node[i], c_node[j], &lo, &hi, c_lo[j], c_hi[j], c);
  out_lo[at] = lo;
  out_hi[at] = hi;
  out_node[at] = p;
}

/* The last state[0] <= TAIL clusters, to the root, in one work-group: the same iteration with the
 * clusters in local memory (two copies, swapped each round; cluster i at row position PAD + i) and each
 * work-item deciding a contiguous chunk of positions. */
__kernel __attribute__((reqd_work_group_size(TAIL_GROUP, 1, 1)))
void ploc_tail(__global const uint* state, int base_radius, int max_radius, __global const float4* c_lo, __global const float4* c_hi,
               __global const uint* c_node, __global BvhNode* nodes, __global uint* parents, uint n,
               __global uint* sizes, __global float* costs, __global uint* flags, float ct, float ci,
               uint max_leaf) {
  __local float rows_a[8 * TAIL_ROW], rows_b[8 * TAIL_ROW];
  __local uint node_a[TAIL], node_b[TAIL], nn[TAIL];
  __local uint survive_before[TAIL_GROUP], merge_before[TAIL_GROUP], totals[2];
  LeafCost c = {sizes, costs, flags, ct, ci, max_leaf};
  int lid = get_local_id(0);
  int count = (int)state[0];
  uint merged = state[1];
  for (int i = lid; i < count; i += TAIL_GROUP) {
    stage_box(rows_a, TAIL_ROW, PAD + i, c_lo[i], c_hi[i]);
    node_a[i] = c_node[i];
  }
  __local float *rows = rows_a, *next_rows = rows_b;
  __local uint *node = node_a, *next_node = node_b;
  barrier(CLK_LOCAL_MEM_FENCE);
  while (count > 1) {
    int radius = radius_at(count, n, base_radius, max_radius);
    for (int p = lid; p < count; p += TAIL_GROUP) nn[p] = nearest(rows, TAIL_ROW, PAD + p, p, radius, count);
    barrier(CLK_LOCAL_MEM_FENCE);
    int chunk = (count + TAIL_GROUP - 1) / TAIL_GROUP, begin = min(count, lid * chunk);
    int end = min(count, begin + chunk);
    uint s = 0, m = 0;
    for (int i = begin; i < end; ++i) {
      uint j = nn[i], mutual = j != (uint)i && nn[j] == (uint)i;
      s += !(mutual && j < (uint)i);
      m += mutual && j > (uint)i;
    }
    survive_before[lid] = s;
    merge_before[lid] = m;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid == 0) {
      uint ts = 0, tm = 0;
      for (int k = 0; k < TAIL_GROUP; ++k) {
        uint sk = survive_before[k], mk = merge_before[k];
        survive_before[k] = ts;
        merge_before[k] = tm;
        ts += sk;
        tm += mk;
      }
      totals[0] = ts;  /* read by all after the next barriers, rewritten only after two more */
      totals[1] = tm;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    uint at = survive_before[lid], mi = merged + merge_before[lid];
    for (int i = begin; i < end; ++i) {
      uint j = nn[i], mutual = j != (uint)i && nn[j] == (uint)i;
      if (mutual && j < (uint)i) continue;
      float4 lo = row_lo(rows, TAIL_ROW, PAD + i), hi = row_hi(rows, TAIL_ROW, PAD + i);
      uint out = node[i];
      if (mutual) {
        out = n - 2 - mi++;
        create_node(nodes, parents, out, node[i], node[j], &lo, &hi, row_lo(rows, TAIL_ROW, PAD + j),
                    row_hi(rows, TAIL_ROW, PAD + j), c);
      }
      stage_box(next_rows, TAIL_ROW, PAD + at, lo, hi);
      next_node[at++] = out;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    count = (int)totals[0];
    merged += totals[1];
    __local float* tr = rows; rows = next_rows; next_rows = tr;
    __local uint* tu = node; node = next_node; next_node = tu;
  }
}
