// Loads a URDF, poses it at a few joint configurations and prints the link poses and mesh statistics.
#include "tool_common.h"
#include "virtual_sensor_calibration/core/robot_model.h"

#include <chrono>
#include <iostream>

namespace vsc = virtual_sensor_calibration;

int main(int argc, char** argv)
{
  if (argc < 2 || std::string(argv[1]) == "--help")
  {
    std::ostream& out = argc < 2 ? std::cerr : std::cout;  // asked for: stdout; a missing argument: stderr
    out << "usage: model_info ROBOT.urdf [--collision] [--simplify ERROR_M]\n"
           "       model_info --urdf ROBOT.urdf [...]   (the same, named as calibrate names it)\n"
           "  --simplify  simplify the meshes to this geometric error (m), as mesh_simplification_m does\n";
    return argc < 2 ? 2 : 0;
  }
  vsc::RobotModelOptions options;
  std::shared_ptr<vsc::RobotModel> model;
  try
  {
    std::string urdf_path;
    for (int i = 1; i < argc; ++i)
    {
      const std::string a = argv[i];
      if (a == "--collision")
        options.use_collision = true;
      else if (a == "--simplify" && i + 1 < argc)
        options.mesh_simplification_m = vsc::tools::parseNumber(argv[++i], a, 0.0, 0.05);
      else if (urdf_path.empty() && a == "--urdf" && i + 1 < argc)
        urdf_path = argv[++i];
      else if (urdf_path.empty() && (a.empty() || a[0] != '-'))
        urdf_path = a;
      else
        throw vsc::InputError("unknown argument '" + a + "' (see --help)");
    }
    if (urdf_path.empty())
      throw vsc::InputError("no URDF given (see --help)");
    model = vsc::RobotModel::fromUrdfFile(urdf_path, options);
  }
  catch (const vsc::InputError& e)
  {
    std::cerr << "model_info: " << e.what() << "\n";
    return 2;
  }
  std::cout << "robot '" << model->name() << "', base frame '" << model->baseFrame() << "', " << model->linkNames().size()
            << " links, " << model->activeJointNames().size() << " active joints\n";
  std::size_t vertices = 0, coarse = 0, scan = 0;
  for (const auto& g : model->geometry())
  {
    vertices += g.mesh.vertices.size();
    const std::size_t n_coarse = g.coarse_mesh.empty() ? g.mesh.triangles.size() : g.coarse_mesh.triangles.size();
    const std::size_t n_scan = g.scan_mesh.empty() ? g.mesh.triangles.size() : g.scan_mesh.triangles.size();
    coarse += n_coarse;
    scan += n_scan;
    std::printf("  mesh %-12s %6zu triangles %6zu vertices  area %.4f m^2  (scans: %zu, coarse: %zu triangles)\n",
                g.link.c_str(), g.mesh.triangles.size(), g.mesh.vertices.size(), g.mesh.surfaceArea(), n_scan, n_coarse);
  }
  const vsc::RobotModelOptions defaults;
  std::printf("  total %zu triangles, %zu vertices; the virtual scans use %zu (scan_mesh_error_m %.3f m), the "
              "low-resolution renders %zu (coarse_mesh_error_m %.3f m)\n",
              model->triangleCount(), vertices, scan, defaults.scan_mesh_error_m, coarse, defaults.coarse_mesh_error_m);

  const std::vector<std::pair<std::string, std::vector<double>>> configs = {
      {"zero", {0, 0, 0, 0, 0, 0, 0}},
      {"reach forward", {0.0, 0.6, 0.0, -0.4, 0.0, 0.5, 0.0}},
      {"turned and bent", {0.8, -0.4, 0.5, 1.0, 0.6, -0.8, 1.2}},
  };
  for (const auto& config : configs)
  {
    vsc::JointPositions joints;
    const auto& names = model->activeJointNames();
    for (std::size_t i = 0; i < names.size(); ++i)
      joints[names[i]] = i < config.second.size() ? config.second[i] : 0.0;
    const auto t0 = std::chrono::steady_clock::now();
    const vsc::PosedRobot posed = model->forwardKinematics(joints);
    const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    std::cout << "\nconfiguration '" << config.first << "' (forward kinematics and posing " << us << " us):\n";
    for (std::size_t i = 0; i < model->linkNames().size(); ++i)
      std::printf("  %-14s %s\n", model->linkNames()[i].c_str(), vsc::tools::poseText(posed.T_base_link[i]).c_str());
    const auto& b = posed.bounds_base;
    std::printf("  bounds min (%.3f, %.3f, %.3f) max (%.3f, %.3f, %.3f) m\n", b.min().x(), b.min().y(), b.min().z(),
                b.max().x(), b.max().y(), b.max().z());
  }
  return 0;
}
