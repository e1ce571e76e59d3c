// The JSON scene format of ommx-trace (docs/scene-format.md) and its result
// format. Errors name the JSON path of the problem, e.g.
// "blases[0].geometries[1].opacityMicromap.indices[3]: ...".
#pragma once

#include <string>
#include <vector>

#include "ommx/core/scene.h"
#include "ommx/core/status.h"

namespace ommx {

Result<Scene> parseSceneJson(const std::string& text);

// {"rays": [{"candidates": [...], "committed": {...}}, ...]}
std::string traceResultsJson(const std::vector<RayTrace>& traces);

}  // namespace ommx
