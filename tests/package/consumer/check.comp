#version 460
// Compiled against the installed GLSL module: the include path the package
// reports must hold it and the ABI header it includes.
#extension GL_GOOGLE_include_directive : require
#include "ommx/micromap.glsl"
layout(local_size_x = 1) in;
layout(set = 0, binding = 0) buffer Out { uint value; };
void main() { value = ommxBirdCurveIndex(0.25, 0.25, 1u) + OMMX_FORMAT_4_STATE; }
