/* Clusters of the agglomerative builders (PLOC, H-PLOC): boxes staged in local memory for the
 * nearest-neighbour search, and the merge that creates a node. */
#ifndef BVHKIT_CLUSTERS_H
#define BVHKIT_CLUSTERS_H

inline float8 min8(float8 a, float8 b) { return select(b, a, isless(a, b)); }
inline float8 max8(float8 a, float8 b) { return select(b, a, isgreater(a, b)); }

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

/* Half the area of each box of extents dx, dy, dz: the one formula of every merged-box area here, so that
 * every variant's bits agree. */
inline float8 half_areas8(float8 dx, float8 dy, float8 dz) { return dx * dy + dy * dz + dz * dx; }

/* Half the areas of box [lo, hi] merged with each of the 8 clusters staged at at .. at+7. */
inline float8 merged_areas_with8(__local const float* rows, int stride, int at, float4 lo, float4 hi) {
#define ROW8(row) vload8(0, rows + at + (row) * stride)
  float8 dx = max8((float8)(hi.x), ROW8(3)) - min8((float8)(lo.x), ROW8(0));
  float8 dy = max8((float8)(hi.y), ROW8(4)) - min8((float8)(lo.y), ROW8(1));
  float8 dz = max8((float8)(hi.z), ROW8(5)) - min8((float8)(lo.z), ROW8(2));
#undef ROW8
  return half_areas8(dx, dy, dz);
}

/* The key of candidate j = p + k of the cluster at position p, for N-lane vectors: the bits of half the
 * merged box's area with the low 10 bits replaced by the tie rank |k| << 1 | side, where side =
 * left_first (j even or p odd), flipped for k < 0 (see candidate_keys); in bit arithmetic, since Oclgrind
 * 21.10 misinterprets the optimised compare-and-select form. */
#define PAIR_KEY(N, area, k, j, p)                      \
  ((as_uint##N(area) & ~0x3ffu) |                       \
   as_uint##N(as_int##N(abs(k)) << 1 | ((~((j) & ~(p)) ^ as_int##N(as_uint##N(k) >> 31)) & 1)))

/* Keys of 16 candidates of the cluster at position p (stored at `at`): offsets kl .. kl+7 in lanes 0..7 and
 * kr .. kr+7 in lanes 8..15. A key is the bits of half the merged box's area (>= 0, so they order as the
 * areas) with the low 10 bits replaced by a tie rank, |k| << 1 | side. Candidates outside [-radius,
 * radius], at offset 0 or outside [0, count) get UINT_MAX. Ties follow one strict order on pairs: the
 * nearer offset first, then the pair whose lower position is even, so that equal distances (duplicate
 * triangles) pair up (0,1), (2,3), ... instead of merging one pair per iteration. */
__attribute__((always_inline)) inline uint16 candidate_keys(__local const float* rows, int stride, int at, int p,
                                                             int kl, int kr, int radius, int count, float4 lo,
                                                             float4 hi) {
  const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 0, 1, 2, 3, 4, 5, 6, 7);
  int16 k = lane + (int16)((int8)(kl), (int8)(kr)), j = p + k;
  float16 area = (float16)(merged_areas_with8(rows, stride, at + kl, lo, hi), merged_areas_with8(rows, stride, at + kr, lo, hi));
  /* of the two pairs at distance |k|, (p-|k|, p) comes first when the parity of its lower position (that
   * of j for both) is not above p's */
  uint16 key = PAIR_KEY(16, area, k, j, p);
  int16 valid = (k != 0) & (k >= -radius) & (k <= radius) & (j >= 0) & (j < count);
  return select((uint16)(UINT_MAX), key, as_uint16(valid));
}

/* Half the areas of the merged boxes of the 8 clusters staged at a .. a+7 with those at b .. b+7, with
 * candidate_keys' arithmetic. The bits do not depend on which box comes first: only the sign of a zero
 * extent can, and a sum of three products of extents is never -0. */
inline float8 merged_areas8(__local const float* rows, int stride, int a, int b) {
#define ROW8(at, row) vload8(0, rows + (at) + (row) * stride)
  float8 dx = max8(ROW8(a, 3), ROW8(b, 3)) - min8(ROW8(a, 0), ROW8(b, 0));
  float8 dy = max8(ROW8(a, 4), ROW8(b, 4)) - min8(ROW8(a, 1), ROW8(b, 1));
  float8 dz = max8(ROW8(a, 5), ROW8(b, 5)) - min8(ROW8(a, 2), ROW8(b, 2));
#undef ROW8
  return half_areas8(dx, dy, dz);
}

/* Rows must be readable this far on each side of a cluster that nearest() is asked about. */
#define NEAREST_REACH(max_radius) ((max_radius) + 8)

/* The position that the least key b of position p names (p itself when there is no candidate). */
inline int neighbour_of_key(uint b, int p) {
  if (b == UINT_MAX) return p;
  int d = (int)(b & 0x3ffu) >> 1, left_first = ((p - d) & 1) <= (p & 1);
  return ((b & 1u) == 0) == left_first ? p - d : p + d;
}

/* The nearest neighbour of the cluster at position p (stored at `at`) among positions p-radius ..
 * p+radius inside [0, count); p itself when there is none. Offsets go in pairs of 8-wide halves, one on
 * each side, so a radius of 8 takes one 16-wide test. */
inline int nearest(__local const float* rows, int stride, int at, int p, int radius, int count) {
  float4 lo = row_lo(rows, stride, at), hi = row_hi(rows, stride, at);
  uint16 best = (uint16)(UINT_MAX);
  for (int m = 0; 8 * m < radius; ++m)
    best = min(best, candidate_keys(rows, stride, at, p, -8 * m - 8, 8 * m + 1, radius, count, lo, hi));
  uint8 b8 = min(best.lo, best.hi);
  uint4 b4 = min(b8.lo, b8.hi);
  uint2 b2 = min(b4.lo, b4.hi);
  return neighbour_of_key(min(b2.x, b2.y), p);
}

/* Clusters carry their node's cost in lo.w and reference count in hi.w (as bits), and (node, rep): rep is
 * the lowest leaf position in the cluster. Merging a with b (a lower) creates node rep_b - 1: every leaf
 * position but 0 is the rep of the higher cluster of exactly one merge, so interior nodes are numbered
 * 0..n-2 without any counter, deterministically, next to their leaves as in LBVH. */
inline uint2 create_node(__global BvhNode* nodes, __global uint* parents, uint2 a, uint2 b, float4* lo, float4* hi,
                         float4 lo_b, float4 hi_b, LeafCost c) {
  uint p = b.y - 1;
  nodes[p].left = a.x;
  nodes[p].right = b.x;
  parents[a.x] = p;
  parents[b.x] = p;
  float4 l = min4(*lo, lo_b), h = max4(*hi, hi_b);
  set_node_box(nodes + p, l, h);
  uint size = as_uint(hi->w) + as_uint(hi_b.w), may_be_leaf;
  float cost = interior_cost(box_area((float4)(l.xyz, 0.0f), (float4)(h.xyz, 0.0f)), size, lo->w + lo_b.w, c,
                             &may_be_leaf);
  c.sizes[p] = size;
  c.flags[p] = may_be_leaf;
  *lo = (float4)(l.xyz, cost);
  *hi = (float4)(h.xyz, as_float(size));
  return (uint2)(p, a.y);
}

/* The last merge makes the root. */
inline void finish_root(__global uint* root, __global uint* parents, uint p) {
  root[0] = p;
  parents[p] = BVHKIT_INVALID;
}

#endif
