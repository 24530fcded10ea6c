#pragma once
#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "bvhkit/bvh.hpp"
#include "bvhkit/mesh_buffer.hpp"

namespace bvhkit {

enum class Method {
  Lbvh,  ///< Karras 2012: 60-bit Morton codes, radix sort, binary radix tree (fastest, lowest quality)
  Hlbvh,  ///< Garanzha et al. 2011: LBVH below Morton-grid clusters, binned SAH above them
  Atrbvh, ///< Domingues & Pedrini 2015: the LBVH optimised by agglomerative treelet restructuring
  Ploc,   ///< Meister & Bittner 2018 in the PLOC++ form: agglomerative clustering over the Morton order
  Hploc,  ///< Benthin et al. 2024: PLOC on short cluster lists in one bottom-up pass over the LBVH
  Sah,    ///< top-down full-sweep SAH (object splits; Stich et al.'s SBVH without spatial splits)
  Sbvh,   ///< Stich et al. 2009: the full-sweep SAH with spatial splits (triangles clipped, duplicated)
  Prbvh,  ///< Meister & Bittner 2018: another builder's tree optimised by parallel reinsertion
  /// The adaptive pipeline (plan.hpp): the builder, optimizer, width and layout with the least estimated
  /// time to image for BuildOptions::auto_rays rays from auto_viewpoints, chosen from cheap measurements
  /// of the scene; the binary tree is returned, the width and layout are in BuildStats. Not in all_methods().
  Auto,
};

/// HLBVH's parameters (BuildOptions::hlbvh).
struct HlbvhOptions {
  /// Keys sharing their top bits form a cluster, a cell of the Morton grid (6..15; default 15, a 32^3
  /// grid, as in the comparison). The cells are the SAH bins above the clusters.
  std::uint32_t top_bits = 15;
};

/// ATRBVH's parameters (BuildOptions::atrbvh).
struct AtrbvhOptions {
  /// Leaves of a treelet (3..16; default 9, the paper's).
  std::uint32_t treelet = 9;
  /// Restructuring passes; pass k treats subtrees of at least treelet * 2^k references, and passes past
  /// the scene's size are skipped (default 20, as in the comparison).
  std::uint32_t iterations = 20;
};

/// PLOC's parameters (BuildOptions::ploc).
struct PlocOptions {
  /// Neighbours searched on each side of a cluster in Morton order (1..256; default 8). Larger finds
  /// better pairs at a cost linear in the radius (tested 8 at a time, on both sides at once).
  std::uint32_t radius = 8;
  /// Doubles the radius each time the clusters quarter, up to 4 x radius: the later, smaller iterations
  /// afford it. On (the default) it gives 8 -> 32 a better tree than a fixed 16, in less time.
  bool adaptive = true;
  /// The last `tail` clusters are merged in one work-group without host round trips (0: never; at most
  /// what the device's local memory holds, 84 bytes a cluster; default 4096).
  std::uint32_t tail = 4096;
};

/// H-PLOC's parameters (BuildOptions::hploc).
struct HplocOptions {
  /// Neighbours searched on each side within a subtree's cluster list (1..32; default 16).
  std::uint32_t radius = 16;
  /// Clusters a subtree hands up to its parent; more are merged first (2..32; default 32, the paper's
  /// warp). 16 and 32 against 8 and 16: SAH cost 3 % lower on crytek_sponza and dream_apartment, 0.3-0.4 %
  /// on sibenik and sponza_grid_3x3, 0.9 % higher on stanford_bunny, for about 10-15 % more build time.
  std::uint32_t max_clusters = 32;
};

/// SBVH's parameters (BuildOptions::sbvh).
struct SbvhOptions {
  /// Spatial split candidates per axis: the node's box cut into this many equal bins (2..256; default
  /// 128, as in the comparison).
  std::uint32_t bins = 128;
  /// Spatial splits are tried only where the best object split's children overlap by more than
  /// alpha * A(root) (>= 0; default 1e-5, Stich et al.'s). 0 tries them wherever the children overlap.
  float alpha = 1e-5f;
  /// Spatial splits only in nodes above this depth (the root has depth 0; default 48, the comparison's);
  /// 0 gives the full-sweep SAH's tree.
  std::uint32_t max_depth = 48;
  /// Bins per reference: a node of n references is cut into min(bins, bins_per_reference * n) bins
  /// (0..64; 0 always takes `bins`, as the comparison did; default 2). Finer bins in a deep node give its
  /// large triangles dozens of parts to bin for no better plane: on crytek_sponza, sibenik, stanford_bunny
  /// and dream_apartment the trees' costs stay within 0.04 % of 128 bins everywhere, in half the binning.
  std::uint32_t bins_per_reference = 2;
  /// A spatial split is taken where its SAH cost is below spatial_bias times the best object split's
  /// (0.5..2; default 1.05; 1 takes the cheaper, as Stich et al.). The greedy SAH sees only the split's own
  /// cost, not that a spatial split's tighter children split better below it: on crytek_sponza 1.05 gives
  /// 170.5 instead of 174.4, on sponza_grid_3x3 267.3 instead of 273.1; every shared scene's tree is
  /// 0.4-5.1 % cheaper, in about the same build time on the interiors and up to 1.9x on the scans (README).
  float spatial_bias = 1.05f;
  /// A node of at most this many references has its whole subtree built by one work-item: the same
  /// tree as the level-by-level build, whose launches, scans and passes over all of a level's references
  /// cost more than one core spends on a subtree once there are a few subtrees per core. 0 (default): on
  /// a CPU device triangles / (2 * compute units), clamped to 4096..65536, on other devices never; up to
  /// 8: never (levels only).
  std::uint32_t subtree_size = 0;
};

/// PRBVH's parameters (BuildOptions::prbvh).
struct PrbvhOptions {
  Method base = Method::Lbvh;  ///< the builder whose tree is optimised (any but Prbvh; default LBVH)
  /// Iterations at most (default 200). Each moves the candidates' best reinsertions that do not touch
  /// each other's nodes, then refits.
  std::uint32_t iterations = 200;
  /// Every stride-th node is a candidate, rotating, at first (1..64; default 16); the stride halves each
  /// time an iteration lowers the cost by less than `threshold`, and the search stops when that happens
  /// at stride 1.
  std::uint32_t stride = 16;
  float threshold = 1e-3f;  ///< relative cost improvement below which gains count as faded (default 1e-3)
  /// Gain against cost (Method::Auto sets it): when > 0, the estimated time (ms) to trace the workload on
  /// the tree as given. An iteration's gain is that time times its relative cost drop (trace time taken as
  /// proportional to the SAH cost); gains count as faded when one is below the iteration's own time, so
  /// the search stops once more iterations cost more than they can save. 0 (default): only `threshold`.
  double workload_trace_ms = 0;
  /// The iteration's time in that comparison: a fixed model, `iteration_us_per_triangle` microseconds per
  /// triangle (default 0.3, measured on PoCL on 2 cores: 0.26-0.32 on stanford_bunny, sibenik and
  /// crytek_sponza), not the wall clock, so that the stop and the tree are the same in every run.
  double iteration_us_per_triangle = 0.3;
  /// Simulated annealing (PRBVH^A): a move that raises the interior area by d is accepted with probability
  /// min(e^(-d/T), 1), T(i) = max(0, -sin(2 pi i / frequency)) * tmax * A(root) * (iterations - i) /
  /// iterations; it runs all `iterations` and returns the best tree seen.
  bool anneal = false;
  float tmax = 1e-3f;            ///< relative to the root's area (default 1e-3)
  std::uint32_t frequency = 50;  ///< iterations per period of the temperature (default 50)
  std::uint32_t seed = 1;        ///< the same seed gives the same tree
  /// Called after each iteration with its number and the raw tree's cost (e.g. for a progress line).
  std::function<void(std::uint32_t iteration, double cost)> on_iteration;
};

/// "lbvh" → Method::Lbvh ("auto" → Method::Auto); throws Error naming the valid methods for anything else.
Method parse_method(const std::string& name);
std::string method_name(Method m);
/// Every method but Auto, in the order of the registration table (lib/builders/methods.cpp).
std::vector<Method> all_methods();

struct BuildOptions {
  Method method = Method::Lbvh;
  /// Leaves hold at most this many references after the shared leaf collapse (1..64; default 8).
  std::uint32_t max_leaf_size = 8;
  /// The constants the leaf collapse minimises (default ct = 3, ci = 2).
  CostModel cost;
  HlbvhOptions hlbvh;
  AtrbvhOptions atrbvh;
  PlocOptions ploc;
  HplocOptions hploc;
  SbvhOptions sbvh;
  PrbvhOptions prbvh;
  /// Method::Auto: the rays the tree is for (default 1e8, about a 1024x768 image at 32 paths of 4 rays).
  double auto_rays = 1e8;
  /// Method::Auto: where the rays start (the cameras' positions; at most 8 are used). Empty (default): the
  /// rays are taken to come from outside the geometry; give them for interiors, which trace slower.
  std::vector<std::array<float, 3>> auto_viewpoints;
  /// Wait after each phase and record its time in BuildStats::phases (slightly slower builds).
  bool profile = false;
};

/// The parameters of the chosen method that shaped the tree, as "key=value ..." (empty for LBVH): printed
/// by the tools and stored in .bvh files (BuildParams::settings).
std::string method_settings(const BuildOptions& options);

/// A command-line option of a method, for tools: its names ("--radius"), its argument ("R"; empty for a
/// flag without a value), its help, and how it sets BuildOptions (throws Error for a bad value).
struct MethodOption {
  std::string names, arg, help;
  void (*set)(BuildOptions& options, const std::string& value);
};
/// A method as the registration table (lib/builders/methods.cpp) describes it, with its tools' options.
struct MethodInfo {
  Method method;
  std::string name, summary;
  std::vector<MethodOption> options;
};
/// Every method, Auto last, in the table's order.
std::vector<MethodInfo> method_info();

struct BuildStats {
  /// Wall time from the call to the BVH ready on the device, kernel compilation excluded (see
  /// Context::compile_ms); from a host Mesh it includes the upload.
  double build_ms = 0;
  std::vector<std::pair<std::string, double>> phases;  ///< only with BuildOptions::profile
  /// PRBVH: iterations run, and the raw tree's SAH cost (before the leaf collapse) before and after.
  std::uint32_t optimizer_iterations = 0;
  /// PRBVH: why the search ended: "threshold", "gain below cost" (PrbvhOptions::workload_trace_ms), "no
  /// moves", "iterations" (the limit) or "annealing schedule"; the iterations it did not run are
  /// PrbvhOptions::iterations - optimizer_iterations.
  std::string optimizer_stop;
  double cost_before_optimizer = 0, cost_after_optimizer = 0;
  std::vector<double> optimizer_costs;  ///< PRBVH: the raw tree's cost after each iteration
  /// SBVH: the spatial splits made, and the references before the leaf collapse (triangles plus duplicates;
  /// the same as the BVH's reference count).
  std::uint32_t spatial_splits = 0, references = 0;
  /// SBVH: candidate (node, axis) pairs whose clipped binning was skipped because a lower bound of their
  /// spatial split's cost, from the references' whole boxes, could not beat the object split.
  std::uint32_t spatial_axes_skipped = 0;
  /// Method::Auto: the pipeline chosen (a bvh-report variant name, to be collapsed to auto_width, in
  /// compressed nodes when auto_compressed) and why (Plan::explanation); the planning time is part of
  /// build_ms. auto_width 2: trace the binary tree.
  std::string auto_choice, auto_explanation;
  std::uint32_t auto_width = 0;
  bool auto_compressed = false;
};

/// Builds a binary BVH of the mesh. Throws Error for invalid options or geometry (non-finite positions,
/// indices out of range). An empty mesh gives an empty BVH (no nodes).
Bvh2 build(Context& ctx, const Mesh& mesh, const BuildOptions& options = {}, BuildStats* stats = nullptr);
Bvh2 build(Context& ctx, const DeviceMesh& mesh, const BuildOptions& options = {}, BuildStats* stats = nullptr);

/// Builds a binary BVH over the caller's primitives, given as boxes (spheres, curves, instances, anything
/// with bounds): leaves reference box indices, and Bvh2::triangle_count is the box count. Every method but
/// SBVH (whose spatial splits clip triangles) and Auto (which plans from triangles) takes boxes; for those
/// two it throws Error, and for a box that is not finite or has lo > hi (naming it). The boxes of a mesh's
/// triangles give the same tree as build(mesh) with that method. build_ms includes the upload.
Bvh2 build(Context& ctx, const std::vector<Aabb>& boxes, const BuildOptions& options = {}, BuildStats* stats = nullptr);

/// Compiles the programs these options use and runs them once on a small generated mesh, so that later
/// builds' times exclude kernel compilation and PoCL's first-launch code generation.
void warm_up(Context& ctx, const BuildOptions& options = {});

}  // namespace bvhkit
