#pragma once
// Small, obviously correct host implementations used as oracles for the device stages.
#include <array>
#include <cstdint>
#include <vector>

#include "bvhkit/build.hpp"
#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit::reference {

struct Box {
  float lo[3], hi[3];
};
/// Bounding box of each triangle.
std::vector<Box> triangle_boxes(const Mesh& mesh);
/// The same 60-bit Morton code as kernels/shared/morton.h, bit by bit.
std::uint64_t morton_code(const float centre[3], const float lo[3], const float hi[3], bool cube_cells);

/// For the sorted keys, the split of each range [first, last] the way Karras' radix tree defines it:
/// the highest bit where keys differ, index order among equal keys. Calls visit(first, last, split) top down.
template <class Visit>
void radix_tree(const std::vector<std::uint64_t>& keys, std::uint32_t first, std::uint32_t last, Visit&& visit);

/// The leaf collapse recomputed recursively on the host in the same float arithmetic as the kernel.
/// Returns the leaves' reference sets (each sorted) and the cost of the collapsed tree's root.
struct Collapsed {
  std::vector<std::vector<std::uint32_t>> leaves;
  float root_cost = 0;
};
Collapsed collapse_leaves(const HostBvh& raw, std::uint32_t root, const std::vector<Box>& prim_boxes, float ct, float ci,
                          std::uint32_t max_leaf);
/// PLOC as plainly as possible: clusters in the given order; each finds its nearest neighbour within the
/// radius (distance: dx*dy + dy*dz + dz*dx of the merged box in float as the kernel computes it, compared
/// on its bits less the low 10; ties to the nearer offset, then to the pair whose lower position is even);
/// mutual pairs merge into the lower position; repeat. The radius doubles each time the clusters have
/// quartered, up to max_radius. A merge creates node (lowest leaf position of the higher cluster) - 1; leaf
/// k is node n-1+k. Returns each interior node's (left, right) children.
std::vector<std::pair<std::uint32_t, std::uint32_t>> ploc(const std::vector<Box>& boxes, std::uint32_t radius,
                                                          std::uint32_t max_radius);
/// H-PLOC as plainly as possible: recursively over the radix tree of the sorted keys, a subtree's clusters
/// are its children's in order, merged by the PLOC iterations above (fixed radius) until at most
/// max_clusters are left, at the root until one is. Numbered as ploc() numbers them.
std::vector<std::pair<std::uint32_t, std::uint32_t>> hploc(const std::vector<std::uint64_t>& keys,
                                                           const std::vector<Box>& boxes, std::uint32_t radius,
                                                           std::uint32_t max_clusters);

/// HLBVH's levels above its clusters as plainly as possible. Clusters are the runs of sorted keys sharing
/// their top `top_bits` bits, given with their subtree roots, boxes and reference counts. A range of
/// clusters splits at the cell boundary (axes in order, then cells in order; the first of equal costs)
/// with the least A(L) N(L) + A(R) N(R) in float as the kernel computes it, partitioned stably, down to
/// single clusters; the node splitting before position s of the order takes the (s-1)-th split between
/// clusters of the radix tree as its index. Returns (node, left, right) of each new node and the root.
struct TopTree {
  std::uint32_t root = 0;
  std::vector<std::array<std::uint32_t, 3>> nodes;
};
TopTree hlbvh_top(const std::vector<std::uint64_t>& keys, std::uint32_t top_bits,
                  const std::vector<std::uint32_t>& cluster_roots, const std::vector<Box>& cluster_boxes,
                  const std::vector<std::uint32_t>& cluster_sizes);

/// Full-sweep SAH as plainly as possible, recursively: references ordered by centroid on each axis (ties
/// by index); a range [s, e) takes, over all three axes and positions, the split with the least
/// A(L)|L| + A(R)|R| in float as the kernel computes it (equal costs: the most balanced, then the kernel's
/// key order), is partitioned stably in all three orders, down to single references. The node splitting
/// [s, e) before m is node m-1, leaf p is node n-1+p. Returns each interior node's children and the final
/// order of the references.
struct SahTree {
  std::vector<std::pair<std::uint32_t, std::uint32_t>> children;
  std::vector<std::uint32_t> refs;
};
SahTree full_sweep_sah(const std::vector<Box>& boxes);

/// SBVH (Stich et al. 2009) as plainly as possible, recursively, down to single references: the full
/// object sweep as full_sweep_sah, over the references ordered by their triangle's centre (ties by
/// triangle), so a clipped part keeps its triangle's place as on the device (Stich et al. sort the parts'
/// own centres: 172.0 instead of 174.6 on crytek_sponza, but 71.5 / 129.5 instead of 70.8 / 127.2 on
/// dream_apartment / reciprocating_saw); when the best object split's children overlap by more than
/// alpha * A(root), spatial splits over `bins` bins per axis with each reference's triangle clipped to
/// every bin it spans (kernels/shared/clip.h, the kernels' own code); the spatial split wins where it
/// costs less than spatial_bias times the object split. A spatial split
/// sends straddling references to both sides (clipped) unless putting one on one side only is cheaper
/// ("unsplitting"); spatial splits stop below max_depth and once the references reach 2x the triangles
/// (then object splits, which always shrink both sides, finish the tree). Leaf p holds reference p.
struct SbvhTree {
  HostBvh raw;                  ///< single-reference leaves; raw.refs[p] = the triangle of reference p
  std::vector<Box> ref_boxes;   ///< reference p's (clipped) box
  std::uint32_t root = 0;
  std::size_t spatial_splits = 0;
};
SbvhTree sbvh(const Mesh& mesh, std::uint32_t bins = 128, float alpha = 1e-5f, std::uint32_t max_depth = 64,
              float spatial_bias = SbvhOptions{}.spatial_bias);
/// Its normalised SAH cost once collapsed as the builders' trees are (collapse_leaves over the references'
/// own, clipped boxes; ct 3, ci 2, leaves of at most 8): comparable with sah_cost of a built BVH.
double collapsed_cost(const SbvhTree& tree);

/// A raw binary tree with the leaf collapse's per-node values, as the builders keep it on the device.
struct RawTree {
  std::vector<BvhNode> nodes;
  std::vector<std::uint32_t> parents, sizes, flags;
  std::vector<float> costs;
  std::uint32_t root = 0;
};
/// One ATRBVH pass as plainly as possible, in post-order: each interior node gets its box, size and leaf
/// collapse cost from its children; one with at least gamma references forms a treelet of `treelet`
/// leaves (expanding the leaf of largest area, the first of equals), rebuilds it by merging the closest
/// pair (merged box area; the first pair of equals) and keeps it when its cost drops. The same float
/// arithmetic as the kernel.
void atrbvh_pass(RawTree& tree, std::uint32_t gamma, std::uint32_t treelet, float ct, float ci, std::uint32_t max_leaf);

/// The optimal collapse's DP (Ylitie et al. 2017) recursively on the host, in the same float arithmetic as
/// kernels/collapse/collapse.cl: the cost of the binary tree's root as the wide root (a leaf or interior).
float collapse_dp_cost(const HostBvh& binary, std::uint32_t width, std::uint32_t max_leaf, std::uint32_t leaf_cost_multiple);
/// The optimal collapse's cost by exhaustive search, independent of the DP: every wide node takes every set
/// of at most `width` descendants that cuts its subtree, every child is a leaf (when small enough) or a wide
/// node, in double precision. Exponential: for trees of a few dozen nodes.
double exhaustive_collapse_cost(const HostBvh& binary, std::uint32_t width, std::uint32_t max_leaf);
/// The usual greedy collapse: a wide node starts with its binary node's two children and repeatedly opens
/// its interior child of largest area until it has `width` children or none left to open; binary leaves
/// stay leaves. Returns the wide tree (children contiguous).
HostBvh greedy_collapse(const HostBvh& binary, std::uint32_t width);

/// Leaf reference sets of a tree, each sorted, the list sorted.
std::vector<std::vector<std::uint32_t>> leaf_sets(const HostBvh& bvh);

// ---- template definition ----
inline int common_prefix(const std::vector<std::uint64_t>& k, std::uint32_t i, std::uint32_t j) {
  if (k[i] == k[j]) return 64 + __builtin_clz(i ^ j);
  return __builtin_clzll(k[i] ^ k[j]);
}

// The split of [first, last] (first < last): the last index whose common prefix with `first` is longer
// than the range's.
inline std::uint32_t radix_split(const std::vector<std::uint64_t>& keys, std::uint32_t first, std::uint32_t last) {
  int node_prefix = common_prefix(keys, first, last);
  std::uint32_t split = first;
  for (std::uint32_t i = first + 1; i <= last; ++i)
    if (common_prefix(keys, first, i) > node_prefix) split = i;
  return split;
}

template <class Visit>
void radix_tree(const std::vector<std::uint64_t>& keys, std::uint32_t first, std::uint32_t last, Visit&& visit) {
  if (first == last) return;
  std::uint32_t split = radix_split(keys, first, last);
  visit(first, last, split);
  radix_tree(keys, first, split, visit);
  radix_tree(keys, split + 1, last, visit);
}

}  // namespace bvhkit::reference
