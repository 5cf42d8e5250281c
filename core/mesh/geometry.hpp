// Exact planar geometry for the immersed drum (docs/physics.md §4): clipping of convex
// polygons, areas of polygon ∩ drum and segment ∩ drum, and the part of the drum
// wall inside a grid cell. Every function is device-callable and works on small
// fixed-size arrays, so cut cells are computed inside Kokkos kernels.
#pragma once

#include <cmath>

#include "drumseg.hpp"

namespace drumseg {

struct Vec2 {
  double x = 0, z = 0;
};

KOKKOS_INLINE_FUNCTION double cross(const Vec2& a, const Vec2& b) {
  return a.x * b.z - a.z * b.x;
}
KOKKOS_INLINE_FUNCTION double dot(const Vec2& a, const Vec2& b) {
  return a.x * b.x + a.z * b.z;
}

// Most vertices a drum polygon may have; a clipped cell has at most 4 more.
inline constexpr int kMaxDrumVertices = 64;
inline constexpr int kMaxClipVertices = kMaxDrumVertices + 4;

// A small convex polygon, vertices anticlockwise.
struct ClipPolygon {
  int n = 0;
  Vec2 v[kMaxClipVertices];
};

KOKKOS_INLINE_FUNCTION ClipPolygon rectangle(double x0, double x1, double z0, double z1) {
  ClipPolygon p;
  p.n = 4;
  p.v[0] = {x0, z0};
  p.v[1] = {x1, z0};
  p.v[2] = {x1, z1};
  p.v[3] = {x0, z1};
  return p;
}

// Shoelace area (positive for anticlockwise vertices).
KOKKOS_INLINE_FUNCTION double polygon_area(const ClipPolygon& p) {
  double a = 0;
  for (int k = 0; k < p.n; ++k) a += cross(p.v[k], p.v[(k + 1) % p.n]);
  return 0.5 * a;
}

// Keep the part of `p` where s(q) = dot(normal, q) - offset <= 0 (one
// Sutherland–Hodgman pass). The intersection point is interpolated from the
// two signed distances, so a vertex exactly on the line is kept unchanged.
KOKKOS_INLINE_FUNCTION ClipPolygon clip_halfplane(const ClipPolygon& p, const Vec2& normal,
                                                  double offset) {
  ClipPolygon out;
  for (int k = 0; k < p.n; ++k) {
    const Vec2& a = p.v[k];
    const Vec2& b = p.v[(k + 1) % p.n];
    const double sa = dot(normal, a) - offset;
    const double sb = dot(normal, b) - offset;
    if (sa <= 0) out.v[out.n++] = a;
    if ((sa < 0 && sb > 0) || (sa > 0 && sb < 0)) {
      const double t = sa / (sa - sb);
      out.v[out.n++] = {a.x + t * (b.x - a.x), a.z + t * (b.z - a.z)};
    }
  }
  return out;
}

// Signed area of disk(0, R) ∩ triangle(0, a, b): the pieces of the edge a→b
// inside the disk contribute their triangle, the pieces outside the circular
// sector. Inside/outside is decided on the edge parameter t against the roots
// t1 < t2 of |a + t (b − a)| = R, never by testing a point near the circle, so a
// tangent edge is classified exactly.
KOKKOS_INLINE_FUNCTION double disk_triangle_area(double R, const Vec2& a, const Vec2& b) {
  const Vec2 d{b.x - a.x, b.z - a.z};
  const double A = dot(d, d);
  if (A == 0) return 0;
  const double B = 2 * dot(a, d);
  const double C = dot(a, a) - R * R;
  const double disc = B * B - 4 * A * C;
  double t1 = 2, t2 = 2;  // empty inside-interval unless the line cuts the circle
  if (disc > 0) {
    const double sq = std::sqrt(disc);
    const double q = -0.5 * (B + (B >= 0 ? sq : -sq));  // stable roots
    t1 = q / A;
    t2 = (q != 0) ? C / q : t1;
    if (t1 > t2) {
      const double tmp = t1;
      t1 = t2;
      t2 = tmp;
    }
  }
  double ts[4];
  int nt = 0;
  ts[nt++] = 0;
  if (t1 > 0 && t1 < 1) ts[nt++] = t1;
  if (t2 > 0 && t2 < 1) ts[nt++] = t2;
  ts[nt++] = 1;
  double area = 0;
  for (int k = 0; k + 1 < nt; ++k) {
    const Vec2 p{a.x + ts[k] * d.x, a.z + ts[k] * d.z};
    const Vec2 q = (k + 2 == nt) ? b : Vec2{a.x + ts[k + 1] * d.x, a.z + ts[k + 1] * d.z};
    const double tm = 0.5 * (ts[k] + ts[k + 1]);
    if (tm > t1 && tm < t2)
      area += 0.5 * cross(p, q);
    else
      area += 0.5 * R * R * std::atan2(cross(p, q), dot(p, q));
  }
  return area;
}

// Area of disk(0, R) ∩ convex polygon p.
KOKKOS_INLINE_FUNCTION double disk_polygon_area(double R, const ClipPolygon& p) {
  double a = 0;
  for (int k = 0; k < p.n; ++k) a += disk_triangle_area(R, p.v[k], p.v[(k + 1) % p.n]);
  return a;
}

}  // namespace drumseg
