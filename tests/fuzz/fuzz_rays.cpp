// libFuzzer target: the ray file reader on arbitrary bytes must either return whole records or throw Error.
#include <cstddef>
#include <cstdint>
#include <string>

#include "bvhkit/error.hpp"
#include "bvhkit/io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    auto rays = bvhkit::parse_rays(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    if (rays.size() * sizeof(bvhkit::Ray) != size) __builtin_trap();
  } catch (const bvhkit::Error&) {
  }
  return 0;
}
