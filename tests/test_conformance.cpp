// glTF conformance: every plain file of the conformance set (../shared/conformance/gltf, SOURCES.md there)
// loads with the geometry the glTF 2.0 specification gives: triangle count, world bounds, and the first and
// last triangles' vertices (the triangle order). The expected values come from an independent reader,
// tests/conformance/gltf_expected.py (Python, float64, straight from the specification; rerun it when the
// corpus changes). Files needing an extension bvhkit does not implement are refused by name.
#include <array>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include "common.hpp"

using namespace bvhkit;

namespace {

std::string conformance_dir() {
  const char* env = std::getenv("BVHKIT_CONFORMANCE");
  return env && *env ? env : scene_dir() + "/../conformance/gltf";
}

struct Expected {
  const char* file;
  std::size_t triangles;
  float lo[3], hi[3];
  float first[9], last[9];
};

// gltf_expected.py's output
const Expected expected[] = {
    {"AnimatedMorphCube/AnimatedMorphCube.gltf", 12, {-1.00000044, -1.00000012, -1.0000004}, {1.00000035, 1.00000012, 1.00000021}, {1.00000007, -0.999999836, -0.999999933, 0.999999605, -1.00000012, 1.00000021, -0.999999978, -1.00000012, 0.999999743}, {-0.999999978, -1.00000012, 0.999999743, 0.999999605, -1.00000012, 1.00000021, -1.00000044, 0.999999836, 0.99999956}},
    {"AnimatedTriangle.gltf", 1, {0, 0, 0}, {1, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}},
    {"Box.gltf", 12, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, {-0.5, 0.5, 0.5, 0.5, 0.5, 0.5, -0.5, 0.5, -0.5}, {0.5, -0.5, -0.5, 0.5, -0.5, 0.5, -0.5, -0.5, -0.5}},
    {"BoxAnimated.gltf", 254, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, {-0.346000016, -0.497000009, 0.349000007, 0.346000016, -0.497000009, 0.349000007, 0.347851992, -0.5, 0.35177201}, {-0.332039982, -0.5, 0.332039982, -0.332039982, -0.5, -0.332039982, 0.332039982, -0.5, -0.332039982}},
    {"BoxTextured.gltf", 12, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, {-0.5, 0.5, 0.5, 0.5, 0.5, 0.5, -0.5, 0.5, -0.5}, {0.5, -0.5, -0.5, 0.5, -0.5, 0.5, -0.5, -0.5, -0.5}},
    {"BoxVertexColors.gltf", 12, {0, 0, 0}, {1, 1, 1}, {0, 0, 0, 1, 1, 0, 1, 0, 0}, {0, 0, 1, 0, 0, 0, 1, 0, 0}},
    // Box_Draco.glb: refused, it needs KHR_draco_mesh_compression
    {"Cameras.gltf", 2, {0, 0, -0.707455033}, {1, 0.706758357, 0}, {0, 0, 0, 1, 0, 0, 0, 0.706758357, -0.707455033}, {1, 0, 0, 1, 0.706758357, -0.707455033, 0, 0.706758357, -0.707455033}},
    {"DuplicateMeshes/duplicate_meshes.gltf", 1568, {-1, -1, -1}, {1, 1, 1}, {0.382683009, 0.923879981, 0, 0.653280973, 0.707107008, 0.270597994, 0.707107008, 0.707107008, 0}, {0.353552997, -0.923879981, -0.146447003, 0, -1, 0, 0.270597994, -0.923879981, -0.270597994}},
    {"MeshPrimitiveModes.gltf", 16, {-2.866, -4, 0}, {2.866, -2, 0}, {-2, -3, 0, -1.134, -3.5, 0, -1.134, -2.5, 0}, {2, -4, 0, 2.866, -3.5, 0, 2, -3, 0}},
    {"MultipleScenes.gltf", 2, {0, 0, 0}, {1, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}, {1, 0, 0, 1, 1, 0, 0, 1, 0}},
    {"RiggedSimple.gltf", 188, {-1, -4.57507684, -0.999999813}, {1, 4.57507742, 0.999999833}, {0, -4.57507684, 0.999999833, 0.195090294, -4.57507684, 0.980785023, 0.095474304, -4.06596245e-09, 0.479981579}, {1.74412934e-09, 4.57507742, 0.450079183, -5.10325025e-12, -4.19190766e-09, 0.489384957, 0.087806164, 4.57507742, 0.441430966}},
    {"SimpleMeshes.gltf", 2, {0, 0, 0}, {2, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}, {1, 0, 0, 2, 0, 0, 1, 1, 0}},
    {"SimpleMorph.gltf", 1, {0, 0, 0}, {1, 1.5, 0}, {0, 0, 0, 1, 0, 0, 0.5, 1.5, 0}, {0, 0, 0, 1, 0, 0, 0.5, 1.5, 0}},
    {"SimpleSkin.gltf", 8, {-0.5, 0, 0}, {0.5, 2, 0}, {-0.5, 0, 0, 0.5, 0, 0, 0.5, 0.5, 0}, {-0.5, 1.5, 0, 0.5, 2, 0, -0.5, 2, 0}},
    {"SimpleSparseAccessor.gltf", 12, {0, 0, 0}, {6, 4, 0}, {0, 0, 0, 1, 2, 0, 0, 1, 0}, {5, 0, 0, 6, 0, 0, 6, 1, 0}},
    {"Triangle.gltf", 1, {0, 0, 0}, {1, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}},
    {"TriangleWithoutIndices.gltf", 1, {0, 0, 0}, {1, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 0, 0, 1, 0, 0, 0, 1, 0}},
    {"ZeroLengthBufferView/ZeroLengthBufferView.gltf", 2, {0, 0, 0}, {2.14748365e+09, 1, 0}, {2.14748365e+09, 1, 0, 1, 1, 0, 0, 0, 0}, {1, 1, 0, 1, 0, 0, 0, 0, 0}},
    {"derived/Box_Interleaved.gltf", 12, {-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}, {-0.5, 0.5, 0.5, 0.5, 0.5, 0.5, -0.5, 0.5, -0.5}, {0.5, -0.5, -0.5, 0.5, -0.5, 0.5, -0.5, -0.5, -0.5}},
    {"derived/Box_Quantized.gltf", 48, {-0.5, -0.5, -0.1875}, {10, 0.25, 0.3125}, {-0.5, -0.5, 0.3125, 1, -0.5, 0.3125, -0.5, 0.25, 0.3125}, {10, 0.25, -0.1875, 10, -0.5, -0.1875, 8.5, 0.25, -0.1875}},
    {"derived/SparseNoBufferView.gltf", 4, {0, -1, -0.5}, {5, 2, 1.25}, {0, 0, 1, 0.5, 0, 1.25, 0, 0.5, 0.75}, {4, 0, 0, 5, 2, -0.5, 3, 1, 0}},
    {"derived/TransformOrder.gltf", 8, {-10, 0, 0}, {2, 7, 3.9955127}, {-10, 0, 0, -7, 0, 0, -10, 3, 0}, {-0.0825317547, 3, 3.3125, 0.167468245, 7, 3.52900635, -0.448557159, 3, 3.9955127}},
    {"one_face_123_mirror/one_face_123_mirror.gltf", 1, {-3, -0.109981686, 0}, {-1, -0.00999999978, 0}, {-1, -0.0999713093, 0, -2.00006104, -0.00999999978, 0, -3, -0.109981686, 0}, {-1, -0.0999713093, 0, -2.00006104, -0.00999999978, 0, -3, -0.109981686, 0}},
};

// Float positions from double world transforms: equal to the reference's rounding within a few ulps.
void expect_close(float got, float want, const std::string& what) {
  EXPECT_NEAR(got, want, 1e-6f * std::max(1.0f, std::fabs(want))) << what;
}

std::array<float, 9> triangle(const Mesh& m, std::size_t t) {
  std::array<float, 9> v;
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) v[3 * j + k] = m.positions[3 * std::size_t(m.indices[3 * t + j]) + k];
  return v;
}

}  // namespace

TEST(Conformance, EveryPlainFileLoadsAsTheSpecificationSays) {
  const std::string dir = conformance_dir();
  if (!std::ifstream(dir + "/SOURCES.md")) GTEST_SKIP() << "no conformance set at " << dir << " (set BVHKIT_CONFORMANCE)";
  for (const Expected& e : expected) {
    SCOPED_TRACE(e.file);
    Scene scene = load_scene(dir + "/" + e.file);
    const Mesh& m = scene.mesh;
    ASSERT_EQ(m.triangle_count(), e.triangles);
    ASSERT_NO_THROW(m.check());
    float lo[3], hi[3];
    scenes::bounds(m, lo, hi);
    for (int k = 0; k < 3; ++k) {
      expect_close(lo[k], e.lo[k], "lo " + std::to_string(k));
      expect_close(hi[k], e.hi[k], "hi " + std::to_string(k));
    }
    std::array<float, 9> first = triangle(m, 0), last = triangle(m, e.triangles - 1);
    for (int i = 0; i < 9; ++i) {
      expect_close(first[i], e.first[i], "first triangle, value " + std::to_string(i));
      expect_close(last[i], e.last[i], "last triangle, value " + std::to_string(i));
    }
  }
}

TEST(Conformance, RequiredExtensionsBvhkitLacksAreRefusedByName) {
  const std::string dir = conformance_dir();
  if (!std::ifstream(dir + "/SOURCES.md")) GTEST_SKIP() << "no conformance set at " << dir << " (set BVHKIT_CONFORMANCE)";
  std::string error = test::error_of([&] { load_scene(dir + "/Box_Draco.glb"); });
  EXPECT_NE(error.find("requires the glTF extension KHR_draco_mesh_compression"), std::string::npos) << error;
  const std::string meshopt = R"({"asset": {"version": "2.0"}, "extensionsUsed": ["EXT_meshopt_compression"],
    "extensionsRequired": ["EXT_meshopt_compression"], "scenes": [{"nodes": []}]})";
  error = test::error_of([&] { load_scene_from_memory(meshopt, "meshopt.gltf"); });
  EXPECT_NE(error.find("EXT_meshopt_compression"), std::string::npos) << error;
  // Extensions that change nothing the loader reads may be required.
  const std::string basisu = R"({"asset": {"version": "2.0"}, "extensionsUsed": ["KHR_texture_basisu"],
    "extensionsRequired": ["KHR_texture_basisu"], "scenes": [{"nodes": []}]})";
  EXPECT_EQ(load_scene_from_memory(basisu, "basisu.gltf").mesh.triangle_count(), 0u);
}

// EXT_mesh_gpu_instancing (the corpus has no instanced file): a node with a two-triangle mesh, translated by
// (10, 0, 0) and drawn as three instances (T, R about z by 90 degrees, S), gives each instance's triangles in
// instance order, each as node x T R S.
TEST(Conformance, GpuInstancesInInstanceOrder) {
  // buffer: 4 positions (48 bytes), 6 u16 indices (12), 3 translations (36), 3 rotations (48), 3 scales (36)
  std::vector<float> data = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  std::vector<std::uint16_t> indices = {0, 1, 2, 0, 2, 3};
  const float h = std::sqrt(0.5f);
  std::vector<float> t = {0, 0, 0, 0, 5, 0, 0, 0, 7}, r = {0, 0, 0, 1, 0, 0, h, h, 0, 0, 0, 1}, s = {1, 1, 1, 1, 1, 1, 2, 2, 2};
  std::string bytes(reinterpret_cast<const char*>(data.data()), 48);
  bytes.append(reinterpret_cast<const char*>(indices.data()), 12);
  for (const auto* v : {&t, &r, &s}) bytes.append(reinterpret_cast<const char*>(v->data()), v->size() * 4);
  static const char* table = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string b64;
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    std::uint32_t n = std::uint8_t(bytes[i]) << 16 | (i + 1 < bytes.size() ? std::uint8_t(bytes[i + 1]) << 8 : 0) |
                      (i + 2 < bytes.size() ? std::uint8_t(bytes[i + 2]) : 0);
    for (int k = 0; k < 4; ++k) b64 += i + k - 1 < bytes.size() || k < 2 ? table[(n >> (18 - 6 * k)) & 63] : '=';
  }
  const std::string gltf = R"({"asset": {"version": "2.0"}, "extensionsUsed": ["EXT_mesh_gpu_instancing"],
    "buffers": [{"byteLength": )" + std::to_string(bytes.size()) + R"(, "uri": "data:application/octet-stream;base64,)" + b64 + R"("}],
    "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 12},
                    {"buffer": 0, "byteOffset": 60, "byteLength": 36}, {"buffer": 0, "byteOffset": 96, "byteLength": 48},
                    {"buffer": 0, "byteOffset": 144, "byteLength": 36}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                  {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
                  {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC3"},
                  {"bufferView": 3, "componentType": 5126, "count": 3, "type": "VEC4"},
                  {"bufferView": 4, "componentType": 5126, "count": 3, "type": "VEC3"}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
    "nodes": [{"mesh": 0, "translation": [10, 0, 0], "extensions": {"EXT_mesh_gpu_instancing":
               {"attributes": {"TRANSLATION": 2, "ROTATION": 3, "SCALE": 4}}}}],
    "scenes": [{"nodes": [0]}]})";
  Scene scene = load_scene_from_memory(gltf, "instanced.gltf");
  const Mesh& m = scene.mesh;
  ASSERT_EQ(m.triangle_count(), 6u);
  // instance 0: the quad at x 10; 1: rotated to x in [9, 10], y in [5, 6]; 2: doubled at z 7
  const float want[3][2][3] = {{{10, 0, 0}, {11, 1, 0}}, {{9, 5, 0}, {10, 6, 0}}, {{10, 0, 7}, {12, 2, 7}}};
  for (int i = 0; i < 3; ++i) {
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (std::size_t t = 2 * i; t < 2 * i + 2; ++t)
      for (float v : {0, 1, 2})
        for (int k = 0; k < 3; ++k) {
          float x = m.positions[3 * std::size_t(m.indices[3 * t + std::size_t(v)]) + k];
          lo[k] = std::min(lo[k], x);
          hi[k] = std::max(hi[k], x);
        }
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(lo[k], want[i][0][k], 1e-6) << "instance " << i << " axis " << k;
      EXPECT_NEAR(hi[k], want[i][1][k], 1e-6) << "instance " << i << " axis " << k;
    }
  }
}
