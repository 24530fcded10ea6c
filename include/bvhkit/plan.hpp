#pragma once
// The adaptive pipeline (Method::Auto): cheap measurements of a scene and a model fitted on the shared
// scenes choose the builder, optimizer and layout with the least estimated time to image.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "bvhkit/build.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit {

/// Cheap measurements of a scene that the model reads (on an even sample of 2^14 to 2^15 triangles, or all).
struct SceneFeatures {
  std::uint32_t triangles = 0;
  /// How much the geometry surrounds the viewpoints: the sampled triangles' solid angle seen from each,
  /// over 4 pi, scaled to all triangles and averaged over the viewpoints (at most 8): the surfaces a ray
  /// from a viewpoint crosses on average (about 0.02 for a scan seen from outside, 2-6 in an interior).
  /// 0 without viewpoints: the rays are taken to come from outside.
  double enclosure = 0;
};
/// Throws Error for a non-finite viewpoint.
SceneFeatures measure_features(const Mesh& mesh, const std::vector<std::array<float, 3>>& viewpoints = {});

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
///   rate  = base x relative, base = b0 (1 + enclosure)^b1 the scene's rate (interiors trace slower)
///           and relative = r0 (1 + enclosure)^r1 the pipeline's speed against it (Morton-code trees
///           lose ground in interiors, spatial splits gain),
/// every constant a median or a least-squares fit over the 11 shared scenes of two full bvh-report runs
/// (lib/plan.cpp). rays must be positive and finite.
/// viewpoints: where the rays start (the cameras' positions), for SceneFeatures::enclosure.
Plan plan_pipeline(const Mesh& mesh, double rays, const std::vector<std::array<float, 3>>& viewpoints = {});

}  // namespace bvhkit
