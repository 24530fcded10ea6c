#pragma once
// The comparison's arithmetic, kept apart from the measuring so it can be tested on hand-made numbers:
// normalisation by a baseline method, averages over scenes, the Pareto front, time to image.
#include <map>
#include <string>
#include <vector>

namespace bvhkit::report {

/// One method's result on one scene.
struct Cell {
  std::string scene, method;
  double build_ms = 0, cost = 0;
  std::map<std::string, double> mrays;  ///< per ray type
  double rays = 0, trace_ms = 0;        ///< all ray types together
};

/// value(cell) / value(the baseline method's cell of the same scene), averaged over the scenes where both
/// exist and the baseline's value is positive; per method. The comparison's "average relative" figures.
std::map<std::string, double> average_relative(const std::vector<Cell>& cells, const std::string& baseline,
                                               double (*value)(const Cell&));

/// Methods of one scene on the Pareto front of (build time, y(cell)): no other method is at least as good
/// in both and better in one. y is the SAH cost unless given (e.g. the trace time of the workload).
std::vector<std::string> pareto_front(const std::vector<Cell>& scene_cells, double (*y)(const Cell&) = nullptr);

/// Build time plus the time to trace `rays` rays at the cell's measured rate (all ray types together), ms.
double time_to_image_ms(const Cell& cell, double rays);

}  // namespace bvhkit::report
