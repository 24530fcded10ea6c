// SBVH (kernels/builders/sbvh.cl): the full-sweep SAH's centroid orders and sweeps (sah.cl), then one level of
// nodes per round of launches, with spatial splits duplicating references, each small child put aside in the
// finished store, until no large segment is left; a segment of at most the subtree size leaves the levels
// and has its whole subtree built in one work-item, with the same decisions. The final numbering, sah.cl's
// small-segment finish and the shared leaf collapse do the rest.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>

#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"
#include "raw_tree.hpp"

namespace bvhkit::detail {
namespace {
// A float as an exact C99 hexadecimal literal, for a -D option.
std::string float_literal(float v) {
  char text[48];
  std::snprintf(text, sizeof text, "%af", double(v));
  return text;
}

constexpr std::uint32_t small = 8;  // segments this small take no spatial split (as in the host reference)
constexpr std::uint32_t key_of_plus_infinity = 0xff800000u, key_of_minus_infinity = 0x007fffffu;  // sbvh.cl's float_key

// One level's references in the three orders (triangle, box, id = position in order 0), and the values
// kept at each segment's start (parent link, budget). Every segment of a level is large.
struct Level {
  std::uint32_t n;
  Buffer<std::uint32_t> tri, ids;
  Buffer<cl_float4> lo, hi;
  Buffer<cl_uint2> seg, up;
  Buffer<std::uint32_t> budget;
  Level(Context& ctx, std::uint32_t count)
      : n(count), tri(ctx, 3 * std::size_t(count)), ids(ctx, 3 * std::size_t(count)), lo(ctx, 3 * std::size_t(count)),
        hi(ctx, 3 * std::size_t(count)), seg(ctx, count), up(ctx, count), budget(ctx, count) {}
};

// The finished segments (at most `small` references each), in the order the levels put them aside: their
// triangles in the three orders (three per reference), their boxes (order 0's, all that finish_small
// reads), the segment of each reference and the parent link at each segment's start. It grows as the
// levels fill it, so that the top levels' peak of memory does not hold it.
struct Finished {
  std::uint32_t count = 0, capacity = 0;
  Buffer<std::uint32_t> tri;
  Buffer<cl_float4> lo, hi;
  Buffer<cl_uint2> seg, up;

  // Room for `needed` references: by half again at least, the references so far copied over.
  void reserve(Context& ctx, std::uint32_t needed) {
    if (needed <= capacity) return;
    const std::uint32_t cap = std::max(needed, capacity + capacity / 2);
    grow(ctx, tri, 3 * std::size_t(cap));
    grow(ctx, lo, cap);
    grow(ctx, hi, cap);
    grow(ctx, seg, cap);
    grow(ctx, up, cap);
    capacity = cap;
  }

 private:
  template <class T>
  static void grow(Context& ctx, Buffer<T>& b, std::size_t count) {
    Buffer<T> bigger(ctx, count);
    if (b.size()) bigger.copy_from(b);
    b = std::move(bigger);
  }
};

// An empty union of boxes as sbvh.cl's atomic keys: lows at +inf, highs at -inf.
void clear_boxes(Buffer<std::uint32_t>& lo_keys, Buffer<std::uint32_t>& hi_keys) {
  lo_keys.fill_words(key_of_plus_infinity);
  hi_keys.fill_words(key_of_minus_infinity);
}

// One level's split decisions: each large segment's best object split, its kind (object or spatial),
// the spatial candidates' figures, and the references' sides and part boxes.
struct Splits {
  Buffer<std::uint64_t> best, spatial_best;
  Buffer<std::uint8_t> kind, side;
  Buffer<cl_float4> node_lo, node_hi, part_lo, part_hi;
  Buffer<std::uint32_t> child_lo, child_hi, counts;
  Splits(Context& ctx, std::uint32_t r, bool allowed)
      : best(ctx, r), spatial_best(ctx, r), kind(ctx, r), side(ctx, r), node_lo(ctx, allowed ? r : 1),
        node_hi(ctx, allowed ? r : 1), part_lo(ctx, allowed ? 2 * std::size_t(r) : 1),
        part_hi(ctx, allowed ? 2 * std::size_t(r) : 1), child_lo(ctx, allowed ? 8 * std::size_t(r) : 4),
        child_hi(ctx, allowed ? 8 * std::size_t(r) : 4), counts(ctx, 2 * std::size_t(r)) {}
};

// The level-by-level build: the state that lives across levels, one method per stage of a level.
class SbvhBuilder {
 public:
  SbvhBuilder(Context& ctx, const DeviceMesh& mesh, const BuildOptions& options, std::uint32_t n)
      : ctx_(ctx), mesh_(mesh), options_(options),
        defines_("-DSMALL=" + std::to_string(small) + " -DBINS=" + std::to_string(options.sbvh.bins) +
                 " -DBINS_PER_REF=" + std::to_string(options.sbvh.bins_per_reference) +
                 " -DSPATIAL_BIAS=" + float_literal(options.sbvh.spatial_bias)),
        node_up_(ctx, 2 * std::size_t(n)), corners_(ctx, 3 * std::size_t(n)), counters_(ctx, 2), spatial_splits_(ctx, 1), skipped_(ctx, 1), root_area_(ctx, 1),
        subtree_(subtree_size(ctx, options, n)) {
    spatial_splits_.fill_zero();
    skipped_.fill_zero();
    launch(ctx_, kernel(src, "gather_corners"), n, 64, n, mesh_.positions, mesh_.indices,
           mesh_.vertex_count, corners_);
  }

  // The references in the three centroid orders, one segment of all of them (finished at once when small).
  std::unique_ptr<Level> first_level(const RawTree& t, std::uint32_t n) {
    auto cur = std::make_unique<Level>(ctx_, n);
    centroid_orders(ctx_, defines_, t.prim_lo, t.prim_hi, n, cur->tri, cur->lo, cur->hi);
    Buffer<std::uint32_t> position0(ctx_, n);
    launch(ctx_, kernel(src, "init_level"), n, 64, n, n, cur->tri, position0, cur->seg, cur->up, cur->budget);
    launch(ctx_, kernel(src, "init_ids"), 2 * std::size_t(n), 64, n, cur->tri, position0, cur->ids);
    if (n > small) return cur;
    done_.reserve(ctx_, n);
    launch(ctx_, kernel(src, "retire_level"), n, 64, n, cur->tri, cur->lo, cur->hi, done_.seg, done_.up,
           done_.tri, done_.lo, done_.hi);
    done_.count = n;
    return std::make_unique<Level>(ctx_, 0);
  }

  // The segments of `cur` (at depth `depth`) of at most subtree_size references, each one's whole subtree in
  // one work-item (sbvh.cl's build_subtrees); returns the level of the other segments.
  std::unique_ptr<Level> subtrees(std::unique_ptr<Level> cur, std::uint32_t depth) {
    const std::uint32_t r = cur->n, subtree = subtree_;
    if (subtree <= small) return cur;
    Buffer<std::uint64_t> scan_in(ctx_, r), placed(ctx_, r);
    launch(ctx_, kernel(src, "subtree_flags"), r, 64, r, subtree, cur->seg, cur->budget, scan_in);
    const std::uint64_t totals = exclusive_scan(ctx_, scan_in, r, placed);  // (kept positions, scratch room)
    const std::uint32_t kept = std::uint32_t(totals >> 32), room = std::uint32_t(totals);
    if (kept == r) return cur;
    {
      AllocationPurpose purpose(ctx_, "the sbvh subtrees' scratch (" + std::to_string(room) + " positions)");
      Buffer<std::uint32_t> tri(ctx_, 2 * std::size_t(room)), ids(ctx_, 4 * std::size_t(room)), to_left(ctx_, room),
          to_right(ctx_, room);
      Buffer<cl_float4> lo(ctx_, 2 * std::size_t(room)), hi(ctx_, 2 * std::size_t(room)),
          part_lo(ctx_, 2 * std::size_t(room)), part_hi(ctx_, 2 * std::size_t(room));
      Buffer<float> area(ctx_, room);
      Buffer<std::uint8_t> cls(ctx_, room), side(ctx_, room);
      done_.reserve(ctx_, done_.count + room);
      counters_.fill_zero();
      const std::uint32_t items = std::clamp<std::uint32_t>(r / 1024, 1, 4096), chunk = (r + items - 1) / items;
      launch(ctx_, kernel(src, "build_subtrees"), items, 1, r, chunk, subtree, depth, options_.sbvh.max_depth,
             options_.sbvh.alpha, root_area_, placed, cur->seg, cur->tri, cur->lo, cur->hi, cur->ids, cur->up,
             cur->budget, corners_, room, tri, lo, hi, ids, area, cls, side, part_lo, part_hi, to_left, to_right,
             first_node_, node_up_, done_.count, done_.seg, done_.up, done_.tri, done_.lo, done_.hi, counters_,
             spatial_splits_, skipped_);
      const std::vector<std::uint32_t> counts = counters_.download();
      first_node_ += counts[0];
      done_.count += counts[1];
    }
    auto next = std::make_unique<Level>(ctx_, kept);
    launch(ctx_, kernel(src, "compact_level"), r, 64, r, subtree, kept, placed, cur->seg, cur->tri, cur->lo, cur->hi,
           cur->ids, cur->up, cur->budget, next->seg, next->tri, next->lo, next->hi, next->ids, next->up, next->budget);
    return next;
  }

  // One level: the splits of its large segments and the duplicating partition into the next level; sets
  // `large` to the next level's count of large segments.
  std::unique_ptr<Level> level(Level& cur, std::uint32_t depth, std::uint32_t& large) {
    const std::uint32_t r = cur.n, chunks = chunk_count(r), chunk = (r + chunks - 1) / chunks;
    const bool allowed = depth < options_.sbvh.max_depth;
    Splits sp(ctx_, r, allowed);
    object_splits(cur, sp, chunks, chunk);
    if (allowed) {
      launch(ctx_, kernel(src, "clear_start_boxes"), r, 64, r, cur.seg, sp.child_lo, sp.child_hi);
      launch(ctx_, kernel(src, "object_boxes"), 3 * chunks, 1, r, chunk, cur.seg, sp.best, cur.lo, cur.hi, sp.child_lo,
             sp.child_hi);
      if (depth == 0) launch(ctx_, kernel(src, "root_area"), 1, 1, sp.child_lo, sp.child_hi, root_area_);
    }
    Buffer<std::uint32_t> axes(ctx_, r);
    launch(ctx_, kernel(src, "classify"), r, 64, r, cl_uint(allowed), options_.sbvh.alpha, root_area_, cur.seg,
           sp.child_lo, sp.child_hi, cur.budget, sp.kind, sp.spatial_best, axes, sp.node_lo, sp.node_hi);
    if (allowed) spatial_splits(cur, sp, axes, chunks, chunk);
    return partition(cur, sp, chunks, chunk, large);
  }

  // The subtrees' sizes from the finished segments, the final numbering, the finished references at their
  // final positions below their parents, the small segments, the leaves.
  void finish(RawTree& t, BuildStats* stats) {
    const std::uint32_t refs = done_.count, nodes = std::max<std::uint32_t>(first_node_, 1);
    t.allocate_binary(ctx_, refs);
    t.leaves = Buffer<std::uint32_t>(ctx_, refs);
    Buffer<std::uint32_t> left_size(ctx_, nodes), final_id(ctx_, nodes), tri(ctx_, 3 * std::size_t(refs));
    Buffer<cl_float4> lo(ctx_, refs), hi(ctx_, refs);
    Buffer<cl_uint2> seg(ctx_, refs), up(ctx_, refs);
    left_size.fill_zero();
    launch(ctx_, kernel(src, "left_sizes"), refs, 64, refs, done_.seg, done_.up, node_up_, left_size);
    launch(ctx_, kernel(src, "final_ids"), first_node_, 64, first_node_, node_up_, left_size, final_id);
    launch(ctx_, kernel(src, "link_nodes"), first_node_, 64, first_node_, node_up_, final_id, t.nodes, t.parents, t.root);
    launch(ctx_, kernel(src, "place_finished"), refs, 64, refs, done_.seg, done_.up, done_.tri, done_.lo, done_.hi,
           node_up_, left_size, final_id, refs, seg, up, tri, lo, hi, t.nodes, t.parents, t.root);
    launch(ctx_, kernel(sah_src, "finish_small"), refs, 64, refs, seg, up, lo, hi, tri, t.nodes, t.parents, t.root);
    launch(ctx_, kernel(sah_src, "finish_leaves"), refs, 64, refs, t.nodes, t.leaves);
    t.refs = std::move(tri);  // its first `refs` entries: every order is the same once segments are single
    t.prim_lo = std::move(lo);
    t.prim_hi = std::move(hi);
    t.boxes_by_reference = true;
    if (stats) {
      stats->spatial_splits = spatial_splits_.download_one(0);
      stats->references = refs;
      stats->spatial_axes_skipped = skipped_.download_one(0);
    }
  }

 private:
  static constexpr const char* sah_src = "builders/sah.cl";
  static constexpr const char* src = "builders/sbvh.cl";

  Kernel& kernel(const char* file, const char* name) { return ctx_.impl().kernel(file, name, defines_); }

  // The object split of every large segment (sah.cl's sweeps).
  void object_splits(Level& cur, Splits& sp, std::uint32_t chunks, std::uint32_t chunk) {
    const std::uint32_t r = cur.n;
    Buffer<cl_float4> carry(ctx_, 12 * std::size_t(chunks)), carry_in(ctx_, 12 * std::size_t(chunks));
    Buffer<float> left_area(ctx_, 3 * std::size_t(r));
    sp.best.fill_words(0xffffffffu);
    launch(ctx_, kernel(sah_src, "sweep_chunks"), 3 * chunks, 1, r, chunk, cur.seg, cur.lo, cur.hi, carry);
    launch(ctx_, kernel(sah_src, "sweep_carries"), 1, 1, r, chunk, chunks, cur.seg, carry, carry_in);
    launch(ctx_, kernel(sah_src, "sweep_costs"), 3 * chunks, 1, r, chunk, cur.seg, cur.lo, cur.hi, carry_in, left_area,
           sp.best);
  }

  // The spatial candidates' bins (a bound first, clipped binning only on the axes it does not rule out),
  // the cheaper split, and the spatial splits' parts, sides and children's sizes.
  void spatial_splits(Level& cur, Splits& sp, const Buffer<std::uint32_t>& axes, std::uint32_t chunks, std::uint32_t chunk) {
    const std::uint32_t r = cur.n;
    const std::size_t r2 = 2 * std::size_t(r), slots = 3 * std::size_t(chunks) * options_.sbvh.bins;
    Buffer<std::uint32_t> slot_lo(ctx_, 8 * slots), slot_hi(ctx_, 8 * slots), slot_counts(ctx_, 2 * slots);
    for (cl_uint mode : {0u, 1u}) {  // sbvh.cl's BOUND, then CLIPPED
      clear_boxes(slot_lo, slot_hi);
      slot_counts.fill_zero();
      launch(ctx_, kernel(src, "bin_chunks"), 3 * chunks, 1, mode, r, chunk, cur.seg, sp.kind, cur.tri, cur.lo, cur.hi,
             corners_, sp.node_lo, sp.node_hi, sp.best, axes, slot_lo, slot_hi, slot_counts,
             skipped_, sp.spatial_best);
      launch(ctx_, kernel(src, "sweep_slots"), 3 * chunks, 1, mode, r, chunk, cur.seg, sp.kind, sp.node_lo, sp.node_hi,
             sp.best, axes, slot_lo, slot_hi, slot_counts, skipped_, sp.spatial_best);
    }
    Buffer<float> plane(ctx_, r);
    launch(ctx_, kernel(src, "choose"), r, 64, r, cur.seg, sp.best, sp.spatial_best, sp.node_lo, sp.node_hi, sp.kind, plane);
    Buffer<std::uint8_t> cls(ctx_, r);
    Buffer<std::uint32_t> side_lo(ctx_, 4 * r2), side_hi(ctx_, 4 * r2), side_counts(ctx_, r2);
    launch(ctx_, kernel(src, "clear_start_boxes"), r, 64, r, cur.seg, side_lo, side_hi);
    side_counts.fill_zero();
    sp.counts.fill_zero();
    launch(ctx_, kernel(src, "spatial_parts"), chunks, 1, r, chunk, cur.seg, sp.kind, sp.spatial_best, plane, cur.tri,
           cur.lo, cur.hi, corners_, cls, sp.part_lo, sp.part_hi, side_lo, side_hi, side_counts);
    launch(ctx_, kernel(src, "spatial_sides"), chunks, 1, r, chunk, cur.seg, sp.kind, cls, cur.lo, cur.hi, side_lo,
           side_hi, side_counts, sp.side, sp.counts);
  }

  // The duplicating partition into the next level (large children) and the finished store (small ones),
  // and its links.
  std::unique_ptr<Level> partition(Level& cur, Splits& sp, std::uint32_t chunks, std::uint32_t chunk, std::uint32_t& large) {
    const std::uint32_t r = cur.n;
    Buffer<std::uint64_t> scan_in(ctx_, r), placed(ctx_, r);
    launch(ctx_, kernel(src, "finalize"), r, 64, r, cur.seg, sp.best, cur.budget, sp.kind, sp.counts, scan_in);
    launch(ctx_, kernel(src, "object_sides"), r, 64, r, cur.seg, sp.best, sp.kind, cur.ids, sp.side);
    const std::uint64_t totals = exclusive_scan(ctx_, scan_in, r, placed);  // (next level's references, finished)
    const std::uint32_t next_n = std::uint32_t(totals >> 32), finished = std::uint32_t(totals);
    done_.reserve(ctx_, done_.count + finished);
    auto next = std::make_unique<Level>(ctx_, next_n);
    Buffer<cl_uint2> side_carry(ctx_, 3 * std::size_t(chunks)), side_carry_in(ctx_, 3 * std::size_t(chunks));
    Buffer<std::uint32_t> to_left(ctx_, r), to_right(ctx_, r);
    launch(ctx_, kernel(src, "count_sides"), 3 * chunks, 1, r, chunk, cur.seg, cur.ids, sp.side, side_carry);
    launch(ctx_, kernel(src, "count_carries"), 1, 1, r, chunk, chunks, cur.seg, side_carry, side_carry_in);
    for (cl_uint first_axis : {0u, 1u}) {
      const cl_uint axes = first_axis == 0 ? 1 : 2;
      launch(ctx_, kernel(src, "scatter"), axes * chunks, 1, first_axis, axes, r, chunk, cur.seg, placed, sp.counts,
             side_carry_in, sp.side, cur.tri, cur.lo, cur.hi, cur.ids, sp.part_lo, sp.part_hi, next->n, to_left,
             to_right, next->seg, next->tri, next->lo, next->hi, next->ids, done_.count, done_.seg,
             done_.tri, done_.lo, done_.hi);
    }
    counters_.fill_zero();
    launch(ctx_, kernel(src, "link_level"), r, 64, r, first_node_, cur.seg, sp.kind, placed, sp.counts, cur.up,
           cur.budget, node_up_, next->up, next->budget, done_.count, done_.up, counters_, spatial_splits_);
    done_.count += finished;
    const std::vector<std::uint32_t> counts = counters_.download();  // one short round trip per level, besides the scan's
    large = counts[0];
    first_node_ += counts[1];
    return next;
  }

  // The subtree size: as asked, or by default large enough that the subtrees take over once there are
  // about two per compute unit (one work-item builds a subtree in less time than the levels' launches
  // take on two cores), and at most 65536 references (about 11 MB of scratch: a larger subtree's top
  // levels run out of cache). On this 2-core machine, fastest 3 of 3-5 alternating rounds: crytek_sponza
  // levels alone 645-825 ms, 4096 references 549-643, 32768 521-536, 65536 470-509, 131072 699-783;
  // sponza_grid_3x3 4096 5348-5654 ms, 65536 4442-5190, 592k (n / 4) 4598-5078.
  // Other devices keep the levels: one work-item per subtree is a CPU's way (a GPU runs thousands of
  // work-items, each slow alone, and a simulator checks every access of a long loop).
  static std::uint32_t subtree_size(Context& ctx, const BuildOptions& options, std::uint32_t n) {
    if (options.sbvh.subtree_size > 0) return options.sbvh.subtree_size;
    if (!ctx.device().plain_cpu) return 1;
    const std::uint32_t per_unit = n / (2 * std::max(1u, ctx.device().compute_units));
    return std::clamp(per_unit, 4096u, 65536u);
  }

  Context& ctx_;
  const DeviceMesh& mesh_;
  const BuildOptions& options_;
  const std::string defines_;
  // The levels' nodes: a parent (node, side) each; at most one per final reference, at most 2n of them.
  Buffer<cl_uint2> node_up_;
  Buffer<cl_float4> corners_;  // the triangles' vertices, three per triangle (sbvh.cl's gather_corners)
  Finished done_;
  Buffer<std::uint32_t> counters_, spatial_splits_, skipped_;
  Buffer<float> root_area_;
  std::uint32_t first_node_ = 0;
  const std::uint32_t subtree_;
};

}  // namespace

RawTree sbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer, BuildStats* stats) {
  if (!in.mesh) throw Error("build: sbvh needs triangles (its spatial splits clip them), not boxes");
  RawTree t;
  const std::uint32_t n = in.count;
  if (n >= (1u << 27)) throw Error("sbvh: at most 2^27 triangles are supported, got " + std::to_string(n));
  t.take_primitives(in);
  SbvhBuilder builder(ctx, *in.mesh, options, n);
  std::unique_ptr<Level> cur = builder.first_level(t, n);
  timer.mark("sbvh: centroid orders (3 sorts)");
  for (std::uint32_t depth = 0, large = n > small ? 1 : 0; large > 0; ++depth) {
    cur = builder.subtrees(std::move(cur), depth);
    if (cur->n > 0)
      cur = builder.level(*cur, depth, large);
    else
      large = 0;
  }
  timer.mark("sbvh: levels of sweeps, spatial splits and partitions, and the subtrees");
  builder.finish(t, stats);
  timer.mark("sbvh: numbering and segments of at most 8 references");
  return t;
}

}  // namespace bvhkit::detail
