// The command-line tools as a user runs them: help, version, exit codes, JSON keys, files.
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "common.hpp"

namespace {

struct Result {
  int code;
  std::string out;
};

Result run(const std::string& args) {
  std::string cmd = args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  Result r{-1, ""};
  if (!p) return r;
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, p)) r.out.append(buf, n);
  int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

const std::string bin = BVHKIT_BIN_DIR;
const std::string scene = bvhkit::scene_dir() + "/stanford_bunny.glb";

void expect_keys(const std::string& json, std::initializer_list<const char*> keys) {
  for (const char* k : keys) EXPECT_NE(json.find(std::string("\"") + k + "\":"), std::string::npos) << "no key " << k << " in " << json;
}

/// Every ray type's "mismatches" and "ours_wrong" in bvh-trace's JSON are 0, and there are `types` of them.
void expect_no_mismatches(const std::string& json, std::size_t types = 3) {
  for (const char* key : {"\"mismatches\":", "\"ours_wrong\":"}) {
    std::size_t seen = 0;
    for (std::size_t at = json.find(key); at != std::string::npos; at = json.find(key, at + 1), ++seen)
      EXPECT_EQ(json.substr(at + std::strlen(key), 2).substr(0, 1), "0") << key << " at " << at << " in " << json;
    EXPECT_EQ(seen, types) << key << " in " << json;
  }
}

}  // namespace

TEST(Tools, HelpVersionAndUsageErrors) {
  for (const char* tool : {"bvh-build", "bvh-trace"}) {
    Result help = run(bin + "/" + tool + " --help");
    EXPECT_EQ(help.code, 0) << tool;
    EXPECT_NE(help.out.find("usage: "), std::string::npos) << help.out;
    Result version = run(bin + "/" + tool + " --version");
    EXPECT_EQ(version.code, 0);
    EXPECT_NE(version.out.find(std::string("bvhkit ") + bvhkit::version_string), std::string::npos) << version.out;
    EXPECT_EQ(run(bin + "/" + tool).code, 2) << tool << " without a scene";
    EXPECT_EQ(run(bin + "/" + tool + " " + scene + " --no-such-option").code, 2);
    Result missing = run(bin + "/" + tool + " /nonexistent/scene.glb");
    EXPECT_EQ(missing.code, 1);
    EXPECT_NE(missing.out.find("/nonexistent/scene.glb: cannot open"), std::string::npos) << missing.out;
  }
  EXPECT_EQ(run(bin + "/bvh-build " + scene + " --leaf-size 0").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build " + scene + " --leaf-size x").code, 2);
  Result wide = run(bin + "/bvh-build " + scene + " --leaf-size 4294967304");  // 2^32 + 8: not truncated to 8
  EXPECT_EQ(wide.code, 2) << wide.out;
  EXPECT_NE(wide.out.find("out of range"), std::string::npos) << wide.out;
  EXPECT_EQ(run(bin + "/bvh-build " + scene + " -m nope").code, 2);  // an unknown method is a usage error
  EXPECT_EQ(run(bin + "/bvh-trace " + scene + " -m nope").code, 2);
  EXPECT_EQ(run(bin + "/bvh-collapse --help").code, 0);
  EXPECT_EQ(run(bin + "/bvh-collapse").code, 2);
  EXPECT_EQ(run(bin + "/bvh-collapse x.bvh -b 3").code, 2);
  EXPECT_EQ(run(bin + "/bvh-collapse x.bvh -b 4 --layout compressed").code, 2);
  EXPECT_EQ(run(bin + "/bvh-trace " + scene + " -b 5").code, 2);
  EXPECT_EQ(run(bin + "/bvh-trace " + scene + " --layout diagonal").code, 2);
  Result missing = run(bin + "/bvh-collapse /nonexistent/in.bvh -b 8");
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.out.find("/nonexistent/in.bvh: cannot open"), std::string::npos) << missing.out;
}

// --opt=value as well as --opt value, --version with the source commit, and the version and commit at the
// head of every JSON output.
TEST(Tools, CliConventions) {
  for (const char* tool : {"bvh-build", "bvh-collapse", "bvh-trace", "bvh-report"}) {
    Result v = run(bin + "/" + tool + " --version");
    EXPECT_EQ(v.code, 0) << tool;
    EXPECT_NE(v.out.find(std::string("(bvhkit ") + bvhkit::version_string + ", commit "), std::string::npos) << v.out;
  }
  Result eq = run(bin + "/bvh-build grid:2 --leaf-size=4 --json");
  ASSERT_EQ(eq.code, 0) << eq.out;
  EXPECT_EQ(eq.out.rfind("{\"bvhkit_version\":\"" + std::string(bvhkit::version_string) + "\",\"source_commit\":\"", 0), 0u) << eq.out;
  EXPECT_NE(eq.out.find("\"max_leaf_size\":4"), std::string::npos) << eq.out;
  EXPECT_EQ(run(bin + "/bvh-build grid:2 --json=yes").code, 2);         // a flag takes no value
  EXPECT_EQ(run(bin + "/bvh-build grid:2 --leaf-size=x").code, 2);      // a bad value, as with a space
  Result trace = run(bin + "/bvh-trace " + scene + " --size=16x12 --camera=0 --json");
  EXPECT_EQ(trace.code, 0) << trace.out;
  EXPECT_EQ(trace.out.rfind("{\"bvhkit_version\"", 0), 0u) << trace.out;
}

TEST(Tools, RefitTestAgainstARebuild) {
  Result r = run(bin + "/bvh-build " + scene + " -m ploc --refit-test --json");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"refit", "refit_ms", "rebuild_ms", "rebuilt_sah_cost"});
  EXPECT_NE(r.out.find("\"valid\":true}"), std::string::npos) << r.out;  // the refitted tree's
}

// --vs-embree measures both sides warm and repeated unless --repeat says otherwise (issue 24's first
// impression); a plain build reports its first, cold build.
TEST(Tools, VsEmbreeWarmsUpAndRepeats) {
  Result r = run(bin + "/bvh-build grid:60 --vs-embree --json");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"repeat\":5,"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"warmed_up\":true"), std::string::npos) << r.out;
  Result once = run(bin + "/bvh-build grid:60 --vs-embree --repeat 1 --json");
  ASSERT_EQ(once.code, 0) << once.out;
  EXPECT_NE(once.out.find("\"repeat\":1,"), std::string::npos) << once.out;
  Result plain = run(bin + "/bvh-build grid:60 --json");
  ASSERT_EQ(plain.code, 0) << plain.out;
  EXPECT_NE(plain.out.find("\"warmed_up\":false"), std::string::npos) << plain.out;
  Result text = run(bin + "/bvh-build grid:60 --vs-embree --repeat 2");
  EXPECT_NE(text.out.find("median of 2 after an untimed warm-up build"), std::string::npos) << text.out;
  // Each side's builds back to back unless --interleave asks for the alternating protocol.
  EXPECT_NE(r.out.find("\"embree_protocol\":\"back_to_back\""), std::string::npos) << r.out;
  EXPECT_NE(text.out.find("per side, back to back"), std::string::npos) << text.out;
  Result alternating = run(bin + "/bvh-build grid:60 --vs-embree --interleave --repeat 2 --json");
  ASSERT_EQ(alternating.code, 0) << alternating.out;
  EXPECT_NE(alternating.out.find("\"embree_protocol\":\"interleaved\""), std::string::npos) << alternating.out;
  EXPECT_EQ(run(bin + "/bvh-build grid:60 --interleave").code, 2);  // only with --vs-embree
}

// tile:NAME:K wherever a scene is taken: K x K copies (issue 24's study-size scenes).
TEST(Tools, TiledScenes) {
  Result r = run(bin + "/bvh-build tile:stanford_bunny:2 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("\"triangles\":" + std::to_string(4 * 69451)), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"valid\":true"), std::string::npos) << r.out;
  Result trace = run(bin + "/bvh-trace tile:stanford_bunny:2 --size 16x12 --camera 0 --json");
  EXPECT_EQ(trace.code, 0) << trace.out;
  EXPECT_EQ(run(bin + "/bvh-build tile:stanford_bunny:0").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build tile:stanford_bunny").code, 1);
}

TEST(Tools, DeviceOptions) {
  for (const char* tool : {"bvh-build", "bvh-collapse", "bvh-trace", "bvh-report"}) {
    Result list = run(bin + "/" + tool + " --list-devices");
    EXPECT_EQ(list.code, 0) << tool;
    EXPECT_NE(list.out.find("--device \"Portable Computing Language/"), std::string::npos) << tool << list.out;
    EXPECT_NE(list.out.find("local memory"), std::string::npos) << list.out;
  }
  Result none = run(bin + "/bvh-build grid:2 --device 'no such platform'");
  EXPECT_EQ(none.code, 1);
  EXPECT_NE(none.out.find("no OpenCL device matches 'no such platform'"), std::string::npos) << none.out;
  Result pocl = run(bin + "/bvh-build grid:2 --device portable --json");
  EXPECT_EQ(pocl.code, 0) << pocl.out;
}

TEST(Tools, FailedWritesKeepTheEarlierFileAndInvalidInputIsRefused) {
  const std::string dir = ::testing::TempDir(), out = dir + "bvhkit_atomic_" + std::to_string(::getpid()) + ".bvh";
  ASSERT_EQ(run(bin + "/bvh-build grid:2 -o " + out).code, 0);
  std::ifstream first(out, std::ios::binary);
  const std::string before((std::istreambuf_iterator<char>(first)), {});
  ASSERT_GT(before.size(), 100u);
  // 4 MB files at most: room for PoCL's kernel cache, not for crytek_sponza's 9 MB tree
  Result limited = run("ulimit -f 8000 && " + bin + "/bvh-build " + bvhkit::scene_dir() + "/crytek_sponza.glb -o " + out);
  EXPECT_EQ(limited.code, 1) << limited.out;
  EXPECT_NE(limited.out.find("write failed"), std::string::npos) << limited.out;
  std::ifstream after_file(out, std::ios::binary);
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(after_file)), {}), before) << "the earlier file changed";
  Result left = run("ls " + out + ".tmp* 2>/dev/null | wc -l");
  EXPECT_EQ(left.out, "0\n") << "temporary files left behind";
  Result unwritable = run(bin + "/bvh-build grid:2 -o /nonexistent_dir/x.bvh");
  EXPECT_EQ(unwritable.code, 1) << unwritable.out;
  EXPECT_NE(unwritable.out.find("/nonexistent_dir/x.bvh"), std::string::npos) << unwritable.out;
  std::remove(out.c_str());
}

// -m auto decides from deterministic quantities: two processes give the same tree byte for byte.
TEST(Tools, AutoIsDeterministicAcrossProcesses) {
  const std::string stem = ::testing::TempDir() + "bvhkit_auto_" + std::to_string(::getpid());
  const std::string sibenik = bvhkit::scene_dir() + "/sibenik.glb";
  for (int k = 0; k < 2; ++k) {
    Result r = run(bin + "/bvh-build " + sibenik + " -m auto --rays 1e9 -o " + stem + std::to_string(k) + ".bvh");
    ASSERT_EQ(r.code, 0) << r.out;
  }
  EXPECT_EQ(run("cmp " + stem + "0.bvh " + stem + "1.bvh").code, 0) << "two runs of -m auto gave different trees";
  std::remove((stem + "0.bvh").c_str());
  std::remove((stem + "1.bvh").c_str());
}

TEST(Tools, RenderWritesAnExrPerCamera) {
  namespace fs = std::filesystem;
  std::string stem = (fs::temp_directory_path() / ("bvhkit_render_" + std::to_string(::getpid()))).string();
  Result r = run(bin + "/bvh-trace " + scene + " --render --spp 1 --bounces 2 --size 32x24 --json -o " + stem + ".exr");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"spp", "bounces", "shadow_rays", "cameras", "render_ms", "primary_rays", "secondary_rays",
                      "shadow_rays", "primary_mrays_s", "shadow_mrays_s", "non_finite_pixels"});
  std::size_t files = 0;
  for (int c = 0; c < 3; ++c) files += fs::exists(stem + "_cam" + std::to_string(c) + ".exr");
  EXPECT_EQ(files, 3u) << r.out;  // the bunny has three cameras
  for (int c = 0; c < 3; ++c) fs::remove(stem + "_cam" + std::to_string(c) + ".exr");
  Result one = run(bin + "/bvh-trace " + scene + " --render --spp 1 --size 16x12 --camera 1 --exr-float --reorder-sweep -o " +
                   stem + ".exr");
  EXPECT_EQ(one.code, 0) << one.out;
  for (const char* mode : {"reorder off", "reorder on", "reorder auto"}) EXPECT_NE(one.out.find(mode), std::string::npos) << one.out;
  EXPECT_TRUE(fs::exists(stem + ".exr"));
  fs::remove(stem + ".exr");
  EXPECT_EQ(run(bin + "/bvh-trace " + scene + " --render --size 16x12").code, 2) << "no -o";
}

// -o X.png wherever -o X.exr: the shaded hits and a render, as 8-bit RGB PNGs of the asked size (the
// signature and the IHDR chunk read back), on an OBJ scene without cameras (its default views).
TEST(Tools, PngPreviewsOfHitsAndRenders) {
  namespace fs = std::filesystem;
  const std::string stem = (fs::temp_directory_path() / ("bvhkit_png_" + std::to_string(::getpid()))).string();
  std::ofstream(stem + ".obj") << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 0.5 1\nf 1 2 3 4\nf 1 2 5\nf 2 3 5\n";
  auto png_size = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string b((std::istreambuf_iterator<char>(in)), {});
    if (b.size() < 26 || b.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0 || b.compare(12, 4, "IHDR") != 0) return std::string("not a PNG");
    auto be32 = [&](std::size_t at) {
      return (std::uint32_t(std::uint8_t(b[at])) << 24) | (std::uint32_t(std::uint8_t(b[at + 1])) << 16) |
             (std::uint32_t(std::uint8_t(b[at + 2])) << 8) | std::uint32_t(std::uint8_t(b[at + 3]));
    };
    return std::to_string(be32(16)) + "x" + std::to_string(be32(20)) + " depth " + std::to_string(int(b[24])) +
           " colour " + std::to_string(int(b[25]));
  };
  Result hits = run(bin + "/bvh-trace " + stem + ".obj --size 40x30 --camera 0 -o " + stem + ".png");
  ASSERT_EQ(hits.code, 0) << hits.out;
  EXPECT_NE(hits.out.find("views     the file has no camera"), std::string::npos) << hits.out;
  EXPECT_EQ(png_size(stem + ".png"), "40x30 depth 8 colour 2");
  Result render = run(bin + "/bvh-trace " + stem + ".obj --render --spp 1 --size 24x16 --camera 1 -o " + stem + "_r.PNG");
  ASSERT_EQ(render.code, 0) << render.out;
  EXPECT_EQ(png_size(stem + "_r.PNG"), "24x16 depth 8 colour 2");
  EXPECT_EQ(run(bin + "/bvh-trace " + stem + ".obj --size 8x8 -o /nonexistent_dir/x.png").code, 1);
  for (const char* f : {".obj", ".png", "_r.PNG"}) fs::remove(stem + f);
}

TEST(Tools, TraceWithReordering) {
  Result r = run(bin + "/bvh-trace " + scene + " -b 8 --size 64x48 --reorder on --reorder-sweep --repeat 1 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"reorder", "reorder_off_mrays_s", "reorder_on_mrays_s", "reorder_auto_mrays_s"});
  EXPECT_NE(r.out.find("\"reorder\":\"on\""), std::string::npos) << r.out;
  EXPECT_EQ(run(bin + "/bvh-trace " + scene + " --reorder sideways").code, 2);
}

TEST(Tools, PrbvhReportsItsOptimizer) {
  Result r = run(bin + "/bvh-build " + scene + " -m prbvh --base ploc --stride 4 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"optimizer_iterations", "raw_cost_before_optimizer", "raw_cost_after_optimizer", "settings"});
  EXPECT_NE(r.out.find("base=ploc"), std::string::npos) << r.out;
  Result text = run(bin + "/bvh-build " + scene + " -m prbvh --anneal --prbvh-iterations 20 --seed 3");
  EXPECT_EQ(text.code, 0) << text.out;
  EXPECT_NE(text.out.find("optimizer      20 iterations"), std::string::npos) << text.out;
  EXPECT_EQ(run(bin + "/bvh-build " + scene + " -m prbvh --base prbvh").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build " + scene + " -m prbvh --base nope").code, 2);
}

TEST(Tools, SbvhReportsItsReferencesAndKeepsThemInTheFile) {
  const std::string sibenik = bvhkit::scene_dir() + "/sibenik.glb", out = ::testing::TempDir() + "/sbvh.bvh";
  Result r = run(bin + "/bvh-build " + sibenik + " -m sbvh --bins 32 --bins-per-ref 3 --alpha 1e-4 --max-depth 40 --json -o " + out);
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"references", "spatial_splits", "spatial_axes_skipped"});
  EXPECT_NE(r.out.find("bins=32 bins_per_ref=3 alpha=0.0001 max_depth=40 spatial_bias=1.05"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("\"valid\":true"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("\"references\":75284,"), std::string::npos) << "no duplicates: " << r.out;
  Result text = run(bin + "/bvh-build " + sibenik + " -m sbvh");
  EXPECT_NE(text.out.find("spatial splits"), std::string::npos) << text.out;
  // the file keeps the duplicated references and traces like any tree
  Result t = run(bin + "/bvh-trace " + sibenik + " --bvh " + out + " --size 64x48 --json");
  EXPECT_EQ(t.code, 0) << t.out;
  Result prbvh = run(bin + "/bvh-build " + sibenik + " -m prbvh --base sbvh --json");  // PRBVH_S
  EXPECT_EQ(prbvh.code, 0) << prbvh.out;
  EXPECT_NE(prbvh.out.find("base=sbvh (bins=128"), std::string::npos) << prbvh.out;
  EXPECT_EQ(run(bin + "/bvh-build " + sibenik + " -m sbvh --bins 1").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build " + sibenik + " -m sbvh --bins-per-ref 65").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build " + sibenik + " -m sbvh --alpha -1").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build " + sibenik + " -m sbvh --spatial-bias 3").code, 1);
}

TEST(Tools, AutoExplainsItsChoice) {
  Result few = run(bin + "/bvh-build " + scene + " -m auto --rays 1e3 --json");
  ASSERT_EQ(few.code, 0) << few.out;
  expect_keys(few.out, {"auto_choice", "auto_width", "auto_compressed", "auto_explanation", "load_skipped"});
  EXPECT_NE(few.out.find("enclosure"), std::string::npos) << few.out;
  EXPECT_NE(few.out.find("viewpoints=3"), std::string::npos) << few.out;  // the scene's cameras
  Result many = run(bin + "/bvh-build " + scene + " -m auto --rays 1e15");
  ASSERT_EQ(many.code, 0) << many.out;
  EXPECT_NE(many.out.find("<- chosen"), std::string::npos) << many.out;
  EXPECT_NE(few.out.find("\"auto_choice\":\"lbvh\""), std::string::npos) << few.out;  // the cheapest build
  EXPECT_EQ(many.out.find("auto           lbvh"), std::string::npos) << many.out;
  EXPECT_EQ(run(bin + "/bvh-build " + scene + " -m auto --rays 0").code, 1);
  // A render's samples per pixel as the workload: 3 cameras x 1024 x 768 x 4 spp x 8 bounces x 3 rays.
  Result render = run(bin + "/bvh-build " + scene + " -m auto --spp 4 --json");
  ASSERT_EQ(render.code, 0) << render.out;
  EXPECT_NE(render.out.find("rays=2.26492e+08"), std::string::npos) << render.out;
  // bvh-trace plans for the rays it traces: few here, so the cheapest build, traced at the chosen width;
  // and it counts reordering's decisions.
  Result trace = run(bin + "/bvh-trace " + scene + " -m auto --size 64x48 --repeat 1 --reorder auto --json");
  ASSERT_EQ(trace.code, 0) << trace.out;
  EXPECT_NE(trace.out.find("\"method\":\"auto: lbvh for 2.76e+04 rays"), std::string::npos) << trace.out;
  expect_keys(trace.out, {"reorder_batches_sorted", "reorder_batches_kept_in_order"});
  EXPECT_NE(trace.out.find("\"reorder_batches_sorted\":0,"), std::string::npos) << trace.out;  // a small scene: kept
  EXPECT_EQ(trace.out.find("\"reorder_batches_kept_in_order\":0"), std::string::npos) << trace.out;
}

TEST(Tools, CollapseAndTraceEveryWidthAndLayout) {
  namespace fs = std::filesystem;
  std::string stem = (fs::temp_directory_path() / ("bvhkit_collapse_" + std::to_string(::getpid()))).string();
  ASSERT_EQ(run(bin + "/bvh-build " + scene + " -m ploc -o " + stem + ".bvh").code, 0);
  for (std::string args : {"-b 4", "-b 8", "-b 8 --layout compressed"}) {
    Result c = run(bin + "/bvh-collapse " + stem + ".bvh " + args + " --scene " + scene + " --json -o " + stem + "w.bvh");
    ASSERT_EQ(c.code, 0) << args << ": " << c.out;
    expect_keys(c.out, {"width", "layout", "collapse_ms", "sah_cost_binary", "sah_cost", "dp_cost", "nodes", "levels"});
    EXPECT_NE(c.out.find("\"valid\":\"valid\""), std::string::npos) << c.out;
    Result t = run(bin + "/bvh-trace " + scene + " --bvh " + stem + "w.bvh --size 64x48 --json --vs-embree --repeat 1");
    ASSERT_EQ(t.code, 0) << args << ": " << t.out;
    EXPECT_NE(t.out.find(args.find("compressed") != std::string::npos ? "\"layout\":\"compressed\"" : "\"layout\":\"wide\""),
              std::string::npos) << t.out;
    expect_no_mismatches(t.out);
    Result again = run(bin + "/bvh-collapse " + stem + "w.bvh -b 8");
    EXPECT_EQ(again.code, 1);
    EXPECT_NE(again.out.find("already"), std::string::npos) << again.out;
  }
  Result text = run(bin + "/bvh-trace " + scene + " -m lbvh -b 8 --layout compressed --size 64x48 --repeat 1");
  EXPECT_EQ(text.code, 0) << text.out;
  EXPECT_NE(text.out.find("compressed, 8 wide"), std::string::npos) << text.out;
  fs::remove(stem + ".bvh");
  fs::remove(stem + "w.bvh");
}

TEST(Tools, BuildJsonFileAndTraceFromIt) {
  std::string out = (std::filesystem::temp_directory_path() / ("bvhkit_tools_" + std::to_string(::getpid()) + ".bvh")).string();
  Result b = run(bin + "/bvh-build " + scene + " -m lbvh --leaf-size 4 --json -o " + out);
  ASSERT_EQ(b.code, 0) << b.out;
  expect_keys(b.out, {"method", "scene", "triangles", "references", "build_ms", "compile_ms", "sah_cost", "ct", "ci",
                      "nodes", "leaves", "max_depth", "valid"});
  EXPECT_NE(b.out.find("\"valid\":true"), std::string::npos);
  Result t = run(bin + "/bvh-trace " + scene + " --bvh " + out + " --size 64x48 --json --vs-embree --repeat 1");
  ASSERT_EQ(t.code, 0) << t.out;
  for (const char* type : {"\"primary\":", "\"shadow\":", "\"diffuse\":"}) EXPECT_NE(t.out.find(type), std::string::npos);
  expect_keys(t.out, {"rays", "trace_ms", "mrays_s", "embree_mrays_s", "embree_robust_mrays_s", "mismatches"});
  expect_no_mismatches(t.out);
  std::filesystem::remove(out);
}

TEST(Tools, TraceRayAndHitFiles) {
  auto dir = std::filesystem::temp_directory_path();
  std::string rays_path = (dir / ("bvhkit_rays_" + std::to_string(::getpid()))).string();
  std::string hits_path = rays_path + ".hits";
  std::vector<bvhkit::Ray> rays = {bvhkit::Ray{{-0.02f, 0.1f, 1}, 0, {0, 0, -1}, INFINITY},
                                   bvhkit::Ray{{5, 5, 5}, 0, {0, 0, -1}, INFINITY}};
  std::ofstream(rays_path, std::ios::binary).write(reinterpret_cast<const char*>(rays.data()), rays.size() * sizeof(bvhkit::Ray));
  for (const char* mode : {"", " --any-hit"}) {
    Result t = run(bin + "/bvh-trace " + scene + " --rays-in " + rays_path + mode + " --hits-out " + hits_path);
    ASSERT_EQ(t.code, 0) << t.out;
    std::ifstream in(hits_path, std::ios::binary);
    std::vector<bvhkit::Hit> hits(2);
    in.read(reinterpret_cast<char*>(hits.data()), 2 * sizeof(bvhkit::Hit));
    ASSERT_TRUE(in) << "hit file too short";
    EXPECT_NE(hits[0].id, BVHKIT_INVALID) << mode;
    EXPECT_EQ(hits[1].id, BVHKIT_INVALID) << mode;
    EXPECT_EQ(hits[1].t, INFINITY);
  }
  std::ofstream(rays_path, std::ios::binary) << "short";
  Result bad = run(bin + "/bvh-trace " + scene + " --rays-in " + rays_path);
  EXPECT_EQ(bad.code, 1);
  EXPECT_NE(bad.out.find("not a whole number of 32-byte ray records"), std::string::npos) << bad.out;
  std::filesystem::remove(rays_path);
  std::filesystem::remove(hits_path);
}

TEST(Tools, EveryMethodWithItsSettingsAndAProceduralScene) {
  for (const char* m : {"hlbvh --top-bits 12", "atrbvh --treelet 7 --iterations 3", "ploc --radius 4 --fixed-radius",
                        "hploc --hploc-radius 4 --max-clusters 8"}) {
    Result b = run(bin + "/bvh-build grid:60 --json -m " + m);
    ASSERT_EQ(b.code, 0) << m << ": " << b.out;
    expect_keys(b.out, {"settings", "peak_device_bytes", "fastest_build_ms"});
    EXPECT_NE(b.out.find("\"triangles\":7200"), std::string::npos) << b.out;
    EXPECT_NE(b.out.find("\"valid\":true"), std::string::npos) << b.out;
  }
  Result settings = run(bin + "/bvh-build grid:20 -m atrbvh --treelet 7 --iterations 3");
  EXPECT_NE(settings.out.find("treelet=7 iterations=3"), std::string::npos) << settings.out;
  EXPECT_EQ(run(bin + "/bvh-build grid:20 -m ploc --radius 0").code, 1);
  EXPECT_EQ(run(bin + "/bvh-build grid:0").code, 1);
}

TEST(Tools, TraceProfileAndTrianglePacks) {
  Result r = run(bin + "/bvh-trace " + scene + " -b 8 --size 64x48 --camera 0 --rays primary,shadow --profile --repeat 1 --json");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"profile", "trace_ms", "leaf_tests", "node_tests", "ray_setup", "launch", "rest"});
  Result text = run(bin + "/bvh-trace " + scene + " -b 8 --size 64x48 --camera 0 --rays primary --triangle-pack 8 --profile --repeat 1");
  ASSERT_EQ(text.code, 0) << text.out;
  EXPECT_NE(text.out.find("profile (share of the trace time)"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("-DTRIANGLE_PACK=8"), std::string::npos) << text.out;
  Result bad = run(bin + "/bvh-trace " + scene + " --size 16x12 --triangle-pack 3");
  EXPECT_EQ(bad.code, 1) << bad.out;
  EXPECT_NE(bad.out.find("triangle_pack must be 1, 4 or 8"), std::string::npos) << bad.out;
}

TEST(Tools, CollapseRoundsLeafCostToAMultiple) {
  std::string file = (std::filesystem::temp_directory_path() / ("bvhkit_round_leaf_" + std::to_string(::getpid()) + ".bvh")).string();
  ASSERT_EQ(run(bin + "/bvh-build " + scene + " -m sbvh -o " + file).code, 0);
  auto leaf_size = [](const std::string& json) {
    std::size_t at = json.find("\"average_leaf_size\":");
    return at == std::string::npos ? 0.0 : std::strtod(json.c_str() + at + 20, nullptr);
  };
  Result plain = run(bin + "/bvh-collapse " + file + " -b 8 --json");
  Result four = run(bin + "/bvh-collapse " + file + " -b 8 --round-leaf-to 4 --json");
  ASSERT_EQ(plain.code, 0) << plain.out;
  ASSERT_EQ(four.code, 0) << four.out;
  EXPECT_NE(four.out.find("\"leaf_cost_multiple\":4"), std::string::npos) << four.out;
  EXPECT_GT(leaf_size(four.out), leaf_size(plain.out)) << "rounding the leaf cost up makes fuller leaves";
  Result width = run(bin + "/bvh-collapse " + file + " -b 8 --round-leaf-cost --json");
  EXPECT_NE(width.out.find("\"leaf_cost_multiple\":8"), std::string::npos) << width.out;
  EXPECT_EQ(run(bin + "/bvh-collapse " + file + " -b 8 --round-leaf-to 0").code, 1);
  std::filesystem::remove(file);
}

// --batches: per-ray costs of slices and samples of each set, up to the set's size.
TEST(Tools, TraceBatchCosts) {
  Result r = run(bin + "/bvh-trace " + scene + " --size 64x48 --camera 0 --rays primary,shadow --batches --json");
  ASSERT_EQ(r.code, 0) << r.out;
  expect_keys(r.out, {"batches", "in_order_ns_per_ray", "sampled_ns_per_ray"});
  // 3072 primary rays: batches of 500, 2000 and all 3072
  EXPECT_NE(r.out.find("{\"rays\":3072,\"in_order_ns_per_ray\":"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("{\"rays\":500,"), std::string::npos) << r.out;
  Result text = run(bin + "/bvh-trace " + scene + " --size 64x48 --camera 0 --rays primary --batches");
  EXPECT_NE(text.out.find("batches (ns per ray"), std::string::npos) << text.out;
}
