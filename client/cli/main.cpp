// shardmesh: the command-line client. Subcommands register themselves (Command.h).
#include "client/cli/Command.h"

#include <spdlog/spdlog.h>

#include <cstdio>

namespace shardmesh::cli {
std::vector<SetupFn>& Registry() {
  static std::vector<SetupFn> r;
  return r;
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
