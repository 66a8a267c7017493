#include "real_bench.h"

#include "bench_common.h"

#include "virtual_sensor_calibration/core/calibrator.h"
#include "virtual_sensor_calibration/core/camera_info.h"
#include "virtual_sensor_calibration/core/frame_io.h"

#include <opencv2/imgcodecs.hpp>
#include <pcl/kdtree/kdtree_flann.h>
#include "core/yaml_text.h"

#include <yaml-cpp/yaml.h>

#include <dirent.h>
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <set>

namespace virtual_sensor_calibration
{
namespace tools
{
namespace
{
bool isFile(const std::string& path)
{
  struct stat st;
  return stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

// An 8-bit grayscale image (a colour PNG is converted to gray by OpenCV), row-major.
std::vector<std::uint8_t> loadMaskPng(const std::string& path, int width, int height)
{
  cv::Mat gray;
  try
  {
    gray = cv::imread(path, cv::IMREAD_GRAYSCALE);
  }
  catch (const cv::Exception& e)
  {
    throw InputError("mask '" + path + "': not a readable PNG (" + e.what() + ")");
  }
  if (gray.empty())
    throw InputError("mask '" + path + "': not a readable PNG");
  if (gray.cols != width || gray.rows != height)
    throw InputError("mask '" + path + "': " + std::to_string(gray.cols) + "x" + std::to_string(gray.rows) +
                     " px, but the cloud is " + std::to_string(width) + "x" + std::to_string(height) + " px");
  if (gray.depth() != CV_8U)
    gray.convertTo(gray, CV_8U, 1.0 / 257.0);
  std::vector<std::uint8_t> out(static_cast<std::size_t>(width) * height);
  for (int v = 0; v < height; ++v)
    std::copy(gray.ptr<std::uint8_t>(v), gray.ptr<std::uint8_t>(v) + width, out.begin() + static_cast<std::ptrdiff_t>(v) * width);
  return out;
}

// Square erosion by `r` pixels (separable minimum), so the mask's rough edges do not count.
std::vector<std::uint8_t> erode(const std::vector<std::uint8_t>& mask, int W, int H, int r)
{
  std::vector<std::uint8_t> rows(mask.size()), out(mask.size());
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      std::uint8_t m = 255;
      for (int k = -r; k <= r; ++k)
        m = std::min(m, (u + k < 0 || u + k >= W) ? std::uint8_t(0) : mask[static_cast<std::size_t>(v) * W + u + k]);
      rows[static_cast<std::size_t>(v) * W + u] = m;
    }
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      std::uint8_t m = 255;
      for (int k = -r; k <= r; ++k)
        m = std::min(m, (v + k < 0 || v + k >= H) ? std::uint8_t(0) : rows[static_cast<std::size_t>(v + k) * W + u]);
      out[static_cast<std::size_t>(v) * W + u] = m;
    }
  return out;
}

// Distance to the posed robot's surface: samples at most `spacing_m` apart on every triangle, each naming its
// triangle; a query checks the triangles of its nearest samples exactly.
class MeshDistance
{
public:
  MeshDistance(const RobotModel& model, const PosedRobot& posed, double spacing_m = 0.01)
  {
    scene_.addRobot(model, posed);
    pcl::PointCloud<pcl::PointXYZ>::Ptr samples(new pcl::PointCloud<pcl::PointXYZ>);
    for (std::size_t t = 0; t < scene_.size(); ++t)
    {
      const Eigen::Vector3f a = scene_.corner(t, 0), b = scene_.corner(t, 1), c = scene_.corner(t, 2);
      const double longest = std::max({(b - a).norm(), (c - b).norm(), (a - c).norm()});
      const int n = std::max(1, static_cast<int>(std::ceil(longest / spacing_m)));
      for (int i = 0; i <= n; ++i)
        for (int j = 0; i + j <= n; ++j)
        {
          const float s = static_cast<float>(i) / n, r = static_cast<float>(j) / n;
          const Eigen::Vector3f q = a + s * (b - a) + r * (c - a);
          samples->push_back(pcl::PointXYZ(q.x(), q.y(), q.z()));
          owner_.push_back(static_cast<int>(t));
        }
    }
    tree_.setInputCloud(samples);
  }

  double distance(const Eigen::Vector3f& p) const
  {
    std::vector<int> index(16);
    std::vector<float> dist_sq(16);
    const int found = tree_.nearestKSearch(pcl::PointXYZ(p.x(), p.y(), p.z()), 16, index, dist_sq);
    double best = found > 0 ? std::sqrt(dist_sq[0]) : 1e9;
    std::set<int> seen;
    for (int k = 0; k < found; ++k)
    {
      const int t = owner_[index[k]];
      if (seen.insert(t).second)
        best = std::min(best, pointTriangleDistance(p.cast<double>(), scene_.corner(t, 0).cast<double>(),
                                                   scene_.corner(t, 1).cast<double>(),
                                                   scene_.corner(t, 2).cast<double>()));
    }
    return best;
  }

private:
  TriangleScene scene_;
  std::vector<int> owner_;
  pcl::KdTreeFLANN<pcl::PointXYZ> tree_;
};

struct RealFrame
{
  CalibrationFrame frame;
  std::vector<Eigen::Vector3f> robot_points_camera;  ///< cloud points at the eroded mask, camera frame
  std::unique_ptr<MeshDistance> mesh;
};

// Median of |T_a p - T_b p| over the robot's points of every frame.
double displacementMm(const std::vector<RealFrame>& frames, const Eigen::Isometry3d& T_a, const Eigen::Isometry3d& T_b)
{
  const Eigen::Isometry3f D = (T_a.inverse() * T_b).cast<float>();  // |T_a p - T_b p| = |p - T_a^-1 T_b p|
  std::vector<double> d;
  for (const auto& f : frames)
    for (const auto& p : f.robot_points_camera)
      d.push_back((D * p - p).norm());
  return quantile(d, 0.5) * 1e3;
}

// Median distance of the robot's points of every frame to the posed model, at T_base_camera.
double residualMm(const std::vector<RealFrame>& frames, const Eigen::Isometry3d& T_base_camera)
{
  const Eigen::Isometry3f T = T_base_camera.cast<float>();
  std::vector<double> d;
  for (const auto& f : frames)
    for (const auto& p : f.robot_points_camera)
      d.push_back(f.mesh->distance(T * p));
  return quantile(d, 0.5) * 1e3;
}

std::string findUrdf(const std::string& robot_dir)
{
  DIR* d = opendir(robot_dir.c_str());
  if (!d)
    throw InputError("real dataset: no robot directory '" + robot_dir + "'");
  std::vector<std::string> found;
  while (dirent* e = readdir(d))
  {
    const std::string name = e->d_name;
    if (name.size() > 5 && name.compare(name.size() - 5, 5, ".urdf") == 0)
      found.push_back(robot_dir + "/" + name);
  }
  closedir(d);
  if (found.size() != 1)
    throw InputError("real dataset: '" + robot_dir + "' must hold exactly one .urdf (found " +
                     std::to_string(found.size()) + ")");
  return found.front();
}

std::map<std::string, Eigen::Isometry3d> loadReferences(const std::string& path)
{
  std::map<std::string, Eigen::Isometry3d> out;
  try
  {
    const YAML::Node root = loadYamlFile(path, "reference poses '" + path + "'");
    for (const auto& e : root["estimates"])
    {
      const auto t = e.second["translation"].as<std::vector<double>>();
      const auto q = e.second["rotation_xyzw"].as<std::vector<double>>();
      if (t.size() != 3 || q.size() != 4)
        throw InputError("reference poses '" + path + "': " + e.first.as<std::string>() +
                         " needs 3 translation and 4 rotation_xyzw values");
      out[e.first.as<std::string>()] =
          poseFromXyzQuat({t[0], t[1], t[2]}, Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized());
    }
  }
  catch (const YAML::Exception& e)
  {
    throw InputError("reference poses '" + path + "': " + e.what());
  }
  if (out.empty())
    throw InputError("reference poses '" + path + "': no estimates");
  return out;
}
}  // namespace

Json runRealBench(const std::string& dir, const CalibrationSettings& settings, const RealBenchOptions& options,
                  std::FILE* text)
{
  // The calibration's model as the settings load it (meshes simplified); the scoring's with the meshes as given.
  RobotModelOptions calibration_options;
  calibration_options.mesh_simplification_m = settings.virtual_sensor.mesh_simplification_m;
  const std::shared_ptr<RobotModel> calibration_model = RobotModel::fromUrdfFile(findUrdf(dir + "/robot"), calibration_options);
  const std::shared_ptr<RobotModel> model = RobotModel::fromUrdfFile(findUrdf(dir + "/robot"));
  const CameraIntrinsics K = loadCameraInfoYaml(dir + "/camera_info.yaml");
  const auto references = loadReferences(dir + "/reference_poses.yaml");
  const std::string centre_name = references.count("hydra_robust") ? "hydra_robust" : references.begin()->first;
  const Eigen::Isometry3d T_centre = references.at(centre_name);

  std::vector<RealFrame> frames;
  IntrinsicsResolver resolver;
  resolver.setCameraInfo(K, "camera_info '" + dir + "/camera_info.yaml'");
  for (int k = 0;; ++k)
  {
    const std::string fdir = dir + "/frame_" + std::to_string(k);
    if (!isFile(fdir + "/cloud.pcd"))
      break;
    RealFrame f;
    f.frame.cloud = loadCloudPcd(fdir + "/cloud.pcd");
    f.frame.joints = loadJointsYaml(fdir + "/joints.yaml");
    // As calibrate takes it: an unorganized cloud (or one with lens distortion) placed on the camera's pixels. The
    // mask scores the cloud's pixels as recorded, or the placed image's for a cloud without pixels.
    const ResolvedIntrinsics resolved = resolver.resolve(*f.frame.cloud, "cloud '" + fdir + "/cloud.pcd'");
    const auto recorded = f.frame.cloud;
    if (resolved.image)
      f.frame.cloud = resolved.image;
    const auto& cloud = recorded->isOrganized() ? *recorded : *f.frame.cloud;
    if (!cloud.isOrganized())
      throw InputError("cloud '" + fdir + "/cloud.pcd': unorganized, and its points do not fill an image of the "
                       "camera_info, so robot_mask.png cannot score it");
    const auto mask = erode(loadMaskPng(fdir + "/robot_mask.png", K.width, K.height), K.width, K.height,
                            options.mask_erosion_px);
    for (std::size_t i = 0; i < cloud.size(); ++i)
      if (mask[i] > 127 && std::isfinite(cloud[i].z))
        f.robot_points_camera.push_back(cloud[i].getVector3fMap());
    f.mesh.reset(new MeshDistance(*model, model->forwardKinematics(f.frame.joints)));
    frames.push_back(std::move(f));
  }
  if (frames.size() < 2)
    throw InputError("real dataset '" + dir + "': needs at least 2 frames (frame_0/, frame_1/, ...)");
  const int n = static_cast<int>(frames.size());

  Json reference_residual;
  std::map<std::string, double> reference_residual_mm;
  for (const auto& r : references)
    reference_residual.add(r.first, reference_residual_mm[r.first] = residualMm(frames, r.second));

  Calibrator calibrator(calibration_model, settings, K);
  struct Level
  {
    const char* name;
    double distance_m, angle_rad;
  };
  Json dataset;
  if (text)
    std::fprintf(text, "\nreal: %s (%d frames, %s, intrinsics from camera_info)\n", dir.c_str(), n,
                 model->name().c_str());
  int level_index = 0;
  for (const Level& level : {Level{"zero", 0.0, 0.0}, Level{"small", 0.03, 3 * kDegToRad}, Level{"medium", 0.10, 10 * kDegToRad},
                            Level{"large", 0.25, 25 * kDegToRad}})
  {
    if (options.levels.find(level.name) == std::string::npos)
      continue;
    std::mt19937 rng(options.seed + 1000u * static_cast<unsigned>(level_index++));
    // Single frames, each from its own guess around the reference.
    std::vector<Eigen::Isometry3d> singles;
    std::vector<bool> single_accepted;
    std::vector<double> single_ms, single_residual, single_from_centre, single_predicted;
    int accepted = 0;
    for (int k = 0; k < n; ++k)
    {
      const Eigen::Isometry3d guess = perturb(T_centre, level.distance_m, level.angle_rad, rng);
      const CalibrationResult r = calibrator.calibrate({frames[k].frame}, guess);
      single_ms.push_back(r.ms.total);
      const double res = residualMm(frames, r.T_base_camera);
      const double from_centre = displacementMm(frames, r.T_base_camera, T_centre);
      if (options.verbose)
        std::fprintf(stderr,
                     "real %s frame %d: %s, %.1f ms, residual %.2f mm, %.2f mm from %s (inliers %.2f, rmse %.2f mm, "
                     "depth match %.2f, %d hypotheses, from the guess %s)%s%s\n",
                     level.name, k, r.converged ? "accepted" : "rejected", r.ms.total, res, from_centre,
                     centre_name.c_str(), r.inlier_ratio, r.rmse_m * 1e3, r.depth_match_ratio, r.hypotheses,
                     poseText(guess).c_str(), r.converged ? "" : ": ", r.reason.c_str());
      // Every result counts, accepted or not: the figures say how well single views agree, and `accepted` says
      // how many the quality gate would have let through.
      accepted += r.converged ? 1 : 0;
      singles.push_back(r.T_base_camera);
      single_accepted.push_back(r.converged);
      single_residual.push_back(res);
      single_from_centre.push_back(from_centre);
      if (r.uncertainty.valid)
        single_predicted.push_back(r.uncertainty.displacement_m * 1e3);
    }
    std::vector<double> pairs, accepted_pairs;
    for (std::size_t a = 0; a < singles.size(); ++a)
      for (std::size_t b = a + 1; b < singles.size(); ++b)
      {
        pairs.push_back(displacementMm(frames, singles[a], singles[b]));
        if (single_accepted[a] && single_accepted[b])
          accepted_pairs.push_back(pairs.back());
      }

    // Split halves: a shuffled half of the frames against the rest, each solved jointly.
    std::vector<double> split_mm, multi_ms;
    for (int s = 0; s < (options.splits_and_all ? options.splits : 0); ++s)
    {
      std::vector<int> order(n);
      for (int k = 0; k < n; ++k)
        order[k] = k;
      std::shuffle(order.begin(), order.end(), rng);
      std::vector<CalibrationFrame> half_a, half_b;
      for (int k = 0; k < n; ++k)
        (k < n / 2 ? half_a : half_b).push_back(frames[order[k]].frame);
      const CalibrationResult ra = calibrator.calibrate(half_a, perturb(T_centre, level.distance_m, level.angle_rad, rng));
      const CalibrationResult rb = calibrator.calibrate(half_b, perturb(T_centre, level.distance_m, level.angle_rad, rng));
      split_mm.push_back(displacementMm(frames, ra.T_base_camera, rb.T_base_camera));
      multi_ms.push_back(ra.ms.total);
      multi_ms.push_back(rb.ms.total);
      if (options.verbose)
        std::fprintf(stderr,
                     "real %s split %d: halves of %zu and %zu frames %.2f mm apart (%s, %s; %.2f and %.2f mm from %s; "
                     "%.0f and %.0f ms)\n",
                     level.name, s, half_a.size(), half_b.size(), split_mm.back(), ra.converged ? "accepted" : "rejected",
                     rb.converged ? "accepted" : "rejected", displacementMm(frames, ra.T_base_camera, T_centre),
                     displacementMm(frames, rb.T_base_camera, T_centre), centre_name.c_str(), ra.ms.total, rb.ms.total);
    }
    // Every frame at once: the result a user would keep.
    std::vector<CalibrationFrame> all;
    for (const auto& f : frames)
      all.push_back(f.frame);
    CalibrationResult joint;
    double joint_ms = 0.0;
    if (options.splits_and_all)
    {
      const auto t0 = std::chrono::steady_clock::now();
      joint = calibrator.calibrate(all, perturb(T_centre, level.distance_m, level.angle_rad, rng));
      joint_ms = msSince(t0);
      if (options.verbose)
        std::fprintf(stderr, "real %s all %zu frames: %s, %.0f ms, %d hypotheses, %.2f mm from %s%s%s\n", level.name,
                     all.size(), joint.converged ? "accepted" : "rejected", joint_ms, joint.hypotheses,
                     displacementMm(frames, joint.T_base_camera, T_centre), centre_name.c_str(),
                     joint.converged ? "" : ": ", joint.reason.c_str());
    }
    // Without the splits and the solve of every frame (--real-singles), only the single frames' figures are given.
    const bool joint_run = options.splits_and_all;
    const double joint_residual = joint_run ? residualMm(frames, joint.T_base_camera) : 0.0;
    Json rep, R, ms;
    rep.add("median", quantile(pairs, 0.5)).add("max", pairs.empty() ? 0.0 : *std::max_element(pairs.begin(), pairs.end()));
    ms.add("single", quantile(single_ms, 0.5));
    R.add("frames", n)
        .add("accepted", accepted)
        .add("repeatability_mm", rep)
        .add("accepted_repeatability_mm", Json()
                                              .add("median", quantile(accepted_pairs, 0.5))
                                              .add("pairs", static_cast<int>(accepted_pairs.size())))
        .add("single_residual_mm", quantile(single_residual, 0.5))
        .add("reference_residual_mm", reference_residual)
        .add("single_displacement_from_" + centre_name + "_mm", quantile(single_from_centre, 0.5));
    if (joint_run)
    {
      Json from_reference;
      for (const auto& r : references)
        from_reference.add(r.first, displacementMm(frames, joint.T_base_camera, r.second));
      ms.add("half", quantile(multi_ms, 0.5)).add("all_frames", joint_ms);
      R.add("split_half_mm", quantile(split_mm, 0.5))
          .add("residual_mm", joint_residual)
          .add("reference_displacement_mm", from_reference)
          .add("all_frames_converged", joint.converged);
    }
    R.add("ms", ms);
    if (joint.uncertainty.valid)
      R.add("predicted_displacement_mm", joint.uncertainty.displacement_m * 1e3);
    if (!single_predicted.empty())  // two independent results differ by sqrt(2) times this, were it right
      R.add("single_predicted_displacement_mm", quantile(single_predicted, 0.5));
    dataset.add(level.name, R);
    if (text && !joint_run)
      std::fprintf(text,
                   "%-7s accepted %d/%d  repeatability median %.2f max %.2f mm  residual (single) %.2f mm (%s %.2f)  "
                   "%.0f ms single;  predicted 1-sigma at the robot %.2f mm single\n",
                   level.name, accepted, n, quantile(pairs, 0.5),
                   pairs.empty() ? 0.0 : *std::max_element(pairs.begin(), pairs.end()), quantile(single_residual, 0.5),
                   centre_name.c_str(), reference_residual_mm[centre_name], quantile(single_ms, 0.5),
                   quantile(single_predicted, 0.5));
    else if (text)
    {
      std::fprintf(text,
                   "%-7s accepted %d/%d  repeatability median %.2f max %.2f mm  split-half %.2f mm  residual %.2f mm "
                   "(single %.2f; %s %.2f)  all-frames %.2f mm from %s%s  %.0f ms single, %.0f ms all frames;  predicted "
                   "1-sigma at the robot %.2f mm single, %.2f mm all frames\n",
                   level.name, accepted, n, quantile(pairs, 0.5),
                   pairs.empty() ? 0.0 : *std::max_element(pairs.begin(), pairs.end()), quantile(split_mm, 0.5),
                   joint_residual, quantile(single_residual, 0.5), centre_name.c_str(),
                   reference_residual_mm[centre_name], displacementMm(frames, joint.T_base_camera, T_centre),
                   centre_name.c_str(), joint.converged ? "" : " (rejected)", quantile(single_ms, 0.5), joint_ms,
                   quantile(single_predicted, 0.5), joint.uncertainty.displacement_m * 1e3);
    }
  }
  if (text)
  {
    std::fprintf(text, "reference residuals:");
    for (const auto& r : reference_residual_mm)
      std::fprintf(text, " %s %.2f mm", r.first.c_str(), r.second);
    std::fprintf(text, "\n");
  }
  return dataset;
}

}  // namespace tools
}  // namespace virtual_sensor_calibration
