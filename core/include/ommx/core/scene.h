// A complete ray-tracing scene in plain C++ values: micromaps, BLASes with
// triangle and AABB geometries (micromap bindings included), instances with
// 3x4 transforms and flags, and rays. ommx-trace reads it from JSON
// (docs/scene-format.md); the CPU reference traces it; the device builder
// turns it into driver acceleration structures plus ommx tables.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "ommx/core/micromap.h"
#include "ommx/core/status.h"

namespace ommx {

struct SceneMicromapBinding {
  int32_t micromap = -1;  // index into Scene::micromaps, -1 for null
  uint32_t indexType = kIndexTypeNone;
  std::vector<int64_t> indices;  // per triangle; -1..-4 are the special indices
  uint32_t baseTriangle = 0;
};

struct SceneGeometry {
  bool aabbs = false;
  bool opaque = false;
  std::vector<std::array<float, 3>> vertices;  // triangles
  std::vector<uint32_t> indices;               // triangles; empty: non-indexed
  std::vector<std::array<float, 6>> boxes;     // AABBs: min xyz, max xyz
  std::optional<SceneMicromapBinding> opacityMicromap;

  uint32_t primitiveCount() const {
    if (aabbs) return uint32_t(boxes.size());
    return uint32_t(indices.empty() ? vertices.size() / 3 : indices.size() / 3);
  }
  std::array<uint32_t, 3> triangle(uint32_t p) const {
    if (indices.empty()) return {3 * p, 3 * p + 1, 3 * p + 2};
    return {indices[3 * p], indices[3 * p + 1], indices[3 * p + 2]};
  }
};

struct SceneBlas {
  uint32_t buildFlags = 0;
  bool partitionOpaqueTriangles = false;  // EmulatedBlasOptions::partitionOpaqueTriangles
  std::vector<SceneGeometry> geometries;
};

struct SceneInstance {
  uint32_t blas = 0;
  std::array<std::array<float, 4>, 3> transform{{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}}};
  uint32_t mask = 0xFF;
  uint32_t customIndex = 0;
  uint32_t flags = 0;
};

struct SceneRay {
  std::array<float, 3> origin{}, direction{0, 0, -1};
  float tMin = 0, tMax = 100;
  uint32_t cullMask = 0xFF;
  uint32_t flags = 0;
  bool confirm = false;  // candidatePolicy "confirm": confirm triangles, generate AABB hits
};

struct Scene {
  bool khr = false;                   // "mode": "khr": OpacityMicromapIdKHR from a spec constant
  bool enableOpacityMicromap = true;  // its value (khr only)
  std::vector<Micromap> micromaps;
  std::vector<SceneBlas> blases;
  std::vector<SceneInstance> instances;
  std::vector<SceneRay> rays;

  bool micromapsApply() const { return !khr || enableOpacityMicromap; }
};

// Checks cross references: BLAS and micromap indices, vertex indices,
// micromap indices against their micromaps. Errors name the element
// ("blases[0].geometries[1].opacityMicromap.indices[3]: ...").
Status validateScene(const Scene& scene);

// What one ray did: the candidates returned to the shader, and the hit it
// committed. Types: 0 none, 1 triangle, 2 AABB (the committed-type values of
// the ray query API).
struct TraceCandidate {
  uint32_t type = 0, instance = 0, geometry = 0, primitive = 0;
  float t = 0;
};
struct TraceHit {
  uint32_t type = 0, instance = 0, geometry = 0, primitive = 0;
  float t = 0, u = 0, v = 0;
};
struct RayTrace {
  std::vector<TraceCandidate> candidates;
  TraceHit committed;
};

}  // namespace ommx
