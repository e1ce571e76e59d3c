// The GLSL module and the C++ core are one set of rules: over more than a
// million generated inputs, lavapipe running glsl/ommx/micromap.glsl must
// produce exactly what the C++ functions produce.
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>

#include "gpu_fixture.h"
#include "kGlslEquivalenceSpv.h"
#include "ommx/core/bird_curve.h"
#include "ommx/core/opacity_rules.h"
#include "ommx/vkutil/compute.h"

using namespace ommx;

namespace {

struct Input {
  float u, v;
  uint32_t level, dataOffset, format, microIndex, rawIndex, indexType, instanceFlags, rayFlags,
      state, bools;
};
struct Output {
  uint32_t birdIndex, decodedState, special, outcomes;
};
static_assert(sizeof(Input) == 48 && sizeof(Output) == 16);

constexpr uint32_t kDataBytes = 1 << 16;

// Barycentrics that stress the quantisation: random interior points, exact
// lattice lines and their float neighbours, the edges and corners, and
// points outside the triangle that the reference clamps.
void pickBarycentrics(std::mt19937& rng, uint32_t level, float& u, float& v) {
  std::uniform_real_distribution<float> unit(0.0f, 1.0f);
  const float n = float(1u << level);
  auto lattice = [&] {
    float x = float(rng() % ((1u << level) + 1)) / n;
    switch (rng() % 3) {
      case 0:
        return x;
      case 1:
        return std::nextafter(x, 2.0f);
      default:
        return std::nextafter(x, -1.0f);
    }
  };
  switch (rng() % 6) {
    case 0:  // interior
      u = unit(rng), v = unit(rng);
      if (u + v > 1) u = 1 - u, v = 1 - v;
      break;
    case 1:  // on lattice lines
      u = lattice(), v = lattice();
      break;
    case 2:  // on the hypotenuse, exactly or nearly
      u = lattice(), v = 1.0f - u;
      if (rng() % 2) v = std::nextafter(v, rng() % 2 ? 2.0f : -1.0f);
      break;
    case 3:  // on the other edges and corners
      u = rng() % 2 ? 0.0f : lattice(), v = rng() % 2 ? 0.0f : (rng() % 2 ? 1.0f : lattice());
      break;
    case 4: {  // clamped: outside the triangle
      std::uniform_real_distribution<float> wide(-0.5f, 1.5f);
      u = wide(rng), v = wide(rng);
      break;
    }
    default: {  // extremes
      const float specials[] = {0.0f,       -0.0f, 1.0f,  1e-30f,   -1e-30f,   0.99999994f,
                                1.0000001f, 2.0f,  -1.0f, INFINITY, -INFINITY, 0.5f};
      u = specials[rng() % std::size(specials)];
      v = specials[rng() % std::size(specials)];
      break;
    }
  }
}

Input makeInput(std::mt19937& rng, uint32_t i) {
  Input x{};
  x.level = i % 16;  // every level, evenly
  pickBarycentrics(rng, x.level, x.u, x.v);
  x.format = rng() % 2 ? kFormat2State : kFormat4State;
  x.dataOffset = rng() % (kDataBytes - 4096);
  const uint32_t bits = stateBits(x.format);
  x.microIndex = rng() % std::min<uint64_t>(microTriangleCount(x.level), 4096 * 8 / bits);
  const uint32_t types[] = {kIndexTypeNone, kIndexTypeUint8, kIndexTypeUint16, kIndexTypeUint32};
  x.indexType = types[rng() % 4];
  switch (rng() % 3) {
    case 0:
      x.rawIndex = 0xFFFFFFFFu - rng() % 6;
      break;
    case 1:
      x.rawIndex = (rng() % 2 ? 0xFFFFu : 0xFFu) - rng() % 6;
      break;
    default:
      x.rawIndex = rng();
      break;
  }
  // Every flag combination of docs/semantics.md section 4 is covered by cycling
  // through all 2^6 instance-flag and 2^11 ray-flag patterns, independently.
  x.instanceFlags = (i * 7919u) % 64u;
  x.rayFlags = (i / 64u * 104729u) % 2048u;
  x.state = rng() % 4;
  x.bools = rng() % 4;
  return x;
}

}  // namespace

TEST_F(GpuTest, GlslModuleEqualsCppCoreOnAMillionInputs) {
  constexpr uint32_t kCount = 1u << 20;
  std::mt19937 rng(20261212);
  std::vector<Input> inputs(kCount);
  for (uint32_t i = 0; i < kCount; ++i) inputs[i] = makeInput(rng, i);
  std::vector<uint8_t> data(kDataBytes);
  for (auto& b : data) b = uint8_t(rng());

  auto in = ctx().createBuffer(inputs.data(), inputs.size() * sizeof(Input),
                               VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto words = ctx().createBuffer(data.data(), data.size(), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  auto out = ctx().createBuffer(kCount * sizeof(Output), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT);
  ASSERT_TRUE(in.ok() && words.ok() && out.ok());

  vk::ComputeDispatch d;
  d.spirv = kGlslEquivalenceSpv;
  d.bindings = {{0, 0, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, in->handle()},
                {0, 1, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, words->handle()},
                {0, 2, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, out->handle()}};
  const uint32_t count = kCount;
  d.pushConstants.resize(4);
  std::memcpy(d.pushConstants.data(), &count, 4);
  d.groupCountX = kCount / 64;
  ASSERT_TRUE(vk::runCompute(ctx(), d).ok());

  const Output* o = out->as<Output>();
  uint32_t mismatches = 0;
  uint64_t ruleCombos = 0;
  for (uint32_t i = 0; i < kCount && mismatches < 20; ++i) {
    const Input& x = inputs[i];
    Output e{};
    e.birdIndex = birdCurveIndex(x.u, x.v, x.level);
    e.decodedState = uint32_t(decodeState(data.data(), x.dataOffset, x.format, x.microIndex));
    auto special = specialIndexState(x.rawIndex, x.indexType);
    e.special = special ? 0x100u | uint32_t(*special) : 0u;
    const TriangleOpacity op{(x.bools & 1u) != 0, MicromapState(x.state), (x.bools & 2u) != 0};
    e.outcomes = uint32_t(classifyTriangleCandidate(op, x.instanceFlags, x.rayFlags)) |
                 uint32_t(classifyAabbCandidate((x.bools & 2u) != 0, x.instanceFlags, x.rayFlags))
                     << 8;
    ruleCombos += 1;
    if (std::memcmp(&e, &o[i], sizeof e) != 0) {
      ++mismatches;
      ADD_FAILURE() << "input " << i << ": level " << x.level << " u "
                    << std::bit_cast<uint32_t>(x.u) << " v " << std::bit_cast<uint32_t>(x.v)
                    << " -> GLSL {" << o[i].birdIndex << ", " << o[i].decodedState << ", "
                    << o[i].special << ", " << o[i].outcomes << "} C++ {" << e.birdIndex << ", "
                    << e.decodedState << ", " << e.special << ", " << e.outcomes << "}";
    }
  }
  EXPECT_EQ(mismatches, 0u);
  EXPECT_EQ(ruleCombos, kCount);
}
