#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "bvhkit/context.hpp"
#include "bvhkit/cost.hpp"
#include "bvhkit/types.h"

namespace bvhkit {

/// An axis-aligned box: a primitive's bounds for build(boxes), validate(boxes) and refit(boxes).
struct Aabb {
  float lo[3];
  float hi[3];
};

/// What a BVH was built with; stored in .bvh files.
struct BuildParams {
  std::string method = "lbvh";
  std::string settings;  ///< the method's own parameters as "key=value ..." (empty when it has none)
  std::uint32_t max_leaf_size = 8;
  CostModel cost;
};

/// A BVH on the host: nodes (root 0) and the reference array that leaves index into (a reference is a
/// triangle id). Leaves are as in BvhNode. Interior nodes: width 2 (a binary tree, as builders make it):
/// left and right are the children; width 4 or 8 (a collapsed tree, see collapse.hpp): the children are
/// the `right` nodes from index `left` on (2 <= right <= width).
struct HostBvh {
  std::uint32_t width = 2;
  bool compressed = false;  ///< width 8: to be traced in the compressed layout (bvh-collapse --layout)
  std::vector<BvhNode> nodes;
  std::vector<std::uint32_t> refs;
  std::uint32_t triangle_count = 0;  ///< triangles of the mesh it was built for (boxes for build(boxes))
  std::uint64_t geometry_hash = 0;   ///< that mesh's Mesh::geometry_hash when known (load_bvh sets it), else 0
  BuildParams params;
};

/// A binary BVH on the device, as every builder produces it. Host copy on demand.
struct Bvh2 {
  Buffer<BvhNode> nodes;
  Buffer<std::uint32_t> refs;
  std::uint32_t triangle_count = 0;
  BuildParams params;

  HostBvh to_host() const;
  static Bvh2 from_host(Context& ctx, const HostBvh& host);
};

/// A wide BVH on the device (width 4 or 8; nodes as in HostBvh), as the optimal collapse produces it.
struct WideBvh {
  std::uint32_t width = 8;
  bool compressed = false;
  Buffer<BvhNode> nodes;
  Buffer<std::uint32_t> refs;
  std::uint32_t triangle_count = 0;
  BuildParams params;

  HostBvh to_host() const;
  static WideBvh from_host(Context& ctx, const HostBvh& host);  ///< host.width must be 4 or 8
};

/// The number of children of interior node n of a tree of the given width, and its k-th child.
inline std::uint32_t child_count(std::uint32_t width, const BvhNode& n) { return width == 2 ? 2u : n.right; }
inline std::uint32_t child_index(std::uint32_t width, const BvhNode& n, std::uint32_t k) {
  return width == 2 ? (k ? n.right : n.left) : n.left + k;
}

/// Shape of a tree, computed on the host.
struct BvhStats {
  std::size_t nodes = 0, interior = 0, leaves = 0, references = 0;
  std::uint32_t max_depth = 0;  ///< edges from the root to the deepest leaf
  double average_leaf_size = 0;
};
BvhStats statistics(const HostBvh& bvh);

}  // namespace bvhkit
