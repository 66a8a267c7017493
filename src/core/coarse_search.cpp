#include "pipeline.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace virtual_sensor_calibration
{
namespace
{
constexpr double kMatchDepthM = 0.04;

// The real cloud as a low-resolution depth image of the camera: the nearest return per pixel.
std::vector<float> realDepthImage(const pcl::PointCloud<pcl::PointXYZ>& cloud, const CameraIntrinsics& K)
{
  std::vector<float> depth(static_cast<std::size_t>(K.width) * K.height, std::numeric_limits<float>::infinity());
  for (const auto& p : cloud)
  {
    if (!(p.z > 0.0f) || !std::isfinite(p.x) || !std::isfinite(p.y))
      continue;
    const int u = static_cast<int>(std::lround(K.fx * p.x / p.z + K.cx));
    const int v = static_cast<int>(std::lround(K.fy * p.y / p.z + K.cy));
    if (u < 0 || v < 0 || u >= K.width || v >= K.height)
      continue;
    float& d = depth[static_cast<std::size_t>(v) * K.width + u];
    d = std::min(d, p.z);
  }
  return depth;
}

struct Hypothesis
{
  Eigen::Isometry3d T;
  double score;
  Eigen::Vector4d grid;  ///< pan, tilt, roll, shift (in steps), to keep the chosen ones apart
};
}  // namespace

std::vector<Eigen::Isometry3d> coarseHypotheses(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                                const std::vector<CalibrationFrame>& frames,
                                                const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_guess,
                                                const RegistrationSettings& s, int count)
{
  const CameraIntrinsics K = intrinsics.scaled(0.125);
  std::vector<std::vector<float>> real(frames.size());
  std::vector<TriangleScene> scenes(frames.size());
  for (std::size_t f = 0; f < frames.size(); ++f)
  {
    real[f] = realDepthImage(*frames[f].cloud, K);
    scenes[f].addRobot(model, posed[f]);
  }
  const double a = s.coarse_rotation_step_rad, d = s.coarse_translation_step_m;
  std::vector<Hypothesis> all;
  DepthImage render;
  for (int shift = -1; shift <= 1; ++shift)
    for (int roll = -2; roll <= 2; ++roll)
      for (int tilt = -2; tilt <= 2; ++tilt)
        for (int pan = -2; pan <= 2; ++pan)
        {
          Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
          delta.linear() = (Eigen::AngleAxisd(roll * a, Eigen::Vector3d::UnitZ()) *
                            Eigen::AngleAxisd(tilt * a, Eigen::Vector3d::UnitX()) *
                            Eigen::AngleAxisd(pan * a, Eigen::Vector3d::UnitY()))
                               .toRotationMatrix();
          delta.translation() = Eigen::Vector3d(0.0, 0.0, shift * d);
          const Eigen::Isometry3d T = T_guess * delta;
          double score = 0.0;
          for (std::size_t f = 0; f < frames.size(); ++f)
          {
            renderDepth(scenes[f], K, T, true, render);
            for (std::size_t k = 0; k < render.depth_m.size(); ++k)
            {
              const float zv = render.depth_m[k];
              if (!std::isfinite(zv))
                continue;
              const float zr = real[f][k];
              if (!std::isfinite(zr))
                score -= 0.25;  // the robot would be seen here, but there is no return
              else if (std::abs(zr - zv) < kMatchDepthM)
                score += 1.0;
              else if (zr > zv + kMatchDepthM)
                score -= 1.0;  // the camera sees through where the robot would be
            }
          }
          all.push_back({T, score, Eigen::Vector4d(pan, tilt, roll, shift)});
        }
  std::sort(all.begin(), all.end(), [](const Hypothesis& x, const Hypothesis& y) { return x.score > y.score; });
  std::vector<Eigen::Isometry3d> best;
  std::vector<Eigen::Vector4d> taken;
  for (const auto& h : all)
  {
    if (static_cast<int>(best.size()) >= count)
      break;
    const bool near_taken = std::any_of(taken.begin(), taken.end(), [&](const Eigen::Vector4d& g) {
      return (g - h.grid).cwiseAbs().maxCoeff() <= 1.0;
    });
    if (near_taken)
      continue;
    best.push_back(h.T);
    taken.push_back(h.grid);
  }
  return best;
}

}  // namespace virtual_sensor_calibration
