// Writes simulated Kinect V2 frames of the robot cell: organized binary PCD clouds (camera optical frame),
// joint states in the `rostopic echo` format, and the ground-truth camera pose.
#include "tool_common.h"

#include "virtual_sensor_calibration/sim/fixture_writer.h"
#include "virtual_sensor_calibration/sim/kinect_simulator.h"

#include <pcl/console/print.h>

#include <iostream>
#include <sstream>

namespace vsc = virtual_sensor_calibration;

namespace
{
void usage(std::ostream& out = std::cerr)
{
  out << "usage: simulate --urdf ROBOT.urdf --out-dir DIR --name NAME\n"
         "                (--camera \"x y z roll pitch yaw\" | --camera-link \"x y z roll pitch yaw\" |\n"
         "                 --look-at \"eye_x eye_y eye_z target_x target_y target_z\")\n"
         "                --joints \"q1 q2 ...\" [--joints ...] [--seed N] [--no-noise] [--clutter N]\n"
         "                [--compressed]\n"
         "  --camera       pose of the cloud's optical frame in the URDF root frame (m, rad)\n"
         "  --camera-link  pose of the camera body (x forward, z up), e.g. kinect2_link; the optical\n"
         "                 frame is rpy (-pi/2, 0, -pi/2) from it\n"
         "  --look-at      the optical frame at eye, looking at target, image rows horizontal\n"
         "  --compressed   write binary_compressed PCD instead of binary\n"
         "  --joints       positions of the URDF's active joints in order; one frame per --joints\n"
         "Writes DIR/NAME_K.pcd, DIR/NAME_K.yaml (joints) and DIR/NAME_truth.yaml.\n";
}
}  // namespace

int main(int argc, char** argv)
{
  pcl::console::setVerbosityLevel(pcl::console::L_ALWAYS);  // PCL's own notes are not for this tool's user
  std::string urdf, out_dir, name;
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  bool have_camera = false, noise = true, compressed = false;
  std::vector<std::vector<double>> configs;
  unsigned seed = 1;
  int clutter = 4;
  try
  {
    for (int i = 1; i < argc; ++i)
    {
      const std::string a = argv[i];
      auto next = [&]() -> std::string {
        if (i + 1 >= argc)
          throw vsc::InputError(a + " needs a value");
        return argv[++i];
      };
      if (a == "--urdf")
        urdf = next();
      else if (a == "--out-dir")
        out_dir = next();
      else if (a == "--name")
        name = next();
      else if (a == "--camera")
        T_base_camera = vsc::parseXyzRpy(next(), "--camera"), have_camera = true;
      else if (a == "--camera-link")
        T_base_camera = vsc::parseXyzRpy(next(), "--camera-link") * vsc::tools::T_body_optical(), have_camera = true;
      else if (a == "--look-at")
      {
        std::istringstream in(next());
        Eigen::Vector3d eye, target;
        if (!(in >> eye.x() >> eye.y() >> eye.z() >> target.x() >> target.y() >> target.z()))
          throw vsc::InputError("--look-at needs 6 numbers \"eye_x eye_y eye_z target_x target_y target_z\"");
        T_base_camera = vsc::lookAtOptical(eye, target), have_camera = true;
      }
      else if (a == "--compressed")
        compressed = true;
      else if (a == "--joints")
      {
        std::istringstream in(next());
        std::vector<double> q;
        double v;
        while (in >> v)
          q.push_back(v);
        configs.push_back(q);
      }
      else if (a == "--seed")
        seed = static_cast<unsigned>(std::stoul(next()));
      else if (a == "--no-noise")
        noise = false;
      else if (a == "--clutter")
        clutter = std::stoi(next());
      else if (a == "--help")
      {
        usage(std::cout);
        return 0;
      }
      else
        throw vsc::InputError("unknown argument '" + a + "'");
    }
    if (urdf.empty() || out_dir.empty() || name.empty() || !have_camera || configs.empty())
    {
      usage();
      return 2;
    }
    const auto model = vsc::RobotModel::fromUrdfFile(urdf);
    vsc::CellSettings cell;
    cell.clutter_boxes = clutter;
    vsc::KinectNoiseSettings noise_settings;
    noise_settings.enabled = noise;
    vsc::KinectSimulator sim(*model, cell, noise_settings);
    const auto& names = model->activeJointNames();
    for (std::size_t k = 0; k < configs.size(); ++k)
    {
      if (configs[k].size() != names.size())
        throw vsc::InputError("--joints #" + std::to_string(k + 1) + ": " + std::to_string(configs[k].size()) +
                              " values for " + std::to_string(names.size()) + " joints");
      vsc::JointPositions joints;
      for (std::size_t j = 0; j < names.size(); ++j)
        joints[names[j]] = configs[k][j];
      const vsc::SimulatedFrame frame = sim.render(joints, T_base_camera, seed + static_cast<unsigned>(k));
      const std::string stem = out_dir + "/" + name + "_" + std::to_string(k);
      const vsc::FixtureFrameCounts counts = vsc::writeFixtureFrame(frame, names, configs[k], stem, compressed);
      std::cerr << "simulate: " << stem << ".pcd  " << counts.returns << " returns, " << counts.robot
                << " on the robot\n";
    }
    vsc::writeFixtureText(out_dir + "/" + name + "_truth.yaml",
                          vsc::fixtureTruthYaml(model->baseFrame(), T_base_camera, seed, noise));
  }
  catch (const std::exception& e)
  {
    std::cerr << "simulate: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
