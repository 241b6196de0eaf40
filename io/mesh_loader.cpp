// OBJ / STL reading and OBJ writing (see mesh_loader.h).
#include "io/mesh_loader.h"

#include <tiny_obj_loader.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "io/atomic_file.h"
#include "kernels/error.h"

namespace decant::io {

namespace fs = std::filesystem;

namespace {

std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}

void split_lines(const std::string& text, std::vector<std::string>& out) {
  std::istringstream is(text);
  for (std::string line; std::getline(is, line);)
    if (!line.empty()) out.push_back(line);
}

kernels::TriangleMesh read_obj(const fs::path& file, std::vector<std::string>& warnings) {
  tinyobj::ObjReaderConfig cfg;
  cfg.triangulate = true;
  cfg.vertex_color = false;
  tinyobj::ObjReader reader;
  if (!reader.ParseFromFile(file.string(), cfg))
    fail(file.string(), ": not a readable OBJ file (tinyobjloader: ", reader.Error(), ")");
  split_lines(reader.Warning(), warnings);
  kernels::TriangleMesh m;
  const auto& v = reader.GetAttrib().vertices;
  m.vertices.reserve(v.size() / 3);
  for (std::size_t i = 0; i + 2 < v.size(); i += 3) m.vertices.emplace_back(v[i], v[i + 1], v[i + 2]);
  const int nv = static_cast<int>(m.vertices.size());
  for (const auto& shape : reader.GetShapes()) {
    const auto& idx = shape.mesh.indices;
    std::size_t offset = 0;
    for (unsigned char fv : shape.mesh.num_face_vertices) {
      if (fv == 3) {
        std::array<int, 3> t{idx[offset].vertex_index, idx[offset + 1].vertex_index,
                             idx[offset + 2].vertex_index};
        for (int k : t)
          if (k < 0 || k >= nv)
            fail(file.string(), ": shape '", shape.name, "': vertex index ", k + 1,
                 " out of range (the file has ", nv, " vertices)");
        m.triangles.push_back(t);
      }
      offset += fv;
    }
  }
  return m;
}

kernels::TriangleMesh read_stl(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) fail(file.string(), ": cannot open the STL file");
  std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  kernels::TriangleMesh m;
  // Binary: 80-byte header, uint32 count, 50 bytes per triangle. Checked by size first,
  // since binary files may also begin with "solid".
  if (data.size() >= 84) {
    std::uint32_t n = 0;
    std::memcpy(&n, data.data() + 80, 4);
    if (data.size() == 84 + 50ull * n) {
      for (std::uint32_t i = 0; i < n; ++i) {
        const char* p = data.data() + 84 + 50ull * i + 12;
        std::array<int, 3> t{};
        for (int k = 0; k < 3; ++k) {
          float xyz[3];
          std::memcpy(xyz, p + 12 * k, 12);
          t[k] = static_cast<int>(m.vertices.size());
          m.vertices.emplace_back(xyz[0], xyz[1], xyz[2]);
        }
        m.triangles.push_back(t);
      }
      return m;
    }
  }
  if (data.compare(0, 5, "solid") != 0)
    fail(file.string(), ": not an STL file (neither ASCII 'solid ...' nor a binary STL of "
         "80 + 4 + 50·n bytes; the file has ", data.size(), " bytes)");
  std::istringstream is(data);
  std::string word;
  std::vector<Eigen::Vector3d> facet;
  std::size_t line_vertices = 0;
  while (is >> word) {
    if (word == "vertex") {
      Eigen::Vector3d v;
      if (!(is >> v.x() >> v.y() >> v.z()))
        fail(file.string(), ": ASCII STL: a 'vertex' without three numbers (vertex ", line_vertices + 1, ")");
      ++line_vertices;
      facet.push_back(v);
    } else if (word == "endfacet") {
      if (facet.size() < 3)
        fail(file.string(), ": ASCII STL: a facet with ", facet.size(), " vertices; expected 3");
      const int base = static_cast<int>(m.vertices.size());
      for (const auto& v : facet) m.vertices.push_back(v);
      for (std::size_t k = 1; k + 1 < facet.size(); ++k)
        m.triangles.push_back({base, base + static_cast<int>(k), base + static_cast<int>(k) + 1});
      facet.clear();
    }
  }
  return m;
}

}  // namespace

LoadedMesh load_mesh(const fs::path& file, const Eigen::Vector3d& scale) {
  std::error_code ec;
  if (!fs::is_regular_file(file, ec))
    fail(file.string(), ": mesh file not found (expected an existing .obj or .stl file)");
  {
    // Exists but cannot be opened (permissions): say so, rather than tinyobjloader's or
    // the STL reader's own words (tests/io/bad_input_test.cpp, Unreadable).
    errno = 0;
    std::ifstream probe(file, std::ios::binary);
    if (!probe)
      fail(file.string(), ": cannot read the mesh file (", errno ? std::strerror(errno) : "open failed",
           "); expected a readable .obj or .stl file");
  }
  LoadedMesh out;
  const std::string ext = lower_extension(file);
  if (ext == ".obj") out.mesh = read_obj(file, out.warnings);
  else if (ext == ".stl") out.mesh = read_stl(file);
  else fail(file.string(), ": unknown mesh format '", ext, "'; expected .obj or .stl");
  if (out.mesh.triangles.empty())
    fail(file.string(), ": the mesh has no faces (", out.mesh.vertices.size(),
         " vertices, 0 triangles); expected a triangle or polygon mesh");
  // A NaN or infinite vertex would poison every level set and distance built from the mesh.
  for (std::size_t i = 0; i < out.mesh.vertices.size(); ++i)
    if (!out.mesh.vertices[i].allFinite())
      fail(file.string(), ": vertex ", i + 1, " is (", out.mesh.vertices[i].transpose(),
           "); expected finite coordinates");
  if (!((scale.array() > 0).all() && scale.allFinite()))
    fail(file.string(), ": scale (", scale.transpose(), "); expected three finite factors > 0");
  const std::size_t merged = kernels::weld_vertices(out.mesh);
  if (scale != Eigen::Vector3d::Ones()) out.mesh.scale(scale);
  out.defects = kernels::analyse_mesh(out.mesh);
  out.defects.duplicate_vertices = merged;
  return out;
}

kernels::TriangleMesh load_mesh_surface(const std::string& path, const Eigen::Vector3d& scale) {
  return load_mesh(path, scale).mesh;
}

void write_obj(const fs::path& file, const kernels::TriangleMesh& mesh, const std::string& comment) {
  write_file_atomically(file, [&](std::ostream& os) {
    if (!comment.empty()) {
      std::istringstream is(comment);
      for (std::string line; std::getline(is, line);) os << "# " << line << "\n";
    }
    os << std::setprecision(9);
    for (const auto& v : mesh.vertices) os << "v " << v.x() << " " << v.y() << " " << v.z() << "\n";
    for (const auto& t : mesh.triangles)
      os << "f " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << "\n";
  });
}

}  // namespace decant::io
