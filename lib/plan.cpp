// The adaptive pipeline's measurements and model (include/bvhkit/plan.hpp).
#include "bvhkit/plan.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "bvhkit/error.hpp"

namespace bvhkit {
namespace {

// The candidates and their constants, fitted on two full bvh-report runs (tools/bvh-report/results as
// committed at a731874 and 56601bf; 512x384 rays per camera, every builder and layout on the 11 shared
// scenes, 22 scene-runs): per pipeline the median build time per triangle (µs, collapse included) and a
// least-squares fit of log(rate / base) on log(1 + enclosure), where a scene-run's base is the geometric
// mean of its 8-wide trees' rates. The annealing variants are left out: 2.7x the build time of their
// plain forms for a rate within noise of theirs.
struct Model {
  const char* name;
  Method method, base;
  std::uint32_t width;
  bool compressed;
  double build_us_per_triangle, relative_rate_outside, relative_rate_exponent;
};
constexpr Model models[] = {
    {"lbvh", Method::Lbvh, Method::Lbvh, 2, false, 0.063, 0.606, -0.230},
    {"lbvh", Method::Lbvh, Method::Lbvh, 4, false, 0.110, 0.795, -0.144},
    {"lbvh", Method::Lbvh, Method::Lbvh, 8, false, 0.104, 0.950, -0.138},
    {"lbvh", Method::Lbvh, Method::Lbvh, 8, true, 0.113, 0.874, -0.207},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 2, false, 0.093, 0.637, -0.127},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 4, false, 0.128, 0.865, -0.099},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 8, false, 0.139, 0.956, -0.049},
    {"hlbvh", Method::Hlbvh, Method::Lbvh, 8, true, 0.134, 0.890, -0.099},
    {"hploc", Method::Hploc, Method::Lbvh, 2, false, 0.150, 0.632, -0.053},
    {"hploc", Method::Hploc, Method::Lbvh, 4, false, 0.193, 0.829, -0.018},
    {"hploc", Method::Hploc, Method::Lbvh, 8, false, 0.202, 0.951, 0.026},
    {"hploc", Method::Hploc, Method::Lbvh, 8, true, 0.199, 0.905, -0.044},
    {"ploc", Method::Ploc, Method::Lbvh, 2, false, 0.175, 0.627, -0.002},
    {"ploc", Method::Ploc, Method::Lbvh, 4, false, 0.214, 0.847, 0.001},
    {"ploc", Method::Ploc, Method::Lbvh, 8, false, 0.224, 0.968, 0.002},
    {"ploc", Method::Ploc, Method::Lbvh, 8, true, 0.222, 0.886, -0.064},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 2, false, 0.330, 0.652, -0.016},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 4, false, 0.377, 0.877, -0.005},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 8, false, 0.375, 0.999, 0.006},
    {"atrbvh", Method::Atrbvh, Method::Lbvh, 8, true, 0.381, 0.915, -0.048},
    {"sah", Method::Sah, Method::Lbvh, 2, false, 0.696, 0.707, -0.069},
    {"sah", Method::Sah, Method::Lbvh, 4, false, 0.729, 0.908, -0.042},
    {"sah", Method::Sah, Method::Lbvh, 8, false, 0.727, 1.005, 0.001},
    {"sah", Method::Sah, Method::Lbvh, 8, true, 0.725, 0.924, -0.053},
    {"sbvh", Method::Sbvh, Method::Lbvh, 2, false, 4.525, 0.739, 0.055},
    {"sbvh", Method::Sbvh, Method::Lbvh, 4, false, 4.572, 0.966, 0.037},
    {"sbvh", Method::Sbvh, Method::Lbvh, 8, false, 4.577, 1.073, 0.055},
    {"sbvh", Method::Sbvh, Method::Lbvh, 8, true, 4.561, 0.979, 0.006},
    {"prbvh", Method::Prbvh, Method::Lbvh, 2, false, 4.218, 0.700, 0.015},
    {"prbvh", Method::Prbvh, Method::Lbvh, 4, false, 4.259, 0.903, 0.022},
    {"prbvh", Method::Prbvh, Method::Lbvh, 8, false, 4.259, 1.035, 0.022},
    {"prbvh", Method::Prbvh, Method::Lbvh, 8, true, 4.271, 0.935, -0.024},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 2, false, 6.998, 0.737, 0.075},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 4, false, 7.077, 0.938, 0.073},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 8, false, 7.050, 1.073, 0.075},
    {"prbvh_s", Method::Prbvh, Method::Sbvh, 8, true, 7.056, 0.968, 0.023},
};

// A scene's base rate (Mrays/s on the report's workload) against the enclosure, fitted the same way:
// 11.64 (1 + enclosure)^-0.530. Rough: the scenes' rates scatter by 0.31 in log around it
// (reciprocating_saw runs 1.6x faster than it says, metal_rough_spheres 2x slower; between the two runs
// the same trees' rates differ by 10 % in the median, 25 % at the 90th percentile). Features of the mesh
// alone explained less: the triangle boxes' summed area over the scene box's scattered by 0.43.
constexpr double base_rate_outside = 11.64, base_rate_exponent = -0.530;

// The solid angle of the triangle (a, b, c), its corners relative to the viewpoint (Van Oosterom and
// Strackee's formula).
constexpr double pi = 3.14159265358979;
double solid_angle(const double a[3], const double b[3], const double c[3]) {
  auto dot = [](const double* x, const double* y) { return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]; };
  const double bc[3] = {b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]};
  const double la = std::sqrt(dot(a, a)), lb = std::sqrt(dot(b, b)), lc = std::sqrt(dot(c, c));
  const double omega = 2 * std::atan2(std::fabs(dot(a, bc)), la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la);
  return omega < 0 ? omega + 4 * pi : omega;  // atan2 below 0: more than a hemisphere
}

}  // namespace

SceneFeatures measure_features(const Mesh& mesh, const std::vector<std::array<float, 3>>& viewpoints) {
  SceneFeatures f;
  f.triangles = std::uint32_t(mesh.triangle_count());
  // At most 8 viewpoints, evenly chosen: the enclosure is their mean.
  std::vector<std::array<double, 3>> eyes;
  const std::size_t used = std::min<std::size_t>(8, viewpoints.size());
  for (std::size_t p = 0; p < used; ++p) {
    const auto& e = viewpoints[p * viewpoints.size() / used];
    if (!std::isfinite(e[0]) || !std::isfinite(e[1]) || !std::isfinite(e[2]))
      throw Error("plan: a viewpoint is not finite");
    eyes.push_back({e[0], e[1], e[2]});
  }
  if (f.triangles == 0 || eyes.empty()) return f;
  // Every step-th triangle (2^14 to 2^15 of them, or all of a smaller mesh), scaled to all of them: the
  // planner's time counts in the build.
  const std::uint32_t step = std::max<std::uint32_t>(1, f.triangles >> 14);
  double solid = 0, sampled = 0;
  for (std::uint32_t t = 0; t < f.triangles; t += step, ++sampled)
    for (const auto& eye : eyes) {
      double r[3][3];
      for (int i = 0; i < 3; ++i)
        for (int k = 0; k < 3; ++k) r[i][k] = double(mesh.positions[3 * std::size_t(mesh.indices[3 * std::size_t(t) + i]) + k]) - eye[k];
      solid += solid_angle(r[0], r[1], r[2]);
    }
  f.enclosure = solid * (f.triangles / sampled) / (4 * pi * double(eyes.size()));
  return f;
}

Plan plan_pipeline(const Mesh& mesh, double rays, const std::vector<std::array<float, 3>>& viewpoints) {
  if (!(rays > 0) || !std::isfinite(rays)) throw Error("plan: the number of rays must be positive and finite");
  auto t0 = std::chrono::steady_clock::now();
  Plan p;
  p.rays = rays;
  p.features = measure_features(mesh, viewpoints);
  const double enclosed = 1 + p.features.enclosure;
  const double base = base_rate_outside * std::pow(enclosed, base_rate_exponent);
  for (const Model& m : models) {
    PlanCandidate c;
    c.name = m.name;
    c.build.method = m.method;
    c.build.prbvh.base = m.base;
    c.width = m.width;
    c.compressed = m.compressed;
    c.build_ms = m.build_us_per_triangle * p.features.triangles / 1e3;
    const double rate = base * m.relative_rate_outside * std::pow(enclosed, m.relative_rate_exponent);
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
                "features: %u triangles, enclosure %.3g (measured in %.1f ms)\n"
                "workload: %.3g rays; estimated time to image = build + rays / rate:\n",
                features.triangles, features.enclosure, plan_ms, rays);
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
