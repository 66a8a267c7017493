#include "workload_bench.h"

#include "bench_common.h"

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/robot_model.h"
#include "virtual_sensor_calibration/sim/kinect_simulator.h"

#include <map>
#include <memory>

namespace virtual_sensor_calibration
{
namespace tools
{
namespace
{
struct Camera
{
  const char* name;
  CameraIntrinsics K;
};

std::vector<Camera> cameras()
{
  CameraIntrinsics kinect;  // the Kinect V2 depth camera, 512 x 424
  CameraIntrinsics zed;  // a ZED 2i left camera at 960 x 540 (the real frames' camera_info)
  zed.width = 960, zed.height = 540, zed.fx = zed.fy = 534.63, zed.cx = 478.08, zed.cy = 260.99;
  CameraIntrinsics realsense;  // a RealSense D435 depth stream at 1280 x 720
  realsense.width = 1280, realsense.height = 720, realsense.fx = 912.0, realsense.fy = 911.0, realsense.cx = 640.5,
  realsense.cy = 362.0;
  return {{"kinect_v2", kinect}, {"zed", zed}, {"realsense", realsense}};
}

struct Stages
{
  std::vector<double> total, fk, scan, pre, reg, t_mm;
  int success = 0;
  void add(const CalibrationResult& r, const Eigen::Isometry3d& T_true)
  {
    total.push_back(r.ms.total);
    fk.push_back(r.ms.forward_kinematics);
    scan.push_back(r.ms.virtual_scan);
    pre.push_back(r.ms.preprocess);
    reg.push_back(r.ms.registration);
    const Errors e = poseErrors(r.T_base_camera, T_true);
    t_mm.push_back(e.t_mm);
    success += e.success();
  }
  Json json() const
  {
    Json ms;
    ms.add("total", quantile(total, 0.5))
        .add("forward_kinematics", quantile(fk, 0.5))
        .add("virtual_scan", quantile(scan, 0.5))
        .add("preprocess", quantile(pre, 0.5))
        .add("registration", quantile(reg, 0.5));
    Json j;
    j.add("trials", static_cast<int>(total.size()))
        .add("success_rate", total.empty() ? 0.0 : static_cast<double>(success) / static_cast<double>(total.size()))
        .add("translation_mm_median", quantile(t_mm, 0.5))
        .add("ms_median", ms);
    return j;
  }
};
}  // namespace

Json runWorkloadBench(const WorkloadOptions& options, const CalibrationSettings& settings, std::FILE* text)
{
  Json out;
  if (text)
    std::fprintf(text, "%-22s %9s %9s %9s %8s %8s %8s %8s %9s %9s %8s\n", "workload", "world_tri", "model_tri",
                 "pipeline", "success", "t_med_mm", "total_ms", "scan_ms", "prep_ms", "reg_ms", "paper/def");
  for (const WorkloadRobot& robot : options.robots)
  {
    // The world with the meshes as given; the calibration's model as the settings load it (simplified meshes).
    RobotModelOptions calibration_options;
    calibration_options.mesh_simplification_m = settings.virtual_sensor.mesh_simplification_m;
    const std::shared_ptr<RobotModel> world = RobotModel::fromUrdfFile(robot.urdf);
    const std::shared_ptr<RobotModel> model = RobotModel::fromUrdfFile(robot.urdf, calibration_options);
    for (const Camera& camera : cameras())
    {
      KinectSimulator sim(*world, CellSettings(), KinectNoiseSettings(), camera.K);
      std::map<std::string, std::unique_ptr<Calibrator>> pipelines;
      pipelines["default"].reset(new Calibrator(model, settings, camera.K));
      pipelines["paper"].reset(new Calibrator(model, CalibrationSettings::paperPipeline(), camera.K));
      std::map<std::string, Stages> stages;
      std::mt19937 rng(options.seed);
      for (int trial = 0; trial < options.trials; ++trial)
      {
        const JointPositions joints = randomJoints(world->activeJointNames(), rng);
        double distance = 0.0;
        const Eigen::Isometry3d T_true = randomCamera(rng, distance);
        const SimulatedFrame frame = sim.render(joints, T_true, options.seed + 300 + static_cast<unsigned>(trial));
        const Eigen::Isometry3d T_guess = perturb(T_true, 0.03, 3.0 * kDegToRad, rng);
        for (auto& p : pipelines)
          stages[p.first].add(p.second->calibrate({CalibrationFrame{frame.cloud, joints}}, T_guess), T_true);
      }
      const std::string key = robot.name + "_" + std::to_string(camera.K.width) + "x" + std::to_string(camera.K.height);
      const double ratio = quantile(stages["paper"].total, 0.5) / std::max(1e-9, quantile(stages["default"].total, 0.5));
      Json w;
      w.add("robot", robot.name)
          .add("camera", camera.name)
          .add("width", camera.K.width)
          .add("height", camera.K.height)
          .add("world_triangles", static_cast<int>(world->triangleCount()))
          .add("model_triangles", static_cast<int>(model->triangleCount()))
          .add("level", "small")
          .add("default", stages["default"].json())
          .add("paper", stages["paper"].json())
          .add("paper_over_default_total", ratio);
      out.add(key, w);
      if (text)
        for (const char* p : {"default", "paper"})
        {
          const Stages& s = stages[p];
          std::fprintf(text, "%-22s %9zu %9zu %9s %7.0f%% %8.2f %8.1f %8.1f %9.1f %9.1f %8s\n", key.c_str(),
                       world->triangleCount(), model->triangleCount(), p,
                       100.0 * s.success / std::max<std::size_t>(1, s.total.size()), quantile(s.t_mm, 0.5),
                       quantile(s.total, 0.5), quantile(s.scan, 0.5), quantile(s.pre, 0.5), quantile(s.reg, 0.5),
                       std::string(p) == "paper" ? std::to_string(ratio).substr(0, 5).c_str() : "");
        }
    }
  }
  return out;
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
