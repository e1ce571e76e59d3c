#version 460
#extension GL_GOOGLE_include_directive : require
#include "trace.glsl"
layout(local_size_x = 64) in;
void main() { traceOne(gl_GlobalInvocationID.x); }
