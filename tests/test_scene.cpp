// The glTF loader on hand-made files covering every supported case, and bad files.
#include <cstring>
#include <filesystem>
#include <fstream>

#include "common.hpp"

using namespace bvhkit;
namespace fs = std::filesystem;

namespace {

// Writes small glTF files: one binary buffer, JSON assembled from parts.
struct Gltf {
  std::string bin;
  std::vector<std::string> views, accessors, meshes, nodes, materials, cameras, lights;
  std::string scene_nodes = "[0]";
  std::string extra_root;  // extra top-level JSON members

  int add_view(const void* data, std::size_t bytes) {
    while (bin.size() % 4) bin.push_back('\0');
    views.push_back("{\"buffer\":0,\"byteOffset\":" + std::to_string(bin.size()) + ",\"byteLength\":" + std::to_string(bytes) + "}");
    bin.append(static_cast<const char*>(data), bytes);
    return int(views.size()) - 1;
  }
  int positions(const std::vector<float>& p) {
    int v = add_view(p.data(), p.size() * 4);
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (std::size_t i = 0; i < p.size(); ++i) {
      lo[i % 3] = std::min(lo[i % 3], p[i]);
      hi[i % 3] = std::max(hi[i % 3], p[i]);
    }
    accessors.push_back("{\"bufferView\":" + std::to_string(v) + ",\"componentType\":5126,\"count\":" +
                        std::to_string(p.size() / 3) + ",\"type\":\"VEC3\"}");
    return int(accessors.size()) - 1;
  }
  template <class T>
  int indices(const std::vector<T>& idx) {
    int v = add_view(idx.data(), idx.size() * sizeof(T));
    int type = sizeof(T) == 1 ? 5121 : sizeof(T) == 2 ? 5123 : 5125;
    accessors.push_back("{\"bufferView\":" + std::to_string(v) + ",\"componentType\":" + std::to_string(type) +
                        ",\"count\":" + std::to_string(idx.size()) + ",\"type\":\"SCALAR\"}");
    return int(accessors.size()) - 1;
  }
  static std::string join(const std::vector<std::string>& v) {
    std::string s = "[";
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
    return s + "]";
  }
  std::string json(const std::string& buffer_uri) const {
    std::string j = "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":" + scene_nodes + "}]";
    j += ",\"nodes\":" + join(nodes) + ",\"meshes\":" + join(meshes);
    if (!accessors.empty()) j += ",\"accessors\":" + join(accessors) + ",\"bufferViews\":" + join(views);
    if (!materials.empty()) j += ",\"materials\":" + join(materials);
    if (!cameras.empty()) j += ",\"cameras\":" + join(cameras);
    if (!lights.empty())
      j += ",\"extensionsUsed\":[\"KHR_lights_punctual\"],\"extensions\":{\"KHR_lights_punctual\":{\"lights\":" + join(lights) + "}}";
    j += ",\"buffers\":[{\"byteLength\":" + std::to_string(bin.size()) + (buffer_uri.empty() ? "" : ",\"uri\":\"" + buffer_uri + "\"") + "}]";
    return j + extra_root + "}";
  }
  static std::string base64(const std::string& in) {
    static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    for (std::size_t i = 0; i < in.size(); i += 3) {
      std::uint32_t v = std::uint8_t(in[i]) << 16;
      if (i + 1 < in.size()) v |= std::uint8_t(in[i + 1]) << 8;
      if (i + 2 < in.size()) v |= std::uint8_t(in[i + 2]);
      out += t[(v >> 18) & 63];
      out += t[(v >> 12) & 63];
      out += i + 1 < in.size() ? t[(v >> 6) & 63] : '=';
      out += i + 2 < in.size() ? t[v & 63] : '=';
    }
    return out;
  }
  std::string write_embedded(const fs::path& dir, const std::string& name) const {
    std::string path = (dir / name).string();
    std::ofstream(path) << json("data:application/octet-stream;base64," + base64(bin));
    return path;
  }
  std::string write_external(const fs::path& dir, const std::string& name) const {
    std::ofstream(dir / (name + ".bin"), std::ios::binary) << bin;
    std::string path = (dir / (name + ".gltf")).string();
    std::ofstream(path) << json(name + ".bin");
    return path;
  }
  std::string write_glb(const fs::path& dir, const std::string& name) const {
    std::string j = json("");
    while (j.size() % 4) j += ' ';
    std::string b = bin;
    while (b.size() % 4) b.push_back('\0');
    std::string out;
    auto u32 = [&](std::uint32_t v) { out.append(reinterpret_cast<const char*>(&v), 4); };
    u32(0x46546C67);
    u32(2);
    u32(std::uint32_t(12 + 8 + j.size() + 8 + b.size()));
    u32(std::uint32_t(j.size()));
    u32(0x4E4F534A);
    out += j;
    u32(std::uint32_t(b.size()));
    u32(0x004E4942);
    out += b;
    std::string path = (dir / (name + ".glb")).string();
    std::ofstream(path, std::ios::binary) << out;
    return path;
  }
};

class Loader : public ::testing::Test {
 protected:
  fs::path dir;
  void SetUp() override {
    dir = fs::temp_directory_path() / ("bvhkit_gltf_" + std::to_string(::getpid()) + "_" +
                                       ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir);
  }
  void TearDown() override { fs::remove_all(dir); }
};

// A unit quad as two triangles, 4 vertices.
const std::vector<float> quad = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};

std::string expect_error(const std::string& path) {
  try {
    load_scene(path);
  } catch (const Error& e) {
    std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << "error does not name the file: " << what;
    return what;
  }
  ADD_FAILURE() << "no error for " << path;
  return "";
}

}  // namespace

TEST_F(Loader, EveryContainerAndIndexTypeGivesTheSameTriangles) {
  Gltf g;
  int pos = g.positions(quad);
  int i8 = g.indices(std::vector<std::uint8_t>{0, 1, 2, 0, 2, 3});
  int i16 = g.indices(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 3});
  int i32 = g.indices(std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3});
  auto prim = [&](int idx) { return "{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "},\"indices\":" + std::to_string(idx) + "}"; };
  g.meshes.push_back("{\"primitives\":[" + prim(i8) + "," + prim(i16) + "," + prim(i32) + "]}");
  g.nodes.push_back("{\"mesh\":0}");
  for (const std::string& path : {g.write_embedded(dir, "a.gltf"), g.write_external(dir, "b"), g.write_glb(dir, "c")}) {
    Scene s = load_scene(path);
    ASSERT_EQ(s.mesh.triangle_count(), 6u) << path;
    for (int p = 0; p < 3; ++p) {
      const std::uint32_t* t = &s.mesh.indices[6 * p];
      EXPECT_EQ(std::vector<float>(s.mesh.positions.begin() + 3 * t[0], s.mesh.positions.begin() + 3 * t[0] + 3),
                (std::vector<float>{0, 0, 0}));
      EXPECT_EQ(std::vector<float>(s.mesh.positions.begin() + 3 * t[4], s.mesh.positions.begin() + 3 * t[4] + 3),
                (std::vector<float>{1, 1, 0}));
    }
    EXPECT_NO_THROW(s.mesh.check());
  }
}

TEST_F(Loader, NonIndexedStripsAndFans) {
  Gltf g;
  std::vector<float> strip = {0, 0, 0, 0, 1, 0, 1, 0, 0, 1, 1, 0, 2, 0, 0};  // 5 vertices: 3 strip triangles
  int pos = g.positions(strip);
  int tri_pos = g.positions({0, 0, 5, 1, 0, 5, 0, 1, 5, 0, 0, 6, 1, 0, 6, 0, 1, 6});  // 2 triangles, no indices
  g.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "},\"mode\":5},"
                     "{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "},\"mode\":6},"
                     "{\"attributes\":{\"POSITION\":" + std::to_string(tri_pos) + "}},"
                     "{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "},\"mode\":1}]}");
  g.nodes.push_back("{\"mesh\":0}");
  Scene s = load_scene(g.write_glb(dir, "strips"));
  ASSERT_EQ(s.mesh.triangle_count(), 3u + 3u + 2u);  // the line primitive holds no triangles
  auto tri = [&](std::size_t t) {
    return std::vector<std::uint32_t>(s.mesh.indices.begin() + 3 * t, s.mesh.indices.begin() + 3 * t + 3);
  };
  // Strip (glTF spec): triangle i = (v_i, v_{i+1+i%2}, v_{i+2-i%2}), which keeps the winding.
  EXPECT_EQ(tri(0), (std::vector<std::uint32_t>{0, 1, 2}));
  EXPECT_EQ(tri(1), (std::vector<std::uint32_t>{1, 3, 2}));
  EXPECT_EQ(tri(2), (std::vector<std::uint32_t>{2, 3, 4}));
  // Fan around vertex 0 (second primitive's vertices start at 5): (1,2,0), (2,3,0), (3,4,0).
  EXPECT_EQ(tri(3), (std::vector<std::uint32_t>{6, 7, 5}));
  EXPECT_EQ(tri(5), (std::vector<std::uint32_t>{8, 9, 5}));
  EXPECT_EQ(tri(6), (std::vector<std::uint32_t>{10, 11, 12}));
}

TEST_F(Loader, NodeTransformsAndFlatteningOrder) {
  Gltf g;
  int pos = g.positions({0, 0, 0, 1, 0, 0, 0, 1, 0});
  g.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "}}]}");
  // Root 0 (translation 10 in x) with child 2 (scale 2); root 1 (matrix: translate z by 5), instancing mesh 0.
  g.nodes.push_back("{\"mesh\":0,\"translation\":[10,0,0],\"children\":[2]}");
  g.nodes.push_back("{\"mesh\":0,\"matrix\":[1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,5,1]}");
  g.nodes.push_back("{\"mesh\":0,\"scale\":[2,2,2],\"rotation\":[0,0,0.7071068,0.7071068]}");
  g.scene_nodes = "[0,1]";
  Scene s = load_scene(g.write_glb(dir, "nodes"));
  ASSERT_EQ(s.mesh.triangle_count(), 3u);
  auto vertex = [&](std::size_t t, int k) {
    const float* p = &s.mesh.positions[3 * s.mesh.indices[3 * t + k]];
    return std::vector<float>{p[0], p[1], p[2]};
  };
  // Order: root 0, then its child 2, then root 1 (depth first, mesh before children).
  EXPECT_EQ(vertex(0, 1), (std::vector<float>{11, 0, 0}));
  auto v = vertex(1, 1);  // (1,0,0) rotated 90° about z, scaled 2, then +10 in x: (10, 2, 0)
  EXPECT_NEAR(v[0], 10, 1e-5);
  EXPECT_NEAR(v[1], 2, 1e-5);
  EXPECT_NEAR(v[2], 0, 1e-5);
  EXPECT_EQ(vertex(2, 2), (std::vector<float>{0, 1, 5}));
}

TEST_F(Loader, MaterialsCamerasLights) {
  Gltf g;
  int pos = g.positions({0, 0, 0, 1, 0, 0, 0, 1, 0});
  g.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "},\"material\":1},"
                     "{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "}}]}");
  g.materials.push_back("{\"name\":\"red\",\"pbrMetallicRoughness\":{\"baseColorFactor\":[1,0,0,1]}}");
  g.materials.push_back("{\"name\":\"lamp\",\"emissiveFactor\":[1,0.5,0.25],"
                        "\"extensions\":{\"KHR_materials_emissive_strength\":{\"emissiveStrength\":4}}}");
  g.cameras.push_back("{\"type\":\"perspective\",\"perspective\":{\"yfov\":0.5,\"aspectRatio\":1.5,\"znear\":0.1}}");
  g.lights.push_back("{\"type\":\"point\",\"color\":[1,1,0.5],\"intensity\":20}");
  g.nodes.push_back("{\"mesh\":0,\"children\":[1,2]}");
  g.nodes.push_back("{\"camera\":0,\"translation\":[1,2,3]}");
  g.nodes.push_back("{\"translation\":[0,5,0],\"extensions\":{\"KHR_lights_punctual\":{\"light\":0}}}");
  Scene s = load_scene(g.write_embedded(dir, "m.gltf"));
  ASSERT_EQ(s.material_ids.size(), 2u);
  EXPECT_EQ(s.material_ids[0], 1u);
  ASSERT_EQ(s.materials.size(), 3u);  // two declared + the default for the primitive without one
  EXPECT_EQ(s.material_ids[1], 2u);
  EXPECT_EQ(s.materials[0].base_color, (std::array<float, 3>{1, 0, 0}));
  EXPECT_EQ(s.materials[1].emission, (std::array<float, 3>{4, 2, 1}));
  ASSERT_EQ(s.cameras.size(), 1u);
  EXPECT_EQ(s.cameras[0].position, (std::array<float, 3>{1, 2, 3}));
  EXPECT_FLOAT_EQ(s.cameras[0].yfov, 0.5f);
  EXPECT_FLOAT_EQ(s.cameras[0].aspect, 1.5f);
  ASSERT_EQ(s.lights.size(), 1u);
  EXPECT_EQ(s.lights[0].position, (std::array<float, 3>{0, 5, 0}));
  EXPECT_FLOAT_EQ(s.lights[0].intensity, 20);
  EXPECT_EQ(s.skipped.materials, 0u);
  // Without materials, the loader skips them, and counts them.
  Scene bare = load_scene(g.write_embedded(dir, "m2.gltf"), LoadOptions{false});
  EXPECT_TRUE(bare.material_ids.empty());
  EXPECT_EQ(bare.mesh.triangle_count(), 2u);
  EXPECT_EQ(bare.skipped.materials, 2u);
}

TEST_F(Loader, AttributesTheJobDoesNotUseAreSkippedAndCounted) {
  Gltf g;
  int pos = g.positions(quad);
  int normals = g.positions({0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1});  // 4 VEC3 floats: 48 bytes
  int idx = g.indices(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 3});
  const std::string p = std::to_string(pos), n = std::to_string(normals);
  g.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + p + ",\"NORMAL\":" + n + ",\"COLOR_0\":" + n +
                     "},\"indices\":" + std::to_string(idx) + ",\"targets\":[{\"POSITION\":" + n + "}]}]}");
  g.nodes.push_back("{\"mesh\":0,\"children\":[1]}");
  g.nodes.push_back("{\"mesh\":0,\"translation\":[0,0,2]}");  // the mesh drawn twice
  g.extra_root = ",\"images\":[{\"uri\":\"missing.png\"}]";
  Scene s = load_scene(g.write_glb(dir, "attributes"));
  EXPECT_EQ(s.mesh.triangle_count(), 4u);
  EXPECT_EQ(s.skipped.attributes, 2u * 3u);  // NORMAL, COLOR_0 and a morph target, per instance
  EXPECT_EQ(s.skipped.attribute_bytes, 2u * 3u * 48u);
  EXPECT_EQ(s.skipped.images, 1u);
  Gltf plain;
  plain.positions({0, 0, 0, 1, 0, 0, 0, 1, 0});
  plain.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}");
  plain.nodes.push_back("{\"mesh\":0}");
  Scene bare = load_scene(plain.write_glb(dir, "plain"));
  EXPECT_EQ(bare.skipped.attributes, 0u);
  EXPECT_EQ(bare.skipped.attribute_bytes, 0u);
  EXPECT_EQ(bare.skipped.images, 0u);
}

TEST_F(Loader, BadFilesNameTheProblem) {
  EXPECT_NE(expect_error((dir / "missing.glb").string()).find("cannot open"), std::string::npos);
  std::ofstream(dir / "bad.gltf") << "{\"asset\": {\"version\": \"2.0\"}, \"nodes\": [";
  expect_error((dir / "bad.gltf").string());
  std::ofstream(dir / "bad.glb", std::ios::binary) << "glTF\x02\0\0\0garbage";
  expect_error((dir / "bad.glb").string());

  Gltf g;
  int pos = g.positions(quad);
  int idx = g.indices(std::vector<std::uint16_t>{0, 1, 2, 0, 2, 9});
  g.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(pos) + "},\"indices\":" + std::to_string(idx) + "}]}");
  g.nodes.push_back("{\"mesh\":0}");
  EXPECT_NE(expect_error(g.write_glb(dir, "oob")).find("out of range"), std::string::npos);

  Gltf n;
  int npos = n.positions({0, 0, 0, 1, NAN, 0, 0, 1, 0});
  n.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(npos) + "}}]}");
  n.nodes.push_back("{\"mesh\":0}");
  EXPECT_NE(expect_error(n.write_glb(dir, "nan")).find("non-finite"), std::string::npos);

  Gltf m;
  int mpos = m.positions(quad);
  m.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(mpos) + "},\"mode\":9}]}");
  m.nodes.push_back("{\"mesh\":0}");
  EXPECT_NE(expect_error(m.write_glb(dir, "mode")).find("mode"), std::string::npos);

  Gltf c;
  int cpos = c.positions({0, 0, 0, 1, 0, 0, 0, 1, 0});
  c.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":" + std::to_string(cpos) + "}}]}");
  c.nodes.push_back("{\"mesh\":0,\"children\":[1]}");
  c.nodes.push_back("{\"children\":[0]}");
  EXPECT_NE(expect_error(c.write_glb(dir, "cycle")).find("cycle"), std::string::npos);

  // Accessor counts far beyond the file's bytes (the fuzzer's find: an allocation of 2^50 bytes before any
  // check), one whose byte span wraps around 64 bits, and one without a buffer view: each a named error
  // before anything is allocated for it.
  for (const std::string& bad : {std::string("\"bufferView\":0,\"count\":61111111111111"),
                                 std::string("\"bufferView\":0,\"count\":1537228672809129302"),
                                 std::string("\"count\":61111111111111,\"sparse\":{\"count\":1,\"indices\":"
                                             "{\"bufferView\":1,\"componentType\":5125},\"values\":{\"bufferView\":0}}")}) {
    Gltf h;
    h.positions({0, 0, 0, 1, 0, 0, 0, 1, 0});
    std::uint32_t zero = 0;
    h.add_view(&zero, 4);
    h.accessors[0] = "{" + bad + ",\"componentType\":5126,\"type\":\"VEC3\"}";
    h.meshes.push_back("{\"primitives\":[{\"attributes\":{\"POSITION\":0}}]}");
    h.nodes.push_back("{\"mesh\":0}");
    std::string e = expect_error(h.write_glb(dir, "huge_count"));
    EXPECT_TRUE(e.find("reaches past the end") != std::string::npos || e.find("no buffer view (at most") != std::string::npos) << e;
  }

  // A truncated binary chunk: the accessor reaches past the buffer.
  std::string good = g.write_glb(dir, "trunc");
  std::string bytes;
  {
    std::ifstream in(good, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  std::ofstream(good, std::ios::binary) << bytes.substr(0, bytes.size() - 12);
  expect_error(good);
}

TEST(SharedScenes, TriangleCountsAndCameras) {
  for (int i = 0; i < scenes::shared_scene_count; ++i) {
    const auto& s = scenes::shared_scenes[i];
    EXPECT_EQ(test::shared_mesh(s.file).triangle_count(), s.triangles) << s.file;
    EXPECT_NO_THROW(test::shared_mesh(s.file).check()) << s.file;
  }
  Scene sponza = load_scene(scene_dir() + "/crytek_sponza.glb");
  EXPECT_EQ(sponza.cameras.size(), 3u);
  EXPECT_EQ(sponza.lights.size(), 1u);
  EXPECT_EQ(sponza.material_ids.size(), sponza.mesh.triangle_count());
  bool emissive = false;
  for (auto& m : sponza.materials) emissive |= m.emission[0] > 0;
  EXPECT_TRUE(emissive);
}
