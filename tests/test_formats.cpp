// OBJ and PLY scenes (lib/obj.cpp, lib/ply.cpp): faces in file order, polygons as fans, OBJ's index forms,
// groups, materials and CRLF, PLY's three encodings with extra properties and list types, the default views
// of files without cameras or lights, bad files refused by name, and copies of a shared scene in both
// formats that build the glTF's LBVH bit for bit.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "common.hpp"

using namespace bvhkit;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir() {
  fs::path d = fs::temp_directory_path() / ("bvhkit_formats_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

std::string write(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
  return path.string();
}

std::vector<float> triangle_positions(const Mesh& m) {
  std::vector<float> out;
  for (std::uint32_t i : m.indices)
    for (int k = 0; k < 3; ++k) out.push_back(m.positions[3 * std::size_t(i) + k]);
  return out;
}

// A PLY file of the given encoding: 5 vertices (x y z, plus a normal and a colour to skip), a quad and a
// triangle (an int count and uint indices for "ascii"/little, a uchar count and ushort indices for big),
// then an edge element to skip.
std::string ply(const std::string& format) {
  const float v[5][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5f, 0.5f, 2}};
  std::string h = "ply\nformat " + format + " 1.0\ncomment written by test_formats\nelement vertex 5\n"
                  "property float x\nproperty float nx\nproperty double y\nproperty float z\nproperty uchar red\n";
  const bool big = format == "binary_big_endian";
  h += big ? "element face 2\nproperty list uchar ushort vertex_indices\n" : "element face 2\nproperty list int uint vertex_index\n";
  h += "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";
  if (format == "ascii") {
    std::string d;
    for (auto& p : v) d += std::to_string(p[0]) + " 0.5 " + std::to_string(p[1]) + " " + std::to_string(p[2]) + " 255\n";
    return h + d + "4 0 1 2 3\n3 0 1 4\n0 1\n";
  }
  std::string d;
  auto put = [&](const void* x, std::size_t n) {
    std::string b(static_cast<const char*>(x), n);
    if (big) std::reverse(b.begin(), b.end());
    d += b;
  };
  for (auto& p : v) {
    double y = p[1];
    float nx = 0.5f;
    unsigned char red = 255;
    put(&p[0], 4), put(&nx, 4), put(&y, 8), put(&p[2], 4), put(&red, 1);
  }
  const std::vector<std::vector<std::uint32_t>> faces = {{0, 1, 2, 3}, {0, 1, 4}};
  for (const auto& f : faces) {
    if (big) {
      auto n = static_cast<unsigned char>(f.size());
      put(&n, 1);
      for (std::uint32_t i : f) {
        std::uint16_t s = std::uint16_t(i);
        put(&s, 2);
      }
    } else {
      std::int32_t n = std::int32_t(f.size());
      put(&n, 4);
      for (std::uint32_t i : f) put(&i, 4);
    }
  }
  std::int32_t e[2] = {0, 1};
  put(&e[0], 4), put(&e[1], 4);
  return h + d;
}

}  // namespace

TEST(Formats, ObjIndexFormsGroupsMaterialsAndCrlf) {
  fs::path dir = temp_dir();
  write(dir / "m.mtl", "newmtl red\r\nKd 1 0 0\r\nnewmtl glow\r\nKd 0 0 0\r\nKe 2 3 4\r\n");
  const std::string obj =
      "# a quad, a pentagon and a triangle in two groups and an object\r\n"
      "mtllib m.mtl\r\n"
      "v 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\nv 2 0 0\r\nv 3 0 0\r\nv 3 1 0\r\nv 2.5 2 0\r\nv 2 1 0\r\n"
      "vt 0 0\r\nvt 1 0\r\nvn 0 0 1\r\n"
      "g first\r\nusemtl red\r\nf 1/1/1 2/2/1 3/1/1 4/2/1\r\n"
      "g second\r\nusemtl glow\r\nf 5//1 6//1 7//1 8//1 9//1\r\n"
      "o third\r\nusemtl nope\r\nf -9 -8 -1\r\n";
  Scene s = load_scene(write(dir / "m.obj", obj));
  const Mesh& m = s.mesh;
  ASSERT_EQ(m.triangle_count(), 2u + 3u + 1u);
  // fans from each polygon's first vertex, polygons in file order; the last face's negative indices are
  // relative to the 9 vertices before it: -9 = 1, -8 = 2, -1 = 9
  const std::vector<std::uint32_t> want = {0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7, 4, 7, 8, 0, 1, 8};
  EXPECT_EQ(m.indices, want);
  EXPECT_EQ(m.positions[3 * 7 + 0], 2.5f);
  ASSERT_EQ(s.material_ids.size(), 6u);
  EXPECT_EQ(s.materials[s.material_ids[0]].base_color, (std::array<float, 3>{1, 0, 0}));
  EXPECT_EQ(s.materials[s.material_ids[2]].emission, (std::array<float, 3>{2, 3, 4}));
  EXPECT_EQ(s.materials[s.material_ids[5]].name, "default");  // usemtl of an undefined material
  // no cameras or lights in an OBJ: the documented defaults
  EXPECT_TRUE(s.default_cameras);
  EXPECT_TRUE(s.default_light);
  EXPECT_EQ(s.cameras.size(), 3u);
  EXPECT_EQ(s.lights.size(), 1u);
  fs::remove_all(dir);
}

TEST(Formats, PlyAsciiAndBothBinariesGiveTheSameTriangles) {
  fs::path dir = temp_dir();
  std::vector<float> expect;
  for (const char* format : {"ascii", "binary_little_endian", "binary_big_endian"}) {
    SCOPED_TRACE(format);
    Scene s = load_scene(write(dir / (std::string(format) + ".ply"), ply(format)));
    ASSERT_EQ(s.mesh.triangle_count(), 3u);
    EXPECT_EQ(s.mesh.indices, (std::vector<std::uint32_t>{0, 1, 2, 0, 2, 3, 0, 1, 4}));
    std::vector<float> got = triangle_positions(s.mesh);
    EXPECT_EQ(got[3 * 8 + 2], 2.0f);  // vertex 4's z, after the skipped normal and the double y
    if (expect.empty()) expect = got;
    EXPECT_EQ(got, expect);
  }
  fs::remove_all(dir);
}

TEST(Formats, BadPlyAndObjFilesAreRefusedByName) {
  const std::string good = ply("binary_little_endian");
  auto error = [](const std::string& bytes, const std::string& name = "bad.ply") {
    return test::error_of([&] { load_scene_from_memory(bytes, name); });
  };
  EXPECT_NE(error(good.substr(0, good.size() - 10)).find("ends early"), std::string::npos);
  EXPECT_NE(error("ply\nformat ascii 1.0\nelement vertex 3\n").find("end_header"), std::string::npos);
  EXPECT_NE(error("ply\nelement vertex 0\nend_header\n").find("format"), std::string::npos);
  EXPECT_NE(error("ply\nformat ascii 1.0\nelement vertex 99999999999\nproperty float x\nend_header\n1").find("more than the file holds"),
            std::string::npos);
  EXPECT_NE(error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n").find("x, y and z"),
            std::string::npos);
  std::string out_of_range = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1 0 0 0 1 0\n3 0 1 3\n";
  EXPECT_NE(error(out_of_range).find("names vertex 3"), std::string::npos);
  EXPECT_NE(error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 nan 0\n")
                .find("non-finite"),
            std::string::npos);
  EXPECT_NE(error("not a ply").find("not a PLY file"), std::string::npos);
  EXPECT_NE(error("v 0 0 0\nf 1 2 3\n", "bad.obj").find("bad.obj"), std::string::npos);
}

// An OBJ and a PLY copy of a shared scene, written here from the glTF's triangles (each triangle's own
// vertices, %.9g so floats survive), load the same triangles in the same order and build the glTF's LBVH
// bit for bit.
TEST(Formats, ObjAndPlyCopiesOfASharedSceneBuildTheSameLbvh) {
  const Mesh& mesh = test::shared_mesh("stanford_bunny.glb");
  fs::path dir = temp_dir();
  std::string obj, body;
  char line[128];
  for (std::size_t v = 0; v < mesh.vertex_count(); ++v) {
    std::snprintf(line, sizeof line, "v %.9g %.9g %.9g\n", mesh.positions[3 * v], mesh.positions[3 * v + 1], mesh.positions[3 * v + 2]);
    obj += line;
  }
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    std::snprintf(line, sizeof line, "f %u %u %u\n", mesh.indices[3 * t] + 1, mesh.indices[3 * t + 1] + 1, mesh.indices[3 * t + 2] + 1);
    obj += line;
  }
  std::string ply = "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(mesh.vertex_count()) +
                    "\nproperty float x\nproperty float y\nproperty float z\nelement face " +
                    std::to_string(mesh.triangle_count()) + "\nproperty list uchar int vertex_indices\nend_header\n";
  ply.append(reinterpret_cast<const char*>(mesh.positions.data()), mesh.positions.size() * 4);
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    ply += char(3);
    ply.append(reinterpret_cast<const char*>(&mesh.indices[3 * t]), 12);
  }
  HostBvh reference = test::build_host(mesh);
  for (const std::string& path : {write(dir / "bunny.obj", obj), write(dir / "bunny.ply", ply)}) {
    SCOPED_TRACE(path);
    Scene copy = load_scene(path, LoadOptions{false});
    ASSERT_EQ(triangle_positions(copy.mesh), triangle_positions(mesh));
    HostBvh bvh = test::build_host(copy.mesh);
    ASSERT_EQ(bvh.nodes.size(), reference.nodes.size());
    EXPECT_EQ(std::memcmp(bvh.nodes.data(), reference.nodes.data(), bvh.nodes.size() * sizeof(BvhNode)), 0);
    EXPECT_EQ(bvh.refs, reference.refs);
  }
  fs::remove_all(dir);
}

// The default views frame the bounding sphere: every camera sees the centre straight ahead, from outside.
TEST(Formats, DefaultViewsFrameTheBoundingBox) {
  Scene s = load_scene_from_memory(ply("ascii"), "quad.ply");
  ASSERT_EQ(s.cameras.size(), 3u);
  for (const Camera& c : s.cameras) {
    float to_centre[3] = {0.5f - c.position[0], 0.5f - c.position[1], 1.0f - c.position[2]};
    float len = std::sqrt(to_centre[0] * to_centre[0] + to_centre[1] * to_centre[1] + to_centre[2] * to_centre[2]);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(c.forward[k], to_centre[k] / len, 1e-5) << c.name;
    EXPECT_GT(len, 1.5f) << c.name;  // outside the bounding sphere (radius 1.22)
  }
  EXPECT_GT(s.lights[0].position[1], 1.0f);  // above the box
  LoadOptions none;
  none.default_views = false;
  Scene bare = load_scene_from_memory(ply("ascii"), "quad.ply", "", none);
  EXPECT_TRUE(bare.cameras.empty());
  EXPECT_FALSE(bare.default_cameras);
}
