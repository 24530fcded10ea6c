#include "scaling.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "../common/cli.hpp"
#include "../common/timing.hpp"
#include "../embree/embree_reference.hpp"
#include "plots.hpp"

namespace bvhkit::report {

namespace {

// Builds that take less than this are timed warm: their first run, which pays for fresh pages, is not
// counted. Longer ones count from the first (first-touch costs are then a small share, and a second SBVH
// build of 12.9M triangles would take minutes).
constexpr double warm_below_ms = 2000;

// One method on one size: warm-up (compilation excluded), the median of `repeat` builds from the mesh on
// the host, the most device memory held at once during one (the mesh's upload included), cost, validity.
ScalingRow measure_method(Context& ctx, const Mesh& mesh, const std::string& scene, std::uint32_t k,
                          const Variant& v, unsigned repeat) {
  warm_up(ctx, v.options);
  ScalingRow row{scene, v.name, k, double(mesh.triangle_count()), 0, 0, 0, true};
  HostBvh host;
  auto timed_build = [&] {
    ctx.reset_peak_memory();
    const std::size_t before = ctx.memory_use().in_use;
    BuildStats stats;
    Bvh2 bvh = build(ctx, mesh, v.options, &stats);
    row.peak_bytes = std::max(row.peak_bytes, double(ctx.memory_use().peak - before));
    host = bvh.to_host();
    return stats.build_ms;
  };
  std::vector<double> times{timed_build()};
  if (times[0] < warm_below_ms) {  // that was the untimed one
    row.warm = true;
    times.clear();
  }
  while (times.size() < repeat) times.push_back(timed_build());
  row.build_ms = cli::median(times);
  row.cost = sah_cost(host);
  ValidateOptions vo;
  vo.allow_duplicate_references = true;
  row.valid = validate(host, mesh, vo).ok;
  return row;
}

// Embree's commit of one quality: the median of `repeat` after one untimed commit, its peak allocation
// (the shared mesh is not Embree's), its tree's cost under bvhkit's cost function.
ScalingRow measure_embree(embree::Device& dev, const Mesh& mesh, const std::string& scene, std::uint32_t k,
                          embree::Quality q, unsigned repeat) {
  ScalingRow row{scene, std::string("embree ") + embree::quality_name(q), k, double(mesh.triangle_count()), 0, 0, 0, true};
  row.warm = true;
  embree::commit_ms(dev, mesh, q);
  std::vector<double> times;
  for (unsigned r = 0; r < repeat; ++r) {
    std::int64_t peak = 0;
    times.push_back(embree::commit_ms(dev, mesh, q, RTC_SCENE_FLAG_NONE, &peak));
    row.peak_bytes = std::max(row.peak_bytes, double(peak));
  }
  row.build_ms = cli::median(times);
  row.cost = sah_cost(embree::build_bvh(dev, mesh, q, 8, CostModel{}));
  return row;
}

void write_csv(const std::string& dir, const std::vector<ScalingRow>& rows) {
  cli::FileOutput csv(dir + "/scaling.csv");
  csv.precision(17);
  csv << "scene,tiles,triangles,method,build_ms,peak_bytes,sah_cost,valid,warm\n";
  for (const auto& r : rows)
    csv << r.scene << ',' << r.tiles << ',' << r.triangles << ',' << r.method << ',' << r.build_ms << ','
        << r.peak_bytes << ',' << r.cost << ',' << (r.valid ? 1 : 0) << ',' << (r.warm ? 1 : 0) << '\n';
  csv.commit();
}

// scaling.md: per size, each method's time, memory, bytes per triangle and cost; then the growth of time
// from the smallest to the largest size against the growth of the triangles.
void write_markdown(const ScalingOptions& o, const std::vector<ScalingRow>& rows, double minutes,
                    const std::string& device) {
  cli::FileOutput md(o.out_dir + "/scaling.md");
  md << "# bvh-report --scaling\n\nCommand: `" << o.command << "` (" << fmt("%.0f", minutes)
     << " minutes). The scene " << o.scene
     << " tiled K x K (tile:" << o.scene << ":K). Build time: median of " << o.repeat
     << ", the mesh on the host to the BVH on the device, compilation excluded, after one untimed build where "
        "a build takes less than 2 s (warm: yes; longer builds count from their first, and Embree's are always "
        "warm); peak memory: bvhkit's device "
        "buffers live at once during the build (the mesh counted where it is copied to the device; a CPU device "
        "reads the caller's in place), Embree's own allocations "
        "during rtcCommitScene (its mesh is the caller's, shared). OpenCL device: "
     << device << "; Embree " << RTC_VERSION_MAJOR << '.' << RTC_VERSION_MINOR << '.' << RTC_VERSION_PATCH << ".\n\n"
     << "| K | triangles | method | build ms | warm | peak MB | bytes / triangle | SAH cost | valid |\n"
        "|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows)
    md << "| " << r.tiles << " | " << fmt("%.0f", r.triangles) << " | " << r.method << " | " << fmt("%.1f", r.build_ms)
       << " | " << (r.warm ? "yes" : "no") << " | " << fmt("%.1f", r.peak_bytes / 1e6) << " | " << fmt("%.0f", r.peak_bytes / r.triangles) << " | "
       << fmt("%.2f", r.cost) << " | " << (r.valid ? "yes" : "NO") << " |\n";
  md << "\n![build time](scaling_time.svg)\n\n![peak memory](scaling_memory.svg)\n";
  md.commit();
}

}  // namespace

bool run_scaling(const ScalingOptions& o) {
  std::filesystem::create_directories(o.out_dir);
  const double started = cli::now_ms();
  std::vector<ScalingRow> rows;
  std::string device_name;
  for (std::uint32_t k : o.tiles) {
    std::string path;
    cli::progress("loading tile:" + o.scene + ":" + std::to_string(k));
    Scene scene = cli::load_scene_arg("tile:" + o.scene + ":" + std::to_string(k), path);
    {
      Context ctx(o.device_spec);  // one per size: the buffer pool of one size is not kept for the next
      device_name = ctx.device_name();
      for (const Variant& v : o.variants) {
        cli::progress("K = " + std::to_string(k) + " (" + std::to_string(scene.mesh.triangle_count()) + " triangles): " + v.name);
        rows.push_back(measure_method(ctx, scene.mesh, o.scene, k, v, o.repeat));
      }
    }
    embree::Device dev;
    for (auto q : {embree::Quality::Low, embree::Quality::Medium, embree::Quality::High}) {
      cli::progress("K = " + std::to_string(k) + ": embree " + embree::quality_name(q));
      rows.push_back(measure_embree(dev, scene.mesh, o.scene, k, q, o.repeat));
    }
    write_csv(o.out_dir, rows);  // after each size: a long run keeps what it measured
  }
  write_scaling_plots(o.out_dir, rows);
  write_markdown(o, rows, (cli::now_ms() - started) / 60e3, device_name);
  bool valid = true;
  for (const auto& r : rows) valid = valid && r.valid;
  std::printf("scaling report written to %s/scaling.md (%zu builds on %s)\n", o.out_dir.c_str(), rows.size(),
              device_name.c_str());
  return valid;
}

}  // namespace bvhkit::report
