#include "ommx/core/bird_curve.h"

#include <algorithm>
#include <cassert>

namespace ommx {
namespace {

// Spreads the low 16 bits of x to the even bit positions.
uint32_t spreadBits(uint32_t x) {
  x = (x | (x << 8u)) & 0x00ff00ffu;
  x = (x | (x << 4u)) & 0x0f0f0f0fu;
  x = (x | (x << 2u)) & 0x33333333u;
  x = (x | (x << 1u)) & 0x55555555u;
  return x;
}

// The inverse of spreadBits: gathers the even bit positions.
uint32_t gatherBits(uint32_t x) {
  x &= 0x55555555u;
  x = (x | (x >> 1u)) & 0x33333333u;
  x = (x | (x >> 2u)) & 0x0f0f0f0fu;
  x = (x | (x >> 4u)) & 0x00ff00ffu;
  x = (x | (x >> 8u)) & 0x0000ffffu;
  return x;
}

uint32_t suffixXor(uint32_t t) {
  t ^= t >> 1u;
  t ^= t >> 2u;
  t ^= t >> 4u;
  t ^= t >> 8u;
  return t;
}

}  // namespace

uint32_t birdCurveIndexOfCell(MicroTriangleCell cell, uint32_t level) {
  const uint32_t mask = (1u << level) - 1u;
  const uint32_t iu = cell.iu;
  const uint32_t iv = cell.iv;
  // iw is the third lattice coordinate, N-1-iu-iv for an upright cell and one
  // less for an inverted one, kept in two's complement like the reference.
  uint32_t iw = ~(iu + iv);
  if (!cell.upright) --iw;

  uint32_t b0 = ~(iu ^ iw) & mask;
  const uint32_t t = (iu ^ iv) & b0;
  const uint32_t b1 = ((suffixXor(t) ^ iu) & ~b0) | t;
  return spreadBits(b0) | (spreadBits(b1) << 1u);
}

uint32_t birdCurveIndex(float u, float v, uint32_t level) {
  // Mirrors the quantisation of BarycentricsToSpaceFillingCurveIndex step by
  // step: every float operation here must round exactly as it does there.
  u = std::clamp(u, 0.0f, 1.0f);
  v = std::clamp(v, 0.0f, 1.0f);
  const uint32_t n = 1u << level;
  const float fu = u * float(n);
  const float fv = v * float(n);
  uint32_t iu = uint32_t(fu);
  uint32_t iv = uint32_t(fv);
  const float uf = fu - float(iu);
  const float vf = fv - float(iv);
  if (iu >= n) iu = n - 1u;
  if (iv >= n) iv = n - 1u;
  const uint32_t iuv = iu + iv;
  // Outside the hypotenuse: slide back along u onto the last diagonal.
  if (iuv >= n) iu -= iuv - n + 1u;
  const bool inverted = uf + vf >= 1.0f && iuv < n - 1u;
  return birdCurveIndexOfCell({iu, iv, !inverted}, level);
}

MicroTriangleCell birdCurveCell(uint32_t index, uint32_t level) {
  assert(level <= kMaxSubdivisionLevel);
  const uint32_t n = 1u << level;
  const uint32_t b0 = gatherBits(index);
  const uint32_t b1 = gatherBits(index >> 1u);
  const uint32_t t = b0 & b1;  // where b0 is set, b1 carries t
  const uint32_t f = suffixXor(t);

  // b0 and b1 fix iu where iu and iw differ, and iu^iv where they agree. The
  // rest follows from iu + iv + iw == N - 1 - inverted, solved bit by bit
  // from the least significant bit with its carry. Both orientations are
  // tried; the forward map picks the one that really has this index.
  for (uint32_t inverted = 0; inverted <= 1; ++inverted) {
    if (inverted > n - 1u) break;
    const uint32_t target = n - 1u - inverted;
    uint32_t iu = 0, iv = 0, carry = 0;
    for (uint32_t i = 0; i < level; ++i) {
      const uint32_t targetBit = (target >> i) & 1u;
      const uint32_t ti = (t >> i) & 1u;
      uint32_t ui, vi, sum;
      if ((b0 >> i) & 1u) {
        ui = targetBit ^ ti ^ carry;  // iu_i == iw_i
        vi = ui ^ ti;
        sum = 2u * ui + vi + carry;
      } else {
        ui = ((b1 ^ f) >> i) & 1u;  // iw_i == !iu_i
        vi = targetBit ^ 1u ^ carry;
        sum = 1u + vi + carry;
      }
      carry = sum >> 1u;
      iu |= ui << i;
      iv |= vi << i;
    }
    if (carry != 0 || iu + iv > target) continue;
    const MicroTriangleCell cell{iu, iv, inverted == 0};
    if (birdCurveIndexOfCell(cell, level) == index) return cell;
  }
  assert(false && "bird curve index has no cell: index out of range for level");
  return {};
}

std::array<Barycentric, 3> microTriangleVertices(MicroTriangleCell cell, uint32_t level) {
  const double step = 1.0 / double(1u << level);
  const double u = cell.iu * step;
  const double v = cell.iv * step;
  if (cell.upright) return {{{u, v}, {u + step, v}, {u, v + step}}};
  return {{{u + step, v + step}, {u, v + step}, {u + step, v}}};
}

std::array<Barycentric, 3> microTriangleVertices(uint32_t index, uint32_t level) {
  return microTriangleVertices(birdCurveCell(index, level), level);
}

}  // namespace ommx
