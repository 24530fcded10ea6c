#pragma once
// Writes one flat-or-nested JSON object, keys in insertion order.
#include <cmath>
#include <cstdio>
#include <string>

#include "bvhkit/version.hpp"

namespace bvhkit::cli {

class Json {
 public:
  Json& key(const std::string& k) {
    sep();
    text_ += quote(k) + ":";
    fresh_ = true;
    return *this;
  }
  Json& value(const std::string& v) { return raw(quote(v)); }
  Json& value(const char* v) { return raw(quote(v)); }
  Json& value(bool v) { return raw(v ? "true" : "false"); }
  Json& value(double v) {
    if (!std::isfinite(v)) return raw("null");
    char b[64];
    std::snprintf(b, sizeof b, "%.9g", v);
    return raw(b);
  }
  Json& value(unsigned long long v) { return raw(std::to_string(v)); }
  Json& value(std::size_t v) { return raw(std::to_string(v)); }
  Json& value(unsigned v) { return raw(std::to_string(v)); }
  Json& value(int v) { return raw(std::to_string(v)); }
  template <class T>
  Json& field(const std::string& k, const T& v) { return key(k).value(v); }
  /// The outermost object starts with the version and source commit of the bvhkit that wrote it.
  Json& begin_object() {
    open('{');
    if (depth_++ == 0) field("bvhkit_version", version_string).field("source_commit", source_commit());
    return *this;
  }
  Json& end_object() {
    --depth_;
    return close('}');
  }
  Json& begin_array() {
    ++depth_;
    return open('[');
  }
  Json& end_array() {
    --depth_;
    return close(']');
  }
  const std::string& str() const { return text_; }

 private:
  static std::string quote(const std::string& s) {
    std::string o = "\"";
    for (char c : s) {
      if (c == '"' || c == '\\') o += '\\', o += c;
      else if (c == '\n') o += "\\n";
      else if ((unsigned char)c < 0x20) { char b[8]; std::snprintf(b, sizeof b, "\\u%04x", c); o += b; }
      else o += c;
    }
    return o + "\"";
  }
  void sep() {
    if (!fresh_) text_ += ",";
    fresh_ = false;
  }
  Json& raw(const std::string& v) {
    sep();
    text_ += v;
    return *this;
  }
  Json& open(char c) {
    sep();
    text_ += c;
    fresh_ = true;
    return *this;
  }
  Json& close(char c) {
    text_ += c;
    fresh_ = false;
    return *this;
  }
  std::string text_;
  bool fresh_ = true;
  int depth_ = 0;
};

}  // namespace bvhkit::cli
