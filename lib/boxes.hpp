#pragma once
// The checks every entry point that takes the caller's boxes makes (build, refit).
#include <cmath>
#include <string>
#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/error.hpp"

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

}  // namespace bvhkit::detail
