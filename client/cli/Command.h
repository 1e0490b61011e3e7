// shardmesh CLI: every subcommand lives in its own file in client/cli/ and registers itself:
//
//   static void Setup(CLI::App& app);   // adds app.add_subcommand(...) with a callback
//   SHARDMESH_CLI_COMMAND(Setup);
//
// A callback reports failure by throwing CliError(message, exit_code); main prints it.
#pragma once

#include <CLI/CLI.hpp>
#include <absl/status/statusor.h>

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace shardmesh::cli {

struct CliError : std::runtime_error {
  int code;
  explicit CliError(const std::string& m, int c = 1) : std::runtime_error(m), code(c) {}
};

/// The value of a StatusOr, or a CliError with its message.
template <class T>
T OrDie(absl::StatusOr<T> v) {
  if (!v.ok()) throw CliError(std::string(v.status().message()));
  return std::move(v).value();
}
inline void OrDie(const absl::Status& s) {
  if (!s.ok()) throw CliError(std::string(s.message()));
}

/// --break-stretch and --max-edge, for the commands that read a recorded run (replay,
/// record, eval): -1 and 0 keep the values the input stores (core/io/FrameSource.h ResolveRest).
void AddRestOptions(CLI::App* cmd, double* break_stretch, double* max_edge);

using SetupFn = void (*)(CLI::App&);
std::vector<SetupFn>& Registry();

struct Registrar {
  explicit Registrar(SetupFn f) { Registry().push_back(f); }
};

}  // namespace shardmesh::cli

#define SHARDMESH_CLI_CONCAT2(a, b) a##b
#define SHARDMESH_CLI_CONCAT(a, b) SHARDMESH_CLI_CONCAT2(a, b)
#define SHARDMESH_CLI_COMMAND(fn) \
  static ::shardmesh::cli::Registrar SHARDMESH_CLI_CONCAT(_sm_cli_reg_, __LINE__)(fn)
