/* The full sweep's segments and split keys, shared by the SAH (sah.cl) and SBVH (sbvh.cl) levels. A node
 * is a segment [s, e) of positions; seg[i] holds position i's segment. The includer defines SMALL: the
 * largest segment the levels leave to finish_small. */
#ifndef BVHKIT_SEGMENTS_H
#define BVHKIT_SEGMENTS_H

inline bool is_start(__global const uint2* seg, uint i) { return seg[i].x == i; }
inline bool is_end(__global const uint2* seg, uint i) { return seg[i].y == i + 1; }
/* Segments of at most SMALL references are left to finish_small, one work-item each. */
inline bool is_large(uint2 s) { return s.y - s.x > SMALL; }

/* Cost of the split after position i of its segment [s, e) (s <= i < e-1) on one axis, as a key that
 * orders by cost, then by balance (|2m - s - e| for m = i+1), and names the split: cost bits << 32 |
 * imbalance << 3 | (m above the middle) << 2 | axis. */
inline ulong split_key(float left_area, float right_area, uint s, uint e, uint i, uint axis) {
  uint m = i + 1;
  float cost = left_area * (float)(m - s) + right_area * (float)(e - m);
  uint twice = 2 * m, mid = s + e;
  uint imbalance = twice > mid ? twice - mid : mid - twice;
  return (ulong)as_uint(cost) << 32 | (ulong)imbalance << 3 | (ulong)(twice > mid) << 2 | axis;
}
/* The split a key names: its first right position m, its axis, its cost. */
inline uint split_of(ulong key, uint s, uint e) {
  uint imbalance = (uint)(key >> 3) & 0x1fffffffu, above = (uint)(key >> 2) & 1u;
  return (s + e + (above ? imbalance : (uint)(-(int)imbalance))) / 2;
}
inline uint split_axis(ulong key) { return (uint)key & 3u; }
inline float split_cost(ulong key) { return as_float((uint)(key >> 32)); }

#endif
