/* 60-bit Morton codes: 20 bits per axis, interleaved x (highest), y, z. */
#ifndef BVHKIT_MORTON_H
#define BVHKIT_MORTON_H

/* Spreads the low 20 bits of each lane so that two zero bits follow each bit. Eight lanes at once: PoCL
 * does not vectorise the bit twiddling across work-items, so each work-item codes eight centres. */
inline ulong8 morton_spread8(ulong8 v) {
  v &= 0xFFFFFul;
  v = (v | (v << 32)) & 0x001F00000000FFFFul;
  v = (v | (v << 16)) & 0x001F0000FF0000FFul;
  v = (v | (v << 8)) & 0x100F00F00F00F00Ful;
  v = (v | (v << 4)) & 0x10C30C30C30C30C3ul;
  v = (v | (v << 2)) & 0x1249249249249249ul;
  return v;
}

/* Morton codes of eight points (x, y, z) quantised to a 2^20 grid over [lo, lo + 1/inv_extent]; inv_extent
 * is 0 on an axis of zero extent (every point then has coordinate 0 there). */
inline ulong8 morton_code8(float8 x, float8 y, float8 z, float4 lo, float4 inv_extent) {
  /* through int (exact: q is below 2^20): CPUs convert floats to 32-bit ints in vector instructions, to
   * 64-bit ones lane by lane */
  #define MORTON_AXIS(p, l, inv) convert_ulong8(convert_int8(clamp(((p) - (l)) * (inv) * 1048576.0f, 0.0f, 1048575.0f)))
  ulong8 cx = MORTON_AXIS(x, lo.x, inv_extent.x), cy = MORTON_AXIS(y, lo.y, inv_extent.y),
         cz = MORTON_AXIS(z, lo.z, inv_extent.z);
  #undef MORTON_AXIS
  return (morton_spread8(cx) << 2) | (morton_spread8(cy) << 1) | morton_spread8(cz);
}

#endif
