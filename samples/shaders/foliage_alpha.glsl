// The demo's alpha, filtered as the baker models it (bilinear, clamp to
// edge), for foliage.comp and the ray tracing pipeline's any-hit shader.
// Include after declaring `alphaTexels` and the push constants `pc`
// (alphaSize).
//
// The alpha test's cost (ommx-demo --alpha-layers N): alpha is the largest of
// N layers, as materials that combine several masks compute it. The demo
// fills every layer with the same leaf, so the value, each decision and every
// image are those of one layer; only what the alpha test costs grows. ommx's
// lookup costs the same whatever N is.
layout(constant_id = 1) const uint kAlphaLayers = 1u;

float filteredAlpha(vec2 uv) {
  float n = float(pc.alphaSize);
  vec2 g = uv * n - 0.5;
  vec2 f = floor(g);
  vec2 t = g - f;
  ivec2 i0 = clamp(ivec2(f), ivec2(0), ivec2(int(pc.alphaSize) - 1));
  ivec2 i1 = clamp(ivec2(f) + 1, ivec2(0), ivec2(int(pc.alphaSize) - 1));
  float alpha = 0.0;
  for (uint layer = 0u; layer < kAlphaLayers; ++layer) {
    uint base = layer * pc.alphaSize * pc.alphaSize;
    float a = alphaTexels[base + i0.y * pc.alphaSize + i0.x];
    float b = alphaTexels[base + i0.y * pc.alphaSize + i1.x];
    float c = alphaTexels[base + i1.y * pc.alphaSize + i0.x];
    float d = alphaTexels[base + i1.y * pc.alphaSize + i1.x];
    alpha = max(alpha, mix(mix(a, b, t.x), mix(c, d, t.x), t.y));
  }
  return alpha;
}
