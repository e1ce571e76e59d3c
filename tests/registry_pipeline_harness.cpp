#include "registry_pipeline_harness.h"

#include <cmath>
#include <cstring>
#include <sstream>

#include "harness_common.h"
#include "kOmmPipelineAnyHitSpv.h"
#include "kOmmPipelineClosestHitSpv.h"
#include "kOmmPipelineIntersectionSpv.h"
#include "kOmmPipelineMissSpv.h"
#include "kOmmPipelineRaygenSpv.h"
#include "ommx/core/opacity_rules.h"
#include "ommx/vkutil/ray_tracing.h"

using namespace ommx;
using namespace ommx::test;

namespace {

constexpr uint32_t kWords = kRecordWords;
constexpr uint32_t kSentinel = kRecordSentinel;
constexpr uint32_t kUnused = VK_SHADER_UNUSED_KHR;

struct Ray {
  float u, v, z;
  uint32_t flags;
};

}  // namespace

RegPipelineReport runRegistryPipeline(vk::Context& ctx, const RayTracingLowering& lowering,
                                      const RegScene& scene, const RegPipelineRun& run) {
  RegPipelineReport report;
  auto fail = [&](const std::string& e) {
    report.error = e;
    return report;
  };
  // The registry first: its address goes into the lowered stages.
  auto built = buildRegistryScene(ctx, scene, run.micromapsEnabled);
  if (!built) return fail(built.message());

  // raygen, miss, closest-hit, any-hit, intersection; groups raygen | miss |
  // triangles | procedural (AABB instances have SBT record offset 1).
  RayTracingPipelineInput in;
  in.flags = run.micromapsEnabled ? kPipelineCreateRayTracingOpacityMicromap : 0;
  in.backend = ommx::RegistryBackend{built->address};
  in.stages = {{VK_SHADER_STAGE_RAYGEN_BIT_KHR, kOmmPipelineRaygenSpv},
               {VK_SHADER_STAGE_MISS_BIT_KHR, kOmmPipelineMissSpv},
               {VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR, kOmmPipelineClosestHitSpv},
               {VK_SHADER_STAGE_ANY_HIT_BIT_KHR, kOmmPipelineAnyHitSpv},
               {VK_SHADER_STAGE_INTERSECTION_BIT_KHR, kOmmPipelineIntersectionSpv}};
  const uint32_t anyHit = run.applicationAnyHit ? 3u : kUnused;
  in.groups = {
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 0, kUnused, kUnused, kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_GENERAL_KHR, 1, kUnused, kUnused, kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, 2, anyHit,
                  kUnused),
      shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, kUnused, 2, anyHit,
                  4)};
  vk::RayTracingPipelineDesc desc;
  RayTracingPipelineOutput lowered;
  std::vector<RayTracingPipelineOutput> libraryParts;
  if (!run.asLibraries) {
    auto l = lowering.lowerPipeline(in);
    if (!l) return fail("lowerPipeline: " + l.message());
    lowered = std::move(*l);
    report.suppliedAnyHits = lowered.suppliedAnyHits;
  } else {
    RayTracingPipelineInput hits;
    hits.flags = in.flags | VK_PIPELINE_CREATE_LIBRARY_BIT_KHR;
    hits.backend = in.backend;
    hits.stages = {in.stages[2], in.stages[3], in.stages[4]};
    const uint32_t localAnyHit = run.applicationAnyHit ? 1u : kUnused;
    hits.groups = {shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_TRIANGLES_HIT_GROUP_KHR, kUnused, 0,
                               localAnyHit, kUnused),
                   shaderGroup(VK_RAY_TRACING_SHADER_GROUP_TYPE_PROCEDURAL_HIT_GROUP_KHR, kUnused,
                               0, localAnyHit, 2)};
    auto library = lowering.lowerPipeline(hits);
    if (!library) return fail("lowerPipeline (library): " + library.message());
    RayTracingPipelineInput linking;
    linking.flags = in.flags;
    linking.backend = in.backend;
    linking.stages = {in.stages[0], in.stages[1]};
    linking.groups = {in.groups[0], in.groups[1]};
    linking.libraries = {{library->backend, library->micromapsEnabled}};
    auto l = lowering.lowerPipeline(linking);
    if (!l) return fail("lowerPipeline (linking): " + l.message());
    lowered = std::move(*l);
    report.suppliedAnyHits = lowered.suppliedAnyHits + library->suppliedAnyHits;
    libraryParts.push_back(std::move(*library));  // its SPIR-V outlives the pipeline's creation
    desc.libraries.push_back(libraryDesc(libraryParts[0]));
  }
  if (registryAddressOf(lowered.backend) != registryAddressOf(in.backend))
    return fail("lowerPipeline did not keep the registry address");
  for (const auto& s : lowered.stages) desc.stages.push_back({s.stage, s.spirv});
  desc.groups = lowered.groups;
  desc.raygenGroup = 0;
  desc.missGroups = {1};
  desc.hitGroups = {2, 3};
  // The application's layout as it is: layer mode adds no descriptor.
  desc.bindings = {{0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR},
                   {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER},
                   {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER}};
  desc.pushConstantSize = 12;
  desc.flags = VkPipelineCreateFlags(lowered.flags);
  auto pipeline = vk::RayTracingPipeline::create(ctx, desc);
  if (!pipeline) return fail(pipeline.message());

  struct Expect {
    size_t point;
    uint32_t flags;
    CandidateOutcome outcome;
  };
  std::vector<Ray> rays;
  std::vector<Expect> expected;
  for (size_t i = 0; i < scene.points.size(); ++i) {
    const RegPoint& p = scene.points[i];
    for (uint32_t flags : run.rayFlags) {
      rays.push_back({2.0f * float(p.primitive) + p.u, 2.0f * float(p.geometry) + p.v,
                      4.0f * float(p.instance) + 1.0f, flags});
      expected.push_back({i, flags, built->outcome(i, flags)});
    }
  }
  report.rays = rays.size();
  auto rayBuf =
      ctx.createBuffer(rays.data(), rays.size() * sizeof(Ray), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto recordBuf = ctx.createBuffer(rays.size() * kWords * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  if (!rayBuf || !recordBuf) return fail("buffer allocation failed");
  uint32_t* rec = recordBuf->as<uint32_t>();
  const std::vector<vk::DescriptorBinding> bindings = {
      {0, 0, VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR, VK_NULL_HANDLE, built->tlas->handle()},
      {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, rayBuf->handle()},
      {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, recordBuf->handle()}};
  if (Status s =
          traceRecords(*pipeline, bindings, rec, uint32_t(rays.size()), run.anyHitPolicy, 0u);
      !s)
    return fail(s.message());

  for (size_t i = 0; i < rays.size(); ++i) {
    const Expect& e = expected[i];
    const RegPoint& p = scene.points[e.point];
    const RegBuiltScene::Expect& x = built->points[e.point];
    const uint32_t* r = rec + i * kWords;
    const CandidateOutcome o = e.outcome;
    ++report.perOutcome[uint32_t(o)];
    report.anyHitCalls += r[1];
    report.intersectionCalls += r[4];
    // What a native implementation runs for this candidate.
    uint32_t wantIsec = x.aabb && o != CandidateOutcome::kCulled ? 1 : 0;
    const uint32_t wantAnyHit = run.applicationAnyHit && o == CandidateOutcome::kNonOpaque ? 1 : 0;
    bool committed = o == CandidateOutcome::kOpaque ||
                     (o == CandidateOutcome::kNonOpaque && !(wantAnyHit && run.anyHitPolicy == 1));
    // An AABB the registry does not describe (docs/ray-tracing.md, "Layer
    // mode"): the intersection prologue cannot cull it, so under CullNoOpaque
    // (which the driver did not get) an AABB non-opaque in the driver's view
    // runs its intersection shader; the any-hit prologue then culls it, and a
    // group without any-hit accepts it.
    if (x.aabb && !x.described && (e.flags & OMMX_RAY_CULL_NO_OPAQUE) &&
        classifyAabbCandidate(x.opacity.geometryOpaque, x.instanceFlags, 0) ==
            CandidateOutcome::kNonOpaque) {
      ++report.undescribedAabbRays;
      wantIsec = 1;
      committed = !run.applicationAnyHit;
    }
    const bool skipClosest = e.flags & OMMX_RAY_SKIP_CLOSEST_HIT_SHADER;
    const uint32_t wantOutcome = committed ? (skipClosest ? kSentinel : 2u) : 0u;
    std::ostringstream why;
    if (r[0] != wantOutcome) why << " outcome 0x" << std::hex << r[0] << " want 0x" << wantOutcome;
    if (r[1] != wantAnyHit) why << std::dec << " any-hit ran " << r[1] << "x want " << wantAnyHit;
    if (r[4] != wantIsec) why << std::dec << " intersection ran " << r[4] << "x want " << wantIsec;
    if (wantAnyHit && r[2] != e.flags) why << std::hex << " any-hit saw flags 0x" << r[2];
    if (wantIsec && r[5] != e.flags) why << std::hex << " intersection saw flags 0x" << r[5];
    if (wantOutcome != kSentinel && r[3] != e.flags)
      why << std::hex << " closest-hit/miss saw flags 0x" << r[3];
    const uint32_t wantPayload = wantOutcome == kSentinel ? 7u : wantOutcome;
    if (r[11] != wantPayload) why << std::dec << " payload " << r[11] << " want " << wantPayload;
    if (wantOutcome == 2u) {
      if (x.found) ++report.appCustomIndices;
      // closest-hit packs custom index | instance << 16; primitive | geometry << 16.
      const uint32_t wantIndex = (x.customIndex & 0xFFFFu) | p.instance << 16;
      if (r[6] != wantIndex)
        why << std::hex << " custom index | instance 0x" << r[6] << " want 0x" << wantIndex;
      const uint32_t wantPrimitive = p.primitive | p.geometry << 16;
      if (r[7] != wantPrimitive)
        why << std::hex << " primitive | geometry 0x" << r[7] << " want 0x" << wantPrimitive;
      float a[2];
      std::memcpy(a, r + 8, 8);
      const float wantA[2] = {x.aabb ? 0.25f : p.u, x.aabb ? 0.5f : p.v};
      if (std::fabs(a[0] - wantA[0]) > 1e-4f || std::fabs(a[1] - wantA[1]) > 1e-4f)
        why << " attributes (" << a[0] << ", " << a[1] << ")";
    }
    if (why.str().empty()) continue;
    ++report.mismatches;
    if (report.firstMismatches.size() < 10) {
      std::ostringstream s;
      s << "instance " << p.instance << (x.aabb ? " (AABB" : " (triangle") << ", flags 0x"
        << std::hex << scene.instances[p.instance].flags << ") geometry " << std::dec << p.geometry
        << " primitive " << p.primitive << " point (" << p.u << ", " << p.v << ") ray flags 0x"
        << std::hex << e.flags << ", expected " << toString(o) << ":" << why.str();
      report.firstMismatches.push_back(s.str());
    }
  }
  return report;
}
