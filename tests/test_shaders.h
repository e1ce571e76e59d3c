// A shader below tests/shaders compiled with ommx's GLSL front end (the GLSL
// module on the include path, the stage from the file's extension); an
// error fails the test. Targets defining OMMX_TEST_SHADER_DIR and
// OMMX_GLSL_DIR.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "ommx/glslc/glsl_frontend.h"

namespace ommx::test {

inline std::vector<uint32_t> compileShaderFile(const std::string& relative,
                                               TargetEnv env = TargetEnv::kVulkan1_2) {
  const std::string path = std::string(OMMX_TEST_SHADER_DIR) + "/" + relative;
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  const std::string source((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  GlslCompileOptions o;
  o.fileName = path;
  o.includeDirs = {OMMX_GLSL_DIR};
  o.targetEnv = env;
  auto r = compileGlsl(source, o);
  EXPECT_TRUE(r.ok()) << r.message();
  return r.ok() ? r->spirv : std::vector<uint32_t>{};
}

}  // namespace ommx::test
