#include "bvhkit/mesh_buffer.hpp"

#include "bvhkit/error.hpp"
#include "cl.hpp"

namespace bvhkit {

namespace {

void check_mesh(const Mesh& mesh) {
  if (mesh.positions.size() % 3 || mesh.indices.size() % 3)
    throw Error("mesh: positions and indices must hold multiples of 3 values");
  if (mesh.triangle_count() >= (1u << 31) || mesh.vertex_count() >= (1u << 31))
    throw Error("mesh: more than 2^31 triangles or vertices are not supported");
}

// A read-only buffer over the caller's memory (CL_MEM_USE_HOST_PTR).
template <class T>
Buffer<T> in_place(Context& ctx, const std::vector<T>& v) {
  if (v.empty()) return Buffer<T>(ctx, 0);
  cl_int rc;
  cl_mem m = clCreateBuffer(ctx.impl().context, CL_MEM_READ_ONLY | CL_MEM_USE_HOST_PTR, v.size() * sizeof(T),
                            const_cast<T*>(v.data()), &rc);
  detail::check(rc, "clCreateBuffer(CL_MEM_USE_HOST_PTR) of the mesh");
  Buffer<T> b = Buffer<T>::wrap(ctx, m, v.size());  // retains it
  clReleaseMemObject(m);
  return b;
}

}  // namespace

DeviceMesh::DeviceMesh(Context& ctx, const Mesh& mesh) {
  check_mesh(mesh);
  triangle_count = std::uint32_t(mesh.triangle_count());
  vertex_count = std::uint32_t(mesh.vertex_count());
  detail::AllocationPurpose purpose(ctx, "the mesh's " + std::to_string(triangle_count) + " triangles on the device");
  positions = Buffer<float>(ctx, mesh.positions);
  indices = Buffer<std::uint32_t>(ctx, mesh.indices);
}

namespace detail {

DeviceMesh mesh_in_place(Context& ctx, const Mesh& mesh) {
  if (!ctx.impl().info.plain_cpu) return DeviceMesh(ctx, mesh);
  check_mesh(mesh);
  DeviceMesh d;
  d.triangle_count = std::uint32_t(mesh.triangle_count());
  d.vertex_count = std::uint32_t(mesh.vertex_count());
  d.positions = in_place(ctx, mesh.positions);
  d.indices = in_place(ctx, mesh.indices);
  return d;
}

}  // namespace detail

}  // namespace bvhkit
