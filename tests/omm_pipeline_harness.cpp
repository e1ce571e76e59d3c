#include "omm_pipeline_harness.h"

#include <cmath>
#include <cstring>
#include <sstream>

#include "harness_common.h"
#include "kOmmPipelineAnyHitSpv.h"
#include "kOmmPipelineClosestHitSpv.h"
#include "kOmmPipelineIntersectionSpv.h"
#include "kOmmPipelineMissSpv.h"
#include "kOmmPipelineRaygenSpv.h"
#include "kOmmPipelineRecursiveClosestHitSpv.h"
#include "ommx/core/opacity_rules.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/ray_tracing.h"

using namespace ommx;
using namespace ommx::test;

namespace {

constexpr uint32_t kWords = kRecordWords;
constexpr uint32_t kSentinel = kRecordSentinel;
constexpr uint32_t OMM_SECOND_RAY_PAYLOAD = 100;  // OMM_SECOND_RAY

struct Ray {
  float u, v, z;
  uint32_t flags;
};

}  // namespace

OmmPipelineReport runOmmPipeline(vk::Context& ctx, const RayTracingLowering& lowering,
                                 const std::vector<OmmTarget>& targets, const OmmPipelineRun& run) {
  OmmPipelineReport report;
  auto fail = [&](const std::string& e) {
    report.error = e;
    return report;
  };
  if (run.secondRayFlags && run.applicationAnyHit)
    return fail("secondRayFlags needs applicationAnyHit false (any-hit would count both rays)");

  // The application's pipeline: raygen, miss, closest-hit, any-hit, intersection;
  // groups raygen | miss | triangles | procedural.
  std::vector<RayTracingPipelineOutput> libraryParts;
  RayTracingPipelineInput in;
  in.flags = run.micromapsEnabled ? kPipelineCreateRayTracingOpacityMicromap : 0;
  in.stages = {{VK_SHADER_STAGE_RAYGEN_BIT_KHR,
                run.raygen.empty() ? std::span<const uint32_t>(kOmmPipelineRaygenSpv) : run.raygen},
               {VK_SHADER_STAGE_MISS_BIT_KHR, kOmmPipelineMissSpv},
               {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR,
                run.secondRayFlags ? std::span<const uint32_t>(kOmmPipelineRecursiveClosestHitSpv)
                                   : std::span<const uint32_t>(kOmmPipelineClosestHitSpv)},
               {VK_SHADER_STAGE_ANY_HIT_BIT_KHR,
                run.anyHit.empty() ? std::span<const uint32_t>(kOmmPipelineAnyHitSpv) : run.anyHit},
               {VK_SHADER_STAGE_INTERSECTION_BIT_KHR,
                run.intersection.empty() ? std::span<const uint32_t>(kOmmPipelineIntersectionSpv)
                                         : run.intersection}};
  const uint32_t anyHit = run.applicationAnyHit ? 3u : VK_SHADER_UNUSED_KHR;
  uint32_t proceduralAnyHit = anyHit;
  if (!run.proceduralAnyHit.empty()) {
    if (run.asLibraries || !run.applicationAnyHit)
      return fail("proceduralAnyHit needs applicationAnyHit and no libraries");
    in.stages.push_back({VK_SHADER_STAGE_ANY_HIT_BIT_KHR, run.proceduralAnyHit});
    proceduralAnyHit = 5;
  }
  const uint32_t u = VK_SHADER_UNUSED_KHR;
  in.groups = {
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, u, u, u),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, u, u, u),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, u, 2, anyHit, u),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, u, 2, proceduralAnyHit,
                  4)};
  vk::RayTracingPipelineDesc desc;
  RayTracingPipelineOutput lowered;
  if (!run.asLibraries) {
    auto l = lowering.lowerPipeline(in);
    if (!l) return fail("lowerPipeline: " + l.message());
    lowered = std::move(*l);
    if (lowered.groups.size() != in.groups.size()) return fail("the group count changed");
    for (const auto& s : lowered.stages) desc.stages.push_back({s.stage, s.spirv});
    desc.groups = lowered.groups;
    report.suppliedAnyHits = lowered.suppliedAnyHits;
  } else {
    // The hit groups in a library lowered on its own (stage indices local to
    // it; the supplied any-hit goes into it), linked by a pipeline holding
    // raygen and miss. (lavapipe 25.0.7 never ran a raygen taken from a
    // library, with or without ommx, so raygen stays in the pipeline.)
    RayTracingPipelineInput hits;
    hits.flags = in.flags | VK_PIPELINE_CREATE_LIBRARY_BIT_KHR;
    hits.stages = {in.stages[2], in.stages[3], in.stages[4]};
    const uint32_t localAnyHit = run.applicationAnyHit ? 1u : VK_SHADER_UNUSED_KHR;
    hits.groups = {
        shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, u, 0, localAnyHit, u),
        shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, u, 0, localAnyHit,
                    2)};
    auto library = lowering.lowerPipeline(hits);
    if (!library) return fail("lowerPipeline (library): " + library.message());
    RayTracingPipelineInput linking;
    linking.flags = in.flags;
    linking.stages = {in.stages[0], in.stages[1]};
    linking.groups = {in.groups[0], in.groups[1]};
    linking.libraries = {{library->backend, library->micromapsEnabled}};
    auto l = lowering.lowerPipeline(linking);
    if (!l) return fail("lowerPipeline (linking): " + l.message());
    lowered = std::move(*l);
    for (const auto& s : lowered.stages) desc.stages.push_back({s.stage, s.spirv});
    desc.groups = lowered.groups;
    report.suppliedAnyHits = lowered.suppliedAnyHits + library->suppliedAnyHits;
    libraryParts.push_back(std::move(*library));  // its SPIR-V outlives the pipeline's creation
    desc.libraries.push_back(libraryDesc(libraryParts[0]));
  }
  if (const auto* table = std::get_if<TableBinding>(&lowered.backend);
      !table || *table != TableBinding{1, 0})
    return fail("the table should default to set 1 binding 0, got set " +
                std::to_string(table ? table->set : 0u));
  desc.raygenGroup = 0;
  desc.missGroups = {1};
  desc.hitGroups = {2, 3};
  desc.bindings = {{0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR},
                   {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {1, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER}};
  desc.pushConstantSize = 12;
  desc.maxRecursionDepth = run.secondRayFlags ? 2 : 1;
  desc.flags = VkPipelineCreateFlags(lowered.flags);
  auto pipeline = vk::RayTracingPipeline::create(ctx, desc);
  if (!pipeline) return fail(pipeline.message());

  // One BLAS and one instance per target, instance k lifted to z = 4k.
  std::vector<EmulatedBlas> blases;
  blases.reserve(targets.size());
  std::vector<vk::AccelerationStructure> driverBlases;
  std::vector<VkAccelerationStructureInstanceKHR> instances;
  for (size_t k = 0; k < targets.size(); ++k) {
    const OmmTarget& t = targets[k];
    EmulatedBlasOptions options;
    options.partitionOpaqueTriangles = run.partition;
    static const uint32_t kTriangle[3] = {0, 1, 2};
    GeometryDesc desc = t.geometry;
    if (run.partition && desc.type == GeometryDesc::Type::kTriangles)
      desc.vertexIndices = kTriangle;
    auto blas = EmulatedBlas::create(std::span(&desc, 1), t.buildFlags, options);
    if (!blas) return fail("target " + std::to_string(k) + ": " + blas.message());
    blases.push_back(std::move(*blas));
    // The driver's geometry: the target itself, or its partition (the one
    // triangle lands in the opaque or the non-opaque one).
    const bool aabb = t.geometry.type == GeometryDesc::Type::kAabbs;
    std::vector<vk::GeometryData> geometries;
    for (const DriverGeometry& dg : blases.back().driverGeometries()) {
      vk::GeometryData g;
      if (aabb) {
        g.type = vk::GeometryData::Type::kAabbs;
        g.aabbs.aabbs = {{0, 0, -0.1f, 1, 1, 0.1f}};
        g.aabbs.flags = dg.flags;
      } else {
        g.triangles.vertices = {0, 0, 0, 1, 0, 0, 0, 1, 0};
        g.triangles.flags = dg.flags;
      }
      geometries.push_back(std::move(g));
    }
    auto built = vk::buildBottomLevel(ctx, geometries);
    if (!built) return fail(built.message());
    VkAccelerationStructureInstanceKHR inst = sceneInstance(k, t.instanceFlags, built->address());
    inst.instanceCustomIndex = uint32_t(100 + k) & 0xFFFFFFu;
    inst.instanceShaderBindingTableRecordOffset = aabb ? 1 : 0;
    instances.push_back(inst);
    driverBlases.push_back(std::move(*built));
  }
  auto built = buildTableScene(ctx, instances, blases);
  if (!built) return fail(built.message());
  const SceneTables& tables = built->tables;

  struct Expect {
    size_t target;
    std::array<float, 2> point;
    uint32_t flags;
    CandidateOutcome outcome;
  };
  std::vector<Ray> rays;
  std::vector<Expect> expected;
  for (size_t k = 0; k < targets.size(); ++k)
    for (const auto& p : targets[k].points)
      for (uint32_t flags : run.rayFlags) {
        rays.push_back({p[0], p[1], 4.0f * float(k) + 1.0f, flags});
        expected.push_back(
            {k, p, flags, expectedOutcome(targets[k], p, flags, run.micromapsEnabled)});
      }
  report.rays = rays.size();
  auto rayBuf =
      ctx.createBuffer(rays.data(), rays.size() * sizeof(Ray), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto recordBuf = ctx.createBuffer(rays.size() * kWords * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto tableBuf = ctx.createBuffer(tables.words().data(), tables.sizeBytes(),
                                   VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !recordBuf || !tableBuf) return fail("buffer allocation failed");
  uint32_t* rec = recordBuf->as<uint32_t>();
  const std::vector<vk::DescriptorBinding> bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, built->tlas.handle()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, recordBuf->handle()},
      {1, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, tableBuf->handle()}};
  if (Status s = traceRecords(*pipeline, bindings, rec, uint32_t(rays.size()), run.anyHitPolicy,
                              run.secondRayFlags.value_or(0u));
      !s)
    return fail(s.message());

  for (size_t i = 0; i < rays.size(); ++i) {
    const Expect& e = expected[i];
    const OmmTarget& t = targets[e.target];
    const uint32_t* r = rec + i * kWords;
    const bool aabb = t.geometry.type == GeometryDesc::Type::kAabbs;
    const CandidateOutcome o = e.outcome;
    ++report.perOutcome[uint32_t(o)];
    report.anyHitCalls += r[1];
    report.intersectionCalls += r[4];
    const uint32_t wantIsec = aabb && o != CandidateOutcome::kCulled ? 1 : 0;
    const uint32_t wantAnyHit = run.applicationAnyHit && o == CandidateOutcome::kNonOpaque ? 1 : 0;
    const bool committed =
        o == CandidateOutcome::kOpaque ||
        (o == CandidateOutcome::kNonOpaque && !(wantAnyHit && run.anyHitPolicy == 1));
    const bool skipClosest = e.flags & OMMX_RAY_SKIP_CLOSEST_HIT_SHADER;
    const uint32_t wantOutcome = committed ? (skipClosest ? kSentinel : 2u) : 0u;
    std::ostringstream why;
    if (r[0] != wantOutcome) why << " outcome 0x" << std::hex << r[0] << " want 0x" << wantOutcome;
    if (r[1] != wantAnyHit) why << " any-hit ran " << r[1] << "x want " << wantAnyHit;
    if (r[4] != wantIsec) why << " intersection ran " << r[4] << "x want " << wantIsec;
    if (wantAnyHit && r[2] != e.flags) why << std::hex << " any-hit saw flags 0x" << r[2];
    if (wantIsec && r[5] != e.flags) why << std::hex << " intersection saw flags 0x" << r[5];
    if (wantOutcome != kSentinel && r[3] != e.flags)
      why << std::hex << " closest-hit/miss saw flags 0x" << r[3];
    uint32_t wantPayload = wantOutcome == kSentinel ? 7u : wantOutcome;
    if (run.secondRayFlags && wantOutcome == 2u) {
      // Closest-hit traced the same ray again; no application any-hit.
      const uint32_t f2 = *run.secondRayFlags;
      const CandidateOutcome o2 = expectedOutcome(t, e.point, f2, run.micromapsEnabled);
      const bool committed2 = o2 == CandidateOutcome::kOpaque || o2 == CandidateOutcome::kNonOpaque;
      const bool skip2 = f2 & OMMX_RAY_SKIP_CLOSEST_HIT_SHADER;
      wantPayload = committed2 ? (skip2 ? OMM_SECOND_RAY_PAYLOAD : 2u) : 0u;
      if (wantPayload != OMM_SECOND_RAY_PAYLOAD && r[12] != f2)
        why << std::hex << " the second ray's closest-hit/miss saw flags 0x" << r[12];
    }
    if (r[11] != wantPayload) why << std::dec << " payload " << r[11] << " want " << wantPayload;
    if (wantOutcome == 2u) {
      float a[2];
      std::memcpy(a, r + 8, 8);
      const float wantA[2] = {aabb ? 0.25f : e.point[0], aabb ? 0.5f : e.point[1]};
      if (r[6] != (uint32_t(100 + e.target) | uint32_t(e.target) << 16))
        why << std::hex << " custom index | instance 0x" << r[6];
      if (r[7] != 0) why << std::hex << " primitive | geometry 0x" << r[7];
      if ((!aabb || run.checkAabbAttributes) &&
          (std::fabs(a[0] - wantA[0]) > 1e-4f || std::fabs(a[1] - wantA[1]) > 1e-4f))
        why << " attributes (" << a[0] << ", " << a[1] << ")";
      if (aabb ? r[10] != 3u : (r[10] != 0xFEu && r[10] != 0xFFu))
        why << std::hex << " hit kind 0x" << r[10];
    }
    if (why.str().empty()) continue;
    ++report.mismatches;
    if (report.firstMismatches.size() < 10) {
      std::ostringstream s;
      s << "target " << e.target << (aabb ? " (AABB" : " (triangle") << ", instance flags 0x"
        << std::hex << t.instanceFlags << ", geometry flags 0x" << t.geometry.flags << ") point ("
        << e.point[0] << ", " << e.point[1] << ") ray flags 0x" << e.flags << ", expected "
        << toString(o) << ":" << why.str();
      report.firstMismatches.push_back(s.str());
    }
  }
  return report;
}
