#pragma once
#include <stdexcept>
#include <string>

namespace bvhkit {

/// The one exception type of bvhkit. what() names the failing call or input and the problem.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace bvhkit
