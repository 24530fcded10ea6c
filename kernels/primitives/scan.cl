/* Exclusive prefix sum of uint values in three passes: each work-item sums one contiguous chunk, one
 * work-item scans the chunk sums, each work-item scans its chunk from its offset (the fast form on PoCL:
 * contiguous chunks per work-item, no barriers). */

__kernel void scan_chunk_sums(__global const uint* in, uint n, uint chunk, __global uint* sums) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  uint s = 0;
  for (uint i = begin; i < end; ++i) s += in[i];
  sums[c] = s;
}

/* Single work-item: exclusive scan of the chunk sums; sums[count] receives the total. */
__kernel void scan_partials(__global uint* sums, uint count) {
  if (get_global_id(0) != 0) return;
  uint s = 0;
  for (uint i = 0; i < count; ++i) {
    uint v = sums[i];
    sums[i] = s;
    s += v;
  }
  sums[count] = s;
}

__kernel void scan_chunks(__global const uint* in, uint n, uint chunk, __global const uint* sums, __global uint* out) {
  uint c = get_global_id(0);
  uint begin = c * chunk, end = min(n, begin + chunk);
  uint s = sums[c];
  for (uint i = begin; i < end; ++i) {
    uint v = in[i];
    out[i] = s;
    s += v;
  }
}
