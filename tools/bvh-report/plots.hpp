#pragma once
// bvh-report's SVG plots, apart from the measuring so that a committed run can be drawn again from its CSV
// files (bvh-report --replot DIR): round-valued ticks with light grid lines on both axes, point labels
// placed where they overlap nothing and stay on the canvas, and bar charts in one panel per layout.
#include <cstdint>
#include <string>
#include <vector>

#include "report.hpp"

namespace bvhkit::report {

struct EmbreeBuild {
  std::string scene, quality;
  double commit_ms = 0, cost = 0;
};

/// One build of bvh-report --scaling: a method (or Embree's "embree low|medium|high") on the scene tiled
/// K x K, its time, the most device memory it held at once and its tree's cost.
struct ScalingRow {
  std::string scene, method;
  std::uint32_t tiles = 1;
  double triangles = 0, build_ms = 0, peak_bytes = 0, cost = 0;
  bool valid = true;
  bool warm = false;  ///< timed after an untimed build of the same size
};

/// About `target` round values (1, 2 or 5 times a power of ten apart) from one at or below lo to one at or
/// above hi.
std::vector<double> nice_ticks(double lo, double hi, int target = 6);
/// Powers of ten and, over less than two decades, their 2x and 5x, within [lo, hi] (both > 0).
std::vector<double> log_ticks(double lo, double hi);

/// A label's box on the canvas, for placing labels apart.
struct LabelBox {
  double x0, y0, x1, y1;
};
/// Where to write each point's label (its text's left baseline): the first of right, left, above and
/// below the point whose box stays on the canvas [0, width] x [0, height] and overlaps no label placed
/// before it nor any point; else the place with the least overlap. Text is `char_width` per character.
std::vector<std::pair<double, double>> place_labels(const std::vector<std::pair<double, double>>& points,
                                                    const std::vector<std::string>& labels, double width, double height,
                                                    double char_width = 6.2, double text_height = 11);

/// The scene's plots into `dir`: cost_vs_build_time_SCENE.svg (the binary trees and Embree's builds),
/// speed_SCENE.svg (Mrays/s per ray type and the path tracer's) and reordering_SCENE.svg (speed with ray
/// reordering over without), the bar charts in one panel per layout. `cells` are the scene's.
void write_scene_plots(const std::string& dir, const std::string& scene, const std::vector<Cell>& cells,
                       const std::vector<EmbreeBuild>& embree);

/// scaling_time.svg and scaling_memory.svg into `dir`: build time and peak memory against triangles,
/// log-log, one line per method.
void write_scaling_plots(const std::string& dir, const std::vector<ScalingRow>& rows);
/// The rows of DIR/scaling.csv; none when the folder has no such file.
std::vector<ScalingRow> read_scaling(const std::string& dir);

/// The cells and Embree builds of a report folder, read back from builds.csv, traces.csv and embree.csv.
void read_report(const std::string& dir, std::vector<Cell>& cells, std::vector<EmbreeBuild>& embree);

}  // namespace bvhkit::report
