#version 460
// ommx-trace's default shader for EXT semantics (GL_EXT_opacity_micromap).
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require
#include "trace_body.glsl"
