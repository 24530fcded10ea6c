/* Stable LSD radix sort of (ulong key, uint value) pairs, RADIX_BITS per pass. Each work-item owns one
 * contiguous chunk: it counts its digits, the counts are scanned digit-major (scan.cl), and it scatters
 * its chunk in order, which keeps the sort stable. KEYS_ONLY: keys alone (the caller packed its values
 * into their low bits); the value arguments are not touched. */
#ifndef RADIX_BITS
#define RADIX_BITS 8
#endif
#ifdef KEYS_ONLY
#define MOVE_VALUE(at, i)
#else
#define MOVE_VALUE(at, i) values_out[at] = values[i]
#endif
#define RADIX (1u << RADIX_BITS)

/* hist[digit * chunks + c] = how many keys of chunk c have that digit. */
__kernel void radix_histogram(__global const ulong* keys, uint n, uint shift, uint chunk, __global uint* hist) {
  uint c = get_global_id(0), chunks = get_global_size(0);
  uint count[RADIX];
  for (uint d = 0; d < RADIX; ++d) count[d] = 0;
  uint begin = c * chunk, end = min(n, begin + chunk);
  for (uint i = begin; i < end; ++i) count[(keys[i] >> shift) & (RADIX - 1)]++;
  for (uint d = 0; d < RADIX; ++d) hist[d * chunks + c] = count[d];
}

/* offsets = exclusive scan of hist: where chunk c writes its first key of each digit. */
__kernel void radix_scatter(__global const ulong* keys, __global const uint* values, uint n, uint shift, uint chunk,
                            __global const uint* offsets, __global ulong* keys_out, __global uint* values_out) {
  uint c = get_global_id(0), chunks = get_global_size(0);
  uint next[RADIX];
  for (uint d = 0; d < RADIX; ++d) next[d] = offsets[d * chunks + c];
  uint begin = c * chunk, end = min(n, begin + chunk);
  for (uint i = begin; i < end; ++i) {
    ulong k = keys[i];
    uint at = next[(k >> shift) & (RADIX - 1)]++;
    keys_out[at] = k;
    MOVE_VALUE(at, i);
  }
}
