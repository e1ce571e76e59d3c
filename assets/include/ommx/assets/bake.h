// Baking opacity micromaps from alpha textures: the micromap build inputs
// (VkMicromapUsageKHR histogram, VkMicromapTriangleKHR records, state data)
// and the per-triangle index buffer for a mesh whose material is alpha tested.
//
// 4-state output is conservative with respect to the alpha test: a
// micro-triangle is opaque only if the test passes at every point of it,
// transparent only if it fails at every point, unknown otherwise (the
// application's any-hit/alpha test then decides, so images equal shader alpha
// testing). The filtered alpha is evaluated exactly: bilinear filtering is
// bounded on each texel cell from its four taps and, where that does not
// decide, by the exact extremes of the bilinear patch over the clipped
// micro-triangle.
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "ommx/core/micromap.h"
#include "ommx/core/status.h"

namespace ommx {

// One image of a mip chain, one alpha value per texel, row-major, texel
// (x, y) at index y * width + x, texel centre at UV ((x+0.5)/w, (y+0.5)/h).
struct AlphaImage {
  uint32_t width = 0, height = 0;
  std::vector<float> alpha;
  static AlphaImage fromUnorm8(uint32_t width, uint32_t height, std::span<const uint8_t> texels,
                               uint32_t stride = 1, uint32_t channel = 0);
};

enum class AlphaCompare {
  kGreater,
  kGreaterEqual,
  kLess,
  kLessEqual
};  // opaque where alpha <op> cutoff
enum class TextureFilter { kNearest, kBilinear };
enum class TextureAddress { kClampToEdge, kRepeat, kMirroredRepeat, kClampToBorder };

// The alpha test the renderer uses.
struct AlphaTest {
  float cutoff = 0.5f;
  AlphaCompare compare = AlphaCompare::kGreater;
  TextureFilter filter = TextureFilter::kBilinear;
  TextureAddress addressU = TextureAddress::kClampToEdge, addressV = TextureAddress::kClampToEdge;
  float border = 0.0f;    // alpha outside the texture under kClampToBorder
  uint32_t mipLevel = 0;  // which image of the chain the renderer samples
  // Values closer than this to the cutoff count as both passing and failing,
  // so float evaluation in a shader never contradicts the bake.
  float margin = 1e-5f;

  bool passes(float alpha) const;
};

enum class UnknownResolution { kOpaque, kTransparent, kMajority };  // 2-state output only

struct BakeProgress {
  uint32_t trianglesDone = 0, triangleCount = 0;
};

struct BakeOptions {
  uint32_t format = kFormat4State;
  // Fixed level, or automatic per triangle from its texel footprint.
  bool automaticLevel = false;
  uint32_t subdivisionLevel = 5;        // fixed level
  uint32_t maxSubdivisionLevel = 10;    // automatic: upper bound
  float texelsPerMicroTriangle = 1.0f;  // automatic: target footprint of one micro-triangle
  // 0: no budget. Otherwise the baker lowers levels, where that adds the least
  // unknown area per byte saved, until the state data fits.
  uint64_t memoryBudget = 0;
  // The classification holds one byte per micro-triangle of every distinct
  // triangle; a bake that would need more than this many bytes is refused
  // before it starts (0: no limit).
  uint64_t maxWorkingBytes = uint64_t(2) << 30;
  // Automatic: bake up to `refineLevels` finer than the footprint rule, then
  // lower levels as for memoryBudget until the state data fits it or, with no
  // budget, the bytes the footprint rule alone would use: the same bytes,
  // spent where they remove the most unknown area.
  bool redistribute = false;
  uint32_t refineLevels = 1;
  UnknownResolution resolve2State = UnknownResolution::kMajority;
  bool allowUint8Indices = true;  // UINT8 indices are KHR only
  bool specialIndices = true;     // whole triangles of one state become special indices
  bool deduplicate = true;        // identical UVs and identical states are stored once
  uint32_t threads = 0;           // 0: one per core
  // Called from the calling thread about every 10 ms; return false to cancel.
  std::function<bool(const BakeProgress&)> progress;
};

struct BakeMesh {
  std::span<const float> uvs;           // two floats per vertex
  std::span<const uint32_t> indices32;  // three per triangle; or
  std::span<const uint16_t> indices16;  // or neither: non-indexed
  std::span<const AlphaImage> mips;     // mip chain (at least AlphaTest::mipLevel + 1 images)
};

struct BakeStats {
  uint64_t microTriangles = 0;
  uint64_t perState[4] = {0, 0, 0, 0};  // transparent, opaque, unknown-transparent, unknown-opaque
  uint32_t triangles = 0, specialTriangles = 0, uniqueMicromapTriangles = 0;
  uint32_t uvDuplicates = 0, stateDuplicates = 0;
  uint64_t dataBytes = 0, recordBytes = 0, indexBytes = 0;
  double setupSeconds = 0, classifySeconds = 0, packSeconds = 0;
  std::string summary() const;
};

struct BakeResult {
  std::vector<MicromapUsageKHR> usage;
  std::vector<MicromapTriangleKHR> triangles;
  std::vector<uint8_t> data;
  MicromapIndexType indexType = kIndexTypeUint32;
  std::vector<uint8_t> indices;        // one per mesh triangle, at the index type's width
  std::vector<int64_t> signedIndices;  // the same, special indices as -1..-4 (glTF's form)
  std::vector<uint32_t> levels;        // per mesh triangle, the level it was baked at
  BakeStats stats;

  Result<Micromap> micromap() const;
  // The VkAccelerationStructureTrianglesOpacityMicromapKHR fields for it.
  TrianglesOpacityMicromap binding(const Micromap* micromap) const;
};

Result<BakeResult> bakeOpacityMicromap(const BakeMesh& mesh, const AlphaTest& test,
                                       const BakeOptions& options = {});

// The exact filtered alpha at UV (u, v), as the bake models the renderer.
float sampleAlpha(const AlphaImage& image, const AlphaTest& test, double u, double v);

// A debug picture: the texture in UV space (grey), each micro-triangle's
// state drawn over it (transparent blue, opaque green, unknown red/orange).
Status writeBakeDebugPng(const std::string& path, const BakeMesh& mesh, const AlphaTest& test,
                         const BakeResult& result, uint32_t size = 1024);

}  // namespace ommx
