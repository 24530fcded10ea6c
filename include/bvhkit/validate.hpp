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

}  // namespace bvhkit
