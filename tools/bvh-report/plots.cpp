#include "plots.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>

#include "../common/cli.hpp"
#include "bvhkit/error.hpp"

namespace bvhkit::report {

namespace {

// A tick's text: as few digits as the step needs; large values in k and M (1e+06 reads badly).
std::string tick_text(double v) {
  if (v == 0) return "0";
  if (std::fabs(v) >= 1e6) return fmt("%g", v / 1e6) + "M";
  if (std::fabs(v) >= 1e5) return fmt("%g", v / 1e3) + "k";
  return fmt("%g", v);
}

}  // namespace

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!(hi > lo)) return {lo};
  double raw = (hi - lo) / std::max(1, target - 1), p = std::pow(10.0, std::floor(std::log10(raw))), step = p;
  for (double f : {1.0, 2.0, 5.0, 10.0})
    if (f * p >= raw) {
      step = f * p;
      break;
    }
  std::vector<double> out;
  const double first = std::floor(lo / step + 1e-9), last = std::ceil(hi / step - 1e-9);
  for (double k = first; k <= last; ++k) out.push_back(std::fabs(k) < 0.5 ? 0 : k * step);
  return out;
}

std::vector<double> log_ticks(double lo, double hi) {
  std::vector<double> out;
  const bool fine = std::log10(hi / lo) < 2;
  for (double e = std::floor(std::log10(lo)); e <= std::ceil(std::log10(hi)); ++e)
    for (double f : {1.0, 2.0, 5.0}) {
      if (f != 1 && !fine) continue;
      double v = f * std::pow(10.0, e);
      if (v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9)) out.push_back(v);
    }
  return out;
}

std::vector<std::pair<double, double>> place_labels(const std::vector<std::pair<double, double>>& points,
                                                    const std::vector<std::string>& labels, double width, double height,
                                                    double char_width, double text_height) {
  std::vector<LabelBox> placed;
  std::vector<std::pair<double, double>> out;
  auto overlap = [](const LabelBox& a, const LabelBox& b) {
    double w = std::min(a.x1, b.x1) - std::max(a.x0, b.x0), h = std::min(a.y1, b.y1) - std::max(a.y0, b.y0);
    return w > 0 && h > 0 ? w * h : 0.0;
  };
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto [px, py] = points[i];
    const double tw = char_width * double(labels[i].size());
    // text origins (left, baseline): right, left, above, below, then the diagonals further out
    const std::pair<double, double> candidates[] = {{px + 7, py + 4},           {px - 7 - tw, py + 4},
                                                    {px - tw / 2, py - 7},      {px - tw / 2, py + 7 + text_height},
                                                    {px + 7, py - 8},           {px + 7, py + 14},
                                                    {px - 7 - tw, py - 8},      {px - 7 - tw, py + 14}};
    double best = INFINITY;
    std::pair<double, double> at = candidates[0];
    for (const auto& [x, y] : candidates) {
      LabelBox box{x, y - text_height, x + tw, y + 2};
      double cost = 0;
      if (box.x0 < 0 || box.y0 < 0 || box.x1 > width || box.y1 > height) cost += 1e6;  // off the canvas
      for (const LabelBox& b : placed) cost += overlap(box, b);
      for (std::size_t j = 0; j < points.size(); ++j)
        cost += overlap(box, LabelBox{points[j].first - 4, points[j].second - 4, points[j].first + 4, points[j].second + 4});
      if (cost < best) {
        best = cost;
        at = {x, y};
      }
      if (cost == 0) break;
    }
    placed.push_back(LabelBox{at.first, at.second - text_height, at.first + tw, at.second + 2});
    out.push_back(at);
  }
  return out;
}

namespace {

struct Point {
  std::string label;
  double x, y;
  bool reference;
};

// A plot's canvas: white background, title, grid lines with their tick texts on both axes, the frame and
// the axis labels; X and Y map values to the canvas.
void plot_frame(std::ostringstream& out, const std::string& title, double W, double H, double m, double w, double h,
                const std::vector<double>& xt, const std::vector<double>& yt, const std::function<double(double)>& X,
                const std::function<double(double)>& Y, const std::string& x_label, const std::string& y_label) {
  out << "<svg xmlns='http://www.w3.org/2000/svg' width='" << W << "' height='" << H
      << "' font-family='sans-serif' font-size='11'>\n<rect width='100%' height='100%' fill='white'/>\n"
      << "<text x='" << m << "' y='22' font-size='13'>" << xml_escape(title) << "</text>\n";
  for (double v : xt)
    out << "<line x1='" << X(v) << "' y1='" << m << "' x2='" << X(v) << "' y2='" << m + h << "' stroke='#e4e4e4'/>"
        << "<text x='" << X(v) << "' y='" << m + h + 15 << "' text-anchor='middle'>" << tick_text(v) << "</text>\n";
  for (double v : yt)
    out << "<line x1='" << m << "' y1='" << Y(v) << "' x2='" << m + w << "' y2='" << Y(v) << "' stroke='#e4e4e4'/>"
        << "<text x='" << m - 6 << "' y='" << Y(v) + 4 << "' text-anchor='end'>" << tick_text(v) << "</text>\n";
  out << "<rect x='" << m << "' y='" << m << "' width='" << w << "' height='" << h << "' fill='none' stroke='black'/>\n"
      << "<text x='" << m + w / 2 << "' y='" << H - 18 << "' text-anchor='middle'>" << xml_escape(x_label) << "</text>\n"
      << "<text x='8' y='" << m - 10 << "'>" << xml_escape(y_label) << "</text>\n";
}

// SAH cost against build time (log scale), one labelled point per binary tree and per Embree build.
std::string cost_plot(const std::string& title, const std::vector<Point>& pts) {
  double x0 = INFINITY, x1 = 0, y0 = INFINITY, y1 = -INFINITY;
  for (const auto& p : pts) {
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  // a margin around the points, then out to the round ticks
  x0 /= 1.3, x1 *= 1.3;
  double pad = std::max(0.05 * (y1 - y0), 1e-3);
  std::vector<double> yt = nice_ticks(y0 - pad, y1 + pad, 8), xt = log_ticks(x0, x1);
  y0 = yt.front(), y1 = yt.back();
  const double m = 64, w = 600, h = 380, W = w + 2 * m, H = h + 2 * m;
  auto X = [&](double v) { return m + (std::log10(v) - std::log10(x0)) / (std::log10(x1) - std::log10(x0)) * w; };
  auto Y = [&](double v) { return m + h - (v - y0) / (y1 - y0) * h; };
  std::ostringstream out;
  plot_frame(out, title, W, H, m, w, h, xt, yt, X, Y, "build time (ms, log scale)", "SAH cost");
  std::vector<std::pair<double, double>> xy;
  std::vector<std::string> labels;
  for (const auto& p : pts) {
    xy.push_back({X(p.x), Y(p.y)});
    labels.push_back(p.label);
  }
  std::vector<std::pair<double, double>> at = place_labels(xy, labels, W, H);
  for (std::size_t i = 0; i < pts.size(); ++i)
    out << "<circle cx='" << xy[i].first << "' cy='" << xy[i].second << "' r='4' fill='"
        << (pts[i].reference ? "gray" : "steelblue") << "'/><text x='" << at[i].first << "' y='" << at[i].second << "'>"
        << xml_escape(labels[i]) << "</text>\n";
  out << "</svg>\n";
  return out.str();
}

struct Panel {
  std::string name;
  std::vector<std::string> categories;
  std::vector<std::vector<double>> values;  // [series][category]; 0 or missing: no bar
};

// Grouped bars, one panel per layout stacked on one scale: one group per category, one bar per series.
std::string bar_chart(const std::string& title, const std::string& y_label, const std::vector<std::string>& series,
                      const std::vector<Panel>& panels, double reference_line) {
  static const char* colours[] = {"steelblue", "darkorange", "seagreen", "firebrick"};
  double top = reference_line;
  std::size_t most = 1;
  for (const Panel& p : panels) {
    most = std::max(most, p.categories.size());
    for (const auto& v : p.values)
      for (double x : v) top = std::max(top, x);
  }
  std::vector<double> ticks = nice_ticks(0, top > 0 ? top * 1.02 : 1, 6);
  top = ticks.back();
  const double m = 64, ph = 170, gap = 75, bar = 11, group = bar * double(series.size()) + 14;
  const double w = std::max(420.0, group * double(most)), W = w + 2 * m + 100, H = m + panels.size() * (ph + gap) + 10;
  std::ostringstream out;
  out << "<svg xmlns='http://www.w3.org/2000/svg' width='" << W << "' height='" << H
      << "' font-family='sans-serif' font-size='10'>\n<rect width='100%' height='100%' fill='white'/>\n"
      << "<text x='" << m << "' y='22' font-size='13'>" << xml_escape(title) << "</text>\n";
  for (std::size_t k = 0; k < series.size(); ++k)
    out << "<rect x='" << m + w + 12 << "' y='" << m + 14 * k << "' width='10' height='10' fill='" << colours[k % 4]
        << "'/><text x='" << m + w + 26 << "' y='" << m + 9 + 14 * k << "'>" << xml_escape(series[k]) << "</text>\n";
  for (std::size_t pi = 0; pi < panels.size(); ++pi) {
    const Panel& p = panels[pi];
    const double y0 = m + pi * (ph + gap);  // the panel's top
    auto Y = [&](double v) { return y0 + ph - v / top * ph; };
    out << "<text x='" << m << "' y='" << y0 - 6 << "' font-size='11' font-weight='bold'>" << xml_escape(p.name) << "</text>\n";
    for (double v : ticks)
      out << "<line x1='" << m << "' y1='" << Y(v) << "' x2='" << m + w << "' y2='" << Y(v) << "' stroke='#e4e4e4'/>"
          << "<text x='" << m - 6 << "' y='" << Y(v) + 3 << "' text-anchor='end'>" << tick_text(v) << "</text>\n";
    out << "<text x='" << 8 << "' y='" << y0 + ph / 2 << "' transform='rotate(-90 8 " << y0 + ph / 2
        << ")' text-anchor='middle'>" << xml_escape(y_label) << "</text>\n";
    if (reference_line > 0)
      out << "<line x1='" << m << "' y1='" << Y(reference_line) << "' x2='" << m + w << "' y2='" << Y(reference_line)
          << "' stroke='gray' stroke-dasharray='4'/>\n";
    for (std::size_t c = 0; c < p.categories.size(); ++c) {
      const double gx = m + c * group;
      for (std::size_t k = 0; k < series.size(); ++k) {
        double v = c < p.values[k].size() ? p.values[k][c] : 0;
        if (!(v > 0)) continue;
        out << "<rect x='" << gx + 7 + bar * k << "' y='" << Y(v) << "' width='" << bar - 1 << "' height='" << Y(0) - Y(v)
            << "' fill='" << colours[k % 4] << "'><title>" << xml_escape(p.categories[c] + " " + series[k]) << ": "
            << fmt("%.3g", v) << "</title></rect>\n";
      }
      out << "<text transform='translate(" << gx + group / 2 << "," << y0 + ph + 10 << ") rotate(40)'>"
          << xml_escape(p.categories[c]) << "</text>\n";
    }
    out << "<line x1='" << m << "' y1='" << Y(0) << "' x2='" << m + w << "' y2='" << Y(0) << "' stroke='black'/>\n";
  }
  out << "</svg>\n";
  return out.str();
}

void write_file(const std::string& path, const std::string& text) {
  cli::FileOutput out(path);
  out << text;
  out.commit();
}

}  // namespace

void write_scene_plots(const std::string& dir, const std::string& scene, const std::vector<Cell>& cells,
                       const std::vector<EmbreeBuild>& embree) {
  std::vector<Point> pts;
  for (const auto& c : cells)
    if (c.layout == "bvh2" && c.build_ms > 0) pts.push_back({c.method, c.build_ms, c.cost, false});
  for (const auto& e : embree)
    if (e.commit_ms > 0) pts.push_back({"embree " + e.quality, e.commit_ms, e.cost, true});
  if (!pts.empty()) write_file(dir + "/cost_vs_build_time_" + scene + ".svg", cost_plot(scene + ": SAH cost against build time", pts));
  // one panel per layout, in the report's order, each holding every method once
  std::vector<Panel> speed, gain;
  const char* types[] = {"primary", "shadow", "diffuse"};
  for (const char* layout : {"bvh2", "bvh4", "bvh8", "cbvh8"}) {
    Panel s{layout, {}, std::vector<std::vector<double>>(4)}, g{layout, {}, std::vector<std::vector<double>>(3)};
    for (const auto& c : cells) {
      if (c.layout != layout) continue;
      s.categories.push_back(c.method);
      g.categories.push_back(c.method);
      for (int k = 0; k < 3; ++k) s.values[k].push_back(c.mrays.count(types[k]) ? c.mrays.at(types[k]) : 0);
      s.values[3].push_back(c.render_mrays);
      for (int k = 0; k < 2; ++k) {
        const char* t = types[k + 1];
        g.values[k].push_back(c.mrays_reordered.count(t) && c.mrays.count(t) && c.mrays.at(t) > 0 ? c.mrays_reordered.at(t) / c.mrays.at(t) : 0);
      }
      g.values[2].push_back(c.render_mrays > 0 ? c.render_mrays_reordered / c.render_mrays : 0);
    }
    if (!s.categories.empty()) {
      speed.push_back(s);
      gain.push_back(g);
    }
  }
  if (speed.empty()) return;
  write_file(dir + "/speed_" + scene + ".svg",
             bar_chart(scene + ": Mrays/s per ray type, one panel per layout", "Mrays/s", {"primary", "shadow", "diffuse", "path tracer"}, speed, 0));
  write_file(dir + "/reordering_" + scene + ".svg",
             bar_chart(scene + ": ray reordering, speed on / off (dashed: 1)", "speed-up", {"shadow", "diffuse", "path tracer"}, gain, 1.0));
}

namespace {

// y against x, both log scale, one polyline with labelled end per series (in the order given).
std::string loglog_plot(const std::string& title, const std::string& x_label, const std::string& y_label,
                        const std::vector<std::pair<std::string, std::vector<std::pair<double, double>>>>& series) {
  double x0 = INFINITY, x1 = 0, y0 = INFINITY, y1 = 0;
  for (const auto& [name, pts] : series)
    for (auto [x, y] : pts)
      if (x > 0 && y > 0) x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
  if (!(x1 > 0) || !(y1 > 0)) return "";
  x0 /= 1.2, x1 *= 1.6, y0 /= 1.3, y1 *= 1.3;  // room for the end labels on the right
  std::vector<double> xt = log_ticks(x0, x1), yt = log_ticks(y0, y1);
  const double m = 70, w = 600, h = 400, W = w + 2 * m + 60, H = h + 2 * m;
  auto X = [&](double v) { return m + (std::log10(v) - std::log10(x0)) / (std::log10(x1) - std::log10(x0)) * w; };
  auto Y = [&](double v) { return m + h - (std::log10(v) - std::log10(y0)) / (std::log10(y1) - std::log10(y0)) * h; };
  const char* colours[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                           "#bcbd22", "#17becf", "#393b79", "#637939"};
  std::ostringstream out;
  plot_frame(out, title, W, H, m, w, h, xt, yt, X, Y, x_label, y_label);
  std::vector<std::pair<double, double>> ends;
  std::vector<std::string> labels;
  for (std::size_t k = 0; k < series.size(); ++k) {
    std::vector<std::pair<double, double>> pts = series[k].second;
    std::sort(pts.begin(), pts.end());
    std::string path;
    for (auto [x, y] : pts) {
      if (!(x > 0 && y > 0)) continue;
      path += (path.empty() ? "M" : " L") + fmt("%.1f", X(x)) + "," + fmt("%.1f", Y(y));
      out << "<circle cx='" << X(x) << "' cy='" << Y(y) << "' r='2.5' fill='" << colours[k % 12] << "'/>";
    }
    if (path.empty()) continue;
    const bool reference = series[k].first.rfind("embree", 0) == 0;
    out << "<path d='" << path << "' fill='none' stroke='" << colours[k % 12] << "' stroke-width='1.5'"
        << (reference ? " stroke-dasharray='5,3'" : "") << "/>\n";
    ends.push_back({X(pts.back().first), Y(pts.back().second)});
    labels.push_back(series[k].first);
  }
  std::vector<std::pair<double, double>> at = place_labels(ends, labels, W, H);
  for (std::size_t i = 0; i < ends.size(); ++i)
    out << "<text x='" << at[i].first << "' y='" << at[i].second << "'>" << xml_escape(labels[i]) << "</text>\n";
  out << "</svg>\n";
  return out.str();
}

}  // namespace

void write_scaling_plots(const std::string& dir, const std::vector<ScalingRow>& rows) {
  std::vector<std::string> methods;
  for (const auto& r : rows)
    if (std::find(methods.begin(), methods.end(), r.method) == methods.end()) methods.push_back(r.method);
  std::vector<std::pair<std::string, std::vector<std::pair<double, double>>>> time, memory;
  for (const std::string& m : methods) {
    time.push_back({m, {}});
    memory.push_back({m, {}});
    for (const auto& r : rows)
      if (r.method == m) {
        time.back().second.push_back({r.triangles, r.build_ms});
        memory.back().second.push_back({r.triangles, r.peak_bytes / 1e6});
      }
  }
  const std::string scene = rows.empty() ? "" : rows.front().scene;
  write_file(dir + "/scaling_time.svg", loglog_plot(scene + " tiled K x K: build time against triangles",
                                                    "triangles (log scale)", "build time (ms, log scale)", time));
  write_file(dir + "/scaling_memory.svg",
             loglog_plot(scene + " tiled K x K: peak memory against triangles", "triangles (log scale)",
                         "peak memory (MB, log scale; bvhkit: device buffers; Embree: its own)", memory));
}

namespace {
std::vector<std::vector<std::string>> read_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open the file");
  std::vector<std::vector<std::string>> rows;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> f;
    std::stringstream row(line);
    for (std::string x; std::getline(row, x, ',');) f.push_back(x);
    rows.push_back(f);
  }
  if (rows.empty()) throw Error(path + ": empty");
  rows.erase(rows.begin());  // the header
  return rows;
}
double number(const std::string& s, const std::string& where) {
  try {
    return std::stod(s);
  } catch (const std::exception&) {
    throw Error(where + ": '" + s + "' is not a number");
  }
}
}  // namespace

std::vector<ScalingRow> read_scaling(const std::string& dir) {
  std::vector<ScalingRow> rows;
  if (!std::ifstream(dir + "/scaling.csv")) return rows;
  for (const auto& f : read_csv(dir + "/scaling.csv")) {
    if (f.size() < 8) throw Error(dir + "/scaling.csv: a row with " + std::to_string(f.size()) + " fields, 8 expected");
    const std::string where = dir + "/scaling.csv " + f[0] + " " + f[1] + " " + f[3];
    ScalingRow r;
    r.scene = f[0], r.tiles = std::uint32_t(number(f[1], where)), r.triangles = number(f[2], where), r.method = f[3];
    r.build_ms = number(f[4], where), r.peak_bytes = number(f[5], where), r.cost = number(f[6], where);
    r.valid = f[7] == "1";
    r.warm = f.size() > 8 && f[8] == "1";
    rows.push_back(r);
  }
  return rows;
}

void read_report(const std::string& dir, std::vector<Cell>& cells, std::vector<EmbreeBuild>& embree) {
  cells.clear();
  embree.clear();
  std::map<std::string, std::size_t> at;  // "scene,method,layout" -> cell
  for (const auto& b : read_csv(dir + "/builds.csv")) {
    if (b.size() < 10) throw Error(dir + "/builds.csv: a row with " + std::to_string(b.size()) + " fields, 10 expected");
    Cell c;
    c.scene = b[0], c.method = b[1], c.layout = b[2];
    const std::string where = dir + "/builds.csv " + b[0] + " " + b[1] + " " + b[2];
    c.build_ms = number(b[3], where), c.collapse_ms = number(b[4], where), c.cost = number(b[5], where);
    c.trace_ms = number(b[6], where), c.rays = number(b[7], where);
    c.render_mrays = number(b[8], where), c.render_mrays_reordered = number(b[9], where);
    at[b[0] + "," + b[1] + "," + b[2]] = cells.size();
    cells.push_back(c);
  }
  for (const auto& t : read_csv(dir + "/traces.csv")) {
    if (t.size() < 8) throw Error(dir + "/traces.csv: a row with " + std::to_string(t.size()) + " fields");
    auto it = at.find(t[0] + "," + t[1] + "," + t[2]);
    if (it == at.end()) continue;
    (t[4] == "on" ? cells[it->second].mrays_reordered : cells[it->second].mrays)[t[3]] = number(t[7], dir + "/traces.csv");
  }
  std::map<std::string, std::size_t> builds;  // "scene,quality" -> embree entry
  for (const auto& e : read_csv(dir + "/embree.csv")) {
    if (e.size() < 4 || e[1] != "build") continue;
    std::size_t us = e[2].rfind('_', e[2].rfind('_') - 1);  // "<quality>_commit_ms" or "<quality>_sah_cost"
    if (us == std::string::npos) continue;
    std::string quality = e[2].substr(0, us), what = e[2].substr(us + 1), key = e[0] + "," + quality;
    if (!builds.count(key)) {
      builds[key] = embree.size();
      embree.push_back({e[0], quality, 0, 0});
    }
    (what == "commit_ms" ? embree[builds[key]].commit_ms : embree[builds[key]].cost) = number(e[3], dir + "/embree.csv");
  }
}

}  // namespace bvhkit::report
