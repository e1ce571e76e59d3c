#include "spirv_module.h"

#include <spirv-tools/libspirv.h>
#include <spirv/unified1/spirv.h>

#include <algorithm>
#include <memory>

namespace ommx::spirv {
namespace {

constexpr uint32_t kMagic = 0x07230203u;
constexpr size_t kHeaderWords = 5;

bool isIdOperand(spv_operand_type_t t) {
  return t == SPV_OPERAND_TYPE_ID || t == SPV_OPERAND_TYPE_TYPE_ID ||
         t == SPV_OPERAND_TYPE_RESULT_ID || t == SPV_OPERAND_TYPE_MEMORY_SEMANTICS_ID ||
         t == SPV_OPERAND_TYPE_SCOPE_ID;
}

// Which section of the logical layout an instruction belongs to, given that
// it appears outside a function.
std::list<Instruction>* sectionOf(Module& m, uint32_t opcode, bool inFunction) {
  if (inFunction) return &m.functions;
  switch (opcode) {
    case SpvOpCapability:
      return &m.capabilities;
    case SpvOpExtension:
      return &m.extensions;
    case SpvOpExtInstImport:
      return &m.extInstImports;
    case SpvOpMemoryModel:
      return &m.memoryModel;
    case SpvOpEntryPoint:
      return &m.entryPoints;
    case SpvOpExecutionMode:
    case SpvOpExecutionModeId:
      return &m.executionModes;
    case SpvOpString:
    case SpvOpSourceExtension:
    case SpvOpSource:
    case SpvOpSourceContinued:
    case SpvOpName:
    case SpvOpMemberName:
    case SpvOpModuleProcessed:
      return &m.debug;
    case SpvOpDecorate:
    case SpvOpMemberDecorate:
    case SpvOpDecorationGroup:
    case SpvOpGroupDecorate:
    case SpvOpGroupMemberDecorate:
    case SpvOpDecorateId:
    case SpvOpDecorateString:
    case SpvOpMemberDecorateString:
      return &m.annotations;
    case SpvOpFunction:
      return &m.functions;
    default:
      return &m.globals;
  }
}

struct ParseState {
  Module* module;
  std::vector<uint32_t> sourceOffsets;  // per parsed instruction, in input words
  size_t next = 0;
  bool inFunction = false;
  std::vector<bool> defined;
  Status error;
};

spv_result_t onInstruction(void* user, const spv_parsed_instruction_t* p) {
  auto* s = static_cast<ParseState*>(user);
  Instruction inst;
  inst.words.assign(p->words, p->words + p->num_words);
  inst.sourceOffset = s->sourceOffsets[s->next++];
  for (uint16_t i = 0; i < p->num_operands; ++i) {
    const spv_parsed_operand_t& op = p->operands[i];
    if (!isIdOperand(op.type)) continue;
    const uint32_t id = p->words[op.offset];
    if (id == 0 || id >= s->module->bound) {
      s->error =
          Status::error("error: " + describe(inst) + ": id %" + std::to_string(id) +
                        " is out of bounds (bound " + std::to_string(s->module->bound) + ")");
      return SPV_ERROR_INVALID_ID;
    }
    inst.idOperands.push_back(op.offset);
    if (op.type == SPV_OPERAND_TYPE_RESULT_ID) {
      if (s->defined[id]) {
        s->error = Status::error("error: " + describe(inst) + ": result id %" + std::to_string(id) +
                                 " is defined twice");
        return SPV_ERROR_INVALID_ID;
      }
      s->defined[id] = true;
    }
  }
  if (p->type_id) inst.typeIndex = 1;
  if (p->result_id) inst.resultIndex = p->type_id ? 2 : 1;
  const uint32_t opcode = p->opcode;
  if (opcode == SpvOpFunction) s->inFunction = true;
  std::list<Instruction>* section = sectionOf(*s->module, opcode, s->inFunction);
  if (opcode == SpvOpFunctionEnd) s->inFunction = false;
  section->push_back(std::move(inst));
  return SPV_SUCCESS;
}

}  // namespace

std::string Instruction::literalString(uint32_t wordIndex) const {
  std::string out;
  for (uint32_t w = wordIndex; w < words.size(); ++w)
    for (int b = 0; b < 4; ++b) {
      const char c = char((words[w] >> (8 * b)) & 0xFF);
      if (c == 0) return out;
      out.push_back(c);
    }
  return out;
}

InstructionBuilder& InstructionBuilder::string(const std::string& s) {
  const size_t n = s.size() / 4 + 1;
  std::vector<uint32_t> w(n, 0);
  for (size_t i = 0; i < s.size(); ++i) w[i / 4] |= uint32_t(uint8_t(s[i])) << (8 * (i % 4));
  inst_.words.insert(inst_.words.end(), w.begin(), w.end());
  return *this;
}

std::string opcodeName(uint32_t opcode) {
  const char* name = spvOpcodeString(opcode);
  if (!name || std::string(name) == "unknown") return "Op<" + std::to_string(opcode) + ">";
  return std::string("Op") + name;
}

std::string describe(const Instruction& inst) {
  std::string s = inst.sourceOffset == kNoSourceOffset
                      ? std::string("new instruction")
                      : "word " + std::to_string(inst.sourceOffset);
  s += " (" + opcodeName(inst.opcode());
  if (inst.resultId()) s += " %" + std::to_string(inst.resultId());
  return s + ")";
}

Result<Module> parseModule(std::span<const uint32_t> words) {
  if (words.size() < kHeaderWords)
    return Status::error("error: module is truncated: " + std::to_string(words.size()) +
                         " words, the header alone needs 5");
  if (words[0] != kMagic) {
    char hex[16];
    std::snprintf(hex, sizeof hex, "0x%08x", words[0]);
    return Status::error(std::string("error: word 0: bad magic number ") + hex +
                         (words[0] == 0x03022307u ? " (big-endian modules are not supported)"
                                                  : " (not a SPIR-V module)"));
  }
  Module m;
  m.version = words[1];
  m.generator = words[2];
  m.bound = words[3];
  m.schema = words[4];
  if (m.bound == 0 || m.bound > 0x3FFFFFu)
    return Status::error("error: word 3: id bound " + std::to_string(m.bound) +
                         " is outside 1..4194303");

  // Walk the instruction stream once ourselves: word counts, and the two
  // instructions SPIRV-Tools 2023.1 refuses, which we set aside.
  std::vector<uint32_t> filtered(words.begin(), words.begin() + kHeaderWords);
  std::vector<uint32_t> offsets;
  filtered.reserve(words.size());
  for (size_t at = kHeaderWords; at < words.size();) {
    const uint32_t count = words[at] >> 16, opcode = words[at] & 0xFFFFu;
    if (count == 0)
      return Status::error("error: word " + std::to_string(at) + " (" + opcodeName(opcode) +
                           "): word count is 0");
    if (at + count > words.size())
      return Status::error("error: word " + std::to_string(at) + " (" + opcodeName(opcode) +
                           "): word count " + std::to_string(count) + " runs past the end of the " +
                           std::to_string(words.size()) + "-word module");
    const bool micromapCapability =
        opcode == SpvOpCapability && count == 2 &&
        words[at + 1] == kCapabilityRayTracingOpacityMicromapExecutionMode;
    const bool micromapMode = opcode == SpvOpExecutionModeId && count >= 3 &&
                              words[at + 2] == kExecutionModeOpacityMicromapId;
    if (micromapCapability || micromapMode) {
      Instruction inst;
      inst.words.assign(words.begin() + at, words.begin() + at + count);
      inst.sourceOffset = uint32_t(at);
      if (micromapMode) {
        if (count != 4)
          return Status::error("error: " + describe(inst) +
                               ": OpacityMicromapIdKHR takes exactly one <id> operand");
        inst.idOperands = {1, 3};
        for (uint16_t i : inst.idOperands)
          if (inst.words[i] == 0 || inst.words[i] >= m.bound)
            return Status::error("error: " + describe(inst) + ": id %" +
                                 std::to_string(inst.words[i]) + " is out of bounds");
      }
      m.opacityMicromapModeInstructions.push_back(std::move(inst));
    } else {
      filtered.insert(filtered.end(), words.begin() + at, words.begin() + at + count);
      offsets.push_back(uint32_t(at));
    }
    at += count;
  }

  ParseState state{&m, std::move(offsets)};
  state.defined.assign(m.bound, false);
  std::unique_ptr<spv_context_t, void (*)(spv_context)> ctx(spvContextCreate(SPV_ENV_UNIVERSAL_1_6),
                                                            spvContextDestroy);
  spv_diagnostic diagnostic = nullptr;
  const spv_result_t r = spvBinaryParse(ctx.get(), &state, filtered.data(), filtered.size(),
                                        nullptr, onInstruction, &diagnostic);
  if (r != SPV_SUCCESS) {
    std::string message;
    if (!state.error.ok()) {
      message = state.error.message();
    } else {
      // Map the parser's position (in the filtered stream) back to the input.
      std::string where = "module";
      if (diagnostic && !diagnostic->isTextSource) {
        const size_t pos = diagnostic->position.index;
        size_t k = 0, acc = kHeaderWords;
        for (; k < state.sourceOffsets.size(); ++k) {
          const uint32_t count = words[state.sourceOffsets[k]] >> 16;
          if (pos < acc + count) break;
          acc += count;
        }
        if (k < state.sourceOffsets.size()) {
          const uint32_t at = state.sourceOffsets[k];
          where = "word " + std::to_string(at) + " (" + opcodeName(words[at] & 0xFFFFu) + ")";
        }
      }
      message = "error: " + where + ": " +
                (diagnostic && diagnostic->error ? diagnostic->error : "invalid SPIR-V");
    }
    spvDiagnosticDestroy(diagnostic);
    return Status::error(message);
  }
  spvDiagnosticDestroy(diagnostic);
  // The pass relies on whole functions; spvBinaryParse does not check this.
  const Instruction* open = nullptr;
  for (const Instruction& inst : m.functions) {
    if (inst.opcode() == SpvOpFunction) {
      if (open)
        return Status::error("error: " + describe(*open) + ": function has no OpFunctionEnd");
      open = &inst;
    } else if (inst.opcode() == SpvOpFunctionEnd) {
      if (!open)
        return Status::error("error: " + describe(inst) + ": OpFunctionEnd without OpFunction");
      open = nullptr;
    }
  }
  if (open) return Status::error("error: " + describe(*open) + ": function has no OpFunctionEnd");
  return m;
}

std::vector<uint32_t> Module::serialize() const {
  std::vector<uint32_t> out = {kMagic, version, generator, bound, schema};
  for (const auto* section :
       {&capabilities, &extensions, &extInstImports, &memoryModel, &entryPoints, &executionModes,
        &debug, &annotations, &globals, &functions})
    for (const Instruction& inst : *section)
      out.insert(out.end(), inst.words.begin(), inst.words.end());
  return out;
}

}  // namespace ommx::spirv
