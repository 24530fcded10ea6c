/* The binary radix tree over sorted Morton keys (Karras 2012), as the bottom-up builders climb it. */
#ifndef BVHKIT_RADIX_TREE_H
#define BVHKIT_RADIX_TREE_H

/* Length of the common prefix of sorted keys i and i+1; equal keys are told apart by their index
 * (64 + prefix of i ^ (i+1)), so every split is unique. */
inline int split_prefix(__global const ulong* keys, uint i) {
  ulong a = keys[i], b = keys[i + 1];
  return a == b ? 64 + (int)clz(i ^ (i + 1)) : (int)clz(a ^ b);
}

/* Apetrei 2014's parent choice: a node covering [l, r] of n leaves hangs below the neighbouring split with
 * the longer common prefix, split r (as its left child) or split l-1 (as its right child). */
inline bool parent_is_right_split(__global const ulong* keys, uint n, uint l, uint r) {
  return l == 0 || (r != n - 1 && split_prefix(keys, r) > split_prefix(keys, l - 1));
}

#endif
