// The drum as seen on the grid (drum frame, docs/physics.md §4): a convex polygon or a
// circle centred on the rotation axis at the origin. Device-copyable, so cut-cell
// kernels call its methods directly.
#pragma once

#include <string>
#include <vector>

#include "geometry.hpp"

namespace drumseg {

struct DrumConfig;

struct DrumShape {
  enum class Kind { Polygon, Circle };
  Kind kind = Kind::Polygon;
  int n = 0;  // polygon vertices, anticlockwise, centroid at the origin
  Vec2 v[kMaxDrumVertices];
  double radius = 0;  // circle

  // Exact area of the drum.
  KOKKOS_INLINE_FUNCTION double area() const {
    if (kind == Kind::Circle) return M_PI * radius * radius;
    double a = 0;
    for (int k = 0; k < n; ++k) a += cross(v[k], v[(k + 1) % n]);
    return 0.5 * a;
  }

  // Outward normal (unit) and offset of polygon edge k: inside is dot(n, q) <= offset.
  KOKKOS_INLINE_FUNCTION void edge_plane(int k, Vec2& normal, double& offset) const {
    const Vec2& a = v[k];
    const Vec2& b = v[(k + 1) % n];
    const double dx = b.x - a.x, dz = b.z - a.z;
    const double len = std::sqrt(dx * dx + dz * dz);
    normal = {dz / len, -dx / len};
    offset = dot(normal, a);
  }

  // Whether point q lies strictly inside the drum.
  KOKKOS_INLINE_FUNCTION bool contains(const Vec2& q) const {
    if (kind == Kind::Circle) return dot(q, q) < radius * radius;
    for (int k = 0; k < n; ++k) {
      Vec2 nrm;
      double off;
      edge_plane(k, nrm, off);
      if (!(dot(nrm, q) < off)) return false;
    }
    return true;
  }

  // Area of (convex polygon p) ∩ drum, with p given in coordinates relative to
  // `origin` (a nearby point such as a cell corner), so that the area of a
  // small cell far from the axis keeps its full relative precision.
  KOKKOS_INLINE_FUNCTION double area_inside(const ClipPolygon& p, const Vec2& origin) const {
    if (kind == Kind::Circle) {
      // p in the drum's coordinates, whether every vertex lies in the disk
      // (then the convex p does) and p's bounding box.
      ClipPolygon a = p;
      bool all_in = true;
      double xlo = 1e300, xhi = -1e300, zlo = 1e300, zhi = -1e300;
      for (int k = 0; k < p.n; ++k) {
        const Vec2 q{p.v[k].x + origin.x, p.v[k].z + origin.z};
        a.v[k] = q;
        all_in = all_in && dot(q, q) <= radius * radius;
        xlo = q.x < xlo ? q.x : xlo, xhi = q.x > xhi ? q.x : xhi;
        zlo = q.z < zlo ? q.z : zlo, zhi = q.z > zhi ? q.z : zhi;
      }
      if (all_in) return polygon_area(p);
      // No point of the bounding box in the disk: none of p is. Exactly 0,
      // where the signed pieces below would cancel only to round-off (about
      // 1e-13 of a cell at R = 0.1 m, Δx = 1 mm), leaving exterior cells with
      // a volume fraction above 0.
      const double nx = xlo > 0 ? xlo : (xhi < 0 ? xhi : 0.0);
      const double nz = zlo > 0 ? zlo : (zhi < 0 ? zhi : 0.0);
      if (nx * nx + nz * nz >= radius * radius) return 0.0;
      return disk_polygon_area(radius, a);
    }
    ClipPolygon c = p;
    for (int k = 0; k < n && c.n > 0; ++k) {
      Vec2 nrm;
      double off;
      edge_plane(k, nrm, off);
      c = clip_halfplane(c, nrm, off - dot(nrm, origin));
    }
    return c.n >= 3 ? polygon_area(c) : 0.0;
  }

  // Coordinate Dir (0: x, 1: z) of a point, and the other one.
  template <int Dir>
  KOKKOS_INLINE_FUNCTION static double across(const Vec2& p) {
    return Dir == 0 ? p.x : p.z;
  }
  template <int Dir>
  KOKKOS_INLINE_FUNCTION static double along(const Vec2& p) {
    return Dir == 0 ? p.z : p.x;
  }

  // Where polygon edge k (traversed v[k] → v[k+1]) crosses the grid line
  // {coordinate Dir = c}: the other coordinate. Faces and the wall pieces that
  // end on them use this one formula, so they agree to the last bit and every
  // cut cell closes to round-off however obliquely the edge crosses.
  template <int Dir>
  KOKKOS_INLINE_FUNCTION double edge_crossing(int k, double c) const {
    const Vec2& a = v[k];
    const Vec2& b = v[(k + 1) % n];
    if (across<Dir>(a) == c) return along<Dir>(a);
    if (across<Dir>(b) == c) return along<Dir>(b);
    return along<Dir>(a) + (c - across<Dir>(a)) * (along<Dir>(b) - along<Dir>(a)) /
                               (across<Dir>(b) - across<Dir>(a));
  }

  // The interval [lo, hi] of the grid line {coordinate Dir = c} inside the
  // drum; empty (hi <= lo) when it misses the drum or runs along a polygon edge
  // (a face on the wall is closed).
  template <int Dir>
  KOKKOS_INLINE_FUNCTION void line_inside(double c, double& lo, double& hi) const {
    lo = 1e300;
    hi = -1e300;
    if (kind == Kind::Circle) {
      if (c * c < radius * radius) {
        hi = std::sqrt(radius * radius - c * c);
        lo = -hi;
      }
      return;
    }
    for (int k = 0; k < n; ++k) {
      const double a = across<Dir>(v[k]) - c, b = across<Dir>(v[(k + 1) % n]) - c;
      if (a == 0 && b == 0) {
        lo = hi = 0;
        return;
      }
      if ((a <= 0 && b >= 0) || (a >= 0 && b <= 0)) {
        const double s = edge_crossing<Dir>(k, c);
        lo = s < lo ? s : lo;
        hi = s > hi ? s : hi;
      }
    }
  }

  // Open fraction of the face {coordinate Dir = c, other coordinate in [s0, s1]}.
  template <int Dir>
  KOKKOS_INLINE_FUNCTION double face_aperture(double c, double s0, double s1) const {
    double lo, hi;
    line_inside<Dir>(c, lo, hi);
    lo = lo > s0 ? lo : s0;
    hi = hi < s1 ? hi : s1;
    return hi > lo ? (hi - lo) / (s1 - s0) : 0.0;
  }

  // The drum wall inside the box [x0,x1]×[z0,z1]: its length and ∫ n ds (n the
  // outward unit normal). For any wall piece from P to Q, traversed
  // anticlockwise, ∫ n ds = (Q.z − P.z, P.x − Q.x); P and Q are vertices or the
  // canonical crossings with the box sides.
  KOKKOS_INLINE_FUNCTION void wall_in_box(double x0, double x1, double z0, double z1,
                                          double& length, Vec2& normal_integral) const {
    length = 0;
    normal_integral = {0, 0};
    auto add_piece = [&](const Vec2& P, const Vec2& Q, double piece_length) {
      length += piece_length;
      normal_integral.x += Q.z - P.z;
      normal_integral.z += P.x - Q.x;
    };
    const double side[4] = {x0, x1, z0, z1};
    if (kind == Kind::Polygon) {
      for (int k = 0; k < n; ++k) {
        const Vec2& a = v[k];
        const Vec2& b = v[(k + 1) % n];
        const double dx = b.x - a.x, dz = b.z - a.z;
        // Liang–Barsky, remembering which side clipped each end.
        const double p[4] = {-dx, dx, -dz, dz};
        const double q[4] = {a.x - x0, x1 - a.x, a.z - z0, z1 - a.z};
        double t_in = 0, t_out = 1;
        int s_in = -1, s_out = -1;
        bool outside = false;
        for (int s = 0; s < 4; ++s) {
          if (p[s] == 0) {
            if (q[s] < 0) outside = true;
            // An edge lying on a box side belongs to the cell on its inner side
            // (the face itself is closed, see line_inside): skip it here if the
            // drum interior is across that side.
            // (Anticlockwise edges have the interior on their left.)
            if (q[s] == 0 && ((s == 0 && dz > 0) || (s == 1 && dz < 0) || (s == 2 && dx < 0) ||
                              (s == 3 && dx > 0)))
              outside = true;
          } else {
            const double r = q[s] / p[s];
            if (p[s] < 0 && r > t_in) t_in = r, s_in = s;
            if (p[s] > 0 && r < t_out) t_out = r, s_out = s;
          }
        }
        if (outside || t_out <= t_in) continue;
        auto point_on = [&](int s, const Vec2& vertex) -> Vec2 {
          if (s < 0) return vertex;
          if (s < 2) return {side[s], edge_crossing<0>(k, side[s])};
          return {edge_crossing<1>(k, side[s]), side[s]};
        };
        const Vec2 P = point_on(s_in, a), Q = point_on(s_out, b);
        add_piece(P, Q, (t_out - t_in) * std::sqrt(dx * dx + dz * dz));
      }
      return;
    }
    // Circle: crossings with the box sides (the same formula as line_inside)
    // split it into arcs; keep those whose midpoint lies in the box.
    const double R = radius;
    Vec2 pts[9];
    double ang[9];
    int np = 0;
    for (int s = 0; s < 4; ++s) {
      const double c = side[s];
      if (c * c >= R * R) continue;
      const double h = std::sqrt(R * R - c * c);
      for (double sign : {1.0, -1.0}) {
        const Vec2 q = s < 2 ? Vec2{c, sign * h} : Vec2{sign * h, c};
        if (q.x >= x0 && q.x <= x1 && q.z >= z0 && q.z <= z1) pts[np++] = q;
      }
    }
    auto in_box = [&](double th) {
      const double x = R * std::cos(th), z = R * std::sin(th);
      return x >= x0 && x <= x1 && z >= z0 && z <= z1;
    };
    if (np == 0) {  // the box holds the whole circle (∫ n ds = 0) or none of it
      if (x0 <= -R && x1 >= R && z0 <= -R && z1 >= R) length = 2 * M_PI * R;
      return;
    }
    for (int a = 0; a < np; ++a) ang[a] = std::atan2(pts[a].z, pts[a].x);
    for (int a = 1; a < np; ++a)  // insertion sort by angle
      for (int b = a; b > 0 && ang[b - 1] > ang[b]; --b) {
        const double t = ang[b];
        ang[b] = ang[b - 1];
        ang[b - 1] = t;
        const Vec2 tp = pts[b];
        pts[b] = pts[b - 1];
        pts[b - 1] = tp;
      }
    for (int k = 0; k < np; ++k) {
      const int l = (k + 1) % np;
      const double a0 = ang[k], a1 = l > k ? ang[l] : ang[l] + 2 * M_PI;
      if (a1 > a0 && in_box(0.5 * (a0 + a1))) add_piece(pts[k], pts[l], R * (a1 - a0));
    }
  }

  // Bounding box of the drum.
  void bounds(double& xmin, double& xmax, double& zmin, double& zmax) const;
};

// Build the drum of a configuration: vertices anticlockwise, rotated by the
// configured orientation, shifted so that the centroid (the axis) is the origin.
DrumShape make_drum_shape(const DrumConfig& cfg);

// Height h of the horizontal free surface (drum frame, t = 0) for which
// area(drum ∩ {z <= h}) = fill × area(drum); bisection to machine precision.
double free_surface_height(const DrumShape& drum, double fill);

// Area of drum ∩ {z <= h}.
double area_below(const DrumShape& drum, double h);

}  // namespace drumseg
