// Replaying a frame source through an in-process service, as `shardmesh replay` does, for the
// LAMMPS replay tests.
#pragma once

#include "ServiceTestUtil.h"
#include "core/io/FrameSource.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <sys/wait.h>
#include <vector>

namespace shardmesh::testing {

/// Streams every frame of `src` through an in-process server the way `shardmesh replay`
/// does (positions only when the source lists no breaks) and returns the surfaces, with the
/// transform `method` (and the rest points with `send_rest`).
inline std::vector<Surface> ReplayThroughService(const FrameSource& src, double break_stretch,
                                                 v1::TransformMethod method = v1::TRANSFORM_PER_PARTICLE,
                                                 bool send_rest = false) {
  auto srv = InProcessServer();
  client::Client c(srv->InProcessChannel());
  client::SessionSpec spec;
  spec.X = src.rest().X;
  spec.tets = src.rest().tets;
  spec.bonds = src.rest().bonds;
  spec.max_edge = src.rest().max_edge;
  spec.options.set_break_stretch(break_stretch);
  spec.options.set_method(method);
  spec.options.set_send_rest(send_rest);
  auto s = c.CreateSession(spec);
  EXPECT_TRUE(s.ok()) << s.status();
  if (!s.ok()) return {};
  EXPECT_TRUE((*s)->OpenStream().ok());
  std::vector<Surface> out;
  std::vector<float> x;
  std::vector<int32_t> broken;
  for (int64_t f = 0; f < src.num_frames(); ++f) {
    EXPECT_TRUE(src.ReadFrame(f, &x, &broken).ok());
    EXPECT_TRUE((*s)->SendFrame(f, x.data(), x.size(), broken).ok());
    Surface got;
    Status st = (*s)->ReceiveSurface(&got);
    EXPECT_TRUE(st.ok()) << st;
    out.push_back(std::move(got));
  }
  EXPECT_TRUE((*s)->CloseStream().ok());
  return out;
}

#ifdef SHARDMESH_CLI_BIN
/// Runs the shardmesh CLI; returns its exit status and puts stdout + stderr in `output`. The
/// command is SHARDMESH_CLI_BIN from the environment where set (a launcher and the program,
/// where the build tree is elsewhere), else the build's own binary.
inline int RunCli(const std::string& args, std::string* output) {
  const char* env = std::getenv("SHARDMESH_CLI_BIN");
  const std::string cmd = std::string(env && *env ? env : SHARDMESH_CLI_BIN) + " " + args + " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return -1;
  char buf[4096];
  output->clear();
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) output->append(buf, n);
  const int st = pclose(p);
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}
#endif

}  // namespace shardmesh::testing
