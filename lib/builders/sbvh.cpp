// SBVH (kernels/builders/sbvh.cl): the full-sweep SAH's centroid orders and sweeps (sah.cl), then one level of
// nodes per round of launches, with spatial splits duplicating references, until every segment is small;
// the final numbering, sah.cl's small-segment finish and the shared leaf collapse do the rest.
#include <memory>
#include <string>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {
namespace {

constexpr std::uint32_t small = 8;  // segments this small take no spatial split (as in the host reference)
constexpr std::uint32_t key_of_plus_infinity = 0xff800000u, key_of_minus_infinity = 0x007fffffu;  // sbvh.cl's float_key

// One level's references in the three orders (triangle, box, id = position in order 0), and the values
// kept at each segment's start.
struct Level {
  std::uint32_t n;
  Buffer<std::uint32_t> tri, ids;
  Buffer<cl_float4> lo, hi;
  Buffer<cl_uint2> seg, up;
  Buffer<std::uint32_t> tag, budget;
  Level(Context& ctx, std::uint32_t count)
      : n(count), tri(ctx, 3 * std::size_t(count)), ids(ctx, 3 * std::size_t(count)), lo(ctx, 3 * std::size_t(count)),
        hi(ctx, 3 * std::size_t(count)), seg(ctx, count), up(ctx, count), tag(ctx, count), budget(ctx, count) {}
};

// An empty union of boxes as sbvh.cl's atomic keys: lows at +inf, highs at -inf.
void clear_boxes(Buffer<std::uint32_t>& lo_keys, Buffer<std::uint32_t>& hi_keys) {
  lo_keys.fill_words(key_of_plus_infinity);
  hi_keys.fill_words(key_of_minus_infinity);
}

}  // namespace

RawTree sbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer, BuildStats* stats) {
  if (!in.mesh) throw Error("build: sbvh needs triangles (its spatial splits clip them), not boxes");
  const DeviceMesh& mesh = *in.mesh;
  RawTree t;
  const std::uint32_t n = in.count;
  if (n >= (1u << 27)) throw Error("sbvh: at most 2^27 triangles are supported, got " + std::to_string(n));
  t.take_primitives(in);
  const std::string sah_src = "builders/sah.cl", src = "builders/sbvh.cl";
  const std::string defines = "-DSMALL=" + std::to_string(small) + " -DBINS=" + std::to_string(options.sbvh.bins);
  const std::uint32_t bins = options.sbvh.bins;
  auto& impl = ctx.impl();

  auto cur = std::make_unique<Level>(ctx, n);
  {
    centroid_orders(ctx, defines, t.prim_lo, t.prim_hi, n, cur->tri, cur->lo, cur->hi);
    Buffer<std::uint32_t> position0(ctx, n);
    launch(ctx, impl.kernel(src, "init_level", defines), n, 64, n, n, cur->tri, position0, cur->seg, cur->up, cur->tag,
           cur->budget);
    launch(ctx, impl.kernel(src, "init_ids", defines), 2 * std::size_t(n), 64, n, cur->tri, position0, cur->ids);
  }
  timer.mark("sbvh: centroid orders (3 sorts)");

  // The levels' nodes: a parent (node, side) each; at most one per final reference, at most 2n of them.
  Buffer<cl_uint2> node_up(ctx, 2 * std::size_t(n));
  Buffer<std::uint32_t> active(ctx, 1), spatial_splits(ctx, 1), skipped(ctx, 1);
  Buffer<float> root_area(ctx, 1);
  spatial_splits.fill_zero();
  skipped.fill_zero();
  std::uint32_t first_node = 0;
  for (std::uint32_t depth = 0, large = n > small ? 1 : 0; large > 0; ++depth) {
    const std::uint32_t r = cur->n, chunks = chunk_count(r), chunk = (r + chunks - 1) / chunks;
    const std::size_t r2 = 2 * std::size_t(r);
    const cl_uint allowed = depth < options.sbvh.max_depth;
    // The object split of every large segment (sah.cl's sweeps).
    Buffer<std::uint64_t> best(ctx, r);
    Buffer<cl_float4> carry(ctx, 12 * std::size_t(chunks)), carry_in(ctx, 12 * std::size_t(chunks));
    Buffer<float> left_area(ctx, 3 * std::size_t(r));
    best.fill_words(0xffffffffu);
    launch(ctx, impl.kernel(sah_src, "sweep_chunks", defines), 3 * chunks, 1, r, chunk, cur->seg, cur->lo, cur->hi, carry);
    launch(ctx, impl.kernel(sah_src, "sweep_carries", defines), 1, 1, r, chunk, chunks, cur->seg, carry, carry_in);
    launch(ctx, impl.kernel(sah_src, "sweep_costs", defines), 3 * chunks, 1, r, chunk, cur->seg, cur->lo, cur->hi,
           carry_in, left_area, best);

    // Spatial split candidates, their bins and the cheaper split.
    Buffer<std::uint8_t> kind(ctx, r);
    Buffer<std::uint64_t> spatial_best(ctx, r);
    Buffer<cl_float4> node_lo(ctx, allowed ? r : 1), node_hi(ctx, allowed ? r : 1);
    Buffer<std::uint32_t> child_lo(ctx, allowed ? 4 * r2 : 4), child_hi(ctx, allowed ? 4 * r2 : 4);
    Buffer<std::uint32_t> counts(ctx, r2);
    Buffer<cl_float4> part_lo(ctx, allowed ? r2 : 1), part_hi(ctx, allowed ? r2 : 1);
    Buffer<std::uint8_t> side(ctx, r);
    if (allowed) {
      clear_boxes(child_lo, child_hi);
      launch(ctx, impl.kernel(src, "object_boxes", defines), 3 * chunks, 1, r, chunk, cur->seg, best, cur->lo, cur->hi,
             child_lo, child_hi);
      if (depth == 0) launch(ctx, impl.kernel(src, "root_area", defines), 1, 1, child_lo, child_hi, root_area);
    }
    Buffer<std::uint32_t> axes(ctx, r);
    launch(ctx, impl.kernel(src, "classify", defines), r, 64, r, allowed, options.sbvh.alpha, root_area, cur->seg,
           child_lo, child_hi, cur->budget, kind, spatial_best, axes, node_lo, node_hi);
    if (allowed) {
      const std::size_t slots = 3 * std::size_t(chunks) * bins;
      Buffer<std::uint32_t> slot_lo(ctx, 8 * slots), slot_hi(ctx, 8 * slots), slot_counts(ctx, 2 * slots);
      for (cl_uint mode : {0u, 1u}) {  // sbvh.cl's BOUND, then CLIPPED on the axes a bound does not rule out
        clear_boxes(slot_lo, slot_hi);
        slot_counts.fill_zero();
        launch(ctx, impl.kernel(src, "bin_chunks", defines), 3 * chunks, 1, mode, r, chunk, cur->seg, kind, cur->tri,
               cur->lo, cur->hi, mesh.positions, mesh.indices, node_lo, node_hi, best, axes, slot_lo, slot_hi,
               slot_counts, skipped, spatial_best);
        launch(ctx, impl.kernel(src, "sweep_slots", defines), 3 * chunks, 1, mode, r, chunk, cur->seg, kind, node_lo,
               node_hi, best, axes, slot_lo, slot_hi, slot_counts, skipped, spatial_best);
      }
      Buffer<float> plane(ctx, r);
      launch(ctx, impl.kernel(src, "choose", defines), r, 64, r, cur->seg, best, spatial_best, node_lo, node_hi, kind,
             plane);
      // The spatial splits' references: parts, sides and the children's sizes.
      Buffer<std::uint8_t> cls(ctx, r);
      Buffer<std::uint32_t> side_lo(ctx, 4 * r2), side_hi(ctx, 4 * r2), side_counts(ctx, r2);
      clear_boxes(side_lo, side_hi);
      side_counts.fill_zero();
      counts.fill_zero();
      launch(ctx, impl.kernel(src, "spatial_parts", defines), chunks, 1, r, chunk, cur->seg, kind, spatial_best, plane,
             cur->tri, cur->lo, cur->hi, mesh.positions, mesh.indices, cls, part_lo, part_hi, side_lo, side_hi,
             side_counts);
      launch(ctx, impl.kernel(src, "spatial_sides", defines), chunks, 1, r, chunk, cur->seg, kind, cls, cur->lo,
             cur->hi, side_lo, side_hi, side_counts, side, counts);
    }
    Buffer<std::uint64_t> scan_in(ctx, r), scanned(ctx, r);
    launch(ctx, impl.kernel(src, "finalize", defines), r, 64, r, cur->seg, best, cur->budget, kind, counts, scan_in);
    launch(ctx, impl.kernel(src, "object_sides", defines), r, 64, r, cur->seg, best, kind, cur->ids, side);
    const std::uint64_t totals = exclusive_scan(ctx, scan_in, r, scanned);  // (added references, nodes)
    const std::uint32_t added = std::uint32_t(totals >> 32), nodes = std::uint32_t(totals);

    // The duplicating partition into the next level, and its links.
    auto next = std::make_unique<Level>(ctx, r + added);
    Buffer<cl_uint2> side_carry(ctx, 3 * std::size_t(chunks)), side_carry_in(ctx, 3 * std::size_t(chunks));
    Buffer<std::uint32_t> to_left(ctx, r), to_right(ctx, r);
    launch(ctx, impl.kernel(src, "count_sides", defines), 3 * chunks, 1, r, chunk, cur->seg, kind, cur->ids, side,
           side_carry);
    launch(ctx, impl.kernel(src, "count_carries", defines), 1, 1, r, chunk, chunks, cur->seg, side_carry, side_carry_in);
    for (cl_uint first_axis : {0u, 1u}) {
      const cl_uint axes = first_axis == 0 ? 1 : 2;
      launch(ctx, impl.kernel(src, "scatter", defines), axes * chunks, 1, first_axis, axes, r, chunk, cur->seg, kind,
             scanned, counts, side_carry_in, side, cur->tri, cur->lo, cur->hi, cur->ids, part_lo, part_hi, next->n,
             to_left, to_right, next->seg, next->tri, next->lo, next->hi, next->ids);
    }
    next->tag.fill_words(BVHKIT_INVALID);
    active.fill_zero();
    launch(ctx, impl.kernel(src, "link_level", defines), r, 64, r, first_node, cur->seg, kind, scanned, counts, cur->up,
           cur->tag, cur->budget, node_up, next->up, next->tag, next->budget, active, spatial_splits);
    first_node += nodes;
    cur = std::move(next);
    large = active.download_one(0);  // one short round trip per level, besides the scan's
  }
  timer.mark("sbvh: levels of sweeps, spatial splits and partitions");

  // Final numbering from the final positions, the small segments, the leaves.
  const std::uint32_t refs = cur->n;
  t.allocate_binary(ctx, refs);
  t.leaves = Buffer<std::uint32_t>(ctx, refs);
  Buffer<std::uint32_t> final_id(ctx, std::max<std::uint32_t>(first_node, 1));
  launch(ctx, impl.kernel(src, "final_ids", defines), refs, 64, refs, cur->tag, final_id);
  launch(ctx, impl.kernel(src, "link_nodes", defines), first_node, 64, first_node, node_up, final_id, t.nodes,
         t.parents, t.root);
  launch(ctx, impl.kernel(src, "link_segments", defines), refs, 64, refs, cur->seg, cur->up, final_id, t.nodes,
         t.parents, t.root);
  launch(ctx, impl.kernel(sah_src, "finish_small", defines), refs, 64, refs, cur->seg, cur->up, cur->lo, cur->hi,
         cur->tri, t.nodes, t.parents, t.root);
  launch(ctx, impl.kernel(sah_src, "finish_leaves", defines), refs, 64, refs, t.nodes, t.leaves);
  t.refs = std::move(cur->tri);  // its first `refs` entries: every order is the same once segments are single
  t.prim_lo = std::move(cur->lo);
  t.prim_hi = std::move(cur->hi);
  t.boxes_by_reference = true;
  if (stats) {
    stats->spatial_splits = spatial_splits.download_one(0);
    stats->references = refs;
    stats->spatial_axes_skipped = skipped.download_one(0);
  }
  timer.mark("sbvh: numbering and segments of at most 8 references");
  return t;
}

}  // namespace bvhkit::detail
