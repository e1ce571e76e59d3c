#include "control_flow.h"

#include <algorithm>

namespace ommx::spirv {

FunctionBlocks::FunctionBlocks(std::list<Instruction>& instructions, InstIt function,
                               const std::set<uint32_t>& counted) {
  Block* current = nullptr;
  for (InstIt it = std::next(function); it != instructions.end(); ++it) {
    const uint32_t op = it->opcode();
    if (op == SpvOpFunctionEnd) break;
    if (!counted.empty())
      for (uint16_t i : it->idOperands)
        if (i != it->typeIndex && i != it->resultIndex && counted.count(it->words[i]))
          ++uses_[it->words[i]];
    if (op == SpvOpLabel) {
      current = &blocks_[it->resultId()];
      current->label = it->resultId();
      current->labelInst = it;
      current->merge = instructions.end();
      current->terminator = instructions.end();
    }
    if (!current) continue;  // parameters
    ++current->instructionCount;
    if (op == SpvOpLoopMerge || op == SpvOpSelectionMerge) current->merge = it;
    const bool terminates = op == SpvOpBranch || op == SpvOpBranchConditional ||
                            op == SpvOpSwitch || op == SpvOpReturn || op == SpvOpReturnValue ||
                            op == SpvOpKill || op == SpvOpUnreachable ||
                            op == SpvOpTerminateInvocation || op == SpvOpIgnoreIntersectionKHR ||
                            op == SpvOpTerminateRayKHR;
    if (!terminates) continue;
    current->terminator = it;
    current->complete = true;
    if (current->merge == instructions.end()) current->merge = it;
    if (op == SpvOpBranch) current->successors = {it->words[1]};
    if (op == SpvOpBranchConditional) current->successors = {it->words[2], it->words[3]};
    if (op == SpvOpSwitch)  // every id after the selector is a target label
      for (uint16_t i : it->idOperands)
        if (i > 1) current->successors.push_back(it->words[i]);
    current = nullptr;
  }
  for (auto& [label, b] : blocks_)
    for (uint32_t s : b.successors) {
      auto target = blocks_.find(s);
      if (target == blocks_.end()) continue;
      auto& preds = target->second.predecessors;
      if (std::find(preds.begin(), preds.end(), label) == preds.end()) preds.push_back(label);
    }
}

const Block* FunctionBlocks::block(uint32_t label) const {
  auto it = blocks_.find(label);
  return it == blocks_.end() ? nullptr : &it->second;
}

const Block* FunctionBlocks::blockOf(InstIt inst) const {
  // Back to the block's label: blocks are contiguous in the list.
  while (inst->opcode() != SpvOpLabel) {
    if (inst->opcode() == SpvOpFunction) return nullptr;
    --inst;
  }
  return block(inst->resultId());
}

uint32_t FunctionBlocks::useCount(uint32_t id) const {
  auto it = uses_.find(id);
  return it == uses_.end() ? 0 : it->second;
}

}  // namespace ommx::spirv
