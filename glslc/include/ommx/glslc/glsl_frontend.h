// Compiling GLSL that uses GL_EXT_opacity_micromap_ray_query_mode with the
// packaged glslang 12, which does not know the extension. The declarations
// of gl_EnableOpacityMicromapEXT are taken out of the source before glslang
// sees it, and the module is completed afterwards the way a conforming
// compiler writes it: capability RayTracingOpacityMicromapExecutionModeKHR
// (6032), "SPV_KHR_opacity_micromap", and per entry point
// `OpExecutionModeId %main OpacityMicromapIdKHR %b` with %b an
// OpSpecConstantFalse carrying the SpecId, or OpConstantTrue/False. Shaders
// that enable GL_EXT_opacity_micromap also get capability 5381 and
// "SPV_EXT_opacity_micromap", which glslang 12 leaves out.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "ommx/core/status.h"
#include "ommx/passes/lower_ray_queries.h"

namespace ommx {

struct GlslCompileOptions {
  std::string fileName = "shader";  // for messages, include resolution and the stage
  std::string stage;  // comp, vert, frag, rgen, rchit, rmiss, ...; empty: from fileName
  std::vector<std::string> includeDirs;
  std::vector<std::pair<std::string, std::string>> defines;
  TargetEnv targetEnv = TargetEnv::kVulkan1_2;
};

struct GlslCompileResult {
  std::vector<uint32_t> spirv;
  bool rayQueryMode = false;             // GL_EXT_opacity_micromap_ray_query_mode was enabled
  std::optional<uint32_t> enableSpecId;  // layout(constant_id = N) gl_EnableOpacityMicromapEXT;
  std::optional<bool> enableConstant;    // const bool gl_EnableOpacityMicromapEXT = ...;
};

// Thread-safe. Errors carry glslang's messages ("file:line: ...").
Result<GlslCompileResult> compileGlsl(const std::string& source, const GlslCompileOptions& options);

}  // namespace ommx
