/* SBVH (Stich et al. 2009), breadth-first: one level of nodes at a time over all references at once, as
 * the full-sweep SAH (sah.cl, whose sweeps, partition layout and small-segment finish it shares), with
 * spatial splits and reference duplication.
 *
 * Every node is a segment [s, e) of positions, the same in the three centroid orders; a level's per-node
 * values live at the segment's start s. The references of a level carry in every order their triangle,
 * their (possibly clipped) box and their id, the position in order 0 (ids index the per-reference values:
 * sides, clipped parts). Per level: the object sweeps (sah.cl); the object children's boxes; candidates
 * (children overlapping by more than alpha A(root), depth and budget left); binning of the candidates'
 * clipped references (chunks of positions, one work-item per chunk and axis, a private set of bins per
 * segment: a segment inside one chunk is swept there, a longer one's bins are merged with atomics into its
 * starting chunk's slot and swept after); the cheaper split; the straddling references' parts and sides
 * (split in two, or kept whole on one side where that is cheaper, each decided against the split's
 * boxes); one 64-bit scan of the children's sizes places them; a stable, duplicating scatter of every
 * order. References keep their parent's place in each order when they are clipped (their centres move
 * little), so no level sorts. A level holds only large segments: a child of at most SMALL references
 * leaves the levels for the finished store, written once, instead of being copied by every later level.
 *
 * Nodes made on the levels get level ids. Once all segments are finished, every subtree's size is known
 * (each finished segment adds its size to the ancestors it lies left of), so is every subtree's first
 * final position (the sizes of the left subtrees on the way up), and every interior node is numbered as
 * in sah.cl (the node splitting [s, e) before m is m-1, leaf p is node R-1+p, R references). Box unions
 * shared by several work-items are kept as order-preserving integer keys, merged with
 * atomic_min/atomic_max (exact, so the build is deterministic). */
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable /* 64-bit atom_min/atom_max */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/clip.h"
#include "shared/mesh_input.h"
#include "shared/prefetch.h"
#include "builders/attach.h"

#ifndef SMALL
#define SMALL 8
#endif
#include "builders/segments.h"
#ifndef BINS
#define BINS 128
#endif
#ifndef SPATIAL_BIAS
#define SPATIAL_BIAS 1.0f /* SbvhOptions::spatial_bias */
#endif
#ifndef BINS_PER_REF
#define BINS_PER_REF 0
#endif

/* What a level does with a segment (every segment of a level is large and splits). */
#define OBJECT 1u     /* object split */
#define SPATIAL 2u    /* spatial split */
#define CANDIDATE 3u  /* object split unless a spatial split is cheaper */

/* The references of a child of c references that the next level holds (the others are finished). */
inline uint next_share(uint c) { return c > SMALL ? c : 0u; }

/* A spatial split's key: cost, then axis, then plane (the host reference's order of equals). */
inline ulong spatial_key(float cost, uint axis, uint plane) {
  return (ulong)as_uint(cost) << 32 | (ulong)axis << 16 | plane;
}
inline uint spatial_axis(ulong key) { return (uint)(key >> 16) & 3u; }

/* Floats as unsigned keys of the same order, for atomic box unions; +inf and -inf start them. */
inline uint float_key(float f) {
  uint u = as_uint(f);
  return (u >> 31) ? ~u : u | 0x80000000u;
}
inline float key_float(uint k) { return as_float((k >> 31) ? k & 0x7fffffffu : ~k); }
inline void merge_box(__global uint* lo_keys, __global uint* hi_keys, uint box, float4 lo, float4 hi) {
  if (!(lo.x <= hi.x)) return;  /* empty */
  __global uint* l = lo_keys + 4 * box;
  __global uint* h = hi_keys + 4 * box;
  atomic_min(l, float_key(lo.x));
  atomic_min(l + 1, float_key(lo.y));
  atomic_min(l + 2, float_key(lo.z));
  atomic_max(h, float_key(hi.x));
  atomic_max(h + 1, float_key(hi.y));
  atomic_max(h + 2, float_key(hi.z));
}
/* An empty box as keys (lows at +inf, highs at -inf: the host's clear_boxes), which merge_box grows. */
inline void clear_key_box(__global uint* lo_keys, __global uint* hi_keys, uint box) {
  for (uint k = 4 * box; k < 4 * box + 4; ++k) {
    lo_keys[k] = float_key(INFINITY);
    hi_keys[k] = float_key(-INFINITY);
  }
}
inline float4 read_key_box(__global const uint* keys, uint box) {
  __global const uint* k = keys + 4 * box;
  return (float4)(key_float(k[0]), key_float(k[1]), key_float(k[2]), 0.0f);
}
inline float axis_of(float4 v, uint a) { return a == 0 ? v.x : a == 1 ? v.y : v.z; }

/* The triangles' corners gathered once per build, three float4 per triangle: binning and clipping read a
 * triangle in one or two cache lines instead of through its indices (a dependent miss each). A triangle with
 * an index out of range reads vertex 0 (checked_indices; triangle_boxes has flagged it, and the build
 * reports it once done). */
__kernel void gather_corners(uint n, __global const float* positions, __global const uint* indices,
                             uint vertex_count, __global float4* corners) {
  uint t = get_global_id(0);
  if (t >= n) return;
  uint flagged = 0;
  uint3 idx = checked_indices(indices, t, vertex_count, &flagged);
  corners[3 * t] = (float4)(vload3(idx.x, positions), 0.0f);
  corners[3 * t + 1] = (float4)(vload3(idx.y, positions), 0.0f);
  corners[3 * t + 2] = (float4)(vload3(idx.z, positions), 0.0f);
}
inline void triangle_vertices(__global const float4* corners, uint t, float v[9]) {
  for (uint i = 0; i < 3; ++i) {
    float4 c = corners[3 * t + i];
    v[3 * i] = c.x;
    v[3 * i + 1] = c.y;
    v[3 * i + 2] = c.z;
  }
}
inline void box_array(float4 lo, float4 hi, float l[3], float h[3]) {
  l[0] = lo.x; l[1] = lo.y; l[2] = lo.z;
  h[0] = hi.x; h[1] = hi.y; h[2] = hi.z;
}
/* The part of triangle t inside lo <= x[a] <= hi, within the reference's box; false when none is left. */
inline bool clip_part(__global const float4* corners, uint t, uint a, float lo,
                      float hi, float4 box_lo, float4 box_hi, float4* out_lo, float4* out_hi) {
  float v[9], bl[3], bh[3], ol[3], oh[3];
  triangle_vertices(corners, t, v);
  box_array(box_lo, box_hi, bl, bh);
  if (!clip_triangle(v, (int)a, lo, hi, bl, bh, ol, oh)) return false;
  *out_lo = (float4)(ol[0], ol[1], ol[2], 0.0f);
  *out_hi = (float4)(oh[0], oh[1], oh[2], 0.0f);
  return true;
}

/* ---- the object children's boxes and the candidates ---- */

/* Per segment start s: boxes 2s and 2s+1 (a split's two children or sides) emptied; the other entries of a
 * per-position box array are never read (one pass over the starts instead of a fill of 64 bytes a
 * reference). */
__kernel void clear_start_boxes(uint n, __global const uint2* seg, __global uint* lo_keys, __global uint* hi_keys) {
  uint i = get_global_id(0);
  if (i >= n || seg[i].x != i) return;
  clear_key_box(lo_keys, hi_keys, 2 * i);
  clear_key_box(lo_keys, hi_keys, 2 * i + 1);
}

/* Per chunk and axis: the boxes of the object children of every segment (all large) whose split is on this
 * axis (positions before the split: left, box 2s; the others: right, box 2s+1), merged per run. */
__kernel void object_boxes(uint n, uint chunk, __global const uint2* seg, __global const ulong* best,
                           __global const float4* olo, __global const float4* ohi, __global uint* child_lo,
                           __global uint* child_hi) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  uint run = BVHKIT_INVALID;  /* 2s + side of the running union */
  float4 lo, hi;
  empty_box(&lo, &hi);
  for (uint i = begin; i < end; ++i) {
    uint2 s = seg[i];
    uint here = BVHKIT_INVALID;
    if (split_axis(best[s.x]) == a) here = 2 * s.x + (i < split_of(best[s.x], s.x, s.y) ? 0u : 1u);
    if (here != run) {
      if (run != BVHKIT_INVALID) merge_box(child_lo, child_hi, run, lo, hi);
      empty_box(&lo, &hi);
      run = here;
    }
    if (here != BVHKIT_INVALID) grow_box(&lo, &hi, olo[a * n + i], ohi[a * n + i]);
  }
  if (run != BVHKIT_INVALID) merge_box(child_lo, child_hi, run, lo, hi);
}

/* Whether a node's object children (boxes l and r) overlap by more than min_area: a spatial split's
 * candidate (with depth and budget left). */
inline bool children_overlap(float4 llo, float4 lhi, float4 rlo, float4 rhi, float min_area) {
  float4 olo = fmax(llo, rlo), ohi = fmin(lhi, rhi);
  return nonempty(olo, ohi) && box_area(olo, ohi) > min_area;
}

/* Per segment start: what the level does with it. A large segment is a candidate for a spatial split
 * when spatial splits are still allowed (allowed: depth below the limit), it has budget for duplicates
 * left, and its object children overlap by more than alpha A(root); the node's box for its bins. Also
 * resets the per-segment values of the level. */
__kernel void classify(uint n, uint allowed, float alpha, __global const float* root_area, __global const uint2* seg,
                       __global const uint* child_lo, __global const uint* child_hi, __global const uint* budget,
                       __global uchar* kind, __global ulong* spatial_best, __global uint* axes,
                       __global float4* node_lo, __global float4* node_hi) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (s.x != i) return;
  spatial_best[i] = ULONG_MAX;
  axes[i] = 0;
  kind[i] = OBJECT;
  if (!allowed || budget[i] < 1) return;
  float4 llo = read_key_box(child_lo, 2 * i), lhi = read_key_box(child_hi, 2 * i);
  float4 rlo = read_key_box(child_lo, 2 * i + 1), rhi = read_key_box(child_hi, 2 * i + 1);
  node_lo[i] = fmin(llo, rlo);
  node_hi[i] = fmax(lhi, rhi);
  if (children_overlap(llo, lhi, rlo, rhi, alpha * root_area[0])) kind[i] = CANDIDATE;
}

/* Level 0, one work-item: the root's area, from its object children's boxes. */
__kernel void root_area(__global const uint* child_lo, __global const uint* child_hi, __global float* area) {
  if (get_global_id(0) != 0) return;
  area[0] = box_area(fmin(read_key_box(child_lo, 0), read_key_box(child_lo, 1)),
                     fmax(read_key_box(child_hi, 0), read_key_box(child_hi, 1)));
}

/* ---- spatial binning ---- */

/* Binning runs twice per level. First without clipping (BOUND): each reference's whole box goes to the
 * bin where it ends (it lies wholly left of every later plane) and to the bin where it starts (wholly right
 * of the earlier ones), which gives, for every plane, a lower bound of the spatial split's cost (each child
 * holds at least the references wholly on its side, reaches the plane when some reference straddles it,
 * and the counts are exact). An axis whose bound cannot beat the object split is skipped. Then, on the axes
 * left, the real binning (CLIPPED): a reference's clipped part in every bin it spans. */
#define BOUND 0u
#define CLIPPED 1u

/* A segment's bins on one axis: boxes (clipped parts, or BOUND: whole references by end bin), BOUND's
 * second boxes (whole references by start bin), entries and exits; bins first..last are in use. */
typedef struct Bins {
  float4 lo[BINS], hi[BINS], lo2[BINS], hi2[BINS];
  uint entries[BINS], exits[BINS];
  uint first, last;
} Bins;

inline void clear_bins(Bins* b, uint first, uint last) {
  for (uint k = first; k <= last; ++k) {
    empty_box(&b->lo[k], &b->hi[k]);
    empty_box(&b->lo2[k], &b->hi2[k]);
    b->entries[k] = 0;
    b->exits[k] = 0;
  }
  b->first = BINS;
  b->last = 0;
}

/* A segment's bins on one axis: `count` of them over [lo, hi], BINS_PER_REF per reference up to BINS
 * (0: always BINS); plane k at lo + k (extent / count), the last at hi (the host reference's arithmetic). */
typedef struct Grid {
  float lo, hi, width;
  uint count;
} Grid;
inline Grid bin_grid(float lo, float hi, uint size) {
  Grid g;
  g.count = BINS_PER_REF == 0 ? BINS : max(2u, min((uint)BINS, BINS_PER_REF * min(size, (uint)BINS)));
  g.lo = lo;
  g.hi = hi;
  g.width = (hi - lo) / (float)g.count;
  return g;
}
/* Segment s's grid on axis a, from its node box: binning, sweeps and the chosen plane all take it here. */
inline Grid segment_grid(__global const float4* node_lo, __global const float4* node_hi, uint2 s, uint a) {
  return bin_grid(axis_of(node_lo[s.x], a), axis_of(node_hi[s.x], a), s.y - s.x);
}
inline float bin_plane(Grid g, uint k) { return k == g.count ? g.hi : g.lo + g.width * (float)k; }
inline uint bin_of(Grid g, float x) { return min(g.count - 1, (uint)fmax(0.0f, (x - g.lo) / g.width)); }

/* A triangle's vertices in order along axis a (A, B, C) with what its cross-sections need: each edge's
 * change per unit along a (0 for an edge flat in a, whose own vertex is then the crossing). */
typedef struct Sorted {
  float4 v[3];
  float4 ac, ab, bc;
} Sorted;

inline float4 slope(float4 p, float4 q, uint a) {
  float d = axis_of(q, a) - axis_of(p, a);
  return d > 0.0f ? (q - p) * (1.0f / d) : (float4)(0.0f);
}
inline Sorted sorted_triangle(float4 p, float4 q, float4 r, uint a) {
  float4 t;
  if (axis_of(q, a) < axis_of(p, a)) { t = p; p = q; q = t; }
  if (axis_of(r, a) < axis_of(q, a)) { t = q; q = r; r = t; }
  if (axis_of(q, a) < axis_of(p, a)) { t = p; p = q; q = t; }
  Sorted s;
  s.v[0] = p;
  s.v[1] = q;
  s.v[2] = r;
  s.ac = slope(p, r, a);
  s.ab = slope(p, q, a);
  s.bc = slope(q, r, a);
  return s;
}
/* Adds one reference to the bins of axis a: one entry and one exit, and its box (BOUND) or its part in
 * every bin it spans (CLIPPED): a bin's part is the box of the cross-sections at its two planes and the
 * vertices between them, within the reference's box (each plane's cross-section serves the bins on both
 * of its sides: two points per plane, no division). */
inline void bin_reference(Bins* b, uint mode, __global const float4* corners, uint t,
                          uint a, float4 box_lo, float4 box_hi, Grid g) {
  uint b0 = bin_of(g, axis_of(box_lo, a)), b1 = bin_of(g, axis_of(box_hi, a));
  b->first = min(b->first, b0);
  b->last = max(b->last, b1);
  b->entries[b0]++;
  b->exits[b1]++;
  if (mode == BOUND) {
    grow_box(&b->lo[b1], &b->hi[b1], box_lo, box_hi);
    grow_box(&b->lo2[b0], &b->hi2[b0], box_lo, box_hi);
    return;
  }
  if (b0 == b1) {
    grow_box(&b->lo[b0], &b->hi[b0], box_lo, box_hi);
    return;
  }
  Sorted s = sorted_triangle(corners[3 * t], corners[3 * t + 1], corners[3 * t + 2], a);
  /* A lies in bin b0 or left of it, C in b1 or right of it (the reference's box is within the triangle's),
   * and outside the box a vertex only widens the part that the box then cuts back. A cut is the box of
   * the triangle's cross-section with the plane x[a] = x: from the point on the long edge AC to the point
   * on AB or BC (x clamped to the triangle's extent without clamp()'s NaN handling: every value here is
   * finite). The cuts only guide the split's choice; spatial_parts clips the chosen split's parts exactly.
   * The planes between the bins are inner ones (k + 1 < count). */
  uint kb = clamp(bin_of(g, axis_of(s.v[1], a)), b0, b1);
  float pa = axis_of(s.v[0], a), qa = axis_of(s.v[1], a), ra = axis_of(s.v[2], a);
  int4 on_axis = (int4)(a == 0 ? -1 : 0, a == 1 ? -1 : 0, a == 2 ? -1 : 0, 0);
  float4 cut_lo = s.v[0], cut_hi = s.v[0];  /* what bounds the bin on its left: A, then each plane's cut */
  for (uint k = b0; k <= b1; ++k) {
    float4 plo = cut_lo, phi = cut_hi;
    if (k < b1) {
      float x = g.lo + g.width * (float)(k + 1);
      x = x < pa ? pa : x > ra ? ra : x;
      float4 p = s.v[0] + (x - pa) * s.ac;
      float4 q = x < qa ? s.v[0] + (x - pa) * s.ab : s.v[1] + (x - qa) * s.bc;
      cut_lo = select(min4(p, q), (float4)(x), on_axis);
      cut_hi = select(max4(p, q), (float4)(x), on_axis);
    } else {
      cut_lo = cut_hi = s.v[2];
    }
    grow_box(&plo, &phi, cut_lo, cut_hi);
    if (k == kb) grow_box(&plo, &phi, s.v[1], s.v[1]);
    plo = max4(plo, box_lo);
    phi = min4(phi, box_hi);
    if (nonempty(plo, phi)) grow_box(&b->lo[k], &b->hi[k], plo, phi);
  }
}

/* A box grown along axis a to reach coordinate x (a child holding a part of a straddling reference
 * touches the plane); an empty box stays empty (its area bound is 0). */
inline void reach(float4* lo, float4* hi, uint a, float x) {
  if (!(lo->x <= hi->x)) return;
  if (a == 0) { lo->x = fmin(lo->x, x); hi->x = fmax(hi->x, x); }
  if (a == 1) { lo->y = fmin(lo->y, x); hi->y = fmax(hi->y, x); }
  if (a == 2) { lo->z = fmin(lo->z, x); hi->z = fmax(hi->z, x); }
}

/* The cheapest plane of a segment's bins on axis a as a spatial key (ULONG_MAX: none splits it); BOUND:
 * the key of the lowest bound. */
inline ulong sweep_bins(const Bins* b, uint mode, uint a, Grid g) {
  float4 right_lo[BINS], right_hi[BINS];  /* the union of bins k.. (BOUND: of references starting there) */
  uint right_count[BINS];
  float4 blo, bhi;
  empty_box(&blo, &bhi);
  uint count = 0, total = 0;
  for (uint k = b->first; k <= b->last; ++k) total += b->entries[k];
  for (uint k = b->last; k > b->first; --k) {
    if (mode == BOUND)
      grow_box(&blo, &bhi, b->lo2[k], b->hi2[k]);
    else
      grow_box(&blo, &bhi, b->lo[k], b->hi[k]);
    count += b->exits[k];
    right_lo[k] = blo;
    right_hi[k] = bhi;
    right_count[k] = count;
  }
  ulong best = ULONG_MAX;
  empty_box(&blo, &bhi);
  count = 0;
  for (uint k = b->first + 1; k <= b->last; ++k) {
    grow_box(&blo, &bhi, b->lo[k - 1], b->hi[k - 1]);
    count += b->entries[k - 1];
    if (count == 0 || right_count[k] == 0) continue;
    float4 llo = blo, lhi = bhi, rlo = right_lo[k], rhi = right_hi[k];
    if (mode == BOUND && count + right_count[k] > total) {  /* straddlers: both children reach the plane */
      float plane = bin_plane(g, k);
      reach(&llo, &lhi, a, plane);
      reach(&rlo, &rhi, a, plane);
    }
    float cost = box_area(llo, lhi) * (float)count + box_area(rlo, rhi) * (float)right_count[k];
    best = min(best, spatial_key(cost, a, k));
  }
  return best;
}

/* The least cost a clipped split on an axis can have, from the axis's bound (a margin for the clipped
 * parts' rounding). */
inline float bound_floor(ulong bound) { return split_cost(bound) * 0.9999f; }
/* What a segment's sweep on axis a gives: BOUND marks the axis for CLIPPED binning (bit a of axes) when
 * its bound's floor is below the object split's cost times SPATIAL_BIAS, as spatial_wins decides, and
 * counts the axes it skips; CLIPPED takes the cheapest split. */
inline bool bound_may_win(ulong bound, ulong object) {
  return bound != ULONG_MAX && bound_floor(bound) < split_cost(object) * SPATIAL_BIAS;
}
inline void sweep_result(uint mode, ulong key, uint s, uint a, __global const ulong* best, __global uint* axes,
                         __global uint* skipped, __global ulong* spatial_best) {
  if (mode == BOUND) {
    if (bound_may_win(key, best[s]))
      atomic_or(&axes[s], 1u << a);
    else
      atomic_inc(skipped);
  } else if (key != ULONG_MAX) {
    atom_min(&spatial_best[s], key);
  }
}
/* The binning of segment s on axis a in this mode: candidates, and in CLIPPED the axes BOUND kept. */
inline bool binned(uint mode, uchar kind, __global const uint* axes, uint s, uint a, float extent) {
  return kind == CANDIDATE && extent > 0.0f && (mode == BOUND || (axes[s] >> a & 1u));
}

/* The bins of chunk-spanning segments, as atomic keys: boxes 2 (slot + k) (+1: BOUND's second boxes),
 * counts 2 (slot + k) (+1: exits). */
inline void merge_bins(const Bins* b, uint slot, __global uint* slot_lo, __global uint* slot_hi,
                       __global uint* slot_counts) {
  for (uint k = b->first; k <= b->last; ++k) {
    merge_box(slot_lo, slot_hi, 2 * (slot + k), b->lo[k], b->hi[k]);
    merge_box(slot_lo, slot_hi, 2 * (slot + k) + 1, b->lo2[k], b->hi2[k]);
    if (b->entries[k]) atomic_add(&slot_counts[2 * (slot + k)], b->entries[k]);
    if (b->exits[k]) atomic_add(&slot_counts[2 * (slot + k) + 1], b->exits[k]);
  }
}

/* Per chunk and axis, over the references in order 0: a segment inside the chunk is binned and swept
 * here; the part of a longer one is merged into the slot of the chunk where it starts (only one segment
 * starting in a chunk can run past its end). */
__kernel void bin_chunks(uint mode, uint n, uint chunk, __global const uint2* seg, __global const uchar* kind,
                         __global const uint* tri, __global const float4* olo, __global const float4* ohi,
                         __global const float4* corners, __global const float4* node_lo,
                         __global const float4* node_hi, __global const ulong* best,
                         __global uint* axes, __global uint* slot_lo, __global uint* slot_hi,
                         __global uint* slot_counts, __global uint* skipped, __global ulong* spatial_best) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  Bins b;
  clear_bins(&b, 0, BINS - 1);
  for (uint i = begin; i < end;) {
    uint2 s = seg[i];
    uint stop = min(end, s.y);
    Grid g = segment_grid(node_lo, node_hi, s, a);
    if (!binned(mode, kind[s.x], axes, s.x, a, g.hi - g.lo)) {
      i = stop;
      continue;
    }
    for (; i < stop; ++i) {
#if defined(BVHKIT_PREFETCH_BUILTIN)
      /* the corners of the reference 8 ahead: their first read missed the cache in about 15 % of
       * bin_reference's samples; prefetched, crytek_sponza builds 7 % faster (medians of 5 rounds) */
      if (mode == CLIPPED && i + 8 < stop) __builtin_prefetch(corners + 3 * tri[i + 8]);
#endif
      bin_reference(&b, mode, corners, tri[i], a, olo[i], ohi[i], g);
    }
    if (s.x >= begin && s.y <= end)
      sweep_result(mode, sweep_bins(&b, mode, a, g), s.x, a, best, axes, skipped, spatial_best);
    else
      merge_bins(&b, (s.x / chunk * 3 + a) * BINS, slot_lo, slot_hi, slot_counts);
    clear_bins(&b, b.first, b.last);
  }
}

/* Per chunk and axis: sweeps the merged bins of the segment that starts in the chunk and runs past it. */
__kernel void sweep_slots(uint mode, uint n, uint chunk, __global const uint2* seg, __global const uchar* kind,
                          __global const float4* node_lo, __global const float4* node_hi,
                          __global const ulong* best, __global uint* axes, __global const uint* slot_lo,
                          __global const uint* slot_hi, __global const uint* slot_counts, __global uint* skipped,
                          __global ulong* spatial_best) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint2 s = seg[end - 1];
  Grid g = segment_grid(node_lo, node_hi, s, a);
  if (s.x < begin || s.y <= end || !binned(mode, kind[s.x], axes, s.x, a, g.hi - g.lo)) return;
  Bins b;
  uint slot = (c * 3 + a) * BINS;
  b.first = BINS;
  b.last = 0;
  for (uint k = 0; k < BINS; ++k) {
    b.lo[k] = read_key_box(slot_lo, 2 * (slot + k));
    b.hi[k] = read_key_box(slot_hi, 2 * (slot + k));
    b.lo2[k] = read_key_box(slot_lo, 2 * (slot + k) + 1);
    b.hi2[k] = read_key_box(slot_hi, 2 * (slot + k) + 1);
    b.entries[k] = slot_counts[2 * (slot + k)];
    b.exits[k] = slot_counts[2 * (slot + k) + 1];
    if (b.entries[k] || b.exits[k]) {
      b.first = min(b.first, k);
      b.last = k;
    }
  }
  sweep_result(mode, sweep_bins(&b, mode, a, g), s.x, a, best, axes, skipped,
               spatial_best);
}

/* A spatial split (its key; ULONG_MAX: none) is taken when it costs less than SPATIAL_BIAS times the
 * object split (SbvhOptions::spatial_bias: the greedy cost misses what tighter children gain below). */
inline bool spatial_wins(ulong spatial, ulong object) {
  return spatial != ULONG_MAX && split_cost(spatial) < split_cost(object) * SPATIAL_BIAS;
}
/* The plane a spatial split's key names, in the grid of a node of `size` references with box (lo, hi). */
inline float split_plane(ulong key, float4 lo, float4 hi, uint size) {
  uint a = spatial_axis(key);
  return bin_plane(bin_grid(axis_of(lo, a), axis_of(hi, a), size), (uint)key & 0xffffu);
}

/* Per segment start: a candidate takes the spatial split when spatial_wins says so. */
__kernel void choose(uint n, __global const uint2* seg, __global const ulong* best,
                     __global const ulong* spatial_best, __global const float4* node_lo,
                     __global const float4* node_hi, __global uchar* kind, __global float* plane) {
  uint i = get_global_id(0);
  if (i >= n || seg[i].x != i || kind[i] != CANDIDATE) return;
  ulong key = spatial_best[i];
  if (!spatial_wins(key, best[i])) {
    kind[i] = OBJECT;
    return;
  }
  kind[i] = SPATIAL;
  plane[i] = split_plane(key, node_lo[i], node_hi[i], seg[i].y - seg[i].x);
}

/* ---- the spatial split's references ---- */

/* From position *i on, below end: the next run of positions of a segment the level treats as `wanted`
 * (its segment *s, the run's end *stop); false when none is left. */
inline bool next_run(__global const uint2* seg, __global const uchar* kind, uint wanted, uint end, uint* i, uint2* s,
                     uint* stop) {
  for (; *i < end; *i = *stop) {
    *s = seg[*i];
    *stop = min(end, s->y);
    if (kind[s->x] == wanted) return true;
  }
  return false;
}

/* Reference classes of a spatial split: wholly left, wholly right, or straddling with a left part
 * (STRADDLE | 1), a right part (| 2) or both. */
#define LEFT 1u
#define RIGHT 2u
#define STRADDLE 4u

/* A spatial split's side boxes so far: the references with a part on each side, and their union. */
typedef struct Sides {
  float4 llo, lhi, rlo, rhi;
  uint nl, nr;
} Sides;
inline void empty_sides(Sides* d) {
  empty_box(&d->llo, &d->lhi);
  empty_box(&d->rlo, &d->rhi);
  d->nl = d->nr = 0;
}

/* Reference i (triangle t, box lo..hi) at the plane p on axis a: its class (LEFT, RIGHT, or STRADDLE with
 * the sides it has a part on), a straddler's parts clipped into parts 2i, 2i+1, the sides grown. */
inline uint spatial_class(__global const float4* corners, uint t, uint a, float p, float4 lo, float4 hi, uint i,
                          __global float4* part_lo, __global float4* part_hi, Sides* d) {
  uint k;
  if (axis_of(hi, a) <= p) {
    k = LEFT;
    grow_box(&d->llo, &d->lhi, lo, hi);
  } else if (axis_of(lo, a) >= p) {
    k = RIGHT;
    grow_box(&d->rlo, &d->rhi, lo, hi);
  } else {
    float4 plo, phi;
    k = STRADDLE;
    if (clip_part(corners, t, a, -INFINITY, p, lo, hi, &plo, &phi)) {
      k |= LEFT;
      part_lo[2 * i] = plo;
      part_hi[2 * i] = phi;
      grow_box(&d->llo, &d->lhi, plo, phi);
    }
    if (clip_part(corners, t, a, p, INFINITY, lo, hi, &plo, &phi)) {
      k |= RIGHT;
      part_lo[2 * i + 1] = plo;
      part_hi[2 * i + 1] = phi;
      grow_box(&d->rlo, &d->rhi, plo, phi);
    }
  }
  d->nl += (k & LEFT) != 0;
  d->nr += (k & RIGHT) != 0;
  return k;
}

/* The side of a reference of class k with box lo..hi, against the split's sides d (bit 0 left, bit 1 right,
 * both: split in two): a straddler kept whole on one side where that costs less than splitting it. */
inline uint spatial_side(uint k, float4 lo, float4 hi, const Sides* d) {
  if (!(k & STRADDLE)) return k & 3u;
  float nl = (float)d->nl, nr = (float)d->nr;
  float left_area = box_area(d->llo, d->lhi), right_area = box_area(d->rlo, d->rhi);
  float split = left_area * nl + right_area * nr;
  bool has_l = (k & LEFT) != 0, has_r = (k & RIGHT) != 0;
  float only_left = box_area(fmin(d->llo, lo), fmax(d->lhi, hi)) * nl + right_area * (nr - 1.0f);
  float only_right = left_area * (nl - 1.0f) + box_area(fmin(d->rlo, lo), fmax(d->rhi, hi)) * nr;
  if (!has_r || (has_l && only_left < split && only_left <= only_right)) return LEFT;
  if (!has_l || only_right < split) return RIGHT;
  return LEFT | RIGHT;
}

/* Per chunk: every reference of a spatial split classified, a straddler's parts clipped (parts 2i, 2i+1
 * of reference i), and the split's boxes (2s, 2s+1) and counts of references with a part on each side. */
__kernel void spatial_parts(uint n, uint chunk, __global const uint2* seg, __global const uchar* kind,
                            __global const ulong* spatial_best, __global const float* plane,
                            __global const uint* tri, __global const float4* olo, __global const float4* ohi,
                            __global const float4* corners, __global uchar* cls,
                            __global float4* part_lo, __global float4* part_hi, __global uint* side_lo,
                            __global uint* side_hi, __global uint* side_counts) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  uint2 s;
  uint stop;
  for (uint i = begin; next_run(seg, kind, SPATIAL, end, &i, &s, &stop);) {
    uint a = spatial_axis(spatial_best[s.x]);
    float p = plane[s.x];
    Sides d;
    empty_sides(&d);
    for (; i < stop; ++i) cls[i] = (uchar)spatial_class(corners, tri[i], a, p, olo[i], ohi[i], i, part_lo, part_hi, &d);
    merge_box(side_lo, side_hi, 2 * s.x, d.llo, d.lhi);
    merge_box(side_lo, side_hi, 2 * s.x + 1, d.rlo, d.rhi);
    atomic_add(&side_counts[2 * s.x], d.nl);
    atomic_add(&side_counts[2 * s.x + 1], d.nr);
  }
}

/* Per chunk: each spatial split's references to their sides (bit 0 left, bit 1 right, both: split in two),
 * a straddler kept whole on one side where that costs less than splitting it ("unsplitting", each
 * decided against the split's boxes and counts), and how many go to each side (counts 2s, 2s+1). */
__kernel void spatial_sides(uint n, uint chunk, __global const uint2* seg, __global const uchar* kind,
                            __global const uchar* cls, __global const float4* olo, __global const float4* ohi,
                            __global const uint* side_lo, __global const uint* side_hi,
                            __global const uint* side_counts, __global uchar* side, __global uint* counts) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  uint2 s;
  uint stop;
  for (uint i = begin; next_run(seg, kind, SPATIAL, end, &i, &s, &stop);) {
    Sides d = {read_key_box(side_lo, 2 * s.x), read_key_box(side_hi, 2 * s.x), read_key_box(side_lo, 2 * s.x + 1),
               read_key_box(side_hi, 2 * s.x + 1), side_counts[2 * s.x], side_counts[2 * s.x + 1]};
    uint to_left = 0, to_right = 0;
    for (; i < stop; ++i) {
      uint k = spatial_side(cls[i], olo[i], ohi[i], &d);
      side[i] = (uchar)k;
      to_left += k & 1u;
      to_right += k >> 1;
    }
    atomic_add(&counts[2 * s.x], to_left);
    atomic_add(&counts[2 * s.x + 1], to_right);
  }
}

/* A spatial split into sides of l and r references of a node of `size` keeps both sides and its budget. */
inline bool spatial_fits(uint l, uint r, uint size, uint budget) { return l > 0 && r > 0 && l + r - size <= budget; }

/* Per position: at a segment start, a spatial split that would leave a side empty or add more references
 * than its budget falls back to the object split; the children's sizes (counts 2s, 2s+1), and the scan's
 * input (the children's references for the next level << 32 | those finished). */
__kernel void finalize(uint n, __global const uint2* seg, __global const ulong* best, __global const uint* budget,
                       __global uchar* kind, __global uint* counts, __global ulong* scan_in) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  ulong value = 0;
  if (s.x == i) {
    if (kind[i] == SPATIAL) {
      uint l = counts[2 * i], r = counts[2 * i + 1];
      if (!spatial_fits(l, r, s.y - s.x, budget[i])) kind[i] = OBJECT;
    }
    if (kind[i] == OBJECT) {
      uint m = split_of(best[i], s.x, s.y);
      counts[2 * i] = m - s.x;
      counts[2 * i + 1] = s.y - m;
    }
    uint l = counts[2 * i], r = counts[2 * i + 1], next = next_share(l) + next_share(r);
    value = (ulong)next << 32 | (l + r - next);
  }
  scan_in[i] = value;
}

/* Per position: the sides of an object split's references, from the chosen axis's order. */
__kernel void object_sides(uint n, __global const uint2* seg, __global const ulong* best,
                           __global const uchar* kind, __global const uint* ids, __global uchar* side) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (kind[s.x] != OBJECT) return;
  uint a = split_axis(best[s.x]);
  side[a == 0 ? i : ids[a * n + i]] = i < split_of(best[s.x], s.x, s.y) ? LEFT : RIGHT;
}

/* ---- the duplicating partition ---- */

/* Pass 1, per chunk and axis: the left and right references of the chunk's last segment part. */
__kernel void count_sides(uint n, uint chunk, __global const uint2* seg, __global const uint* ids,
                          __global const uchar* side, __global uint2* carry) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint2 count = (uint2)(0);
  for (uint i = begin; i < end; ++i) {
    if (is_start(seg, i)) count = (uint2)(0);
    uint d = side[a == 0 ? i : ids[a * n + i]];
    count += (uint2)(d & 1u, d >> 1);
  }
  carry[3 * c + a] = count;
}

/* Pass 2, one work-item: the left and right references before each chunk within its segment. */
__kernel void count_carries(uint n, uint chunk, uint chunks, __global const uint2* seg, __global const uint2* carry,
                            __global uint2* carry_in) {
  if (get_global_id(0) != 0) return;
  for (uint a = 0; a < 3; ++a) {
    uint2 count = (uint2)(0);
    for (uint c = 0; c < chunks && c * chunk < n; ++c) {
      uint begin = c * chunk, end = min(n, begin + chunk);
      if (is_start(seg, begin)) count = (uint2)(0);
      carry_in[3 * c + a] = count;
      count = seg[end - 1].x > begin ? carry[3 * c + a] : count + carry[3 * c + a];
    }
  }
}

/* Where the children of a level's segment go: the first place of child k (0 left, 1 right) of sizes l and r
 * in the next level (large) or in the finished store (small), from the scan of (next, finished). */
inline uint child_place(ulong placed, uint done_base, uint l, uint r, uint k) {
  uint size = k == 0 ? l : r;
  if (size > SMALL) return (uint)(placed >> 32) + (k == 0 ? 0u : next_share(l));
  return done_base + (uint)placed + (k == 0 ? 0u : l - next_share(l));
}

/* Pass 3, per chunk and axis (order 0 first, launched alone: the other orders look up where its
 * references went): every reference to its new place(s): a large child's into the next level, a small
 * child's into the finished store (its triangle in every order, its box in order 0, which is all that
 * finish_small reads); a split puts the left ones first, both in their order; a reference split in two
 * takes its clipped parts. Order 0 also writes the segments and where each reference went in the next
 * level (to_left, to_right) for the ids of the other orders. */
__kernel void scatter(uint first_axis, uint axes, uint n, uint chunk, __global const uint2* seg,
                      __global const ulong* placed, __global const uint* counts,
                      __global const uint2* carry_in, __global const uchar* side, __global const uint* tri,
                      __global const float4* olo, __global const float4* ohi, __global const uint* ids,
                      __global const float4* part_lo, __global const float4* part_hi, uint out_n,
                      __global uint* to_left, __global uint* to_right, __global uint2* out_seg,
                      __global uint* out_tri, __global float4* out_lo, __global float4* out_hi, __global uint* out_ids,
                      uint done_base, __global uint2* done_seg, __global uint* done_tri,
                      __global float4* done_lo, __global float4* done_hi) {
  uint c = get_global_id(0) / axes, a = first_axis + get_global_id(0) % axes;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint2 before = carry_in[3 * c + a], s = (uint2)(BVHKIT_INVALID), size, first;
  for (uint i = begin; i < end; ++i) {
    if (s.x == BVHKIT_INVALID || i == s.y) {  /* a new segment: its children's sizes and places */
      s = seg[i];
      if (s.x == i) before = (uint2)(0);
      size = (uint2)(counts[2 * s.x], counts[2 * s.x + 1]);
      first = (uint2)(child_place(placed[s.x], done_base, size.x, size.y, 0),
                      child_place(placed[s.x], done_base, size.x, size.y, 1));
    }
    uint id = a == 0 ? i : ids[a * n + i];
    uint t = tri[a * n + i];
    float4 lo = olo[a * n + i], hi = ohi[a * n + i];
    uint d = side[id];
    for (uint k = 0; k < 2; ++k) {
      if (!(d & (1u << k))) continue;
      uint child_first = k == 0 ? first.x : first.y, child_size = k == 0 ? size.x : size.y;
      uint at = child_first + (k == 0 ? before.x : before.y);
      uint2 child = (uint2)(child_first, child_first + child_size);
      float4 plo = d == 3u ? part_lo[2 * id + k] : lo, phi = d == 3u ? part_hi[2 * id + k] : hi;
      if (child_size > SMALL) {
        out_tri[a * out_n + at] = t;
        out_lo[a * out_n + at] = plo;
        out_hi[a * out_n + at] = phi;
        if (a == 0) {
          (k == 0 ? to_left : to_right)[id] = at;
          out_seg[at] = child;
        } else {
          out_ids[a * out_n + at] = (k == 0 ? to_left : to_right)[id];
        }
      } else {
        done_tri[3 * at + a] = t;
        if (a == 0) {
          done_lo[at] = plo;
          done_hi[at] = phi;
          done_seg[at] = child;
        }
      }
    }
    before += (uint2)(d & 1u, d >> 1);
  }
}

/* The left child's share of what is left of a split node's budget, in proportion to the children's sizes
 * l and r (the right child takes the rest). */
inline uint left_budget_of(uint left_over, uint l, uint r) { return (uint)((ulong)left_over * l / (l + r)); }

/* Per segment start: the level's node (ids from first_node on, in the order the work-items come: the
 * final numbering does not depend on them) records its parent; its large children's starts record it and
 * their budgets (what is left of the node's, in proportion to their sizes), its small children's starts
 * in the finished store record it. counters[0] counts the large children, counters[1] the nodes. */
__kernel void link_level(uint n, uint first_node, __global const uint2* seg, __global const uchar* kind,
                         __global const ulong* placed, __global const uint* counts, __global const uint2* up,
                         __global const uint* budget, __global uint2* node_up, __global uint2* out_up,
                         __global uint* out_budget, uint done_base, __global uint2* done_up,
                         __global uint* counters, __global uint* spatial_splits) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (s.x != i) return;
  uint node = first_node + atomic_inc(&counters[1]);
  node_up[node] = up[i];
  uint l = counts[2 * i], r = counts[2 * i + 1];
  uint added = l + r - (s.y - s.x), left_over = budget[i] - added;
  uint left_budget = left_budget_of(left_over, l, r);
  for (uint k = 0; k < 2; ++k) {
    uint at = child_place(placed[i], done_base, l, r, k);
    if ((k == 0 ? l : r) > SMALL) {
      out_up[at] = (uint2)(node, k);
      out_budget[at] = k == 0 ? left_budget : left_over - left_budget;
      atomic_inc(&counters[0]);
    } else {
      done_up[at] = (uint2)(node, k);
    }
  }
  if (kind[i] == SPATIAL) atomic_inc(spatial_splits);
}

/* ---- the first level and the final numbering ---- */

/* Level 0: one segment of all n references below no node, the whole budget; the ids of orders 1 and 2
 * (position in order 0). */
__kernel void init_level(uint n, uint budget_total, __global const uint* tri, __global uint* position0,
                         __global uint2* seg, __global uint2* up, __global uint* budget) {
  uint i = get_global_id(0);
  if (i >= n) return;
  seg[i] = (uint2)(0, n);
  position0[tri[i]] = i;
  if (i == 0) {
    up[0] = (uint2)(BVHKIT_INVALID, 0);
    budget[0] = budget_total;
  }
}
__kernel void init_ids(uint n, __global const uint* tri, __global const uint* position0, __global uint* ids) {
  uint i = get_global_id(0);
  if (i >= 2 * n) return;
  ids[n + i] = position0[tri[n + i]];
}

/* A first level too small to split (n <= SMALL) into the finished store, one segment below no node. */
__kernel void retire_level(uint n, __global const uint* tri, __global const float4* lo, __global const float4* hi,
                           __global uint2* done_seg, __global uint2* done_up, __global uint* done_tri,
                           __global float4* done_lo, __global float4* done_hi) {
  uint i = get_global_id(0);
  if (i >= n) return;
  for (uint a = 0; a < 3; ++a) done_tri[3 * i + a] = tri[a * n + i];
  done_lo[i] = lo[i];
  done_hi[i] = hi[i];
  done_seg[i] = (uint2)(0, n);
  if (i == 0) done_up[0] = (uint2)(BVHKIT_INVALID, 0);
}

/* Per finished segment: its size added to the left-subtree size of every ancestor it lies left of. */
__kernel void left_sizes(uint count, __global const uint2* done_seg, __global const uint2* done_up,
                         __global const uint2* node_up, __global uint* left_size) {
  uint d = get_global_id(0);
  if (d >= count) return;
  uint2 s = done_seg[d];
  if (s.x != d) return;
  for (uint2 u = done_up[d]; u.x != BVHKIT_INVALID; u = node_up[u.x])
    if (u.y == 0) atomic_add(&left_size[u.x], s.y - s.x);
}

/* The first final position of the subtree below parent link u: every subtree left of it on the way up
 * comes first. */
inline uint subtree_start(__global const uint2* node_up, __global const uint* left_size, uint2 u) {
  uint start = 0;
  for (; u.x != BVHKIT_INVALID; u = node_up[u.x])
    if (u.y == 1) start += left_size[u.x];
  return start;
}

/* Per level node: its final id, m-1 for m the first final position of its right child. */
__kernel void final_ids(uint count, __global const uint2* node_up, __global const uint* left_size,
                        __global uint* final_id) {
  uint x = get_global_id(0);
  if (x >= count) return;
  final_id[x] = subtree_start(node_up, left_size, node_up[x]) + left_size[x] - 1;
}
inline uint final_node(__global const uint* final_id, uint node) {
  return node == BVHKIT_INVALID ? BVHKIT_INVALID : final_id[node];
}

/* Per finished segment: its references at their final positions (the triangle in every order, the box) and
 * its segment at each; below its parent (final id) a single reference as leaf refs-1+p, a larger segment's
 * parent link at its start for sah.cl's finish_small. */
__kernel void place_finished(uint count, __global const uint2* done_seg,
                             __global const uint2* done_up, __global const uint* done_tri,
                             __global const float4* done_lo, __global const float4* done_hi,
                             __global const uint2* node_up, __global const uint* left_size,
                             __global const uint* final_id, uint refs, __global uint2* seg, __global uint2* up,
                             __global uint* tri, __global float4* lo, __global float4* hi, __global BvhNode* nodes,
                             __global uint* parents, __global uint* root) {
  uint d = get_global_id(0);
  if (d >= count) return;
  uint2 s = done_seg[d];
  if (s.x != d) return;
  uint2 u = done_up[d];
  uint start = subtree_start(node_up, left_size, u), size = s.y - s.x;
  for (uint j = 0; j < size; ++j) {
    uint p = start + j;
    for (uint a = 0; a < 3; ++a) tri[a * refs + p] = done_tri[3 * (d + j) + a];
    lo[p] = done_lo[d + j];
    hi[p] = done_hi[d + j];
    seg[p] = (uint2)(start, start + size);
  }
  u.x = final_node(final_id, u.x);
  if (size == 1)
    attach(nodes, parents, root, u.x, u.y, refs - 1 + start);
  else
    up[start] = u;
}

/* The levels' nodes below their parents, in final ids. */
__kernel void link_nodes(uint count, __global const uint2* node_up, __global const uint* final_id,
                         __global BvhNode* nodes, __global uint* parents, __global uint* root) {
  uint x = get_global_id(0);
  if (x >= count) return;
  uint2 u = node_up[x];
  attach(nodes, parents, root, final_node(final_id, u.x), u.y, final_id[x]);
}

/* ---- the lower levels: one subtree per work-item ----
 *
 * A level's segments of at most `subtree` references leave the levels: build_subtrees builds the whole
 * subtree of each in one work-item, with the levels' own decisions in the levels' arithmetic (the same
 * sweep keys, bins, candidates, clipped parts, sides, budgets and stable partition), so the tree is the
 * same; but its working set stays in cache from one of its levels to the next, and no launch, scan or
 * atomic merge is paid per level. Each segment gets a scratch region of size + budget positions (all
 * that its subtree can hold: a split adds at most the budget it spends, and the children's regions
 * split the parent's exactly), in two copies: a node's references are in one copy and its children are
 * partitioned into the other. A copy holds order 0's triangles and boxes, and orders 1 and 2 as the
 * positions of their references in order 0 (ids). */

/* Per position: whether it stays in the levels (<< 32), and at a subtree segment's start its region. */
__kernel void subtree_flags(uint n, uint subtree, __global const uint2* seg, __global const uint* budget,
                            __global ulong* scan_in) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  ulong value = 1ul << 32;
  if (s.y - s.x <= subtree) value = s.x == i ? (ulong)(s.y - s.x + budget[i]) : 0ul;
  scan_in[i] = value;
}

/* The segments that stay in the levels, moved together in every order: position i to the count of kept
 * positions before it (a segment has the same range in every order, so the one map serves the ids too). */
__kernel void compact_level(uint n, uint subtree, uint out_n, __global const ulong* placed,
                            __global const uint2* seg, __global const uint* tri, __global const float4* lo,
                            __global const float4* hi, __global const uint* ids, __global const uint2* up,
                            __global const uint* budget, __global uint2* out_seg, __global uint* out_tri,
                            __global float4* out_lo, __global float4* out_hi, __global uint* out_ids,
                            __global uint2* out_up, __global uint* out_budget) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (s.y - s.x <= subtree) return;
  uint at = (uint)(placed[i] >> 32), start = (uint)(placed[s.x] >> 32);
  out_seg[at] = (uint2)(start, start + s.y - s.x);
  if (s.x == i) {
    out_up[at] = up[i];
    out_budget[at] = budget[i];
  }
  for (uint a = 0; a < 3; ++a) {
    out_tri[a * out_n + at] = tri[a * n + i];
    out_lo[a * out_n + at] = lo[a * n + i];
    out_hi[a * out_n + at] = hi[a * n + i];
    if (a > 0) out_ids[a * out_n + at] = (uint)(placed[ids[a * n + i]] >> 32);
  }
}

/* A subtree's node waiting for its turn: references [x, x + size) of scratch copy `copy`, room for its
 * budget after them, its parent link, its depth. */
typedef struct Pending {
  uint x, size, budget, copy, depth;
  uint2 up;
} Pending;

/* The scratch of build_subtrees: `room` positions per copy. */
typedef struct Scratch {
  uint room;
  __global uint* tri;     /* copy c's order-0 triangles: c room + p */
  __global float4* lo;    /* and boxes */
  __global float4* hi;
  __global uint* ids;     /* copy c's order a (1, 2): (2c + a - 1) room + p, positions in order 0 */
  __global float* area;   /* per position of the node: the forward sweep's areas */
  __global uchar* cls;    /* per order-0 position: the spatial split's class, then the side */
  __global uchar* side;
  __global float4* part_lo;  /* per order-0 position p: the clipped parts 2p (left), 2p + 1 (right) */
  __global float4* part_hi;
  __global uint* to_left;    /* per order-0 position: where it went in the children (large ones) */
  __global uint* to_right;
} Scratch;

/* Order a's reference at position p of copy c, as its order-0 position. */
inline uint order0(const Scratch* m, uint c, uint a, uint p) { return a == 0 ? p : m->ids[(2 * c + a - 1) * m->room + p]; }

/* The cheapest object split of node n (sweep_costs' keys, positions relative to the node). */
inline ulong subtree_object_split(const Scratch* m, const Pending* n) {
  uint c = n->copy, base = c * m->room;
  ulong best = ULONG_MAX;
  for (uint a = 0; a < 3; ++a) {
    float4 lo, hi;
    empty_box(&lo, &hi);
    for (uint j = 0; j < n->size; ++j) {
      uint p = order0(m, c, a, n->x + j);
      grow_box(&lo, &hi, m->lo[base + p], m->hi[base + p]);
      m->area[n->x + j] = box_area(lo, hi);
    }
    empty_box(&lo, &hi);
    for (uint j = n->size; j-- > 0;) {
      uint p = order0(m, c, a, n->x + j);
      if (j + 1 < n->size) best = min(best, split_key(m->area[n->x + j], box_area(lo, hi), 0, n->size, j, a));
      grow_box(&lo, &hi, m->lo[base + p], m->hi[base + p]);
    }
  }
  return best;
}

/* The best spatial split of a candidate node with box (nlo, nhi) (bin_chunks and sweep_bins: the bound on
 * every axis, then the clipped binning where the bound does not rule the axis out); ULONG_MAX: none. */
inline ulong subtree_spatial_split(const Scratch* m, const Pending* n, __global const float4* corners, ulong best,
                                   float4 nlo, float4 nhi, Bins* b, __global uint* skipped) {
  uint base = n->copy * m->room;
  Grid g[3];
  ulong bound[3];
  for (uint a = 0; a < 3; ++a) { /* every axis's bound first */
    g[a] = bin_grid(axis_of(nlo, a), axis_of(nhi, a), n->size);
    bound[a] = ULONG_MAX;
    if (!(g[a].hi - g[a].lo > 0.0f)) continue;
    for (uint p = n->x; p < n->x + n->size; ++p)
      bin_reference(b, BOUND, corners, m->tri[base + p], a, m->lo[base + p], m->hi[base + p], g[a]);
    ulong key = sweep_bins(b, BOUND, a, g[a]);
    clear_bins(b, b->first, b->last);
    if (bound_may_win(key, best))
      bound[a] = key;
    else
      atomic_inc(skipped);
  }
  /* then the clipped binning, the axis of the lowest bound first: an axis whose bound is above the best
   * spatial split found so far cannot hold the best one (the same choice; not counted in `skipped`, which
   * the levels count alike) */
  ulong spatial = ULONG_MAX;
  for (uint round = 0; round < 3; ++round) {
    uint a = bound[0] <= bound[1] && bound[0] <= bound[2] ? 0u : bound[1] <= bound[2] ? 1u : 2u;
    ulong key = bound[a];
    if (key == ULONG_MAX) break;
    bound[a] = ULONG_MAX;
    if (spatial != ULONG_MAX && bound_floor(key) > split_cost(spatial)) break;
    for (uint p = n->x; p < n->x + n->size; ++p) {
#if defined(BVHKIT_PREFETCH_BUILTIN)
      /* the corners of the reference 8 ahead, as in bin_chunks */
      if (p + 8 < n->x + n->size) __builtin_prefetch(corners + 3 * m->tri[base + p + 8]);
#endif
      bin_reference(b, CLIPPED, corners, m->tri[base + p], a, m->lo[base + p], m->hi[base + p], g[a]);
    }
    spatial = min(spatial, sweep_bins(b, CLIPPED, a, g[a]));
    clear_bins(b, b->first, b->last);
  }
  return spatial;
}

/* A spatial split of node n at plane p on axis a: spatial_parts and spatial_sides on its references; the
 * sides' sizes in *l, *r. */
inline void subtree_spatial_sides(const Scratch* m, const Pending* n, __global const float4* corners, uint a,
                                  float p, uint* l, uint* r) {
  uint base = n->copy * m->room;
  Sides d;
  empty_sides(&d);
  for (uint i = n->x; i < n->x + n->size; ++i)
    m->cls[i] = (uchar)spatial_class(corners, m->tri[base + i], a, p, m->lo[base + i], m->hi[base + i], i, m->part_lo,
                                     m->part_hi, &d);
  *l = *r = 0;
  for (uint i = n->x; i < n->x + n->size; ++i) {
    uint k = spatial_side(m->cls[i], m->lo[base + i], m->hi[base + i], &d);
    m->side[i] = (uchar)k;
    *l += k & 1u;
    *r += k >> 1;
  }
}

/* Per chunk: the subtree of every segment of at most `subtree` references that starts in the chunk, in
 * one work-item, depth first (the child with the smaller region first, so the pending nodes halve their
 * regions: a short stack). Its nodes get level ids from first_node on (counters[0]); its finished
 * segments go to the finished store from done_base on (counters[1]). */
#define SUBTREE_STACK 40
__kernel void build_subtrees(uint n, uint chunk, uint subtree, uint depth, uint max_depth, float alpha,
                             __global const float* root_area, __global const ulong* placed,
                             __global const uint2* seg, __global const uint* tri, __global const float4* lo,
                             __global const float4* hi, __global const uint* ids, __global const uint2* up,
                             __global const uint* budget, __global const float4* corners, uint room,
                             __global uint* s_tri, __global float4* s_lo, __global float4* s_hi,
                             __global uint* s_ids, __global float* s_area, __global uchar* s_cls,
                             __global uchar* s_side, __global float4* s_part_lo, __global float4* s_part_hi,
                             __global uint* s_to_left, __global uint* s_to_right, uint first_node,
                             __global uint2* node_up, uint done_base, __global uint2* done_seg,
                             __global uint2* done_up, __global uint* done_tri, __global float4* done_lo,
                             __global float4* done_hi, __global uint* counters, __global uint* spatial_splits,
                             __global uint* skipped) {
  Scratch m = {room, s_tri, s_lo, s_hi, s_ids, s_area, s_cls, s_side, s_part_lo, s_part_hi, s_to_left, s_to_right};
  uint begin = get_global_id(0) * chunk, end = min(n, begin + chunk);
  Bins b;
  clear_bins(&b, 0, BINS - 1);
  Pending stack[SUBTREE_STACK];
  float root = depth > 0 ? root_area[0] : 0.0f;  /* the root's own subtree: set at the root (classify's) */
  for (uint i = begin; i < end; ++i) {
    uint2 s = seg[i];
    if (s.x != i || s.y - s.x > subtree) continue;
    /* the segment into copy 0 of its region: order 0 as it is, orders 1 and 2 as region positions */
    uint x = (uint)placed[i], size = s.y - s.x;
    for (uint j = 0; j < size; ++j) {
      m.tri[x + j] = tri[i + j];
      m.lo[x + j] = lo[i + j];
      m.hi[x + j] = hi[i + j];
      m.ids[x + j] = x + ids[n + i + j] - i;
      m.ids[room + x + j] = x + ids[2 * n + i + j] - i;
    }
    Pending whole = {x, size, budget[i], 0u, depth, up[i]};
    uint top = 0;
    stack[top++] = whole;
    while (top > 0) {
      Pending nd = stack[--top];
      uint c = nd.copy, base = c * room, next = (1u - c) * room;
      ulong best = subtree_object_split(&m, &nd);
      uint ab = split_axis(best), mid = split_of(best, 0, nd.size);
      /* classify: a candidate for a spatial split? */
      uint kind = OBJECT, l = mid, r = nd.size - mid;
      if (nd.depth < max_depth && nd.budget >= 1) {
        float4 llo, lhi, rlo, rhi;
        empty_box(&llo, &lhi);
        empty_box(&rlo, &rhi);
        for (uint j = 0; j < nd.size; ++j) {
          uint p = order0(&m, c, ab, nd.x + j);
          if (j < mid) grow_box(&llo, &lhi, m.lo[base + p], m.hi[base + p]);
          else grow_box(&rlo, &rhi, m.lo[base + p], m.hi[base + p]);
        }
        float4 nlo = fmin(llo, rlo), nhi = fmax(lhi, rhi);
        if (nd.depth == 0) root = box_area(nlo, nhi);
        if (children_overlap(llo, lhi, rlo, rhi, alpha * root)) {
          ulong key = subtree_spatial_split(&m, &nd, corners, best, nlo, nhi, &b, skipped);
          if (spatial_wins(key, best)) {
            subtree_spatial_sides(&m, &nd, corners, spatial_axis(key), split_plane(key, nlo, nhi, nd.size), &l, &r);
            kind = spatial_fits(l, r, nd.size, nd.budget) ? SPATIAL : OBJECT;
          }
        }
      }
      if (kind == OBJECT) {
        l = mid;
        r = nd.size - mid;
        for (uint j = 0; j < nd.size; ++j) m.side[order0(&m, c, ab, nd.x + j)] = j < mid ? LEFT : RIGHT;
      } else {
        atomic_inc(spatial_splits);
      }
      /* the node, its children's places, budgets and regions (link_level's arithmetic) */
      uint node = first_node + atomic_inc(&counters[0]);
      node_up[node] = nd.up;
      uint left_over = nd.budget - (l + r - nd.size);
      uint left_budget = left_budget_of(left_over, l, r);
      uint2 size2 = (uint2)(l, r), first;
      uint finished = (l > SMALL ? 0u : l) + (r > SMALL ? 0u : r);
      uint done_at = finished ? done_base + atomic_add(&counters[1], finished) : 0u;
      first.x = l > SMALL ? nd.x : done_at;
      first.y = r > SMALL ? nd.x + l + left_budget : done_at + (l > SMALL ? 0u : l);
      if (l <= SMALL) done_up[first.x] = (uint2)(node, 0);
      if (r <= SMALL) done_up[first.y] = (uint2)(node, 1);
      /* the stable, duplicating partition of every order (scatter's) */
      for (uint a = 0; a < 3; ++a) {
        uint2 before = (uint2)(0);
        for (uint j = 0; j < nd.size; ++j) {
          uint p = order0(&m, c, a, nd.x + j), d = m.side[p], t = m.tri[base + p];
          for (uint k = 0; k < 2; ++k) {
            if (!(d & (1u << k))) continue;
            uint child_size = k == 0 ? size2.x : size2.y, child_first = k == 0 ? first.x : first.y;
            uint at = child_first + (k == 0 ? before.x : before.y);
            __global uint* to = k == 0 ? m.to_left : m.to_right;
            if (child_size > SMALL) {
              if (a == 0) {
                m.tri[next + at] = t;
                m.lo[next + at] = d == 3u ? m.part_lo[2 * p + k] : m.lo[base + p];
                m.hi[next + at] = d == 3u ? m.part_hi[2 * p + k] : m.hi[base + p];
                to[p] = at;
              } else {
                m.ids[(2 * (1u - c) + a - 1) * room + at] = to[p];
              }
            } else {
              done_tri[3 * at + a] = t;
              if (a == 0) {
                done_lo[at] = d == 3u ? m.part_lo[2 * p + k] : m.lo[base + p];
                done_hi[at] = d == 3u ? m.part_hi[2 * p + k] : m.hi[base + p];
                done_seg[at] = (uint2)(child_first, child_first + child_size);
              }
            }
          }
          before += (uint2)(d & 1u, d >> 1);
        }
      }
      /* the large children, the one with the smaller region on top */
      Pending left = {first.x, l, left_budget, 1u - c, nd.depth + 1, (uint2)(node, 0)};
      Pending right = {first.y, r, left_over - left_budget, 1u - c, nd.depth + 1, (uint2)(node, 1)};
      bool right_first = l + left.budget <= r + right.budget;
      if (right_first ? r > SMALL : l > SMALL) stack[top++] = right_first ? right : left;
      if (right_first ? l > SMALL : r > SMALL) stack[top++] = right_first ? left : right;
    }
  }
}
