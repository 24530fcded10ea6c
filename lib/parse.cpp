#include "bvhkit/parse.hpp"

#include <cctype>
#include <cerrno>
#include <cstdlib>

#include "bvhkit/error.hpp"

namespace bvhkit {

std::uint32_t parse_uint32(const std::string& text) {
  const char* s = text.c_str();
  char* end = nullptr;
  errno = 0;
  unsigned long long v = text.empty() || text[0] < '0' || text[0] > '9' ? 0 : std::strtoull(s, &end, 10);
  if (!end || *end != '\0') throw Error("not a non-negative integer: '" + text + "'");
  if (errno == ERANGE || v > 0xFFFFFFFFull) throw Error(text + " is out of range (at most 4294967295)");
  return std::uint32_t(v);
}

float parse_float(const std::string& text) {
  const char* s = text.c_str();
  char* end = nullptr;
  errno = 0;
  float v = text.empty() || std::isspace(static_cast<unsigned char>(text[0])) ? 0.0f : std::strtof(s, &end);
  if (!end || *end != '\0' || end == s) throw Error("not a number: '" + text + "'");
  if (errno == ERANGE && v != 0.0f) throw Error(text + " is out of range for a float");
  return v;
}

}  // namespace bvhkit
