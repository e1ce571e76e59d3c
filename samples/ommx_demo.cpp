// ommx-demo: alpha-tested foliage on lavapipe, three ways.
//
// A procedural field of leaf cards (a baked 4-state micromap each) in front
// of a backdrop, rendered by one compute shader written against
// GL_EXT_opacity_micromap and lowered by ommx, with primary rays and one
// TerminateOnFirstHit shadow ray per hit:
//   alpha test    no micromaps; every card candidate reaches the shader, which
//                 interpolates UVs, samples the alpha texture and confirms;
//   ommx          the micromaps emulated; only unknown micro-triangles reach
//                 the shader's alpha test;
//   opaque floor  the cards opaque: a wrong picture, the speed native
//                 hardware approaches for fully known micro-triangles.
// Writes PNGs, checks that alpha test and ommx give identical images, counts
// the pixels the forced 2-state variant changes, and prints rays per second.
// --pipeline renders with a ray tracing pipeline instead (foliage.rgen ...):
// the alpha test in the application's any-hit shader, which ommx's lowering
// runs only for unknown micro-triangles (docs/ray-tracing.md).
#include <stb_image_write.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "foliage_export.h"
#include "kFoliageAnyHitSpv.h"
#include "kFoliageClosestHitSpv.h"
#include "kFoliageMissSpv.h"
#include "kFoliageRaygenSpv.h"
#include "kFoliageSpv.h"
#include "ommx/assets/bake.h"
#include "ommx/passes/lower_ray_queries.h"
#include "ommx/passes/lower_ray_tracing.h"
#include "ommx/runtime/scene_tables.h"
#include "ommx/runtime/table_buffer.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/compute.h"
#include "ommx/vkutil/ray_tracing.h"
#include "ommx/vkutil/sampled_image.h"

using namespace ommx;

namespace {

struct Config {
  uint32_t width = 480, height = 270;
  uint32_t layers = 6, cardsPerLayer = 220;
  uint32_t level = 5;
  uint32_t alphaSize = 256;
  int repetitions = 5;
  bool benchmark = false;
  uint32_t grid = 1;           // each card an grid x grid mesh of quads (a tessellated leaf)
  bool partition = false;      // EmulatedBlasOptions::partitionOpaqueTriangles for the ommx mode
  bool sampleTexture = false;  // the alpha test samples a texture instead of filtering a buffer
  // The alpha test's cost: the largest of this many alpha layers, every one
  // the leaf (samples/shaders/foliage.comp, kAlphaLayers).
  uint32_t alphaLayers = 1;
  // Time frames by the process's CPU time (lavapipe's worker threads run in
  // the process) instead of wall time: on a shared machine other processes
  // stretch wall time but not the CPU time the frame's shading takes.
  bool cpuTime = false;
  uint32_t partitionRun = 16;  // EmulatedBlasOptions::partitionRun
  bool pipeline = false;       // render with a ray tracing pipeline (any-hit alpha test)
  std::string out = "demo-output";
  std::string exportPath;  // --export: the ommx mode's scene (docs/foliage-scene.md)
};

struct Params {
  float eye[4], forward[4], right[4], up[4], light[4];
  uint32_t width, height, extraRayFlags, alphaSize;
};

// A leaf: a pointed ellipse along v with a serrated rim, a midrib gap and
// two holes; soft-edged over about a texel, as textures are.
AlphaImage leafTexture(uint32_t n) {
  AlphaImage img;
  img.width = img.height = n;
  img.alpha.resize(size_t(n) * n);
  for (uint32_t y = 0; y < n; ++y)
    for (uint32_t x = 0; x < n; ++x) {
      const double u = (x + 0.5) / n, v = (y + 0.5) / n;
      const double profile =
          0.44 * std::pow(std::sin(M_PI * std::clamp(v * 1.05 - 0.02, 0.0, 1.0)), 0.75) *
          (1 + 0.07 * std::sin(v * 48));
      double d = profile - std::fabs(u - 0.5);                  // > 0 inside the blade
      d = std::min(d, std::hypot(u - 0.38, v - 0.55) - 0.045);  // holes
      d = std::min(d, std::max(std::hypot(u - 0.6, v - 0.35) - 0.035, -1.0));
      if (std::fabs(u - 0.5) < 0.006 && v > 0.1 && v < 0.8) d = std::min(d, -0.002);  // midrib slit
      img.alpha[size_t(y) * n + x] = float(std::clamp(0.5 + d * n / 1.5, 0.0, 1.0));
    }
  return img;
}

struct Cards {
  std::vector<float> positions;  // xyz per vertex, 3 vertices per triangle
  std::vector<float> uvs;        // uv per vertex
};

Cards makeCards(const Config& c, std::mt19937& rng) {
  Cards cards;
  std::uniform_real_distribution<float> unit(0, 1);
  for (uint32_t layer = 0; layer < c.layers; ++layer)
    for (uint32_t k = 0; k < c.cardsPerLayer; ++k) {
      const float z = 2.0f + layer * 1.1f + unit(rng) * 0.8f;
      const float x = -4.5f + unit(rng) * 9.0f, y = 0.1f + unit(rng) * 2.6f;
      const float size = 0.7f + unit(rng) * 0.7f;
      const float yaw = (unit(rng) - 0.5f) * 1.4f, tilt = (unit(rng) - 0.5f) * 0.8f;
      const float rx = std::cos(yaw) * size, rz = std::sin(yaw) * size;    // card's u axis
      const float ux = std::sin(tilt) * size, uy = std::cos(tilt) * size;  // card's v axis
      auto corner = [&](float a, float b) {
        return std::array<float, 3>{x + (a - 0.5f) * rx + b * ux, y + b * uy, z + (a - 0.5f) * rz};
      };
      const float step = 1.0f / float(c.grid);
      for (uint32_t i = 0; i < c.grid; ++i)
        for (uint32_t j = 0; j < c.grid; ++j) {
          const float a0 = i * step, b0 = j * step, a1 = a0 + step, b1 = b0 + step;
          const float ab[4][2] = {{a0, b0}, {a1, b0}, {a0, b1}, {a1, b1}};
          for (int tri : {0, 1}) {
            const int idx[2][3] = {{0, 1, 2}, {1, 3, 2}};
            for (int v : idx[tri]) {
              const auto q = corner(ab[v][0], ab[v][1]);
              cards.positions.insert(cards.positions.end(), q.begin(), q.end());
              // texture v runs down the image
              cards.uvs.insert(cards.uvs.end(), {ab[v][0], 1.0f - ab[v][1]});
            }
          }
        }
    }
  return cards;
}

vk::GeometryData quad(std::array<float, 3> a, std::array<float, 3> b, std::array<float, 3> c,
                      std::array<float, 3> d) {
  vk::GeometryData g;
  for (const auto& p : {a, b, c, b, d, c})
    g.triangles.vertices.insert(g.triangles.vertices.end(), p.begin(), p.end());
  g.triangles.flags = VK_GEOMETRY_OPAQUE_BIT_KHR;
  return g;
}

// The backdrop: a floor and a far wall, one opaque geometry each.
std::array<vk::GeometryData, 2> environment(const Config& c) {
  const float far = 2.0f + c.layers * 1.1f + 1.5f;
  return {quad({-30, 0, -5}, {30, 0, -5}, {-30, 0, far}, {30, 0, far}),
          quad({-30, 0, far}, {30, 0, far}, {-30, 12, far}, {30, 12, far})};
}

// One way of rendering: its driver acceleration structures and tables.
struct Mode {
  const char* name;
  const char* file;
  vk::AccelerationStructure cardsBlas, environmentBlas, tlas;
  SceneTables tables;
  vk::TableBuffer tableBuffer;
  std::vector<double> times;
  std::vector<uint32_t> pixels;
  uint64_t rays = 0, candidates = 0, fetches = 0;
  size_t opaqueByMicromap = 0;  // card triangles in the opaque partition
  EmulatedBlas environmentEmulated;
};

enum class CardKind { kAlphaTested, kMicromap, kOpaque };

Status buildMode(vk::Context& ctx, Mode& mode, CardKind kind, const Cards& cards, const Config& c,
                 const BakeResult* bake, const Micromap* micromap) {
  GeometryDesc desc;
  desc.primitiveCount = uint32_t(cards.positions.size() / 9);
  desc.flags = kind == CardKind::kOpaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
  if (kind == CardKind::kMicromap) desc.opacityMicromap = bake->binding(micromap);
  EmulatedBlasOptions options;
  options.partitionOpaqueTriangles = c.partition;
  options.partitionRun = c.partitionRun;
  auto emulated = EmulatedBlas::create(std::span(&desc, 1), 0, options);
  if (!emulated) return emulated.status();
  // The driver's geometry: the cards themselves, or the two partitions of
  // them (the cards' vertices, indexed).
  std::vector<vk::GeometryData> geometry;
  mode.opaqueByMicromap = 0;
  for (const DriverGeometry& dg : emulated->driverGeometries()) {
    vk::GeometryData g;
    if (dg.kind == DriverGeometry::Kind::kPlain) {
      g.triangles.vertices = cards.positions;
    } else {
      auto vertices = dg.gatherVertices(cards.positions);
      if (!vertices) return vertices.status();
      g.triangles.vertices = std::move(*vertices);
    }
    g.triangles.flags = dg.flags;
    if (dg.kind == DriverGeometry::Kind::kPartition && (dg.flags & VK_GEOMETRY_OPAQUE_BIT_KHR))
      mode.opaqueByMicromap += dg.appPrimitives.size();
    geometry.push_back(std::move(g));
  }
  auto blas = vk::buildBottomLevel(ctx, geometry);
  if (!blas) return blas.status();
  mode.cardsBlas = std::move(*blas);
  const std::array<vk::GeometryData, 2> env = environment(c);
  auto envBlas = vk::buildBottomLevel(ctx, env);
  if (!envBlas) return envBlas.status();
  mode.environmentBlas = std::move(*envBlas);
  VkAccelerationStructureInstanceKHR inst[2]{};
  inst[0].transform = inst[1].transform = vk::identityTransform();
  inst[0].mask = inst[1].mask = 0xFF;
  inst[0].instanceCustomIndex = 1;  // CARDS in the shader
  inst[0].accelerationStructureReference = mode.cardsBlas.address();
  inst[1].accelerationStructureReference = mode.environmentBlas.address();
  // The environment is described too: with partitions, rays that micromaps
  // do not apply to classify every candidate from the tables.
  GeometryDesc envDesc[2];
  for (GeometryDesc& e : envDesc) e.primitiveCount = 2, e.flags = VK_GEOMETRY_OPAQUE_BIT_KHR;
  auto envEmulated = EmulatedBlas::create(envDesc);
  if (!envEmulated) return envEmulated.status();
  mode.environmentEmulated = std::move(*envEmulated);
  const EmulatedBlas* blases[2] = {&*emulated, &mode.environmentEmulated};
  auto tables = SceneTables::build(inst, blases);
  if (!tables) return tables.status();
  mode.tables = std::move(*tables);
  auto tlas = vk::buildTopLevel(ctx, mode.tables.driverInstances());
  if (!tlas) return tlas.status();
  mode.tlas = std::move(*tlas);
  if (VkResult r = mode.tableBuffer.upload(ctx.physicalDevice(), ctx.device(), mode.tables);
      r != VK_SUCCESS)
    return Status::error("TableBuffer::upload: " + vk::resultName(r));
  return {};
}

// CPU time of the whole process, every thread.
double processCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

struct Renderer {
  vk::Context& ctx;
  // The shader as compiled (what an application without micromaps runs: the
  // alpha-test and opaque-floor modes), and lowered by ommx (the ommx mode).
  vk::ComputePipeline plain, lowered;
  vk::Buffer uvs, alpha, image, stats;
  vk::SampledImage texture;
  bool sampleTexture = false;
  uint32_t alphaLayers = 1;  // Config::alphaLayers
  Params params{};
  uint32_t pixels;
  // --pipeline: the ray tracing pipelines, as the application built it and as
  // ommx lowered it.
  bool rayTracing = false;
  vk::RayTracingPipeline rtPlain, rtLowered;
  bool cpuTime = false;  // Config::cpuTime

  vk::ComputeDispatch dispatchFor(const Mode& m, uint32_t extraFlags) {
    vk::ComputeDispatch d;
    d.bindings = {
        {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, m.tlas.handle()},
        {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, uvs.handle()},
        {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, alpha.handle()},
        {0, 3, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, image.handle()},
        {0, 4, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, stats.handle()},
        {0, 5, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_NULL_HANDLE, VK_NULL_HANDLE,
         texture.view(), texture.sampler()},
        {1, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, m.tableBuffer.buffer()}};
    d.specialization = {{0, sampleTexture ? 1u : 0u}, {1, alphaLayers}};
    Params p = params;
    p.extraRayFlags = extraFlags;
    d.pushConstants.resize(sizeof p);
    std::memcpy(d.pushConstants.data(), &p, sizeof p);
    d.groupCountX = (params.width + 7) / 8;
    d.groupCountY = (params.height + 7) / 8;
    return d;
  }

  Result<double> render(Mode& m, uint32_t extraFlags, bool keep, bool useLowered) {
    vk::ComputeDispatch d = dispatchFor(m, extraFlags);
    if (!useLowered) d.bindings.pop_back();  // the plain shader has no table buffer
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = processCpuSeconds();
    if (rayTracing) {
      // The stages have no texture binding (binding 5).
      std::vector<vk::DescriptorBinding> b;
      for (const auto& x : d.bindings)
        if (x.type != VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER) b.push_back(x);
      if (Status s = (useLowered ? rtLowered : rtPlain)
                         .trace(b, d.pushConstants, params.width, params.height);
          !s)
        return s;
    } else if (Status s = (useLowered ? lowered : plain).dispatch(d); !s) {
      return s;
    }
    const double seconds =
        cpuTime ? processCpuSeconds() - cpu0
                : std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (keep) {
      m.pixels.assign(image.as<uint32_t>(), image.as<uint32_t>() + pixels);
      m.rays = m.candidates = m.fetches = 0;
      const uint32_t* s = stats.as<uint32_t>();
      for (uint32_t i = 0; i < pixels; ++i) {
        m.candidates += s[4 * i];
        m.fetches += s[4 * i + 1];
        m.rays += s[4 * i + 2];
      }
    }
    return seconds;
  }
};

int fail(const std::string& m) {
  std::fprintf(stderr, "ommx-demo: %s\n", m.c_str());
  return 1;
}

struct RowResult {
  double msAlpha, msOmmx, msOpaque;
  // Medians of the ratios within each repetition (the three modes ran back to
  // back), steadier than ratios of medians on a shared machine.
  double alphaOverOmmx, ommxOverOpaque, alphaOverOpaque;
  int repetitions;
  bool cpuTime;
  double candidatesPerRayAlpha, candidatesPerRayOmmx, fetchesPerRayAlpha, fetchesPerRayOmmx;
  bool identical;
  uint64_t ommxDiff;  // pixels where ommx and alpha test differ
  uint64_t twoStateDiff;
  uint64_t micromapBytes, tableBytes, textureBytes;
  double bakeSeconds;
  uint64_t rays;
  size_t cardTriangles, opaqueByMicromap;
};

// --pipeline: raygen | miss | closest-hit | any-hit, one triangle hit group.
// The application's pipeline renders the alpha-test and opaque-floor modes;
// lowerPipeline's the ommx mode (the table at set 1 binding 0, as the
// compute shader's).
Status buildRayTracingPipelines(vk::Context& ctx, Renderer& r) {
  if (r.sampleTexture)
    return Status::error("--pipeline filters alpha from the buffer; drop --alpha-texture");
  RayTracingPipelineInput in;
  in.flags = kPipelineCreateRayTracingOpacityMicromap;
  in.stages = {{VK_SHADER_STAGE_RAYGEN_BIT_KHR, kFoliageRaygenSpv},
               {VK_SHADER_STAGE_MISS_BIT_KHR, kFoliageMissSpv},
               {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, kFoliageClosestHitSpv},
               {VK_SHADER_STAGE_ANY_HIT_BIT_KHR, kFoliageAnyHitSpv}};
  const uint32_t u = VK_SHADER_UNUSED_KHR;
  in.groups = {shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, u, u, u),
               shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, u, u, u),
               shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, u, 2, 3, u)};
  const RayTracingLowering lowering;
  auto lowered = lowering.lowerPipeline(in);
  if (!lowered) return lowered.status();
  if (std::get<TableBinding>(lowered->backend) != TableBinding{1, 0})
    return Status::error("the lowered pipeline should bind the table at set 1 binding 0");
  vk::RayTracingPipelineDesc desc;
  desc.groups = in.groups;
  desc.raygenGroup = 0;
  desc.missGroups = {1};
  desc.hitGroups = {2};
  for (uint32_t b = 0; b <= 4; ++b)
    desc.bindings.push_back({0, b,
                             b == 0 ? VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR
                                    : VK_DESCRIPTOR_TYPE_STORAGE_BUFFER});
  desc.pushConstantSize = sizeof(Params);
  desc.specialization = {{1, r.alphaLayers}};  // the any-hit shader's kAlphaLayers
  for (const auto& st : in.stages) desc.stages.push_back({st.stage, st.spirv});
  auto plain = vk::RayTracingPipeline::create(ctx, desc);
  if (!plain) return plain.status();
  desc.stages.clear();
  for (const auto& st : lowered->stages) desc.stages.push_back({st.stage, st.spirv});
  desc.groups = lowered->groups;
  desc.bindings.push_back({1, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER});
  desc.flags = VkPipelineCreateFlags(lowered->flags);
  auto low = vk::RayTracingPipeline::create(ctx, desc);
  if (!low) return low.status();
  r.rtPlain = std::move(*plain);
  r.rtLowered = std::move(*low);
  r.rayTracing = true;
  return {};
}

Result<RowResult> runScene(vk::Context& ctx, const RayQueryLowering& lowering, const Config& c,
                           bool write) {
  std::mt19937 rng(20261212);
  const AlphaImage leaf = leafTexture(c.alphaSize);
  const Cards cards = makeCards(c, rng);

  // Bake the cards' micromap, as an asset pipeline would (ommx-bake).
  AlphaTest test;       // bilinear, clamp, opaque where alpha > 0.5
  test.margin = 1e-3f;  // the shader's fp32 UV interpolation must never contradict the bake
  BakeOptions bo;
  bo.subdivisionLevel = c.level;
  const auto bakeStart = std::chrono::steady_clock::now();
  auto bake = bakeOpacityMicromap({cards.uvs, {}, {}, std::span(&leaf, 1)}, test, bo);
  if (!bake) return bake.status();
  const double bakeSeconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - bakeStart).count();
  auto micromap = bake->micromap();
  if (!micromap) return micromap.status();

  Mode modes[3] = {
      {"alpha test", "alpha_test.png"}, {"ommx", "ommx.png"}, {"opaque floor", "opaque_floor.png"}};
  const CardKind kinds[3] = {CardKind::kAlphaTested, CardKind::kMicromap, CardKind::kOpaque};
  for (int i = 0; i < 3; ++i)
    if (Status s = buildMode(ctx, modes[i], kinds[i], cards, c, &*bake, &*micromap); !s) return s;

  LoweringOptions lo;
  lo.backend = ommx::TableBackend{1, 0};
  auto lowered = lowering.run(kFoliageSpv, lo);
  if (!lowered) return lowered.status();
  const uint32_t pixels = c.width * c.height;
  auto uvs =
      ctx.createBuffer(cards.uvs.data(), cards.uvs.size() * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  // Every alpha layer is the leaf (Config::alphaLayers).
  std::vector<float> alphaLayers;
  for (uint32_t l = 0; l < c.alphaLayers; ++l)
    alphaLayers.insert(alphaLayers.end(), leaf.alpha.begin(), leaf.alpha.end());
  auto alpha = ctx.createBuffer(alphaLayers.data(), alphaLayers.size() * 4,
                                VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto image = ctx.createBuffer(pixels * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto stats = ctx.createBuffer(size_t(pixels) * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!uvs || !alpha || !image || !stats) return Status::error("buffer allocation failed");
  auto texture = vk::SampledImage::create(ctx, leaf.width, leaf.height, leaf.alpha);
  if (!texture) return texture.status();
  Renderer r{ctx,
             {},
             {},
             std::move(*uvs),
             std::move(*alpha),
             std::move(*image),
             std::move(*stats),
             std::move(*texture),
             c.sampleTexture,
             c.alphaLayers,
             {},
             pixels};
  const float eye[3] = {0.0f, 1.5f, -1.5f}, target[3] = {0.0f, 1.2f, 6.0f};
  float f[3] = {target[0] - eye[0], target[1] - eye[1], target[2] - eye[2]};
  const float fl = std::sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
  for (float& x : f) x /= fl;
  float right[3] = {f[2], 0, -f[0]};
  const float rl = std::sqrt(right[0] * right[0] + right[2] * right[2]);
  right[0] /= rl, right[2] /= rl;
  const float up[3] = {f[1] * right[2] - f[2] * right[1], f[2] * right[0] - f[0] * right[2],
                       f[0] * right[1] - f[1] * right[0]};
  const float light[3] = {0.35f, 0.85f, -0.4f};
  r.cpuTime = c.cpuTime;
  r.params = {{eye[0], eye[1], eye[2], 0},
              {f[0], f[1], f[2], std::tan(0.5f * 1.05f)},
              {right[0], right[1], right[2], 0},
              {up[0], up[1], up[2], 0},
              {light[0], light[1], light[2], 0},
              c.width,
              c.height,
              0,
              c.alphaSize};
  vk::ComputeDispatch layout = r.dispatchFor(modes[0], 0);
  layout.spirv = lowered->spirv;
  auto pipeline = vk::ComputePipeline::create(ctx, layout);
  if (!pipeline) return pipeline.status();
  r.lowered = std::move(*pipeline);
  layout.spirv = kFoliageSpv;  // valid without the extension as long as no ray gets 0x400
  layout.bindings.pop_back();  // no table buffer
  auto plainPipeline = vk::ComputePipeline::create(ctx, layout);
  if (!plainPipeline) return plainPipeline.status();
  r.plain = std::move(*plainPipeline);
  if (c.pipeline)
    if (Status s = buildRayTracingPipelines(ctx, r); !s) return s;

  // One untimed render per mode for the pictures and the counters, plus the
  // forced 2-state variant of ommx.
  for (int i = 0; i < 3; ++i)
    if (auto t = r.render(modes[i], 0, true, i == 1); !t) return t.status();
  Mode twoState{"ommx, forced 2-state", "ommx_2state.png"};
  auto t2 = r.render(modes[1], ommx::kRayForceOpacityMicromap2State, false, true);
  if (!t2) return t2.status();
  twoState.pixels.assign(r.image.as<uint32_t>(), r.image.as<uint32_t>() + pixels);

  // Timed renders, the modes interleaved (rotating order), medians.
  for (int rep = 0; rep < c.repetitions; ++rep)
    for (int k = 0; k < 3; ++k) {
      const int i = (k + rep) % 3;
      Mode& m = modes[i];
      auto t = r.render(m, 0, false, i == 1);
      if (!t) return t.status();
      m.times.push_back(*t);
    }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };

  RowResult out{};
  out.msAlpha = 1e3 * median(modes[0].times);
  out.msOmmx = 1e3 * median(modes[1].times);
  out.msOpaque = 1e3 * median(modes[2].times);
  std::vector<double> aOverO, oOverF, aOverF;
  for (size_t i = 0; i < modes[0].times.size(); ++i) {
    aOverO.push_back(modes[0].times[i] / modes[1].times[i]);
    oOverF.push_back(modes[1].times[i] / modes[2].times[i]);
    aOverF.push_back(modes[0].times[i] / modes[2].times[i]);
  }
  out.alphaOverOmmx = median(aOverO);
  out.ommxOverOpaque = median(oOverF);
  out.alphaOverOpaque = median(aOverF);
  out.repetitions = c.repetitions;
  out.cpuTime = c.cpuTime;
  out.rays = modes[0].rays;
  out.candidatesPerRayAlpha = double(modes[0].candidates) / double(modes[0].rays);
  out.candidatesPerRayOmmx = double(modes[1].candidates) / double(modes[1].rays);
  out.fetchesPerRayAlpha = double(modes[0].fetches) / double(modes[0].rays);
  out.fetchesPerRayOmmx = double(modes[1].fetches) / double(modes[1].rays);
  out.identical = modes[0].pixels == modes[1].pixels;
  out.ommxDiff = 0;
  for (uint32_t i = 0; i < pixels; ++i) {
    out.ommxDiff += modes[0].pixels[i] != modes[1].pixels[i];
    if (modes[0].pixels[i] != modes[1].pixels[i])
      std::printf("DIFF pixel %u (x %u y %u): alpha %08x ommx %08x opaque %08x\n", i, i % c.width,
                  i / c.width, modes[0].pixels[i], modes[1].pixels[i], modes[2].pixels[i]);
  }
  for (uint32_t i = 0; i < pixels; ++i)
    out.twoStateDiff += twoState.pixels[i] != modes[0].pixels[i];
  out.micromapBytes = micromap->size() + bake->indices.size();
  out.tableBytes = modes[1].tables.sizeBytes();
  out.textureBytes = uint64_t(c.alphaSize) * c.alphaSize * c.alphaLayers;  // 8-bit alpha channels
  out.bakeSeconds = bakeSeconds;
  out.cardTriangles = cards.positions.size() / 9;
  out.opaqueByMicromap = modes[1].opaqueByMicromap;

  if (write) {
    std::filesystem::create_directories(c.out);
    for (const Mode* m : {&modes[0], &modes[1], &modes[2], &twoState}) {
      const std::string path = c.out + "/" + m->file;
      if (!stbi_write_png(path.c_str(), int(c.width), int(c.height), 4, m->pixels.data(),
                          int(c.width) * 4))
        return Status::error("cannot write " + path);
    }
    std::printf("micromap: %s\n", bake->stats.summary().c_str());
  }
  if (write && !c.exportPath.empty()) {
    FoliageExport e;
    e.width = c.width;
    e.height = c.height;
    e.params = std::span(reinterpret_cast<const uint8_t*>(&r.params), sizeof r.params);
    e.alphaSize = c.alphaSize;
    e.alpha = leaf.alpha;
    e.cardPositions = cards.positions;
    e.cardUvs = cards.uvs;
    for (const vk::GeometryData& g : environment(c)) e.environment.push_back(g.triangles.vertices);
    e.bake = &*bake;
    if (Status s = writeFoliageScene(c.exportPath, e); !s) return s;
    std::printf("scene: %s\n", c.exportPath.c_str());
  }
  for (const auto& msg : ctx.validationMessages())
    std::fprintf(stderr, "validation: %s\n", msg.c_str());
  if (!ctx.validationMessages().empty())
    return Status::error("the validation layer reported problems");
  return out;
}

void printTable(const Config& c, const RowResult& r) {
  const double mrays = double(r.rays) / 1e6;
  std::printf(
      "\n%ux%u, %u layers of %u leaf cards, micromap level %u (4-state); %llu rays per frame%s%s\n",
      c.width, c.height, c.layers, c.cardsPerLayer, c.level, (unsigned long long)r.rays,
      c.pipeline ? "; ray tracing pipeline (alpha test in any-hit)" : "",
      c.alphaLayers > 1
          ? ("; alpha test over " + std::to_string(c.alphaLayers) + " alpha layers").c_str()
          : "");
  std::printf("%-14s %10s %10s %12s %12s %15s %16s\n", "mode", "ms/frame", "Mrays/s", "speed/alpha",
              "time/opaque", "candidates/ray", "alpha fetch/ray");
  std::printf("%-14s %10.1f %10.2f %11.2fx %11.2fx %15.2f %16.2f\n", "alpha test", r.msAlpha,
              mrays / (r.msAlpha / 1e3), 1.0, r.alphaOverOpaque, r.candidatesPerRayAlpha,
              r.fetchesPerRayAlpha);
  std::printf("%-14s %10.1f %10.2f %11.2fx %11.2fx %15.2f %16.2f\n", "ommx", r.msOmmx,
              mrays / (r.msOmmx / 1e3), r.alphaOverOmmx, r.ommxOverOpaque, r.candidatesPerRayOmmx,
              r.fetchesPerRayOmmx);
  std::printf("%-14s %10.1f %10.2f %11.2fx %11.2fx %15s %16s\n", "opaque floor", r.msOpaque,
              mrays / (r.msOpaque / 1e3), r.alphaOverOpaque, 1.0, "-", "-");
  std::printf(
      "(speed/alpha: rays/s over shader alpha testing; time/opaque: frame time over the opaque "
      "floor; medians of the ratios within each of %d repetitions%s)\n",
      r.repetitions, r.cpuTime ? "; times are the process's CPU time, every thread" : "");
  if (r.identical)
    std::printf("images: alpha test and ommx IDENTICAL;");
  else
    std::printf("images: alpha test and ommx DIFFER in %llu pixels;",
                (unsigned long long)r.ommxDiff);
  std::printf(" forced 2-state changes %llu of %u pixels\n", (unsigned long long)r.twoStateDiff,
              c.width * c.height);
  std::printf(
      "ommx mode: %zu card triangles (%u x %u quads a card), %zu of them opaque by their "
      "micromap%s\n",
      r.cardTriangles, c.grid, c.grid, r.opaqueByMicromap,
      c.partition ? " and committed by traversal (partitionOpaqueTriangles)"
                  : "; every candidate classified by the shader");
  std::printf(
      "memory: micromap %llu bytes + tables %llu bytes vs alpha texture %llu bytes (8-bit); bake "
      "%.3f s\n",
      (unsigned long long)r.micromapBytes, (unsigned long long)r.tableBytes,
      (unsigned long long)r.textureBytes, r.bakeSeconds);
}

}  // namespace

int main(int argc, char** argv) {
  Config c;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&] { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    // A whole decimal integer in [lo, hi], else an error naming the option
    // (not a failed buffer allocation later on).
    auto integer = [&](uint32_t lo, uint32_t hi) {
      const std::string v = next();
      char* end = nullptr;
      errno = 0;
      const long long n = std::strtoll(v.c_str(), &end, 10);
      if (v.empty() || *end || errno == ERANGE || n < lo || n > hi) {
        std::fprintf(stderr, "ommx-demo: %s: '%s' is not an integer in %u..%u\n", a.c_str(),
                     v.c_str(), lo, hi);
        std::exit(1);
      }
      return uint32_t(n);
    };
    if (a == "--benchmark")
      c.benchmark = true;
    else if (a == "--width")
      c.width = integer(1, 8192);
    else if (a == "--height")
      c.height = integer(1, 8192);
    else if (a == "--layers")
      c.layers = integer(1, 64);
    else if (a == "--level")
      c.level = integer(0, 12);
    else if (a == "--repetitions")
      c.repetitions = int(integer(1, 10000));
    else if (a == "--out")
      c.out = next();
    else if (a == "--export")
      c.exportPath = next();
    else if (a == "--partition")
      c.partition = true;
    else if (a == "--partition-run")
      c.partitionRun = integer(1, 1u << 20);
    else if (a == "--alpha-texture")
      c.sampleTexture = true;
    else if (a == "--alpha-layers")
      c.alphaLayers = integer(1, 64);
    else if (a == "--cpu-time")
      c.cpuTime = true;
    else if (a == "--pipeline")
      c.pipeline = true;
    else if (a == "--grid")
      c.grid = integer(1, 32);
    else if (a == "--help" || a == "-h") {
      std::puts(
          "Usage: ommx-demo [--width N] [--height N] [--layers N] [--level N] [--repetitions N] "
          "[--out DIR] [--grid N] [--partition [--partition-run N]] [--alpha-texture] "
          "[--alpha-layers N] [--pipeline] [--benchmark] [--cpu-time] [--export FILE]\n"
          "  --alpha-layers N  the alpha test takes the largest of N alpha layers, each the "
          "leaf: the\n"
          "                 images are unchanged, the alpha test costs N layers (ommx's lookup "
          "does not)\n"
          "  --pipeline     render with a ray tracing pipeline, the alpha test in any-hit "
          "(docs/ray-tracing.md)\n"
          "  --cpu-time     time frames by the process's CPU time (every thread) instead of "
          "wall time: steadier on a shared machine\n"
          "  --export FILE  write the ommx mode's scene and baked micromap for programs using "
          "VK_EXT_opacity_micromap alone (docs/foliage-scene.md, samples/foliage_ext)");
      return 0;
    } else {
      return fail("unknown option '" + a + "' (see --help)");
    }
  }
  if (!c.exportPath.empty() && (c.benchmark || c.sampleTexture || c.alphaLayers != 1))
    return fail(
        "--export writes the default frame; it excludes --benchmark, --alpha-texture and "
        "--alpha-layers");
  if (c.sampleTexture && c.alphaLayers != 1)
    return fail("--alpha-layers layers the buffer the alpha test filters; drop --alpha-texture");
  auto ctx = vk::Context::create();
  if (!ctx) return fail(ctx.message());
  std::printf("device: %s (%s)\n", (*ctx)->deviceName().c_str(), (*ctx)->driverInfo().c_str());
  const RayQueryLowering lowering;
  if (!c.benchmark) {
    auto row = runScene(**ctx, lowering, c, true);
    if (!row) return fail(row.message());
    printTable(c, *row);
    std::printf("pictures: %s/{alpha_test,ommx,opaque_floor,ommx_2state}.png\n", c.out.c_str());
    return row->identical ? 0 : 1;
  }
  // The benchmark: how the cost grows with layer depth and micromap level.
  bool allIdentical = true;
  std::printf("\n%7s %6s %10s %10s %10s %10s %10s %12s %12s %9s\n", "layers", "level", "alpha ms",
              "ommx ms", "opaque ms", "ommx/alpha", "ommx/opq", "cand/ray a", "cand/ray o",
              "identical");
  for (uint32_t layers : {2u, 4u, 8u})
    for (uint32_t level : {3u, 5u, 7u}) {
      Config k = c;
      k.layers = layers;
      k.level = level;
      auto row = runScene(**ctx, lowering, k, false);
      if (!row) return fail(row.message());
      allIdentical &= row->identical;
      std::printf("%7u %6u %10.1f %10.1f %10.1f %9.2fx %9.2fx %12.2f %12.2f %9s\n", layers, level,
                  row->msAlpha, row->msOmmx, row->msOpaque, row->alphaOverOmmx, row->ommxOverOpaque,
                  row->candidatesPerRayAlpha, row->candidatesPerRayOmmx,
                  row->identical ? "yes" : "NO");
    }
  // What the alpha test costs decides what ommx saves: the default scene with
  // the alpha test over more and more (identical) alpha layers. ommx's cost
  // per candidate does not change; the alpha test it skips for the known
  // micro-triangles grows.
  std::printf("\n%12s %10s %10s %10s %10s %10s %9s\n", "alpha layers", "alpha ms", "ommx ms",
              "opaque ms", "ommx/alpha", "ommx/opq", "identical");
  for (uint32_t alphaLayers : {1u, 2u, 4u, 8u, 16u}) {
    Config k = c;
    k.alphaLayers = alphaLayers;
    auto row = runScene(**ctx, lowering, k, false);
    if (!row) return fail(row.message());
    allIdentical &= row->identical;
    std::printf("%12u %10.1f %10.1f %10.1f %9.2fx %9.2fx %9s\n", alphaLayers, row->msAlpha,
                row->msOmmx, row->msOpaque, row->alphaOverOmmx, row->ommxOverOpaque,
                row->identical ? "yes" : "NO");
  }
  std::printf(
      "(ommx/alpha: speed-up of ommx over shader alpha testing; ommx/opq: ommx time over the "
      "opaque floor%s)\n",
      c.cpuTime ? "; times are the process's CPU time, every thread" : "");
  return allIdentical ? 0 : 1;
}
