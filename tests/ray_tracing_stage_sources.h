// The ray-tracing lowering tests' shaders: GLSL stages compiled with ommx's
// front end (the GLSL module and tests/shaders/rt on the include path), and
// one lowering shared by the tests of a binary.
#pragma once

#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "ommx/glslc/glsl_frontend.h"
#include "ommx/passes/lower_ray_tracing.h"

namespace ommx::test {

// `stage` as glslang names it (rgen, rahit, ...); an error fails the test.
inline std::vector<uint32_t> compileStage(const std::string& source, const std::string& stage,
                                          const std::string& fileName = "") {
  GlslCompileOptions o;
  o.fileName = fileName.empty() ? "inline." + stage : fileName;
  o.stage = stage;
  o.includeDirs = {OMMX_GLSL_DIR, std::string(OMMX_TEST_SHADER_DIR) + "/rt"};
  auto r = compileGlsl(source, o);
  EXPECT_TRUE(r.ok()) << r.message();
  return r.ok() ? r->spirv : std::vector<uint32_t>{};
}

// A file below tests/shaders, its stage from its extension.
inline std::vector<uint32_t> compileStageFile(const std::string& relative) {
  const std::string path = std::string(OMMX_TEST_SHADER_DIR) + "/" + relative;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  const std::string source((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return compileStage(source, relative.substr(relative.rfind('.') + 1), path);
}

inline const RayTracingLowering& rayTracingLowering() {
  static const RayTracingLowering l;
  return l;
}

}  // namespace ommx::test
