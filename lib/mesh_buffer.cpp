#include "bvhkit/mesh_buffer.hpp"

#include "bvhkit/error.hpp"
#include "cl.hpp"

namespace bvhkit {

DeviceMesh::DeviceMesh(Context& ctx, const Mesh& mesh) {
  if (mesh.positions.size() % 3 || mesh.indices.size() % 3)
    throw Error("mesh: positions and indices must hold multiples of 3 values");
  if (mesh.triangle_count() >= (1u << 31) || mesh.vertex_count() >= (1u << 31))
    throw Error("mesh: more than 2^31 triangles or vertices are not supported");
  triangle_count = std::uint32_t(mesh.triangle_count());
  vertex_count = std::uint32_t(mesh.vertex_count());
  detail::AllocationPurpose purpose(ctx, "the mesh's " + std::to_string(triangle_count) + " triangles on the device");
  positions = Buffer<float>(ctx, mesh.positions);
  indices = Buffer<std::uint32_t>(ctx, mesh.indices);
}

}  // namespace bvhkit
