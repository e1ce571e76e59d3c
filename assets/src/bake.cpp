#include "ommx/assets/bake.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <queue>
#include <sstream>
#include <string_view>
#include <thread>
#include <unordered_map>

#include "ommx/core/bird_curve.h"

namespace ommx {
namespace {

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// ---- Texture access ---------------------------------------------------------

int wrapIndex(int i, int n, TextureAddress mode) {
  switch (mode) {
    case TextureAddress::kRepeat: {
      const int m = i % n;
      return m < 0 ? m + n : m;
    }
    case TextureAddress::kMirroredRepeat: {
      const int period = 2 * n;
      int m = i % period;
      if (m < 0) m += period;
      return m < n ? m : period - 1 - m;
    }
    default:
      return std::clamp(i, 0, n - 1);  // clamp to edge (border is handled by the caller)
  }
}

// floor() for the grid coordinates, which validation keeps within +-2^30:
// std::floor is a library call without SSE4.1, and this is on every node.
inline int floorInt(double x) {
  const int i = int(x);
  return i - (double(i) > x);
}

// The texel intervals that taps [lo, hi] on one axis resolve to: at most
// three (a mirrored range shorter than two periods runs forward, back and
// forward again). Returns the count; sets `border` if a tap falls outside
// under clamp-to-border.
int axisIntervals(int lo, int hi, int n, TextureAddress mode, std::pair<int, int> out[3],
                  bool& border) {
  if (mode == TextureAddress::kClampToEdge || mode == TextureAddress::kClampToBorder) {
    if (mode == TextureAddress::kClampToBorder && (lo < 0 || hi >= n)) border = true;
    if (mode == TextureAddress::kClampToBorder && (hi < 0 || lo >= n)) return 0;  // all outside
    out[0] = {std::clamp(lo, 0, n - 1), std::clamp(hi, 0, n - 1)};
    return 1;
  }
  const int64_t length = int64_t(hi) - lo + 1;
  if (mode == TextureAddress::kRepeat) {
    if (length >= n) return out[0] = {0, n - 1}, 1;
    const int a = wrapIndex(lo, n, mode), b = a + int(length) - 1;
    if (b < n) return out[0] = {a, b}, 1;
    out[0] = {a, n - 1}, out[1] = {0, b - n};
    return 2;
  }
  // Mirrored: positions p in [0, 2n) read texel p (forward) or 2n-1-p (back).
  if (length >= 2 * int64_t(n)) return out[0] = {0, n - 1}, 1;
  const int period = 2 * n;
  int p = lo % period;
  if (p < 0) p += period;
  int remaining = int(length), count = 0;
  while (remaining > 0) {
    const int segmentEnd = p < n ? n : period;  // exclusive
    const int take = std::min(remaining, segmentEnd - p);
    if (p < n)
      out[count++] = {p, p + take - 1};
    else
      out[count++] = {period - (p + take), period - 1 - p};
    remaining -= take;
    p = (p + take) % period;
  }
  return count;
}

// A texel's position in a bake's padded image: the index into it, or the
// extra column/row (holding the border value) where clamp-to-border reads
// outside.
int paddedIndex(int i, int n, TextureAddress mode) {
  if (mode == TextureAddress::kClampToBorder && (i < 0 || i >= n)) return n;
  return wrapIndex(i, n, mode);
}

// ---- Regions ----------------------------------------------------------------

struct Point {
  double x, y;
};
struct Region {
  Point p[3];  // in texel-grid space (bilinear: cell corners at integer coordinates)
};

Point midpoint(const Point& a, const Point& b) { return {(a.x + b.x) / 2, (a.y + b.y) / 2}; }

// The renderer's alpha test as the bake models it: addressing, filtering.
// (sampleAlpha's path: one lookup with the address arithmetic per tap.)
struct Sampler {
  const AlphaImage* image;
  AlphaTest test;
  bool bilinear;
  int w, h;

  Sampler(const AlphaImage& img, const AlphaTest& t)
      : image(&img),
        test(t),
        bilinear(t.filter == TextureFilter::kBilinear),
        w(int(img.width)),
        h(int(img.height)) {}

  float tap(int x, int y) const {
    const bool outside = x < 0 || y < 0 || x >= w || y >= h;
    if (outside && (test.addressU == TextureAddress::kClampToBorder ||
                    test.addressV == TextureAddress::kClampToBorder)) {
      const bool outU = x < 0 || x >= w, outV = y < 0 || y >= h;
      if ((outU && test.addressU == TextureAddress::kClampToBorder) ||
          (outV && test.addressV == TextureAddress::kClampToBorder))
        return test.border;
    }
    return image->alpha[size_t(wrapIndex(y, h, test.addressV)) * size_t(w) +
                        size_t(wrapIndex(x, w, test.addressU))];
  }

  // Texel-grid coordinates of UV (u, v).
  Point toGrid(double u, double v) const {
    return bilinear ? Point{u * w - 0.5, v * h - 0.5} : Point{u * w, v * h};
  }

  double sample(Point g) const {
    if (!bilinear) return tap(int(std::floor(g.x)), int(std::floor(g.y)));
    const int x = int(std::floor(g.x)), y = int(std::floor(g.y));
    const double s = g.x - x, t = g.y - y;
    const double a = tap(x, y), b = tap(x + 1, y), c = tap(x, y + 1), d = tap(x + 1, y + 1);
    return a * (1 - s) * (1 - t) + b * s * (1 - t) + c * (1 - s) * t + d * s * t;
  }
};

enum class Verdict : uint8_t { kPass, kFail, kMixed };

// The shared, read-only description of one bake: the sampler, the image
// padded with a border column and row, and summed-area tables of the alpha
// test applied to each texel.
struct Context : Sampler {
  std::vector<float> padded;  // (w+1) x (h+1); column w and row h hold the border value
  // Summed-area tables of the texels that do not pass / do not fail on
  // their own: a rectangle of taps passes (fails) exactly when its count is
  // 0, so coarse bounds of any size cost four reads per texel interval.
  // Entry (x, y) counts texels [0, x) x [0, y); w*h < 2^32 (validated).
  struct Counts {
    uint32_t notPass, notFail;
  };
  std::vector<Counts> sat;
  bool borderPasses = false, borderFails = false;

  Context(const AlphaImage& img, const AlphaTest& t) : Sampler(img, t) {
    padded.assign(size_t(w + 1) * size_t(h + 1), t.border);
    for (int y = 0; y < h; ++y)
      std::copy_n(&img.alpha[size_t(y) * w], w, &padded[size_t(y) * (w + 1)]);
    sat.assign(size_t(w + 1) * size_t(h + 1), {0, 0});
    for (int y = 0; y < h; ++y) {
      Counts row{0, 0};
      for (int x = 0; x < w; ++x) {
        const double a = img.alpha[size_t(y) * w + x];
        const Verdict v = decide(a, a);
        row.notPass += v != Verdict::kPass, row.notFail += v != Verdict::kFail;
        const Counts& above = sat[size_t(y) * (w + 1) + x + 1];
        sat[size_t(y + 1) * (w + 1) + x + 1] = {above.notPass + row.notPass,
                                                above.notFail + row.notFail};
      }
    }
    const Verdict b = decide(t.border, t.border);
    borderPasses = b == Verdict::kPass, borderFails = b == Verdict::kFail;
  }

  // Counts over texels [x0, x1] x [y0, y1] (inclusive, inside the image).
  Counts count(int x0, int x1, int y0, int y1) const {
    const size_t stride = size_t(w + 1);
    const Counts& a = sat[size_t(y0) * stride + x0];
    const Counts& b = sat[size_t(y0) * stride + x1 + 1];
    const Counts& c = sat[size_t(y1 + 1) * stride + x0];
    const Counts& d = sat[size_t(y1 + 1) * stride + x1 + 1];
    return {d.notPass - b.notPass - c.notPass + a.notPass,
            d.notFail - b.notFail - c.notFail + a.notFail};
  }

  Verdict decide(double lo, double hi) const {
    const double c = test.cutoff, m = test.margin;
    switch (test.compare) {
      case AlphaCompare::kGreater:
        return lo > c + m ? Verdict::kPass : hi <= c - m ? Verdict::kFail : Verdict::kMixed;
      case AlphaCompare::kGreaterEqual:
        return lo >= c + m ? Verdict::kPass : hi < c - m ? Verdict::kFail : Verdict::kMixed;
      case AlphaCompare::kLess:
        return hi < c - m ? Verdict::kPass : lo >= c + m ? Verdict::kFail : Verdict::kMixed;
      case AlphaCompare::kLessEqual:
        return hi <= c - m ? Verdict::kPass : lo > c + m ? Verdict::kFail : Verdict::kMixed;
    }
    return Verdict::kMixed;
  }
};

// The per-thread classifier. Everything here rests on one monotonicity:
// decide(lo, hi) is kMixed for an interval inside the true range of the
// filtered alpha over a region only if it is kMixed for the true range too,
// and a verdict of kPass/kFail for bounds that contain the true range holds
// for the true range. So the work stops as soon as either side is known:
// conservative bounds that decide, or two witnesses (a corner, an edge
// extreme) that prove the region mixed.
class Classifier {
 public:
  explicit Classifier(const Context& ctx) : c_(ctx) {}

  // Prepares the tap tables for a triangle whose grid corners are `g`: the
  // address mode of every column and row the triangle can reach, resolved
  // once, so a tap is two table reads and one image read.
  void beginTriangle(const Point g[3]) {
    int x0, x1, y0, y1;
    tapRange({{g[0], g[1], g[2]}}, x0, x1, y0, y1);
    // Beyond this, tables are built per small region on demand (huge UVs).
    constexpr int64_t kMaxTable = 1 << 16;
    if (int64_t(x1) - x0 < kMaxTable && int64_t(y1) - y0 < kMaxTable)
      buildTables(x0, x1, y0, y1);
    else
      colEnd_ = colBase_ - 1;  // empty: cover() builds as needed
  }

  // The taps whose value can influence the region (inclusive texel range).
  void tapRange(const Region& r, int& x0, int& x1, int& y0, int& y1) const {
    const double xmin = std::min({r.p[0].x, r.p[1].x, r.p[2].x}),
                 xmax = std::max({r.p[0].x, r.p[1].x, r.p[2].x});
    const double ymin = std::min({r.p[0].y, r.p[1].y, r.p[2].y}),
                 ymax = std::max({r.p[0].y, r.p[1].y, r.p[2].y});
    x0 = floorInt(xmin), y0 = floorInt(ymin);
    x1 = floorInt(xmax) + (c_.bilinear ? 1 : 0);
    y1 = floorInt(ymax) + (c_.bilinear ? 1 : 0);
  }

  // Regions touching at most this many filter cells are decided exactly
  // (cells are clipped); larger ones are split first.
  bool small(int x0, int x1, int y0, int y1) const {
    // In 64 bits, each side bounded first: far-apart UVs give spans whose
    // product overflows (a fuzzer's glTF had 22,675,461 x 181,763).
    const int64_t w = int64_t(x1) - x0 + (c_.bilinear ? 0 : 1);
    const int64_t h = int64_t(y1) - y0 + (c_.bilinear ? 0 : 1);
    if (w > kExactCells || h > kExactCells) return false;
    return w * h <= kExactCells;
  }

  // Conservative bounds: whether every tap that can contribute passes (or
  // fails) on its own, from the summed-area tables, per texel interval.
  Verdict coarse(int x0, int x1, int y0, int y1) {
    std::pair<int, int> xs[3], ys[3];
    bool border = false;
    const int nx = axisIntervals(x0, x1, c_.w, c_.test.addressU, xs, border);
    const int ny = axisIntervals(y0, y1, c_.h, c_.test.addressV, ys, border);
    bool canPass = !border || c_.borderPasses, canFail = !border || c_.borderFails;
    for (int j = 0; j < ny && (canPass || canFail); ++j)
      for (int i = 0; i < nx; ++i) {
        const Context::Counts n = c_.count(xs[i].first, xs[i].second, ys[j].first, ys[j].second);
        canPass &= n.notPass == 0, canFail &= n.notFail == 0;
      }
    return canPass ? Verdict::kPass : canFail ? Verdict::kFail : Verdict::kMixed;
  }

  // The exact verdict for a region whose coarse bounds did not decide.
  // `lo`, `hi`: the filtered alpha's range over points of the region seen so
  // far (the corners, once sampled).
  Verdict refine(const Region& r, int x0, int x1, int y0, int y1, int depth = 0,
                 double lo = INFINITY, double hi = -INFINITY) {
    // Splitting is 4-way, so a region the coarse bounds never decide (a
    // sliver along a run of texels, from far-apart UVs) could take 4^24
    // steps; past a fixed number of steps for one region it stays mixed,
    // which is always conservative.
    if (depth == 0) refineSteps_ = 0;
    if (++refineSteps_ > kMaxRefineSteps) return Verdict::kMixed;
    if (small(x0, x1, y0, y1) || depth > 24) return exact(r, x0, x1, y0, y1);
    // Points that disagree prove the region mixed without splitting it
    // (most undecided micro-triangles are crossed by the cutoff): the
    // corners, then the edge midpoints the parts are cut at.
    if (depth == 0)
      for (const Point& p : r.p) {
        const double a = sample(p);
        lo = std::min(lo, a), hi = std::max(hi, a);
      }
    const Point m01 = midpoint(r.p[0], r.p[1]), m12 = midpoint(r.p[1], r.p[2]),
                m20 = midpoint(r.p[2], r.p[0]);
    for (const Point& p : {m01, m12, m20}) {
      const double a = sample(p);
      lo = std::min(lo, a), hi = std::max(hi, a);
    }
    if (c_.decide(lo, hi) == Verdict::kMixed) return Verdict::kMixed;
    // Split at the edge midpoints: the region is mixed as soon as one part
    // is, or two parts disagree.
    const Region parts[4] = {
        {{m01, m12, m20}}, {{r.p[0], m01, m20}}, {{m01, r.p[1], m12}}, {{m20, m12, r.p[2]}}};
    Verdict first = Verdict::kMixed;
    for (int k = 0; k < 4; ++k) {
      int a0, a1, b0, b1;
      tapRange(parts[k], a0, a1, b0, b1);
      Verdict v = coarse(a0, a1, b0, b1);
      if (v == Verdict::kMixed) v = refine(parts[k], a0, a1, b0, b1, depth + 1, lo, hi);
      if (v == Verdict::kMixed || (k > 0 && v != first)) return Verdict::kMixed;
      first = v;
    }
    return first;
  }

  // The four taps of bilinear cell (x, y): (x, y), (x+1, y), (x, y+1), (x+1, y+1).
  void cellTaps(int x, int y, double taps[4]) {
    cover(x, x + 1, y, y + 1);
    const float* r0 = rowPointer(y);
    const float* r1 = rowPointer(y + 1);
    taps[0] = r0[col(x)], taps[1] = r0[col(x + 1)], taps[2] = r1[col(x)], taps[3] = r1[col(x + 1)];
  }
  const Context& context() const { return c_; }

  double sample(Point g) {
    const int x = floorInt(g.x), y = floorInt(g.y);
    cover(x, x + 1, y, y + 1);
    const float* r0 = rowPointer(y);
    if (!c_.bilinear) return r0[col(x)];
    const float* r1 = rowPointer(y + 1);
    const double s = g.x - x, t = g.y - y;
    const double a = r0[col(x)], b = r0[col(x + 1)], c = r1[col(x)], d = r1[col(x + 1)];
    return a * (1 - s) * (1 - t) + b * s * (1 - t) + c * (1 - s) * t + d * s * t;
  }

 private:
  static constexpr int kExactCells = 36;  // tuned on the cards: instruction counts
  static constexpr int kMaxRefineSteps = 1 << 12;
  int refineSteps_ = 0;

  // Exact: the corners first (they belong to the region), then only the
  // cells whose taps could overturn the corners' verdict, each clipped.
  Verdict exact(const Region& r, int x0, int x1, int y0, int y1) {
    cover(x0, x1, y0, y1);
    double lo = INFINITY, hi = -INFINITY;
    for (const Point& p : r.p) {
      const double a = sample(p);
      lo = std::min(lo, a), hi = std::max(hi, a);
    }
    const Verdict target = c_.decide(lo, hi);
    if (target == Verdict::kMixed) return target;
    // Inside one cell (common when micro-triangles are smaller than texels)
    // the region needs no clipping.
    const bool oneCell = c_.bilinear ? (x1 == x0 + 1 && y1 == y0 + 1) : (x0 == x1 && y0 == y1);
    if (!c_.bilinear) {
      // Nearest: every texel square the region touches has its value.
      for (int y = y0; y <= y1; ++y) {
        const float* row = rowPointer(y);
        for (int x = x0; x <= x1; ++x) {
          const double a = row[col(x)];
          if (c_.decide(a, a) == target) continue;
          Point poly[8];
          if (oneCell || clip(r, x, y, poly) > 0) return Verdict::kMixed;
        }
      }
      return target;
    }
    for (int y = y0; y < y1; ++y) {
      const float* r0 = rowPointer(y);
      const float* r1 = rowPointer(y + 1);
      for (int x = x0; x < x1; ++x) {
        const double a = r0[col(x)], b = r0[col(x + 1)], c = r1[col(x)], d = r1[col(x + 1)];
        if (c_.decide(std::min(std::min(a, b), std::min(c, d)),
                      std::max(std::max(a, b), std::max(c, d))) == target)
          continue;
        Point poly[8];
        int n;
        if (oneCell) {
          std::copy(r.p, r.p + 3, poly);
          n = 3;
        } else {
          n = clip(r, x, y, poly);
        }
        // f(s, t) = a + (b-a) s + (c-a) t + (a-b-c+d) s t on the cell. Its
        // extremes over a convex polygon lie on the boundary: at vertices or
        // where the quadratic along an edge turns.
        const double fb = b - a, fc = c - a, fd = a - b - c + d;
        auto f = [&](double s, double t) { return a + fb * s + fc * t + fd * s * t; };
        for (int i = 0; i < n; ++i) {
          const double s0 = poly[i].x - x, t0 = poly[i].y - y;
          const double s1 = poly[(i + 1) % n].x - x, t1 = poly[(i + 1) % n].y - y;
          const double v0 = f(s0, t0);
          lo = std::min(lo, v0), hi = std::max(hi, v0);
          const double ds = s1 - s0, dt = t1 - t0, q = fd * ds * dt;
          if (q != 0) {
            const double lambda = -(fb * ds + fc * dt + fd * (s0 * dt + t0 * ds)) / (2 * q);
            if (lambda > 0 && lambda < 1) {
              const double v = f(s0 + lambda * ds, t0 + lambda * dt);
              lo = std::min(lo, v), hi = std::max(hi, v);
            }
          }
        }
        if (c_.decide(lo, hi) == Verdict::kMixed) return Verdict::kMixed;
      }
    }
    return target;
  }

  // The region clipped to the unit square at (x, y) (Sutherland-Hodgman,
  // boundary inclusive). Returns the vertex count.
  static int clip(const Region& r, int x, int y, Point* out) {
    Point a[8], b[8];
    int n = 3;
    for (int i = 0; i < 3; ++i) a[i] = r.p[i];
    const double edges[4] = {double(x), double(x + 1), double(y), double(y + 1)};
    // Only the cell edges that cut the region's bounding box can clip it.
    const double xmin = std::min({r.p[0].x, r.p[1].x, r.p[2].x}),
                 xmax = std::max({r.p[0].x, r.p[1].x, r.p[2].x});
    const double ymin = std::min({r.p[0].y, r.p[1].y, r.p[2].y}),
                 ymax = std::max({r.p[0].y, r.p[1].y, r.p[2].y});
    const bool cuts[4] = {xmin<edges[0], xmax> edges[1], ymin<edges[2], ymax> edges[3]};
    for (int e = 0; e < 4 && n > 0; ++e) {
      if (!cuts[e]) continue;
      auto inside = [&](const Point& p) {
        switch (e) {
          case 0:
            return p.x >= edges[0];
          case 1:
            return p.x <= edges[1];
          case 2:
            return p.y >= edges[2];
          default:
            return p.y <= edges[3];
        }
      };
      auto cross = [&](const Point& p, const Point& q) {
        const bool vertical = e < 2;
        const double k = edges[e];
        const double t = vertical ? (k - p.x) / (q.x - p.x) : (k - p.y) / (q.y - p.y);
        return vertical ? Point{k, p.y + t * (q.y - p.y)} : Point{p.x + t * (q.x - p.x), k};
      };
      int m = 0;
      for (int i = 0; i < n; ++i) {
        const Point& p = a[i];
        const Point& q = a[(i + 1) % n];
        const bool pin = inside(p), qin = inside(q);
        if (pin) b[m++] = p;
        if (pin != qin && m < 8) b[m++] = cross(p, q);
      }
      n = m;
      std::copy(b, b + n, a);
    }
    std::copy(a, a + n, out);
    return n;
  }

  void buildTables(int x0, int x1, int y0, int y1) {
    colBase_ = x0, colEnd_ = x1, rowBase_ = y0, rowEnd_ = y1;
    cols_.resize(size_t(x1 - x0 + 1));
    rows_.resize(size_t(y1 - y0 + 1));
    for (int x = x0; x <= x1; ++x) cols_[size_t(x - x0)] = paddedIndex(x, c_.w, c_.test.addressU);
    for (int y = y0; y <= y1; ++y)
      rows_[size_t(y - y0)] = size_t(paddedIndex(y, c_.h, c_.test.addressV)) * size_t(c_.w + 1);
  }
  // Makes sure the tables reach [x0, x1] x [y0, y1].
  void cover(int x0, int x1, int y0, int y1) {
    if (x0 >= colBase_ && x1 <= colEnd_ && y0 >= rowBase_ && y1 <= rowEnd_) return;
    constexpr int kSlack = 256;
    buildTables(x0 - kSlack, x1 + kSlack, y0 - kSlack, y1 + kSlack);
  }
  int col(int x) const { return cols_[size_t(x - colBase_)]; }
  const float* rowPointer(int y) const { return c_.padded.data() + rows_[size_t(y - rowBase_)]; }

  const Context& c_;
  std::vector<int> cols_;
  std::vector<size_t> rows_;
  int colBase_ = 0, colEnd_ = -1, rowBase_ = 0, rowEnd_ = -1;
};

// ---- One triangle ---------------------------------------------------------

// 4-state codes, two bits per micro-triangle in bird-curve order (the
// VK_KHR_opacity_micromap 4-state layout), at the level baked.
struct TriangleBake {
  uint32_t level = 0;
  std::vector<uint8_t> packed;
  // Automatic levels and budgets: per level 0..level, the unknown count and
  // whether every micro-triangle has one state (a special index).
  std::vector<uint32_t> unknownPerLevel;
  std::vector<uint8_t> uniformPerLevel;
};

// Parent state of the four children packed in one byte. A parent is known
// only if its four children agree on it (its region is their union); an
// unknown parent leans the way its centroid does, and its centroid is the
// centroid of its central child, which the bird curve always puts second.
struct Reduction {
  uint8_t parent[256];
  uint8_t count[256][4];  // how many of the four codes are each state
  uint32_t counts[256];   // the same, one byte per state
  Reduction() {
    for (int byte = 0; byte < 256; ++byte) {
      const int s[4] = {byte & 3, (byte >> 2) & 3, (byte >> 4) & 3, (byte >> 6) & 3};
      for (int k = 0; k < 4; ++k) count[byte][k] = 0;
      for (int k = 0; k < 4; ++k) ++count[byte][s[k]];
      counts[byte] = 0;
      for (int k = 0; k < 4; ++k) counts[byte] |= uint32_t(count[byte][k]) << (8 * k);
      if (s[0] == s[1] && s[1] == s[2] && s[2] == s[3] && s[0] < 2) {
        parent[byte] = uint8_t(s[0]);
      } else {
        const bool leansOpaque =
            s[1] == int(MicromapState::kOpaque) || s[1] == int(MicromapState::kUnknownOpaque);
        parent[byte] = uint8_t(leansOpaque ? MicromapState::kUnknownOpaque
                                           : MicromapState::kUnknownTransparent);
      }
    }
  }
};
const Reduction& reduction() {
  static const Reduction r;
  return r;
}

// The 4-state data one level coarser (level >= 1).
void reduceOnce(const std::vector<uint8_t>& packed, uint32_t level, std::vector<uint8_t>& out) {
  const Reduction& red = reduction();
  out.assign(size_t(triangleDataSize(level - 1, kFormat4State)), 0);
  if (level == 1) {
    out[0] = red.parent[packed[0]];
    return;
  }
  // Each input byte is one parent; four parents make an output byte.
  for (size_t i = 0; i < out.size(); ++i) {
    const uint8_t* in = &packed[4 * i];
    out[i] = uint8_t(red.parent[in[0]] | red.parent[in[1]] << 2 | red.parent[in[2]] << 4 |
                     red.parent[in[3]] << 6);
  }
}
std::vector<uint8_t> reduceOnce(const std::vector<uint8_t>& packed, uint32_t level) {
  std::vector<uint8_t> out;
  reduceOnce(packed, level, out);
  return out;
}

// Counts of each state in 4-state data of `level`.
std::array<uint64_t, 4> countStates(const std::vector<uint8_t>& packed, uint32_t level) {
  std::array<uint64_t, 4> n{0, 0, 0, 0};
  if (level == 0) {
    ++n[packed[0] & 3];
    return n;
  }
  // Four 8-bit counters in one word per byte value, flushed before they can
  // overflow (63 bytes add at most 252 to a counter).
  const Reduction& red = reduction();
  for (size_t i = 0; i < packed.size();) {
    const size_t end = std::min(packed.size(), i + 63);
    uint32_t sum = 0;
    for (; i < end; ++i) sum += red.counts[packed[i]];
    for (int k = 0; k < 4; ++k) n[k] += (sum >> (8 * k)) & 0xff;
  }
  return n;
}

class TriangleBaker {
 public:
  explicit TriangleBaker(const Context& ctx) : ctx_(ctx), classifier_(ctx) {}

  void bake(const Point uv[3], uint32_t level, bool levelStatistics, TriangleBake& out) {
    level_ = level;
    for (int i = 0; i < 3; ++i) grid_[i] = ctx_.toGrid(uv[i].x, uv[i].y);
    classifier_.beginTriangle(grid_);
    states_.resize(size_t(microTriangleCount(level)));
    visit(0, {0, 0, true}, 0, {{grid_[0], grid_[1], grid_[2]}});
    // Pack two bits per state.
    out.level = level;
    out.packed.resize(size_t(triangleDataSize(level, kFormat4State)));
    if (level == 0) {
      out.packed[0] = states_[0];
    } else {
      // Four one-byte states (each 0..3) into one byte, a word at a time.
      for (size_t i = 0; i < out.packed.size(); ++i) {
        uint32_t w;
        std::memcpy(&w, &states_[4 * i], 4);
        out.packed[i] =
            uint8_t((w & 0x3) | ((w >> 6) & 0xc) | ((w >> 12) & 0x30) | ((w >> 18) & 0xc0));
      }
    }
    out.unknownPerLevel.clear(), out.uniformPerLevel.clear();
    if (!levelStatistics) return;
    out.unknownPerLevel.assign(level + 1, 0);
    out.uniformPerLevel.assign(level + 1, 0);
    const std::vector<uint8_t>* data = &out.packed;
    for (uint32_t l = level + 1; l-- > 0;) {
      const auto n = countStates(*data, l);
      out.unknownPerLevel[l] = uint32_t(n[2] + n[3]);
      out.uniformPerLevel[l] = std::find(n.begin(), n.end(), microTriangleCount(l)) != n.end();
      if (l == 0) break;
      // Ping-pong between two scratch buffers kept across triangles.
      std::vector<uint8_t>& next = data == &scratch_[0] ? scratch_[1] : scratch_[0];
      reduceOnce(*data, l, next);
      data = &next;
    }
  }

 private:
  // The grid position of lattice point (i, j) of the level being baked.
  Point at(uint32_t i, uint32_t j, uint32_t level) const {
    const double s = 1.0 / double(1u << level);
    const double u = i * s, v = j * s;
    return {grid_[0].x + u * (grid_[1].x - grid_[0].x) + v * (grid_[2].x - grid_[0].x),
            grid_[0].y + u * (grid_[1].y - grid_[0].y) + v * (grid_[2].y - grid_[0].y)};
  }

  // An undecided micro-triangle: the side of the alpha test its centroid's
  // value (`alphaAt`) falls on chooses which unknown state it gets.
  template <class AlphaAt>
  void leafUndecided(uint32_t index, const Region& r, AlphaAt&& alphaAt) {
    const Point c{(r.p[0].x + r.p[1].x + r.p[2].x) / 3, (r.p[0].y + r.p[1].y + r.p[2].y) / 3};
    const bool centrePasses = ctx_.test.passes(float(alphaAt(c)));
    states_[index] =
        uint8_t(centrePasses ? MicromapState::kUnknownOpaque : MicromapState::kUnknownTransparent);
  }

  void fill(uint32_t level, uint32_t index, uint8_t state) {
    const uint64_t span = uint64_t(1) << (2 * (level_ - level));
    std::memset(states_.data() + index * span, state, span);
  }

  // A node of the subdivision: its lattice cell, bird-curve index and region.
  // Its four children are the bird curve's indices 4*index..4*index+3.
  void visit(uint32_t level, MicroTriangleCell cell, uint32_t index, const Region& r) {
    int x0, x1, y0, y1;
    classifier_.tapRange(r, x0, x1, y0, y1);
    Verdict v = classifier_.coarse(x0, x1, y0, y1);
    if (v == Verdict::kMixed && ctx_.bilinear && x1 == x0 + 1 && y1 == y0 + 1) {
      // Inside one bilinear cell the whole subtree is one patch.
      Patch patch;
      patch.x = x0, patch.y = y0;
      classifier_.cellTaps(x0, y0, patch.tap);
      return visitPatch(level, cell, index, r, patch);
    }
    if (v == Verdict::kMixed && !ctx_.bilinear && x0 == x1 && y0 == y1) {
      // Inside one texel under nearest filtering: every descendant has that
      // one value, within the margin of the cutoff; unknown, leaning as it.
      const bool passes = ctx_.test.passes(float(classifier_.sample(r.p[0])));
      return fill(
          level, index,
          uint8_t(passes ? MicromapState::kUnknownOpaque : MicromapState::kUnknownTransparent));
    }
    // Exact where it pays: at the leaves always; above them when the node
    // is small enough that its exact verdict costs less than its children.
    if (v == Verdict::kMixed && (level == level_ || classifier_.small(x0, x1, y0, y1)))
      v = classifier_.refine(r, x0, x1, y0, y1);
    if (v == Verdict::kPass) return fill(level, index, uint8_t(MicromapState::kOpaque));
    if (v == Verdict::kFail) return fill(level, index, uint8_t(MicromapState::kTransparent));
    if (level == level_)
      return leafUndecided(index, r, [&](const Point& c) { return classifier_.sample(c); });
    MicroTriangleCell children[4];
    Region regions[4];
    split(level, cell, children, regions);
    for (int k = 0; k < 4; ++k)
      visit(level + 1, children[k], birdCurveIndexOfCell(children[k], level + 1), regions[k]);
  }

  // The four children of a node: lattice cells and regions (corners as
  // microTriangleVertices lists them).
  void split(uint32_t level, MicroTriangleCell cell, MicroTriangleCell children[4],
             Region regions[4]) const {
    const uint32_t l = level + 1, u = 2 * cell.iu, w = 2 * cell.iv;
    if (cell.upright) {
      children[0] = {u, w, true}, children[1] = {u + 1, w, true}, children[2] = {u, w + 1, true};
      children[3] = {u, w, false};
    } else {
      children[0] = {u + 1, w + 1, false}, children[1] = {u, w + 1, false};
      children[2] = {u + 1, w, false}, children[3] = {u + 1, w + 1, true};
    }
    for (int i = 0; i < 4; ++i) {
      const MicroTriangleCell& k = children[i];
      regions[i] =
          k.upright
              ? Region{{at(k.iu, k.iv, l), at(k.iu + 1, k.iv, l), at(k.iu, k.iv + 1, l)}}
              : Region{{at(k.iu + 1, k.iv + 1, l), at(k.iu, k.iv + 1, l), at(k.iu + 1, k.iv, l)}};
    }
  }

  // One bilinear cell's patch f(s, t) = a + (b-a) s + (c-a) t + (a-b-c+d) s t.
  struct Patch {
    int x, y;
    double tap[4];
    double f(const Point& p) const {
      const double s = p.x - x, t = p.y - y;
      const double a = tap[0], fb = tap[1] - a, fc = tap[2] - a, fd = a - tap[1] - tap[2] + tap[3];
      return a + fb * s + fc * t + fd * s * t;
    }
  };

  // A node inside one cell: its exact range is the patch's extremes on its
  // boundary (corners and the turning points along its edges), no clipping
  // and no texture reads; the children stay inside the cell.
  void visitPatch(uint32_t level, MicroTriangleCell cell, uint32_t index, const Region& r,
                  const Patch& patch) {
    double lo = INFINITY, hi = -INFINITY;
    for (const Point& p : r.p) {
      const double v = patch.f(p);
      lo = std::min(lo, v), hi = std::max(hi, v);
    }
    Verdict v = ctx_.decide(lo, hi);
    if (v != Verdict::kMixed) {
      const double a = patch.tap[0], fb = patch.tap[1] - a, fc = patch.tap[2] - a,
                   fd = a - patch.tap[1] - patch.tap[2] + patch.tap[3];
      for (int i = 0; i < 3 && v != Verdict::kMixed; ++i) {
        const Point& p = r.p[i];
        const Point& q = r.p[(i + 1) % 3];
        const double s0 = p.x - patch.x, t0 = p.y - patch.y, ds = q.x - p.x, dt = q.y - p.y;
        const double quad = fd * ds * dt;
        if (quad == 0) continue;
        const double lambda = -(fb * ds + fc * dt + fd * (s0 * dt + t0 * ds)) / (2 * quad);
        if (lambda > 0 && lambda < 1) {
          const double s = s0 + lambda * ds, t = t0 + lambda * dt;
          const double value = a + fb * s + fc * t + fd * s * t;
          lo = std::min(lo, value), hi = std::max(hi, value);
          v = ctx_.decide(lo, hi);
        }
      }
    }
    if (v == Verdict::kPass) return fill(level, index, uint8_t(MicromapState::kOpaque));
    if (v == Verdict::kFail) return fill(level, index, uint8_t(MicromapState::kTransparent));
    if (level == level_) return leafUndecided(index, r, [&](const Point& c) { return patch.f(c); });
    MicroTriangleCell children[4];
    Region regions[4];
    split(level, cell, children, regions);
    for (int k = 0; k < 4; ++k)
      visitPatch(level + 1, children[k], birdCurveIndexOfCell(children[k], level + 1), regions[k],
                 patch);
  }

  const Context& ctx_;
  Classifier classifier_;
  uint32_t level_ = 0;
  Point grid_[3];
  std::vector<uint8_t> states_;  // one per micro-triangle, reused across triangles
  std::vector<uint8_t> scratch_[2];
};

// A micromap triangle's identity for deduplication: level and state data
// (and, when deduplication is off, the mesh triangle, so nothing matches).
struct StateKey {
  uint32_t level, triangle;
  std::string_view data;
  bool operator==(const StateKey&) const = default;
};
struct StateKeyHash {
  size_t operator()(const StateKey& k) const {
    return std::hash<std::string_view>()(k.data) ^ (size_t(k.level) * 0x9e3779b97f4a7c15ull) ^
           (size_t(k.triangle) << 20);
  }
};

uint32_t footprintLevel(const Point uv[3], const AlphaImage& image, const BakeOptions& o) {
  const double ax = (uv[1].x - uv[0].x) * image.width, ay = (uv[1].y - uv[0].y) * image.height;
  const double bx = (uv[2].x - uv[0].x) * image.width, by = (uv[2].y - uv[0].y) * image.height;
  const double texels = std::fabs(ax * by - ay * bx) / 2;
  const double perMicro = std::max(1e-6, double(o.texelsPerMicroTriangle));
  if (!(texels > perMicro)) return 0;
  // 4^L micro-triangles of `perMicro` texels each cover the triangle.
  const double level = std::ceil(std::log(texels / perMicro) / std::log(4.0));
  return uint32_t(std::clamp(level, 0.0, double(o.maxSubdivisionLevel)));
}

}  // namespace

AlphaImage AlphaImage::fromUnorm8(uint32_t width, uint32_t height, std::span<const uint8_t> texels,
                                  uint32_t stride, uint32_t channel) {
  AlphaImage img;
  img.width = width, img.height = height;
  img.alpha.resize(size_t(width) * height);
  for (size_t i = 0; i < img.alpha.size(); ++i)
    img.alpha[i] = texels[i * stride + channel] / 255.0f;
  return img;
}

bool AlphaTest::passes(float a) const {
  switch (compare) {
    case AlphaCompare::kGreater:
      return a > cutoff;
    case AlphaCompare::kGreaterEqual:
      return a >= cutoff;
    case AlphaCompare::kLess:
      return a < cutoff;
    case AlphaCompare::kLessEqual:
      return a <= cutoff;
  }
  return false;
}

float sampleAlpha(const AlphaImage& image, const AlphaTest& test, double u, double v) {
  const Sampler sampler(image, test);  // no tables: sampling needs none
  return float(sampler.sample(sampler.toGrid(u, v)));
}

std::string BakeStats::summary() const {
  std::ostringstream s;
  const double n = microTriangles ? double(microTriangles) : 1.0;
  s.setf(std::ios::fixed);
  s.precision(3);
  s << triangles << " triangles, " << microTriangles
    << " micro-triangles: " << 100 * perState[0] / n << "% transparent, " << 100 * perState[1] / n
    << "% opaque, " << 100 * (perState[2] + perState[3]) / n << "% unknown; " << specialTriangles
    << " special-index triangles, " << uniqueMicromapTriangles << " unique micromap triangles ("
    << uvDuplicates << " UV duplicates, " << stateDuplicates << " state duplicates); "
    << dataBytes + recordBytes + indexBytes << " bytes (" << dataBytes << " data, " << recordBytes
    << " records, " << indexBytes << " indices); setup " << setupSeconds << " s, classify "
    << classifySeconds << " s, pack " << packSeconds << " s";
  return s.str();
}

Result<Micromap> BakeResult::micromap() const {
  return Micromap::build({usage, triangles.data(), sizeof(MicromapTriangleKHR), data, false});
}

TrianglesOpacityMicromap BakeResult::binding(const Micromap* m) const {
  return {indexType, indices.data(), indexTypeSize(indexType), 0, m};
}

Result<BakeResult> bakeOpacityMicromap(const BakeMesh& mesh, const AlphaTest& test,
                                       const BakeOptions& options) {
  const auto start = Clock::now();
  // ---- Validate the input.
  if (options.format != kFormat2State && options.format != kFormat4State)
    return Status::error("bake: format " + std::to_string(options.format) +
                         " is not 1 (2-state) or 2 (4-state)");
  const uint32_t maxLevel =
      options.automaticLevel ? options.maxSubdivisionLevel : options.subdivisionLevel;
  if (maxLevel > 12)
    return Status::error(
        "bake: subdivision level " + std::to_string(maxLevel) +
        " above 12 (16M micro-triangles per triangle) is not supported by the baker");
  if (test.mipLevel >= mesh.mips.size())
    return Status::error("bake: the alpha test samples mip level " + std::to_string(test.mipLevel) +
                         " but the texture has " + std::to_string(mesh.mips.size()) + " levels");
  const AlphaImage& image = mesh.mips[test.mipLevel];
  if (image.width == 0 || image.height == 0 ||
      image.alpha.size() != size_t(image.width) * image.height)
    return Status::error("bake: mip level " + std::to_string(test.mipLevel) + " is " +
                         std::to_string(image.width) + "x" + std::to_string(image.height) +
                         " with " + std::to_string(image.alpha.size()) + " texels");
  if (uint64_t(image.width) * image.height >= (uint64_t(1) << 32))
    return Status::error("bake: mip level " + std::to_string(test.mipLevel) + " is " +
                         std::to_string(image.width) + "x" + std::to_string(image.height) +
                         ", 2^32 texels or more (the baker counts texels in 32 bits)");
  if (mesh.uvs.size() % 2) return Status::error("bake: the UV array has an odd number of floats");
  const size_t vertexCount = mesh.uvs.size() / 2;
  if (!mesh.indices32.empty() && !mesh.indices16.empty())
    return Status::error("bake: give 16-bit or 32-bit indices, not both");
  const size_t indexCount = !mesh.indices32.empty() ? mesh.indices32.size() : mesh.indices16.size();
  if (indexCount % 3)
    return Status::error("bake: " + std::to_string(indexCount) +
                         " indices is not a whole number of triangles");
  const uint32_t triangleCount = uint32_t(indexCount ? indexCount / 3 : vertexCount / 3);
  if (!indexCount && vertexCount % 3)
    return Status::error("bake: " + std::to_string(vertexCount) +
                         " vertices without indices is not a whole number of triangles");
  auto vertex = [&](size_t i) -> uint32_t {
    if (!mesh.indices32.empty()) return mesh.indices32[i];
    if (!mesh.indices16.empty()) return mesh.indices16[i];
    return uint32_t(i);
  };
  for (size_t i = 0; i < (indexCount ? indexCount : vertexCount); ++i)
    if (vertex(i) >= vertexCount)
      return Status::error("bake: index " + std::to_string(i) + " = " + std::to_string(vertex(i)) +
                           " is past the " + std::to_string(vertexCount) + " vertices");
  {
    // Grid coordinates stay within +-2^30 texels, so they fit an int.
    const double limit = double(1 << 30) / (double(std::max(image.width, image.height)) + 1);
    for (size_t i = 0; i < mesh.uvs.size(); ++i) {
      if (!std::isfinite(mesh.uvs[i]))
        return Status::error("bake: UV of vertex " + std::to_string(i / 2) + " is not finite");
      if (std::fabs(mesh.uvs[i]) > limit)
        return Status::error("bake: UV of vertex " + std::to_string(i / 2) + " is " +
                             std::to_string(mesh.uvs[i]) + ", more than 2^30 texels (" +
                             std::to_string(limit) + " texture sizes) from the origin");
    }
  }

  const Context ctx(image, test);
  auto uvOf = [&](uint32_t t, Point out[3]) {
    for (int k = 0; k < 3; ++k) {
      const uint32_t v = vertex(size_t(t) * 3 + k);
      out[k] = {mesh.uvs[2 * v], mesh.uvs[2 * v + 1]};
    }
  };

  // ---- Levels and UV duplicates.
  BakeResult result;
  BakeStats& stats = result.stats;
  stats.triangles = triangleCount;
  const bool redistribute = options.automaticLevel && options.redistribute;
  const bool levelStatistics = redistribute || options.memoryBudget != 0;
  std::vector<uint32_t> footprint(triangleCount), levels(triangleCount),
      representative(triangleCount);
  {
    std::unordered_map<std::string, uint32_t> seen;
    for (uint32_t t = 0; t < triangleCount; ++t) {
      Point uv[3];
      uvOf(t, uv);
      footprint[t] =
          options.automaticLevel ? footprintLevel(uv, image, options) : options.subdivisionLevel;
      levels[t] = redistribute
                      ? std::min(options.maxSubdivisionLevel, footprint[t] + options.refineLevels)
                      : footprint[t];
      representative[t] = t;
      if (!options.deduplicate) continue;
      float key[7];
      for (int k = 0; k < 3; ++k) key[2 * k] = float(uv[k].x), key[2 * k + 1] = float(uv[k].y);
      key[6] = float(levels[t]);
      auto [it, added] =
          seen.emplace(std::string(reinterpret_cast<const char*>(key), sizeof key), t);
      if (!added) representative[t] = it->second, ++stats.uvDuplicates;
    }
  }
  // Working memory, refused up front: the classification keeps one byte per
  // micro-triangle of every triangle it bakes.
  {
    // Besides the states, every mesh triangle has its level, representative,
    // index and bake record.
    uint64_t unique = 0, bytes = uint64_t(triangleCount) * (sizeof(TriangleBake) + 32);
    uint32_t deepest = 0;
    for (uint32_t t = 0; t < triangleCount; ++t)
      if (representative[t] == t) {
        ++unique;
        bytes += microTriangleCount(levels[t]) + sizeof(TriangleBake) + 4 * (levels[t] + 1);
        deepest = std::max(deepest, levels[t]);
      }
    if (options.maxWorkingBytes && bytes > options.maxWorkingBytes)
      return Status::error("bake: " + std::to_string(unique) +
                           " distinct triangles at levels up to " + std::to_string(deepest) +
                           " need " + std::to_string(bytes) +
                           " bytes of working memory, above the limit of " +
                           std::to_string(options.maxWorkingBytes) +
                           " (BakeOptions::maxWorkingBytes; ommx-bake --max-memory)");
  }
  stats.setupSeconds = secondsSince(start);

  // ---- Classify, in parallel; the calling thread reports progress. The
  // finest triangles go first so the threads finish together.
  const auto classifyStart = Clock::now();
  std::vector<TriangleBake> bakes(triangleCount);
  std::vector<uint32_t> work;
  for (uint32_t t = 0; t < triangleCount; ++t)
    if (representative[t] == t) work.push_back(t);
  std::stable_sort(work.begin(), work.end(),
                   [&](uint32_t a, uint32_t b) { return levels[a] > levels[b]; });
  {
    std::atomic<size_t> next{0}, done{0};
    std::atomic<bool> cancelled{false};
    const uint32_t threads =
        std::max(1u, options.threads ? options.threads : std::thread::hardware_concurrency());
    // Small grabs when triangles are few (and costly), larger when many.
    const size_t grab = work.size() >= size_t(threads) * 1024 ? 16 : 1;
    auto worker = [&] {
      TriangleBaker baker(ctx);
      for (;;) {
        const size_t first = next.fetch_add(grab);
        if (first >= work.size() || cancelled) return;
        const size_t last = std::min(work.size(), first + grab);
        for (size_t i = first; i < last; ++i) {
          Point uv[3];
          uvOf(work[i], uv);
          baker.bake(uv, levels[work[i]], levelStatistics, bakes[work[i]]);
        }
        done += last - first;
      }
    };
    std::vector<std::thread> pool;
    for (uint32_t i = 1; i < threads; ++i) pool.emplace_back(worker);
    if (options.progress) {
      std::thread last(worker);
      while (done < work.size() && !cancelled) {
        if (!options.progress({uint32_t(done.load()), uint32_t(work.size())})) cancelled = true;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      last.join();
      if (!cancelled) options.progress({uint32_t(work.size()), uint32_t(work.size())});
    } else {
      worker();
    }
    for (auto& t : pool) t.join();
    if (cancelled) return Status::error("bake: cancelled");
  }

  // ---- Budget: lower levels where that adds the least unknown area (each
  // triangle weighing the same) per byte saved, until the state data fits.
  // The states of a lower level follow exactly from the baked ones, so
  // nothing is baked twice.
  if (levelStatistics) {
    auto bytesAt = [&](uint32_t t, uint32_t l) -> uint64_t {
      if (options.specialIndices && bakes[t].uniformPerLevel[l]) return 0;
      return triangleDataSize(l, options.format);
    };
    auto areaAt = [&](uint32_t t, uint32_t l) {
      return bakes[t].unknownPerLevel[l] / double(microTriangleCount(l));
    };
    uint64_t budget = options.memoryBudget, total = 0;
    if (!budget)  // redistribute: the bytes the footprint rule alone would use
      for (uint32_t t : work) budget += bytesAt(t, footprint[t]);
    for (uint32_t t : work) total += bytesAt(t, levels[t]);
    struct Candidate {
      double cost;
      uint32_t triangle;
      bool operator<(const Candidate& o) const { return cost > o.cost; }  // min-heap
    };
    auto costOf = [&](uint32_t t) {
      const uint32_t l = levels[t];
      const double saved = double(bytesAt(t, l)) - double(bytesAt(t, l - 1));
      return saved > 0 ? std::max(0.0, areaAt(t, l - 1) - areaAt(t, l)) / saved : INFINITY;
    };
    std::priority_queue<Candidate> heap;
    for (uint32_t t : work)
      if (levels[t] > 0) heap.push({costOf(t), t});
    while (total > budget && !heap.empty()) {
      const Candidate c = heap.top();
      heap.pop();
      const uint32_t t = c.triangle;
      if (c.cost == INFINITY) break;  // nothing left saves a byte
      total = total + bytesAt(t, levels[t] - 1) - bytesAt(t, levels[t]);
      --levels[t];
      if (levels[t] > 0) heap.push({costOf(t), t});
    }
    if (total > budget)
      return Status::error("bake: the memory budget of " + std::to_string(budget) +
                           " bytes is below the " + std::to_string(total) +
                           " bytes of level 0 for every triangle");
    for (uint32_t t : work)
      while (bakes[t].level > levels[t]) {
        bakes[t].packed = reduceOnce(bakes[t].packed, bakes[t].level);
        --bakes[t].level;
      }
    for (uint32_t t = 0; t < triangleCount; ++t) levels[t] = levels[representative[t]];
  }
  stats.classifySeconds = secondsSince(classifyStart);

  // ---- Pack: 2-state resolution, special indices, state duplicates,
  // records, data, indices.
  const auto packStart = Clock::now();
  // 2-state: every 4-state code mapped to the state it resolves to.
  uint8_t resolved[4] = {0, 1, 2, 3};
  if (options.format == kFormat2State) {
    const bool unknownOpaque = options.resolve2State != UnknownResolution::kTransparent;
    const bool leanDecides = options.resolve2State == UnknownResolution::kMajority;
    resolved[2] = uint8_t(!leanDecides && unknownOpaque);
    resolved[3] = uint8_t(unknownOpaque);
  }
  uint8_t resolveByte[256], nibble[256];
  for (int byte = 0; byte < 256; ++byte) {
    resolveByte[byte] = nibble[byte] = 0;
    for (int k = 0; k < 4; ++k) {
      const uint8_t s = resolved[(byte >> (2 * k)) & 3];
      resolveByte[byte] |= uint8_t(s << (2 * k));
      nibble[byte] |= uint8_t((s & 1) << k);
    }
  }
  std::vector<int64_t> index(triangleCount);
  std::unordered_map<StateKey, uint32_t, StateKeyHash> uniqueStates;
  {
    uint64_t bytes = 0;  // reserved once: the data is appended triangle by triangle
    for (uint32_t t : work) bytes += triangleDataSize(bakes[t].level, options.format);
    result.data.reserve(size_t(bytes));
  }
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> histogram;
  std::vector<int64_t> repIndex(triangleCount, INT64_MIN);
  std::vector<std::array<uint64_t, 4>> counts(triangleCount);
  result.levels = levels;
  for (uint32_t t = 0; t < triangleCount; ++t) {
    const uint32_t r = representative[t];
    const TriangleBake& b = bakes[r];
    const uint64_t micro = microTriangleCount(b.level);
    stats.microTriangles += micro;
    if (repIndex[r] != INT64_MIN) {
      for (int k = 0; k < 4; ++k) stats.perState[k] += counts[r][k];
      index[t] = repIndex[r];
      if (index[t] < 0) ++stats.specialTriangles;
      continue;
    }
    // 2-state: resolve in place (the 4-state codes are not needed after).
    std::vector<uint8_t>& codes = bakes[r].packed;
    if (options.format == kFormat2State)
      for (uint8_t& byte : codes) byte = resolveByte[byte];
    counts[r] = countStates(codes, b.level);
    for (int k = 0; k < 4; ++k) stats.perState[k] += counts[r][k];
    const auto uniform = std::find(counts[r].begin(), counts[r].end(), micro);
    if (options.specialIndices && uniform != counts[r].end()) {
      // state 0 -> -1 (FULLY_TRANSPARENT), ..., 3 -> -4
      index[t] = -1 - int64_t(uniform - counts[r].begin());
      ++stats.specialTriangles;
    } else {
      if (options.format == kFormat2State) {
        std::vector<uint8_t> two(size_t(triangleDataSize(b.level, kFormat2State)), 0);
        for (size_t i = 0; i < codes.size(); ++i)
          two[i / 2] |= uint8_t(nibble[codes[i]] << (4 * (i % 2)));
        codes = std::move(two);
      }
      // Keys view the data where it stays (bakes[]), so nothing is copied
      // to look it up.
      const StateKey key{
          b.level, options.deduplicate ? 0u : t,
          std::string_view(reinterpret_cast<const char*>(codes.data()), codes.size())};
      auto [it, added] = uniqueStates.emplace(key, uint32_t(result.triangles.size()));
      if (added) {
        result.triangles.push_back(
            {uint32_t(result.data.size()), uint16_t(b.level), uint16_t(options.format)});
        result.data.insert(result.data.end(), codes.begin(), codes.end());
        ++histogram[{b.level, options.format}];
      } else {
        ++stats.stateDuplicates;
      }
      index[t] = it->second;
    }
    repIndex[r] = index[t];
  }
  for (const auto& [k, n] : histogram) result.usage.push_back({n, k.first, k.second});
  const uint64_t records = result.triangles.size();
  result.indexType = records <= 0xFC && options.allowUint8Indices ? kIndexTypeUint8
                     : records <= 0xFFFC                          ? kIndexTypeUint16
                                                                  : kIndexTypeUint32;
  const uint32_t size = indexTypeSize(result.indexType);
  result.indices.resize(size_t(triangleCount) * size);
  for (uint32_t t = 0; t < triangleCount; ++t) {
    const uint32_t raw = uint32_t(uint64_t(index[t]));  // special indices: the unsigned cast
    std::memcpy(result.indices.data() + size_t(t) * size, &raw, size);
  }
  result.signedIndices = std::move(index);
  stats.uniqueMicromapTriangles = uint32_t(records);
  stats.dataBytes = result.data.size();
  stats.recordBytes = records * sizeof(MicromapTriangleKHR);
  stats.indexBytes = result.indices.size();
  stats.packSeconds = secondsSince(packStart);
  return result;
}

}  // namespace ommx
