#pragma once
// The comparison's arithmetic, kept apart from the measuring so it can be tested on hand-made numbers:
// normalisation by a baseline method, averages over scenes, the Pareto front, time to image.
#include <map>
#include <string>
#include <vector>

#include "bvhkit/build.hpp"

namespace bvhkit::report {

/// One method's result on one scene in one layout.
struct Cell {
  std::string scene, method;
  double build_ms = 0, cost = 0;        ///< build_ms includes the collapse of wide layouts
  std::map<std::string, double> mrays;  ///< per ray type
  double rays = 0, trace_ms = 0;        ///< all ray types together
  std::string layout = "bvh2";          ///< bvh2, bvh4, bvh8 (full-precision wide) or cbvh8 (compressed)
  double collapse_ms = 0;               ///< the part of build_ms spent collapsing
  std::map<std::string, double> mrays_reordered;  ///< per secondary ray type, with ray reordering on
  /// The path tracer's rays per second over a whole render (every ray type, shading and compaction
  /// included), Mrays/s, with reordering off and on; 0: not measured.
  double render_mrays = 0, render_mrays_reordered = 0;
};

/// A row of the comparison: a builder with its options. The comparison's PRBVH variants are PRBVH on LBVH
/// (prbvh), with annealing (prbvh_a: PRBVH^A), on SBVH (prbvh_s: PRBVH_S) and on SBVH with annealing
/// (prbvh_s_a: PRBVH_S^A); every other name is a method with its defaults.
struct Variant {
  std::string name;
  BuildOptions options;
};
/// "ploc" or "prbvh_s_a" -> its variant; throws Error naming the valid ones.
Variant parse_variant(const std::string& name);
/// Every method and the three PRBVH variants, in the comparison's order.
std::vector<Variant> all_variants();

/// mrays_reordered / mrays of one ray type, averaged over the scenes, per label (cells without it skipped):
/// the speed-up ray reordering gives.
std::map<std::string, double> average_reordering_gain(const std::vector<Cell>& cells, const std::string& type);

/// "method" for binary cells, "method layout" for the others.
std::string label(const Cell& cell);

/// value(cell) / value(the baseline method's cell of the same scene and, with same_layout, the same layout,
/// else the binary one), averaged over the scenes where both exist and the baseline's value is positive;
/// per label. The comparison's "average relative" figures: costs against LBVH of the same branching
/// factor, speeds against binary LBVH.
std::map<std::string, double> average_relative(const std::vector<Cell>& cells, const std::string& baseline,
                                               double (*value)(const Cell&), bool same_layout = false);

/// Labels of one scene's cells on the Pareto front of (build time, y(cell)): no other cell is at least as
/// good in both and better in one. y is the SAH cost unless given (e.g. the trace time of the workload).
std::vector<std::string> pareto_front(const std::vector<Cell>& scene_cells, double (*y)(const Cell&) = nullptr);

/// v printed with a printf format ("%.2f"), for tables and plots.
std::string fmt(const char* format, double v);
/// Text for SVG and XML: & < > " ' as entities (scene names and labels come from files and options).
std::string xml_escape(const std::string& text);
/// Build time plus the time to trace `rays` rays at the cell's measured rate (all ray types together), ms.
double time_to_image_ms(const Cell& cell, double rays);

}  // namespace bvhkit::report
