// shardmesh fuzz seeds that are binary: small valid and near-valid HDF5 caches and rest-mesh
// files, and CreateSession / Stream message sequences, written by the library's own writers
// (so they follow the formats as the code writes them, and the repository holds no binaries).
//
//   make_seeds OUT    writes OUT/cache/, OUT/rest_mesh/, OUT/create_assembly/, OUT/frame_assembly/
//
// tests/fuzz/run calls it before each run; the text seeds are in tests/fuzz/corpus/.
#include "core/io/Cache.h"
#include "core/io/H5.h"
#include "core/io/RestMeshFile.h"
#include "tests/fuzz/Cube.h"
#include "wire/Wire.h"

#include <google/protobuf/util/delimited_message_util.h>
#include <hdf5.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace shardmesh;
namespace fs = std::filesystem;

namespace {

std::string out_dir;

void Check(const Status& s, const char* what) {
  if (!s.ok()) {
    std::fprintf(stderr, "make_seeds: %s: %s\n", what, s.ToString().c_str());
    std::exit(1);
  }
}

// A chunked dataset of `rows` x `cols` whose chunks are never written: a shape that asks for
// far more than the file holds (the readers refuse it before allocating; found by fuzzing).
void Unwritten(h5::File& f, const char* path, hid_t type, hsize_t rows, hsize_t cols) {
  hsize_t dims[2] = {rows, cols}, chunk[2] = {1024, cols};
  const hid_t space = H5Screate_simple(2, dims, nullptr), dcpl = H5Pcreate(H5P_DATASET_CREATE);
  H5Pset_chunk(dcpl, 2, chunk);
  const hid_t ds = H5Dcreate2(f.id(), path, type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
  if (ds < 0) Check(Internal("cannot create {}", path), "unwritten dataset");
  H5Dclose(ds);
  H5Pclose(dcpl);
  H5Sclose(space);
}

std::string Dir(const std::string& target) {
  const std::string d = out_dir + "/" + target;
  fs::create_directories(d);
  return d;
}

void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// The cube's frames: a rigid rotation about z by `angle`, plus `dx` on the particles x > 0.15.
std::vector<float> Frame(const RestMesh& m, double angle, double dx) {
  std::vector<float> x(3 * m.X.size());
  for (size_t i = 0; i < m.X.size(); ++i) {
    Vec3d p = m.X[i];
    if (p.x > 0.15) p.x += dx;
    const double c = std::cos(angle), s = std::sin(angle);
    x[3 * i] = float(c * p.x - s * p.y);
    x[3 * i + 1] = float(s * p.x + c * p.y);
    x[3 * i + 2] = float(p.z);
  }
  return x;
}

// Bonds of the cube that cross the plane x = 0.15 (broken by Frame's dx).
std::vector<int32_t> CrossingBonds(const RestMesh& m) {
  std::vector<int32_t> out;
  for (int32_t b = 0; b < m.num_bonds(); ++b) {
    const Edge& e = m.bonds[size_t(b)];
    if ((m.X[size_t(e[0])].x > 0.15) != (m.X[size_t(e[1])].x > 0.15)) out.push_back(b);
  }
  return out;
}

void Caches(const RestMesh& cube) {
  const std::string d = Dir("cache");
  CacheWriteOptions opt;
  {  // tets and bonds, three frames, a crack in frame 2
    CacheRest rest;
    rest.X = cube.X;
    rest.tets = cube.tets;
    rest.bonds = cube.bonds;
    auto w = CacheWriter::Create(d + "/cube-tets-bonds.h5", rest, opt);
    Check(w.status(), "cache");
    Check((*w)->AppendFrame(Frame(cube, 0, 0).data(), 3 * cube.X.size(), {}, 0.0), "frame");
    Check((*w)->AppendFrame(Frame(cube, 0.1, 0).data(), 3 * cube.X.size(), {}, 0.01), "frame");
    Check((*w)->AppendFrame(Frame(cube, 0.2, 0.05).data(), 3 * cube.X.size(), CrossingBonds(cube), 0.02), "frame");
    Check((*w)->Close(), "close");
  }
  {  // particles only, breaks inferred from stretch, no deflate
    CacheRest rest;
    rest.X = cube.X;
    rest.break_stretch = 0.1;
    rest.max_edge = 0.2;
    opt.deflate = 0;
    auto w = CacheWriter::Create(d + "/cube-particles.h5", rest, opt);
    Check(w.status(), "cache");
    Check((*w)->AppendFrame(Frame(cube, 0, 0).data(), 3 * cube.X.size(), {}), "frame");
    Check((*w)->AppendFrame(Frame(cube, 0, 0.05).data(), 3 * cube.X.size(), {}), "frame");
    Check((*w)->Close(), "close");
  }
  {  // bonds without tets (Delaunay carved by the bonds), no frame
    CacheRest rest;
    rest.X = cube.X;
    rest.bonds = cube.bonds;
    auto w = CacheWriter::Create(d + "/cube-bonds-noframes.h5", rest, opt);
    Check(w.status(), "cache");
    Check((*w)->Close(), "close");
  }
  // Near-valid: what the reader refuses, written by hand.
  auto by_hand = [&](const std::string& name, const std::string& format, int64_t version, bool offsets_short) {
    auto f = h5::File::Create(d + "/" + name);
    Check(f.status(), "h5");
    Check(f->WriteAttr("/", "format", format), "attr");
    Check(f->WriteAttr("/", "version", version), "attr");
    Check(f->WriteAttr("/", "break_stretch", 0.0), "attr");
    Check(f->Write<double>("/rest/positions", &cube.X[0].x, {4, 3}), "positions");
    std::vector<int32_t> tet = {0, 1, 3, 9};
    Check(f->Write<int32_t>("/rest/tets", tet, {1, 4}), "tets");
    std::vector<float> x(12, 0.5f);
    Check(f->AppendRows<float>("/frames/positions", x.data(), 1, {4, 3}).status(), "frames");
    std::vector<int64_t> off = offsets_short ? std::vector<int64_t>{0} : std::vector<int64_t>{0, 1};
    Check(f->Write<int64_t>("/frames/broken_offsets", off, {int64_t(off.size())}), "offsets");
    std::vector<int32_t> ids = {7};
    Check(f->Write<int32_t>("/frames/broken_ids", ids, {1}), "ids");
  };
  {  // regression: rest positions of 2^40 x 3 in a file of a few kB
    auto f = h5::File::Create(d + "/regress-huge-shape.h5");
    Check(f.status(), "h5");
    Check(f->WriteAttr("/", "format", "shardmesh-cache"), "attr");
    Check(f->WriteAttr("/", "version", int64_t(1)), "attr");
    Check(f->CreateGroup("/rest"), "group");
    Unwritten(*f, "/rest/positions", H5T_NATIVE_DOUBLE, hsize_t(1) << 40, 3);
  }
  by_hand("near-broken-id.h5", "shardmesh-cache", 1, false);
  by_hand("near-offsets.h5", "shardmesh-cache", 1, true);
  by_hand("near-version.h5", "shardmesh-cache", 2, false);
  by_hand("near-format.h5", "shardmesh-rest-mesh", 1, false);
}

void RestMeshes(const RestMesh& cube) {
  const std::string d = Dir("rest_mesh");
  RestMeshFileInfo info;
  info.spacing = 0.1;
  info.source = "fuzz seed: cube";
  auto b = RestMeshToBytes(cube, info);
  Check(b.status(), "rest mesh");
  WriteFile(d + "/cube.h5", *b);
  {  // explicit bonds (the edges and one more)
    RestMesh m = cube;
    m.bonds.push_back({0, 26});
    auto bm = FinalizeRestMesh(m.X, m.tets, m.bonds);
    Check(bm.status(), "bonds");
    auto bb = RestMeshToBytes(*bm);
    Check(bb.status(), "rest mesh");
    WriteFile(d + "/cube-bonds.h5", *bb);
  }
  // Near-valid, by hand: an id out of range, a missing /tets, a wrong version.
  auto by_hand = [&](const std::string& name, int64_t version, bool tets, int32_t last_id) {
    auto f = h5::File::CreateInMemory();
    Check(f.status(), "h5");
    Check(f->WriteAttr("/", "format", kRestMeshFormat), "attr");
    Check(f->WriteAttr("/", "version", version), "attr");
    Check(f->Write<double>("/particles", &cube.X[0].x, {4, 3}), "particles");
    if (tets) {
      std::vector<int32_t> tet = {0, 1, 3, last_id};
      Check(f->Write<int32_t>("/tets", tet, {1, 4}), "tets");
    }
    auto img = f->Image();
    Check(img.status(), "image");
    WriteFile(d + "/" + name, *img);
  };
  {  // regression: tets of 2^40 x 4 in a file of a few kB
    auto f = h5::File::CreateInMemory();
    Check(f.status(), "h5");
    Check(f->WriteAttr("/", "format", kRestMeshFormat), "attr");
    Check(f->WriteAttr("/", "version", int64_t(1)), "attr");
    Check(f->Write<double>("/particles", &cube.X[0].x, {4, 3}), "particles");
    Unwritten(*f, "/tets", H5T_NATIVE_INT32, hsize_t(1) << 40, 4);
    auto img = f->Image();
    Check(img.status(), "image");
    WriteFile(d + "/regress-huge-shape.h5", *img);
  }
  // regression: particles stored in chunks of 65536 x 1024, and as integers of 40 bytes
  for (const char* name : {"regress-huge-chunk.h5", "regress-wide-elements.h5"}) {
    auto f = h5::File::CreateInMemory();
    Check(f.status(), "h5");
    Check(f->WriteAttr("/", "format", kRestMeshFormat), "attr");
    Check(f->WriteAttr("/", "version", int64_t(1)), "attr");
    hsize_t dims[2] = {4, 3}, maxd[2] = {H5S_UNLIMITED, H5S_UNLIMITED}, chunk[2] = {65536, 1024};
    const bool wide = name[8] == 'w';
    const hid_t type = H5Tcopy(wide ? H5T_STD_I64LE : H5T_NATIVE_DOUBLE);
    if (wide) H5Tset_size(type, 40);
    const hid_t space = H5Screate_simple(2, dims, wide ? nullptr : maxd), dcpl = H5Pcreate(H5P_DATASET_CREATE);
    if (!wide) H5Pset_chunk(dcpl, 2, chunk);
    const hid_t ds = H5Dcreate2(f->id(), "/particles", type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    if (ds < 0) Check(Internal("cannot create {}", name), "dataset");
    H5Dclose(ds);
    H5Pclose(dcpl);
    H5Sclose(space);
    H5Tclose(type);
    std::vector<int32_t> tet = {0, 1, 3, 2};
    Check(f->Write<int32_t>("/tets", tet, {1, 4}), "tets");
    auto img = f->Image();
    Check(img.status(), "image");
    WriteFile(d + "/" + name, *img);
  }
  by_hand("one-tet.h5", 1, true, 2);
  by_hand("near-id.h5", 1, true, 4);
  by_hand("near-notets.h5", 1, false, 2);
  by_hand("near-version.h5", 2, true, 2);
}

class Sequence {
 public:
  template <class M>
  void Add(const M& m) {
    google::protobuf::util::SerializeDelimitedToOstream(m, &out_);
  }
  void Byte(uint8_t b) { out_.put(char(b)); }
  void Save(const std::string& path) { WriteFile(path, out_.str()); }

 private:
  std::ostringstream out_;
};

template <class M, class T>
void AddArray(Sequence* s, v1::ArrayId id, const std::vector<T>& v, int64_t chunk) {
  wire::EmitChunks(id, v, chunk, [&](v1::Chunk&& c) {
    M m;
    *m.mutable_chunk() = std::move(c);
    s->Add(m);
  });
}

void Creates(const RestMesh& cube) {
  const std::string d = Dir("create_assembly");
  using M = v1::CreateMessage;
  auto end = [](Sequence* s) {
    M m;
    m.mutable_end();
    s->Add(m);
  };
  {  // particles and tets, in chunks of 100 bytes
    Sequence s;
    M h;
    h.mutable_header()->set_num_particles(cube.num_particles());
    h.mutable_header()->set_num_tets(cube.num_tets());
    s.Add(h);
    AddArray<M>(&s, v1::ARRAY_REST_POSITIONS, cube.X, 100);
    AddArray<M>(&s, v1::ARRAY_TETS, cube.tets, 100);
    end(&s);
    s.Save(d + "/cube-tets");
  }
  {  // particles, tets, bonds and per-edge cut points, soup output, per-component fits
    Sequence s;
    M h;
    auto* hh = h.mutable_header();
    hh->set_num_particles(cube.num_particles());
    hh->set_num_tets(cube.num_tets());
    hh->set_num_bonds(cube.num_bonds());
    hh->set_num_cut_t(cube.num_edges());
    hh->mutable_options()->set_has_cut_t(true);
    hh->mutable_options()->set_method(v1::TRANSFORM_PER_COMPONENT);
    hh->mutable_options()->set_f3(v1::F3_THREE);
    hh->mutable_options()->set_output(v1::OUTPUT_SOUP);
    s.Add(h);
    AddArray<M>(&s, v1::ARRAY_REST_POSITIONS, cube.X, 4096);
    AddArray<M>(&s, v1::ARRAY_TETS, cube.tets, 4096);
    AddArray<M>(&s, v1::ARRAY_BONDS, cube.bonds, 4096);
    AddArray<M>(&s, v1::ARRAY_CUT_T, std::vector<float>(size_t(cube.num_edges()), 0.3f), 4096);
    end(&s);
    s.Save(d + "/cube-bonds-cut");
  }
  {  // particles only: Delaunay, carved by max_edge
    Sequence s;
    M h;
    std::vector<Vec3d> X(cube.X.begin(), cube.X.begin() + 12);
    h.mutable_header()->set_num_particles(int64_t(X.size()));
    h.mutable_header()->set_max_edge(0.15);
    s.Add(h);
    AddArray<M>(&s, v1::ARRAY_REST_POSITIONS, X, 1 << 20);
    end(&s);
    s.Save(d + "/particles-delaunay");
  }
  {  // a rest-mesh file
    auto b = RestMeshToBytes(cube);
    Check(b.status(), "rest mesh");
    std::vector<char> bytes(b->begin(), b->end());
    Sequence s;
    M h;
    h.mutable_header()->set_mesh_file_bytes(int64_t(bytes.size()));
    s.Add(h);
    AddArray<M>(&s, v1::ARRAY_MESH_FILE, bytes, 2048);
    end(&s);
    s.Save(d + "/mesh-file");
  }
  {  // near-valid: a chunk out of order, then the end
    Sequence s;
    M h;
    h.mutable_header()->set_num_particles(4);
    h.mutable_header()->set_num_tets(1);
    s.Add(h);
    std::vector<Vec3d> X(cube.X.begin(), cube.X.begin() + 4);
    AddArray<M>(&s, v1::ARRAY_REST_POSITIONS, X, 40);
    M c;
    c.mutable_chunk()->set_array(v1::ARRAY_TETS);
    c.mutable_chunk()->set_offset(8);
    c.mutable_chunk()->set_data(std::string(8, '\0'));
    s.Add(c);
    end(&s);
    s.Save(d + "/near-offset");
  }
}

void Frames(const RestMesh& cube) {
  const std::string d = Dir("frame_assembly");
  using M = v1::FrameIn;
  auto header = [](Sequence* s, int64_t frame, int64_t positions, bool moved_only, int64_t broken) {
    M m;
    m.mutable_header()->set_frame(frame);
    m.mutable_header()->set_num_positions(positions);
    m.mutable_header()->set_moved_only(moved_only);
    m.mutable_header()->set_num_broken(broken);
    s->Add(m);
  };
  auto end = [](Sequence* s) {
    M m;
    m.mutable_end();
    s->Add(m);
  };
  const int64_t n = cube.num_particles();
  for (uint8_t opt : {0, 1, 2, 3, 6, 10}) {  // methods, F3 sets, inference
    Sequence s;
    s.Byte(opt);
    header(&s, 0, n, false, 0);
    AddArray<M>(&s, v1::ARRAY_POSITIONS, Frame(cube, 0, 0), 128);
    end(&s);
    header(&s, 1, n, false, 0);
    AddArray<M>(&s, v1::ARRAY_POSITIONS, Frame(cube, 0.3, 0), 1 << 20);
    end(&s);
    const std::vector<int32_t> crack = CrossingBonds(cube);
    header(&s, 2, n, false, int64_t(crack.size()));
    AddArray<M>(&s, v1::ARRAY_POSITIONS, Frame(cube, 0.4, 0.08), 1 << 20);
    AddArray<M>(&s, v1::ARRAY_BROKEN_BONDS, crack, 1 << 20);
    end(&s);
    // moved only: two particles
    header(&s, 3, 2, true, 0);
    AddArray<M>(&s, v1::ARRAY_POSITIONS, std::vector<float>{0.5f, 0.5f, 0.5f, -0.2f, 0.1f, 0.0f}, 1 << 20);
    AddArray<M>(&s, v1::ARRAY_POSITION_IDS, std::vector<int32_t>{5, 26}, 1 << 20);
    end(&s);
    s.Save(d + "/stream-" + std::to_string(int(opt)));
  }
  {  // near-valid: a broken id past the bonds
    Sequence s;
    s.Byte(0);
    header(&s, 0, n, false, 1);
    AddArray<M>(&s, v1::ARRAY_POSITIONS, Frame(cube, 0, 0), 1 << 20);
    AddArray<M>(&s, v1::ARRAY_BROKEN_BONDS, std::vector<int32_t>{cube.num_bonds()}, 1 << 20);
    end(&s);
    s.Save(d + "/near-bond-id");
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seeds OUT\n");
    return 2;
  }
  out_dir = argv[1];
  const RestMesh cube = fuzz::Cube();
  Caches(cube);
  RestMeshes(cube);
  Creates(cube);
  Frames(cube);
  return 0;
}
