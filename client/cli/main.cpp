// shardmesh: the command-line client. Subcommands register themselves (Command.h).
#include "client/cli/Command.h"
#include "core/extract/BreakInference.h"
#include "core/io/Cache.h"

#include <fmt/format.h>
#include <omp.h>
#include <spdlog/spdlog.h>
#include <tbb/global_control.h>

#include <cstdio>
#include <cstdlib>
#include <memory>

namespace shardmesh::cli {
std::vector<SetupFn>& Registry() {
  static std::vector<SetupFn> r;
  return r;
}

void AddRestOptions(CLI::App* cmd, double* break_stretch, double* max_edge) {
  // -1 (the default) means "not given"; a value the user types is checked here, so that
  // `--break-stretch -1` is an error naming the option rather than "missing".
  cmd->add_option("--break-stretch", *break_stretch,
                  "Infer breaks: a bond breaks when its strain | |x_i-x_j|/|X_i-X_j| - 1 | or its residual "
                  "against either end's rigid fit |(x_j-x_i) - R_i (X_j-X_i)| / |X_j-X_i| exceeds S (tension, "
                  "compression and sliding; S dimensionless, relative to the bond's rest length, in [0, 10]; "
                  "default: the cache's; required for sources without breaks, such as dumps; 0 = none)")
      ->check(CLI::Validator(
          [](std::string& v) {
            char* end = nullptr;
            const double s = std::strtod(v.c_str(), &end);
            if (end == v.c_str()) return std::string();  // not a number: CLI11's own message
            const shardmesh::Status st = shardmesh::CheckBreakThreshold(s, "--break-stretch");
            if (st.ok()) return std::string();
            const std::string m(st.message());  // CLI11 puts the option's name in front
            return m.substr(m.find(": ") + 2);
          },
          "S"));
  cmd->add_option("--max-edge", *max_edge,
                  fmt::format("Delaunay carving bound (length unit) when the input has no tets (default: the "
                              "cache's, else {} x the median nearest-neighbour spacing)",
                              kDefaultMaxEdgeFactor));
}
}  // namespace shardmesh::cli

int main(int argc, char** argv) {
  CLI::App app{"shardmesh: render-ready fracture surfaces from particle simulations"};
  app.require_subcommand(1);
  bool verbose = false;
  app.add_flag("-v,--verbose", verbose, "Debug logging");
  int threads = 0;
  app.add_option("--threads", threads,
                 "Threads for the parallel work of this process (OpenMP and TBB: mesh building, extraction); "
                 "0 = all hardware threads. Results are the same for any count")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  std::unique_ptr<tbb::global_control> tbb_threads;
  app.set_version_flag("--version", "shardmesh 0.1.0");
  for (auto f : shardmesh::cli::Registry()) f(app);
  app.parse_complete_callback([&] {
    spdlog::set_level(verbose ? spdlog::level::debug : spdlog::level::info);
    if (threads > 0) {
      omp_set_num_threads(threads);
      tbb_threads = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, size_t(threads));
    }
  });
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const shardmesh::cli::CliError& e) {
    std::fprintf(stderr, "shardmesh: error: %s\n", e.what());
    return e.code;
  }
  return 0;
}
