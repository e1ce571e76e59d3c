#include "spirv_module.h"

#include <spirv-tools/libspirv.h>
#include <spirv/unified1/spirv.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <memory>
#include <optional>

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

// Instructions the packaged grammar (SPIRV-Tools 2023.1) does not know whose
// layout ommx does: they never reach spvBinaryParse. An entry matches an
// instruction by opcode and, where `enumWord` is set, the enum value(s) at
// those words; a match must then have exactly `wordCount` words.
struct NewInstruction {
  const char* name;
  uint32_t opcode;
  uint8_t enumWord = 0, enumWord2 = 0;  // word indices of the identifying enums; 0: none
  uint32_t enumValue = 0, enumValue2 = 0;
  uint8_t wordCount;
  uint8_t typeIndex = 0, resultIndex = 0;
  std::array<uint8_t, 4> ids{};  // word indices of <id> operands (type and result included)
  bool setAside = false;         // kept in Module::opacityMicromapModeInstructions
};

constexpr uint32_t kOpRayQueryGetIntersectionTriangleVertexPositionsKHR = 5340;
constexpr uint32_t kCapabilityRayTracingPositionFetchKHR = 5336;
constexpr uint32_t kCapabilityRayQueryPositionFetchKHR = 5391;
constexpr uint32_t kBuiltInHitTriangleVertexPositionsKHR = 5335;

constexpr NewInstruction kNewInstructions[] = {
    // SPV_KHR_opacity_micromap; the pass removes both.
    {.name = "OpCapability 6032 (opacity micromap execution mode)",
     .opcode = SpvOpCapability,
     .enumWord = 1,
     .enumValue = kCapabilityRayTracingOpacityMicromapExecutionMode,
     .wordCount = 2,
     .setAside = true},
    {.name = "OpExecutionModeId OpacityMicromapIdKHR, which takes exactly one <id> operand,",
     .opcode = SpvOpExecutionModeId,
     .enumWord = 2,
     .enumValue = kExecutionModeOpacityMicromapId,
     .wordCount = 4,
     .ids = {1, 3},
     .setAside = true},
    // SPV_KHR_ray_tracing_position_fetch, carried through.
    {.name = "OpCapability RayTracingPositionFetchKHR",
     .opcode = SpvOpCapability,
     .enumWord = 1,
     .enumValue = kCapabilityRayTracingPositionFetchKHR,
     .wordCount = 2},
    {.name = "OpCapability RayQueryPositionFetchKHR",
     .opcode = SpvOpCapability,
     .enumWord = 1,
     .enumValue = kCapabilityRayQueryPositionFetchKHR,
     .wordCount = 2},
    {.name = "OpDecorate BuiltIn HitTriangleVertexPositionsKHR",
     .opcode = SpvOpDecorate,
     .enumWord = 2,
     .enumWord2 = 3,
     .enumValue = SpvDecorationBuiltIn,
     .enumValue2 = kBuiltInHitTriangleVertexPositionsKHR,
     .wordCount = 4,
     .ids = {1}},
    {.name = "OpMemberDecorate BuiltIn HitTriangleVertexPositionsKHR",
     .opcode = SpvOpMemberDecorate,
     .enumWord = 3,
     .enumWord2 = 4,
     .enumValue = SpvDecorationBuiltIn,
     .enumValue2 = kBuiltInHitTriangleVertexPositionsKHR,
     .wordCount = 5,
     .ids = {1}},
    // Result type, result, ray query, intersection (candidate or committed).
    {.name = "OpRayQueryGetIntersectionTriangleVertexPositionsKHR",
     .opcode = kOpRayQueryGetIntersectionTriangleVertexPositionsKHR,
     .wordCount = 5,
     .typeIndex = 1,
     .resultIndex = 2,
     .ids = {1, 2, 3, 4}},
};

const NewInstruction* newInstruction(std::span<const uint32_t> inst) {
  const uint32_t opcode = inst[0] & 0xFFFFu;
  for (const NewInstruction& n : kNewInstructions) {
    if (n.opcode != opcode) continue;
    if (n.enumWord && (inst.size() <= n.enumWord || inst[n.enumWord] != n.enumValue)) continue;
    if (n.enumWord2 && (inst.size() <= n.enumWord2 || inst[n.enumWord2] != n.enumValue2)) continue;
    return &n;
  }
  return nullptr;
}

bool grammarKnowsOpcode(uint32_t opcode) {
  const char* name = spvOpcodeString(opcode);
  return name && std::strcmp(name, "unknown") != 0;
}

// Whether spvBinaryParse's message says the grammar lacks something (an
// enum value, operands a newer grammar adds, an instruction set), rather
// than that the module is malformed.
bool grammarGap(const std::string& message) {
  return (message.rfind("Invalid ", 0) == 0 && message.find(" operand: ") != std::string::npos) ||
         message.find("expected no more operands after") != std::string::npos ||
         message.rfind("Invalid opcode", 0) == 0 ||
         message.rfind("Invalid extended instruction", 0) == 0 ||
         message.find("does not reference an OpExtInstImport") != std::string::npos;
}

// Opcodes whose structure the passes depend on, or which they rewrite: an
// instruction of these with an operand the grammar lacks is refused.
bool mustBeUnderstood(uint32_t opcode) {
  switch (opcode) {
    case SpvOpFunction:
    case SpvOpFunctionParameter:
    case SpvOpFunctionEnd:
    case SpvOpFunctionCall:
    case SpvOpLabel:
    case SpvOpEntryPoint:
    case SpvOpMemoryModel:
    case SpvOpTypeFunction:
    case SpvOpTraceRayKHR:
      return true;
    default:
      return (opcode >= SpvOpRayQueryInitializeKHR &&
              opcode <= SpvOpRayQueryGetIntersectionTypeKHR) ||
             (opcode >= SpvOpRayQueryGetRayTMinKHR &&
              opcode <= SpvOpRayQueryGetIntersectionWorldToObjectKHR);
  }
}

// An instruction that does not go through spvBinaryParse, in input order.
struct Held {
  uint32_t at = 0;                        // word offset in the input
  const NewInstruction* known = nullptr;  // its layout, or null: opaque
  std::string why;                        // opaque: what the grammar lacks
};

struct ParseState {
  Module* module;
  std::span<const uint32_t> words;      // the input
  std::vector<uint32_t> sourceOffsets;  // per parsed instruction, in input words
  std::vector<Held> held;
  size_t next = 0, nextHeld = 0;
  bool inFunction = false;
  std::list<Instruction>* lastSection = nullptr;
  std::vector<bool> defined;
  Status error;
};

Status checkIds(ParseState& s, const Instruction& inst, uint16_t resultIndex) {
  for (uint16_t i : inst.idOperands) {
    const uint32_t id = inst.words[i];
    if (id == 0 || id >= s.module->bound)
      return Status::error("error: " + describe(inst) + ": id %" + std::to_string(id) +
                           " is out of bounds (bound " + std::to_string(s.module->bound) + ")");
    if (i == resultIndex) {
      if (s.defined[id])
        return Status::error("error: " + describe(inst) + ": result id %" + std::to_string(id) +
                             " is defined twice");
      s.defined[id] = true;
    }
  }
  return {};
}

void place(ParseState& s, Instruction inst) {
  const uint32_t opcode = inst.opcode();
  std::list<Instruction>* section;
  if (!inst.opaque || grammarKnowsOpcode(opcode)) {
    if (opcode == SpvOpFunction) s.inFunction = true;
    section = sectionOf(*s.module, opcode, s.inFunction);
    if (opcode == SpvOpFunctionEnd) s.inFunction = false;
  } else {
    // An unknown opcode stays where it is: in its function, or after the
    // instruction before it. The sections before the debug one hold only
    // their fixed opcodes (OpCapability ... OpExecutionMode), which the
    // passes read by position: an unknown opcode there starts the debug
    // section, the first that may hold new instructions (in a valid module
    // nothing of the fixed sections follows it, so the order is the same).
    Module& m = *s.module;
    const bool fixed = !s.lastSection || s.lastSection == &m.capabilities ||
                       s.lastSection == &m.extensions || s.lastSection == &m.extInstImports ||
                       s.lastSection == &m.memoryModel || s.lastSection == &m.entryPoints ||
                       s.lastSection == &m.executionModes;
    section = s.inFunction ? &m.functions : fixed ? &m.debug : s.lastSection;
  }
  section->push_back(std::move(inst));
  s.lastSection = section;
}

// Places the held instruction `h` in the module.
Status placeHeld(ParseState& s, const Held& h) {
  const uint32_t count = s.words[h.at] >> 16;
  Instruction inst;
  inst.words.assign(s.words.begin() + h.at, s.words.begin() + h.at + count);
  inst.sourceOffset = h.at;
  if (h.known) {
    const NewInstruction& n = *h.known;
    if (count != n.wordCount)
      return Status::error("error: " + describe(inst) + ": " + n.name + " has " +
                           std::to_string(count) + " words, not " + std::to_string(n.wordCount));
    for (uint8_t i : n.ids)
      if (i) inst.idOperands.push_back(i);
    inst.typeIndex = n.typeIndex;
    inst.resultIndex = n.resultIndex;
    if (Status st = checkIds(s, inst, n.resultIndex); !st) return st;
    if (n.setAside) {
      s.module->opacityMicromapModeInstructions.push_back(std::move(inst));
      return {};
    }
    place(s, std::move(inst));
    return {};
  }
  if (mustBeUnderstood(inst.opcode()))
    return Status::error("error: " + describe(inst) + ": " + h.why +
                         "; ommx must understand this instruction to lower the module");
  inst.opaque = true;
  for (uint16_t i = 1; i < count; ++i)
    if (inst.words[i] != 0 && inst.words[i] < s.module->bound) inst.idOperands.push_back(i);
  place(s, std::move(inst));
  return {};
}

Status placeHeldBefore(ParseState& s, uint32_t at) {
  while (s.nextHeld < s.held.size() && s.held[s.nextHeld].at < at)
    if (Status st = placeHeld(s, s.held[s.nextHeld++]); !st) return st;
  return {};
}

spv_result_t onInstruction(void* user, const spv_parsed_instruction_t* p) {
  auto* s = static_cast<ParseState*>(user);
  Instruction inst;
  inst.words.assign(p->words, p->words + p->num_words);
  inst.sourceOffset = s->sourceOffsets[s->next++];
  if (Status st = placeHeldBefore(*s, inst.sourceOffset); !st) {
    s->error = st;
    return SPV_ERROR_INVALID_BINARY;
  }
  uint16_t resultIndex = 0;
  for (uint16_t i = 0; i < p->num_operands; ++i) {
    const spv_parsed_operand_t& op = p->operands[i];
    if (!isIdOperand(op.type)) continue;
    inst.idOperands.push_back(op.offset);
    if (op.type == SPV_OPERAND_TYPE_RESULT_ID) resultIndex = op.offset;
  }
  if (Status st = checkIds(*s, inst, resultIndex); !st) {
    s->error = st;
    return SPV_ERROR_INVALID_ID;
  }
  if (p->type_id) inst.typeIndex = 1;
  if (p->result_id) inst.resultIndex = p->type_id ? 2 : 1;
  place(*s, std::move(inst));
  return SPV_SUCCESS;
}

// What one spvBinaryParse of the module gives: the module, an error, or the
// offset of an instruction the grammar lacks something of (to hold back and
// parse again).
struct Attempt {
  Status error;
  std::optional<std::pair<uint32_t, std::string>> gap;  // offset, the parser's message
};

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
  if (opcode == kOpRayQueryGetIntersectionTriangleVertexPositionsKHR)
    return "OpRayQueryGetIntersectionTriangleVertexPositionsKHR";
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
  if (inst.opaque) s += ", of a layout the SPIR-V grammar ommx was built with does not give";
  return s + ")";
}

namespace {

// One spvBinaryParse of the instructions not in `state.held`.
Attempt parseOnce(ParseState& state) {
  const std::span<const uint32_t> words = state.words;
  std::vector<uint32_t> filtered(words.begin(), words.begin() + kHeaderWords);
  filtered.reserve(words.size());
  size_t h = 0;
  for (size_t at = kHeaderWords; at < words.size();) {
    const uint32_t count = words[at] >> 16;
    if (h < state.held.size() && state.held[h].at == at) {
      ++h;
    } else {
      filtered.insert(filtered.end(), words.begin() + at, words.begin() + at + count);
      state.sourceOffsets.push_back(uint32_t(at));
    }
    at += count;
  }
  std::unique_ptr<spv_context_t, void (*)(spv_context)> ctx(spvContextCreate(SPV_ENV_UNIVERSAL_1_6),
                                                            spvContextDestroy);
  spv_diagnostic diagnostic = nullptr;
  spv_result_t r = spvBinaryParse(ctx.get(), &state, filtered.data(), filtered.size(), nullptr,
                                  onInstruction, &diagnostic);
  if (r == SPV_SUCCESS) state.error = placeHeldBefore(state, uint32_t(words.size()));
  Attempt out;
  if (r == SPV_SUCCESS || !state.error.ok()) {
    out.error = state.error;
  } else {
    // The parser's position is the failing instruction's number (from 1) in
    // the filtered stream.
    const std::string message =
        diagnostic && diagnostic->error ? diagnostic->error : "invalid SPIR-V";
    const size_t k = diagnostic && !diagnostic->isTextSource ? diagnostic->position.index : 0;
    std::string where = "module";
    if (k >= 1 && k <= state.sourceOffsets.size()) {
      const uint32_t at = state.sourceOffsets[k - 1];
      if (grammarGap(message)) {
        out.gap.emplace(at, message);
      } else {
        where = "word " + std::to_string(at) + " (" + opcodeName(words[at] & 0xFFFFu) + ")";
      }
    }
    if (!out.gap) out.error = Status::error("error: " + where + ": " + message);
  }
  spvDiagnosticDestroy(diagnostic);
  return out;
}

}  // namespace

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
  Module header;
  header.version = words[1];
  header.generator = words[2];
  header.bound = words[3];
  header.schema = words[4];
  if (header.bound == 0 || header.bound > 0x3FFFFFu)
    return Status::error("error: word 3: id bound " + std::to_string(header.bound) +
                         " is outside 1..4194303");

  // Walk the instruction stream once ourselves: word counts, and what
  // spvBinaryParse would refuse for want of grammar (kNewInstructions,
  // unknown opcodes), held back.
  std::vector<Held> held;
  for (size_t at = kHeaderWords; at < words.size();) {
    const uint32_t count = words[at] >> 16, opcode = words[at] & 0xFFFFu;
    if (count == 0)
      return Status::error("error: word " + std::to_string(at) + " (" + opcodeName(opcode) +
                           "): word count is 0");
    if (at + count > words.size())
      return Status::error("error: word " + std::to_string(at) + " (" + opcodeName(opcode) +
                           "): word count " + std::to_string(count) + " runs past the end of the " +
                           std::to_string(words.size()) + "-word module");
    if (const NewInstruction* n = newInstruction(words.subspan(at, count)))
      held.push_back({uint32_t(at), n, {}});
    else if (!grammarKnowsOpcode(opcode))
      held.push_back({uint32_t(at), nullptr,
                      "the SPIR-V grammar ommx was built with "
                      "(SPIRV-Tools " +
                          std::string(spvSoftwareVersionString()) + ") does not know opcode " +
                          std::to_string(opcode)});
    at += count;
  }

  // Each instruction the parser then finds a grammar gap in is held back
  // too, and the module parsed again (one more parse per such instruction).
  for (;;) {
    Module m = header;
    ParseState state{&m, words};
    state.held = held;
    state.defined.assign(m.bound, false);
    Attempt attempt = parseOnce(state);
    if (attempt.gap) {
      const auto& [at, message] = *attempt.gap;
      Held h{at, nullptr,
             "the SPIR-V grammar ommx was built with (SPIRV-Tools " +
                 std::string(spvSoftwareVersionString()) + ") does not know it: " + message};
      auto pos = std::lower_bound(held.begin(), held.end(), at,
                                  [](const Held& x, uint32_t a) { return x.at < a; });
      if (pos != held.end() && pos->at == at)  // cannot happen: held back already
        return Status::error("error: word " + std::to_string(at) + ": " + message);
      held.insert(pos, std::move(h));
      continue;
    }
    if (!attempt.error.ok()) return attempt.error;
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
}

bool readsRayQueryOnly(uint32_t opcode) {
  return opcode == kOpRayQueryGetIntersectionTriangleVertexPositionsKHR;
}

Status refuseOpaqueUses(const Module& m, const std::set<uint32_t>& ids, const std::string& what) {
  if (ids.empty()) return {};
  for (const auto* section :
       {&m.capabilities, &m.extensions, &m.extInstImports, &m.memoryModel, &m.entryPoints,
        &m.executionModes, &m.debug, &m.annotations, &m.globals, &m.functions})
    for (const Instruction& inst : *section) {
      if (!inst.opaque) continue;
      for (uint16_t i : inst.idOperands)
        if (ids.count(inst.words[i]))
          return Status::error("error: " + describe(inst) + ": its word " + std::to_string(i) +
                               " may be %" + std::to_string(inst.words[i]) + ", " + what +
                               ", and the SPIR-V grammar ommx was built with does not give this "
                               "instruction's layout: it cannot be carried through");
    }
  return {};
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
