#include "report.hpp"

namespace bvhkit::report {

std::string label(const Cell& cell) { return cell.layout == "bvh2" ? cell.method : cell.method + " " + cell.layout; }

std::map<std::string, double> average_relative(const std::vector<Cell>& cells, const std::string& baseline,
                                               double (*value)(const Cell&), bool same_layout) {
  std::map<std::pair<std::string, std::string>, double> base;  // (scene, layout)
  for (const Cell& c : cells)
    if (c.method == baseline) base[{c.scene, c.layout}] = value(c);
  std::map<std::string, double> sum, count;
  for (const Cell& c : cells) {
    auto b = base.find({c.scene, same_layout ? c.layout : "bvh2"});
    if (b == base.end() || !(b->second > 0)) continue;
    sum[label(c)] += value(c) / b->second;
    count[label(c)] += 1;
  }
  std::map<std::string, double> out;
  for (auto& [method, s] : sum) out[method] = s / count[method];
  return out;
}

std::vector<std::string> pareto_front(const std::vector<Cell>& cells, double (*y)(const Cell&)) {
  auto value = [&](const Cell& c) { return y ? y(c) : c.cost; };
  std::vector<std::string> front;
  for (const Cell& a : cells) {
    bool dominated = false;
    for (const Cell& b : cells)
      dominated |= &a != &b && b.build_ms <= a.build_ms && value(b) <= value(a) &&
                   (b.build_ms < a.build_ms || value(b) < value(a));
    if (!dominated) front.push_back(label(a));
  }
  return front;
}

double time_to_image_ms(const Cell& cell, double rays) {
  return cell.build_ms + (cell.rays > 0 ? rays * cell.trace_ms / cell.rays : 0);
}

}  // namespace bvhkit::report
