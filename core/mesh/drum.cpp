#include "drum.hpp"

#include <algorithm>
#include <cmath>

#include "config.hpp"

namespace drumseg {

static_assert(kMaxDrumSides == kMaxDrumVertices, "config and geometry must agree on the limit");

void DrumShape::bounds(double& xmin, double& xmax, double& zmin, double& zmax) const {
  if (kind == Kind::Circle) {
    xmin = zmin = -radius;
    xmax = zmax = radius;
    return;
  }
  xmin = xmax = v[0].x;
  zmin = zmax = v[0].z;
  for (int k = 1; k < n; ++k) {
    xmin = std::min(xmin, v[k].x);
    xmax = std::max(xmax, v[k].x);
    zmin = std::min(zmin, v[k].z);
    zmax = std::max(zmax, v[k].z);
  }
}

namespace {

// Regular n-gon of side s centred on the origin with one side horizontal at
// the bottom (docs/physics.md §4: the triangle stands on a side at t = 0).
std::vector<Vec2> regular_polygon(int n, double side) {
  const double R = side / (2 * std::sin(M_PI / n));
  std::vector<Vec2> v(n);
  for (int k = 0; k < n; ++k) {
    const double th = -M_PI / 2 + M_PI / n + 2 * M_PI * k / n;
    v[k] = {R * std::cos(th), R * std::sin(th)};
  }
  return v;
}

// Shift the vertices so that their area centroid is the origin; make them
// anticlockwise.
void centre_and_orient(std::vector<Vec2>& v) {
  double a = 0, cx = 0, cz = 0;
  for (size_t k = 0; k < v.size(); ++k) {
    const Vec2& p = v[k];
    const Vec2& q = v[(k + 1) % v.size()];
    const double c = cross(p, q);
    a += c;
    cx += (p.x + q.x) * c;
    cz += (p.z + q.z) * c;
  }
  cx /= 3 * a;
  cz /= 3 * a;
  for (auto& p : v) p = {p.x - cx, p.z - cz};
  if (a < 0) std::reverse(v.begin(), v.end());
}

}  // namespace

DrumShape make_drum_shape(const DrumConfig& cfg) {
  DrumShape d;
  if (cfg.shape == DrumKind::Circle) {
    d.kind = DrumShape::Kind::Circle;
    d.radius = cfg.radius;
    return d;
  }
  std::vector<Vec2> v;
  if (cfg.shape == DrumKind::Triangle)
    v = regular_polygon(3, cfg.side);
  else if (cfg.shape == DrumKind::Polygon)
    v = regular_polygon(cfg.sides, cfg.side);
  else
    for (const auto& p : cfg.vertices) v.push_back({p[0], p[1]});
  centre_and_orient(v);
  const double th = cfg.orientation_deg * M_PI / 180;
  const double c = std::cos(th), s = std::sin(th);
  d.kind = DrumShape::Kind::Polygon;
  d.n = static_cast<int>(v.size());
  for (int k = 0; k < d.n; ++k) d.v[k] = {c * v[k].x - s * v[k].z, s * v[k].x + c * v[k].z};
  return d;
}

double area_below(const DrumShape& drum, double h) {
  double xmin, xmax, zmin, zmax;
  drum.bounds(xmin, xmax, zmin, zmax);
  const double pad = 1 + (xmax - xmin) + (zmax - zmin);
  return drum.area_inside(rectangle(xmin - pad, xmax + pad, zmin - pad, h), Vec2{0, 0});
}

double free_surface_height(const DrumShape& drum, double fill) {
  double xmin, xmax, zmin, zmax;
  drum.bounds(xmin, xmax, zmin, zmax);
  const double target = fill * drum.area();
  double lo = zmin, hi = zmax;
  // The area below z = h grows strictly with h inside the drum: bisect until
  // the bracket stops shrinking (machine precision).
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;
    (area_below(drum, mid) < target ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace drumseg
