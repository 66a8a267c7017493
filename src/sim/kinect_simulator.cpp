#include "virtual_sensor_calibration/sim/kinect_simulator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace virtual_sensor_calibration
{
namespace
{
// A flat rectangle tiled into squares of about `tile_m`, facing +z of its own frame.
TriangleMesh makeTiledPlane(double size_x_m, double size_y_m, double tile_m)
{
  TriangleMesh m;
  const int nx = std::max(1, static_cast<int>(std::ceil(size_x_m / tile_m)));
  const int ny = std::max(1, static_cast<int>(std::ceil(size_y_m / tile_m)));
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i)
      m.vertices.emplace_back(static_cast<float>(-0.5 * size_x_m + size_x_m * i / nx),
                              static_cast<float>(-0.5 * size_y_m + size_y_m * j / ny), 0.0f);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
    {
      const std::uint32_t a = j * (nx + 1) + i, b = a + 1, c = a + nx + 1, d = c + 1;
      m.triangles.push_back({a, b, d});
      m.triangles.push_back({a, d, c});
    }
  return m;
}

Eigen::Isometry3f translation(float x, float y, float z)
{
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.translation() = Eigen::Vector3f(x, y, z);
  return T;
}
}  // namespace

double kinectAxialSigma(double z_m, double theta_rad)
{
  theta_rad = std::min(std::abs(theta_rad), M_PI / 2.0 - 1e-3);
  const double g = theta_rad / (M_PI / 2.0 - theta_rad);
  const double sigma_mm = 1.5 - 0.5 * z_m + 0.3 * z_m * z_m + 0.1 * std::pow(z_m, 1.5) * g * g;
  return std::max(sigma_mm, 0.1) * 1e-3;
}

KinectSimulator::KinectSimulator(const RobotModel& model, const CellSettings& cell, const KinectNoiseSettings& noise,
                                 const CameraIntrinsics& intrinsics)
  : model_(model), cell_(cell), noise_(noise), intrinsics_(intrinsics)
{
  const float table_h = static_cast<float>(cell.table_size_m.z());
  if (cell.table)
  {
    const Eigen::Vector3d size = cell.table_size_m;
    environment_.append(makeBox(size), translation(static_cast<float>(cell.table_centre_xy_m.x()),
                                                   static_cast<float>(cell.table_centre_xy_m.y()), -0.5f * table_h));
  }
  const float floor_z = cell.table ? -table_h : -0.5f;
  if (cell.floor)
    environment_.append(makeTiledPlane(8.0, 8.0, 0.25), translation(0.0f, 0.0f, floor_z));
  if (cell.wall)
  {
    Eigen::Isometry3f T = translation(static_cast<float>(-cell.wall_distance_m), 0.0f, floor_z + 1.5f);
    T.linear() = Eigen::AngleAxisf(static_cast<float>(M_PI / 2.0), Eigen::Vector3f::UnitY()).toRotationMatrix();
    environment_.append(makeTiledPlane(3.0, 8.0, 0.25), T);  // faces +x, towards the robot
  }
  if (cell.table && cell.clutter_boxes > 0)
  {
    std::mt19937 rng(cell.clutter_seed);
    std::uniform_real_distribution<double> size(0.05, 0.15);
    std::uniform_real_distribution<double> ux(-0.5, 0.5), uy(-0.5, 0.5), yaw(0.0, M_PI);
    int placed = 0;
    for (int attempt = 0; placed < cell.clutter_boxes && attempt < 200; ++attempt)
    {
      const Eigen::Vector3d s(size(rng), size(rng), size(rng));
      const double x = cell.table_centre_xy_m.x() + ux(rng) * (cell.table_size_m.x() - 0.2);
      const double y = cell.table_centre_xy_m.y() + uy(rng) * (cell.table_size_m.y() - 0.2);
      const double a = yaw(rng);
      if (std::hypot(x, y) < 0.25)
        continue;  // keep the robot's base and its reach close in clear
      Eigen::Isometry3f T = translation(static_cast<float>(x), static_cast<float>(y), static_cast<float>(0.5 * s.z()));
      T.linear() = Eigen::AngleAxisf(static_cast<float>(a), Eigen::Vector3f::UnitZ()).toRotationMatrix();
      environment_.append(makeBox(s), T);
      ++placed;
    }
  }
}

SimulatedFrame KinectSimulator::render(const JointPositions& joints, const Eigen::Isometry3d& T_base_camera,
                                       unsigned seed)
{
  model_.forwardKinematics(joints, posed_);
  scene_.clear();
  scene_.addRobot(model_, posed_);
  scene_.add(environment_, Eigen::Isometry3f::Identity(), -1);
  renderDepth(scene_, intrinsics_, T_base_camera, true, depth_);

  const int W = intrinsics_.width, H = intrinsics_.height;
  SimulatedFrame frame;
  frame.cloud.reset(new pcl::PointCloud<pcl::PointXYZ>(W, H));
  frame.cloud->is_dense = false;
  frame.robot_mask.assign(static_cast<std::size_t>(W) * H, 0);

  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Eigen::Matrix3f R_camera_base = T_base_camera.linear().transpose().cast<float>();
  const float nan = std::numeric_limits<float>::quiet_NaN();

  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      const std::size_t k = static_cast<std::size_t>(v) * W + u;
      pcl::PointXYZ& out = frame.cloud->points[k];
      out.x = out.y = out.z = nan;
      // Draw the same number of variates for every pixel, so a seed gives the same noise whatever is hit.
      const double g_axial = gauss(rng), g_u = gauss(rng), g_v = gauss(rng);
      const double r_drop = unit(rng), r_fly = unit(rng), r_mix = unit(rng);
      const int tri = depth_.triangle[k];
      if (tri < 0)
        continue;
      double z = depth_.depth_m[k];
      bool flying = false;
      if (noise_.enabled)
      {
        const double x = (u - intrinsics_.cx) / intrinsics_.fx, y = (v - intrinsics_.cy) / intrinsics_.fy;
        const Eigen::Vector3f ray = Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 1.0f).normalized();
        const Eigen::Vector3f n = R_camera_base * scene_.normal[tri];
        const double theta = std::acos(std::min(1.0f, std::abs(n.dot(ray))));
        double p_drop = noise_.random_dropout;
        if (theta > noise_.grazing_start_rad)
          p_drop = std::max(p_drop, (theta - noise_.grazing_start_rad) /
                                        std::max(1e-6, noise_.grazing_full_rad - noise_.grazing_start_rad));
        if (r_drop < p_drop)
          continue;
        // Flying pixels: at a depth edge the return mixes foreground and background.
        double z_other = z, jump = 0.0;
        for (int dv = -1; dv <= 1; ++dv)
          for (int du = -1; du <= 1; ++du)
          {
            const int uu = u + du, vv = v + dv;
            if (uu < 0 || vv < 0 || uu >= W || vv >= H)
              continue;
            const float zn = depth_.depth_m[static_cast<std::size_t>(vv) * W + uu];
            const double d = std::isfinite(zn) ? std::abs(zn - z) : 0.0;
            if (d > jump)
            {
              jump = d;
              z_other = zn;
            }
          }
        if (jump > noise_.flying_edge_m && r_fly < noise_.flying_pixel_probability)
        {
          z = z + r_mix * (z_other - z);
          flying = true;
        }
        z += kinectAxialSigma(z, theta) * g_axial + noise_.depth_offset_m;
        if (z < noise_.min_range_m || z > noise_.max_range_m)
          continue;
        const double uj = u + noise_.lateral_sigma_px * g_u, vj = v + noise_.lateral_sigma_px * g_v;
        out.x = static_cast<float>((uj - intrinsics_.cx) / intrinsics_.fx * z);
        out.y = static_cast<float>((vj - intrinsics_.cy) / intrinsics_.fy * z);
      }
      else
      {
        if (z < noise_.min_range_m || z > noise_.max_range_m)
          continue;
        out.x = static_cast<float>((u - intrinsics_.cx) / intrinsics_.fx * z);
        out.y = static_cast<float>((v - intrinsics_.cy) / intrinsics_.fy * z);
      }
      out.z = static_cast<float>(z);
      frame.robot_mask[k] = (scene_.tag[tri] >= 0 && !flying) ? 1 : 0;
    }
  return frame;
}

}  // namespace virtual_sensor_calibration
