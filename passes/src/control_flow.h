// The blocks of one function in the module's flat instruction list: where
// each block's label, merge instruction and terminator are, and which blocks
// branch to it. Enough control flow for the pass to recognise the loop a
// ray-query proceed is the condition of.
#pragma once

#include <cstdint>
#include <list>
#include <map>
#include <set>
#include <vector>

#include <spirv/unified1/spirv.h>

#include "spirv_module.h"

namespace ommx::spirv {

struct Block {
  using InstIt = std::list<Instruction>::iterator;
  uint32_t label = 0;
  InstIt labelInst;
  InstIt merge;           // OpLoopMerge or OpSelectionMerge; == terminator when there is none
  InstIt terminator;      // the block's last instruction
  bool complete = false;  // false when the function ends before a terminator (malformed)
  std::vector<uint32_t> successors;
  std::vector<uint32_t> predecessors;
  size_t instructionCount = 0;  // label and terminator included

  bool isLoopHeader() const { return merge != terminator && merge->opcode() == SpvOpLoopMerge; }
};

class FunctionBlocks {
 public:
  using InstIt = std::list<Instruction>::iterator;
  // `function` is the OpFunction; the blocks are read up to its OpFunctionEnd.
  // Uses are counted for the ids in `counted` only (the pass asks about a
  // few results; counting every operand of a large function costs more).
  FunctionBlocks(std::list<Instruction>& instructions, InstIt function,
                 const std::set<uint32_t>& counted = {});

  const Block* block(uint32_t label) const;
  // The block holding `inst`, an instruction of this function's body.
  const Block* blockOf(InstIt inst) const;
  // How many instructions of the function use `id` (one of `counted`).
  uint32_t useCount(uint32_t id) const;

 private:
  std::map<uint32_t, Block> blocks_;
  std::map<uint32_t, uint32_t> uses_;
};

}  // namespace ommx::spirv
