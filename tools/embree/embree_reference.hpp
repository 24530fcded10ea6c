#pragma once
// Embree 3 as the reference: its builders' trees (rtcBuildBVH) converted to bvhkit's HostBvh so bvhkit's
// own cost function can score them, and rtcCommitScene timings. Used by the tools and the tests.
#include <embree3/rtcore.h>

#include <string>

#include "bvhkit/bvh.hpp"
#include "bvhkit/scene.hpp"

namespace bvhkit::embree {

enum class Quality { Low, Medium, High };
const char* quality_name(Quality q);

/// An Embree device (RAII); throws bvhkit::Error when Embree cannot start.
class Device {
 public:
  Device();
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;
  RTCDevice get() const { return device_; }

 private:
  RTCDevice device_;
};

/// A binary tree from rtcBuildBVH with the given quality, leaf limit and costs. High uses spatial splits
/// whose splitPrimitive clips the triangle itself, so the tree references some triangles more than once.
HostBvh build_bvh(const Device& device, const Mesh& mesh, Quality quality, std::uint32_t max_leaf_size,
                  const CostModel& cost);

/// Milliseconds of rtcCommitScene for a triangle scene of the mesh (geometry set up beforehand, shared
/// buffers), with the given build quality and scene flags.
double commit_ms(const Device& device, const Mesh& mesh, Quality quality, RTCSceneFlags flags = RTC_SCENE_FLAG_NONE);

}  // namespace bvhkit::embree
