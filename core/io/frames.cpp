#include "frames.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include "error.hpp"
#include "segregation.hpp"

namespace drumseg {

namespace fs = std::filesystem;

namespace {

// Colour of pure species k of n (smallest first).
Rgb species_colour(int k, int n) {
  const Rgb red{215, 25, 28}, green{26, 150, 65}, blue{43, 90, 200};
  if (n == 1) return {150, 110, 60};
  if (n == 2) return k == 0 ? red : green;
  if (n == 3) return k == 0 ? red : (k == 1 ? blue : green);
  const Rgb palette[] = {red, {240, 140, 0}, blue, {140, 60, 170}, green, {0, 160, 160},
                         {120, 120, 0}, {90, 60, 30}};
  return palette[k % 8];
}

Rgb mix(Rgb a, Rgb b, double s) {  // (1 − s) a + s b
  s = std::clamp(s, 0.0, 1.0);
  auto m = [s](int x, int y) { return static_cast<std::uint8_t>(std::lround((1 - s) * x + s * y)); };
  return {m(a.r, b.r), m(a.g, b.g), m(a.b, b.b)};
}

// Bidisperse: green (c = 0, all large) through yellow (mixed) to red (all small).
Rgb bidisperse_colour(double c) {
  const Rgb green = species_colour(1, 2), yellow{235, 200, 40}, red = species_colour(0, 2);
  return c < 0.5 ? mix(green, yellow, 2 * c) : mix(yellow, red, 2 * c - 1);
}

double circumradius(const DrumShape& d) {
  if (d.kind == DrumShape::Kind::Circle) return d.radius;
  double r = 0;
  for (int k = 0; k < d.n; ++k) r = std::max(r, std::hypot(d.v[k].x, d.v[k].z));
  return r;
}

}  // namespace

Image render_frame(const Problem& p, const HostPhases& phi, const HostField& kappa, double t,
                   const std::string& label, int cells_across) {
  const int n = p.fields.species;
  const auto& r = p.grid.range;
  const auto& names = p.config.mixture.names;
  const int band = 64, margin = 16;
  int size = std::clamp(3 * (cells_across > 0 ? cells_across : r.nx), 480, 1024);
  size += size % 2;
  const int width = size, height = size + band;  // both even (ffmpeg's yuv420p)
  Image im(width, height, {235, 235, 235});
  const double R = circumradius(p.drum);
  const double s = (size - 2 * margin) / (2 * R);  // pixels per metre
  const double cx = 0.5 * width, cy = band + 0.5 * size;
  const double th = p.config.omega() * t, ct = std::cos(th), st = std::sin(th);
  const Rgb white{255, 255, 255}, black{0, 0, 0};

  for (int py = band; py < height; ++py)
    for (int px = 0; px < width; ++px) {
      const double X = (px + 0.5 - cx) / s, Z = (cy - (py + 0.5)) / s;  // lab
      const Vec2 q{ct * X + st * Z, -st * X + ct * Z};                 // drum frame
      if (!p.drum.contains(q)) continue;
      // The phase fractions at q, bilinear between the centres of the four
      // nearest cells that hold drum (weights renormalised over those), so
      // that the free surface and the cut walls are drawn smoothly instead
      // of cell by cell.
      const double fx = (q.x - p.grid.x0) / p.grid.dx - 0.5, fz = (q.z - p.grid.z0) / p.grid.dx - 0.5;
      const int i0 = static_cast<int>(std::floor(fx)), j0 = static_cast<int>(std::floor(fz));
      const double ax = fx - i0, az = fz - j0;
      double v[kMaxPhases] = {}, wsum = 0;
      for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 2; ++b) {
          const int j = r.js + j0 + a, i = r.is + i0 + b;
          if (i < 0 || j < 0 || i >= r.cells_x() || j >= r.cells_z() || !(kappa(j, i) > 0)) continue;
          const double w = (a ? az : 1 - az) * (b ? ax : 1 - ax);
          for (int k = 0; k < n; ++k) v[k] += w * phi(k, j, i);
          wsum += w;
        }
      if (!(wsum > 0)) continue;
      for (int k = 0; k < n; ++k) v[k] /= wsum;
      double g = 0;
      for (int k = 0; k < n; ++k) g += v[k];
      Rgb c = white;
      if (g > 1e-9) {
        Rgb grain;
        if (n == 2) {
          grain = bidisperse_colour(v[0] / g);
        } else {
          double cr = 0, cg = 0, cb = 0;
          for (int k = 0; k < n; ++k) {
            const double w = std::max(0.0, v[k]) / g;
            const Rgb sc = species_colour(k, n);
            cr += w * sc.r, cg += w * sc.g, cb += w * sc.b;
          }
          grain = {static_cast<std::uint8_t>(std::clamp(std::lround(cr), 0L, 255L)),
                   static_cast<std::uint8_t>(std::clamp(std::lround(cg), 0L, 255L)),
                   static_cast<std::uint8_t>(std::clamp(std::lround(cb), 0L, 255L))};
        }
        c = mix(white, grain, g);
      }
      im.set(px, py, c);
    }

  // Outline and the corner dot.
  auto to_px = [&](double x, double z, double& u, double& v) {
    const double X = ct * x - st * z, Z = st * x + ct * z;
    u = cx + X * s, v = cy - Z * s;
  };
  double dot_u, dot_v;
  if (p.drum.kind == DrumShape::Kind::Circle) {
    const int m = 360;
    for (int k = 0; k < m; ++k) {
      double u0, v0, u1, v1;
      const double a0 = 2 * M_PI * k / m, a1 = 2 * M_PI * (k + 1) / m;
      to_px(R * std::cos(a0), R * std::sin(a0), u0, v0);
      to_px(R * std::cos(a1), R * std::sin(a1), u1, v1);
      im.line(u0, v0, u1, v1, black, 3);
    }
    to_px(R * std::cos(-M_PI / 2), R * std::sin(-M_PI / 2), dot_u, dot_v);
  } else {
    for (int k = 0; k < p.drum.n; ++k) {
      double u0, v0, u1, v1;
      to_px(p.drum.v[k].x, p.drum.v[k].z, u0, v0);
      to_px(p.drum.v[(k + 1) % p.drum.n].x, p.drum.v[(k + 1) % p.drum.n].z, u1, v1);
      im.line(u0, v0, u1, v1, black, 3);
    }
    to_px(p.drum.v[0].x, p.drum.v[0].z, dot_u, dot_v);
  }
  im.disc(dot_u, dot_v, 7, {20, 20, 170});

  // Time, label and the colour key.
  im.fill_rect(0, 0, width - 1, band - 1, white);
  char tl[48];
  std::snprintf(tl, sizeof tl, "t = %.2f s", t);
  im.text(12, 10, tl, black, 3);
  im.text(12, 40, label, black, 2);
  if (n == 2) {
    const int bar = 100, sc = 2;
    const int total = Image::text_width(names[1], sc) + bar + Image::text_width(names[0], sc) + 16;
    int x = width - 12 - total;
    x += im.text(x, 15, names[1], black, sc) + 8;
    for (int k = 0; k < bar; ++k) im.fill_rect(x + k, 12, x + k, 30, bidisperse_colour(k / (bar - 1.0)));
    im.text(x + bar + 8, 15, names[0], black, sc);
    const std::string key = "concentration of " + names[0];
    im.text(width - 12 - Image::text_width(key, sc), 40, key, black, sc);
  } else {
    int y = 4;
    for (int k = 0; k < n && k < 4; ++k, y += 15) {
      const int x = width - 12 - Image::text_width(names[k], 1) - 24;
      im.fill_rect(x, y, x + 16, y + 11, species_colour(k, n));
      im.text(x + 22, y + 2, names[k], black, 1);
    }
  }
  return im;
}

FrameWriter::FrameWriter(const std::string& dir, const Problem& p, const Problem& transport)
    : frames_dir_(dir + "/frames"),
      kappa_(Kokkos::create_mirror_view_and_copy(HostSpace(), transport.cut.volume_fraction)),
      across_(p.grid.range.nx) {
  fs::create_directories(frames_dir_);
}

std::string FrameWriter::write(const Problem& transport, double t, const std::string& label) {
  auto phi = Kokkos::create_mirror_view_and_copy(HostSpace(), transport.fields.phase_fraction);
  char name[32];
  std::snprintf(name, sizeof name, "frame_%05d.png", count_);
  const std::string path = frames_dir_ + "/" + name;
  render_frame(transport, phi, kappa_, t, label, across_).write_png(path);
  ++count_;
  return path;
}

std::string FrameWriter::make_movie(const std::string& dir) const {
  if (count_ < 2) return "movie: fewer than 2 frames, none made";
  if (std::system("command -v ffmpeg > /dev/null 2>&1") != 0)
    return "movie: ffmpeg is not installed (apt-get install ffmpeg), so no " + dir +
           "/movie.mp4; the frames are in " + frames_dir_;
  const std::string out = dir + "/movie.mp4";
  const std::string cmd = "ffmpeg -y -loglevel error -framerate 12 -i '" + frames_dir_ +
                          "/frame_%05d.png' -frames:v " + std::to_string(count_) + " -c:v libx264 -pix_fmt yuv420p '" + out + ".tmp.mp4' && mv '" +
                          out + ".tmp.mp4' '" + out + "'";
  if (std::system(cmd.c_str()) != 0) return "movie: ffmpeg failed (" + cmd + ")";
  return "wrote " + out + " (" + std::to_string(count_) + " frames at 12 per second)";
}

}  // namespace drumseg
