// A small, owned SPIR-V IR: just enough structure for the lowering pass to
// read a module top-down, rewrite instructions in place, add new ones and
// write it back. Parsing is SPIRV-Tools' spvBinaryParse (so every operand's
// kind is known and ids can be remapped generically). SPIR-V newer than the
// packaged SPIRV-Tools (2023.1) is carried through: the instructions whose
// layout ommx knows (kNewInstructions in spirv_module.cpp: opacity micromap,
// ray tracing position fetch) are taken out before spvBinaryParse and given
// that layout; any other instruction whose opcode or enum operand the
// grammar does not know is kept verbatim, in its section and place, marked
// `opaque`.
#pragma once

#include <cstdint>
#include <list>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "ommx/constants.h"
#include "ommx/core/status.h"

namespace ommx::spirv {

// Enumerants the packaged SPIR-V headers predate.
inline constexpr uint32_t kCapabilityRayTracingOpacityMicromap =
    OMMX_SPV_CAPABILITY_RAY_TRACING_OPACITY_MICROMAP;
inline constexpr uint32_t kCapabilityRayTracingOpacityMicromapExecutionMode =
    OMMX_SPV_CAPABILITY_OPACITY_MICROMAP_EXECUTION_MODE;
inline constexpr uint32_t kExecutionModeOpacityMicromapId =
    OMMX_SPV_EXECUTION_MODE_OPACITY_MICROMAP_ID;
inline constexpr uint32_t kNoSourceOffset = UINT32_MAX;

struct Instruction {
  std::vector<uint32_t> words;              // the whole instruction, header word first
  std::vector<uint16_t> idOperands;         // word indices (into `words`) that hold ids
  uint16_t typeIndex = 0;                   // word index of the result type, 0 if none
  uint16_t resultIndex = 0;                 // word index of the result id, 0 if none
  uint32_t sourceOffset = kNoSourceOffset;  // word offset in the input module
  // The grammar does not know this instruction's opcode or one of its enum
  // operands: its layout is unknown, so idOperands conservatively lists every
  // operand word that could be an id (non-zero, below the bound), and it has
  // no type or result index. Never rewrite one.
  bool opaque = false;

  uint32_t opcode() const { return words[0] & 0xFFFFu; }
  uint32_t typeId() const { return typeIndex ? words[typeIndex] : 0; }
  uint32_t resultId() const { return resultIndex ? words[resultIndex] : 0; }
  // Operand words after the opcode, the type and the result.
  uint32_t firstOperand() const { return uint32_t(std::max(typeIndex, resultIndex)) + 1u; }
  uint32_t operand(uint32_t i) const { return words[firstOperand() + i]; }
  uint32_t operandCount() const { return uint32_t(words.size()) - firstOperand(); }
  void setWordCount() { words[0] = uint32_t(words.size()) << 16 | opcode(); }
  std::string literalString(uint32_t wordIndex) const;
  // The word at `index`, 0 past the end: an opaque instruction may be short.
  uint32_t word(size_t index) const { return index < words.size() ? words[index] : 0; }

  // Named operands of the instructions the passes read most, 0 (or none) on
  // an instruction too short to have them. Each is only meaningful for its
  // opcode.
  // OpCapability
  uint32_t capability() const { return word(1); }
  // OpEntryPoint: the model, the function, then the name and the interface.
  uint32_t executionModel() const { return word(1); }
  uint32_t entryFunction() const { return word(2); }
  uint32_t interfaceBegin() const {  // word index of the first interface id
    return 3 + uint32_t(literalString(3).size() / 4 + 1);
  }
  std::vector<uint32_t> interfaceIds() const {
    std::vector<uint32_t> out;
    for (size_t i = interfaceBegin(); i < words.size(); ++i) out.push_back(words[i]);
    return out;
  }
  // Lists `id` in the interface unless it is there already; whether it was
  // added.
  bool addInterfaceId(uint32_t id) {
    for (size_t i = interfaceBegin(); i < words.size(); ++i)
      if (words[i] == id) return false;
    idOperands.push_back(uint16_t(words.size()));
    words.push_back(id);
    setWordCount();
    return true;
  }
  // OpDecorate: the target, the decoration, then its literals.
  uint32_t decorationTarget() const { return word(1); }
  uint32_t decoration() const { return word(2); }
  uint32_t decorationLiteral(uint32_t k) const { return word(3 + size_t(k)); }
  // OpVariable
  uint32_t storageClass() const { return word(3); }
  // OpTypePointer
  uint32_t pointeeType() const { return word(3); }
};

// The logical layout of a module (SPIR-V 2.4), one list per section.
struct Module {
  uint32_t version = 0;
  uint32_t generator = 0;
  uint32_t bound = 0;
  uint32_t schema = 0;
  std::list<Instruction> capabilities, extensions, extInstImports, memoryModel, entryPoints,
      executionModes, debug, annotations, globals, functions;
  // Instructions SPIRV-Tools could not parse, removed before parsing:
  // OpCapability 6032 and OpExecutionModeId ... 6031.
  std::vector<Instruction> opacityMicromapModeInstructions;

  uint32_t takeId() { return bound++; }
  std::vector<uint32_t> serialize() const;
};

// Parses `words` with precise errors (word offset, opcode, result id).
// Ordinary modules are parsed once; each instruction with an enum operand the
// grammar does not know costs one more parse (unknown opcodes and the
// instructions of kNewInstructions cost nothing).
Result<Module> parseModule(std::span<const uint32_t> words);

// Whether `opcode` only reads a ray query and needs no rewriting by the
// lowering (OpRayQueryGetIntersectionTriangleVertexPositionsKHR: the
// candidate and committed triangles are the driver's, the same ones).
bool readsRayQueryOnly(uint32_t opcode);

// The first opaque instruction (Instruction::opaque) of `m` one of whose
// words is one of `ids`, refused: "error: word N (Op<n>): ... its word K may
// be %id, <what>". `ids` are what a pass rewrites (ray queries, builtin
// variables), which an instruction of unknown layout cannot be followed
// through.
Status refuseOpaqueUses(const Module& m, const std::set<uint32_t>& ids, const std::string& what);

// "OpFoo" for a known opcode, "Op<n>" otherwise.
std::string opcodeName(uint32_t opcode);

// "word 123 (OpFoo %45)": how errors name an instruction.
std::string describe(const Instruction& inst);

// Builds an instruction; ids must be flagged so remapping works.
class InstructionBuilder {
 public:
  explicit InstructionBuilder(uint32_t opcode) { inst_.words.push_back(opcode); }
  InstructionBuilder& type(uint32_t id) {
    inst_.typeIndex = uint16_t(inst_.words.size());
    return id_(id);
  }
  InstructionBuilder& result(uint32_t id) {
    inst_.resultIndex = uint16_t(inst_.words.size());
    return id_(id);
  }
  InstructionBuilder& id(uint32_t id) { return id_(id); }
  InstructionBuilder& literal(uint32_t value) {
    inst_.words.push_back(value);
    return *this;
  }
  InstructionBuilder& string(const std::string& s);
  Instruction build() {
    inst_.setWordCount();
    return std::move(inst_);
  }

 private:
  InstructionBuilder& id_(uint32_t id) {
    inst_.idOperands.push_back(uint16_t(inst_.words.size()));
    inst_.words.push_back(id);
    return *this;
  }
  Instruction inst_;
};

}  // namespace ommx::spirv
