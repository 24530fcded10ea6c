#include "bvhkit/refit.hpp"

#include "../cl.hpp"

namespace bvhkit {

namespace {

void refit_nodes(Context& ctx, Buffer<BvhNode>& nodes, const Buffer<std::uint32_t>& refs, std::uint32_t width,
                 std::uint32_t tree_triangles, const DeviceMesh& mesh) {
  if (mesh.triangle_count != tree_triangles)
    throw Error("refit: the mesh has " + std::to_string(mesh.triangle_count) + " triangles, the tree was built for " +
                std::to_string(tree_triangles));
  const std::uint32_t n = std::uint32_t(nodes.size());
  if (n == 0) return;
  detail::AllocationPurpose purpose(ctx, "the refit");
  auto& impl = ctx.impl();
  const std::string defines = "-DWIDTH=" + std::to_string(width);
  Buffer<std::uint32_t> parent(ctx, n), arrivals(ctx, n);
  parent.fill_words(BVHKIT_INVALID);
  arrivals.fill_zero();
  detail::launch(ctx, impl.kernel("refit/refit.cl", "parents", defines), n, 64, nodes, n, parent);
  detail::launch(ctx, impl.kernel("refit/refit.cl", "refit", defines), n, 64, nodes, n, refs, std::uint32_t(refs.size()),
                 mesh.positions, mesh.indices, parent, arrivals);
}

}  // namespace

void refit(Context& ctx, Bvh2& bvh, const DeviceMesh& mesh) { refit_nodes(ctx, bvh.nodes, bvh.refs, 2, bvh.triangle_count, mesh); }
void refit(Context& ctx, WideBvh& bvh, const DeviceMesh& mesh) {
  refit_nodes(ctx, bvh.nodes, bvh.refs, bvh.width, bvh.triangle_count, mesh);
}
void refit(Context& ctx, Bvh2& bvh, const Mesh& mesh) { refit(ctx, bvh, DeviceMesh(ctx, mesh)); }
void refit(Context& ctx, WideBvh& bvh, const Mesh& mesh) { refit(ctx, bvh, DeviceMesh(ctx, mesh)); }

}  // namespace bvhkit
