#pragma once
// Timing shared by the tools: a clock, medians, and the fastest of repeated traces on the device.
#include <vector>

#include "bvhkit/bvhkit.hpp"

namespace bvhkit::cli {

/// A steady clock in milliseconds.
double now_ms();
/// The median (the upper one of an even count); 0 for no values.
double median(std::vector<double> values);

/// Traces `rays` `repeat` times on the device (uploaded once) and keeps the fastest run (the machines
/// are noisy). Code generation at the first launch is the caller's to do beforehand.
struct TimedTrace {
  double ms = 0;
  std::vector<Hit> hits;
};
TimedTrace fastest_trace(Context& ctx, Tracer& tracer, const std::vector<Ray>& rays, Query query, unsigned repeat);

}  // namespace bvhkit::cli
