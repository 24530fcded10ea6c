// The Context: device selection, program builds, typed launches and buffers turn every failure into an Error.
#include "../lib/cl.hpp"
#include "common.hpp"

using namespace bvhkit;

using test::error_of;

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

TEST(Context, DeviceFactsAreQueriedAndListed) {
  const DeviceInfo& d = test::context().device();
  EXPECT_EQ(d.type, "CPU");                // PoCL's CPU device
  EXPECT_FALSE(d.atomic_handoff);           // coherent caches: fenced handoffs (unless BVHKIT_HANDOFF says)
  EXPECT_GE(d.local_memory, 32u * 1024u);   // the OpenCL 1.2 minimum
  EXPECT_GE(d.max_work_group_size, 256u);
  EXPECT_TRUE(d.fp64);
  EXPECT_TRUE(d.int64_atomics);
  EXPECT_NE(d.version.find("OpenCL"), std::string::npos) << d.version;
  std::vector<DeviceInfo> all = list_devices();
  bool listed = false;
  for (const DeviceInfo& x : all) listed |= x.selector == d.selector;
  EXPECT_TRUE(listed) << d.selector;
  Context same(d.selector);  // each listed selector selects its device
  EXPECT_EQ(same.device().name, d.name);
}

TEST(Context, ProgramErrorsNameTheCallAndCarryTheBuildLog) {
  auto& impl = test::context().impl();
  std::string missing = error_of([&] { impl.kernel("builders/nothing.cl", "k"); });
  EXPECT_NE(missing.find("not embedded"), std::string::npos) << missing;
  std::string broken = error_of([&] { impl.kernel("algorithms/scan.cl", "scan_partials", "-Duint=)"); });
  EXPECT_NE(broken.find("clBuildProgram(algorithms/scan.cl -Duint=))"), std::string::npos) << broken;
  EXPECT_NE(broken.find("CL_BUILD_PROGRAM_FAILURE"), std::string::npos) << broken;
  EXPECT_NE(broken.find("error"), std::string::npos) << "no build log in: " << broken;
  std::string no_kernel = error_of([&] { impl.kernel("algorithms/scan.cl", "no_such_kernel"); });
  EXPECT_NE(no_kernel.find("CL_INVALID_KERNEL_NAME"), std::string::npos) << no_kernel;
}

TEST(Context, LaunchesCheckTheArgumentCount) {
  Context& ctx = test::context();
  Buffer<std::uint32_t> b(ctx, 4);
  auto& k = ctx.impl().kernel("algorithms/scan.cl", "scan_partials");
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

TEST(Context, InteropWithTheCallersContextQueueAndBuffers) {
  cl_platform_id platform;
  cl_device_id device;
  ASSERT_EQ(clGetPlatformIDs(1, &platform, nullptr), CL_SUCCESS);
  ASSERT_EQ(clGetDeviceIDs(platform, CL_DEVICE_TYPE_ALL, 1, &device, nullptr), CL_SUCCESS);
  cl_int rc;
  cl_context cl_ctx = clCreateContext(nullptr, 1, &device, nullptr, nullptr, &rc);
  ASSERT_EQ(rc, CL_SUCCESS);
  cl_command_queue queue = clCreateCommandQueue(cl_ctx, device, 0, &rc);
  ASSERT_EQ(rc, CL_SUCCESS);
  Mesh m = scenes::grid(8);
  std::vector<Ray> rays = {Ray{{2.5f, 1, 3.25f}, 0, {0, -1, 0}, INFINITY}, Ray{{-5, 1, 3}, 0, {0, -1, 0}, INFINITY}};
  // The caller's own buffers: rays in, hits out.
  cl_mem ray_mem = clCreateBuffer(cl_ctx, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, rays.size() * sizeof(Ray), rays.data(), &rc);
  ASSERT_EQ(rc, CL_SUCCESS);
  cl_mem hit_mem = clCreateBuffer(cl_ctx, CL_MEM_READ_WRITE, rays.size() * sizeof(Hit), nullptr, &rc);
  ASSERT_EQ(rc, CL_SUCCESS);
  {
    Context ctx(cl_ctx, queue);
    DeviceMesh mesh(ctx, m);
    Bvh2 bvh = build(ctx, mesh);
    Tracer tracer(ctx, bvh, mesh);
    Buffer<Ray> in = Buffer<Ray>::wrap(ctx, ray_mem, rays.size());
    Buffer<Hit> out = Buffer<Hit>::wrap(ctx, hit_mem, rays.size());
    tracer.trace(in, out);
    EXPECT_THROW(Buffer<Hit>::wrap(ctx, hit_mem, rays.size() + 1), Error);
  }
  std::vector<Hit> hits(rays.size());
  ASSERT_EQ(clEnqueueReadBuffer(queue, hit_mem, CL_TRUE, 0, hits.size() * sizeof(Hit), hits.data(), 0, nullptr, nullptr), CL_SUCCESS);
  EXPECT_EQ(hits[0].t, 1.0f);
  EXPECT_EQ(hits[1].id, BVHKIT_INVALID);
  // bvhkit released only its own references: the caller's objects are still valid.
  EXPECT_EQ(clReleaseMemObject(ray_mem), CL_SUCCESS);
  EXPECT_EQ(clReleaseMemObject(hit_mem), CL_SUCCESS);
  EXPECT_EQ(clReleaseCommandQueue(queue), CL_SUCCESS);
  EXPECT_EQ(clReleaseContext(cl_ctx), CL_SUCCESS);
}

TEST(Context, AllocationFailureNamesWhatAndHowMuch) {
  Context& ctx = test::context();
  std::string e = test::error_of([&] {
    detail::AllocationPurpose purpose(ctx, "a test's terabyte");
    Buffer<char> huge(ctx, std::size_t(1) << 40);
  });
  EXPECT_NE(e.find("1099511627776 bytes"), std::string::npos) << e;
  EXPECT_NE(e.find("for a test's terabyte"), std::string::npos) << e;
}

TEST(Context, MemoryUseCountsLiveAndPooledBuffers) {
  Context& ctx = test::context();
  Context::MemoryUse before = ctx.memory_use();
  ctx.reset_peak_memory();
  {
    Buffer<std::uint32_t> a(ctx, 1 << 20);
    EXPECT_GE(ctx.memory_use().in_use, before.in_use + (4u << 20));
  }
  EXPECT_EQ(ctx.memory_use().in_use, before.in_use);
  EXPECT_GE(ctx.memory_use().peak, before.in_use + (4u << 20));
  EXPECT_GE(ctx.memory_use().pooled, std::size_t(4) << 20);  // released into the pool, not freed
}

// A large buffer is made up to 12.5 % larger than asked, so that a slightly larger request later (SBVH's
// levels grow by a percent or two each) reuses the pooled buffer instead of fresh pages.
TEST(Context, SlightlyLargerRequestsReusePooledBuffers) {
  Context ctx;  // its own pool
  const std::size_t mb = std::size_t(1) << 20;
  { Buffer<char> a(ctx, 40 * mb); }  // 40 MB: a class of its own (steps of 4 MB between 32 and 64 MB)
  EXPECT_EQ(ctx.memory_use().pooled, 40 * mb);
  { Buffer<char> b(ctx, 40 * mb + 1234); }  // too large for it: a fresh buffer of the next class, 44 MB
  EXPECT_EQ(ctx.memory_use().pooled, 84 * mb);
  {
    Buffer<char> c(ctx, 43 * mb);  // fits the 44 MB one
    EXPECT_EQ(ctx.memory_use().pooled, 40 * mb);
    EXPECT_EQ(ctx.memory_use().in_use, 44 * mb);
    c.fill_zero();
    EXPECT_EQ(c.download_one(43 * mb - 1), 0);
  }
  { Buffer<char> d(ctx, 1000); }  // small buffers are as asked
  EXPECT_EQ(ctx.memory_use().pooled, 84 * mb + 1000);
}
