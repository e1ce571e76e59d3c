// The JSON scene format of ommx-trace (docs/scene-format.md) and its result
// format. Errors name the JSON path of the problem, e.g.
// "blases[0].geometries[1].opacityMicromap.indices[3]: ...".
#pragma once

#include <string>
#include <vector>

#include "ommx/core/scene.h"
#include "ommx/core/status.h"

namespace ommx {

struct SceneLimits {
  // Rays times the primitives of every instance: the CPU reference's work.
  // A scene above it is refused with the number it would need (0: no limit).
  uint64_t maxRayPrimitiveTests = uint64_t(1) << 30;
};

// Never throws: malformed JSON (with the path and line of the problem),
// out-of-range values and broken cross references are a Status.
Result<Scene> parseSceneJson(const std::string& text, const SceneLimits& limits = {});

// {"rays": [{"candidates": [...], "committed": {...}}, ...]}
std::string traceResultsJson(const std::vector<RayTrace>& traces);

}  // namespace ommx
