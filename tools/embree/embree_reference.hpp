#pragma once
// Embree 3 as the reference: its builders' trees (rtcBuildBVH) converted to bvhkit's HostBvh so bvhkit's
// own cost function can score them, and rtcCommitScene timings. Used by the tools and the tests.
#include <embree3/rtcore.h>

#include <sys/types.h>

#include <cstdint>
#include <mutex>
#include <string>

#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit::embree {

enum class Quality { Low, Medium, High };
const char* quality_name(Quality q);

/// An Embree device (RAII); throws bvhkit::Error when Embree cannot start. It counts the bytes Embree
/// allocates (its memory monitor), so a commit's peak can be measured.
class Device {
 public:
  Device();
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;
  RTCDevice get() const { return device_; }
  /// The most bytes Embree held at once since the last reset, counted from what it held then.
  std::int64_t peak_bytes() const { return peak_ - base_; }
  void reset_peak() { base_ = peak_ = in_use_; }

 private:
  static bool monitor(void* self, ssize_t bytes, bool post);
  RTCDevice device_;
  std::int64_t in_use_ = 0, peak_ = 0, base_ = 0;  // updated by Embree's threads under mutex_
  std::mutex mutex_;
};

/// A binary tree from rtcBuildBVH with the given quality, leaf limit and costs. High uses spatial splits
/// whose splitPrimitive clips the triangle itself, so the tree references some triangles more than once.
HostBvh build_bvh(const Device& device, const Mesh& mesh, Quality quality, std::uint32_t max_leaf_size,
                  const CostModel& cost);

/// Milliseconds of rtcCommitScene for a triangle scene of the mesh (geometry set up beforehand, shared
/// buffers), with the given build quality and scene flags; *peak_bytes, when given, the most bytes Embree
/// allocated at once during the commit (the shared mesh is the caller's and not counted).
double commit_ms(Device& device, const Mesh& mesh, Quality quality, RTCSceneFlags flags = RTC_SCENE_FLAG_NONE,
                 std::int64_t* peak_bytes = nullptr);

}  // namespace bvhkit::embree
