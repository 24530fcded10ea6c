#include "timing.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace bvhkit::cli {

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double median(std::vector<double> values) {
  if (values.empty()) return 0;
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

TimedTrace fastest_trace(Context& ctx, Tracer& tracer, const std::vector<Ray>& rays, Query query, unsigned repeat) {
  Buffer<Ray> d_rays(ctx, rays);
  Buffer<Hit> d_hits(ctx, rays.size());
  double best = INFINITY;
  for (unsigned r = 0; r < std::max(repeat, 1u); ++r) {
    double t0 = now_ms();
    tracer.trace(d_rays, d_hits, query);
    best = std::min(best, now_ms() - t0);
  }
  return {best, d_hits.download()};
}

}  // namespace bvhkit::cli
