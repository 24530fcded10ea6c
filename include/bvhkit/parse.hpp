#pragma once
// Strict parsing of numbers given as text (the tools' option values, the methods' options): the whole
// string or an Error, never a silently truncated or wrapped value.
#include <cstdint>
#include <string>

namespace bvhkit {

/// A whole non-negative integer that fits 32 bits ("12"); throws Error for "12x", "-1", "", 2^32.
std::uint32_t parse_uint32(const std::string& text);
/// A whole floating-point number ("1e-3"); throws Error for "1e-3x", "", or a value out of float's range.
float parse_float(const std::string& text);

}  // namespace bvhkit
