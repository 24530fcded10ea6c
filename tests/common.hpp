#pragma once
// What every test needs: one Context per process (programs compile once), the shared scenes, loaded
// once per process.
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <string>

#include "bvhkit/bvhkit.hpp"
#include "bvhkit/version.hpp"
#include "embree_reference.hpp"
#include "procedural.hpp"

namespace bvhkit::test {

inline Context& context() {
  static Context ctx;
  return ctx;
}

/// A shared scene's mesh, loaded once (positions and indices only). Missing scenes fail the test with
/// the folder that was searched (set BVHKIT_SCENES to point elsewhere).
inline const Mesh& shared_mesh(const std::string& file) {
  static std::map<std::string, Mesh> cache;
  auto it = cache.find(file);
  if (it == cache.end()) it = cache.emplace(file, load_scene(scene_dir() + "/" + file, LoadOptions{false}).mesh).first;
  return it->second;
}

/// The name of a test instantiated over the shared scenes' indices: the file name without extension.
inline std::string scene_test_name(const ::testing::TestParamInfo<int>& info) {
  std::string n = scenes::shared_scenes[info.param].file;
  n = n.substr(0, n.find('.'));
  for (char& c : n)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return n;
}

/// The message of the bvhkit::Error that f throws, or "" when it throws none.
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

/// One Embree device per process, for the reference builds and traces.
inline embree::Device& embree_device() {
  static embree::Device d;
  return d;
}

/// Builds and returns the host copy, asserting nothing; callers validate.
inline HostBvh build_host(const Mesh& mesh, const BuildOptions& options = {}) {
  return build(context(), mesh, options).to_host();
}

/// Long thin diagonal triangles crossing each other: where spatial splits pay off (SBVH tests).
inline Mesh crossing_slivers(int count) {
  Mesh m;
  for (int i = 0; i < count; ++i) {
    float x = float(i % 20), y = float(i / 20), z = float(i % 7) * 0.1f;
    std::uint32_t b = std::uint32_t(m.vertex_count());
    m.positions.insert(m.positions.end(), {x, y, z, x + 15, y + 12, z + 0.05f, x + 0.1f, y, z + 0.3f});
    m.indices.insert(m.indices.end(), {b, b + 1, b + 2});
  }
  return m;
}

/// The top-down builders' stage-test mesh: `size` random triangles, from 100 on with a tenth as many identical
/// ones (equal costs: the balanced split must win) and a flat grid (flat boxes) mixed in.
inline Mesh sweep_test_mesh(std::uint32_t size) {
  Mesh mesh = size == 1 ? scenes::identical_triangles(1) : scenes::random_triangles(size, 0.03f, 5);
  if (size >= 100) {
    scenes::append(mesh, scenes::identical_triangles(size / 10));
    scenes::append(mesh, scenes::grid(20, 0.5f, 0.5f));
  }
  return mesh;
}

/// A raw tree of n single-reference leaves as the builders leave it: from `root` down, every interior
/// node's box is the union of its children's and its size their sum, and the tree covers all n leaves.
inline void expect_consistent_raw_tree(const std::vector<BvhNode>& nodes, const std::vector<std::uint32_t>& sizes,
                                       std::uint32_t root, std::uint32_t n) {
  ASSERT_LT(root, nodes.size());
  std::function<std::uint32_t(std::uint32_t)> check = [&](std::uint32_t i) -> std::uint32_t {
    const BvhNode& nd = nodes[i];
    if (is_leaf(nd)) return 1;
    std::uint32_t size = check(nd.left) + check(nd.right);
    EXPECT_EQ(sizes[i], size) << "node " << i;
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(nd.lo[k], std::min(nodes[nd.left].lo[k], nodes[nd.right].lo[k])) << "node " << i;
      EXPECT_EQ(nd.hi[k], std::max(nodes[nd.left].hi[k], nodes[nd.right].hi[k])) << "node " << i;
    }
    return size;
  };
  EXPECT_EQ(check(root), n);
}

/// A traversal layout with the tree width it needs: every one the tracer has.
struct Traversal {
  const char* name;
  std::uint32_t width;
  TraceOptions::Layout layout;
  bool packets = false;  // 8-ray packets (TraceOptions::Packets::On), else ray by ray (Off)
};
inline std::vector<Traversal> every_traversal() {
  return {{"pairs", 2, TraceOptions::Layout::Pairs},
          {"nodes", 2, TraceOptions::Layout::Nodes},
          {"wide4", 4, TraceOptions::Layout::Wide},
          {"wide8", 8, TraceOptions::Layout::Wide},
          {"compressed8", 8, TraceOptions::Layout::Compressed},
          {"pairs-packets", 2, TraceOptions::Layout::Pairs, true},
          {"wide8-packets", 8, TraceOptions::Layout::Wide, true}};
}
/// A tracer of the binary BVH in the given traversal, collapsed first (defaults) when it is wide.
inline Tracer make_tracer(Context& ctx, const Bvh2& bvh, const DeviceMesh& mesh, const Traversal& t,
                          TraceOptions options = {}) {
  options.layout = t.layout;
  options.packets = t.packets ? TraceOptions::Packets::On : TraceOptions::Packets::Off;
  if (t.width == 2) return Tracer(ctx, bvh, mesh, options);
  CollapseOptions c;
  c.width = t.width;
  return Tracer(ctx, collapse(ctx, bvh, c), mesh, options);
}

}  // namespace bvhkit::test
