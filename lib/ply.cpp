// PLY (Stanford polygon files), ascii and binary little or big endian: the vertex element's x, y and z (any
// numeric type; other vertex properties skipped), the face element's vertex_indices (or vertex_index)
// list with a count and indices of any integer type, polygons split as fans from their first vertex, faces
// in file order; every other element and property is skipped. Debian packages no PLY reader, so this
// small one is bvhkit's own.
#include <cmath>
#include <cstring>
#include <sstream>

#include "bvhkit/error.hpp"
#include "scene_formats.hpp"

namespace bvhkit::detail {

namespace {

enum class Type { Int8, Uint8, Int16, Uint16, Int32, Uint32, Float32, Float64 };

struct Property {
  std::string name;
  Type type = Type::Float32;
  bool list = false;
  Type count_type = Type::Uint8;  // a list's count
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;
};

std::size_t size_of(Type t) {
  switch (t) {
    case Type::Int8: case Type::Uint8: return 1;
    case Type::Int16: case Type::Uint16: return 2;
    case Type::Int32: case Type::Uint32: case Type::Float32: return 4;
    default: return 8;
  }
}

bool is_integer(Type t) { return t != Type::Float32 && t != Type::Float64; }

struct PlyReader {
  const std::string& bytes;
  const std::string& name;
  enum class Format { Ascii, Little, Big } format = Format::Ascii;
  std::size_t at = 0;

  [[noreturn]] void fail(const std::string& what) const { throw Error(name + ": " + what); }

  static bool type_of(const std::string& s, Type& t) {
    static const struct { const char* name; Type type; } names[] = {
        {"char", Type::Int8},     {"int8", Type::Int8},     {"uchar", Type::Uint8},   {"uint8", Type::Uint8},
        {"short", Type::Int16},   {"int16", Type::Int16},   {"ushort", Type::Uint16}, {"uint16", Type::Uint16},
        {"int", Type::Int32},     {"int32", Type::Int32},   {"uint", Type::Uint32},   {"uint32", Type::Uint32},
        {"float", Type::Float32}, {"float32", Type::Float32}, {"double", Type::Float64}, {"float64", Type::Float64}};
    for (const auto& n : names)
      if (s == n.name) {
        t = n.type;
        return true;
      }
    return false;
  }

  std::vector<Element> header() {
    std::vector<Element> elements;
    bool has_format = false;
    for (std::size_t line_number = 1;; ++line_number) {
      std::size_t end = bytes.find('\n', at);
      if (end == std::string::npos) fail("the header has no end_header line");
      std::string line = bytes.substr(at, end - at);
      at = end + 1;
      if (!line.empty() && line.back() == '\r') line.pop_back();
      std::istringstream in(line);
      std::string word;
      in >> word;
      const std::string where = "header line " + std::to_string(line_number);
      if (line_number == 1) {
        if (word != "ply") fail("not a PLY file");
        continue;
      }
      if (word == "end_header") break;
      if (word.empty() || word == "comment" || word == "obj_info") continue;
      if (word == "format") {
        std::string f, version;
        in >> f >> version;
        if (f == "ascii") format = Format::Ascii;
        else if (f == "binary_little_endian") format = Format::Little;
        else if (f == "binary_big_endian") format = Format::Big;
        else fail(where + ": unknown format '" + f + "'");
        if (version != "1.0") fail(where + ": PLY version '" + version + "', only 1.0 is known");
        has_format = true;
      } else if (word == "element") {
        Element e;
        long long count = -1;
        in >> e.name >> count;
        if (!in || count < 0) fail(where + ": an element needs a name and a count");
        e.count = std::uint64_t(count);
        elements.push_back(e);
      } else if (word == "property") {
        if (elements.empty()) fail(where + ": a property before any element");
        Property p;
        std::string t;
        in >> t;
        if (t == "list") {
          std::string ct, it;
          in >> ct >> it >> p.name;
          p.list = true;
          if (!type_of(ct, p.count_type) || !type_of(it, p.type) || !is_integer(p.count_type))
            fail(where + ": a list property needs an integer count type and an item type");
        } else {
          in >> p.name;
          if (!type_of(t, p.type)) fail(where + ": unknown property type '" + t + "'");
        }
        if (p.name.empty()) fail(where + ": a property without a name");
        elements.back().properties.push_back(p);
      } else {
        fail(where + ": unknown keyword '" + word + "'");
      }
    }
    if (!has_format) fail("the header has no format line");
    return elements;
  }

  // The next value as a double (ascii: the next whitespace-separated token).
  double value(Type t) {
    if (format == Format::Ascii) {
      while (at < bytes.size() && std::isspace(static_cast<unsigned char>(bytes[at]))) ++at;
      if (at >= bytes.size()) fail("the data ends early");
      const char* begin = bytes.c_str() + at;
      char* end = nullptr;
      double v = std::strtod(begin, &end);
      if (end == begin) fail("a value that is not a number at byte " + std::to_string(at));
      at += std::size_t(end - begin);
      return v;
    }
    const std::size_t n = size_of(t);
    if (bytes.size() - at < n) fail("the data ends early");
    unsigned char b[8];
    std::memcpy(b, bytes.data() + at, n);
    at += n;
    if (format == Format::Big)
      for (std::size_t i = 0; i < n / 2; ++i) std::swap(b[i], b[n - 1 - i]);
    switch (t) {
      case Type::Int8: { std::int8_t v; std::memcpy(&v, b, 1); return v; }
      case Type::Uint8: return b[0];
      case Type::Int16: { std::int16_t v; std::memcpy(&v, b, 2); return v; }
      case Type::Uint16: { std::uint16_t v; std::memcpy(&v, b, 2); return v; }
      case Type::Int32: { std::int32_t v; std::memcpy(&v, b, 4); return v; }
      case Type::Uint32: { std::uint32_t v; std::memcpy(&v, b, 4); return v; }
      case Type::Float32: { float v; std::memcpy(&v, b, 4); return v; }
      default: { double v; std::memcpy(&v, b, 8); return v; }
    }
  }
};

int find(const Element& e, std::initializer_list<const char*> names) {
  for (std::size_t i = 0; i < e.properties.size(); ++i)
    for (const char* n : names)
      if (e.properties[i].name == n) return int(i);
  return -1;
}

}  // namespace

Scene load_ply(const std::string& bytes, const std::string& name, const LoadOptions&) {
  PlyReader r{bytes, name};
  std::vector<Element> elements = r.header();
  Scene scene;
  Mesh& mesh = scene.mesh;
  std::uint64_t vertices = 0;
  bool seen_vertices = false;
  std::vector<std::uint32_t> polygon;
  for (const Element& e : elements) {
    // Every element takes at least a byte per value: a count beyond the file's size is refused at once.
    if (e.count > bytes.size() - r.at) r.fail("element '" + e.name + "' declares " + std::to_string(e.count) + " entries, more than the file holds");
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    const int x = is_vertex ? find(e, {"x"}) : -1, y = is_vertex ? find(e, {"y"}) : -1, z = is_vertex ? find(e, {"z"}) : -1;
    const int list = is_face ? find(e, {"vertex_indices", "vertex_index"}) : -1;
    if (is_vertex && (x < 0 || y < 0 || z < 0)) r.fail("the vertex element has no x, y and z properties");
    if (is_vertex && (e.properties[x].list || e.properties[y].list || e.properties[z].list)) r.fail("vertex x, y and z must not be lists");
    if (is_face && (list < 0 || !e.properties[list].list || !is_integer(e.properties[list].type)))
      r.fail("the face element has no integer list vertex_indices");
    if (is_face && !seen_vertices) r.fail("the face element comes before the vertex element");
    if (is_vertex) {
      if (e.count > 0xffffffffu) r.fail("more than 2^32 - 1 vertices");
      vertices = e.count;
      seen_vertices = true;
      mesh.positions.reserve(3 * e.count);
    }
    for (std::uint64_t i = 0; i < e.count; ++i) {
      float xyz[3] = {0, 0, 0};
      for (std::size_t p = 0; p < e.properties.size(); ++p) {
        const Property& prop = e.properties[p];
        if (prop.list) {
          double n = r.value(prop.count_type);
          if (n < 0 || n != std::floor(n) || n > double(bytes.size())) r.fail(e.name + " " + std::to_string(i) + ": a bad list count");
          if (int(p) == list) polygon.clear();
          for (std::size_t k = 0; k < std::size_t(n); ++k) {
            double v = r.value(prop.type);
            if (int(p) != list) continue;
            if (v < 0 || v >= double(vertices) || v != std::floor(v))
              r.fail("face " + std::to_string(i) + " names vertex " + std::to_string(v) + " of " + std::to_string(vertices));
            polygon.push_back(std::uint32_t(v));
          }
          if (int(p) == list) add_fan(mesh.indices, polygon.data(), polygon.size());
        } else {
          double v = r.value(prop.type);
          int k = int(p) == x ? 0 : int(p) == y ? 1 : int(p) == z ? 2 : -1;
          if (k >= 0) {
            if (!std::isfinite(v)) r.fail("vertex " + std::to_string(i) + " has a non-finite position");
            xyz[k] = float(v);
          }
        }
      }
      if (is_vertex) mesh.positions.insert(mesh.positions.end(), xyz, xyz + 3);
    }
  }
  return scene;
}

}  // namespace bvhkit::detail
