// Hand-written SPIR-V shared by the lowering tests' modules.
#pragma once

namespace ommx::test {

// `while (rayQueryProceedEXT(q)) {}` over the ray query %rq as glslang
// emits it: the branch into the loop through its %merge label (blocks
// %header, %cond, %body and %cont; %more the proceed's result; %bool
// declared by the module).
inline constexpr const char* kEmptyProceedLoopAsm = R"(OpBranch %header
%header = OpLabel
OpLoopMerge %merge %cont None
OpBranch %cond
%cond = OpLabel
%more = OpRayQueryProceedKHR %bool %rq
OpBranchConditional %more %body %merge
%body = OpLabel
OpBranch %cont
%cont = OpLabel
OpBranch %header
%merge = OpLabel
)";

}  // namespace ommx::test
