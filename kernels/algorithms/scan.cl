/* Exclusive prefix sum in three passes: each work-item sums one contiguous chunk, one work-item scans the
 * chunk sums, each work-item scans its chunk from its offset (the fast form on PoCL: contiguous chunks per
 * work-item, no barriers). SCAN_TYPE: uint, or ulong to scan two 32-bit counts packed in one value (the
 * low half never carries into the high half while its total fits 32 bits). */
#ifndef SCAN_TYPE
#define SCAN_TYPE uint
#endif
typedef SCAN_TYPE T;

__kernel void scan_chunk_sums(__global const T* in, uint n, uint chunk, __global T* sums) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  T s = 0;
  for (uint i = begin; i < end; ++i) s += in[i];
  sums[c] = s;
}

/* Single work-item: exclusive scan of the chunk sums; sums[count] receives the total. */
__kernel void scan_partials(__global T* sums, uint count) {
  if (get_global_id(0) != 0) return;
  T s = 0;
  for (uint i = 0; i < count; ++i) {
    T v = sums[i];
    sums[i] = s;
    s += v;
  }
  sums[count] = s;
}

__kernel void scan_chunks(__global const T* in, uint n, uint chunk, __global const T* sums, __global T* out) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  T s = sums[c];
  for (uint i = begin; i < end; ++i) {
    T v = in[i];
    out[i] = s;
    s += v;
  }
}
