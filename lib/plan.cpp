// The adaptive pipeline's measurements and model (include/bvhkit/plan.hpp).
#include "bvhkit/plan.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "bvhkit/error.hpp"

namespace bvhkit {
namespace {

// The candidates and their constants, fitted on a full bvh-report run (tools/bvh-report/results at a731874,
// 512x384 rays per camera, every builder and layout on the 11 shared scenes): per pipeline the median build
// time per triangle (µs, collapse included) and a least-squares fit of log(rate / base) on log(overlap),
// where a scene's base is the geometric mean of its 8-wide trees' rates. The annealing variants are left
// out: 2.7x the build time of their plain forms for a rate within noise of theirs.
struct Model {
  const char* name;
  Method method, base;
  std::uint32_t width;
  bool compressed;
  double build_us_per_triangle, rate_at_overlap_1, rate_exponent;
};
constexpr Model models[] = {
    {"lbvh", Method::Lbvh, Method::Lbvh, 2, false, 0.077, 0.707, -0.130},
    {"lbvh", Method::Lbvh, Method::Lbvh, 4, false, 0.114, 0.929, -0.113},
    {"lbvh", Method::Lbvh, Method::Lbvh, 8, false, 0.116, 1.072, -0.098},
    {"lbvh", Method::Lbvh, Method::Lbvh, 8, true, 0.113, 1.042, -0.143},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 2, false, 0.095, 0.694, -0.073},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 4, false, 0.130, 0.963, -0.077},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 8, false, 0.141, 1.059, -0.064},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 8, true, 0.134, 0.917, -0.051},
    {"hploc", Method::Hploc, Method::Lbvh, 2, false, 0.149, 0.606, 0.004},
    {"hploc", Method::Hploc, Method::Lbvh, 4, false, 0.188, 0.818, -0.004},
    {"hploc", Method::Hploc, Method::Lbvh, 8, false, 0.203, 0.958, 0.007},
    {"hploc", Method::Hploc, Method::Lbvh, 8, true, 0.203, 0.876, 0.002},
    {"ploc", Method::Ploc, Method::Lbvh, 2, false, 0.178, 0.570, 0.039},
    {"ploc", Method::Ploc, Method::Lbvh, 4, false, 0.220, 0.811, 0.020},
    {"ploc", Method::Ploc, Method::Lbvh, 8, false, 0.230, 0.962, 0.000},
    {"ploc", Method::Ploc, Method::Lbvh, 8, true, 0.221, 0.931, -0.033},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 2, false, 0.336, 0.629, 0.011},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 4, false, 0.374, 0.812, 0.026},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 8, false, 0.379, 0.964, 0.020},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 8, true, 0.382, 0.874, 0.004},
    {"sah", Method::Sah, Method::Lbvh, 2, false, 0.692, 0.657, 0.016},
    {"sah", Method::Sah, Method::Lbvh, 4, false, 0.725, 0.903, -0.010},
    {"sah", Method::Sah, Method::Lbvh, 8, false, 0.722, 1.002, 0.011},
    {"sah", Method::Sah, Method::Lbvh, 8, true, 0.720, 0.915, -0.011},
    {"sbvh", Method::Sbvh, Method::Lbvh, 2, false, 4.422, 0.591, 0.118},
    {"sbvh", Method::Sbvh, Method::Lbvh, 4, false, 4.451, 0.844, 0.070},
    {"sbvh", Method::Sbvh, Method::Lbvh, 8, false, 4.474, 0.955, 0.068},
    {"sbvh", Method::Sbvh, Method::Lbvh, 8, true, 4.458, 0.935, 0.024},
    {"prbvh", Method::Prbvh, Method::Lbvh, 2, false, 4.174, 0.642, 0.034},
    {"prbvh", Method::Prbvh, Method::Lbvh, 4, false, 4.213, 0.834, 0.040},
    {"prbvh", Method::Prbvh, Method::Lbvh, 8, false, 4.215, 1.035, -0.004},
    {"prbvh", Method::Prbvh, Method::Lbvh, 8, true, 4.220, 0.973, -0.043},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 2, false, 6.940, 0.614, 0.110},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 4, false, 6.991, 0.851, 0.066},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 8, false, 6.995, 1.000, 0.060},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 8, true, 6.991, 0.929, 0.048},
};

// A scene's base rate (Mrays/s on the report's workload) against the box overlap, fitted the same way:
// 18.50 overlap^-0.351. Rough: the scenes' rates scatter by 0.43 in log around it (reciprocating_saw runs
// 2.7x faster than it says, its rays missing more often than the overlap tells).
constexpr double base_rate_at_overlap_1 = 18.50, base_rate_exponent = -0.351;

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
  const double overlap = std::max(p.features.box_overlap, 1e-3);
  const double base = base_rate_at_overlap_1 * std::pow(overlap, base_rate_exponent);
  for (const Model& m : models) {
    PlanCandidate c;
    c.name = m.name;
    c.build.method = m.method;
    c.build.prbvh.base = m.base;
    c.width = m.width;
    c.compressed = m.compressed;
    c.build_ms = m.build_us_per_triangle * p.features.triangles / 1e3;
    const double rate = base * m.rate_at_overlap_1 * std::pow(overlap, m.rate_exponent);
    c.trace_ms = rays / rate / 1e3;  // Mrays/s = rays per µs
    p.candidates.push_back(c);
  }
  for (std::size_t i = 1; i < p.candidates.size(); ++i)
    if (p.candidates[i].total_ms() < p.candidates[p.chosen].total_ms()) p.chosen = i;
  p.plan_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return p;
}

std::string PlanCandidate::layout() const {
  return (compressed ? "cbvh" : "bvh") + std::to_string(width);
}

std::string Plan::explanation() const {
  char line[256];
  std::string s;
  std::snprintf(line, sizeof line,
                "features: %u triangles, box overlap %.3g, oblong %.3g (measured in %.1f ms)\n"
                "workload: %.3g rays; estimated time to image = build + rays / rate:\n",
                features.triangles, features.box_overlap, features.oblong, plan_ms, rays);
  s += line;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    const PlanCandidate& c = candidates[i];
    std::snprintf(line, sizeof line, "  %-8s %-5s build %9.1f ms + trace %11.1f ms = %11.1f ms%s\n", c.name.c_str(),
                  c.layout().c_str(), c.build_ms, c.trace_ms, c.total_ms(), i == chosen ? "   <- chosen" : "");
    s += line;
  }
  return s;
}

}  // namespace bvhkit
