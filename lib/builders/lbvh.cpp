#include <algorithm>
#include <cmath>

#include "../boxes.hpp"
#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {

static const char* source = "builders/lbvh.cl";

Primitives triangle_primitives(Context& ctx, const DeviceMesh& mesh) {
  Primitives p;
  const std::uint32_t n = p.count = mesh.triangle_count;
  p.mesh = &mesh;
  std::uint32_t chunks = chunk_count(n), chunk = (n + chunks - 1) / chunks;
  p.lo = Buffer<cl_float4>(ctx, n);
  p.hi = Buffer<cl_float4>(ctx, n);
  p.centre_bounds = Buffer<cl_float4>(ctx, 2 * chunks);
  p.errors = Buffer<std::uint32_t>(ctx, chunks);
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel(source, "triangle_boxes"), chunks, 1, mesh.positions, mesh.indices, n, mesh.vertex_count,
         chunk, p.lo, p.hi, p.centre_bounds, p.errors);
  launch(ctx, impl.kernel(source, "reduce_bounds"), 1, 1, p.centre_bounds, p.errors, chunks);
  return p;
}

Primitives box_primitives(Context& ctx, const std::vector<Aabb>& boxes) {
  if (boxes.size() >= (std::size_t(1) << 31))
    throw Error("build: at most 2^31 - 1 boxes are supported, got " + std::to_string(boxes.size()));
  check_boxes(boxes, "build");
  const std::uint32_t n = std::uint32_t(boxes.size());
  std::vector<cl_float4> lo(n), hi(n), bounds(2);
  for (int k = 0; k < 4; ++k) {
    bounds[0].s[k] = k < 3 ? INFINITY : 0.0f;
    bounds[1].s[k] = k < 3 ? -INFINITY : 0.0f;
  }
  for (std::uint32_t i = 0; i < n; ++i) {
    const Aabb& b = boxes[i];
    for (int k = 0; k < 3; ++k) {
      // The centre as the kernels take it (morton.h, sah.cl: (lo + hi) / 2 in float).
      float c = 0.5f * (b.lo[k] + b.hi[k]);
      bounds[0].s[k] = std::min(bounds[0].s[k], c);
      bounds[1].s[k] = std::max(bounds[1].s[k], c);
      lo[i].s[k] = b.lo[k];
      hi[i].s[k] = b.hi[k];
    }
    lo[i].s[3] = hi[i].s[3] = 0.0f;
  }
  Primitives p;
  p.count = n;
  p.lo = Buffer<cl_float4>(ctx, lo);
  p.hi = Buffer<cl_float4>(ctx, hi);
  p.centre_bounds = Buffer<cl_float4>(ctx, bounds);
  return p;
}

void throw_input_errors(const Buffer<std::uint32_t>& errors) {
  if (errors.size() == 0) return;  // checked on the host
  std::uint32_t flag = errors.download_one(0);
  if (flag & 1u) throw Error("build: the mesh has a non-finite vertex position");
  if (flag & 2u) throw Error("build: the mesh has a vertex index out of range");
}

void morton_codes(Context& ctx, const Buffer<cl_float4>& prim_lo, const Buffer<cl_float4>& prim_hi, std::uint32_t n,
                  const Buffer<cl_float4>& centre_bounds, Buffer<std::uint64_t>& keys, Buffer<std::uint32_t>& values) {
  keys = Buffer<std::uint64_t>(ctx, n);
  values = Buffer<std::uint32_t>(ctx, n);
  launch(ctx, ctx.impl().kernel(source, "morton_codes"), n, 64, prim_lo, prim_hi, n, centre_bounds, keys, values);
}

void hierarchy(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n, const BuildOptions& options,
               RawTree& t) {
  t.allocate_binary(ctx, n);
  Buffer<std::uint32_t> ends(ctx, n > 1 ? n - 1 : 0);
  ends.fill_words(BVHKIT_INVALID);
  Buffer<cl_float4> sorted_lo(ctx, n), sorted_hi(ctx, n);
  auto& impl = ctx.impl();
  launch(ctx, impl.kernel(source, "gather_boxes"), n, 64, t.refs, n, t.prim_lo, t.prim_hi, sorted_lo, sorted_hi);
  launch(ctx, impl.kernel(source, "hierarchy_bottom_up"), n, 64, sorted_keys, n, sorted_lo, sorted_hi, t.nodes,
         t.parents, ends, t.root, t.sizes, t.costs, t.flags, options.cost.ct, options.cost.ci, options.max_leaf_size);
  t.bottom_up_done = true;
}

Buffer<std::uint64_t> morton_order(Context& ctx, Primitives& in, RawTree& t, PhaseTimer& timer) {
  const std::uint32_t n = in.count;
  t.take_primitives(in);
  Buffer<std::uint64_t> keys;
  morton_codes(ctx, t.prim_lo, t.prim_hi, n, in.centre_bounds, keys, t.refs);
  timer.mark("morton codes");
  radix_sort(ctx, keys, t.refs, n, 60);
  timer.mark("radix sort");
  return keys;
}

RawTree lbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer,
             Buffer<std::uint64_t>* keys_out) {
  RawTree t;
  const std::uint32_t n = in.count;
  Buffer<std::uint64_t> keys = morton_order(ctx, in, t, timer);
  hierarchy(ctx, keys, n, options, t);
  timer.mark("hierarchy, boxes and leaf costs (bottom-up)");
  if (keys_out) *keys_out = std::move(keys);
  return t;
}

}  // namespace bvhkit::detail
