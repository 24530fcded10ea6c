// The adaptive pipeline's measurements and model (include/bvhkit/plan.hpp).
#include "bvhkit/plan.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "bvhkit/error.hpp"

namespace bvhkit {
namespace {

// The candidates and their constants, from a full bvh-report run (tools/bvh-report/results at 7e2d84f, 8-wide
// trees): the median over the shared scenes of build time per triangle (µs, the collapse included) and of
// the trace rate relative to H-PLOC's 8-wide tree on the same scene and rays. The annealing variants are
// left out: 2.7x the build time of their plain forms for a rate within noise of theirs.
struct Model {
  const char* name;
  Method method, base;
  double build_us_per_triangle, relative_rate;
};
constexpr Model models[] = {
    {"lbvh", Method::Lbvh, Method::Lbvh, 0.117, 0.840},   {"hlbvh", Method::Hlbvh, Method::Lbvh, 0.139, 0.954},
    {"hploc", Method::Hploc, Method::Lbvh, 0.189, 1.000}, {"ploc", Method::Ploc, Method::Lbvh, 0.240, 0.913},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 0.393, 0.956}, {"sah", Method::Sah, Method::Lbvh, 0.743, 1.051},
    {"sbvh", Method::Sbvh, Method::Lbvh, 4.507, 1.062},   {"prbvh", Method::Prbvh, Method::Lbvh, 4.525, 1.044},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 6.632, 1.091},
};

// H-PLOC's 8-wide rate on the report's workload (Mrays/s) against the box overlap: a least-squares fit of
// log(rate) on log(overlap) over the shared scenes: 16.24 overlap^-0.302 (interiors trace slower; the fit
// is rough, reciprocating_saw runs 2.8x faster than it says). The builders' relative rates showed no
// dependence on the features above the machine's noise, so they are medians.
constexpr double base_rate_at_overlap_1 = 16.24, base_rate_exponent = -0.302;

double box_area(const float lo[3], const float hi[3]) {
  double d[3];
  for (int k = 0; k < 3; ++k) d[k] = std::max(0.0, double(hi[k]) - double(lo[k]));
  return 2 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
}

}  // namespace

SceneFeatures measure_features(const Mesh& mesh) {
  SceneFeatures f;
  f.triangles = std::uint32_t(mesh.triangle_count());
  if (f.triangles == 0) return f;
  float scene_lo[3] = {INFINITY, INFINITY, INFINITY}, scene_hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  double boxes = 0;
  std::vector<double> oblong;
  oblong.reserve(f.triangles);
  // A sample of at most 2^16 triangles, evenly spread: the features are ratios and medians, and the
  // planner's time counts in the build.
  const std::uint32_t step = std::max<std::uint32_t>(1, f.triangles >> 16);
  for (std::uint32_t t = 0; t < f.triangles; t += step) {
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    double v[3][3];
    for (int i = 0; i < 3; ++i)
      for (int k = 0; k < 3; ++k) {
        float x = mesh.positions[3 * std::size_t(mesh.indices[3 * std::size_t(t) + i]) + k];
        v[i][k] = x;
        lo[k] = std::min(lo[k], x);
        hi[k] = std::max(hi[k], x);
      }
    for (int k = 0; k < 3; ++k) {
      scene_lo[k] = std::min(scene_lo[k], lo[k]);
      scene_hi[k] = std::max(scene_hi[k], hi[k]);
    }
    double a = box_area(lo, hi);
    boxes += a;
    double e1[3], e2[3];
    for (int k = 0; k < 3; ++k) {
      e1[k] = v[1][k] - v[0][k];
      e2[k] = v[2][k] - v[0][k];
    }
    double c[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    double area = 0.5 * std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    if (area > 0) oblong.push_back(a / (4 * area));
  }
  double scene = box_area(scene_lo, scene_hi);
  f.box_overlap = scene > 0 ? boxes * step / scene : 0;  // the sample's sum scaled to every triangle
  if (!oblong.empty()) {
    std::nth_element(oblong.begin(), oblong.begin() + oblong.size() / 2, oblong.end());
    f.oblong = oblong[oblong.size() / 2];
  }
  return f;
}

Plan plan_pipeline(const Mesh& mesh, double rays) {
  if (!(rays > 0) || !std::isfinite(rays)) throw Error("plan: the number of rays must be positive and finite");
  auto t0 = std::chrono::steady_clock::now();
  Plan p;
  p.rays = rays;
  p.features = measure_features(mesh);
  const double base = base_rate_at_overlap_1 * std::pow(std::max(p.features.box_overlap, 1e-3), base_rate_exponent);
  for (const Model& m : models) {
    PlanCandidate c;
    c.name = m.name;
    c.build.method = m.method;
    c.build.prbvh.base = m.base;
    c.build_ms = m.build_us_per_triangle * p.features.triangles / 1e3;
    c.trace_ms = rays / (base * m.relative_rate) / 1e3;  // Mrays/s = rays per µs
    p.candidates.push_back(c);
  }
  for (std::size_t i = 1; i < p.candidates.size(); ++i)
    if (p.candidates[i].total_ms() < p.candidates[p.chosen].total_ms()) p.chosen = i;
  p.plan_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return p;
}

std::string Plan::explanation() const {
  char line[256];
  std::string s;
  std::snprintf(line, sizeof line,
                "features: %u triangles, box overlap %.3g, oblong %.3g (measured in %.1f ms)\n"
                "workload: %.3g rays; estimated time to image = build + rays / rate, 8-wide trees:\n",
                features.triangles, features.box_overlap, features.oblong, plan_ms, rays);
  s += line;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    const PlanCandidate& c = candidates[i];
    std::snprintf(line, sizeof line, "  %-8s build %9.1f ms + trace %11.1f ms = %11.1f ms%s\n", c.name.c_str(),
                  c.build_ms, c.trace_ms, c.total_ms(), i == chosen ? "   <- chosen" : "");
    s += line;
  }
  return s;
}

}  // namespace bvhkit
