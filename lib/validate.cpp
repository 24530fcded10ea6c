#include "bvhkit/validate.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace bvhkit {

namespace {
Validation fail(std::string what) { return Validation{false, std::move(what)}; }
std::string node_name(std::size_t i) { return "node " + std::to_string(i); }

bool contains(const BvhNode& outer, const BvhNode& inner) {
  for (int k = 0; k < 3; ++k)
    if (inner.lo[k] < outer.lo[k] || inner.hi[k] > outer.hi[k]) return false;
  return true;
}

// What the leaves are checked against: a mesh's triangles, the caller's boxes, or nothing.
struct PrimitiveBounds {
  const Mesh* mesh = nullptr;
  const std::vector<Aabb>* boxes = nullptr;
  bool known() const { return mesh || boxes; }
  std::size_t count(std::size_t otherwise) const {
    return mesh ? mesh->triangle_count() : boxes ? boxes->size() : otherwise;
  }
  const char* noun() const { return boxes ? "box" : "triangle"; }
  BvhNode box(std::uint32_t t) const {
    BvhNode b;
    if (boxes) {
      for (int k = 0; k < 3; ++k) {
        b.lo[k] = (*boxes)[t].lo[k];
        b.hi[k] = (*boxes)[t].hi[k];
      }
      return b;
    }
    for (int k = 0; k < 3; ++k) {
      b.lo[k] = INFINITY;
      b.hi[k] = -INFINITY;
    }
    for (int v = 0; v < 3; ++v) {
      const float* p = &mesh->positions[3 * std::size_t(mesh->indices[3 * std::size_t(t) + v])];
      for (int k = 0; k < 3; ++k) {
        b.lo[k] = std::min(b.lo[k], p[k]);
        b.hi[k] = std::max(b.hi[k], p[k]);
      }
    }
    return b;
  }
};
}  // namespace

// One pass from the root over the whole tree; with primitives, leaf boxes are checked against theirs.
static Validation check_tree(const HostBvh& bvh, const PrimitiveBounds& prims, const ValidateOptions& options) {
  if (bvh.width != 2 && bvh.width != 4 && bvh.width != 8)
    return fail("width " + std::to_string(bvh.width) + " (2, 4 or 8 expected)");
  if (bvh.compressed && bvh.width != 8) return fail("the compressed layout needs width 8, not " + std::to_string(bvh.width));
  const std::size_t nt = prims.count(bvh.triangle_count);
  const std::string noun = prims.noun();
  if (bvh.triangle_count != nt)
    return fail(noun + " count: the BVH was built for " + std::to_string(bvh.triangle_count) + " " + noun +
                "s, the input has " + std::to_string(nt));
  if (bvh.nodes.empty()) {
    if (nt != 0) return fail("empty tree for " + std::to_string(nt) + " " + noun + "s");
    if (!bvh.refs.empty()) return fail("empty tree with references");
    return {};
  }
  std::vector<std::uint8_t> visited(bvh.nodes.size(), 0);
  std::vector<std::uint32_t> ref_owner(bvh.refs.size(), 0);  // how many leaves claim each reference slot
  std::vector<std::uint32_t> referenced(nt, 0);
  std::vector<std::uint32_t> stack{0};
  std::size_t leaf_refs = 0;
  while (!stack.empty()) {
    std::uint32_t i = stack.back();
    stack.pop_back();
    if (visited[i]) return fail(node_name(i) + " is reachable more than once");
    visited[i] = 1;
    const BvhNode& n = bvh.nodes[i];
    for (int k = 0; k < 3; ++k)
      if (!std::isfinite(n.lo[k]) || !std::isfinite(n.hi[k]) || n.lo[k] > n.hi[k])
        return fail(node_name(i) + " has a non-finite or inverted box");
    if (!is_leaf(n)) {
      std::uint32_t children = child_count(bvh.width, n);
      if (children < 2 || children > bvh.width)
        return fail(node_name(i) + " has " + std::to_string(children) + " children (2.." + std::to_string(bvh.width) +
                    " allowed)");
      for (std::uint32_t k = 0; k < children; ++k) {
        std::uint32_t c = child_index(bvh.width, n, k);
        if (c >= bvh.nodes.size()) return fail(node_name(i) + " has child index " + std::to_string(c) + " out of range");
        if (c == 0) return fail(node_name(i) + " points back at the root");
        if (!contains(n, bvh.nodes[c])) return fail("child box of " + node_name(c) + " is not inside its parent " + node_name(i));
        stack.push_back(c);
      }
      continue;
    }
    std::uint32_t count = leaf_count(n);
    if (count == 0) return fail("leaf " + node_name(i) + " is empty");
    if (bvh.compressed && count > 255)  // CompressedNode counts a leaf's triangles in one byte
      return fail("leaf " + node_name(i) + " holds " + std::to_string(count) +
                  " references; the compressed layout holds at most 255");
    if (std::size_t(n.left) + count > bvh.refs.size())
      return fail("leaf " + node_name(i) + " references slots past the end of the reference array");
    leaf_refs += count;
    for (std::uint32_t r = n.left; r < n.left + count; ++r) {
      if (ref_owner[r]++)
        return fail("leaf " + node_name(i) + " shares reference slot " + std::to_string(r) + " with another leaf");
      std::uint32_t t = bvh.refs[r];
      if (t >= nt) return fail("leaf " + node_name(i) + " references " + noun + " " + std::to_string(t) + ", out of range");
      ++referenced[t];
      if (!prims.known()) continue;
      const BvhNode tri = prims.box(t);
      bool ok = true;
      if (options.allow_duplicate_references) {  // a clipped part: the leaf box must overlap the triangle
        for (int k = 0; k < 3; ++k) ok = ok && n.lo[k] <= tri.hi[k] && tri.lo[k] <= n.hi[k];
      } else {
        ok = contains(n, tri);
      }
      if (!ok) return fail("leaf " + node_name(i) + " box does not enclose " + noun + " " + std::to_string(t));
    }
  }
  for (std::size_t i = 0; i < visited.size(); ++i)
    if (!visited[i]) return fail(node_name(i) + " is not reachable from the root");
  if (leaf_refs != bvh.refs.size())
    return fail("leaves hold " + std::to_string(leaf_refs) + " references, the reference array has " +
                std::to_string(bvh.refs.size()));
  for (std::size_t t = 0; t < nt; ++t) {
    if (referenced[t] == 0) return fail(noun + " " + std::to_string(t) + " is not referenced");
    if (referenced[t] > 1 && !options.allow_duplicate_references)
      return fail(noun + " " + std::to_string(t) + " is referenced " + std::to_string(referenced[t]) + " times");
  }
  return {};
}

Validation validate(const HostBvh& bvh, const Mesh& mesh, const ValidateOptions& options) {
  PrimitiveBounds prims;
  prims.mesh = &mesh;
  return check_tree(bvh, prims, options);
}

Validation validate(const HostBvh& bvh, const std::vector<Aabb>& boxes, const ValidateOptions& options) {
  PrimitiveBounds prims;
  prims.boxes = &boxes;
  return check_tree(bvh, prims, options);
}

Validation validate_structure(const HostBvh& bvh) {
  ValidateOptions options;
  options.allow_duplicate_references = bvh.refs.size() != bvh.triangle_count;  // spatial splits
  return check_tree(bvh, PrimitiveBounds{}, options);
}

}  // namespace bvhkit
