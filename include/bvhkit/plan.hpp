#pragma once
// The adaptive pipeline (Method::Auto): cheap measurements of a scene and a model fitted on the shared
// scenes choose the builder, optimizer and layout with the least estimated time to image.
#include <cstdint>
#include <string>
#include <vector>

#include "bvhkit/build.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit {

/// Cheap measurements of a mesh (on an even sample of at most 2^16 triangles) that the model reads.
struct SceneFeatures {
  std::uint32_t triangles = 0;
  /// The triangles' box areas summed, over the scene box's area (both of the sample, scaled to all): how much triangle boxes overlap (large
  /// triangles in an interior: high; a fine scan: low).
  double box_overlap = 0;
  /// The median over triangles of box area / (4 x triangle area): how oblong or diagonal they are (1 for
  /// a right triangle with its legs along two axes).
  double oblong = 0;
};
SceneFeatures measure_features(const Mesh& mesh);

/// One pipeline the planner weighs: a builder with its optimizer, and the tree's width and traversal layout.
struct PlanCandidate {
  std::string name;  ///< as bvh-report names it: "hploc", "sbvh", "prbvh_s", ...
  BuildOptions build;
  std::uint32_t width = 8;  ///< 2 (trace the binary tree), or collapse to 4 or 8 wide
  bool compressed = false;  ///< 8-wide compressed nodes (Layout::Compressed)
  double build_ms = 0, trace_ms = 0;  ///< the model's estimates for this scene and workload
  double total_ms() const { return build_ms + trace_ms; }
  std::string layout() const;  ///< "bvh2", "bvh4", "bvh8" or "cbvh8", as bvh-report names layouts
};

struct Plan {
  SceneFeatures features;
  double rays = 0;
  std::vector<PlanCandidate> candidates;  ///< every pipeline weighed, with its estimates
  std::size_t chosen = 0;                 ///< the least estimated time to image
  double plan_ms = 0;                     ///< what measuring the features took
  const PlanCandidate& choice() const { return candidates[chosen]; }
  /// Several lines: the features, each candidate's estimate, the choice and why.
  std::string explanation() const;
};

/// The model (README, "Adaptive pipeline"): time to image = build + rays / rate, with
///   build = triangles x the pipeline's time per triangle (the collapse to its width included), and
///   rate  = base x relative, base = b0 overlap^b1 the scene's rate (interiors trace slower) and
///           relative = r0 overlap^r1 the pipeline's speed against it (Morton-code trees lose ground in
///           interiors, spatial splits gain),
/// every constant a median or a least-squares fit over the 11 shared scenes of a full bvh-report run
/// (lib/plan.cpp). rays must be positive and finite.
Plan plan_pipeline(const Mesh& mesh, double rays);

}  // namespace bvhkit
