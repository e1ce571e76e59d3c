#version 460
#extension GL_GOOGLE_include_directive : require
// Drawn as points with rasterizer discard: one vertex per ray.
#include "trace.glsl"
void main() {
  traceOne(uint(gl_VertexIndex));
  gl_Position = vec4(0.0);
  gl_PointSize = 1.0;
}
