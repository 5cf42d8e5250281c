// `drumseg batch`: the cases of a sweep file, each a `drumseg run` child process
// (isolation: a failing or crashing case never takes the others down) in its
// own folder DIR/<case>; several at once on one machine (--jobs), handed out
// to MPI ranks on a cluster (mpirun), or one by index for scheduler arrays
// (--list / --case K). Finished cases are skipped, interrupted ones restarted
// from their checkpoint; at the end DIR/summary.csv, S plots and a contact
// sheet of every case's last frame.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <ctime>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#ifdef DRUMSEG_HAVE_MPI
#define OMPI_SKIP_MPICXX 1  // the C API only
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

#include "commands.hpp"
#include "config.hpp"
#include "error.hpp"
#include "files.hpp"
#include "image.hpp"
#include "output.hpp"
#include "runtime.hpp"
#include "sweep.hpp"

extern char** environ;

namespace drumseg {

namespace fs = std::filesystem;

namespace {

volatile std::sig_atomic_t g_batch_signal = 0;
extern "C" void on_batch_signal(int sig) { g_batch_signal = sig; }

std::string last_line(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  return last;
}

std::string self_exe() {
  std::error_code ec;
  const auto p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw RunError("cannot find the drumseg executable (/proc/self/exe)");
  return p.string();
}

// CPUs this process may use (affinity mask, so cgroup/Slurm limits count).
int available_cpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) return std::max(1, CPU_COUNT(&set));
  return std::max(1u, std::thread::hardware_concurrency());
}

int hardware_threads() {
  if (const char* e = std::getenv("OMP_NUM_THREADS")) {
    const int n = std::atoi(e);
    if (n > 0) return n;
  }
  return available_cpus();
}

enum class Status { Finished, Failed, Interrupted, Missing };

// From DIR/summary.json: finished, failed, or (running / interrupted / none)
// continued from its checkpoint when there is one, else not run.
Status case_status(const std::string& dir) {
  const std::string st = json_field(read_text(dir + "/summary.json"), "status");
  if (st == "finished") return Status::Finished;
  if (st == "failed") return Status::Failed;
  return fs::exists(dir + "/checkpoint.h5") ? Status::Interrupted : Status::Missing;
}

struct Launch {
  pid_t pid = -1;
  size_t index = 0;
  bool restarted = false;
  bool stopped = false;  // the batch sent it SIGTERM (once)
  std::chrono::steady_clock::time_point start;
};

class Batch {
 public:
  Batch(const BatchOptions& opt, const Sweep& sweep, const std::vector<Config>& configs)
      : opt_(opt), sweep_(sweep), configs_(configs), exe_(self_exe()) {
    out_ = opt.out_dir.empty() ? "runs/" + fs::path(opt.sweep_path).stem().string() : opt.out_dir;
  }
  const std::string& out() const { return out_; }

  // Starts case k as a child process; threads = OMP_NUM_THREADS of the child.
  Launch start(size_t k, int threads) {
    const SweepCase& c = sweep_.cases[k];
    const std::string dir = out_ + "/" + c.name;
    Launch l;
    l.index = k;
    const Status st = case_status(dir);
    std::vector<std::string> args{exe_, "run"};
    if (st == Status::Interrupted || extends(k)) {
      args.insert(args.end(), {"--restart", dir});
      // The sweep's values of the keys a restart may change (a longer
      // run.end_time continues a finished case).
      if (k < restart_sets_.size())
        for (const auto& o : restart_sets_[k]) args.insert(args.end(), {"--set", o});
      l.restarted = true;
    } else {
      if (st == Status::Failed) {  // rerun from scratch
        std::error_code ec;
        fs::remove_all(dir, ec);
      }
      args.insert(args.end(), {sweep_.base, "--out", dir});
      for (const auto& o : c.overrides) args.insert(args.end(), {"--set", o});
    }
    fs::create_directories(dir);
    std::vector<std::string> env;
    for (char** e = environ; *e; ++e) {
      if (std::strncmp(*e, "OMP_NUM_THREADS=", 16) == 0) continue;
      // Several cases side by side must not pin their threads to the same cores.
      if (unbind_ && (std::strncmp(*e, "OMP_PROC_BIND=", 14) == 0 || std::strncmp(*e, "OMP_PLACES=", 11) == 0))
        continue;
      env.emplace_back(*e);
    }
    env.push_back("OMP_NUM_THREADS=" + std::to_string(threads));
    std::vector<char*> argv, envp;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    for (auto& e : env) envp.push_back(e.data());
    envp.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    const std::string log = dir + "/run.log";
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | (l.restarted ? O_APPEND : O_TRUNC), 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    // Its own process group: a Ctrl-C reaches the batch alone, which stops
    // every case once, with SIGTERM (they checkpoint).
    posix_spawnattr_t at;
    posix_spawnattr_init(&at);
    posix_spawnattr_setflags(&at, POSIX_SPAWN_SETPGROUP);
    posix_spawnattr_setpgroup(&at, 0);
    const int e = posix_spawn(&l.pid, exe_.c_str(), &fa, &at, argv.data(), envp.data());
    posix_spawnattr_destroy(&at);
    posix_spawn_file_actions_destroy(&fa);
    if (e != 0) throw RunError("cannot start " + exe_ + ": " + std::strerror(e));
    l.start = std::chrono::steady_clock::now();
    std::printf("[%s%s] %s %s (%d thread%s)\n", now().c_str(), tag_.c_str(), l.restarted ? "continue" : "start",
                c.name.c_str(), threads, threads == 1 ? "" : "s");
    std::fflush(stdout);
    return l;
  }

  // Reports a case whose child ended with wait status `ws`.
  void finished(const Launch& l, int ws) {
    const SweepCase& c = sweep_.cases[l.index];
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - l.start).count();
    const std::string dir = out_ + "/" + c.name;
    Status st = case_status(dir);
    // Stopped by a signal (ours, or SIGKILL from outside: the node, the OOM
    // killer) with a checkpoint: interrupted, continued by a rerun. Any other
    // abnormal end is a failure, recorded with its reason.
    const bool by_signal = (WIFEXITED(ws) && (WEXITSTATUS(ws) == 130 || WEXITSTATUS(ws) == 143)) ||
                           (WIFSIGNALED(ws) && (WTERMSIG(ws) == SIGTERM || WTERMSIG(ws) == SIGINT ||
                                                WTERMSIG(ws) == SIGKILL));
    const bool clean = WIFEXITED(ws) && WEXITSTATUS(ws) == 0;
    std::string what;
    if (st == Status::Finished && clean) {
      what = "finished";
    } else if (by_signal && fs::exists(dir + "/checkpoint.h5")) {
      what = "interrupted (checkpoint kept; rerun the batch to continue)";
    } else if (const std::string line = last_line(dir + "/run.log");
               WIFEXITED(ws) && WEXITSTATUS(ws) == 2 &&
               line.find(kFolderBusy) != std::string::npos) {
      // Another process (a `drumseg run` started by hand) holds the case's
      // run lock: the folder is that run's, and this is no failure of the case.
      const auto at = line.find("a drumseg run");
      what = "not run: " + (at == std::string::npos ? line : line.substr(at));
    } else {
      const std::string reason = failure_reason(dir, ws);
      what = "FAILED: " + reason;
      if (st != Status::Failed) {  // the run left no failed summary (crash, error before its loop)
        try {
          write_file_atomic(dir + "/summary.json", "{\n  \"status\": \"failed\",\n  \"reason\": \"" +
                                                       json_escape(reason) + "\",\n  \"config\": \"" +
                                                       json_escape(c.name) + "\"\n}\n");
        } catch (const std::exception& e) {  // the other cases go on
          std::fprintf(stderr, "batch: could not record the failure of %s: %s\n", c.name.c_str(), e.what());
        }
      }
    }
    std::printf("[%s%s] %s %s in %.1f s\n", now().c_str(), tag_.c_str(), c.name.c_str(), what.c_str(), wall);
    std::fflush(stdout);
  }

  static std::string failure_reason(const std::string& dir, int ws) {
    const std::string s = read_text(dir + "/summary.json");
    std::string r = json_field(s, "status") == "failed" ? json_field(s, "reason") : "";
    if (!r.empty()) return r;
    std::string st = WIFEXITED(ws)     ? "exit status " + std::to_string(WEXITSTATUS(ws))
                     : WIFSIGNALED(ws) ? "killed by signal " + std::to_string(WTERMSIG(ws))
                                       : "ended abnormally";
    return st + ": " + last_line(dir + "/run.log");
  }

  // The cases in the output folder from an earlier batch (finished or
  // interrupted) whose configuration is not the sweep's now: "case: key a ->
  // b, ..." for each. Keys a restart may change do not count, except an end
  // before where the case got; the sweep's values of those keys are kept for
  // the restart. Reads only.
  std::vector<std::pair<size_t, std::string>> changed_cases() {
    std::vector<std::pair<size_t, std::string>> changed;
    const std::string base = read_text(sweep_.base);
    restart_sets_.assign(sweep_.cases.size(), {});
    extend_.assign(sweep_.cases.size(), false);
    for (size_t k = 0; k < sweep_.cases.size(); ++k) {
      if (opt_.only_case >= 0 && static_cast<long>(k) != opt_.only_case) continue;
      const std::string dir = out_ + "/" + sweep_.cases[k].name;
      const Status st = case_status(dir);
      if (st != Status::Finished && st != Status::Interrupted) continue;
      const std::string text = read_text(dir + "/config.toml");
      std::string what;
      try {
        if (text.empty()) throw RunError("no config.toml");
        const Config before = run_config_from_text(text, dir + "/config.toml");
        const Config& now = configs_[k];
        for (const auto& d : config_differences(before, now)) {
          if (changeable_on_restart(d.key)) continue;
          what += (what.empty() ? "" : ", ") + d.key + " " + d.from + " -> " + d.to;
        }
        const std::string t = json_field(read_text(dir + "/summary.json"), "t_s");
        const double reached = t.empty() ? 0 : std::atof(t.c_str());
        if (now.run.end_time < reached * (1 - 1e-12))
          what += (what.empty() ? "" : ", ") + std::string("run.end_time ") +
                  config_value(before, "run.end_time") + " -> " + config_value(now, "run.end_time") +
                  " (before its t = " + t + " s)";
        if (what.empty()) {
          // The sweep's end, and its value of each other restartable key
          // that the run or the sweep names (a key the run's version did not
          // know keeps the value it ran with, unless the sweep sets it).
          for (const auto& key : keys_changeable_on_restart()) {
            bool named = key == "run.end_time" || text_sets_key(text, key) || text_sets_key(base, key);
            for (const auto& o : sweep_.cases[k].overrides) named = named || o.rfind(key + "=", 0) == 0;
            if (named) restart_sets_[k].push_back(key + "=" + config_value(now, key));
          }
          extend_[k] = st == Status::Finished && fs::exists(dir + "/checkpoint.h5") &&
                       now.run.end_time > reached * (1 + 1e-12);
        }
      } catch (const std::exception& e) {
        what = std::string("its config.toml cannot be compared: ") + e.what();
      }
      if (!what.empty()) changed.emplace_back(k, sweep_.cases[k].name + ": " + what);
    }
    return changed;
  }

  // The cases not yet finished (skipping the others, saying so).
  std::vector<size_t> pending() const {
    std::vector<size_t> p;
    for (size_t k = 0; k < sweep_.cases.size(); ++k) {
      if (opt_.only_case >= 0 && static_cast<long>(k) != opt_.only_case) continue;
      if (case_status(out_ + "/" + sweep_.cases[k].name) == Status::Finished && !extends(k)) {
        std::printf("%s: finished before, skipped\n", sweep_.cases[k].name.c_str());
        continue;
      }
      p.push_back(k);
    }
    return p;
  }

  // Runs the pending cases `jobs` at a time with `threads` each; returns when
  // all are done or after a signal (then the running ones are stopped with
  // SIGTERM: they checkpoint).
  void run_local(std::vector<size_t> todo, int jobs, int threads) {
    std::map<pid_t, Launch> running;
    std::reverse(todo.begin(), todo.end());
    while (!todo.empty() || !running.empty()) {
      while (g_batch_signal == 0 && !todo.empty() && static_cast<int>(running.size()) < jobs) {
        Launch l = start(todo.back(), threads);
        todo.pop_back();
        running[l.pid] = l;
      }
      if (g_batch_signal != 0) {
        for (auto& [pid, l] : running)
          if (!l.stopped) kill(pid, SIGTERM), l.stopped = true;
        todo.clear();
      }
      // Poll (a signal between the check above and a blocking wait would go unseen).
      int ws = 0;
      const pid_t pid = waitpid(-1, &ws, WNOHANG);
      if (pid == 0 || (pid < 0 && errno == EINTR)) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
        continue;
      }
      if (pid < 0) break;
      auto it = running.find(pid);
      if (it == running.end()) continue;
      finished(it->second, ws);
      running.erase(it);
    }
  }

#ifdef DRUMSEG_HAVE_MPI
  // Rank 0 hands out case indices on request (tag 1) and runs cases itself
  // between requests; the other ranks ask, run, ask again until told -1.
  void run_mpi(int rank, int size, int threads) {
    constexpr int kRequest = 1, kReply = 2;
    tag_ = " rank " + std::to_string(rank);
    if (rank == 0) {
      std::vector<size_t> todo = pending();
      std::reverse(todo.begin(), todo.end());
      int done_workers = 0;
      bool own = false;
      Launch mine;
      while (done_workers < size - 1 || own || (!todo.empty() && g_batch_signal == 0)) {
        if (!own && !todo.empty() && g_batch_signal == 0) {
          mine = start(todo.back(), threads);
          todo.pop_back();
          own = true;
        }
        int flag = 0;
        MPI_Status st;
        MPI_Iprobe(MPI_ANY_SOURCE, kRequest, MPI_COMM_WORLD, &flag, &st);
        if (flag) {
          int quit = 0;  // 1: the worker stops (signal) and wants no answer
          MPI_Recv(&quit, 1, MPI_INT, st.MPI_SOURCE, kRequest, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
          if (quit) {
            ++done_workers;
            continue;
          }
          long next = -1;
          if (!todo.empty() && g_batch_signal == 0) next = static_cast<long>(todo.back()), todo.pop_back();
          MPI_Send(&next, 1, MPI_LONG, st.MPI_SOURCE, kReply, MPI_COMM_WORLD);
          if (next < 0) ++done_workers;
          continue;
        }
        if (own) {
          if (g_batch_signal != 0 && !mine.stopped) kill(mine.pid, SIGTERM), mine.stopped = true;
          int ws = 0;
          const pid_t pid = waitpid(mine.pid, &ws, WNOHANG);
          if (pid == mine.pid) finished(mine, ws), own = false;
          else if (pid < 0 && errno != EINTR) own = false;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    } else {
      while (true) {
        int quit = g_batch_signal != 0 ? 1 : 0;
        MPI_Send(&quit, 1, MPI_INT, 0, kRequest, MPI_COMM_WORLD);
        if (quit) break;
        long next = -1;
        MPI_Recv(&next, 1, MPI_LONG, 0, kReply, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        if (next < 0) break;
        Launch l = start(static_cast<size_t>(next), threads);
        int ws = 0;
        while (true) {
          if (g_batch_signal != 0 && !l.stopped) kill(l.pid, SIGTERM), l.stopped = true;
          const pid_t pid = waitpid(l.pid, &ws, WNOHANG);
          if (pid == l.pid || (pid < 0 && errno != EINTR)) break;
          std::this_thread::sleep_for(std::chrono::milliseconds(50));
        }
        finished(l, ws);
      }
    }
  }
#endif

  // DIR/summary.csv, S against each swept key, the contact sheet. Returns
  // the number of cases not finished.
  int results() const {
    std::ostringstream csv;
    csv << "case";
    for (const auto& k : sweep_.keys) csv << "," << k;
    // Per-species S columns: the names of the first polydisperse case.
    std::vector<std::string> species;
    for (const auto& cfg : configs_) {
      if (cfg.species() >= 3) {
        species = cfg.mixture.names;
        break;
      }
    }
    csv << ",status,reason,S";
    for (const auto& n : species) csv << ",S_" << n;
    csv << ",core_area_m2,max_speed_mps,surface_angle_deg,t_s,steps,wall_s,cell_updates_per_s\n";
    int not_done = 0;
    struct Point {
      std::map<std::string, std::string> values;
      double S;
    };
    std::vector<Point> points;
    std::vector<std::pair<std::string, std::string>> frames;  // case, last frame
    for (const auto& c : sweep_.cases) {
      const std::string dir = out_ + "/" + c.name;
      const std::string s = read_text(dir + "/summary.json");
      const Status st = case_status(dir);
      std::string status = st == Status::Finished      ? "finished"
                           : st == Status::Failed      ? "failed"
                           : st == Status::Interrupted ? "interrupted"
                                                       : "not run";
      if (st != Status::Finished) ++not_done;
      std::string reason = st == Status::Failed ? json_field(s, "reason") : "";
      for (char& ch : reason)
        if (ch == '"' || ch == '\n') ch = '\'';
      csv << c.name;
      std::map<std::string, std::string> vals(c.values.begin(), c.values.end());
      for (const auto& k : sweep_.keys) csv << "," << (vals.count(k) ? vals[k] : "");
      const std::string S = json_field(s, "S");
      csv << "," << status << ",\"" << reason << "\"," << S;
      {
        const std::string per_species = json_object(s, "S_species");
        for (const auto& n : species) csv << "," << json_field(per_species, n);
      }
      for (const auto& f : {"core_area_m2", "max_speed_mps", "surface_angle_deg", "t_s", "steps", "wall_s",
                            "cell_updates_per_s"})
        csv << "," << json_field(s, f);
      csv << "\n";
      if (st == Status::Finished && !S.empty() && S != "null")
        points.push_back({vals, std::strtod(S.c_str(), nullptr)});
      std::string last;
      std::error_code fe;
      if (fs::is_directory(dir + "/frames", fe))
        for (const auto& e : fs::directory_iterator(dir + "/frames"))
          if (e.path().extension() == ".png" && e.path().string() > last) last = e.path().string();
      if (!last.empty()) frames.emplace_back(c.name + (st == Status::Finished ? "" : " (" + status + ")"), last);
    }
    write_file_atomic(out_ + "/summary.csv", csv.str());
    std::printf("wrote %s/summary.csv\n", out_.c_str());

    // S(end) against every swept key (categories by index for non-numbers).
    for (const auto& key : sweep_.keys) {
      std::vector<std::pair<std::string, double>> xy;
      for (const auto& p : points)
        if (p.values.count(key)) xy.emplace_back(p.values.at(key), p.S);
      if (xy.size() < 2) continue;
      bool numeric = true;
      for (const auto& [x, y] : xy) {
        char* end = nullptr;
        std::strtod(x.c_str(), &end);
        if (end == x.c_str() || *end) numeric = false;
      }
      std::vector<std::string> cats;
      for (const auto& [x, y] : xy)
        if (std::find(cats.begin(), cats.end(), x) == cats.end()) cats.push_back(x);
      auto xval = [&](const std::string& x) {
        return numeric ? std::strtod(x.c_str(), nullptr)
                       : static_cast<double>(std::find(cats.begin(), cats.end(), x) - cats.begin());
      };
      std::sort(xy.begin(), xy.end(), [&](auto& a, auto& b) { return xval(a.first) < xval(b.first); });
      PlotSeries ser{"", {215, 25, 28}, {}, {}};
      for (const auto& [x, y] : xy) ser.x.push_back(xval(x)), ser.y.push_back(y);
      std::string xl = key;
      if (!numeric) {
        xl += " (";
        for (size_t k = 0; k < cats.size(); ++k) xl += (k ? ", " : "") + std::to_string(k) + " " + cats[k];
        xl += ")";
      }
      const std::string file = out_ + "/S_vs_" + key + ".png";
      line_plot({ser}, "S at the end of each case", xl, "S", 800, 500, true).write_png(file);
      std::printf("wrote %s\n", file.c_str());
    }

    // Contact sheet: the last frame of every case, side by side.
    constexpr size_t kSheetMax = 100;
    if (frames.size() > kSheetMax) {
      std::printf("contact sheet: the first %zu of %zu cases\n", kSheetMax, frames.size());
      frames.resize(kSheetMax);
    }
    if (!frames.empty()) {
      const int cols = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(frames.size()))));
      const int rows = static_cast<int>((frames.size() + cols - 1) / cols);
      const int tile = 320, label = 24;
      Image sheet(cols * tile, rows * (tile * 544 / 480 + label));
      for (size_t k = 0; k < frames.size(); ++k) {
        const Image f = Image::read_png(frames[k].second);
        const Image small = f.scaled(tile, tile * f.height() / f.width());
        const int x0 = static_cast<int>(k % cols) * tile;
        const int y0 = static_cast<int>(k / cols) * (tile * 544 / 480 + label);
        sheet.paste(small, x0, y0);
        const int sc = Image::text_width(frames[k].first, 2) <= tile - 12 ? 2 : 1;
        sheet.text(x0 + 6, y0 + small.height() + 4, frames[k].first, {0, 0, 0}, sc);
      }
      sheet.write_png(out_ + "/contact_sheet.png");
      std::printf("wrote %s/contact_sheet.png (%zu cases)\n", out_.c_str(), frames.size());
    }
    return not_done;
  }

  static std::string now() {
    const std::time_t t = std::time(nullptr);
    char b[32];
    std::strftime(b, sizeof b, "%H:%M:%S", std::localtime(&t));
    return b;
  }

 private:
  // A finished case the sweep now runs longer: continued from its checkpoint.
  bool extends(size_t k) const { return k < extend_.size() && extend_[k]; }

  std::vector<std::vector<std::string>> restart_sets_;  // per case: "key=value" for a restart
  std::vector<bool> extend_;
  const BatchOptions& opt_;
  const Sweep& sweep_;
  const std::vector<Config>& configs_;  // of every case, validated
  std::string exe_, out_;
  std::string tag_;  // " rank R" under MPI
 public:
  bool unbind_ = false;  // several cases at once on this machine: drop OMP_PROC_BIND / OMP_PLACES
};

// Every case's configuration must be valid before anything runs; returns
// them, in case order.
std::vector<Config> validate(const Sweep& sweep) {
  std::string errors;
  int bad = 0;
  std::vector<Config> configs;
  for (const auto& c : sweep.cases) {
    try {
      configs.push_back(parse_config_file(sweep.base, c.overrides));
    } catch (const InputError& e) {
      errors += "  case " + c.name + ": " + e.what() + "\n";
      ++bad;
    }
  }
  if (bad)
    throw InputError(sweep.path, "",
                     std::to_string(bad) + " of " + std::to_string(sweep.cases.size()) +
                         " cases are invalid, nothing was run:\n" + errors);
  return configs;
}

// Default jobs: one per core, one thread each (the most cases per hour on
// small grids); fewer, with more threads, for big grids, which scale better.
int default_jobs(const std::vector<Config>& configs, int cores, size_t cases) {
  int cells = 0;
  for (const auto& cfg : configs) cells = std::max(cells, cfg.numerics.cells_across);
  const int per_job = cells > 1024 ? 8 : (cells > 512 ? 4 : 1);
  return std::max(1, std::min<int>(static_cast<int>(cases), cores / per_job));
}

}  // namespace

int batch_command(const BatchOptions& opt) {
  const Sweep sweep = read_sweep(opt.sweep_path);
  const std::vector<Config> configs = validate(sweep);
  if (opt.only_case >= static_cast<long>(sweep.cases.size()))
    throw InputError("--case", std::to_string(opt.only_case),
                     "there are " + std::to_string(sweep.cases.size()) + " cases (0 to " +
                         std::to_string(sweep.cases.size() - 1) + ")");
  Batch batch(opt, sweep, configs);
  if (opt.list) {
    for (size_t k = 0; k < sweep.cases.size(); ++k) {
      std::printf("%zu %s/%s", k, batch.out().c_str(), sweep.cases[k].name.c_str());
      for (const auto& [key, v] : sweep.cases[k].values) std::printf(" %s=%s", key.c_str(), v.c_str());
      std::printf("\n");
    }
    return 0;
  }
  // Cases run before with another configuration (a changed sweep or base
  // file) would mix results of two configurations in one summary.
  auto changed = batch.changed_cases();
  if (!changed.empty() && !opt.rerun_changed) {
    std::string list;
    for (const auto& c : changed) list += "  case " + c.second + "\n";
    throw InputError(sweep.path, "",
                     std::to_string(changed.size()) + " of " + std::to_string(sweep.cases.size()) +
                         " cases in " + batch.out() +
                         " were run with a configuration other than the sweep's now:\n" + list +
                         "nothing was run: add --rerun-changed to delete those cases and run them "
                         "afresh, or give another --out");
  }
  fs::create_directories(batch.out());
  g_batch_signal = 0;
  // No SA_RESTART: a signal interrupts waitpid, so the batch stops its cases.
  struct sigaction sa {};
  sa.sa_handler = on_batch_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  const auto t0 = std::chrono::steady_clock::now();
  int rank = 0, size = 1;
#ifdef DRUMSEG_HAVE_MPI
  const bool mpi = std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMI_SIZE") ||
                   std::getenv("PMIX_RANK");
  if (mpi) {
    MPI_Init(nullptr, nullptr);
    MPI_Comm_rank(MPI_COMM_WORLD, &rank);
    MPI_Comm_size(MPI_COMM_WORLD, &size);
  }
#endif
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"}) {
    const char* e = std::getenv(v);
    if (size == 1 && e && std::atoi(e) > 1)
      throw RunError(std::string("launched as ") + e + " tasks (" + v + ") but this drumseg " +
#ifdef DRUMSEG_HAVE_MPI
                     "did not join them through MPI"
#else
                     "was built without MPI"
#endif
                     "; every task would run every case. Run it once, or rebuild with MPI");
  }
  // One local batch per output folder (under MPI every case run still locks
  // its own folder).
  if (size == 1)
    lock_folder(batch.out(), ".drumseg-batch.lock", "--out", "a drumseg batch",
                "wait for it to end, or stop it (Ctrl-C, or kill -TERM PID: its cases checkpoint)");
  if (!changed.empty()) {  // --rerun-changed: rank 0 deletes them, then every rank looks again
    if (rank == 0)
      for (const auto& [k, what] : changed) {
        std::error_code ec;
        fs::remove_all(batch.out() + "/" + sweep.cases[k].name, ec);
        std::printf("%s: run with another configuration (%s), deleted: runs afresh\n",
                    sweep.cases[k].name.c_str(), what.substr(what.find(": ") + 2).c_str());
      }
#ifdef DRUMSEG_HAVE_MPI
    if (size > 1) MPI_Barrier(MPI_COMM_WORLD);
#endif
    changed = batch.changed_cases();
  }
  int failed = 0;
  if (size > 1) {
#ifdef DRUMSEG_HAVE_MPI
    // One case per rank at a time; threads per rank from OMP_NUM_THREADS or
    // the cores shared among the ranks on this node. On GPU builds each rank
    // takes the GPU of its node-local rank unless CUDA_VISIBLE_DEVICES is set.
    const char* local = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE");
    const int on_node = local ? std::max(1, std::atoi(local)) : 1;
    const int threads = std::getenv("OMP_NUM_THREADS") ? hardware_threads()
                                                       : std::max(1, hardware_threads() / on_node);
    const char* local_rank = std::getenv("OMPI_COMM_WORLD_LOCAL_RANK");
    if (backend() == "Cuda" && local_rank && !std::getenv("CUDA_VISIBLE_DEVICES"))
      setenv("CUDA_VISIBLE_DEVICES", local_rank, 1);
    if (rank == 0)
      std::printf("batch: %zu cases over %d MPI ranks, %d thread%s each, into %s\n",
                  sweep.cases.size(), size, threads, threads == 1 ? "" : "s", batch.out().c_str());
    batch.run_mpi(rank, size, threads);
    MPI_Barrier(MPI_COMM_WORLD);
#endif
  } else {
    const std::vector<size_t> todo = batch.pending();
    const int cores = hardware_threads();
    const int jobs = opt.jobs > 0 ? opt.jobs : default_jobs(configs, cores, std::max<size_t>(1, todo.size()));
    const int threads = std::max(1, cores / jobs);
    batch.unbind_ = jobs > 1;
    std::printf("batch: %zu cases (%zu to run), %d at a time with %d thread%s each, into %s\n",
                sweep.cases.size(), todo.size(), jobs, threads, threads == 1 ? "" : "s",
                batch.out().c_str());
    batch.run_local(todo, jobs, threads);
  }
  if (rank == 0) {
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (opt.only_case >= 0) {
      const std::string name = sweep.cases[opt.only_case].name;
      failed = case_status(batch.out() + "/" + name) == Status::Finished ? 0 : 1;
      std::printf("case %ld (%s): %s in %.1f s\n", opt.only_case, name.c_str(),
                  failed ? "not finished" : "finished", wall);
    } else {
      failed = batch.results();
      std::printf("batch: %zu cases, %d not finished, %.1f s wall\n", sweep.cases.size(), failed, wall);
      if (failed) {
        std::printf("not finished:");
        for (const auto& c : sweep.cases)
          if (case_status(batch.out() + "/" + c.name) != Status::Finished) std::printf(" %s", c.name.c_str());
        std::printf("\n");
      }
    }
  }
#ifdef DRUMSEG_HAVE_MPI
  if (size > 1) {
    MPI_Bcast(&failed, 1, MPI_INT, 0, MPI_COMM_WORLD);
  }
  if (std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMI_SIZE") || std::getenv("PMIX_RANK"))
    MPI_Finalize();
#endif
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  if (g_batch_signal) return 128 + g_batch_signal;
  return failed ? 1 : 0;
}

}  // namespace drumseg
