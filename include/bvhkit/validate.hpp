#pragma once
#include <string>

#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit {

struct ValidateOptions {
  /// Builders with spatial splits reference a triangle more than once; others exactly once.
  bool allow_duplicate_references = false;
};

struct Validation {
  bool ok = true;
  std::string error;  ///< the first violation found, by name; empty when ok
  explicit operator bool() const { return ok; }
};

/// Checks the tree against the mesh: every node reachable exactly once from the root, child boxes inside
/// their parent's, leaf boxes enclosing their triangles, no empty leaf, every triangle referenced (exactly
/// once unless duplicates are allowed), reference ids in range, counts consistent.
Validation validate(const HostBvh& bvh, const Mesh& mesh, const ValidateOptions& options = {});
/// The same checks for a tree of build(boxes): leaf boxes must enclose their boxes.
Validation validate(const HostBvh& bvh, const std::vector<Aabb>& boxes, const ValidateOptions& options = {});

/// The same checks without the mesh (all but leaf boxes against triangles), in one O(n) pass: every node
/// reachable exactly once from the root (no cycle, no shared child), child boxes inside their parent's,
/// leaves that fit the reference array without sharing slots, references in range and, unless the tree
/// has more references than triangles (spatial splits), each triangle exactly once; leaves of at most 255
/// references in a tree meant for the compressed layout (its nodes count them in a byte). load_bvh and
/// Bvh2/WideBvh::from_host refuse a tree that fails it.
Validation validate_structure(const HostBvh& bvh);

}  // namespace bvhkit
