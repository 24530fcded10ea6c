#include "bvhkit/cost.hpp"

#include "bvhkit/bvh.hpp"

namespace bvhkit {

static double area(const BvhNode& n) {
  double d[3];
  for (int k = 0; k < 3; ++k) d[k] = n.hi[k] > n.lo[k] ? double(n.hi[k]) - double(n.lo[k]) : 0.0;
  return 2.0 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
}

double sah_cost(const HostBvh& bvh, const CostModel& model) {
  if (bvh.nodes.empty()) return 0;
  double root = area(bvh.nodes[0]);
  bool flat = !(root > 0);
  double interior = 0, leaves = 0;
  for (const BvhNode& n : bvh.nodes) {
    double a = flat ? 1.0 : area(n);
    if (is_leaf(n))
      leaves += a * leaf_count(n);
    else
      interior += a;
  }
  return (model.ct * interior + model.ci * leaves) / (flat ? 1.0 : root);
}

}  // namespace bvhkit
