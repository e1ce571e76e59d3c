// Large random scenes (tests/random_scene.h) built and traced through
// VK_EXT_opacity_micromap and the layer, as ommx-trace --layer does it (the
// layer found in the build tree, the validation layer below it), against the
// CPU reference: what the JSON scenes of TraceCheckLayer.* cover, at the
// scale of gpu_scene_tests.
#include <gtest/gtest.h>

#include "ommx/core/reference.h"
#include "ommx/trace/layer_trace.h"
#include "random_scene.h"

using namespace ommx;

namespace {

void expectConformsThroughTheLayer(const Scene& scene, const std::string& name, size_t* rays) {
  auto traced = LayerTrace::create(scene);
  ASSERT_TRUE(traced.ok()) << name << ": " << traced.message();
  auto results = (*traced)->trace();
  ASSERT_TRUE(results.ok()) << name << ": " << results.message();
  size_t bad = 0;
  for (uint32_t i = 0; i < results->size(); ++i) {
    const std::string problem = checkRay(scene, i, (*results)[i]);
    if (!problem.empty() && ++bad <= 10) ADD_FAILURE() << name << ": " << problem;
  }
  EXPECT_EQ(bad, 0u) << name << ": of " << results->size() << " rays";
  for (const std::string& m : (*traced)->validationMessages())
    ADD_FAILURE() << name << ": validation: " << m;
  *rays += results->size();
}

}  // namespace

TEST(LayerScene, RandomExtScenesAgreeWithTheReference) {
  size_t rays = 0;
  for (uint32_t seed = 1; seed <= 4; ++seed)
    expectConformsThroughTheLayer(test::randomScene(seed, false, true),
                                  "ext scene " + std::to_string(seed), &rays);
  EXPECT_EQ(rays, 4u * 4096u);
}

// Scenes of KHR semantics: the shader declares OpacityMicromapIdKHR from a
// specialization constant, on and off.
TEST(LayerScene, RandomKhrScenesAgreeWithTheReference) {
  size_t rays = 0;
  expectConformsThroughTheLayer(test::randomScene(7, true, true), "khr scene, micromaps on", &rays);
  expectConformsThroughTheLayer(test::randomScene(8, true, false), "khr scene, micromaps off",
                                &rays);
  EXPECT_EQ(rays, 2u * 4096u);
}
