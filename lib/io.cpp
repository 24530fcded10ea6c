// The .bvh file format, version 1, little-endian:
//   char magic[8] = "BVHKIT\0\1"; u32 version; u32 writer (bvhkit version, major<<16 | minor<<8 | patch);
//   u32 branching (2, 4 or 8); u32 layout (0 = binary BvhNodes, 1 = wide BvhNodes, children contiguous,
//   2 = the same, meant for the compressed traversal layout; 32-byte nodes in every case);
//   u32 node_size; u64 node_count; u64 ref_count; u32 triangle_count; u64 geometry_hash;
//   u32 max_leaf_size; f32 ct; f32 ci; u32 method_length; char method[method_length];
//   BvhNode nodes[node_count]; u32 refs[ref_count]; u64 checksum (FNV-1a of every byte before it).
#include "bvhkit/io.hpp"

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>

#include "bvhkit/error.hpp"
#include "bvhkit/validate.hpp"
#include "bvhkit/version.hpp"

namespace bvhkit {

namespace {
constexpr char magic[8] = {'B', 'V', 'H', 'K', 'I', 'T', '\0', '\1'};
constexpr std::uint32_t layout_binary = 0, layout_wide = 1, layout_compressed = 2;

std::uint64_t fnv1a(const unsigned char* p, std::size_t n) {
  std::uint64_t h = 1469598103934665603ull;
  for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

struct Writer {
  std::string bytes;
  template <class T>
  void put(const T& v) { bytes.append(reinterpret_cast<const char*>(&v), sizeof(T)); }
  void put_bytes(const void* p, std::size_t n) { bytes.append(static_cast<const char*>(p), n); }
};

struct Reader {
  const std::string& path;
  const std::string& bytes;
  std::size_t at = 0;
  [[noreturn]] void fail(const std::string& what) const { throw Error(path + ": " + what); }
  void need(std::size_t n, const char* what) const {
    if (bytes.size() - at < n) fail(std::string("truncated file (ends inside ") + what + ")");
  }
  template <class T>
  T get(const char* what) {
    need(sizeof(T), what);
    T v;
    std::memcpy(&v, bytes.data() + at, sizeof(T));
    at += sizeof(T);
    return v;
  }
};

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open the file");
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void write_file(const std::string& path, const void* data, std::size_t bytes) {
  replace_file(path, std::string(static_cast<const char*>(data), bytes));
}
}  // namespace

void replace_file_with(const std::string& path, const std::function<void(const std::string&)>& write) {
  static std::atomic<unsigned> counter{0};
  const std::string temporary = path + ".tmp-" + std::to_string(getpid()) + "-" + std::to_string(counter++);
  try {
    write(temporary);
    if (std::rename(temporary.c_str(), path.c_str()) != 0)
      throw Error(path + ": cannot replace the file: " + std::strerror(errno));
  } catch (...) {
    std::remove(temporary.c_str());
    throw;
  }
}

void replace_file(const std::string& path, const std::string& bytes) {
  replace_file_with(path, [&](const std::string& temporary) {
    std::FILE* f = std::fopen(temporary.c_str(), "wb");
    if (!f) throw Error(path + ": cannot open for writing: " + std::strerror(errno));
    bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size() && std::fflush(f) == 0 &&
              fsync(fileno(f)) == 0;
    int error = errno;
    ok = std::fclose(f) == 0 && ok;
    if (!ok) throw Error(path + ": write failed: " + std::strerror(error ? error : errno));
  });
}

namespace {
void write_bvh(const std::string& path, const HostBvh& bvh, std::uint64_t hash) {
  Writer w;
  w.put_bytes(magic, sizeof magic);
  w.put(bvh_file_version);
  w.put(std::uint32_t(version_major << 16 | version_minor << 8 | version_patch));
  w.put(bvh.width);
  w.put(bvh.width == 2 ? layout_binary : bvh.compressed ? layout_compressed : layout_wide);
  w.put(std::uint32_t(sizeof(BvhNode)));
  w.put(std::uint64_t(bvh.nodes.size()));
  w.put(std::uint64_t(bvh.refs.size()));
  w.put(bvh.triangle_count);
  w.put(hash);
  w.put(bvh.params.max_leaf_size);
  w.put(bvh.params.cost.ct);
  w.put(bvh.params.cost.ci);
  w.put(std::uint32_t(bvh.params.method.size()));
  w.put_bytes(bvh.params.method.data(), bvh.params.method.size());
  w.put(std::uint32_t(bvh.params.settings.size()));
  w.put_bytes(bvh.params.settings.data(), bvh.params.settings.size());
  w.put_bytes(bvh.nodes.data(), bvh.nodes.size() * sizeof(BvhNode));
  w.put_bytes(bvh.refs.data(), bvh.refs.size() * sizeof(std::uint32_t));
  w.put(fnv1a(reinterpret_cast<const unsigned char*>(w.bytes.data()), w.bytes.size()));
  write_file(path, w.bytes.data(), w.bytes.size());
}
}  // namespace

void save_bvh(const std::string& path, const HostBvh& bvh, const Mesh& mesh) {
  if (bvh.triangle_count != mesh.triangle_count())
    throw Error(path + ": the BVH was built for " + std::to_string(bvh.triangle_count) + " triangles, not this mesh's " +
                std::to_string(mesh.triangle_count()));
  write_bvh(path, bvh, mesh.geometry_hash());
}

void save_bvh(const std::string& path, const HostBvh& bvh) {
  if (bvh.geometry_hash == 0)
    throw Error(path + ": the BVH does not say which geometry it was built for (save it with its mesh)");
  write_bvh(path, bvh, bvh.geometry_hash);
}



HostBvh load_bvh(const std::string& path, const Mesh* mesh) { return parse_bvh(read_file(path), path, mesh); }

std::vector<Ray> read_rays(const std::string& path) { return parse_rays(read_file(path), path); }

std::vector<Ray> parse_rays(const std::string& bytes, const std::string& name) {
  if (bytes.size() % sizeof(Ray))
    throw Error(name + ": " + std::to_string(bytes.size()) + " bytes is not a whole number of 32-byte ray records");
  std::vector<Ray> rays(bytes.size() / sizeof(Ray));
  if (!rays.empty()) std::memcpy(rays.data(), bytes.data(), bytes.size());
  return rays;
}

void write_rays(const std::string& path, const std::vector<Ray>& rays) {
  write_file(path, rays.data(), rays.size() * sizeof(Ray));
}

void write_hits(const std::string& path, const std::vector<Hit>& hits) {
  write_file(path, hits.data(), hits.size() * sizeof(Hit));
}

HostBvh parse_bvh(const std::string& bytes, const std::string& path, const Mesh* mesh) {
  Reader r{path, bytes};
  r.need(sizeof magic, "the magic number");
  if (std::memcmp(bytes.data(), magic, sizeof magic) != 0) r.fail("not a bvhkit .bvh file (bad magic number)");
  r.at = sizeof magic;
  auto version = r.get<std::uint32_t>("the header");
  if (version != 1 && version != bvh_file_version)
    r.fail("unsupported .bvh version " + std::to_string(version) + " (this library reads version " +
           std::to_string(bvh_file_version) + " and 1)");
  r.get<std::uint32_t>("the header");  // the writer's version: informative only
  auto branching = r.get<std::uint32_t>("the header");
  auto layout = r.get<std::uint32_t>("the header");
  auto node_size = r.get<std::uint32_t>("the header");
  bool known = (branching == 2 && layout == layout_binary) ||
               ((branching == 4 || branching == 8) && layout == layout_wide) ||
               (branching == 8 && layout == layout_compressed);
  if (!known || node_size != sizeof(BvhNode))
    r.fail("unsupported layout (branching " + std::to_string(branching) + ", layout " + std::to_string(layout) + ")");
  auto node_count = r.get<std::uint64_t>("the header");
  auto ref_count = r.get<std::uint64_t>("the header");
  HostBvh bvh;
  bvh.width = branching;
  bvh.compressed = layout == layout_compressed;
  bvh.triangle_count = r.get<std::uint32_t>("the header");
  auto hash = r.get<std::uint64_t>("the header");
  bvh.params.max_leaf_size = r.get<std::uint32_t>("the header");
  bvh.params.cost.ct = r.get<float>("the header");
  bvh.params.cost.ci = r.get<float>("the header");
  auto method_length = r.get<std::uint32_t>("the header");
  if (method_length > 64) r.fail("corrupt header (method name of " + std::to_string(method_length) + " bytes)");
  r.need(method_length, "the method name");
  bvh.params.method.assign(bytes.data() + r.at, method_length);
  r.at += method_length;
  if (version >= 2) {
    auto settings_length = r.get<std::uint32_t>("the header");
    if (settings_length > 1024) r.fail("corrupt header (settings of " + std::to_string(settings_length) + " bytes)");
    r.need(settings_length, "the method's settings");
    bvh.params.settings.assign(bytes.data() + r.at, settings_length);
    r.at += settings_length;
  }
  // Sizes are checked against the file before anything is allocated, so a corrupt count cannot ask for
  // terabytes.
  std::size_t remaining = bytes.size() - r.at;
  if (node_count > remaining / sizeof(BvhNode) || ref_count > remaining / 4 ||
      node_count * sizeof(BvhNode) + ref_count * 4 + 8 != remaining)
    r.fail(node_count * sizeof(BvhNode) + ref_count * 4 + 8 > remaining ? "truncated file (fewer nodes or references than the header says)"
                                                                         : "file size does not match the header");
  std::uint64_t expect;
  std::memcpy(&expect, bytes.data() + bytes.size() - 8, 8);
  if (fnv1a(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size() - 8) != expect)
    r.fail("checksum mismatch (corrupt file)");
  bvh.nodes.resize(node_count);
  std::memcpy(bvh.nodes.data(), bytes.data() + r.at, node_count * sizeof(BvhNode));
  r.at += node_count * sizeof(BvhNode);
  bvh.refs.resize(ref_count);
  std::memcpy(bvh.refs.data(), bytes.data() + r.at, ref_count * 4);
  for (std::size_t i = 0; i < bvh.nodes.size(); ++i) {
    const BvhNode& n = bvh.nodes[i];
    bool ok = is_leaf(n)          ? std::uint64_t(n.left) + leaf_count(n) <= ref_count
              : bvh.width == 2 ? n.left < node_count && n.right < node_count
                               : n.right >= 2 && n.right <= bvh.width && std::uint64_t(n.left) + n.right <= node_count;
    if (!ok) r.fail("node " + std::to_string(i) + " points outside the file's node or reference array");
  }
  for (std::uint32_t t : bvh.refs)
    if (t >= bvh.triangle_count) r.fail("reference to triangle " + std::to_string(t) + ", out of range");
  // A valid checksum only guards against accidents: a file from elsewhere gets the whole structure checked.
  if (Validation v = validate_structure(bvh); !v) r.fail("invalid tree: " + v.error);
  if (mesh) {
    if (mesh->triangle_count() != bvh.triangle_count)
      r.fail("built for " + std::to_string(bvh.triangle_count) + " triangles, the scene has " +
             std::to_string(mesh->triangle_count()));
    if (mesh->geometry_hash() != hash) r.fail("built for different geometry (positions hash mismatch)");
  }
  bvh.geometry_hash = hash;
  return bvh;
}

}  // namespace bvhkit
