// Large random scenes for the conformance tests (gpu_scene_test.cpp through
// the library, layer/layer_scene_test.cpp through the layer): many instances
// with transforms and every flag pattern, several geometries per BLAS,
// shared micromaps (one lossy), null micromaps, every index type, AABBs,
// 4096 rays down -z with random flags.
#pragma once

#include <cstdint>

#include "ommx/core/scene.h"

namespace ommx::test {

// `partition`: BLASes ask for partitionOpaqueTriangles (and get FULLY_OPAQUE
// special indices, the partition's own case).
Scene randomScene(uint32_t seed, bool khr, bool enable, bool partition = false);

}  // namespace ommx::test
