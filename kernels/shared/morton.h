/* 60-bit Morton codes: 20 bits per axis, interleaved x (highest), y, z. */
#ifndef BVHKIT_MORTON_H
#define BVHKIT_MORTON_H

/* Spreads the low 20 bits of v so that two zero bits follow each bit. */
inline ulong morton_spread(ulong v) {
  v &= 0xFFFFFul;
  v = (v | (v << 32)) & 0x001F00000000FFFFul;
  v = (v | (v << 16)) & 0x001F0000FF0000FFul;
  v = (v | (v << 8)) & 0x100F00F00F00F00Ful;
  v = (v | (v << 4)) & 0x10C30C30C30C30C3ul;
  v = (v | (v << 2)) & 0x1249249249249249ul;
  return v;
}

/* Morton code of point p quantised to a 2^20 grid over [lo, lo + 1/inv_extent]; inv_extent is 0 on an axis
 * of zero extent (every point then has coordinate 0 there). */
inline ulong morton_code(float4 p, float4 lo, float4 inv_extent) {
  float4 q = clamp((p - lo) * inv_extent * 1048576.0f, (float4)(0.0f), (float4)(1048575.0f));
  /* through int (exact: q is below 2^20): CPUs convert floats to 32-bit ints in one vector instruction,
   * to 64-bit ones lane by lane */
  uint4 c = as_uint4(convert_int4(q));
  return (morton_spread(c.x) << 2) | (morton_spread(c.y) << 1) | morton_spread(c.z);
}

#endif
