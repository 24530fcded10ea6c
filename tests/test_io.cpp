// .bvh files: round trip, and rejection of truncated, corrupt and mismatched files.
#include <filesystem>
#include <fstream>

#include "common.hpp"

using namespace bvhkit;
namespace fs = std::filesystem;

namespace {
std::string read_all(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}
void write_all(const std::string& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }

std::string load_error(const std::string& path, const Mesh* mesh = nullptr) {
  try {
    load_bvh(path, mesh);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

class BvhFile : public ::testing::Test {
 protected:
  Mesh mesh = scenes::random_triangles(5000, 0.02f);
  HostBvh bvh;
  std::string path;
  void SetUp() override {
    BuildOptions o;
    o.max_leaf_size = 5;
    o.cost = {2, 3};
    bvh = test::build_host(mesh, o);
    path = (fs::temp_directory_path() / ("bvhkit_io_" + std::to_string(::getpid()) + ".bvh")).string();
    save_bvh(path, bvh, mesh);
  }
  void TearDown() override { fs::remove(path); }
};
}  // namespace

TEST_F(BvhFile, RoundTrip) {
  HostBvh back = load_bvh(path, &mesh);
  ASSERT_EQ(back.nodes.size(), bvh.nodes.size());
  EXPECT_EQ(0, std::memcmp(back.nodes.data(), bvh.nodes.data(), bvh.nodes.size() * sizeof(BvhNode)));
  EXPECT_EQ(back.refs, bvh.refs);
  EXPECT_EQ(back.triangle_count, bvh.triangle_count);
  EXPECT_EQ(back.params.method, "lbvh");
  EXPECT_EQ(back.params.max_leaf_size, 5u);
  EXPECT_EQ(back.params.cost.ct, 2.0f);
  EXPECT_EQ(back.params.cost.ci, 3.0f);
  EXPECT_TRUE(validate(back, mesh));
}

TEST_F(BvhFile, KeepsTheMethodsSettings) {
  BuildOptions o;
  o.method = Method::Ploc;
  o.ploc = {24, true, 1024};
  HostBvh ploc = test::build_host(mesh, o);
  EXPECT_EQ(ploc.params.settings, "radius=24 adaptive=yes tail=1024");
  save_bvh(path, ploc, mesh);
  HostBvh back = load_bvh(path, &mesh);
  EXPECT_EQ(back.params.method, "ploc");
  EXPECT_EQ(back.params.settings, ploc.params.settings);
  EXPECT_EQ(back.refs, ploc.refs);
}

TEST_F(BvhFile, WideTreesRoundTripWithTheirLayout) {
  for (std::uint32_t width : {4u, 8u})
    for (bool compressed : {false, true}) {
      if (compressed && width != 8) continue;
      CollapseOptions o;
      o.width = width;
      o.compressed = compressed;
      HostBvh wide = collapse(test::context(), Bvh2::from_host(test::context(), bvh), o).to_host();
      save_bvh(path, wide, mesh);
      HostBvh back = load_bvh(path, &mesh);
      EXPECT_EQ(back.width, width);
      EXPECT_EQ(back.compressed, compressed);
      ASSERT_EQ(back.nodes.size(), wide.nodes.size());
      EXPECT_EQ(0, std::memcmp(back.nodes.data(), wide.nodes.data(), wide.nodes.size() * sizeof(BvhNode)));
      EXPECT_EQ(back.refs, wide.refs);
      EXPECT_TRUE(validate(back, mesh)) << validate(back, mesh).error;
      // written again without the mesh, from the geometry hash the file carried
      save_bvh(path, back);
      EXPECT_TRUE(validate(load_bvh(path, &mesh), mesh));
    }
  HostBvh unknown = bvh;  // built in this process: no hash known
  EXPECT_NE(test::error_of([&] { save_bvh(path, unknown); }).find("does not say which geometry"), std::string::npos);
}

TEST_F(BvhFile, RejectsBadWideNodes) {
  CollapseOptions o;
  HostBvh wide = collapse(test::context(), Bvh2::from_host(test::context(), bvh), o).to_host();
  save_bvh(path, wide, mesh);
  std::string bytes = read_all(path);
  // branching 8 with the binary layout tag, and 3 wide: unknown layouts
  for (std::uint32_t branching : {3u, 16u}) {
    std::string bad = bytes;
    std::memcpy(&bad[16], &branching, 4);
    write_all(path, bad);
    EXPECT_NE(load_error(path).find("unsupported layout"), std::string::npos) << branching;
  }
  // an interior node with 9 children in an 8-wide tree (the checksum recomputed so only that is wrong)
  HostBvh broken = wide;
  for (BvhNode& n : broken.nodes)
    if (!is_leaf(n)) {
      n.right = 9;
      break;
    }
  save_bvh(path, broken, mesh);
  EXPECT_NE(load_error(path).find("points outside"), std::string::npos);
}

TEST_F(BvhFile, RejectsTruncatedFiles) {
  std::string bytes = read_all(path);
  for (std::size_t cut : {std::size_t(0), std::size_t(5), std::size_t(30), bytes.size() / 2, bytes.size() - 1}) {
    write_all(path, bytes.substr(0, cut));
    std::string e = load_error(path);
    EXPECT_FALSE(e.empty()) << "accepted a file cut at " << cut;
    EXPECT_NE(e.find(path), std::string::npos) << e;
  }
}

TEST_F(BvhFile, RejectsCorruptFiles) {
  std::string bytes = read_all(path);
  for (std::size_t at : {std::size_t(2), std::size_t(9), std::size_t(60), bytes.size() / 2, bytes.size() - 3}) {
    std::string bad = bytes;
    bad[at] ^= 0x5A;
    write_all(path, bad);
    EXPECT_FALSE(load_error(path).empty()) << "accepted a flipped byte at " << at;
  }
  write_all(path, bytes + "x");
  EXPECT_NE(load_error(path).find("size"), std::string::npos);
  std::string wrong_version = bytes;
  wrong_version[8] = 7;
  write_all(path, wrong_version);
  EXPECT_NE(load_error(path).find("version"), std::string::npos);
  EXPECT_NE(load_error(path + ".missing").find("cannot open"), std::string::npos);
}

TEST_F(BvhFile, RejectsOtherGeometry) {
  Mesh other = mesh;
  other.positions[4] += 0.5f;
  EXPECT_NE(load_error(path, &other).find("different geometry"), std::string::npos);
  Mesh smaller = scenes::random_triangles(10, 0.1f);
  EXPECT_NE(load_error(path, &smaller).find("triangles"), std::string::npos);
  EXPECT_THROW(save_bvh(path, bvh, smaller), Error);
}

// Files with a valid checksum and every index in range but a broken structure (made by hand or by another
// program) are refused by load_bvh and by Bvh2::from_host, naming the node, before any kernel sees them.
TEST_F(BvhFile, RejectsBrokenStructures) {
  std::vector<std::uint32_t> interior;
  for (std::uint32_t i = 0; i < bvh.nodes.size(); ++i)
    if (!is_leaf(bvh.nodes[i])) interior.push_back(i);
  ASSERT_GE(interior.size(), 3u);
  const std::uint32_t a = interior[1], b = interior[2];
  auto expect_refused = [&](HostBvh broken, const std::string& what) {
    save_bvh(path, broken, mesh);
    std::string e = load_error(path);
    EXPECT_NE(e.find("invalid tree"), std::string::npos) << what << ": " << e;
    EXPECT_NE(e.find("node "), std::string::npos) << what << ": " << e;
    EXPECT_THROW(Bvh2::from_host(test::context(), broken), Error) << what;
  };
  HostBvh self = bvh;  // a node that is its own child
  self.nodes[a].left = a;
  expect_refused(self, "self loop");
  HostBvh cycle = bvh;  // a cycle back to the root
  cycle.nodes[a].right = 0;
  expect_refused(cycle, "cycle to the root");
  HostBvh shared = bvh;  // a child shared by two parents
  shared.nodes[b].left = shared.nodes[a].left;
  expect_refused(shared, "shared child");
  HostBvh outside = bvh;  // a child box reaching outside its parent's
  outside.nodes[outside.nodes[a].left].hi[0] = outside.nodes[a].hi[0] + 1.0f;
  expect_refused(outside, "child outside its parent");
  HostBvh overlap = bvh;  // two leaves sharing reference slots
  std::vector<std::uint32_t> leaves;
  for (std::uint32_t i = 0; i < overlap.nodes.size(); ++i)
    if (is_leaf(overlap.nodes[i])) leaves.push_back(i);
  overlap.nodes[leaves[1]].left = overlap.nodes[leaves[0]].left;
  expect_refused(overlap, "overlapping leaves");
  EXPECT_TRUE(validate_structure(bvh)) << validate_structure(bvh).error;
}

// A failed write keeps the earlier file and leaves no temporary file behind.
TEST_F(BvhFile, FailedWritesKeepTheEarlierFile) {
  const std::string before = read_all(path);
  const fs::path missing_dir = fs::temp_directory_path() / "bvhkit_no_such_dir" / "x.bvh";
  EXPECT_THROW(save_bvh(missing_dir.string(), bvh, mesh), Error);
  std::string e;
  try {
    replace_file_with(path, [](const std::string& temporary) {
      std::ofstream(temporary) << "partial";
      throw Error("simulated failure");
    });
  } catch (const Error& err) {
    e = err.what();
  }
  EXPECT_EQ(e, "simulated failure");
  EXPECT_EQ(read_all(path), before);
  for (const auto& f : fs::directory_iterator(fs::path(path).parent_path()))
    EXPECT_EQ(f.path().string().find(path + ".tmp"), std::string::npos) << f.path();
  replace_file(path, "new");
  EXPECT_EQ(read_all(path), "new");
}

TEST_F(BvhFile, CompressedLeavesHoldAtMost255References) {
  CollapseOptions o;
  o.compressed = true;
  HostBvh wide = collapse(test::context(), Bvh2::from_host(test::context(), bvh), o).to_host();
  EXPECT_TRUE(validate_structure(wide)) << validate_structure(wide).error;
  for (BvhNode& n : wide.nodes)
    if (is_leaf(n)) {
      n.right = BVHKIT_LEAF_BIT | 256u;
      break;
    }
  std::string e = validate_structure(wide).error;
  EXPECT_NE(e.find("the compressed layout holds at most 255"), std::string::npos) << e;
  EXPECT_THROW(WideBvh::from_host(test::context(), wide), Error);
}

// Option values: the whole text or a clear error, never a truncated or wrapped number.
TEST(Parse, StrictNumbers) {
  EXPECT_EQ(parse_uint32("0"), 0u);
  EXPECT_EQ(parse_uint32("4294967295"), 4294967295u);
  for (const char* bad : {"", "-1", "+1", " 1", "1 ", "12x", "0x10", "1.5"})
    EXPECT_NE(test::error_of([&] { parse_uint32(bad); }).find("not a non-negative integer"), std::string::npos) << bad;
  EXPECT_NE(test::error_of([&] { parse_uint32("4294967296"); }).find("out of range"), std::string::npos);
  EXPECT_NE(test::error_of([&] { parse_uint32("99999999999999999999999"); }).find("out of range"), std::string::npos);
  EXPECT_EQ(parse_float("1e-3"), 1e-3f);
  EXPECT_EQ(parse_float("-2.5"), -2.5f);
  for (const char* bad : {"", " 1", "1 ", "1e-3x", "x"})
    EXPECT_NE(test::error_of([&] { parse_float(bad); }).find("not a number"), std::string::npos) << bad;
  EXPECT_NE(test::error_of([&] { parse_float("1e60"); }).find("out of range"), std::string::npos);
}
