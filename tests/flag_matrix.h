// The flag matrix the GPU tests and ommx-bench-layer-mode trace: every
// instance flag combination of docs/semantics.md section 4
// (instanceFlagCombination(0..15): FORCE_OPAQUE, FORCE_NO_OPAQUE,
// FORCE_OPACITY_MICROMAP_2_STATE, DISABLE_OPACITY_MICROMAPS) over opaque and
// non-opaque geometry, with each micromap on the one primitive; as targets
// of the table-mode harnesses and as a registry scene.
#pragma once

#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <vector>

#include "omm_harness.h"
#include "ommx/core/micromap.h"
#include "registry_harness.h"
#include "test_inputs.h"

namespace ommx::test {

// For runOmmShape / runOmmPipeline: `pointLimit` micro-triangle centroids at
// each micromap's level; built to allow disabling micromaps.
inline std::vector<OmmTarget> flagMatrixTargets(const std::vector<Micromap>& micromaps,
                                                uint32_t pointLimit = ~0u) {
  std::vector<OmmTarget> targets;
  for (const Micromap& m : micromaps)
    for (uint32_t inst = 0; inst < 16; ++inst)
      for (bool opaque : {false, true}) {
        OmmTarget t;
        t.geometry.primitiveCount = 1;
        t.geometry.flags = opaque ? VK_GEOMETRY_OPAQUE_BIT_KHR : 0;
        TrianglesOpacityMicromap b;
        b.micromap = &m;
        t.geometry.opacityMicromap = b;
        t.instanceFlags = instanceFlagCombination(inst);
        t.buildFlags = kBuildAllowDisableOpacityMicromaps;
        t.points = microTriangleCentroids(m.triangles()[0].subdivisionLevel, pointLimit);
        targets.push_back(std::move(t));
      }
  return targets;
}

// Each micromap bound without an index buffer (primitive 0 is its triangle
// 0), with and without FORCE_OPACITY_MICROMAP_2_STATE; `pointLimit`
// micro-triangle centroids at `level`.
inline std::vector<OmmTarget> unindexedTargets(const std::vector<Micromap>& micromaps,
                                               uint32_t level, uint32_t pointLimit) {
  std::vector<OmmTarget> targets;
  for (const Micromap& m : micromaps)
    for (uint32_t inst : {0u, uint32_t(kInstanceForceOpacityMicromap2State)}) {
      OmmTarget t;
      t.geometry.primitiveCount = 1;
      t.geometry.opacityMicromap = TrianglesOpacityMicromap{kIndexTypeNone, nullptr, 0, 0, &m};
      t.instanceFlags = inst;
      t.points = microTriangleCentroids(level, pointLimit);
      targets.push_back(std::move(t));
    }
  return targets;
}

// For runRegistryScene: one BLAS per micromap and opacity, instance k of it
// with custom index customIndexBase + k and `pointLimit` micro-triangle
// centroids at `level`.
inline RegScene flagMatrixScene(const std::vector<Micromap>& micromaps, uint32_t level,
                                uint32_t pointLimit = ~0u, uint32_t customIndexBase = 0) {
  const auto points = microTriangleCentroids(level, pointLimit);
  RegScene scene;
  for (const Micromap& m : micromaps)
    for (bool opaque : {false, true}) {
      RegGeometry g;
      g.opaque = opaque;
      g.hasMicromap = true;
      g.micromap = &m;
      scene.blases.push_back({{g}});
      for (uint32_t k = 0; k < 16; ++k) {
        scene.instances.push_back({uint32_t(scene.blases.size() - 1), instanceFlagCombination(k),
                                   customIndexBase + k, RegSlot::kPrepared});
        for (auto p : points)
          scene.points.push_back({uint32_t(scene.instances.size() - 1), 0, 0, p[0], p[1]});
      }
    }
  return scene;
}

// One target's micromap binding by index: primitive 0's raw index `raw` of
// index type `type`, baseTriangle `base`, the micromap or VK_NULL_HANDLE.
struct IndexCase {
  uint32_t type, raw;
  bool nullMicromap;
  uint32_t base;
};

// Each case under each of `instanceFlags`, bound to `m` (the index buffers
// are in indexData), with the micro-triangle centroids at `pointLevel`.
struct IndexCaseTargets {
  std::vector<std::vector<uint8_t>> indexData;
  std::vector<OmmTarget> targets;
};
inline IndexCaseTargets indexCaseTargets(const std::vector<IndexCase>& cases,
                                         std::initializer_list<uint32_t> instanceFlags,
                                         const Micromap& m, uint32_t pointLevel) {
  IndexCaseTargets out;
  out.indexData.resize(cases.size());
  for (size_t c = 0; c < cases.size(); ++c) {
    out.indexData[c].resize(8);
    std::memcpy(out.indexData[c].data(), &cases[c].raw, 4);
    for (uint32_t inst : instanceFlags) {
      OmmTarget t;
      t.geometry.primitiveCount = 1;
      TrianglesOpacityMicromap b;
      b.indexType = MicromapIndexType(cases[c].type);
      b.indexData = out.indexData[c].data();
      b.indexStride = indexTypeSize(cases[c].type);
      b.baseTriangle = cases[c].base;
      b.micromap = cases[c].nullMicromap ? nullptr : &m;
      t.geometry.opacityMicromap = b;
      t.instanceFlags = inst;
      t.points = microTriangleCentroids(pointLevel);
      out.targets.push_back(std::move(t));
    }
  }
  return out;
}

}  // namespace ommx::test
