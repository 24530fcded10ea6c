/* Axis-aligned boxes as (lo, hi) float4 pairs (w unused). */
#ifndef BVHKIT_AABB_H
#define BVHKIT_AABB_H

#include "shared/lanes.h"

/* Surface area; 0 for an empty or inverted box, so a zero-area (flat or degenerate) box never yields NaN. */
inline float box_area(float4 lo, float4 hi) {
  float4 d = fmax(hi - lo, (float4)(0.0f));
  return 2.0f * (d.x * d.y + d.y * d.z + d.z * d.x);
}

/* Minimum and maximum for the finite boxes of a build's hot loops: plain comparisons instead of the
 * NaN-handling fmin/fmax (a dependent chain of those was the cost of the SAH sweeps). Non-finite input
 * gives some box, and the build reports it. */
inline float4 min4(float4 a, float4 b) { return select(b, a, isless(a, b)); }
inline float4 max4(float4 a, float4 b) { return select(b, a, isgreater(a, b)); }

/* An empty union of boxes, and a union grown by a box. */
inline void empty_box(float4* lo, float4* hi) {
  *lo = (float4)(INFINITY);
  *hi = (float4)(-INFINITY);
}
inline void grow_box(float4* lo, float4* hi, float4 l, float4 h) {
  *lo = min4(*lo, l);
  *hi = max4(*hi, h);
}
/* lo <= hi on x, y and z: one vector compare and its lane bits (lanes.h), not three lane extracts. */
inline bool nonempty(float4 lo, float4 hi) { return (lane_bits4(islessequal(lo, hi)) & 7u) == 7u; }

inline float4 node_lo(__global const BvhNode* n) { return (float4)(n->lo[0], n->lo[1], n->lo[2], 0.0f); }
inline float4 node_hi(__global const BvhNode* n) { return (float4)(n->hi[0], n->hi[1], n->hi[2], 0.0f); }

inline void set_node_box(__global BvhNode* n, float4 lo, float4 hi) {
  n->lo[0] = lo.x; n->lo[1] = lo.y; n->lo[2] = lo.z;
  n->hi[0] = hi.x; n->hi[1] = hi.y; n->hi[2] = hi.z;
}

#endif
