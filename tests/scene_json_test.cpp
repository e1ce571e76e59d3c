// Scene files: every parser error and out-of-range value is a
// one-line Status naming the JSON path; no exception escapes; scenes whose
// reference trace would run for hours are refused up front.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>

#include "ommx/trace/scene_json.h"

using namespace ommx;
namespace fs = std::filesystem;

namespace {

std::string readText(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void expectRefused(const std::string& text, const std::string& fragment,
                   const SceneLimits& limits = {}) {
  auto r = parseSceneJson(text, limits);
  ASSERT_FALSE(r.ok()) << "accepted; expected: " << fragment;
  EXPECT_NE(r.message().find(fragment), std::string::npos) << r.message();
  EXPECT_EQ(r.message().find('\n'), std::string::npos) << r.message();
}

const char* kOneTriangle = R"({"blases": [{"geometries": [{"type": "triangles",
    "vertices": [[0,0,0],[1,0,0],[0,1,0]]}]}], "instances": [{"blas": 0}], "rays": [%RAYS%]})";

std::string withRays(const std::string& rays) {
  std::string s = kOneTriangle;
  return s.replace(s.find("%RAYS%"), 6, rays);
}

}  // namespace

TEST(SceneJson, ANumberThatOverflowsADoubleNamesItsPath) {
  // Used to throw json::out_of_range past the handler and abort ommx-trace.
  expectRefused(readText(fs::path(OMMX_TESTDATA_DIR) / "scenes" / "overflowing_number.json"),
                "scene: rays[0].origin[2]: invalid JSON at line 1, column");
  expectRefused(withRays(R"({"origin": [0,0,1], "direction": [0,0,-1], "tMax": 1e999})"),
                "number overflow parsing '1e999'");
}

TEST(SceneJson, NumbersOutsideTheFloatRange) {
  expectRefused(withRays(R"({"origin": [0,0,1], "direction": [0,0,-1], "tMax": 1e300})"),
                "rays[0].tMax: 1e+300 is outside the float range");
  expectRefused(R"({"blases": [{"geometries": [{"type": "triangles",
      "vertices": [[0,0,0],[1,0,0],[0,-4e38,0]]}]}], "instances": [], "rays": []})",
                "blases[0].geometries[0].vertices[2][1]: -4e+38 is outside the float range");
}

TEST(SceneJson, SyntaxErrorsNameThePathAndLine) {
  expectRefused("{\"blases\": [], \"instances\": [],\n \"rays\": [{\"origin\": [0, 0,",
                "scene: rays[0].origin[2]: invalid JSON at line 2, column");
  expectRefused("{\"blases\": [{\"geometries\": [}]}",
                "scene: blases[0].geometries[0]: invalid JSON");
  expectRefused("", "scene: invalid JSON at line 1, column 1");
}

TEST(SceneJson, ControlCharactersInTheInputStayOnOneLine) {
  // Found by the fuzzer: a key holding a newline was echoed into the error.
  const std::string fuzz =
      readText(fs::path(OMMX_TESTDATA_DIR) / "scenes" / "control_character_in_key.json");
  expectRefused(fuzz, "\\x0a");
  expectRefused(withRays("{\"origin\": [0,0,1], \"direction\": [0,0,-1], \"flags\": [\"A\\nB\"]}"),
                "rays[0].flags[0]: unknown flag \"A\\x0aB\"");
}

TEST(SceneJson, OutOfRangeValuesNameThePath) {
  expectRefused(withRays(R"({"origin": [0,0,1], "direction": [0,0,-1], "cullMask": 256})"),
                "rays[0].cullMask: 256 is outside 0..255");
  expectRefused(withRays(R"({"origin": [0,0,1], "direction": [0,0,-1], "cullMask": 2.5})"),
                "rays[0].cullMask: expected an integer");
  expectRefused(R"({"blases": [], "instances": [{"blas": -1}], "rays": []})",
                "instances[0].blas: -1 is outside 0..4294967295");
  expectRefused(R"({"blases": [], "instances": [{"blas": 0}], "rays": []})",
                "instances[0].blas: 0 is past the 0 blases");
}

TEST(SceneJson, WorkBeyondTheLimitIsRefusedUpFront) {
  const std::string ray = R"({"origin": [0.2,0.2,1], "direction": [0,0,-1]})";
  const std::string scene = withRays(ray + "," + ray + "," + ray);
  SceneLimits limits;
  limits.maxRayPrimitiveTests = 2;
  expectRefused(
      scene, "scene: 3 rays x 1 instanced primitives = 3 ray-primitive tests, above the limit of 2",
      limits);
  limits.maxRayPrimitiveTests = 3;
  EXPECT_TRUE(parseSceneJson(scene, limits).ok());
}

TEST(SceneJson, EveryTestSceneParses) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(fs::path(OMMX_TESTDATA_DIR) / ".." / "scenes")) {
    auto r = parseSceneJson(readText(e.path()));
    EXPECT_TRUE(r.ok()) << e.path() << ": " << r.message();
    ++n;
  }
  EXPECT_GE(n, 6u);
}
