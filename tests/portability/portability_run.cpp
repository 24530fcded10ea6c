// portability_run OUT_DIR: every method, the wide collapses, refits, every traversal layout (closest and any hit),
// ray reordering and a tiny path-traced render on two small irregular meshes, each result written to
// OUT_DIR as raw bytes. portability.cmake runs it on PoCL and under Oclgrind (which checks every access
// and race) and compares the files: the same trees and hits on both.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "bvhkit/bvhkit.hpp"
#include "procedural.hpp"

using namespace bvhkit;

namespace {

template <class T>
void write(const std::string& path, const std::vector<T>& v) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
  if (!out) throw Error("cannot write " + path);
}

// Random triangles with a tenth as many identical ones and a flat grid (the stage tests' mix), and a
// coarse sphere far from the origin beside a few slivers.
std::vector<std::pair<std::string, Mesh>> meshes() {
  Mesh mixed = scenes::random_triangles(180, 0.05f, 7);
  scenes::append(mixed, scenes::identical_triangles(18));
  scenes::append(mixed, scenes::grid(5, 0.25f, 0.25f));
  Mesh far = scenes::sphere(12, 8, 0, 0, 0, 1);
  scenes::append(far, scenes::random_triangles(60, 0.8f, 3));
  scenes::transform(far, 1.0f, 1.0e4f, -2.0e3f, 5.0e3f);
  return {{"mixed", mixed}, {"far", far}};
}

// Rays from a ring around the mesh's box towards points inside it, some axis-parallel.
std::vector<Ray> rays_for(const Mesh& mesh) {
  float lo[3], hi[3];
  scenes::bounds(mesh, lo, hi);
  std::vector<Ray> rays;
  std::uint32_t state = 12345;
  auto next = [&] { return float((state = state * 1664525u + 1013904223u) >> 8) / float(1u << 24); };
  for (int i = 0; i < 192; ++i) {
    float o[3], t[3], d[3];
    for (int k = 0; k < 3; ++k) {
      float c = 0.5f * (lo[k] + hi[k]), e = hi[k] - lo[k] + 1e-3f;
      o[k] = c + (next() - 0.5f) * 3.0f * e;
      t[k] = lo[k] + next() * e;
    }
    for (int k = 0; k < 3; ++k) d[k] = t[k] - o[k];
    if (i % 16 == 0) d[0] = d[1] = 0, d[2] = hi[2] > o[2] ? 1.0f : -1.0f;  // axis-parallel
    rays.push_back(Ray{{o[0], o[1], o[2]}, 0.0f, {d[0], d[1], d[2]}, 1e30f});
  }
  return rays;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: portability_run OUT_DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  try {
    Context ctx;
    std::printf("device %s (%s)\n", ctx.device_name().c_str(), ctx.platform_name().c_str());
    // Bad input on the device path: every method's build, the refit and the tracer's gather must name an
    // index out of range or a non-finite vertex with every read in bounds, which Oclgrind checks (the
    // sanitizers caught such a read only by chance). The messages are results too.
    {
      const Mesh good = scenes::random_triangles(40, 0.1f, 5);
      Mesh bad_index = good, bad_vertex = good;
      bad_index.indices[7] = 1000000;
      bad_vertex.positions[5] = NAN;
      std::string messages;
      auto expect_error = [&](const std::string& what, auto run) {
        try {
          run();
        } catch (const Error& e) {
          messages += what + ": " + e.what() + "\n";
          return;
        }
        throw Error(what + ": bad input was accepted");
      };
      Bvh2 good_tree = build(ctx, good);
      for (Method m : all_methods()) {
        BuildOptions options;
        options.method = m;
        options.sbvh.bins = 16;
        expect_error(method_name(m) + " index", [&] { build(ctx, bad_index, options); });
        expect_error(method_name(m) + " vertex", [&] { build(ctx, bad_vertex, options); });
      }
      expect_error("refit index", [&] { refit(ctx, good_tree, bad_index); });
      expect_error("refit vertex", [&] { refit(ctx, good_tree, bad_vertex); });
      DeviceMesh bad_device(ctx, bad_index);
      expect_error("tracer index", [&] { Tracer(ctx, good_tree, bad_device); });
      write(dir + "/bad_input.txt", std::vector<char>(messages.begin(), messages.end()));
    }
    for (const auto& [name, mesh] : meshes()) {
      DeviceMesh dmesh(ctx, mesh);
      std::vector<Ray> rays = rays_for(mesh);
      for (Method m : all_methods()) {
        BuildOptions options;
        options.method = m;
        options.sbvh.bins = 16;  // fewer launches' worth of bins: the simulator runs every work-item
        options.ploc.tail = 64;  // meshes this small would otherwise go to ploc_tail at once, never to ploc_step
        Bvh2 bvh = build(ctx, dmesh, options);
        HostBvh host = bvh.to_host();
        Validation v = validate(host, mesh, {true});
        if (!v.ok) throw Error(name + " " + method_name(m) + ": " + v.error);
        const std::string stem = dir + "/" + name + "." + method_name(m);
        save_bvh(stem + ".bvh", host, mesh);
        std::printf("%s %s: %zu nodes\n", name.c_str(), method_name(m).c_str(), host.nodes.size());
        if (m != Method::Sbvh && m != Method::Lbvh) continue;  // traversal on a tree with and without duplicates
        for (std::uint32_t width : {4u, 8u}) {
          CollapseOptions c;
          c.width = width;
          for (bool compressed : {false, true}) {
            if (compressed && width != 8) continue;
            c.compressed = compressed;
            WideBvh wide = collapse(ctx, bvh, c);
            save_bvh(stem + ".w" + std::to_string(width) + (compressed ? "c" : "") + ".bvh", wide.to_host(), mesh);
          }
        }
        {  // refit, binary and 8 wide, to the mesh stretched and moved
          Mesh moved = mesh;
          for (std::size_t i = 0; i < moved.positions.size(); ++i) moved.positions[i] = moved.positions[i] * (1.25f + 0.25f * float(i % 3)) + 0.5f;
          Bvh2 copy = Bvh2::from_host(ctx, host);
          refit(ctx, copy, moved);
          save_bvh(stem + ".refit.bvh", copy.to_host(), moved);
          CollapseOptions c;
          c.width = 8;
          WideBvh wide = collapse(ctx, bvh, c);
          refit(ctx, wide, moved);
          save_bvh(stem + ".w8.refit.bvh", wide.to_host(), moved);
          if (m == Method::Lbvh) {  // the box path: a build over the triangles' boxes, a refit to the moved ones
            Bvh2 over_boxes = build(ctx, scenes::triangle_aabbs(mesh), options);
            save_bvh(stem + ".boxes.bvh", over_boxes.to_host(), mesh);
            refit(ctx, over_boxes, scenes::triangle_aabbs(moved));
            save_bvh(stem + ".boxes.refit.bvh", over_boxes.to_host(), moved);
          }
        }
        const TraceOptions::Layout layouts[] = {TraceOptions::Layout::Pairs, TraceOptions::Layout::Nodes,
                                                TraceOptions::Layout::Pairs, TraceOptions::Layout::Wide,
                                                TraceOptions::Layout::Compressed, TraceOptions::Layout::Wide};
        const char* layout_names[] = {"pairs", "nodes", "pairspackets", "wide8", "compressed8", "wide8packets"};
        for (int l = 0; l < 6; ++l) {
          TraceOptions t;
          t.layout = layouts[l];
          t.packets = l == 2 || l == 5 ? TraceOptions::Packets::On : TraceOptions::Packets::Off;
          CollapseOptions c;
          c.width = 8;
          c.compressed = t.layout == TraceOptions::Layout::Compressed;
          Tracer tracer = l < 3 ? Tracer(ctx, bvh, dmesh, t) : Tracer(ctx, collapse(ctx, bvh, c), dmesh, t);
          write(stem + "." + layout_names[l] + ".closest.hits", tracer.trace(rays, Query::Closest));
          write(stem + "." + layout_names[l] + ".any.hits", tracer.trace(rays, Query::Any));
        }
        TraceOptions reordered;
        reordered.reorder = TraceOptions::Reorder::On;
        Tracer tracer(ctx, bvh, dmesh, reordered);
        write(stem + ".reordered.hits", tracer.trace(rays, Query::Closest));
        if (m != Method::Lbvh) continue;
        Scene scene;
        scene.mesh = mesh;
        float lo[3], hi[3];
        scenes::bounds(mesh, lo, hi);
        Camera camera;
        camera.position = {0.5f * (lo[0] + hi[0]), 0.5f * (lo[1] + hi[1]), hi[2] + 2.0f * (hi[2] - lo[2]) + 1.0f};
        Light light;
        light.position = {camera.position[0], hi[1] + (hi[1] - lo[1]) + 1.0f, camera.position[2]};
        light.intensity = 10.0f;
        scene.lights = {light};
        RenderOptions r;
        r.width = 6;
        r.height = 4;
        r.samples = 1;
        r.bounces = 2;
        r.shadow_rays = 1;
        write(stem + ".render.rgb", render(ctx, tracer, dmesh, scene, camera, r).rgb);
      }
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "portability_run: %s\n", e.what());
    return 1;
  }
}
