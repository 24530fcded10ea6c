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

/// One pipeline the planner weighs: a builder with its optimizer, collapsed to an 8-wide tree.
struct PlanCandidate {
  std::string name;  ///< as bvh-report names it: "hploc", "sbvh", "prbvh_s", ...
  BuildOptions build;
  std::uint32_t width = 8;
  double build_ms = 0, trace_ms = 0;  ///< the model's estimates for this scene and workload
  double total_ms() const { return build_ms + trace_ms; }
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
///   build = triangles x the builder's time per triangle (8-wide collapse included), and
///   rate  = a base rate x the builder's speed relative to H-PLOC's tree, the base rate falling with the
///           triangle boxes' overlap (interiors trace slower),
/// every constant the median (or a fit) over the 11 shared scenes of a full bvh-report run (lib/plan.cpp).
/// rays must be positive and finite.
Plan plan_pipeline(const Mesh& mesh, double rays);

}  // namespace bvhkit
