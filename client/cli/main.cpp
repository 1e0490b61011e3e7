// shardmesh: the command-line client. Subcommands register themselves (Command.h).
#include "client/cli/Command.h"
#include "core/io/Cache.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cstdio>

namespace shardmesh::cli {
std::vector<SetupFn>& Registry() {
  static std::vector<SetupFn> r;
  return r;
}

void AddRestOptions(CLI::App* cmd, double* break_stretch, double* max_edge) {
  cmd->add_option("--break-stretch", *break_stretch,
                  "Infer breaks where |x_i-x_j|/|X_i-X_j| - 1 > S (default: the cache's; required for sources "
                  "without breaks, such as dumps; 0 = none)");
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
  app.set_version_flag("--version", "shardmesh 0.1.0");
  for (auto f : shardmesh::cli::Registry()) f(app);
  app.parse_complete_callback([&] { spdlog::set_level(verbose ? spdlog::level::debug : spdlog::level::info); });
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
