#include "bvhkit/trace.hpp"

#include <cmath>

#include "../cl.hpp"
#include "../primitives/primitives.hpp"

namespace bvhkit {

struct Tracer::State {
  Context* ctx;
  TraceOptions options;
  Buffer<TraversalNode> pairs;  // Layout::Pairs
  Buffer<BvhNode> nodes;        // Layout::Nodes
  Buffer<cl_float4> triangles;  // 3 per reference, in reference order
  std::uint32_t root_leaf_count = 0;
  bool empty = false;
  Buffer<std::uint32_t> next_ray, overflow;  // the persistent mode's ray counter; the stack overflow flag
};

static std::string defines(const TraceOptions& o, Query q) {
  return "-DLAYOUT_BVH2=" + std::to_string(o.layout == TraceOptions::Layout::Nodes) +
         " -DANY_HIT=" + std::to_string(q == Query::Any) + " -DORDERED=" + std::to_string(o.nearest_first) +
         " -DRAYS_PER_ITEM=" + std::to_string(o.rays_per_item) + " -DPERSISTENT=" + std::to_string(o.persistent) +
         " -DSTACK_SIZE=" + std::to_string(o.stack_size);
}

std::string describe(const TraceOptions& o) { return defines(o, Query::Closest); }

Tracer::Tracer(Context& ctx, const Bvh2& bvh, const DeviceMesh& mesh, const TraceOptions& options)
    : s_(std::make_unique<State>()) {
  if (options.rays_per_item < 1 || options.rays_per_item > 8)
    throw Error("trace: rays_per_item must be in 1..8, got " + std::to_string(options.rays_per_item));
  detail::AllocationPurpose purpose(ctx, "the tracer's nodes and triangles");
  if (options.local_size < 1 || options.local_size > 1024)
    throw Error("trace: local_size must be in 1..1024, got " + std::to_string(options.local_size));
  if (options.stack_size < 8 || options.stack_size > 1024)
    throw Error("trace: stack_size must be in 8..1024, got " + std::to_string(options.stack_size));
  if (bvh.triangle_count != mesh.triangle_count)
    throw Error("trace: the BVH was built for " + std::to_string(bvh.triangle_count) + " triangles, the mesh has " +
                std::to_string(mesh.triangle_count));
  State& s = *s_;
  s.ctx = &ctx;
  s.options = options;
  s.next_ray = Buffer<std::uint32_t>(ctx, 1);
  s.overflow = Buffer<std::uint32_t>(ctx, 1);
  std::uint32_t n = std::uint32_t(bvh.nodes.size()), refs = std::uint32_t(bvh.refs.size());
  if (n == 0) {
    s.empty = true;
    return;
  }
  auto& impl = ctx.impl();
  const char* src = "trace/traversal_layout.cl";
  s.triangles = Buffer<cl_float4>(ctx, 3 * std::size_t(refs));
  detail::launch(ctx, impl.kernel(src, "gather_triangles"), refs, 64, bvh.refs, refs, mesh.positions, mesh.indices,
                 s.triangles);
  BvhNode root = bvh.nodes.download_one(0);
  if (is_leaf(root)) {
    s.root_leaf_count = leaf_count(root);
    return;
  }
  if (options.layout == TraceOptions::Layout::Nodes) {
    s.nodes = Buffer<BvhNode>(ctx, n);
    s.nodes.copy_from(bvh.nodes);
    return;
  }
  Buffer<std::uint32_t> flags(ctx, n), new_index(ctx, n);
  detail::launch(ctx, impl.kernel(src, "interior_flags"), n, 64, bvh.nodes, n, flags);
  std::uint32_t interior = detail::exclusive_scan(ctx, flags, n, new_index);
  s.pairs = Buffer<TraversalNode>(ctx, interior);
  detail::launch(ctx, impl.kernel(src, "traversal_nodes"), n, 64, bvh.nodes, n, new_index, s.pairs);
}

Tracer::~Tracer() = default;
Tracer::Tracer(Tracer&&) noexcept = default;
Tracer& Tracer::operator=(Tracer&&) noexcept = default;
const TraceOptions& Tracer::options() const { return s_->options; }

void Tracer::trace(const Buffer<Ray>& rays, Buffer<Hit>& hits, Query query, std::uint32_t count) {
  State& s = *s_;
  if (count == 0) count = std::uint32_t(rays.size());
  if (count > rays.size()) throw Error("trace: asked for " + std::to_string(count) + " rays of a buffer of " + std::to_string(rays.size()));
  if (hits.size() < count) throw Error("trace: the hit buffer holds " + std::to_string(hits.size()) + " hits, " + std::to_string(count) + " needed");
  if (count == 0) return;
  if (s.empty) {  // no triangles: every ray misses
    std::vector<Hit> miss(count, Hit{INFINITY, BVHKIT_INVALID, 0, 0});
    hits.upload(miss);
    return;
  }
  const TraceOptions& o = s.options;
  std::uint32_t items = (count + o.rays_per_item - 1) / o.rays_per_item;
  std::uint32_t padded = std::uint32_t(detail::round_up(items, o.local_size));
  std::uint32_t start = padded * o.rays_per_item;
  s.next_ray.upload(&start, 1);
  s.overflow.fill_zero();
  auto& k = s.ctx->impl().kernel("trace/trace_bvh2.cl", "trace", defines(o, query));
  bool pairs = o.layout == TraceOptions::Layout::Pairs && s.root_leaf_count == 0;
  if (pairs)
    detail::launch(*s.ctx, k, items, o.local_size, s.pairs, s.triangles, s.root_leaf_count, rays, count, hits,
                   s.next_ray, s.overflow);
  else
    detail::launch(*s.ctx, k, items, o.local_size, s.nodes, s.triangles, s.root_leaf_count, rays, count, hits,
                   s.next_ray, s.overflow);
  if (s.overflow.download_one(0))
    throw Error("trace: the BVH is deeper than the traversal stack (" + std::to_string(o.stack_size) +
                " entries): raise TraceOptions::stack_size");
}

std::vector<Hit> Tracer::trace(const std::vector<Ray>& rays, Query query) {
  if (rays.empty()) return {};
  Buffer<Ray> d_rays(*s_->ctx, rays);
  Buffer<Hit> d_hits(*s_->ctx, rays.size());
  trace(d_rays, d_hits, query);
  return d_hits.download();
}

}  // namespace bvhkit
