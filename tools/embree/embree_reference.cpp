#include "embree_reference.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <vector>

#include "bvhkit/error.hpp"

namespace bvhkit::embree {

const char* quality_name(Quality q) {
  switch (q) {
    case Quality::Low: return "low";
    case Quality::Medium: return "medium";
    case Quality::High: return "high";
  }
  return "?";
}

static RTCBuildQuality to_rtc(Quality q) {
  return q == Quality::Low ? RTC_BUILD_QUALITY_LOW : q == Quality::Medium ? RTC_BUILD_QUALITY_MEDIUM : RTC_BUILD_QUALITY_HIGH;
}

Device::Device() : device_(rtcNewDevice(nullptr)) {
  if (!device_) throw Error("embree: rtcNewDevice failed");
  rtcSetDeviceMemoryMonitorFunction(device_, &Device::monitor, this);
}

bool Device::monitor(void* self, ssize_t bytes, bool) {
  Device* d = static_cast<Device*>(self);
  std::lock_guard<std::mutex> lock(d->mutex_);
  d->in_use_ += bytes;
  d->peak_ = std::max(d->peak_, d->in_use_);
  return true;  // never refuse an allocation
}
Device::~Device() { rtcReleaseDevice(device_); }

namespace {

struct Node {
  bool leaf;
};
struct Inner : Node {
  Node* child[2];
  RTCBounds bounds[2];
};
struct Leaf : Node {
  RTCBounds box;
  unsigned count;
  unsigned ids[1];  // `count` entries, allocated in place: must stay the last member
};

struct BuildData {
  const Mesh* mesh;
};

void* create_node(RTCThreadLocalAllocator alloc, unsigned int count, void*) {
  if (count != 2) return nullptr;
  auto* n = static_cast<Inner*>(rtcThreadLocalAlloc(alloc, sizeof(Inner), 16));
  n->leaf = false;
  return n;
}
void set_children(void* node, void** children, unsigned int count, void*) {
  for (unsigned i = 0; i < count; ++i) static_cast<Inner*>(node)->child[i] = static_cast<Node*>(children[i]);
}
void set_bounds(void* node, const RTCBounds** bounds, unsigned int count, void*) {
  for (unsigned i = 0; i < count; ++i) static_cast<Inner*>(node)->bounds[i] = *bounds[i];
}
void* create_leaf(RTCThreadLocalAllocator alloc, const RTCBuildPrimitive* prims, size_t count, void*) {
  auto* l = static_cast<Leaf*>(rtcThreadLocalAlloc(alloc, sizeof(Leaf) + count * sizeof(unsigned), 16));
  l->leaf = true;
  l->count = unsigned(count);
  l->box = {INFINITY, INFINITY, INFINITY, 0, -INFINITY, -INFINITY, -INFINITY, 0};
  for (size_t i = 0; i < count; ++i) {
    l->ids[i] = prims[i].primID;
    l->box.lower_x = std::min(l->box.lower_x, prims[i].lower_x);
    l->box.lower_y = std::min(l->box.lower_y, prims[i].lower_y);
    l->box.lower_z = std::min(l->box.lower_z, prims[i].lower_z);
    l->box.upper_x = std::max(l->box.upper_x, prims[i].upper_x);
    l->box.upper_y = std::max(l->box.upper_y, prims[i].upper_y);
    l->box.upper_z = std::max(l->box.upper_z, prims[i].upper_z);
  }
  return l;
}

// Splits the part of triangle primID inside `bounds` at `pos` on `dim`: clips the triangle polygon to
// the box, then to each side of the plane, and returns the two parts' boxes.
void split_primitive(const RTCBuildPrimitive* prim, unsigned int dim, float pos, RTCBounds* lbounds, RTCBounds* rbounds,
                     void* user) {
  const Mesh& mesh = *static_cast<BuildData*>(user)->mesh;
  float v[3][3];
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 3; ++c) v[k][c] = mesh.positions[3 * std::size_t(mesh.indices[3 * std::size_t(prim->primID) + k]) + c];
  const float lo[3] = {prim->lower_x, prim->lower_y, prim->lower_z};
  const float hi[3] = {prim->upper_x, prim->upper_y, prim->upper_z};
  float l[3] = {INFINITY, INFINITY, INFINITY}, lh[3] = {-INFINITY, -INFINITY, -INFINITY};
  float r[3] = {INFINITY, INFINITY, INFINITY}, rh[3] = {-INFINITY, -INFINITY, -INFINITY};
  auto grow = [](float* a, float* b, const float* p) {
    for (int c = 0; c < 3; ++c) {
      a[c] = std::min(a[c], p[c]);
      b[c] = std::max(b[c], p[c]);
    }
  };
  // Vertices and edge/plane crossings of the triangle: left side gets points <= pos, right >= pos.
  for (int k = 0; k < 3; ++k) {
    const float* a = v[k];
    const float* b = v[(k + 1) % 3];
    if (a[dim] <= pos) grow(l, lh, a);
    if (a[dim] >= pos) grow(r, rh, a);
    if ((a[dim] < pos && b[dim] > pos) || (a[dim] > pos && b[dim] < pos)) {
      float t = (pos - a[dim]) / (b[dim] - a[dim]);
      float p[3];
      for (int c = 0; c < 3; ++c) p[c] = a[c] + t * (b[c] - a[c]);
      p[dim] = pos;
      grow(l, lh, p);
      grow(r, rh, p);
    }
  }
  // Keep the parts inside the primitive's current box (the part being split).
  for (int c = 0; c < 3; ++c) {
    l[c] = std::max(l[c], lo[c]);
    lh[c] = std::min(lh[c], hi[c]);
    r[c] = std::max(r[c], lo[c]);
    rh[c] = std::min(rh[c], hi[c]);
  }
  lh[dim] = std::min(lh[dim], pos);
  r[dim] = std::max(r[dim], pos);
  *lbounds = {l[0], l[1], l[2], 0, lh[0], lh[1], lh[2], 0};
  *rbounds = {r[0], r[1], r[2], 0, rh[0], rh[1], rh[2], 0};
}

void set_box(BvhNode& n, const RTCBounds& b) {
  n.lo[0] = b.lower_x; n.lo[1] = b.lower_y; n.lo[2] = b.lower_z;
  n.hi[0] = b.upper_x; n.hi[1] = b.upper_y; n.hi[2] = b.upper_z;
}

void flatten(const Node* node, const RTCBounds& box, HostBvh& out, std::uint32_t at) {
  set_box(out.nodes[at], box);
  if (node->leaf) {
    auto* l = static_cast<const Leaf*>(node);
    out.nodes[at].left = std::uint32_t(out.refs.size());
    out.nodes[at].right = BVHKIT_LEAF_BIT | l->count;
    out.refs.insert(out.refs.end(), l->ids, l->ids + l->count);
    return;
  }
  auto* n = static_cast<const Inner*>(node);
  std::uint32_t first = std::uint32_t(out.nodes.size());
  out.nodes.resize(first + 2);
  out.nodes[at].left = first;
  out.nodes[at].right = first + 1;
  for (int c = 0; c < 2; ++c) flatten(n->child[c], n->bounds[c], out, first + c);
}

RTCBounds union_of(const RTCBounds& a, const RTCBounds& b) {
  return {std::min(a.lower_x, b.lower_x), std::min(a.lower_y, b.lower_y), std::min(a.lower_z, b.lower_z), 0,
          std::max(a.upper_x, b.upper_x), std::max(a.upper_y, b.upper_y), std::max(a.upper_z, b.upper_z), 0};
}

}  // namespace

HostBvh build_bvh(const Device& device, const Mesh& mesh, Quality quality, std::uint32_t max_leaf_size,
                  const CostModel& cost) {
  const std::size_t n = mesh.triangle_count();
  HostBvh out;
  out.triangle_count = std::uint32_t(n);
  out.params = BuildParams{std::string("embree-") + quality_name(quality), "", max_leaf_size, cost};
  if (n == 0) return out;
  std::size_t capacity = quality == Quality::High ? 2 * n : n;
  std::vector<RTCBuildPrimitive> prims(capacity);
  for (std::size_t t = 0; t < n; ++t) {
    RTCBuildPrimitive& p = prims[t];
    p.lower_x = p.lower_y = p.lower_z = INFINITY;
    p.upper_x = p.upper_y = p.upper_z = -INFINITY;
    for (int k = 0; k < 3; ++k) {
      const float* v = &mesh.positions[3 * std::size_t(mesh.indices[3 * t + k])];
      p.lower_x = std::min(p.lower_x, v[0]); p.upper_x = std::max(p.upper_x, v[0]);
      p.lower_y = std::min(p.lower_y, v[1]); p.upper_y = std::max(p.upper_y, v[1]);
      p.lower_z = std::min(p.lower_z, v[2]); p.upper_z = std::max(p.upper_z, v[2]);
    }
    p.geomID = 0;
    p.primID = unsigned(t);
  }
  BuildData data{&mesh};
  RTCBVH bvh = rtcNewBVH(device.get());
  RTCBuildArguments args = rtcDefaultBuildArguments();
  args.buildQuality = to_rtc(quality);
  args.maxBranchingFactor = 2;
  args.maxDepth = 1024;
  args.minLeafSize = 1;
  args.maxLeafSize = max_leaf_size;
  args.traversalCost = cost.ct;
  args.intersectionCost = cost.ci;
  args.bvh = bvh;
  args.primitives = prims.data();
  args.primitiveCount = n;
  args.primitiveArrayCapacity = capacity;
  args.createNode = create_node;
  args.setNodeChildren = set_children;
  args.setNodeBounds = set_bounds;
  args.createLeaf = create_leaf;
  args.splitPrimitive = split_primitive;
  args.userPtr = &data;
  auto* root = static_cast<Node*>(rtcBuildBVH(&args));
  if (!root) {
    rtcReleaseBVH(bvh);
    throw Error("embree: rtcBuildBVH failed");
  }
  RTCBounds box = root->leaf ? static_cast<Leaf*>(root)->box
                             : union_of(static_cast<Inner*>(root)->bounds[0], static_cast<Inner*>(root)->bounds[1]);
  out.nodes.resize(1);
  flatten(root, box, out, 0);
  rtcReleaseBVH(bvh);
  return out;
}

double commit_ms(Device& device, const Mesh& mesh, Quality quality, RTCSceneFlags flags, std::int64_t* peak_bytes) {
  RTCScene scene = rtcNewScene(device.get());
  rtcSetSceneFlags(scene, flags);
  rtcSetSceneBuildQuality(scene, to_rtc(quality));
  RTCGeometry geom = rtcNewGeometry(device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  // Embree reads 16 bytes at the last vertex: pad the shared vertex buffer by one float.
  std::vector<float> padded(mesh.positions);
  padded.push_back(0);
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, padded.data(), 0, 12, mesh.vertex_count());
  rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, mesh.indices.data(), 0, 12,
                             mesh.triangle_count());
  rtcSetGeometryBuildQuality(geom, to_rtc(quality));
  rtcCommitGeometry(geom);
  rtcAttachGeometry(scene, geom);
  rtcReleaseGeometry(geom);
  device.reset_peak();
  auto t0 = std::chrono::steady_clock::now();
  rtcCommitScene(scene);
  double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (peak_bytes) *peak_bytes = device.peak_bytes();
  rtcReleaseScene(scene);
  return ms;
}

}  // namespace bvhkit::embree
