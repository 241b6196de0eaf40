// `decant container MESH`: the opening centre and frame, cavity volume and mesh defects of a
// container, as JSON; `decant container --generate SHAPE --out FILE.obj` writes a generated one.
#include <nlohmann/json.hpp>

#include <iostream>

#include "io/mesh_loader.h"
#include "kernels/error.h"
#include "planner/container_analysis.h"
#include "planner/container_shapes.h"
#include "tools/cli.h"

namespace decant::cli {

namespace {

struct ContainerArgs {
  std::string mesh, generate, out;
  double voxel = 0, scale = 1;
};

nlohmann::json defects_json(const kernels::MeshDefects& d) {
  return {{"vertices", d.vertices}, {"triangles", d.triangles}, {"shells", d.components},
          {"open_edges", d.open_edges}, {"non_manifold_edges", d.non_manifold_edges},
          {"degenerate_triangles", d.degenerate_triangles}, {"inconsistent_edges", d.inconsistent_edges},
          {"duplicate_vertices", d.duplicate_vertices}, {"watertight", d.watertight()},
          {"summary", d.describe()}};
}

int run_container(const ContainerArgs& a) {
  kernels::TriangleMesh mesh;
  nlohmann::json j;
  if (!a.generate.empty()) {
    const auto p = planner::default_shape(a.generate);
    mesh = planner::make_container(p);
    j["generated"] = a.generate;
    j["known_cavity_volume"] = planner::container_cavity_volume(p);
    if (!a.out.empty()) {
      io::write_obj(a.out, mesh, "decant container --generate " + a.generate + " (metres, z up, rim at z = " +
                                     std::to_string(p.height) + ")");
      j["written"] = a.out;
    }
  } else {
    if (a.mesh.empty()) fail("decant container: expected a MESH file or --generate SHAPE");
    auto loaded = io::load_mesh(a.mesh, Eigen::Vector3d::Constant(a.scale));
    mesh = std::move(loaded.mesh);
    j["mesh"] = a.mesh;
  }
  planner::ContainerAnalysisOptions opt;
  opt.voxel_size = a.voxel;
  opt.name = a.mesh.empty() ? a.generate : a.mesh;
  const planner::ContainerGeometry g = planner::analyse_container(mesh, opt);
  const Eigen::Matrix3d R = g.opening_frame.linear();
  j["opening_centre"] = {g.opening_centre.x(), g.opening_centre.y(), g.opening_centre.z()};
  j["opening_frame"] = {{"origin", {g.opening_centre.x(), g.opening_centre.y(), g.opening_centre.z()}},
                        {"x", {R(0, 0), R(1, 0), R(2, 0)}},
                        {"y", {R(0, 1), R(1, 1), R(2, 1)}},
                        {"z", {R(0, 2), R(1, 2), R(2, 2)}}};
  j["opening_area"] = g.opening_area;
  j["rim_height"] = g.rim_height;
  j["cavity_volume"] = g.cavity_volume;
  j["voxel_size"] = g.voxel_size;
  j["sealed_voxels"] = g.sealed_voxels;
  j["defects"] = defects_json(g.defects);
  j["level_set"] = g.report;
  std::cout << j.dump(2) << std::endl;
  return kExitOk;
}

}  // namespace

void add_container_command(Cli& cli) {
  auto a = std::make_shared<ContainerArgs>();
  CLI::App* sub = cli.add("container", "Analyse a container mesh (opening, cavity, defects) as JSON",
                          [a] { return run_container(*a); });
  sub->add_option("MESH", a->mesh, "The container mesh (.obj or .stl), upright with z up")->check(CLI::ExistingFile);
  sub->add_option("--generate", a->generate, "Generate a shape instead: bottle, cup, glass, bowl, tank");
  sub->add_option("--out", a->out, "With --generate: write the mesh to this OBJ file");
  sub->add_option("--voxel", a->voxel, "Analysis voxel size (m; default automatic)")->check(CLI::NonNegativeNumber);
  sub->add_option("--scale", a->scale, "Scale the mesh uniformly (e.g. 0.001 for millimetres)")->check(CLI::PositiveNumber);
}

}  // namespace decant::cli
