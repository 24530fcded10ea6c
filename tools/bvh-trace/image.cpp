#include "image.hpp"

#include <png.h>

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfOutputFile.h>
#include <ImfRgbaFile.h>

#include <algorithm>
#include <cctype>
#include <cmath>

#include "bvhkit/error.hpp"
#include "bvhkit/io.hpp"

namespace bvhkit::cli {

ImageFormat image_format(const std::string& path) {
  std::string ext = path.size() >= 4 ? path.substr(path.size() - 4) : "";
  for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".png" ? ImageFormat::Png : ImageFormat::Exr;
}

namespace {

std::uint8_t srgb(float linear) {
  float x = std::clamp(linear, 0.0f, 1.0f);
  float s = x <= 0.0031308f ? 12.92f * x : 1.055f * std::pow(x, 1.0f / 2.4f) - 0.055f;
  return std::uint8_t(std::lround(255.0f * s));
}

void write_png(const std::string& path, const Image& image, bool tone_map) {
  std::vector<std::uint8_t> pixels(image.rgb.size());
  for (std::size_t i = 0; i < pixels.size(); ++i) {
    float x = std::isfinite(image.rgb[i]) ? std::max(image.rgb[i], 0.0f) : 0.0f;
    pixels[i] = srgb(tone_map ? x / (1 + x) : x);
  }
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  png.width = image.width;
  png.height = image.height;
  png.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  if (!png_image_write_to_memory(&png, nullptr, &size, 0, pixels.data(), 0, nullptr))
    throw Error(path + ": cannot encode the PNG image: " + png.message);
  std::string bytes(size, '\0');
  if (!png_image_write_to_memory(&png, bytes.data(), &size, 0, pixels.data(), 0, nullptr))
    throw Error(path + ": cannot encode the PNG image: " + png.message);
  bytes.resize(size);
  replace_file(path, bytes);
}

void write_exr(const std::string& path, const Image& image, bool full_float) {
  try {
    replace_file_with(path, [&](const std::string& temporary) {
      if (full_float) {
        Imf::Header header(int(image.width), int(image.height));
        for (const char* c : {"R", "G", "B"}) header.channels().insert(c, Imf::Channel(Imf::FLOAT));
        Imf::OutputFile file(temporary.c_str(), header);
        Imf::FrameBuffer fb;
        const char* names[3] = {"R", "G", "B"};
        for (int k = 0; k < 3; ++k)
          fb.insert(names[k], Imf::Slice(Imf::FLOAT, (char*)(image.rgb.data() + k), 3 * sizeof(float),
                                         3 * sizeof(float) * image.width));
        file.setFrameBuffer(fb);
        file.writePixels(int(image.height));
      } else {
        std::vector<Imf::Rgba> pixels(std::size_t(image.width) * image.height);
        for (std::size_t i = 0; i < pixels.size(); ++i)
          pixels[i] = Imf::Rgba(image.rgb[3 * i], image.rgb[3 * i + 1], image.rgb[3 * i + 2], 1.0f);
        Imf::RgbaOutputFile file(temporary.c_str(), int(image.width), int(image.height), Imf::WRITE_RGB);
        file.setFrameBuffer(pixels.data(), 1, image.width);
        file.writePixels(int(image.height));
      }
    });
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(path + ": cannot write the EXR image: " + e.what());
  }
}

}  // namespace

void write_image(const std::string& path, const Image& image, bool tone_map, bool full_float) {
  if (image.rgb.size() != 3 * std::size_t(image.width) * image.height) throw Error(path + ": internal error (image size)");
  if (image_format(path) == ImageFormat::Png) write_png(path, image, tone_map);
  else write_exr(path, image, full_float);
}

}  // namespace bvhkit::cli
