// Lab-frame pictures of a run (docs/physics.md §4: the drum rotated back by Ωt, gravity
// down): the grains coloured by composition — bidisperse from green (all
// large) to red (all small), tridisperse as a red/blue/green mix of small,
// medium and large — faded to white where there is air; the drum outline, a
// dot on its first corner (it shows the rotation), the time and S.
//
// FrameWriter writes DIR/frames/frame_NNNNN.png every output.frame_interval
// and, at the end, DIR/movie.mp4 with ffmpeg when it is installed.
#pragma once

#include <string>

#include "diagnostics.hpp"
#include "image.hpp"

namespace drumseg {

// The picture of the state `phi` (a host copy, on p's grid) at time t;
// `label` goes under the time (e.g. "S = 0.123"). The picture is 3 pixels a
// cell of a grid `cells_across` wide (0: p's), between 480 and 1024.
Image render_frame(const Problem& p, const HostPhases& phi, const HostField& kappa, double t,
                   const std::string& label, int cells_across = 0);

class FrameWriter {
 public:
  // Frames of the phases of `transport` (the flow problem p itself, or its
  // finer transport grid), sized by p's grid.
  FrameWriter(const std::string& dir, const Problem& p, const Problem& transport);
  // Writes the next frame of transport's phases; returns its path.
  std::string write(const Problem& transport, double t, const std::string& label);
  int count() const { return count_; }
  void set_count(int k) { count_ = k; }  // on restart: frames already written
  // DIR/movie.mp4 from the frames (ffmpeg, 12 frames/s). Returns a line for
  // the terminal saying what it did (or why not).
  std::string make_movie(const std::string& dir) const;

 private:
  std::string frames_dir_;
  HostField kappa_;  // of the transport grid
  int across_ = 0;   // the flow grid's cells across
  int count_ = 0;
};

}  // namespace drumseg
