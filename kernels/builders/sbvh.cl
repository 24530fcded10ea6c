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
 * boxes); one 64-bit scan of (added references, splits) numbers the new positions and nodes; a stable,
 * duplicating scatter of every order. References keep their parent's place in each order when they are
 * clipped (their centres move little), so no level sorts.
 *
 * Nodes made on the levels get level-order ids; once all segments are small, the final positions are
 * known and every interior node is renumbered as in sah.cl (the node splitting [s, e) before m is m-1,
 * leaf p is node R-1+p, R references), from the first position of its right child, which travels with
 * that segment's start ("tag"). Box unions shared by several work-items are kept as order-preserving
 * integer keys, merged with atomic_min/atomic_max (exact, so the build is deterministic). */
#pragma OPENCL EXTENSION cl_khr_int64_base_atomics : enable
#pragma OPENCL EXTENSION cl_khr_int64_extended_atomics : enable /* 64-bit atom_min/atom_max */
#include "bvhkit/types.h"
#include "shared/aabb.h"
#include "shared/clip.h"
#include "builders/attach.h"

#ifndef SMALL
#define SMALL 8
#endif
#include "builders/segments.h"
#ifndef BINS
#define BINS 128
#endif

/* What a level does with a segment. */
#define KEEP 0u       /* at most SMALL references: moves to its new place, finished at the end */
#define OBJECT 1u     /* object split */
#define SPATIAL 2u    /* spatial split */
#define CANDIDATE 3u  /* object split unless a spatial split is cheaper */

inline bool splits(uchar kind) { return kind == OBJECT || kind == SPATIAL; }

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

inline void triangle_vertices(__global const float* positions, __global const uint* indices, uint t, float v[9]) {
  for (uint i = 0; i < 3; ++i) {
    uint p = 3 * indices[3 * t + i];
    for (uint k = 0; k < 3; ++k) v[3 * i + k] = positions[p + k];
  }
}
inline void box_array(float4 lo, float4 hi, float l[3], float h[3]) {
  l[0] = lo.x; l[1] = lo.y; l[2] = lo.z;
  h[0] = hi.x; h[1] = hi.y; h[2] = hi.z;
}
/* The part of triangle t inside lo <= x[a] <= hi, within the reference's box; false when none is left. */
inline bool clip_part(__global const float* positions, __global const uint* indices, uint t, uint a, float lo,
                      float hi, float4 box_lo, float4 box_hi, float4* out_lo, float4* out_hi) {
  float v[9], bl[3], bh[3], ol[3], oh[3];
  triangle_vertices(positions, indices, t, v);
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

/* Per chunk and axis: the boxes of the object children of every large segment whose split is on this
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
    if (is_large(s) && split_axis(best[s.x]) == a) here = 2 * s.x + (i < split_of(best[s.x], s.x, s.y) ? 0u : 1u);
    if (here != run) {
      if (run != BVHKIT_INVALID) merge_box(child_lo, child_hi, run, lo, hi);
      empty_box(&lo, &hi);
      run = here;
    }
    if (here != BVHKIT_INVALID) grow_box(&lo, &hi, olo[a * n + i], ohi[a * n + i]);
  }
  if (run != BVHKIT_INVALID) merge_box(child_lo, child_hi, run, lo, hi);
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
  if (!is_large(s)) {
    kind[i] = KEEP;
    return;
  }
  kind[i] = OBJECT;
  if (!allowed || budget[i] < 1) return;
  float4 llo = read_key_box(child_lo, 2 * i), lhi = read_key_box(child_hi, 2 * i);
  float4 rlo = read_key_box(child_lo, 2 * i + 1), rhi = read_key_box(child_hi, 2 * i + 1);
  float4 olo = fmax(llo, rlo), ohi = fmin(lhi, rhi);
  node_lo[i] = fmin(llo, rlo);
  node_hi[i] = fmax(lhi, rhi);
  if (nonempty(olo, ohi) && box_area(olo, ohi) > alpha * root_area[0])
    kind[i] = CANDIDATE;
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

/* The planes of the node's bins on axis a: plane k at lo + k (extent / BINS), the last at hi (the host
 * reference's arithmetic). */
inline float bin_plane(float lo, float hi, float width, uint k) { return k == BINS ? hi : lo + width * (float)k; }
inline uint bin_of(float x, float lo, float width) { return min((uint)(BINS - 1), (uint)fmax(0.0f, (x - lo) / width)); }

/* The boxes of triangle (v0, v1, v2) on each side of the plane x[a] = x: its vertices on that side and
 * the points where its edges cross the plane (lying exactly on it). */
inline void split_triangle(const float4 v[3], uint a, float x, float4* llo, float4* lhi, float4* rlo, float4* rhi) {
  empty_box(llo, lhi);
  empty_box(rlo, rhi);
  for (uint i = 0; i < 3; ++i) {
    float4 p = v[i], q = v[i == 2 ? 0 : i + 1];
    float pa = axis_of(p, a), qa = axis_of(q, a);
    if (pa <= x) grow_box(llo, lhi, p, p);
    if (pa >= x) grow_box(rlo, rhi, p, p);
    if ((pa < x && qa > x) || (pa > x && qa < x)) {
      float4 c = p + (x - pa) / (qa - pa) * (q - p);
      c = a == 0 ? (float4)(x, c.y, c.z, 0.0f) : a == 1 ? (float4)(c.x, x, c.z, 0.0f) : (float4)(c.x, c.y, x, 0.0f);
      grow_box(llo, lhi, c, c);
      grow_box(rlo, rhi, c, c);
    }
  }
}

/* Adds one reference to the bins of axis a: one entry and one exit, and its box (BOUND) or its part in
 * every bin it spans (CLIPPED): the triangle is split at each plane in turn, a bin's part is what lies
 * right of its first plane and left of its second, within the reference's box (Embree's incremental
 * splitting: one split per plane instead of a clip per bin; the final parts are clipped exactly). */
inline void bin_reference(Bins* b, uint mode, __global const float* positions, __global const uint* indices, uint t,
                          uint a, float4 box_lo, float4 box_hi, float lo, float hi, float width) {
  uint b0 = bin_of(axis_of(box_lo, a), lo, width), b1 = bin_of(axis_of(box_hi, a), lo, width);
  b->first = min(b->first, b0);
  b->last = max(b->last, b1);
  b->entries[b0]++;
  b->exits[b1]++;
  if (mode == BOUND) {
    grow_box(&b->lo[b1], &b->hi[b1], box_lo, box_hi);
    grow_box(&b->lo2[b0], &b->hi2[b0], box_lo, box_hi);
    return;
  }
  float4 rest_lo = box_lo, rest_hi = box_hi;  /* the part right of the planes so far */
  if (b0 < b1) {
    float c[9];
    triangle_vertices(positions, indices, t, c);
    float4 v[3] = {(float4)(c[0], c[1], c[2], 0.0f), (float4)(c[3], c[4], c[5], 0.0f), (float4)(c[6], c[7], c[8], 0.0f)};
    for (uint k = b0; k < b1; ++k) {
      float4 llo, lhi, rlo, rhi;
      split_triangle(v, a, bin_plane(lo, hi, width, k + 1), &llo, &lhi, &rlo, &rhi);
      float4 plo = fmax(rest_lo, llo), phi = fmin(rest_hi, lhi);
      if (nonempty(plo, phi)) grow_box(&b->lo[k], &b->hi[k], plo, phi);
      rest_lo = fmax(rest_lo, rlo);
      rest_hi = fmin(rest_hi, rhi);
    }
  }
  if (nonempty(rest_lo, rest_hi)) grow_box(&b->lo[b1], &b->hi[b1], rest_lo, rest_hi);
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
inline ulong sweep_bins(const Bins* b, uint mode, uint a, float lo, float hi, float width) {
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
      float plane = bin_plane(lo, hi, width, k);
      reach(&llo, &lhi, a, plane);
      reach(&rlo, &rhi, a, plane);
    }
    float cost = box_area(llo, lhi) * (float)count + box_area(rlo, rhi) * (float)right_count[k];
    best = min(best, spatial_key(cost, a, k));
  }
  return best;
}

/* What a segment's sweep on axis a gives: BOUND marks the axis for CLIPPED binning (bit a of axes) when
 * its bound is below the object split's cost (with a margin for the clipped parts' rounding) and counts
 * the axes it skips; CLIPPED takes the cheapest split. */
inline void sweep_result(uint mode, ulong key, uint s, uint a, __global const ulong* best, __global uint* axes,
                         __global uint* skipped, __global ulong* spatial_best) {
  if (mode == BOUND) {
    if (key != ULONG_MAX && split_cost(key) * 0.9999f < split_cost(best[s]))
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
                         __global const float* positions, __global const uint* indices,
                         __global const float4* node_lo, __global const float4* node_hi, __global const ulong* best,
                         __global uint* axes, __global uint* slot_lo, __global uint* slot_hi,
                         __global uint* slot_counts, __global uint* skipped, __global ulong* spatial_best) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  Bins b;
  clear_bins(&b, 0, BINS - 1);
  for (uint i = begin; i < end;) {
    uint2 s = seg[i];
    uint stop = min(end, s.y);
    float lo = axis_of(node_lo[s.x], a), hi = axis_of(node_hi[s.x], a), width = (hi - lo) / (float)BINS;
    if (!binned(mode, kind[s.x], axes, s.x, a, hi - lo)) {
      i = stop;
      continue;
    }
    for (; i < stop; ++i) bin_reference(&b, mode, positions, indices, tri[i], a, olo[i], ohi[i], lo, hi, width);
    if (s.x >= begin && s.y <= end)
      sweep_result(mode, sweep_bins(&b, mode, a, lo, hi, width), s.x, a, best, axes, skipped, spatial_best);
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
  float lo = axis_of(node_lo[s.x], a), hi = axis_of(node_hi[s.x], a);
  if (s.x < begin || s.y <= end || !binned(mode, kind[s.x], axes, s.x, a, hi - lo)) return;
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
  sweep_result(mode, sweep_bins(&b, mode, a, lo, hi, (hi - lo) / (float)BINS), s.x, a, best, axes, skipped,
               spatial_best);
}

/* Per segment start: a candidate takes the spatial split when it is cheaper than the object split. */
__kernel void choose(uint n, __global const uint2* seg, __global const ulong* best,
                     __global const ulong* spatial_best, __global const float4* node_lo,
                     __global const float4* node_hi, __global uchar* kind, __global float* plane) {
  uint i = get_global_id(0);
  if (i >= n || seg[i].x != i || kind[i] != CANDIDATE) return;
  ulong key = spatial_best[i];
  if (key == ULONG_MAX || !(split_cost(key) < split_cost(best[i]))) {
    kind[i] = OBJECT;
    return;
  }
  uint a = spatial_axis(key);
  float lo = axis_of(node_lo[i], a), hi = axis_of(node_hi[i], a);
  kind[i] = SPATIAL;
  plane[i] = bin_plane(lo, hi, (hi - lo) / (float)BINS, (uint)key & 0xffffu);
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

/* Per chunk: every reference of a spatial split classified, a straddler's parts clipped (parts 2i, 2i+1
 * of reference i), and the split's boxes (2s, 2s+1) and counts of references with a part on each side. */
__kernel void spatial_parts(uint n, uint chunk, __global const uint2* seg, __global const uchar* kind,
                            __global const ulong* spatial_best, __global const float* plane,
                            __global const uint* tri, __global const float4* olo, __global const float4* ohi,
                            __global const float* positions, __global const uint* indices, __global uchar* cls,
                            __global float4* part_lo, __global float4* part_hi, __global uint* side_lo,
                            __global uint* side_hi, __global uint* side_counts) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  uint2 s;
  uint stop;
  for (uint i = begin; next_run(seg, kind, SPATIAL, end, &i, &s, &stop);) {
    uint a = spatial_axis(spatial_best[s.x]);
    float p = plane[s.x];
    float4 llo, lhi, rlo, rhi;
    empty_box(&llo, &lhi);
    empty_box(&rlo, &rhi);
    uint nl = 0, nr = 0;
    for (; i < stop; ++i) {
      float4 lo = olo[i], hi = ohi[i];
      uint k;
      if (axis_of(hi, a) <= p) {
        k = LEFT;
        grow_box(&llo, &lhi, lo, hi);
      } else if (axis_of(lo, a) >= p) {
        k = RIGHT;
        grow_box(&rlo, &rhi, lo, hi);
      } else {
        float4 plo, phi;
        k = STRADDLE;
        if (clip_part(positions, indices, tri[i], a, -INFINITY, p, lo, hi, &plo, &phi)) {
          k |= LEFT;
          part_lo[2 * i] = plo;
          part_hi[2 * i] = phi;
          grow_box(&llo, &lhi, plo, phi);
        }
        if (clip_part(positions, indices, tri[i], a, p, INFINITY, lo, hi, &plo, &phi)) {
          k |= RIGHT;
          part_lo[2 * i + 1] = plo;
          part_hi[2 * i + 1] = phi;
          grow_box(&rlo, &rhi, plo, phi);
        }
      }
      nl += (k & LEFT) != 0;
      nr += (k & RIGHT) != 0;
      cls[i] = (uchar)k;
    }
    merge_box(side_lo, side_hi, 2 * s.x, llo, lhi);
    merge_box(side_lo, side_hi, 2 * s.x + 1, rlo, rhi);
    atomic_add(&side_counts[2 * s.x], nl);
    atomic_add(&side_counts[2 * s.x + 1], nr);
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
    float4 llo = read_key_box(side_lo, 2 * s.x), lhi = read_key_box(side_hi, 2 * s.x);
    float4 rlo = read_key_box(side_lo, 2 * s.x + 1), rhi = read_key_box(side_hi, 2 * s.x + 1);
    float nl = (float)side_counts[2 * s.x], nr = (float)side_counts[2 * s.x + 1];
    float left_area = box_area(llo, lhi), right_area = box_area(rlo, rhi);
    float split = left_area * nl + right_area * nr;
    uint to_left = 0, to_right = 0;
    for (; i < stop; ++i) {
      uint k = cls[i], d = k & 3u;
      if (k & STRADDLE) {
        float4 lo = olo[i], hi = ohi[i];
        bool has_l = (k & LEFT) != 0, has_r = (k & RIGHT) != 0;
        float only_left = box_area(fmin(llo, lo), fmax(lhi, hi)) * nl + right_area * (nr - 1.0f);
        float only_right = left_area * (nl - 1.0f) + box_area(fmin(rlo, lo), fmax(rhi, hi)) * nr;
        if (!has_r || (has_l && only_left < split && only_left <= only_right))
          d = LEFT;
        else if (!has_l || only_right < split)
          d = RIGHT;
        else
          d = LEFT | RIGHT;
      }
      side[i] = (uchar)d;
      to_left += d & 1u;
      to_right += d >> 1;
    }
    atomic_add(&counts[2 * s.x], to_left);
    atomic_add(&counts[2 * s.x + 1], to_right);
  }
}

/* Per position: at a segment start, a spatial split that would leave a side empty or add more references
 * than its budget falls back to the object split; the children's sizes (counts 2s, 2s+1), and the scan's
 * input (added references << 32 | 1 for a split). */
__kernel void finalize(uint n, __global const uint2* seg, __global const ulong* best, __global const uint* budget,
                       __global uchar* kind, __global uint* counts, __global ulong* scan_in) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  ulong value = 0;
  if (s.x == i && kind[i] != KEEP) {
    uint added = 0;
    if (kind[i] == SPATIAL) {
      uint l = counts[2 * i], r = counts[2 * i + 1];
      added = l + r - (s.y - s.x);
      if (l == 0 || r == 0 || added > budget[i]) {
        kind[i] = OBJECT;
        added = 0;
      }
    }
    if (kind[i] == OBJECT) {
      uint m = split_of(best[i], s.x, s.y);
      counts[2 * i] = m - s.x;
      counts[2 * i + 1] = s.y - m;
    }
    value = (ulong)added << 32 | 1u;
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
__kernel void count_sides(uint n, uint chunk, __global const uint2* seg, __global const uchar* kind,
                          __global const uint* ids, __global const uchar* side, __global uint2* carry) {
  uint c = get_global_id(0) / 3, a = get_global_id(0) % 3;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint2 count = (uint2)(0);
  for (uint i = begin; i < end; ++i) {
    if (is_start(seg, i)) count = (uint2)(0);
    uint2 s = seg[i];
    if (!splits(kind[s.x])) continue;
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

/* Pass 3, per chunk and axis (order 0 first, launched alone: the other orders look up where its
 * references went): every reference to its new place(s): a segment's references start at s plus the
 * references added before it (the scan's high half); a split puts the left ones first, both in their
 * order; a reference split in two takes its clipped parts. Order 0 also writes the new segments and
 * where each reference went (to_left, to_right) for the ids of the other orders. */
__kernel void scatter(uint first_axis, uint axes, uint n, uint chunk, __global const uint2* seg,
                      __global const uchar* kind, __global const ulong* scanned, __global const uint* counts,
                      __global const uint2* carry_in, __global const uchar* side, __global const uint* tri,
                      __global const float4* olo, __global const float4* ohi, __global const uint* ids,
                      __global const float4* part_lo, __global const float4* part_hi, uint out_n,
                      __global uint* to_left, __global uint* to_right, __global uint2* out_seg,
                      __global uint* out_tri, __global float4* out_lo, __global float4* out_hi, __global uint* out_ids) {
  uint c = get_global_id(0) / axes, a = first_axis + get_global_id(0) % axes;
  uint begin = c * chunk, end = min(n, begin + chunk);
  if (begin >= end) return;
  uint2 before = carry_in[3 * c + a];
  for (uint i = begin; i < end; ++i) {
    uint2 s = seg[i];
    if (s.x == i) before = (uint2)(0);
    uint start = s.x + (uint)(scanned[s.x] >> 32);
    uint id = a == 0 ? i : ids[a * n + i];
    uint t = tri[a * n + i];
    float4 lo = olo[a * n + i], hi = ohi[a * n + i];
    if (!splits(kind[s.x])) {
      uint at = start + (i - s.x);
      out_tri[a * out_n + at] = t;
      out_lo[a * out_n + at] = lo;
      out_hi[a * out_n + at] = hi;
      if (a == 0) {
        to_left[id] = at;
        out_seg[at] = (uint2)(start, start + (s.y - s.x));
      } else {
        out_ids[a * out_n + at] = to_left[id];
      }
      continue;
    }
    uint d = side[id], l = counts[2 * s.x], r = counts[2 * s.x + 1];
    for (uint k = 0; k < 2; ++k) {
      if (!(d & (1u << k))) continue;
      uint at = k == 0 ? start + before.x : start + l + before.y;
      out_tri[a * out_n + at] = t;
      out_lo[a * out_n + at] = d == 3u ? part_lo[2 * id + k] : lo;
      out_hi[a * out_n + at] = d == 3u ? part_hi[2 * id + k] : hi;
      if (a == 0) {
        (k == 0 ? to_left : to_right)[id] = at;
        out_seg[at] = k == 0 ? (uint2)(start, start + l) : (uint2)(start + l, start + l + r);
      } else {
        out_ids[a * out_n + at] = (k == 0 ? to_left : to_right)[id];
      }
    }
    before += (uint2)(d & 1u, d >> 1);
  }
}

/* Per segment start: the level's node (id first_node + its split's rank) records its parent; its
 * children's starts record it, their budgets (what is left of the node's, in proportion to their sizes)
 * and the right child's start its tag. A kept segment carries its parent, tag and budget along. Counts
 * the large children (active) and the spatial splits. */
__kernel void link_level(uint n, uint first_node, __global const uint2* seg, __global const uchar* kind,
                         __global const ulong* scanned, __global const uint* counts, __global const uint2* up,
                         __global const uint* tag, __global const uint* budget, __global uint2* node_up,
                         __global uint2* out_up, __global uint* out_tag, __global uint* out_budget,
                         __global uint* active, __global uint* spatial_splits) {
  uint i = get_global_id(0);
  if (i >= n) return;
  uint2 s = seg[i];
  if (s.x != i) return;
  ulong v = scanned[i];
  uint start = i + (uint)(v >> 32);
  out_tag[start] = tag[i];
  if (!splits(kind[i])) {
    out_up[start] = up[i];
    out_budget[start] = budget[i];
    return;
  }
  uint node = first_node + (uint)v;
  node_up[node] = up[i];
  uint l = counts[2 * i], r = counts[2 * i + 1];
  uint added = l + r - (s.y - s.x), left_over = budget[i] - added;
  uint left_budget = (uint)((ulong)left_over * l / (l + r));
  out_up[start] = (uint2)(node, 0);
  out_up[start + l] = (uint2)(node, 1);
  out_tag[start + l] = node;
  out_budget[start] = left_budget;
  out_budget[start + l] = left_over - left_budget;
  if (l > SMALL) atomic_inc(active);
  if (r > SMALL) atomic_inc(active);
  if (kind[i] == SPATIAL) atomic_inc(spatial_splits);
}

/* ---- the final numbering ---- */

/* Level 0: one segment of all n references below no node, the whole budget, no tags; the ids of orders
 * 1 and 2 (position in order 0). */
__kernel void init_level(uint n, uint budget_total, __global const uint* tri, __global uint* position0,
                         __global uint2* seg, __global uint2* up, __global uint* tag, __global uint* budget) {
  uint i = get_global_id(0);
  if (i >= n) return;
  seg[i] = (uint2)(0, n);
  tag[i] = BVHKIT_INVALID;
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

/* Node ids of the levels to final ones: the node whose right child starts at position p is node p-1. */
__kernel void final_ids(uint n, __global const uint* tag, __global uint* final_id) {
  uint p = get_global_id(0);
  if (p >= n || tag[p] == BVHKIT_INVALID) return;
  final_id[tag[p]] = p - 1;
}
inline uint final_node(__global const uint* final_id, uint node) {
  return node == BVHKIT_INVALID ? BVHKIT_INVALID : final_id[node];
}

/* The levels' nodes below their parents, in final ids. */
__kernel void link_nodes(uint count, __global const uint2* node_up, __global const uint* final_id,
                         __global BvhNode* nodes, __global uint* parents, __global uint* root) {
  uint x = get_global_id(0);
  if (x >= count) return;
  uint2 u = node_up[x];
  attach(nodes, parents, root, final_node(final_id, u.x), u.y, final_id[x]);
}

/* The final segments: a single reference is leaf n-1+p below its parent; a larger one's parent is made
 * final for sah.cl's finish_small. */
__kernel void link_segments(uint n, __global const uint2* seg, __global uint2* up, __global const uint* final_id,
                            __global BvhNode* nodes, __global uint* parents, __global uint* root) {
  uint p = get_global_id(0);
  if (p >= n) return;
  uint2 s = seg[p];
  if (s.x != p) return;
  uint2 u = up[p];
  u.x = final_node(final_id, u.x);
  if (s.y - s.x == 1)
    attach(nodes, parents, root, u.x, u.y, n - 1 + p);
  else
    up[p] = u;
}
