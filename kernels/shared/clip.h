/* Clipping a triangle to an axis-aligned slab, for spatial splits (SBVH). Plain C on float arrays, so the
 * host's reference builder and the kernels include the same code and round alike (no FMA: types.h). */
#ifndef BVHKIT_CLIP_H
#define BVHKIT_CLIP_H

/* The bounding box of the part of triangle (v[0..2], v[3..5], v[6..8]) with lo <= x[axis] <= hi,
 * intersected with the box (box_lo, box_hi) the reference already had; returns 0 when nothing is left.
 * Sutherland-Hodgman against the two planes; a clipped vertex lies exactly on its plane. */
inline int clip_triangle(const float* v, int axis, float lo, float hi, const float* box_lo, const float* box_hi,
                         float* out_lo, float* out_hi) {
  float poly[2][5 * 3];
  int count = 3;
  for (int i = 0; i < 9; ++i) poly[0][i] = v[i];
  for (int side = 0; side < 2; ++side) {
    const float* in = poly[side];
    float* out = poly[1 - side];
    float plane = side == 0 ? lo : hi;
    int kept = 0;
    for (int i = 0; i < count; ++i) {
      const float* a = in + 3 * i;
      const float* b = in + 3 * ((i + 1) % count);
      float da = side == 0 ? a[axis] - plane : plane - a[axis];
      float db = side == 0 ? b[axis] - plane : plane - b[axis];
      if (da >= 0.0f) {
        for (int k = 0; k < 3; ++k) out[3 * kept + k] = a[k];
        ++kept;
      }
      if ((da < 0.0f) != (db < 0.0f)) {
        float t = da / (da - db);
        for (int k = 0; k < 3; ++k) out[3 * kept + k] = a[k] + t * (b[k] - a[k]);
        out[3 * kept + axis] = plane;
        ++kept;
      }
    }
    count = kept;
    if (count == 0) return 0;
  }
  for (int k = 0; k < 3; ++k) {
    out_lo[k] = INFINITY;
    out_hi[k] = -INFINITY;
  }
  for (int i = 0; i < count; ++i)
    for (int k = 0; k < 3; ++k) {
      float x = poly[0][3 * i + k];
      out_lo[k] = x < out_lo[k] ? x : out_lo[k];
      out_hi[k] = x > out_hi[k] ? x : out_hi[k];
    }
  for (int k = 0; k < 3; ++k) {
    out_lo[k] = out_lo[k] > box_lo[k] ? out_lo[k] : box_lo[k];
    out_hi[k] = out_hi[k] < box_hi[k] ? out_hi[k] : box_hi[k];
    if (out_lo[k] > out_hi[k]) return 0;
  }
  return 1;
}

#endif
