#include "bvhkit/refit.hpp"

#include "../boxes.hpp"
#include "../cl.hpp"

namespace bvhkit {

namespace {

// The primitives' new bounds on the device: a mesh's vertices and indices, or the caller's boxes (6 floats
// each; `indices` then unused, a placeholder word).
struct RefitInput {
  const Buffer<float>& geometry;
  const Buffer<std::uint32_t>& indices;
  std::uint32_t count, vertex_count;
  bool boxes;
};

void refit_nodes(Context& ctx, Buffer<BvhNode>& nodes, const Buffer<std::uint32_t>& refs, std::uint32_t width,
                 std::uint32_t tree_primitives, const RefitInput& in) {
  if (in.count != tree_primitives)
    throw Error(std::string(in.boxes ? "refit: the box list has " : "refit: the mesh has ") + std::to_string(in.count) +
                (in.boxes ? " boxes" : " triangles") + ", the tree was built for " + std::to_string(tree_primitives));
  const std::uint32_t n = std::uint32_t(nodes.size());
  if (n == 0) return;
  detail::AllocationPurpose purpose(ctx, "the refit");
  auto& impl = ctx.impl();
  const std::string defines = "-DWIDTH=" + std::to_string(width) + (in.boxes ? " -DBOXES" : "");
  Buffer<std::uint32_t> parent(ctx, n), arrivals(ctx, n), errors(ctx, 1);
  parent.fill_words(BVHKIT_INVALID);
  arrivals.fill_zero();
  errors.fill_zero();
  detail::launch(ctx, impl.kernel("refit/refit.cl", "parents", defines), n, 64, nodes, n, width, parent);
  detail::launch(ctx, impl.kernel("refit/refit.cl", "refit", defines), n, 64, nodes, n, refs, std::uint32_t(refs.size()),
                 in.geometry, in.indices, in.vertex_count, parent, arrivals, errors);
  detail::throw_input_errors(errors, "refit");
}

// The refit to the caller's boxes, uploaded as 6 floats each once checked.
void refit_to_boxes(Context& ctx, Buffer<BvhNode>& nodes, const Buffer<std::uint32_t>& refs, std::uint32_t width,
                    std::uint32_t tree_primitives, const std::vector<Aabb>& boxes) {
  detail::check_boxes(boxes, "refit");
  static_assert(sizeof(Aabb) == 6 * sizeof(float), "Aabb is lo[3], hi[3]");
  Buffer<float> geometry(ctx, 6 * boxes.size());
  geometry.upload(reinterpret_cast<const float*>(boxes.data()), 6 * boxes.size());
  Buffer<std::uint32_t> unused(ctx, 1);
  refit_nodes(ctx, nodes, refs, width, tree_primitives, {geometry, unused, std::uint32_t(boxes.size()), 0, true});
}

}  // namespace

void refit(Context& ctx, Bvh2& bvh, const DeviceMesh& mesh) {
  refit_nodes(ctx, bvh.nodes, bvh.refs, 2, bvh.triangle_count, {mesh.positions, mesh.indices, mesh.triangle_count, mesh.vertex_count, false});
}
void refit(Context& ctx, WideBvh& bvh, const DeviceMesh& mesh) {
  refit_nodes(ctx, bvh.nodes, bvh.refs, bvh.width, bvh.triangle_count,
              {mesh.positions, mesh.indices, mesh.triangle_count, mesh.vertex_count, false});
}
void refit(Context& ctx, Bvh2& bvh, const Mesh& mesh) { refit(ctx, bvh, DeviceMesh(ctx, mesh)); }
void refit(Context& ctx, WideBvh& bvh, const Mesh& mesh) { refit(ctx, bvh, DeviceMesh(ctx, mesh)); }

void refit(Context& ctx, Bvh2& bvh, const std::vector<Aabb>& boxes) {
  refit_to_boxes(ctx, bvh.nodes, bvh.refs, 2, bvh.triangle_count, boxes);
}
void refit(Context& ctx, WideBvh& bvh, const std::vector<Aabb>& boxes) {
  refit_to_boxes(ctx, bvh.nodes, bvh.refs, bvh.width, bvh.triangle_count, boxes);
}

}  // namespace bvhkit
