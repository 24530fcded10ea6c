#pragma once
// The checks of the caller's input that build, refit and the tracer make: boxes on the host, meshes on the
// device.
#include <cmath>
#include <string>
#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/context.hpp"
#include "bvhkit/error.hpp"
#include "bvhkit/types.h"

namespace bvhkit::detail {

/// Throws Error naming the first box that is not finite or has lo > hi; `who` starts the message.
inline void check_boxes(const std::vector<Aabb>& boxes, const char* who) {
  for (std::size_t i = 0; i < boxes.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      if (!std::isfinite(boxes[i].lo[k]) || !std::isfinite(boxes[i].hi[k]))
        throw Error(std::string(who) + ": box " + std::to_string(i) + " is not finite");
      if (boxes[i].lo[k] > boxes[i].hi[k])
        throw Error(std::string(who) + ": box " + std::to_string(i) + " has lo > hi on axis " + "xyz"[k]);
    }
}

/// Throws Error, `who` first, for the BVHKIT_INPUT_* flags a mesh's kernels raised in errors[0]
/// (kernels/shared/mesh_input.h: primitives.cl's triangle_boxes, refit.cl, traversal_layout.cl's
/// gather_leaves). Empty: checked on the host.
inline void throw_input_errors(const Buffer<std::uint32_t>& errors, const char* who) {
  if (errors.size() == 0) return;
  std::uint32_t flag = errors.download_one(0);
  if (flag & BVHKIT_INPUT_NONFINITE) throw Error(std::string(who) + ": the mesh has a non-finite vertex position");
  if (flag & BVHKIT_INPUT_INDEX) throw Error(std::string(who) + ": the mesh has a vertex index out of range");
}

}  // namespace bvhkit::detail
