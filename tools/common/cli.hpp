#pragma once
// A small argument parser shared by the tools: options declared once give parsing, checking and --help.
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <stdexcept>
#include <string>

#include "bvhkit/io.hpp"
#include "bvhkit/parse.hpp"
#include "bvhkit/scene.hpp"
#include <vector>

#include "bvhkit/version.hpp"

namespace bvhkit::cli {

/// Exit codes of every tool.
enum Exit { ok = 0, failure = 1, usage_error = 2 };

class Parser {
 public:
  Parser(std::string usage, std::string about) : usage_(std::move(usage)), about_(std::move(about)) {}

  void flag(const std::string& names, const std::string& help, bool& target) {
    options_.push_back({names, "", help, [&target](const std::string&) { target = true; }, false});
  }
  void option(const std::string& names, const std::string& arg, const std::string& help,
              std::function<void(const std::string&)> set) {
    options_.push_back({names, arg, help, std::move(set), true});
  }
  void positional(const std::string& name, std::string& target) { positionals_.push_back({name, &target}); }
  /// A flag that acts at once when parsed (e.g. prints a list and exits).
  void action(const std::string& names, const std::string& help, std::function<void()> act) {
    options_.push_back({names, "", help, [act](const std::string&) { act(); }, false});
  }

  /// Parses argv; prints help and exits 0 on --help; prints the problem and exits 2 on a usage error.
  void parse(int argc, char** argv) {
    // Past a file-size limit a write fails (and is reported, the earlier file kept) instead of killing us.
    std::signal(SIGXFSZ, SIG_IGN);
    std::size_t next_positional = 0;
    for (int i = 1; i < argc; ++i) {
      std::string a = argv[i];
      if (a == "-h" || a == "--help") {
        print_help();
        std::exit(ok);
      }
      if (a == "--version") {
        std::printf("%s (bvhkit %s, commit %s)\n", usage_.substr(0, usage_.find(' ')).c_str(), version_string, source_commit());
        std::exit(ok);
      }
      if (a.size() > 1 && a[0] == '-') {
        // --opt=value as well as --opt value
        std::size_t eq = a.rfind("--", 0) == 0 ? a.find('=') : std::string::npos;
        std::string value;
        if (eq != std::string::npos) {
          value = a.substr(eq + 1);
          a = a.substr(0, eq);
        }
        const Option* o = find(a);
        if (!o) fail("unknown option '" + a + "'");
        if (!o->takes_value && eq != std::string::npos) fail("option " + a + " takes no value");
        if (o->takes_value && eq == std::string::npos) {
          if (i + 1 >= argc) fail("option " + a + " needs a value (" + o->arg + ")");
          value = argv[++i];
        }
        try {
          o->set(value);
        } catch (const std::exception& e) {
          fail("bad value for " + a + ": " + e.what());
        }
        continue;
      }
      if (next_positional >= positionals_.size()) fail("unexpected argument '" + a + "'");
      *positionals_[next_positional++].target = a;
    }
    if (next_positional < positionals_.size()) fail("missing " + positionals_[next_positional].name);
  }

  [[noreturn]] void fail(const std::string& what) const {
    std::fprintf(stderr, "error: %s\nusage: %s\n(try --help)\n", what.c_str(), usage_.c_str());
    std::exit(usage_error);
  }

 private:
  struct Option {
    std::string names, arg, help;
    std::function<void(const std::string&)> set;
    bool takes_value;
  };
  struct Positional {
    std::string name;
    std::string* target;
  };
  const Option* find(const std::string& a) const {
    for (const auto& o : options_) {
      std::size_t start = 0;
      while (start <= o.names.size()) {
        std::size_t end = o.names.find(',', start);
        if (end == std::string::npos) end = o.names.size();
        if (o.names.substr(start, end - start) == a) return &o;
        start = end + 1;
      }
    }
    return nullptr;
  }
  void print_help() const {
    std::printf("usage: %s\n\n%s\n\noptions:\n", usage_.c_str(), about_.c_str());
    for (const auto& o : options_) {
      std::string left = "  " + o.names + (o.takes_value ? " " + o.arg : "");
      std::printf("%-28s %s\n", left.c_str(), o.help.c_str());
    }
    std::printf("  %-26s %s\n", "-h,--help", "show this help");
    std::printf("  %-26s %s\n", "--version", "show the version");
  }
  std::string usage_, about_;
  std::vector<Option> options_;
  std::vector<Positional> positionals_;
};

/// Every tool's device options: --device SPEC (into `spec`, for Context(spec): "" is $BVHKIT_DEVICE, then
/// the default rule) and --list-devices (prints them, exits 0).
void device_options(Parser& p, std::string& spec);

/// Text output for a file, written atomically by commit() (bvhkit::replace_file): a failed write leaves
/// the earlier file as it was.
class FileOutput : public std::ostringstream {
 public:
  explicit FileOutput(std::string path) : path_(std::move(path)) {}
  void commit() { replace_file(path_, str()); }

 private:
  std::string path_;
};

/// A progress line on stderr, only when a person watches it (a terminal).
void progress(const std::string& what);

/// A line for the human output when the loader supplied default views (Scene::default_cameras and
/// default_light), else "".
std::string default_views_note(const Scene& scene);
/// Resolves a scene argument: an existing path as given, else a name in bvhkit::scene_dir()
/// ("crytek_sponza" or "crytek_sponza.glb"). glTF, OBJ and PLY files alike (load_scene).
std::string resolve_scene(const std::string& arg);

/// A scene argument of the form "grid:N" is a procedural flat N x N grid of quads (2 N^2 triangles, for
/// scale tests such as 10M triangles: grid:2237); "tile:NAME:K" is K x K copies of scene NAME on a grid in
/// its ground plane (scenes::tile; tile:crytek_sponza:3 has sponza_grid_3x3's shape); anything else is
/// loaded as a file (resolve_scene). Materials only when `options` asks (the builders need none).
Scene load_scene_arg(const std::string& arg, std::string& name, const LoadOptions& options = LoadOptions{false});

}  // namespace bvhkit::cli
