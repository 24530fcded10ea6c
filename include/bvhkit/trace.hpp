#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/mesh_buffer.hpp"
#include "bvhkit/types.h"

namespace bvhkit {

enum class Query {
  Closest,  ///< the nearest hit in [tmin, tmax]
  Any,      ///< occlusion: any hit in [tmin, tmax]; the id is an occluding triangle
};

/// How traversal runs; the defaults are the fastest measured on PoCL with `bvh-trace --sweep` (see README).
/// Each combination is one compile-time variant of kernels/trace/trace.cl.
struct TraceOptions {
  enum class Layout {
    Auto,        ///< binary BVH: Pairs; wide BVH: Compressed when it is marked compressed, else Wide
    Pairs,       ///< binary: TraversalNode, both child boxes in the parent (Aila & Laine 2009)
    Nodes,       ///< binary: the builders' BvhNode array as it is (each child's box read from the child)
    Wide,        ///< wide (4 or 8): WideNode4/WideNode8, full-precision child boxes side by side
    Compressed,  ///< wide (8): CompressedNode, 80 bytes, quantised boxes, children in octant order
  };
  Layout layout = Layout::Auto;
  /// Visit the nearer child first (binary: else left first; wide: sort the hit children by entry
  /// distance, else take them in slot order, which for 8-wide trees is the ray's octant order).
  bool nearest_first = true;
  std::uint32_t rays_per_item = 2;  ///< rays one work-item traces in lockstep (1..8)
  /// Packets (Layout::Pairs and Layout::Wide): each work-item traces 8 neighbouring rays as one packet with
  /// one shared stack, each node fetched once for all 8 and its boxes tested against the 8 rays at once; leaves are tested ray
  /// by ray with the same test, so the hits are the same. Pays for coherent rays (camera rays, shadow rays
  /// toward one light over large surfaces), not for scattered ones. A node that one ray of a packet enters
  /// alone is traced by that ray alone. On: every batch (rays_per_item is then 8); Auto: on those layouts,
  /// batches of at least auto_packet_min_rays rays, not reordered, whose sampled packets stay together: the
  /// median distance between a packet's first and last ray (at their origins and at the scene's centre) is
  /// under auto_packet_max_spread_wide (or _pairs) typical leaf extents; Off: ray by ray.
  enum class Packets { Off, On, Auto };
  Packets packets = Packets::Auto;
  bool persistent = false;          ///< finished rays' slots fetch new rays from a global counter
  std::uint32_t local_size = 32;    ///< work-group size
  std::uint32_t stack_size = 96;    ///< traversal stack entries per ray; deeper trees are an Error
  /// Leaf triangles per SIMD pack (structure of arrays, one vector watertight test per pack, the same hits
  /// bit for bit): 1 (one by one), 4 or 8. Layout::Nodes always uses 1.
  std::uint32_t triangle_pack = 4;
  /// Measurement variants for `bvh-trace --profile` (their hits are not the query's: use Off): every leaf
  /// test done twice, every node's box tests done twice, or rays set up and misses written without traversal.
  enum class Profile { Off, RepeatLeaves, RepeatNodes, SetupOnly };
  Profile profile = Profile::Off;
  /// Ray reordering (Meister et al. 2020): sort each batch by a Morton-style key of the rays' origins and
  /// end points before tracing, the key computation and sort counted in the trace. Auto sorts only where it
  /// was measured to pay off (README, Ray reordering): batches of at least auto_reorder_min_rays rays, in
  /// scenes of at least auto_reorder_min_triangles triangles, whose neighbouring rays are incoherent (at
  /// least auto_reorder_min_incoherence of neighbouring pairs far apart in key space; camera and shadow
  /// rays in pixel order are not).
  enum class Reorder { Off, On, Auto };
  Reorder reorder = Reorder::Off;
};

constexpr std::uint32_t auto_reorder_min_rays = 1u << 16;
constexpr std::uint32_t auto_reorder_min_triangles = 250000;
constexpr double auto_reorder_min_incoherence = 0.5;
constexpr std::uint32_t auto_packet_min_rays = 8192;  // below, the coherence sample costs more than packets gain
/// Packets::Auto's limits on the sampled packets' spread, in leaf extents, per layout. Measured (README,
/// Traversal), 8-wide: camera and shadow rays in interiors 0.2-0.3 (packets 1.1-1.4x faster), scanned meshes
/// at 1024x768 1.1-1.7 (even), stanford_bunny at 512x384 2.3-2.6 (packets slower), diffuse bounces 22-45
/// (slower). Binary pairs, whose visits cost the packet little: stanford_bunny at 512x384 (packets 1.1-1.3x
/// faster), at 256x192, about 5 (even), at 128x96, about 10 (slower).
constexpr double auto_packet_max_spread_wide = 1.5;
constexpr double auto_packet_max_spread_pairs = 4.0;

/// Packets' decisions over a Tracer's trace calls.
struct PacketCounts {
  std::uint64_t in_packets = 0;
  std::uint64_t ray_by_ray = 0;
};

/// Ray reordering's decisions over a Tracer's trace calls (calls with no rays or no triangles count in neither).
struct ReorderCounts {
  std::uint64_t sorted = 0;         ///< batches sorted (Reorder::On, or Auto where it pays off)
  std::uint64_t kept_in_order = 0;  ///< batches Reorder::Auto left in order: few rays, a small scene, or coherent rays
};

/// A BVH prepared for traversal: its traversal layout and its triangles in leaf order, on the device.
/// Keeps its own copies: the BVH and DeviceMesh may go away afterwards. Throws Error for a layout that
/// does not fit the tree (Pairs or Nodes for a wide tree, Wide or Compressed for a binary one, Compressed
/// for a 4-wide one), and for a mesh with a vertex index out of range.
class Tracer {
 public:
  Tracer(Context& ctx, const Bvh2& bvh, const DeviceMesh& mesh, const TraceOptions& options = {});
  Tracer(Context& ctx, const WideBvh& bvh, const DeviceMesh& mesh, const TraceOptions& options = {});
  ~Tracer();
  Tracer(Tracer&&) noexcept;
  Tracer& operator=(Tracer&&) noexcept;

  /// Traces the first `count` rays of `rays` (all when count is 0) into `hits` on the device, without a
  /// round trip through the host. Invalid rays (see Ray) are misses. Throws Error when `hits` is too small
  /// or the tree is deeper than the stack.
  void trace(const Buffer<Ray>& rays, Buffer<Hit>& hits, Query query = Query::Closest, std::uint32_t count = 0);
  /// The same for host arrays (uploads, traces, downloads).
  std::vector<Hit> trace(const std::vector<Ray>& rays, Query query = Query::Closest);

  /// The options, with Layout::Auto resolved to the layout in use.
  const TraceOptions& options() const;
  std::uint32_t width() const;  ///< 2, 4 or 8
  ReorderCounts reorder_counts() const;
  /// Batches traced in packets and ray by ray (see TraceOptions::Packets).
  PacketCounts packet_counts() const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

/// The variant's kernel build options (for reports); width 2 for binary layouts.
std::string describe(const TraceOptions& options, std::uint32_t width = 2);
/// Layout names: "auto", "pairs", "nodes", "wide", "compressed"; parse_layout throws Error for others.
const char* layout_name(TraceOptions::Layout layout);
TraceOptions::Layout parse_layout(const std::string& name);

}  // namespace bvhkit
