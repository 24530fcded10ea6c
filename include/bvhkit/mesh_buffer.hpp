#pragma once
#include <cstdint>

#include "bvhkit/context.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit {

/// A mesh's positions and indices on the device (what builders and traversal read).
struct DeviceMesh {
  Buffer<float> positions;
  Buffer<std::uint32_t> indices;
  std::uint32_t triangle_count = 0;
  std::uint32_t vertex_count = 0;

  DeviceMesh() = default;
  /// Uploads the mesh. Throws Error when it has more than 2^31 triangles or vertices.
  DeviceMesh(Context& ctx, const Mesh& mesh);
};

}  // namespace bvhkit
