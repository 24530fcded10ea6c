/* Clipping a triangle to an axis-aligned slab, for spatial splits (SBVH). Plain C on float arrays, so the
 * host's reference builder and the kernels include the same code and round alike (no FMA: types.h). */
#ifndef BVHKIT_CLIP_H
#define BVHKIT_CLIP_H

/* A bound on the rounding error of a + t (b - a), t = (plane - a[axis]) / (b[axis] - a[axis]), in units of
 * |a| + |b|: t is within 3 ulp-halves of its exact value in [0, 1], the rest adds 3, the widening by this
 * bound 1 more; 8 of them (2^-21) with room to spare. The added smallest normal float covers underflow. */
#define BVHKIT_CLIP_ERROR 4.76837158e-7f
#define BVHKIT_CLIP_FLOOR 1.17549435e-38f

inline void clip_grow(float* lo, float* hi, int k, float below, float above) {
  lo[k] = below < lo[k] ? below : lo[k];
  hi[k] = above > hi[k] ? above : hi[k];
}

/* The bounding box of the part of triangle (v[0..2], v[3..5], v[6..8]) with lo <= x[axis] <= hi,
 * intersected with the box (box_lo, box_hi) the reference already had; returns 0 when nothing is left.
 * The part is convex, the hull of the triangle's vertices inside the slab and of the points where its edges
 * cross the slab's planes, so its box is theirs. Each crossing point is computed from the original vertices
 * (never from an earlier clip), lies exactly on its plane, and is widened by its error bound within its
 * edge's range: the box always holds the exact part, so a ray through a sliver on a split plane still meets
 * the triangle's reference on either side. */
inline int clip_triangle(const float* v, int axis, float lo, float hi, const float* box_lo, const float* box_hi,
                         float* out_lo, float* out_hi) {
  for (int k = 0; k < 3; ++k) {
    out_lo[k] = INFINITY;
    out_hi[k] = -INFINITY;
  }
  for (int i = 0; i < 3; ++i) {
    const float* a = v + 3 * i;
    const float* b = v + 3 * ((i + 1) % 3);
    if (a[axis] >= lo && a[axis] <= hi)
      for (int k = 0; k < 3; ++k) clip_grow(out_lo, out_hi, k, a[k], a[k]);
    for (int side = 0; side < 2; ++side) {
      float plane = side == 0 ? lo : hi;
      if (!((a[axis] < plane && plane < b[axis]) || (b[axis] < plane && plane < a[axis]))) continue;
      float t = (plane - a[axis]) / (b[axis] - a[axis]);
      for (int k = 0; k < 3; ++k) {
        if (k == axis) {
          clip_grow(out_lo, out_hi, k, plane, plane);
          continue;
        }
        float x = a[k] + t * (b[k] - a[k]);
        float size = (a[k] < 0.0f ? -a[k] : a[k]) + (b[k] < 0.0f ? -b[k] : b[k]);
        float err = BVHKIT_CLIP_ERROR * size + BVHKIT_CLIP_FLOOR;
        float edge_lo = a[k] < b[k] ? a[k] : b[k], edge_hi = a[k] < b[k] ? b[k] : a[k];
        float below = x - err, above = x + err;
        clip_grow(out_lo, out_hi, k, below > edge_lo ? below : edge_lo, above < edge_hi ? above : edge_hi);
      }
    }
  }
  for (int k = 0; k < 3; ++k) {
    out_lo[k] = out_lo[k] > box_lo[k] ? out_lo[k] : box_lo[k];
    out_hi[k] = out_hi[k] < box_hi[k] ? out_hi[k] : box_hi[k];
    if (out_lo[k] > out_hi[k]) return 0;
  }
  return 1;
}

#endif
