#include "ommx/assets/bake.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <mutex>
#include <queue>
#include <sstream>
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

// Min/max of the texels over power-of-two blocks, for O(1) conservative
// bounds of a rectangle of texels.
class MinMaxPyramid {
 public:
  explicit MinMaxPyramid(const AlphaImage& image) {
    levels_.push_back({image.width, image.height, {}, {}});
    levels_[0].lo = image.alpha;
    levels_[0].hi = image.alpha;
    while (levels_.back().w > 1 || levels_.back().h > 1) {
      const Level& p = levels_.back();
      Level l{(p.w + 1) / 2, (p.h + 1) / 2, {}, {}};
      l.lo.resize(size_t(l.w) * l.h);
      l.hi.resize(size_t(l.w) * l.h);
      for (uint32_t y = 0; y < l.h; ++y)
        for (uint32_t x = 0; x < l.w; ++x) {
          float lo = INFINITY, hi = -INFINITY;
          for (uint32_t dy = 0; dy < 2; ++dy)
            for (uint32_t dx = 0; dx < 2; ++dx) {
              const uint32_t sx = std::min(2 * x + dx, p.w - 1), sy = std::min(2 * y + dy, p.h - 1);
              lo = std::min(lo, p.lo[size_t(sy) * p.w + sx]);
              hi = std::max(hi, p.hi[size_t(sy) * p.w + sx]);
            }
          l.lo[size_t(y) * l.w + x] = lo;
          l.hi[size_t(y) * l.w + x] = hi;
        }
      levels_.push_back(std::move(l));
    }
  }

  // Bounds of texels [x0, x1] x [y0, y1] (inclusive, inside the image); may
  // cover a little more than asked, never less.
  void query(int x0, int x1, int y0, int y1, float& lo, float& hi) const {
    const int span = std::max(x1 - x0, y1 - y0) + 1;
    size_t k = 0;
    while (k + 1 < levels_.size() && (1 << k) < span) ++k;
    const Level& l = levels_[k];
    for (int by = y0 >> k; by <= (y1 >> k); ++by)
      for (int bx = x0 >> k; bx <= (x1 >> k); ++bx) {
        const size_t i = size_t(by) * l.w + size_t(bx);
        lo = std::min(lo, l.lo[i]);
        hi = std::max(hi, l.hi[i]);
      }
  }

 private:
  struct Level {
    uint32_t w, h;
    std::vector<float> lo, hi;
  };
  std::vector<Level> levels_;
};

// The intervals of texel indices that taps [lo, hi] on one axis resolve to.
void axisIntervals(int lo, int hi, int n, TextureAddress mode,
                   std::vector<std::pair<int, int>>& out, bool& border) {
  out.clear();
  if (mode == TextureAddress::kClampToEdge || mode == TextureAddress::kClampToBorder) {
    if (mode == TextureAddress::kClampToBorder && (lo < 0 || hi >= n)) border = true;
    const int a = std::clamp(lo, 0, n - 1), b = std::clamp(hi, 0, n - 1);
    if (mode == TextureAddress::kClampToBorder && (hi < 0 || lo >= n)) return;  // all outside
    out.push_back({a, b});
    return;
  }
  if (hi - lo + 1 >= (mode == TextureAddress::kRepeat ? n : 2 * n)) {
    out.push_back({0, n - 1});
    return;
  }
  // Walk the range, one run of consecutive texels at a time.
  int i = lo;
  while (i <= hi) {
    const int t = wrapIndex(i, n, mode);
    // Length of the run in which indices advance monotonically.
    int runEnd = i;
    const int step =
        (mode == TextureAddress::kMirroredRepeat && wrapIndex(i + 1, n, mode) < t) ? -1 : 1;
    while (runEnd + 1 <= hi && wrapIndex(runEnd + 1, n, mode) == wrapIndex(runEnd, n, mode) + step)
      ++runEnd;
    const int a = wrapIndex(i, n, mode), b = wrapIndex(runEnd, n, mode);
    out.push_back({std::min(a, b), std::max(a, b)});
    i = runEnd + 1;
  }
}

// ---- Regions ----------------------------------------------------------------

struct Point {
  double x, y;
};
struct Region {
  Point p[3];  // in texel-grid space (bilinear: cell corners at integer coordinates)
};

// The renderer's alpha test as the bake models it: addressing, filtering.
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

// The shared, read-only description of one bake: the sampler and the
// min/max pyramid of its image.
struct Context : Sampler {
  MinMaxPyramid pyramid;

  Context(const AlphaImage& img, const AlphaTest& t) : Sampler(img, t), pyramid(img) {}

  // The taps whose value can influence the region (inclusive texel range).
  void tapRange(const Region& r, int& x0, int& x1, int& y0, int& y1) const {
    const double xmin = std::min({r.p[0].x, r.p[1].x, r.p[2].x}),
                 xmax = std::max({r.p[0].x, r.p[1].x, r.p[2].x});
    const double ymin = std::min({r.p[0].y, r.p[1].y, r.p[2].y}),
                 ymax = std::max({r.p[0].y, r.p[1].y, r.p[2].y});
    x0 = int(std::floor(xmin)), y0 = int(std::floor(ymin));
    x1 = int(std::floor(xmax)) + (bilinear ? 1 : 0),
    y1 = int(std::floor(ymax)) + (bilinear ? 1 : 0);
  }

  // Conservative bounds of the filtered alpha over the region: the extremes
  // of every tap that can contribute.
  void coarseBounds(const Region& r, float& lo, float& hi, std::vector<std::pair<int, int>>& xs,
                    std::vector<std::pair<int, int>>& ys) const {
    int x0, x1, y0, y1;
    tapRange(r, x0, x1, y0, y1);
    lo = INFINITY, hi = -INFINITY;
    bool border = false;
    axisIntervals(x0, x1, w, test.addressU, xs, border);
    axisIntervals(y0, y1, h, test.addressV, ys, border);
    if (border) lo = std::min(lo, test.border), hi = std::max(hi, test.border);
    for (auto [ya, yb] : ys)
      for (auto [xa, xb] : xs) pyramid.query(xa, xb, ya, yb, lo, hi);
  }

  // Exact extremes of the filtered alpha over the region.
  void exactBounds(const Region& r, double& lo, double& hi) const {
    lo = INFINITY, hi = -INFINITY;
    for (const Point& p : r.p) {  // the corners always belong to the region
      const double a = sample(p);
      lo = std::min(lo, a), hi = std::max(hi, a);
    }
    int x0, x1, y0, y1;
    tapRange(r, x0, x1, y0, y1);
    if (!bilinear) {
      // Nearest: every texel square the region touches.
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          Point poly[8];
          if (clip(r, x, y, poly) == 0) continue;
          const double a = tap(x, y);
          lo = std::min(lo, a), hi = std::max(hi, a);
        }
      return;
    }
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) {
        const double a = tap(x, y), b = tap(x + 1, y), c = tap(x, y + 1), d = tap(x + 1, y + 1);
        const double cmin = std::min({a, b, c, d}), cmax = std::max({a, b, c, d});
        if (cmin >= lo && cmax <= hi) continue;  // cannot widen the bounds
        Point poly[8];
        const int n = clip(r, x, y, poly);
        if (n == 0) continue;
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
      }
  }

  // The region clipped to the unit square at (x, y) (Sutherland-Hodgman,
  // boundary inclusive). Returns the vertex count.
  static int clip(const Region& r, int x, int y, Point* out) {
    Point a[8], b[8];
    int n = 3;
    for (int i = 0; i < 3; ++i) a[i] = r.p[i];
    const double edges[4] = {double(x), double(x + 1), double(y), double(y + 1)};
    for (int e = 0; e < 4 && n > 0; ++e) {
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

  enum class Verdict { kPass, kFail, kMixed };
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

// ---- One triangle ---------------------------------------------------------

struct TriangleBake {
  uint32_t level = 0;
  std::vector<uint8_t> states;          // one per micro-triangle, bird-curve order
  std::vector<uint32_t> mixedPerLevel;  // undecided nodes per level (for the memory budget)
};

class TriangleBaker {
 public:
  TriangleBaker(const Context& ctx, uint32_t format, UnknownResolution resolve)
      : ctx_(ctx), format_(format), resolve_(resolve) {}

  void bake(const Point uv[3], uint32_t level, TriangleBake& out) {
    level_ = level;
    for (int i = 0; i < 3; ++i) grid_[i] = ctx_.toGrid(uv[i].x, uv[i].y);
    out.level = level;
    out.states.assign(size_t(microTriangleCount(level)), 0);
    out.mixedPerLevel.assign(level + 1, 0);
    states_ = out.states.data();
    mixed_ = out.mixedPerLevel.data();
    visit(0, 0, {{grid_[0], grid_[1], grid_[2]}});
  }

 private:
  Point at(const Barycentric& b) const {
    return {grid_[0].x + b.u * (grid_[1].x - grid_[0].x) + b.v * (grid_[2].x - grid_[0].x),
            grid_[0].y + b.u * (grid_[1].y - grid_[0].y) + b.v * (grid_[2].y - grid_[0].y)};
  }

  void fill(uint32_t level, uint32_t index, uint8_t state) {
    const uint64_t span = uint64_t(1) << (2 * (level_ - level));
    std::memset(states_ + index * span, state, span);
  }

  void visit(uint32_t level, uint32_t index, const Region& r) {
    float lo, hi;
    ctx_.coarseBounds(r, lo, hi, xs_, ys_);
    Context::Verdict v = ctx_.decide(lo, hi);
    if (v == Context::Verdict::kMixed && level == level_) {
      double elo, ehi;
      ctx_.exactBounds(r, elo, ehi);
      v = ctx_.decide(elo, ehi);
    }
    if (v == Context::Verdict::kPass) return fill(level, index, uint8_t(MicromapState::kOpaque));
    if (v == Context::Verdict::kFail)
      return fill(level, index, uint8_t(MicromapState::kTransparent));
    ++mixed_[level];
    if (level == level_) {
      // Undecided: unknown in 4-state (the centroid's side chooses which
      // unknown), resolved by the rule in 2-state.
      const Point c{(r.p[0].x + r.p[1].x + r.p[2].x) / 3, (r.p[0].y + r.p[1].y + r.p[2].y) / 3};
      const bool centrePasses = ctx_.test.passes(float(ctx_.sample(c)));
      uint8_t s;
      if (format_ == kFormat4State) {
        s = uint8_t(centrePasses ? MicromapState::kUnknownOpaque
                                 : MicromapState::kUnknownTransparent);
      } else {
        const bool opaque = resolve_ == UnknownResolution::kOpaque ||
                            (resolve_ == UnknownResolution::kMajority && centrePasses);
        s = uint8_t(opaque ? MicromapState::kOpaque : MicromapState::kTransparent);
      }
      states_[index] = s;
      return;
    }
    for (uint32_t child = 4 * index; child < 4 * index + 4; ++child) {
      const auto b = microTriangleVertices(child, level + 1);
      visit(level + 1, child, {{at(b[0]), at(b[1]), at(b[2])}});
    }
  }

  const Context& ctx_;
  uint32_t format_;
  UnknownResolution resolve_;
  uint32_t level_ = 0;
  Point grid_[3];
  uint8_t* states_ = nullptr;
  uint32_t* mixed_ = nullptr;
  std::vector<std::pair<int, int>> xs_, ys_;
};

uint32_t automaticLevel(const Point uv[3], const AlphaImage& image, const BakeOptions& o) {
  const double ax = (uv[1].x - uv[0].x) * image.width, ay = (uv[1].y - uv[0].y) * image.height;
  const double bx = (uv[2].x - uv[0].x) * image.width, by = (uv[2].y - uv[0].y) * image.height;
  const double texels = std::fabs(ax * by - ay * bx) / 2;
  const double perMicro = std::max(1e-6, double(o.texelsPerMicroTriangle));
  if (!(texels > perMicro)) return 0;
  // 4^L micro-triangles of `perMicro` texels each cover the triangle.
  const double level = std::ceil(std::log(texels / perMicro) / std::log(4.0));
  return uint32_t(std::clamp(level, 0.0, double(o.maxSubdivisionLevel)));
}

uint64_t packedBytes(uint32_t level, uint32_t format) { return triangleDataSize(level, format); }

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
  const Sampler sampler(image, test);  // no pyramid: sampling needs none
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
  for (size_t i = 0; i < mesh.uvs.size(); ++i)
    if (!std::isfinite(mesh.uvs[i]))
      return Status::error("bake: UV of vertex " + std::to_string(i / 2) + " is not finite");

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
  std::vector<uint32_t> levels(triangleCount), representative(triangleCount);
  {
    std::unordered_map<std::string, uint32_t> seen;
    for (uint32_t t = 0; t < triangleCount; ++t) {
      Point uv[3];
      uvOf(t, uv);
      levels[t] =
          options.automaticLevel ? automaticLevel(uv, image, options) : options.subdivisionLevel;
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
  stats.setupSeconds = secondsSince(start);

  // ---- Classify, in parallel; the calling thread reports progress.
  const auto classifyStart = Clock::now();
  std::vector<TriangleBake> bakes(triangleCount);
  std::vector<uint32_t> work;
  for (uint32_t t = 0; t < triangleCount; ++t)
    if (representative[t] == t) work.push_back(t);
  std::atomic<size_t> next{0}, done{0};
  std::atomic<bool> cancelled{false};
  auto runBakes = [&](const std::vector<uint32_t>& items) {
    next = 0, done = 0;
    const uint32_t threads =
        std::max(1u, options.threads ? options.threads : std::thread::hardware_concurrency());
    auto worker = [&] {
      TriangleBaker baker(ctx, options.format, options.resolve2State);
      for (;;) {
        const size_t first = next.fetch_add(16);
        if (first >= items.size() || cancelled) return;
        const size_t last = std::min(items.size(), first + 16);
        for (size_t i = first; i < last; ++i) {
          Point uv[3];
          uvOf(items[i], uv);
          baker.bake(uv, levels[items[i]], bakes[items[i]]);
        }
        done += last - first;
      }
    };
    std::vector<std::thread> pool;
    for (uint32_t i = 1; i < threads; ++i) pool.emplace_back(worker);
    if (options.progress) {
      std::thread last(worker);
      while (done < items.size() && !cancelled) {
        if (!options.progress({uint32_t(done.load()), uint32_t(items.size())})) cancelled = true;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      last.join();
      if (!cancelled) options.progress({uint32_t(items.size()), uint32_t(items.size())});
    } else {
      worker();
    }
    for (auto& t : pool) t.join();
  };
  runBakes(work);
  if (cancelled) return Status::error("bake: cancelled");

  // ---- Memory budget: lower levels where that adds the least undecided
  // area per byte saved, then bake those triangles again.
  if (options.memoryBudget) {
    uint64_t total = 0;
    for (uint32_t t : work) total += packedBytes(levels[t], options.format);
    struct Candidate {
      double cost;
      uint32_t triangle;
      bool operator<(const Candidate& o) const { return cost > o.cost; }  // min-heap
    };
    auto costOf = [&](uint32_t t) {
      const uint32_t l = levels[t];
      const auto& mixed = bakes[t].mixedPerLevel;
      // Undecided area at level l-1 minus at level l, per byte saved.
      const double lost =
          (l >= 1 && l - 1 < mixed.size() ? mixed[l - 1] / std::pow(4.0, l - 1) : 0) -
          (l < mixed.size() ? mixed[l] / std::pow(4.0, l) : 0);
      const double saved =
          double(packedBytes(l, options.format) - packedBytes(l - 1, options.format));
      return saved > 0 ? std::max(0.0, lost) / saved : INFINITY;
    };
    std::priority_queue<Candidate> heap;
    for (uint32_t t : work)
      if (levels[t] > 0) heap.push({costOf(t), t});
    std::vector<bool> changed(triangleCount, false);
    while (total > options.memoryBudget && !heap.empty()) {
      const Candidate c = heap.top();
      heap.pop();
      const uint32_t t = c.triangle;
      total -= packedBytes(levels[t], options.format) - packedBytes(levels[t] - 1, options.format);
      --levels[t];
      changed[t] = true;
      if (levels[t] > 0) heap.push({costOf(t), t});
    }
    if (total > options.memoryBudget)
      return Status::error("bake: the memory budget of " + std::to_string(options.memoryBudget) +
                           " bytes is below the " + std::to_string(total) +
                           " bytes of level 0 for every triangle");
    std::vector<uint32_t> again;
    for (uint32_t t : work)
      if (changed[t]) again.push_back(t);
    runBakes(again);
    if (cancelled) return Status::error("bake: cancelled");
    for (uint32_t t = 0; t < triangleCount; ++t)
      if (representative[t] != t) levels[t] = levels[representative[t]];
  }
  stats.classifySeconds = secondsSince(classifyStart);

  // ---- Pack: special indices, state duplicates, records, data, indices.
  const auto packStart = Clock::now();
  std::vector<int64_t> index(triangleCount);
  std::unordered_map<std::string, uint32_t> uniqueStates;
  std::map<std::pair<uint32_t, uint32_t>, uint32_t> histogram;
  std::vector<int64_t> repIndex(triangleCount, INT64_MIN);
  result.levels = levels;
  for (uint32_t t = 0; t < triangleCount; ++t) {
    const uint32_t r = representative[t];
    const TriangleBake& b = bakes[r];
    for (uint8_t s : b.states) ++stats.perState[s];
    stats.microTriangles += b.states.size();
    if (repIndex[r] != INT64_MIN) {
      index[t] = repIndex[r];
      if (index[t] < 0) ++stats.specialTriangles;
      continue;
    }
    const bool uniform =
        std::all_of(b.states.begin(), b.states.end(), [&](uint8_t s) { return s == b.states[0]; });
    if (options.specialIndices && uniform) {
      index[t] = -1 - int64_t(b.states[0]);  // state 0 -> -1 (FULLY_TRANSPARENT), ..., 3 -> -4
      ++stats.specialTriangles;
    } else {
      std::vector<uint8_t> packed(packedBytes(b.level, options.format), 0);
      for (uint32_t i = 0; i < b.states.size(); ++i)
        encodeState(packed.data(), 0, options.format, i, MicromapState(b.states[i]));
      std::string key(reinterpret_cast<const char*>(packed.data()), packed.size());
      key.push_back(char(b.level));
      auto [it, added] = uniqueStates.emplace(options.deduplicate ? key : std::to_string(t),
                                              uint32_t(result.triangles.size()));
      if (added) {
        result.triangles.push_back(
            {uint32_t(result.data.size()), uint16_t(b.level), uint16_t(options.format)});
        result.data.insert(result.data.end(), packed.begin(), packed.end());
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
