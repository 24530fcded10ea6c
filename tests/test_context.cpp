// The Context: device selection, program builds, typed launches and buffers turn every failure into an Error.
#include "../lib/cl.hpp"
#include "common.hpp"

using namespace bvhkit;

namespace {
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Context, DefaultDeviceIsPoclCpu) {
  Context& ctx = test::context();
  EXPECT_NE(ctx.platform_name().find("Portable Computing Language"), std::string::npos) << ctx.platform_name();
  EXPECT_FALSE(ctx.device_name().empty());
}

TEST(Context, SelectorNamingNoDeviceListsTheDevices) {
  std::string e = error_of([] { Context c("no such platform/none"); });
  EXPECT_NE(e.find("no OpenCL device matches"), std::string::npos) << e;
  EXPECT_NE(e.find("Portable Computing Language"), std::string::npos) << e;
  EXPECT_NO_THROW(Context c("portable/"));
}

TEST(Context, ProgramErrorsNameTheCallAndCarryTheBuildLog) {
  auto& impl = test::context().impl();
  std::string missing = error_of([&] { impl.kernel("build/nothing.cl", "k"); });
  EXPECT_NE(missing.find("not embedded"), std::string::npos) << missing;
  std::string broken = error_of([&] { impl.kernel("primitives/scan.cl", "scan_partials", "-Duint=)"); });
  EXPECT_NE(broken.find("clBuildProgram(primitives/scan.cl -Duint=))"), std::string::npos) << broken;
  EXPECT_NE(broken.find("CL_BUILD_PROGRAM_FAILURE"), std::string::npos) << broken;
  EXPECT_NE(broken.find("error"), std::string::npos) << "no build log in: " << broken;
  std::string no_kernel = error_of([&] { impl.kernel("primitives/scan.cl", "no_such_kernel"); });
  EXPECT_NE(no_kernel.find("CL_INVALID_KERNEL_NAME"), std::string::npos) << no_kernel;
}

TEST(Context, LaunchesCheckTheArgumentCount) {
  Context& ctx = test::context();
  Buffer<std::uint32_t> b(ctx, 4);
  auto& k = ctx.impl().kernel("primitives/scan.cl", "scan_partials");
  std::string e = error_of([&] { detail::launch(ctx, k, 1, 1, b); });
  EXPECT_NE(e.find("takes 2 arguments, launch gave 1"), std::string::npos) << e;
  std::string size = error_of([&] { detail::launch(ctx, k, 1, 1, b, std::uint64_t(3)); });
  EXPECT_NE(size.find("CL_INVALID_ARG_SIZE"), std::string::npos) << size;
}

TEST(Context, BuffersCheckSizesAndRecycleMemory) {
  Context& ctx = test::context();
  Buffer<float> b(ctx, 8);
  std::vector<float> big(9, 1.0f);
  EXPECT_THROW(b.upload(big), Error);
  std::vector<float> v = {1, 2, 3, 4, 5, 6, 7, 8};
  b.upload(v);
  EXPECT_EQ(b.download(), v);
  EXPECT_EQ(b.download_one(5), 6.0f);
  Buffer<float> c(ctx, 8);
  c.copy_from(b);
  EXPECT_EQ(c.download(), v);
  c.fill_zero();
  EXPECT_EQ(c.download(), std::vector<float>(8, 0.0f));
  Buffer<std::uint32_t> empty(ctx, 0);
  EXPECT_TRUE(empty.download().empty());
}
