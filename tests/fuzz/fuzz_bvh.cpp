// libFuzzer target: the .bvh reader on arbitrary bytes must either return a tree whose indices are all in
// range (statistics and cost then run safely on it) or throw Error.
#include <cstddef>
#include <cstdint>
#include <string>

#include "bvhkit/bvh.hpp"
#include "bvhkit/error.hpp"
#include "bvhkit/io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    bvhkit::HostBvh bvh = bvhkit::parse_bvh(std::string(reinterpret_cast<const char*>(data), size), "fuzz");
    (void)bvhkit::statistics(bvh);
    (void)bvhkit::sah_cost(bvh);
  } catch (const bvhkit::Error&) {
  }
  return 0;
}
