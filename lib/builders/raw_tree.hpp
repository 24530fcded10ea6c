#pragma once
// The intermediate form every builder produces before the shared leaf collapse.
#include <chrono>
#include <string>

#include "../cl.hpp"
#include "bvhkit/build.hpp"
#include "bvhkit/context.hpp"

namespace bvhkit::detail {

struct Primitives;

/// A binary tree whose leaves hold few references: parent links (BVHKIT_INVALID above the root), the root's
/// index (on the device), the list of leaf nodes, and per-primitive boxes the leaf boxes are made of.
/// Interior boxes need not be set yet: collapse_leaves computes them, with the per-node sizes, costs and
/// flags of its bottom-up pass, unless the builder already did that pass (bottom_up_done).
struct RawTree {
  Buffer<BvhNode> nodes;
  Buffer<std::uint32_t> parents;
  Buffer<std::uint32_t> root;
  Buffer<std::uint32_t> leaves;
  Buffer<std::uint32_t> refs;
  Buffer<cl_float4> prim_lo, prim_hi;  ///< by primitive id, or by reference position (see below)
  Buffer<std::uint32_t> sizes, flags;
  Buffer<float> costs;
  Buffer<std::uint32_t> input_errors;  ///< from Primitives::errors: checked once the build is done
  std::uint32_t node_count = 0, leaf_count = 0;
  bool bottom_up_done = false;
  /// prim_lo/hi hold one box per reference position instead of per triangle: the clipped parts of
  /// spatial splits, where a triangle's references have boxes smaller than the triangle's.
  bool boxes_by_reference = false;
  /// Every subtree covers consecutive positions of refs, each triangle once (LBVH's radix tree, before any
  /// optimiser moves a subtree): the leaf collapse keeps refs as they are instead of gathering them.
  bool leaves_in_order = false;

  /// Moves the input's boxes and check flags into the tree (prim_lo/hi, input_errors).
  void take_primitives(Primitives& in);

  /// The node arrays of a binary tree of n single-reference leaves (2n-1 nodes) and its root.
  void allocate_binary(Context& ctx, std::uint32_t n) {
    node_count = 2 * n - 1;
    leaf_count = n;
    nodes = Buffer<BvhNode>(ctx, node_count);
    parents = Buffer<std::uint32_t>(ctx, node_count);
    root = Buffer<std::uint32_t>(ctx, 1);
    sizes = Buffer<std::uint32_t>(ctx, node_count);
    flags = Buffer<std::uint32_t>(ctx, node_count);
    costs = Buffer<float>(ctx, node_count);
  }
};

/// Records phase times when profiling (waiting for the queue at each mark), else costs nothing.
class PhaseTimer {
 public:
  PhaseTimer(Context& ctx, BuildStats* stats, bool enabled) : ctx_(ctx), stats_(stats), enabled_(enabled && stats) {}
  void mark(const char* phase) {
    if (!enabled_) return;
    ctx_.finish();
    auto now = std::chrono::steady_clock::now();
    stats_->phases.emplace_back(phase, std::chrono::duration<double, std::milli>(now - last_).count());
    last_ = now;
  }

 private:
  Context& ctx_;
  BuildStats* stats_;
  bool enabled_;
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

/// A builder's input on the device: one box per primitive, the bounds of the boxes' centres
/// (centre_bounds[0..1]) and the input checks' flags; and the triangles when the primitives are a mesh's
/// (only SBVH's spatial splits need them: every other builder sees boxes alone). Builders move the boxes
/// and flags into their RawTree.
struct Primitives {
  std::uint32_t count = 0;
  Buffer<cl_float4> lo, hi, centre_bounds;
  Buffer<std::uint32_t> errors;     ///< errors[0], see triangle_primitives; empty when checked on the host
  const DeviceMesh* mesh = nullptr;  ///< the triangles, or null for build(boxes)
};

inline void RawTree::take_primitives(Primitives& in) {
  prim_lo = std::move(in.lo);
  prim_hi = std::move(in.hi);
  input_errors = std::move(in.errors);
}

/// The first stage of a triangle build: triangle boxes of the mesh on the device, the bounds of their
/// centres, and errors[0]: bit 0 a non-finite vertex, bit 1 an index out of range (the kernels stay in
/// bounds either way; throw_input_errors (boxes.hpp) reports them once the build is done, so no host round trip waits).
Primitives triangle_primitives(Context& ctx, const DeviceMesh& mesh);
/// The user's boxes uploaded, with their centres' bounds; throws Error naming the first box that is not
/// finite or has lo > hi.
Primitives box_primitives(Context& ctx, const std::vector<Aabb>& boxes);

/// The grid that Morton codes quantise the centres on (2^20 cells per axis).
enum class MortonCells {
  /// Cubic cells over the longest side of the centre bounds: the curve's top splits cut the long axes
  /// first, as a SAH split would. Best for the builders that cluster along the curve (LBVH, PLOC, H-PLOC,
  /// ATRBVH): on sponza_grid_3x3 (flat, 5 x 1 x 3) PLOC's SAH cost 294.8 -> 276.5, LBVH's 439 -> 396.
  Cube,
  /// Cells stretched to the centre bounds on each axis: HLBVH's top levels bin by these cells (32 per
  /// axis), and a flat scene's short axis would otherwise get few bins (its cost rises 2-4 %).
  CentreBounds,
};

/// 60-bit Morton codes of the box centres over `centre_bounds` (keys, by triangle), and the words
/// morton_sort orders: order[t] = (keys[t] >> 28) << 32 | t (the high 32 bits above the id).
void morton_codes(Context& ctx, const Buffer<cl_float4>& prim_lo, const Buffer<cl_float4>& prim_hi, std::uint32_t n,
                  const Buffer<cl_float4>& centre_bounds, MortonCells cells, Buffer<std::uint64_t>& keys,
                  Buffer<std::uint64_t>& order);
/// The stable sort of the triangles by their Morton codes: sorted_keys and refs (the triangle ids) in the
/// order of (code, id). Four passes over the order words' high bits, then the runs of equal high bits by the
/// whole code (or, when a run is long, one 60-bit sort of (code, id) pairs). `order` is used up.
void morton_sort(Context& ctx, const Buffer<std::uint64_t>& keys, Buffer<std::uint64_t>& order, std::uint32_t n,
                 Buffer<std::uint64_t>& sorted_keys, Buffer<std::uint32_t>& refs);

/// The binary radix tree over n sorted keys, bottom-up (Apetrei 2014) with boxes and the leaf collapse's
/// costs: tree.refs (the sorted triangle ids) and prim boxes must be set; everything else is filled, and
/// tree.bottom_up_done is set.
void hierarchy(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n, const BuildOptions& options,
               RawTree& tree);

/// The primitives' boxes moved into tree.prim_lo/hi (and tree.input_errors), their Morton codes sorted, and
/// tree.refs = the primitive ids in that order; returns the sorted keys.
Buffer<std::uint64_t> morton_order(Context& ctx, Primitives& in, RawTree& tree, PhaseTimer& timer,
                                   MortonCells cells = MortonCells::Cube);

/// LBVH as a raw tree of single-reference leaves: all the stages above; the sorted keys go to *keys if
/// asked for (the builders that refine the LBVH need them).
RawTree lbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer,
             Buffer<std::uint64_t>* keys = nullptr, MortonCells cells = MortonCells::Cube);

/// PLOC (PLOC++ form) over the Morton order: see kernels/builders/ploc.cl.
RawTree ploc(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer);
/// Its clustering stage over n references in the order of tree.refs (prim boxes set): fills the rest of the
/// tree (leaf k = node n-1+k; a merge creates node (lowest leaf position of the higher cluster) - 1) and
/// bottom_up_done.
void ploc_clusters(Context& ctx, std::uint32_t n, const BuildOptions& options, RawTree& tree, PhaseTimer& timer);

/// H-PLOC over the Morton order in one bottom-up pass: see kernels/builders/hploc.cl.
RawTree hploc(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer);
/// Its clustering over n sorted keys (tree.refs and prim boxes set); numbering as in ploc_clusters.
void hploc_clusters(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n,
                    const BuildOptions& options, RawTree& tree, PhaseTimer& timer);

/// HLBVH: the LBVH with its top levels rebuilt by binned SAH over clusters; see kernels/builders/hlbvh.cl.
RawTree hlbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer);
/// Its rebuild of the levels above the clusters, on the LBVH raw tree that hierarchy() made of these keys.
void hlbvh_top(Context& ctx, const Buffer<std::uint64_t>& sorted_keys, std::uint32_t n, const BuildOptions& options,
               RawTree& tree, PhaseTimer& timer);

/// ATRBVH: the LBVH restructured by agglomerative treelets; see kernels/builders/atrbvh.cl.
RawTree atrbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer);
/// Its restructuring passes on a raw tree of n single-reference leaves (nodes n-1+i) with costs set.
void atrbvh_passes(Context& ctx, std::uint32_t n, const BuildOptions& options, RawTree& tree, PhaseTimer& timer);

/// The references in the three centroid orders (sah.cl, three radix sorts): order[a n + i] is the triangle
/// at position i of axis a's order, olo/ohi its box (3n each); ties keep triangle order. `defines`: the
/// caller's sah.cl program (the kernels do not depend on them), so no other program is compiled.
void centroid_orders(Context& ctx, const std::string& defines, const Buffer<cl_float4>& prim_lo,
                     const Buffer<cl_float4>& prim_hi, std::uint32_t n, Buffer<std::uint32_t>& order,
                     Buffer<cl_float4>& olo, Buffer<cl_float4>& ohi);

/// Full-sweep SAH, breadth-first over all references at once: see kernels/builders/sah.cl.
RawTree sah(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer);

/// SBVH, breadth-first with spatial splits and duplicated references: see kernels/builders/sbvh.cl. Leaves
/// hold single references, with boxes by reference position (boxes_by_reference); stats get the spatial
/// splits and references.
RawTree sbvh(Context& ctx, Primitives& in, const BuildOptions& options, PhaseTimer& timer, BuildStats* stats);

/// PRBVH: parallel reinsertion on the raw tree of any builder (boxes computed first if need be), until the
/// gains fade; the tree keeps its leaves and root, and its bottom-up pass is redone by the leaf collapse.
void prbvh(Context& ctx, const BuildOptions& options, RawTree& tree, PhaseTimer& timer, BuildStats* stats);

/// Its search stage: for candidates first, first + stride, ... (count of them), the best move's gain
/// (interior area saved), target X (BVHKIT_INVALID when no move beats min_gain, or with temperature > 0
/// the annealing threshold) and the highest node it changes.
void prbvh_find_moves(Context& ctx, RawTree& tree, std::uint32_t first, std::uint32_t stride, std::uint32_t candidates,
                      float min_gain, float temperature, std::uint32_t seed, std::uint32_t iteration,
                      Buffer<float>& gains, Buffer<std::uint32_t>& targets, Buffer<std::uint32_t>& tops);

/// The leaf collapse's bottom-up pass alone (boxes, sizes, costs, decisions), unless already done.
void bottom_up(Context& ctx, RawTree& tree, const BuildOptions& options, PhaseTimer& timer);

/// The SAH leaf collapse shared by all builders; see kernels/builders/collapse_leaves.cl.
Bvh2 collapse_leaves(Context& ctx, RawTree& tree, std::uint32_t triangle_count, const BuildOptions& options,
                     PhaseTimer& timer);

}  // namespace bvhkit::detail
