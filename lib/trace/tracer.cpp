#include "bvhkit/trace.hpp"

#include <algorithm>
#include <cmath>

#include "../boxes.hpp"
#include "../cl.hpp"
#include "../algorithms/algorithms.hpp"

namespace bvhkit {

struct Tracer::State {
  Context* ctx;
  TraceOptions options;
  std::uint32_t width = 2;
  Buffer<TraversalNode> pairs;          // Layout::Pairs
  Buffer<BvhNode> nodes;                // Layout::Nodes
  Buffer<WideNode4> wide4;              // Layout::Wide, 4 wide
  Buffer<WideNode8> wide8;              // Layout::Wide, 8 wide
  Buffer<CompressedNode> compressed;    // Layout::Compressed
  Buffer<cl_float4> triangles;  // the leaves' triangles: 3 float4 per lane (pack 1) or packs (see intersect.h)
  std::uint32_t root_leaf_count = 0;
  bool empty = false;
  cl_float4 scene_lo{}, scene_hi{};  // the root's box: the frame of the reordering keys
  std::uint32_t triangle_count = 0;
  float leaf_extent = 0;  // the square root of the leaves' mean box half-area (Packets::Auto's unit)
  Buffer<std::uint32_t> next_ray, overflow;  // the persistent mode's ray counter; the overflow flags (trace.cl)
  ReorderCounts reorder_counts;
  PacketCounts packet_counts;

  /// The set-up every tree shares; false for a tree without nodes (every ray misses).
  bool start(Context& c, const TraceOptions& o, TraceOptions::Layout l, std::uint32_t w, std::size_t node_count,
             std::uint32_t triangles) {
    ctx = &c;
    options = o;
    options.layout = l;
    if (l == TraceOptions::Layout::Nodes) options.triangle_pack = 1;  // the builders' nodes index references
    width = w;
    triangle_count = triangles;
    next_ray = Buffer<std::uint32_t>(c, 1);
    overflow = Buffer<std::uint32_t>(c, 1);
    empty = node_count == 0;
    return !empty;
  }
  /// Reorder::Auto's test (reorder.cl, incoherent_pairs): the share of sampled neighbouring ray pairs that
  /// are far apart.
  double sampled_incoherence(const Buffer<Ray>& rays, std::uint32_t count) const {
    const std::uint32_t samples = 4096;
    Buffer<std::uint32_t> incoherent(*ctx, samples);
    detail::launch(*ctx, ctx->impl().kernel("trace/reorder.cl", "incoherent_pairs"), samples, 64, rays, count,
                   samples, scene_lo, scene_hi, incoherent);
    double n = 0;
    for (std::uint32_t x : incoherent.download()) n += x;
    return n / samples;
  }
  /// Packets::Auto's test (reorder.cl, packet_spreads): the median spread of sampled packets in leaf
  /// extents; +inf when no sampled packet is valid or the leaves have no extent.
  float sampled_packet_spread(const Buffer<Ray>& rays, std::uint32_t count) const {
    if (!(leaf_extent > 0)) return INFINITY;
    const std::uint32_t samples = 1024;
    Buffer<float> spreads(*ctx, samples);
    detail::launch(*ctx, ctx->impl().kernel("trace/reorder.cl", "packet_spreads"), samples, 64, rays, count, samples,
                   scene_lo, scene_hi, leaf_extent, spreads);
    std::vector<float> valid;
    for (float x : spreads.download())
      if (x >= 0) valid.push_back(x);  // also drops NaN
    if (valid.empty()) return INFINITY;
    std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
    return valid[valid.size() / 2];
  }
  void set_scene_box(const BvhNode& root) {
    scene_lo = cl_float4{{root.lo[0], root.lo[1], root.lo[2], 0}};
    scene_hi = cl_float4{{root.hi[0], root.hi[1], root.hi[2], 0}};
  }

  const RawBuffer& traversal_nodes() const {
    if (root_leaf_count) return nodes.raw();  // not read: the root leaf is traced without nodes
    switch (options.layout) {
      case TraceOptions::Layout::Pairs: return pairs.raw();
      case TraceOptions::Layout::Nodes: return nodes.raw();
      case TraceOptions::Layout::Wide: return width == 4 ? wide4.raw() : wide8.raw();
      default: return compressed.raw();
    }
  }
  /// The nodes of the traversal layout: no ray of a sound tree visits more.
  std::uint32_t traversal_node_count() const {
    if (root_leaf_count) return 0;
    switch (options.layout) {
      case TraceOptions::Layout::Pairs: return std::uint32_t(pairs.size());
      case TraceOptions::Layout::Nodes: return std::uint32_t(nodes.size());
      case TraceOptions::Layout::Wide: return std::uint32_t(width == 4 ? wide4.size() : wide8.size());
      default: return std::uint32_t(compressed.size());
    }
  }
};

static int layout_number(TraceOptions::Layout l) {
  switch (l) {
    case TraceOptions::Layout::Nodes: return 1;
    case TraceOptions::Layout::Wide: return 2;
    case TraceOptions::Layout::Compressed: return 3;
    default: return 0;
  }
}

static std::uint32_t rays_per_item(const TraceOptions& o, bool packets) { return packets ? 8 : o.rays_per_item; }

static std::string defines(const TraceOptions& o, std::uint32_t width, Query q, bool packets) {
  return "-DLAYOUT=" + std::to_string(layout_number(o.layout)) + " -DWIDTH=" + std::to_string(width) +
         " -DANY_HIT=" + std::to_string(q == Query::Any) + " -DORDERED=" + std::to_string(o.nearest_first) +
         " -DRAYS_PER_ITEM=" + std::to_string(rays_per_item(o, packets)) + (packets ? " -DPACKET=1" : "") + " -DPERSISTENT=" + std::to_string(o.persistent) +
         " -DSTACK_SIZE=" + std::to_string(o.stack_size) + " -DTRIANGLE_PACK=" + std::to_string(o.triangle_pack) +
         (o.profile == TraceOptions::Profile::Off ? "" : " -DPROFILE=" + std::to_string(int(o.profile)));
}

std::string describe(const TraceOptions& o, std::uint32_t width) {
  return defines(o, width, Query::Closest, o.packets == TraceOptions::Packets::On);
}

const char* layout_name(TraceOptions::Layout l) {
  switch (l) {
    case TraceOptions::Layout::Pairs: return "pairs";
    case TraceOptions::Layout::Nodes: return "nodes";
    case TraceOptions::Layout::Wide: return "wide";
    case TraceOptions::Layout::Compressed: return "compressed";
    default: return "auto";
  }
}

TraceOptions::Layout parse_layout(const std::string& name) {
  for (auto l : {TraceOptions::Layout::Auto, TraceOptions::Layout::Pairs, TraceOptions::Layout::Nodes,
                 TraceOptions::Layout::Wide, TraceOptions::Layout::Compressed})
    if (name == layout_name(l)) return l;
  throw Error("unknown traversal layout '" + name + "' (auto, pairs, nodes, wide or compressed)");
}

namespace {
void check_options(const TraceOptions& options, std::uint32_t tree_triangles, const DeviceMesh& mesh) {
  if (options.rays_per_item < 1 || options.rays_per_item > 8)
    throw Error("trace: rays_per_item must be in 1..8, got " + std::to_string(options.rays_per_item));
  if (options.local_size < 1 || options.local_size > 1024)
    throw Error("trace: local_size must be in 1..1024, got " + std::to_string(options.local_size));
  if (options.stack_size < 8 || options.stack_size > 1024)
    throw Error("trace: stack_size must be in 8..1024, got " + std::to_string(options.stack_size));
  if (options.packets == TraceOptions::Packets::On && options.profile != TraceOptions::Profile::Off)
    throw Error("trace: the profiling variants trace ray by ray, not in packets");
  if (options.triangle_pack != 1 && options.triangle_pack != 4 && options.triangle_pack != 8)
    throw Error("trace: triangle_pack must be 1, 4 or 8, got " + std::to_string(options.triangle_pack));
  if (tree_triangles != mesh.triangle_count)
    throw Error("trace: the BVH was built for " + std::to_string(tree_triangles) + " triangles, the mesh has " +
                std::to_string(mesh.triangle_count));
}

// The program of the layout kernels: the tree's width (wide trees) and the pack width.
std::string layout_defines(std::uint32_t width, std::uint32_t pack) {
  return (width > 2 ? "-DWIDTH=" + std::to_string(width) + " " : "") + "-DTRIANGLE_PACK=" + std::to_string(pack);
}

// The leaves of a tree's BvhNodes in packs: each leaf's first pack (pack_of, indexed by the leaf's first
// reference position) and the lanes (lane_ref); with pack 1 both are the identity.
struct LeafPacks {
  Buffer<std::uint32_t> pack_of, lane_ref;
};
LeafPacks leaf_packs(Context& ctx, const Buffer<BvhNode>& nodes, std::uint32_t refs, const std::string& defines,
                     std::uint32_t pack) {
  const char* src = "trace/traversal_layout.cl";
  std::uint32_t n = std::uint32_t(nodes.size());
  Buffer<std::uint32_t> packs_at(ctx, refs);
  packs_at.fill_zero();
  detail::launch(ctx, ctx.impl().kernel(src, "leaf_pack_counts", defines), n, 64, nodes, n, packs_at);
  LeafPacks lp{Buffer<std::uint32_t>(ctx, refs), {}};
  std::uint32_t packs = detail::exclusive_scan(ctx, packs_at, refs, lp.pack_of);
  lp.lane_ref = Buffer<std::uint32_t>(ctx, std::size_t(packs) * pack);
  detail::launch(ctx, ctx.impl().kernel(src, "leaf_lanes", defines), n, 64, nodes, n, lp.pack_of, lp.lane_ref);
  return lp;
}

// The leaf triangles lane by lane (lane_ref: reference positions, BVHKIT_INVALID for padding). Throws Error
// when the mesh has an index out of range (every read stays in bounds).
void gather(Context& ctx, const Buffer<std::uint32_t>& refs, const Buffer<std::uint32_t>& lane_ref,
            const DeviceMesh& mesh, const std::string& defines, std::uint32_t pack, Buffer<cl_float4>& triangles) {
  std::uint32_t lanes = std::uint32_t(lane_ref.size());
  triangles = Buffer<cl_float4>(ctx, pack == 1 ? 3 * std::size_t(lanes) : std::size_t(lanes) * BVHKIT_PACK_ROWS / 4);
  Buffer<std::uint32_t> errors(ctx, 1);
  errors.fill_zero();
  detail::launch(ctx, ctx.impl().kernel("trace/traversal_layout.cl", "gather_leaves", defines), lanes, 64, refs,
                 lane_ref, lanes, mesh.positions, mesh.indices, mesh.vertex_count, triangles, errors);
  detail::throw_input_errors(errors, "trace");
}

bool packet_layout(TraceOptions::Layout layout) {
  return layout == TraceOptions::Layout::Pairs || layout == TraceOptions::Layout::Wide;
}
void check_packet_layout(const TraceOptions& options, TraceOptions::Layout layout) {
  if (options.packets == TraceOptions::Packets::On && !packet_layout(layout))
    throw Error(std::string("trace: packets need the pairs or the wide layout, not ") + layout_name(layout));
}

// Packets::Auto's unit of length: the square root of the leaves' mean box half-area (a flat leaf's side).
float typical_leaf_extent(const Buffer<BvhNode>& nodes) {
  double area = 0, leaves = 0;
  for (const BvhNode& n : nodes.download())
    if (is_leaf(n)) {
      double e[3] = {double(n.hi[0]) - n.lo[0], double(n.hi[1]) - n.lo[1], double(n.hi[2]) - n.lo[2]};
      area += e[0] * e[1] + e[1] * e[2] + e[2] * e[0];
      leaves += 1;
    }
  return float(std::sqrt(area / std::max(leaves, 1.0)));
}
}  // namespace

Tracer::Tracer(Context& ctx, const Bvh2& bvh, const DeviceMesh& mesh, const TraceOptions& options)
    : s_(std::make_unique<State>()) {
  check_options(options, bvh.triangle_count, mesh);
  TraceOptions::Layout layout = options.layout == TraceOptions::Layout::Auto ? TraceOptions::Layout::Pairs : options.layout;
  if (layout != TraceOptions::Layout::Pairs && layout != TraceOptions::Layout::Nodes)
    throw Error(std::string("trace: the ") + layout_name(layout) + " layout needs a wide BVH (see collapse.hpp)");
  check_packet_layout(options, layout);
  detail::AllocationPurpose purpose(ctx, "the tracer's nodes and triangles");
  State& s = *s_;
  if (!s.start(ctx, options, layout, 2, bvh.nodes.size(), bvh.triangle_count)) return;
  std::uint32_t n = std::uint32_t(bvh.nodes.size()), pack = s.options.triangle_pack;
  auto& impl = ctx.impl();
  const char* src = "trace/traversal_layout.cl";
  std::string defs = layout_defines(2, pack);
  LeafPacks lp = leaf_packs(ctx, bvh.nodes, std::uint32_t(bvh.refs.size()), defs, pack);
  gather(ctx, bvh.refs, lp.lane_ref, mesh, defs, pack, s.triangles);
  BvhNode root = bvh.nodes.download_one(0);
  s.set_scene_box(root);
  if (is_leaf(root)) {
    s.root_leaf_count = leaf_count(root);
    return;
  }
  if (options.packets == TraceOptions::Packets::Auto && layout == TraceOptions::Layout::Pairs)
    s.leaf_extent = typical_leaf_extent(bvh.nodes);
  if (layout == TraceOptions::Layout::Nodes) {  // pack 1: leaves index the triangles as the references
    s.nodes = Buffer<BvhNode>(ctx, n);
    s.nodes.copy_from(bvh.nodes);
    return;
  }
  Buffer<std::uint32_t> flags(ctx, n), new_index(ctx, n);
  detail::launch(ctx, impl.kernel(src, "interior_flags", defs), n, 64, bvh.nodes, n, flags);
  std::uint32_t interior = detail::exclusive_scan(ctx, flags, n, new_index);
  s.pairs = Buffer<TraversalNode>(ctx, interior);
  detail::launch(ctx, impl.kernel(src, "traversal_nodes", defs), n, 64, bvh.nodes, n, new_index, lp.pack_of, s.pairs);
}

Tracer::Tracer(Context& ctx, const WideBvh& bvh, const DeviceMesh& mesh, const TraceOptions& options)
    : s_(std::make_unique<State>()) {
  check_options(options, bvh.triangle_count, mesh);
  if (bvh.width != 4 && bvh.width != 8) throw Error("trace: a wide BVH of width " + std::to_string(bvh.width));
  TraceOptions::Layout layout = options.layout;
  if (layout == TraceOptions::Layout::Auto)
    layout = bvh.compressed ? TraceOptions::Layout::Compressed : TraceOptions::Layout::Wide;
  if (layout != TraceOptions::Layout::Wide && layout != TraceOptions::Layout::Compressed)
    throw Error(std::string("trace: the ") + layout_name(layout) + " layout is for binary BVHs, this one is " +
                std::to_string(bvh.width) + " wide");
  if (layout == TraceOptions::Layout::Compressed && bvh.width != 8)
    throw Error("trace: the compressed layout is 8 wide, this BVH is " + std::to_string(bvh.width) + " wide");
  check_packet_layout(options, layout);
  detail::AllocationPurpose purpose(ctx, "the tracer's nodes and triangles");
  State& s = *s_;
  if (!s.start(ctx, options, layout, bvh.width, bvh.nodes.size(), bvh.triangle_count)) return;
  std::uint32_t n = std::uint32_t(bvh.nodes.size()), refs = std::uint32_t(bvh.refs.size()), pack = s.options.triangle_pack;
  auto& impl = ctx.impl();
  const char* src = "trace/traversal_layout.cl";
  std::string defs = layout_defines(bvh.width, pack);
  BvhNode root = bvh.nodes.download_one(0);
  s.set_scene_box(root);
  if (is_leaf(root)) {
    gather(ctx, bvh.refs, leaf_packs(ctx, bvh.nodes, refs, defs, pack).lane_ref, mesh, defs, pack, s.triangles);
    s.root_leaf_count = leaf_count(root);
    return;
  }
  if (options.packets == TraceOptions::Packets::Auto && layout == TraceOptions::Layout::Wide)
    s.leaf_extent = typical_leaf_extent(bvh.nodes);
  Buffer<std::uint32_t> flags(ctx, n), interior_index(ctx, n), slot_of(ctx, n), node_packs(ctx, n);
  detail::launch(ctx, impl.kernel(src, "interior_flags", defs), n, 64, bvh.nodes, n, flags);
  std::uint32_t interior = detail::exclusive_scan(ctx, flags, n, interior_index);
  detail::launch(ctx, impl.kernel(src, "wide_slots", defs), n, 64, bvh.nodes, n, slot_of, node_packs);
  if (layout == TraceOptions::Layout::Wide) {
    LeafPacks lp = leaf_packs(ctx, bvh.nodes, refs, defs, pack);
    gather(ctx, bvh.refs, lp.lane_ref, mesh, defs, pack, s.triangles);
    auto& k = impl.kernel(src, "wide_nodes", defs);
    if (bvh.width == 4) {
      s.wide4 = Buffer<WideNode4>(ctx, interior);
      detail::launch(ctx, k, n, 64, bvh.nodes, n, interior_index, slot_of, lp.pack_of, s.wide4);
    } else {
      s.wide8 = Buffer<WideNode8>(ctx, interior);
      detail::launch(ctx, k, n, 64, bvh.nodes, n, interior_index, slot_of, lp.pack_of, s.wide8);
    }
    return;
  }
  // Compressed: interior children renumbered in slot order, leaf packs laid out in slot order.
  Buffer<std::uint32_t> new_index(ctx, n), triangle_base(ctx, n);
  detail::launch(ctx, impl.kernel(src, "compressed_index", defs), n, 64, bvh.nodes, n, interior_index, slot_of,
                 new_index);
  std::uint32_t packs = detail::exclusive_scan(ctx, node_packs, n, triangle_base);
  Buffer<std::uint32_t> lane_ref(ctx, std::size_t(packs) * pack);
  s.compressed = Buffer<CompressedNode>(ctx, interior);
  detail::launch(ctx, impl.kernel(src, "compressed_nodes", defs), n, 64, bvh.nodes, n, new_index, interior_index,
                 slot_of, triangle_base, s.compressed, lane_ref);
  gather(ctx, bvh.refs, lane_ref, mesh, defs, pack, s.triangles);
}

Tracer::~Tracer() = default;
Tracer::Tracer(Tracer&&) noexcept = default;
Tracer& Tracer::operator=(Tracer&&) noexcept = default;
const TraceOptions& Tracer::options() const { return s_->options; }
std::uint32_t Tracer::width() const { return s_->width; }
ReorderCounts Tracer::reorder_counts() const { return s_->reorder_counts; }
PacketCounts Tracer::packet_counts() const { return s_->packet_counts; }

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
  Context& ctx = *s.ctx;
  auto& impl = ctx.impl();
  const char* src = "trace/reorder.cl";
  bool sort = o.reorder == TraceOptions::Reorder::On;
  // Auto: only big batches in big scenes (see TraceOptions::Reorder), and only rays that are not already
  // coherent in their given order.
  if (o.reorder == TraceOptions::Reorder::Auto && count >= auto_reorder_min_rays &&
      s.triangle_count >= auto_reorder_min_triangles)
    sort = s.sampled_incoherence(rays, count) >= auto_reorder_min_incoherence;
  if (o.reorder == TraceOptions::Reorder::Auto && !sort) ++s.reorder_counts.kept_in_order;
  if (sort) ++s.reorder_counts.sorted;
  // Packets, Auto: batches whose packets stay within about a leaf, in their given order (sorted rays were
  // measured slower in packets).
  bool packets = o.packets == TraceOptions::Packets::On;
  if (o.packets == TraceOptions::Packets::Auto && packet_layout(o.layout) && !sort &&
      o.profile == TraceOptions::Profile::Off && count >= auto_packet_min_rays)
    packets = s.sampled_packet_spread(rays, count) < (o.layout == TraceOptions::Layout::Pairs
                                                          ? auto_packet_max_spread_pairs
                                                          : auto_packet_max_spread_wide);
  ++(packets ? s.packet_counts.in_packets : s.packet_counts.ray_by_ray);
  auto traverse = [&](const Buffer<Ray>& in, Buffer<Hit>& out) {
    std::uint32_t per_item = rays_per_item(o, packets);
    std::uint32_t items = (count + per_item - 1) / per_item;
    std::uint32_t padded = std::uint32_t(detail::round_up(items, o.local_size));
    std::uint32_t start = padded * per_item;
    s.next_ray.upload(&start, 1);
    s.overflow.fill_zero();
    auto& k = impl.kernel("trace/trace.cl", "trace", defines(o, s.width, query, packets));
    detail::launch(ctx, k, items, o.local_size, s.traversal_nodes(), s.triangles, s.root_leaf_count, in, count,
                   out, s.next_ray, s.traversal_node_count(), s.overflow);
  };
  if (sort) {
    // Sort by the rays' keys, trace in that order, put the hits back: all of it is the trace's time.
    Buffer<std::uint64_t> keys(ctx, count);
    Buffer<std::uint32_t> order(ctx, count);
    Buffer<Ray> sorted(ctx, count);
    Buffer<Hit> sorted_hits(ctx, count);
    detail::launch(ctx, impl.kernel(src, "ray_keys"), count, 64, rays, count, s.scene_lo, s.scene_hi, keys, order);
    detail::radix_sort(ctx, keys, order, count, 63);
    detail::launch(ctx, impl.kernel(src, "gather_rays"), count, 64, rays, order, count, sorted);
    traverse(sorted, sorted_hits);
    detail::launch(ctx, impl.kernel(src, "scatter_hits"), count, 64, sorted_hits, order, count, hits);
  } else {
    traverse(rays, hits);
  }
  std::uint32_t overflow = s.overflow.download_one(0);
  if (overflow & 2u)
    throw Error("trace: a ray visited more nodes than the tree has (" + std::to_string(s.traversal_node_count()) +
                "): the tree's structure is broken");
  if (overflow & 1u)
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
