#pragma once
// bvh-report --scaling: how build time and memory grow with the scene, every method and Embree's three
// qualities on a shared scene tiled K x K (tile:NAME:K), written as scaling.csv, scaling.md and log-log plots.
#include <string>
#include <vector>

#include "report.hpp"

namespace bvhkit::report {

struct ScalingOptions {
  std::string scene = "crytek_sponza";    ///< the scene tiled
  std::vector<std::uint32_t> tiles = {1, 2, 3, 5, 7};  ///< K of each size
  std::vector<Variant> variants;          ///< the methods (default: every method with its defaults)
  unsigned repeat = 1;                    ///< builds per measurement (the median)
  std::string out_dir, device_spec, command;
};

/// Measures, writes DIR/scaling.csv, scaling.md, scaling_time.svg, scaling_memory.svg; false when a tree
/// failed validation.
bool run_scaling(const ScalingOptions& options);

}  // namespace bvhkit::report
