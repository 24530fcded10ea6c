#include <utility>
#include <vector>

#include "bvhkit/bvh.hpp"

namespace bvhkit {

BvhStats statistics(const HostBvh& bvh) {
  BvhStats s;
  s.nodes = bvh.nodes.size();
  s.references = bvh.refs.size();
  if (bvh.nodes.empty()) return s;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> stack{{0, 0}};  // node, depth
  std::size_t leaf_refs = 0;
  while (!stack.empty()) {
    auto [i, depth] = stack.back();
    stack.pop_back();
    if (i >= bvh.nodes.size() || stack.size() > bvh.nodes.size()) break;  // malformed: validate() names it
    const BvhNode& n = bvh.nodes[i];
    if (is_leaf(n)) {
      ++s.leaves;
      leaf_refs += leaf_count(n);
      if (depth > s.max_depth) s.max_depth = depth;
    } else {
      ++s.interior;
      for (std::uint32_t k = 0; k < child_count(bvh.width, n) && k <= bvh.width; ++k)
        stack.push_back({child_index(bvh.width, n, k), depth + 1});
    }
  }
  s.average_leaf_size = s.leaves ? double(leaf_refs) / double(s.leaves) : 0;
  return s;
}

}  // namespace bvhkit
