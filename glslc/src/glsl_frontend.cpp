#include "ommx/glslc/glsl_frontend.h"

#include <glslang/Public/ResourceLimits.h>
#include <glslang/Public/ShaderLang.h>
#include <glslang/SPIRV/GlslangToSpv.h>
#include <spirv/unified1/spirv.h>

#include <filesystem>
#include <fstream>
#include <mutex>
#include <regex>
#include <sstream>

#include "module_builder.h"
#include "spirv_module.h"

namespace ommx {
namespace {

using spirv::InstructionBuilder;

std::optional<EShLanguage> stageOf(const std::string& name) {
  static const std::pair<const char*, EShLanguage> stages[] = {
      {"vert", EShLangVertex},      {"tesc", EShLangTessControl}, {"tese", EShLangTessEvaluation},
      {"geom", EShLangGeometry},    {"frag", EShLangFragment},    {"comp", EShLangCompute},
      {"rgen", EShLangRayGen},      {"rint", EShLangIntersect},   {"rahit", EShLangAnyHit},
      {"rchit", EShLangClosestHit}, {"rmiss", EShLangMiss},       {"rcall", EShLangCallable},
      {"task", EShLangTask},        {"mesh", EShLangMesh},
  };
  for (const auto& [n, s] : stages)
    if (name == n) return s;
  return std::nullopt;
}

// Resolves #include "x" against the including file's directory, then -I.
class Includer : public glslang::TShader::Includer {
 public:
  explicit Includer(const std::vector<std::string>& dirs) : dirs_(dirs) {}
  IncludeResult* includeLocal(const char* name, const char* includer, size_t) override {
    std::vector<std::filesystem::path> candidates;
    if (includer && *includer)
      candidates.push_back(std::filesystem::path(includer).parent_path() / name);
    for (const auto& d : dirs_) candidates.push_back(std::filesystem::path(d) / name);
    return open(candidates);
  }
  IncludeResult* includeSystem(const char* name, const char*, size_t) override {
    std::vector<std::filesystem::path> candidates;
    for (const auto& d : dirs_) candidates.push_back(std::filesystem::path(d) / name);
    return open(candidates);
  }
  void releaseInclude(IncludeResult* r) override {
    if (!r) return;
    delete static_cast<std::string*>(r->userData);
    delete r;
  }

 private:
  IncludeResult* open(const std::vector<std::filesystem::path>& candidates) {
    for (const auto& p : candidates) {
      std::ifstream in(p, std::ios::binary);
      if (!in) continue;
      auto* text =
          new std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      return new IncludeResult(p.string(), text->data(), text->size(), text);
    }
    return nullptr;
  }
  std::vector<std::string> dirs_;
};

// Blanks [begin, end) of `s` but keeps its newlines, so glslang's line
// numbers still match the user's file.
void blank(std::string& s, size_t begin, size_t end) {
  for (size_t i = begin; i < end; ++i)
    if (s[i] != '\n') s[i] = ' ';
}

size_t lineOf(const std::string& s, size_t offset) {
  return 1 + size_t(std::count(s.begin(), s.begin() + offset, '\n'));
}

// `s` with its comments blanked (newlines kept), so the spellings below are
// not found inside comments.
std::string withoutComments(const std::string& s) {
  std::string out = s;
  for (size_t i = 0; i + 1 < out.size(); ++i) {
    if (out[i] == '/' && out[i + 1] == '/') {
      const size_t end = out.find('\n', i);
      blank(out, i, end == std::string::npos ? out.size() : end);
    } else if (out[i] == '/' && out[i + 1] == '*') {
      const size_t end = out.find("*/", i + 2);
      blank(out, i, end == std::string::npos ? out.size() : end + 2);
    }
  }
  return out;
}

// Takes the GL_EXT_opacity_micromap_ray_query_mode spellings out of `source`.
Status extractRayQueryMode(std::string& source, const std::string& file, GlslCompileResult& out) {
  std::string code = withoutComments(source);
  auto err = [&](size_t offset, const std::string& what) {
    return Status::error(file + ":" + std::to_string(lineOf(source, offset)) + ": error: " + what);
  };
  static const std::regex extension(
      R"(#[ \t]*extension[ \t]+GL_EXT_opacity_micromap_ray_query_mode[ \t]*:[ \t]*(require|enable|warn))");
  static const std::regex specDecl(
      R"(layout[ \t]*\([ \t]*constant_id[ \t]*=[ \t]*([0-9]+)[ \t]*\)[ \t]*gl_EnableOpacityMicromapEXT[ \t]*;)");
  static const std::regex constDecl(
      R"(const[ \t]+bool[ \t]+gl_EnableOpacityMicromapEXT[ \t]*=[ \t]*(true|false)[ \t]*;)");
  static const std::regex anyUse(R"(gl_EnableOpacityMicromapEXT)");

  // Matches are found in `code` and blanked in both.
  auto cut = [&](size_t begin, size_t end) {
    blank(source, begin, end);
    blank(code, begin, end);
  };
  std::smatch m;
  if (std::regex_search(code, m, extension)) {
    out.rayQueryMode = true;
    cut(size_t(m.position(0)), size_t(m.position(0) + m.length(0)));
  }
  size_t declarations = 0;
  for (const std::regex* r : {&specDecl, &constDecl}) {
    while (std::regex_search(code, m, *r)) {
      const size_t at = size_t(m.position(0));
      if (!out.rayQueryMode)
        return err(at,
                   "gl_EnableOpacityMicromapEXT requires #extension "
                   "GL_EXT_opacity_micromap_ray_query_mode");
      if (++declarations > 1) return err(at, "gl_EnableOpacityMicromapEXT is declared twice");
      if (r == &specDecl) {
        const unsigned long id = m[1].str().size() > 10 ? ~0ul : std::stoul(m[1].str());
        if (id > 0x7FFFFFFFul) return err(at, "constant_id " + m[1].str() + " is too large");
        out.enableSpecId = uint32_t(id);
      } else {
        out.enableConstant = m[1].str() == "true";
      }
      cut(at, at + size_t(m.length(0)));
    }
  }
  if (std::regex_search(code, m, anyUse))
    return err(size_t(m.position(0)),
               "gl_EnableOpacityMicromapEXT must be declared bare, as "
               "'layout(constant_id = N) gl_EnableOpacityMicromapEXT;' or "
               "'const bool gl_EnableOpacityMicromapEXT = true;' (and not used otherwise)");
  return {};
}

// Adds what glslang 12 leaves out of a module that uses the extensions.
Result<std::vector<uint32_t>> completeModule(const std::vector<uint32_t>& words,
                                             bool micromapExtension,
                                             const GlslCompileResult& mode) {
  auto parsed = spirv::parseModule(words);
  if (!parsed) return parsed.status();
  spirv::Module& m = *parsed;
  spirv::ModuleBuilder b(m);
  auto addCapability = [&](uint32_t c) {
    for (const auto& i : m.capabilities)
      if (i.words[1] == c) return;
    m.capabilities.push_back(InstructionBuilder(SpvOpCapability).literal(c).build());
  };
  auto addExtension = [&](const std::string& e) {
    for (const auto& i : m.extensions)
      if (i.literalString(1) == e) return;
    m.extensions.push_back(InstructionBuilder(SpvOpExtension).string(e).build());
  };
  if (micromapExtension) {
    addCapability(spirv::kCapabilityRayTracingOpacityMicromap);
    addExtension("SPV_EXT_opacity_micromap");
  }
  if (mode.rayQueryMode) {
    addCapability(spirv::kCapabilityRayTracingOpacityMicromapExecutionMode);
    addExtension("SPV_KHR_opacity_micromap");
  }
  if (mode.enableSpecId || mode.enableConstant) {
    uint32_t value;
    if (mode.enableSpecId) {
      value = b.addUnique(
          InstructionBuilder(SpvOpSpecConstantFalse).type(b.typeBool()).result(0).build());
      m.annotations.push_back(InstructionBuilder(SpvOpDecorate)
                                  .id(value)
                                  .literal(SpvDecorationSpecId)
                                  .literal(*mode.enableSpecId)
                                  .build());
    } else {
      value = b.constantBool(*mode.enableConstant);
    }
    for (const auto& ep : m.entryPoints)
      m.executionModes.push_back(InstructionBuilder(SpvOpExecutionModeId)
                                     .id(ep.words[2])
                                     .literal(spirv::kExecutionModeOpacityMicromapId)
                                     .id(value)
                                     .build());
  }
  return m.serialize();
}

}  // namespace

Result<GlslCompileResult> compileGlsl(const std::string& original,
                                      const GlslCompileOptions& options) {
  static std::once_flag init;
  std::call_once(init, [] { glslang::InitializeProcess(); });

  std::string stageName = options.stage;
  if (stageName.empty()) {
    const std::string ext = std::filesystem::path(options.fileName).extension().string();
    stageName = ext.empty() ? "" : ext.substr(1);
  }
  const auto stage = stageOf(stageName);
  if (!stage)
    return Status::error(options.fileName + ": error: unknown shader stage '" + stageName +
                         "' (use a .comp/.vert/.frag/.rgen/.rchit/.rmiss/... name or -S)");

  GlslCompileResult result;
  std::string source = original;
  if (Status s = extractRayQueryMode(source, options.fileName, result); !s) return s;
  static const std::regex micromapExt(R"(#[ \t]*extension[ \t]+GL_EXT_opacity_micromap[ \t]*:)");
  const bool micromapExtension = std::regex_search(withoutComments(source), micromapExt);

  std::string preamble;
  for (const auto& [name, value] : options.defines)
    preamble += "#define " + name + (value.empty() ? "" : " " + value) + "\n";

  glslang::TShader shader(*stage);
  const char* text = source.c_str();
  const char* name = options.fileName.c_str();
  shader.setStringsWithLengthsAndNames(&text, nullptr, &name, 1);
  shader.setPreamble(preamble.c_str());
  // kAuto compiles for Vulkan 1.2 (SPIR-V 1.5).
  const bool v13 = options.targetEnv == TargetEnv::kVulkan1_3;
  const bool v11 = options.targetEnv == TargetEnv::kVulkan1_1;
  shader.setEnvInput(glslang::EShSourceGlsl, *stage, glslang::EShClientVulkan, 100);
  shader.setEnvClient(glslang::EShClientVulkan, v13   ? glslang::EShTargetVulkan_1_3
                                                : v11 ? glslang::EShTargetVulkan_1_1
                                                      : glslang::EShTargetVulkan_1_2);
  shader.setEnvTarget(glslang::EShTargetSpv, v13   ? glslang::EShTargetSpv_1_6
                                             : v11 ? glslang::EShTargetSpv_1_3
                                                   : glslang::EShTargetSpv_1_5);
  Includer includer(options.includeDirs);
  const EShMessages messages = EShMessages(EShMsgSpvRules | EShMsgVulkanRules);
  if (!shader.parse(GetDefaultResources(), 460, false, messages, includer))
    return Status::error(std::string(shader.getInfoLog()) + shader.getInfoDebugLog());
  glslang::TProgram program;
  program.addShader(&shader);
  if (!program.link(messages)) return Status::error(std::string(program.getInfoLog()));
  std::vector<uint32_t> spirv;
  spv::SpvBuildLogger logger;
  glslang::SpvOptions spvOptions;
  glslang::GlslangToSpv(*program.getIntermediate(*stage), spirv, &logger, &spvOptions);
  auto completed = completeModule(spirv, micromapExtension, result);
  if (!completed) return completed.status();
  result.spirv = std::move(*completed);
  return result;
}

}  // namespace ommx
