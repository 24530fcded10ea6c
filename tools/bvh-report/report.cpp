#include "report.hpp"

#include <cstdio>

#include "bvhkit/error.hpp"

namespace bvhkit::report {

std::string label(const Cell& cell) { return cell.layout == "bvh2" ? cell.method : cell.method + " " + cell.layout; }

std::map<std::string, double> average_relative(const std::vector<Cell>& cells, const std::string& baseline,
                                               double (*value)(const Cell&), bool same_layout) {
  std::map<std::pair<std::string, std::string>, double> base;  // (scene, layout)
  for (const Cell& c : cells)
    if (c.method == baseline) base[{c.scene, c.layout}] = value(c);
  std::map<std::string, double> sum, count;
  for (const Cell& c : cells) {
    auto b = base.find({c.scene, same_layout ? c.layout : "bvh2"});
    if (b == base.end() || !(b->second > 0)) continue;
    sum[label(c)] += value(c) / b->second;
    count[label(c)] += 1;
  }
  std::map<std::string, double> out;
  for (auto& [method, s] : sum) out[method] = s / count[method];
  return out;
}

std::vector<std::string> pareto_front(const std::vector<Cell>& cells, double (*y)(const Cell&)) {
  auto value = [&](const Cell& c) { return y ? y(c) : c.cost; };
  std::vector<std::string> front;
  for (const Cell& a : cells) {
    bool dominated = false;
    for (const Cell& b : cells)
      dominated |= &a != &b && b.build_ms <= a.build_ms && value(b) <= value(a) &&
                   (b.build_ms < a.build_ms || value(b) < value(a));
    if (!dominated) front.push_back(label(a));
  }
  return front;
}

Variant parse_variant(const std::string& name) {
  std::string valid;
  for (Variant& v : all_variants()) {
    if (v.name == name) return v;
    valid += (valid.empty() ? "" : ", ") + v.name;
  }
  throw Error("unknown method '" + name + "' (valid: " + valid + ")");
}

std::vector<Variant> all_variants() {
  std::vector<Variant> out;
  for (Method m : all_methods()) {
    BuildOptions o;
    o.method = m;
    out.push_back({method_name(m), o});
  }
  for (const char* name : {"prbvh_a", "prbvh_s", "prbvh_s_a"}) {
    BuildOptions o;
    o.method = Method::Prbvh;
    o.prbvh.anneal = std::string(name).find("_a") != std::string::npos;
    o.prbvh.base = std::string(name).find("_s") != std::string::npos ? Method::Sbvh : Method::Lbvh;
    out.push_back({name, o});
  }
  return out;
}

std::map<std::string, double> average_reordering_gain(const std::vector<Cell>& cells, const std::string& type) {
  std::map<std::string, double> sum, count;
  for (const Cell& c : cells) {
    auto on = c.mrays_reordered.find(type);
    auto off = c.mrays.find(type);
    if (on == c.mrays_reordered.end() || off == c.mrays.end() || !(off->second > 0)) continue;
    sum[label(c)] += on->second / off->second;
    count[label(c)] += 1;
  }
  std::map<std::string, double> out;
  for (auto& [l, s] : sum) out[l] = s / count[l];
  return out;
}

std::string fmt(const char* format, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string xml_escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

double time_to_image_ms(const Cell& cell, double rays) {
  return cell.build_ms + (cell.rays > 0 ? rays * cell.trace_ms / cell.rays : 0);
}

}  // namespace bvhkit::report
