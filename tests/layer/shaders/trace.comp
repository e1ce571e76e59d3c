#version 460
#extension GL_GOOGLE_include_directive : require
#include "trace.glsl"
#ifdef TRACE_SPECIALIZED
layout(local_size_x_id = 2) in;  // the application specializes 64
#else
layout(local_size_x = 64) in;
#endif
void main() { traceOne(gl_GlobalInvocationID.x); }
