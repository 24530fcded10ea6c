/* Ray preparation, the conservative ray/box test (Ize 2013) and the watertight ray/triangle test (Woop,
 * Benthin & Wald 2013). Exact by construction: no fused multiply-add (types.h), no NaN reaches a decision. */
#ifndef BVHKIT_INTERSECT_H
#define BVHKIT_INTERSECT_H

#ifdef cl_khr_fp64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define BVHKIT_EDGE_TYPE double
#else
#define BVHKIT_EDGE_TYPE float /* devices without doubles: edge-exact cases are resolved in float */
#endif

/* 1 + 2*gamma(3), gamma(n) = n*eps / (1 - n*eps), eps = 2^-24: scaling a box's exit distance by it means
 * rounding in the slab test can never cull a box the ray really passes through. */
#define BVHKIT_BOX_EXIT_SCALE 1.0000003576279f

/* The hot helpers must be inlined into the traversal loop (PoCL otherwise keeps them as calls). */
#define BVHKIT_INLINE inline __attribute__((always_inline))

#include "shared/lanes.h"

typedef struct PreparedRay {
  float org[3], dir[3], inv[3];
  int neg[3];                       /* per axis, 1 when the direction is negative (-0 included): the ray
                                       enters a box through its high plane there */
  int kx, ky, kz;                   /* the watertight test's axes: kz where |dir| is largest; kz < 0 until
                                       prepare_shear (a ray that reaches no leaf never needs them) */
  float sx, sy, smax;               /* its shear constants, and the larger of |sx|, |sy| */
  float tmin, tmax;
} PreparedRay;

/* A NaN bound fails the last two comparisons; lane masks as bits (lanes.h), since all() and any() compile
 * to ladders of shuffles. */
inline bool ray_is_valid(Ray r) {
  float4 o = (float4)(r.org[0], r.org[1], r.org[2], 0.0f), d = (float4)(r.dir[0], r.dir[1], r.dir[2], 0.0f);
  return lane_bits4(isfinite(o) & isfinite(d)) == 15u && lane_bits4(d != (float4)(0.0f)) != 0u && r.tmin >= 0.0f &&
         r.tmin <= r.tmax;
}

/* Written in place (not returned): copying the struct after its scalar stores made the copy's vector loads
 * wait for each store (store forwarding fails), a fifth of the set-up time of a ray that misses the scene. */
inline void prepare_ray(PreparedRay* p, Ray r) {
#pragma unroll
  for (int k = 0; k < 3; ++k) {
    p->org[k] = r.org[k];
    p->dir[k] = r.dir[k];
    p->inv[k] = 1.0f / r.dir[k]; /* ±inf for ±0: the box test copes (see box_entry) */
    p->neg[k] = signbit(r.dir[k]) != 0;
  }
  p->kz = -1;
  p->tmin = r.tmin;
  p->tmax = r.tmax;
}

/* The watertight test's axes and shear constants, set up at the ray's first leaf: most of the camera rays
 * of a scene that fills little of the image reach none. */
inline void prepare_shear(PreparedRay* p) {
  float ad[3] = {fabs(p->dir[0]), fabs(p->dir[1]), fabs(p->dir[2])};
  int kz = ad[0] >= ad[1] ? (ad[0] >= ad[2] ? 0 : 2) : (ad[1] >= ad[2] ? 1 : 2);
  int kx = kz == 2 ? 0 : kz + 1, ky = kx == 2 ? 0 : kx + 1;
  if (p->dir[kz] < 0.0f) { /* keep the winding */
    int t = kx;
    kx = ky;
    ky = t;
  }
  p->kx = kx;
  p->ky = ky;
  p->kz = kz;
  p->sx = p->dir[kx] / p->dir[kz];
  p->sy = p->dir[ky] / p->dir[kz];
  p->smax = fmax(fabs(p->sx), fabs(p->sy));
}

/* Entry distance of the ray into the box of node b, or +inf when it misses the box within [tmin, tmax].
 * A NaN appears only as 0 * inf, when the origin lies on a plane the ray runs parallel to; the comparisons
 * below are written so that a NaN never wins (x > acc and x < acc are false), which is exactly right: such
 * a ray lies in the closed slab for every t. */
BVHKIT_INLINE float box_entry(const BvhNode* b, const PreparedRay* r, float tmax) {
  float entry = r->tmin, exit = INFINITY;
#pragma unroll
  for (int k = 0; k < 3; ++k) {
    float n = ((r->neg[k] ? b->hi[k] : b->lo[k]) - r->org[k]) * r->inv[k];
    float f = ((r->neg[k] ? b->lo[k] : b->hi[k]) - r->org[k]) * r->inv[k];
    entry = n > entry ? n : entry;
    exit = f < exit ? f : exit;
  }
  exit *= BVHKIT_BOX_EXIT_SCALE;
  exit = tmax < exit ? tmax : exit;
  return entry <= exit ? entry : INFINITY;
}

/* The same test for both children of a TraversalNode at once (lanes x and y), on its side-by-side planes. */
BVHKIT_INLINE float2 pair_entry(const TraversalNode* n, const PreparedRay* r, float tmax) {
  float2 entry = (float2)(r->tmin), exit = (float2)(INFINITY);
#pragma unroll
  for (int k = 0; k < 3; ++k) {
    float2 n_plane = vload2(0, n->bounds[k][r->neg[k]]), f_plane = vload2(0, n->bounds[k][1 - r->neg[k]]);
    float2 tn = (n_plane - r->org[k]) * r->inv[k];
    float2 tf = (f_plane - r->org[k]) * r->inv[k];
    entry = select(entry, tn, isgreater(tn, entry)); /* a NaN lane never wins, as in box_entry */
    exit = select(exit, tf, isless(tf, exit));
  }
  exit *= BVHKIT_BOX_EXIT_SCALE;
  exit = select(exit, (float2)(tmax), isless((float2)(tmax), exit));
  return select((float2)(INFINITY), entry, islessequal(entry, exit));
}

/* A vertex relative to the ray origin, sheared into the ray's 2D frame, with a bound on the rounding error
 * of its sheared coordinates (from v - o, the shear product and the rounded shear constants). */
typedef struct Sheared {
  float x, y, err;
} Sheared;

BVHKIT_INLINE Sheared shear(const PreparedRay* r, float4 v, float* p) {
  p[0] = v.x - r->org[0];
  p[1] = v.y - r->org[1];
  p[2] = v.z - r->org[2];
  Sheared s;
  s.x = p[r->kx] - r->sx * p[r->kz];
  s.y = p[r->ky] - r->sy * p[r->kz];
  /* 3 roundings of at most eps = 2^-24 each, on terms no larger than this */
  s.err = 3.0f * 5.9604645e-8f * (fabs(p[r->kx]) + fabs(p[r->ky]) + fabs(p[r->kz]) * r->smax + 1e-30f);
  return s;
}

/* Rounding-error bound of the float edge function a.x * b.y - a.y * b.x of two sheared vertices. */
#define BVHKIT_EDGE_BOUND(a_x, a_y, a_err, b_x, b_y, b_err)                                         \
  (2.0f * ((a_err) * (fabs(b_x) + fabs(b_y)) + (b_err) * (fabs(a_x) + fabs(a_y))) +                \
   2.0f * 5.9604645e-8f * (fabs((a_x) * (b_y)) + fabs((a_y) * (b_x))))

/* The edge function of edge (va, vb) recomputed in double from the original floats (the exact path of
 * edge_function, for values within their rounding error bound of 0). */
BVHKIT_INLINE float edge_exact(const PreparedRay* r, float4 va, float4 vb) {
  typedef BVHKIT_EDGE_TYPE real;
  real pa[3] = {(real)va.x - (real)r->org[0], (real)va.y - (real)r->org[1], (real)va.z - (real)r->org[2]};
  real pb[3] = {(real)vb.x - (real)r->org[0], (real)vb.y - (real)r->org[1], (real)vb.z - (real)r->org[2]};
  real sx = (real)r->dir[r->kx] / (real)r->dir[r->kz], sy = (real)r->dir[r->ky] / (real)r->dir[r->kz];
  real ax = pa[r->kx] - sx * pa[r->kz], ay = pa[r->ky] - sy * pa[r->kz];
  real bx = pb[r->kx] - sx * pb[r->kz], by = pb[r->ky] - sy * pb[r->kz];
  real d = ax * by - ay * bx;
  /* keep the sign when the double value is too small for a float */
  return d > 0 ? fmax((float)d, 1e-37f) : d < 0 ? fmin((float)d, -1e-37f) : 0.0f;
}

/* The edge function of edge (a, b): positive on one side of the ray. Where its float value is within its
 * rounding error bound of 0 it is recomputed in double from the original floats. The bound and the double
 * path depend only on the edge's two vertices, and swapping them negates the result exactly, so the
 * triangles on both sides of an edge always agree on which side the ray passes: watertight. */
BVHKIT_INLINE float edge_function(const PreparedRay* r, Sheared a, Sheared b, float4 va, float4 vb) {
  float e = a.x * b.y - a.y * b.x;
  float bound = BVHKIT_EDGE_BOUND(a.x, a.y, a.err, b.x, b.y, b.err);
  return fabs(e) > bound ? e : edge_exact(r, va, vb);
}

/* The hit distance from the plane equation, t = Ng·(v0 − o) / Ng·d, in double; NaN when the ray runs in
 * the triangle's plane. Woop's T / det in float loses digits to cancellation for hits close to the origin
 * on large triangles (0.3 % on Sponza), and the float plane equation for grazing hits. */
BVHKIT_INLINE float plane_distance(const PreparedRay* r, float4 v0, float4 v1, float4 v2) {
  typedef BVHKIT_EDGE_TYPE real;
  real e1[3], e2[3], o[3];
  o[0] = (real)v0.x - (real)r->org[0]; o[1] = (real)v0.y - (real)r->org[1]; o[2] = (real)v0.z - (real)r->org[2];
  e1[0] = (real)v1.x - (real)v0.x; e1[1] = (real)v1.y - (real)v0.y; e1[2] = (real)v1.z - (real)v0.z;
  e2[0] = (real)v2.x - (real)v0.x; e2[1] = (real)v2.y - (real)v0.y; e2[2] = (real)v2.z - (real)v0.z;
  real ng[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
  real den = ng[0] * r->dir[0] + ng[1] * r->dir[1] + ng[2] * r->dir[2];
  real num = ng[0] * o[0] + ng[1] * o[1] + ng[2] * o[2];
  return den == 0 ? NAN : (float)(num / den);
}

/* Watertight ray/triangle test: a hit in [tmin, tmax] writes t, u, v (Embree's barycentrics) and returns
 * true. The inside test uses the sheared edge functions U, V, W of Woop et al. (edge_function above); the
 * distance comes from plane_distance, only for triangles that passed the inside test (about one per ray). */
BVHKIT_INLINE bool intersect_triangle(const PreparedRay* r, float4 v0, float4 v1, float4 v2, float tmax, float* t,
                                      float* u, float* v) {
  float a[3], b[3], c[3];
  Sheared A = shear(r, v0, a), B = shear(r, v1, b), C = shear(r, v2, c);
  float U = edge_function(r, C, B, v2, v1), V = edge_function(r, A, C, v0, v2), W = edge_function(r, B, A, v1, v0);
  if ((U < 0.0f || V < 0.0f || W < 0.0f) && (U > 0.0f || V > 0.0f || W > 0.0f)) return false;
  float det = U + V + W;
  if (det == 0.0f) return false;
  float tt = plane_distance(r, v0, v1, v2);
  if (!(tt >= r->tmin && tt <= tmax)) return false;
  float inv_det = 1.0f / det;
  *t = tt;
  *u = V * inv_det;
  *v = W * inv_det;
  return true;
}

#if defined(TRIANGLE_PACK) && TRIANGLE_PACK > 1
/* Leaf triangles in packs of TRIANGLE_PACK (4 or 8), structure of arrays (as Embree's Triangle4v/8v):
 * pack[(3 * vertex + axis) * TRIANGLE_PACK + lane] are the vertices, pack[9 * TRIANGLE_PACK + lane] the triangle ids (as float
 * bits; BVHKIT_INVALID in padding lanes). One vector watertight test per pack, the same arithmetic as
 * intersect_triangle lane by lane (IEEE vector operations in the same order, no fused multiply-add), so
 * every lane's edge functions, and hence every hit, are bit for bit the scalar test's. */
#if TRIANGLE_PACK == 4
typedef float4 floatP;
typedef int4 intP;
#define vloadP vload4
#define vstoreP vstore4
#define lane_bitsP lane_bits4
#else
typedef float8 floatP;
typedef int8 intP;
#define vloadP vload8
#define vstoreP vstore8
#define lane_bitsP lane_bits8
#endif
#define BVHKIT_PACK_FLOATS (BVHKIT_PACK_ROWS * TRIANGLE_PACK)

typedef struct ShearedP {
  floatP x, y, err;
} ShearedP;

/* shear() for one vertex of every lane: rows are the pack's axis rows of that vertex. */
BVHKIT_INLINE ShearedP shear_pack(const PreparedRay* r, __global const float* rows) {
  floatP px = vloadP(0, rows + r->kx * TRIANGLE_PACK) - r->org[r->kx];
  floatP py = vloadP(0, rows + r->ky * TRIANGLE_PACK) - r->org[r->ky];
  floatP pz = vloadP(0, rows + r->kz * TRIANGLE_PACK) - r->org[r->kz];
  ShearedP s;
  s.x = px - r->sx * pz;
  s.y = py - r->sy * pz;
  s.err = 3.0f * 5.9604645e-8f * (fabs(px) + fabs(py) + fabs(pz) * r->smax + 1e-30f);
  return s;
}

BVHKIT_INLINE float4 pack_vertex(__global const float* pack, int vertex, uint lane) {
  return (float4)(pack[(3 * vertex) * TRIANGLE_PACK + lane], pack[(3 * vertex + 1) * TRIANGLE_PACK + lane], pack[(3 * vertex + 2) * TRIANGLE_PACK + lane], 0.0f);
}

/* edge_function() for every lane: float values, with the lanes within their error bound of 0 recomputed
 * exactly (rare: a ray passing within rounding distance of an edge). */
BVHKIT_INLINE floatP edge_pack(const PreparedRay* r, ShearedP a, ShearedP b, __global const float* pack, int va,
                               int vb, intP lanes) {
  floatP e = a.x * b.y - a.y * b.x;
  floatP bound = BVHKIT_EDGE_BOUND(a.x, a.y, a.err, b.x, b.y, b.err);
  uint exact = lane_bitsP(lanes & ~isgreater(fabs(e), bound));
  if (exact) {
    float value[TRIANGLE_PACK];
    vstoreP(e, 0, value);
    for (; exact; exact &= exact - 1u) {
      uint l = lowest_bit(exact);
      value[l] = edge_exact(r, pack_vertex(pack, va, l), pack_vertex(pack, vb, l));
    }
    e = vloadP(0, value);
  }
  return e;
}

/* The first `count` lanes of a pack against the ray: each lane that passes the inside test gets its
 * distance, in lane order, and is taken when it lies in [tmin, *t] (so the result is the scalar loop's over
 * the same triangles in the same order). Returns true when a hit was taken. */
BVHKIT_INLINE bool intersect_pack(const PreparedRay* r, __global const float* pack, uint count, bool any_hit,
                                  float* t, float* u, float* v, uint* id) {
  const floatP lane_index = (floatP)(0, 1, 2, 3
#if TRIANGLE_PACK == 8
                                     , 4, 5, 6, 7
#endif
  );
  intP lanes = isless(lane_index, (floatP)((float)count));
  ShearedP A = shear_pack(r, pack), B = shear_pack(r, pack + 3 * TRIANGLE_PACK), C = shear_pack(r, pack + 6 * TRIANGLE_PACK);
  floatP U = edge_pack(r, C, B, pack, 2, 1, lanes), V = edge_pack(r, A, C, pack, 0, 2, lanes),
         W = edge_pack(r, B, A, pack, 1, 0, lanes);
  const floatP zero = (floatP)(0.0f);
  intP outside = (isless(U, zero) | isless(V, zero) | isless(W, zero)) & (isgreater(U, zero) | isgreater(V, zero) | isgreater(W, zero));
  floatP det = U + V + W;
  uint inside = lane_bitsP(lanes & ~outside & isnotequal(det, zero));
  if (!inside) return false;
  float dets[TRIANGLE_PACK], us[TRIANGLE_PACK], vs[TRIANGLE_PACK];
  vstoreP(det, 0, dets);
  vstoreP(V, 0, us);
  vstoreP(W, 0, vs);
  bool hit = false;
  for (; inside; inside &= inside - 1u) { /* in lane order */
    uint l = lowest_bit(inside);
    float tt = plane_distance(r, pack_vertex(pack, 0, l), pack_vertex(pack, 1, l), pack_vertex(pack, 2, l));
    if (!(tt >= r->tmin && tt <= *t)) continue;
    float inv_det = 1.0f / dets[l];
    *t = tt;
    *u = us[l] * inv_det;
    *v = vs[l] * inv_det;
    *id = as_uint(pack[9 * TRIANGLE_PACK + l]);
    hit = true;
    if (any_hit) return true;
  }
  return hit;
}
#endif

#endif
