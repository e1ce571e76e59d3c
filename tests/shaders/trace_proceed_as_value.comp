#version 460
// ommx-trace's EXT shader with rayQueryProceedEXT used as a value, not as the
// loop condition: the lowering's other form of proceed, under the same
// random-scene conformance test as the default shader.
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require
#define OMMX_TRACE_PROCEED_AS_VALUE
#include "../../trace/shaders/trace_body.glsl"
