// A small RGB raster for the pictures a run writes (lab-frame frames, the S(t)
// plot): pixels, anti-aliasing-free lines and discs, text in a built-in 5×7
// bitmap font, PNG output through libpng (written to a temporary name, then
// renamed).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace drumseg {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
};

class Image {
 public:
  Image(int width, int height, Rgb background = {255, 255, 255});
  int width() const { return w_; }
  int height() const { return h_; }

  Rgb get(int x, int y) const;
  void set(int x, int y, Rgb c);  // ignored outside the image
  void fill_rect(int x0, int y0, int x1, int y1, Rgb c);  // inclusive corners
  void line(double x0, double y0, double x1, double y1, Rgb c, int thickness = 1);
  void disc(double cx, double cy, double radius, Rgb c);
  // Text in the 5×7 font (ASCII letters, digits, common signs) scaled by `scale`,
  // top-left corner at (x, y). Returns the width drawn in pixels.
  int text(int x, int y, const std::string& s, Rgb c, int scale = 2);
  static int text_width(const std::string& s, int scale = 2) {
    return static_cast<int>(s.size()) * 6 * scale;
  }

  // A copy resampled to width × height (box filter when shrinking).
  Image scaled(int width, int height) const;
  // Copies `src` with its top-left corner at (x, y), clipped.
  void paste(const Image& src, int x, int y);

  // Writes a PNG (8-bit RGB); throws RunError on failure.
  void write_png(const std::string& path) const;
  // Reads an 8-bit RGB or RGBA PNG (for tests and tools).
  static Image read_png(const std::string& path);

 private:
  int w_, h_;
  std::vector<std::uint8_t> px_;  // row-major RGB
};

// A line plot of one or more series against a shared x axis, axes with 1-2-5
// ticks, a legend; y from 0 unless the data go below it.
struct PlotSeries {
  std::string label;
  Rgb colour;
  std::vector<double> x, y;
};
Image line_plot(const std::vector<PlotSeries>& series, const std::string& title,
                const std::string& x_label, const std::string& y_label, int width = 800,
                int height = 500, bool markers = false);

}  // namespace drumseg
