// ommx micromap lookup: the shader-side twin of core/include/ommx/core/
// {bird_curve,micromap_state,opacity_rules}.h. Include it with
//   #extension GL_GOOGLE_include_directive : require
//   #include "ommx/micromap.glsl"
// and glslangValidator -I<ommx>/glsl (installed: -I<prefix>/include). Every function is pure; the functions
// that read the runtime's tables live in ommx/tables.glsl, those that read the
// layer's registry in ommx/registry.glsl.
#ifndef OMMX_MICROMAP_GLSL
#define OMMX_MICROMAP_GLSL

// Every constant of the extension (formats, states, index types, instance
// and ray flags, outcomes) comes from the one definition shared with C++.
#include "ommx/constants.h"
// The geometry flags and index type codes both lookups' records use.
#include "ommx/table_layout.h"

// ---- Bird curve -----------------------------------------------------------

uint ommxSpreadBits(uint x) {
  x = (x | (x << 8u)) & 0x00ff00ffu;
  x = (x | (x << 4u)) & 0x0f0f0f0fu;
  x = (x | (x << 2u)) & 0x33333333u;
  x = (x | (x << 1u)) & 0x55555555u;
  return x;
}

uint ommxSuffixXor(uint t) {
  t ^= t >> 1u;
  t ^= t >> 2u;
  t ^= t >> 4u;
  t ^= t >> 8u;
  return t;
}

// The index of lattice cell (iu, iv), upright or inverted, at `level`.
uint ommxBirdCurveIndexOfCell(uint iu, uint iv, bool upright, uint level) {
  uint iw = ~(iu + iv);
  if (!upright) iw -= 1u;
  uint b0 = ~(iu ^ iw) & ((1u << level) - 1u);
  uint t = (iu ^ iv) & b0;
  uint b1 = ((ommxSuffixXor(t) ^ iu) & ~b0) | t;
  return ommxSpreadBits(b0) | (ommxSpreadBits(b1) << 1u);
}

// Bit-exact with BarycentricsToSpaceFillingCurveIndex. `precise` keeps the
// compiler from fusing or reassociating the float steps the reference rounds.
uint ommxBirdCurveIndex(float u, float v, uint level) {
  u = clamp(u, 0.0, 1.0);
  v = clamp(v, 0.0, 1.0);
  uint n = 1u << level;
  precise float fu = u * float(n);
  precise float fv = v * float(n);
  uint iu = uint(fu);
  uint iv = uint(fv);
  precise float uf = fu - float(iu);
  precise float vf = fv - float(iv);
  if (iu >= n) iu = n - 1u;
  if (iv >= n) iv = n - 1u;
  uint iuv = iu + iv;
  if (iuv >= n) iu -= iuv - n + 1u;
  precise float ufvf = uf + vf;
  bool inverted = ufvf >= 1.0 && iuv < n - 1u;
  return ommxBirdCurveIndexOfCell(iu, iv, !inverted, level);
}

// ---- State decode ---------------------------------------------------------

// Micromap data is read as 32-bit little-endian words. The state of
// micro-triangle `microIndex` of a triangle whose data starts at byte
// `dataOffset` lives in word `wordIndex` at bit `bitInWord`.
void ommxStateBitAddress(uint dataOffset, uint format, uint microIndex, out uint wordIndex,
                         out uint bitInWord) {
  uint bits = format == OMMX_FORMAT_4_STATE ? 2u : 1u;
  // microIndex * bits < 2^31 at level 15; adding the 0..24 bit lead-in stays in range.
  uint bit = (dataOffset & 3u) * 8u + microIndex * bits;
  wordIndex = (dataOffset >> 2u) + (bit >> 5u);
  bitInWord = bit & 31u;
}

uint ommxStateFromWord(uint word, uint bitInWord, uint format) {
  uint mask = format == OMMX_FORMAT_4_STATE ? 3u : 1u;
  return (word >> bitInWord) & mask;
}

// ---- Special indices ------------------------------------------------------

// True when `raw`, an index of `indexType`, is the unsigned cast of a special
// index; `state` is then the state it stands for (-1 -> 0 ... -4 -> 3).
bool ommxSpecialIndexState(uint raw, uint indexType, out uint state) {
  uint all;
  if (indexType == OMMX_INDEX_TYPE_UINT8) all = 0xFFu;
  else if (indexType == OMMX_INDEX_TYPE_UINT16) all = 0xFFFFu;
  else if (indexType == OMMX_INDEX_TYPE_UINT32) all = 0xFFFFFFFFu;
  else { state = 0u; return false; }
  state = all - (raw & all);
  return state <= 3u;
}

// The VkIndexType of an index type code (OMMX_GEOMETRY_INDEX_MASK).
uint ommxIndexTypeOfCode(uint indexCode) {
  if (indexCode == OMMX_INDEX_CODE_UINT8) return OMMX_INDEX_TYPE_UINT8;
  if (indexCode == OMMX_INDEX_CODE_UINT16) return OMMX_INDEX_TYPE_UINT16;
  if (indexCode == OMMX_INDEX_CODE_UINT32) return OMMX_INDEX_TYPE_UINT32;
  return OMMX_INDEX_TYPE_NONE;
}

// ---- Opacity rules (docs/semantics.md section 4) -------------------------------

// Steps 4 and 5: instance then ray overrides (the ray wins), then culling.
uint ommxOverrideAndCull(bool opaque, uint instanceFlags, uint rayFlags) {
  if ((instanceFlags & OMMX_INSTANCE_FORCE_OPAQUE) != 0u) opaque = true;
  if ((instanceFlags & OMMX_INSTANCE_FORCE_NO_OPAQUE) != 0u) opaque = false;
  if ((rayFlags & OMMX_RAY_OPAQUE) != 0u) opaque = true;
  if ((rayFlags & OMMX_RAY_NO_OPAQUE) != 0u) opaque = false;
  if (opaque && (rayFlags & OMMX_RAY_CULL_OPAQUE) != 0u) return OMMX_OUTCOME_CULLED;
  if (!opaque && (rayFlags & OMMX_RAY_CULL_NO_OPAQUE) != 0u) return OMMX_OUTCOME_CULLED;
  return opaque ? OMMX_OUTCOME_OPAQUE : OMMX_OUTCOME_NON_OPAQUE;
}

uint ommxClassifyTriangle(bool micromapAttached, uint state, bool geometryOpaque,
                          uint instanceFlags, uint rayFlags) {
  if (!micromapAttached || (instanceFlags & OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS) != 0u)
    return ommxOverrideAndCull(geometryOpaque, instanceFlags, rayFlags);
  bool force2State = ((instanceFlags & OMMX_INSTANCE_FORCE_2_STATE) != 0u) ||
                     ((rayFlags & OMMX_RAY_FORCE_2_STATE) != 0u);
  if (state == OMMX_STATE_TRANSPARENT) return OMMX_OUTCOME_IGNORED;
  if (state == OMMX_STATE_UNKNOWN_TRANSPARENT && force2State) return OMMX_OUTCOME_IGNORED;
  bool opaque = state == OMMX_STATE_OPAQUE || (state == OMMX_STATE_UNKNOWN_OPAQUE && force2State);
  return ommxOverrideAndCull(opaque, instanceFlags, rayFlags);
}

uint ommxClassifyAabb(bool geometryOpaque, uint instanceFlags, uint rayFlags) {
  return ommxOverrideAndCull(geometryOpaque, instanceFlags, rayFlags);
}

#endif  // OMMX_MICROMAP_GLSL
