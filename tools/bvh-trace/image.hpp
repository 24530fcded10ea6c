// bvh-trace's image files: OpenEXR (linear, half or 32-bit float) or PNG (8-bit sRGB), by the path's
// extension, each written atomically (replace_file_with).
#pragma once
#include <string>

#include "bvhkit/render.hpp"

namespace bvhkit::cli {

enum class ImageFormat { Exr, Png };
/// The format of an image path: .png (any case) is PNG, anything else OpenEXR.
ImageFormat image_format(const std::string& path);

/// Writes linear RGB. PNG: `tone_map` maps each channel x to x / (1 + x) first (renders, whose radiance is
/// unbounded; shaded hits are already in [0, 1]), then clamps to [0, 1] and encodes sRGB.
/// EXR: `full_float` writes 32-bit float channels instead of half. Throws Error naming the path.
void write_image(const std::string& path, const Image& image, bool tone_map, bool full_float = false);

}  // namespace bvhkit::cli
