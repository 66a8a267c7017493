#include "pipeline.h"
#include "virtual_sensor_calibration/core/camera_info.h"

#include <pcl/filters/voxel_grid.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <memory>

namespace virtual_sensor_calibration
{
namespace
{
constexpr double kMatchDepthM = 0.04;
// The angular size of the pixels that the start search and the depth check compare, whatever the camera: those
// of a Kinect V2 depth image (fx 365.5 px) at about an eighth and a quarter of its resolution (for a Kinect V2, its
// images of an eighth and a quarter to the pixel).
constexpr double kSearchPixelRad = 1.25 * M_PI / 180.0;
constexpr double kCheckPixelRad = 0.625 * M_PI / 180.0;

// The real cloud as a low-resolution depth image of the camera: the nearest return per pixel.
std::vector<float> realDepthImage(const pcl::PointCloud<pcl::PointXYZ>& cloud, const CameraIntrinsics& K)
{
  std::vector<float> depth(static_cast<std::size_t>(K.width) * K.height, std::numeric_limits<float>::infinity());
  for (const auto& p : cloud)
  {
    int u, v;
    if (!K.pixelOf(p.x, p.y, p.z, u, v))
      continue;
    float& d = depth[static_cast<std::size_t>(v) * K.width + u];
    d = std::min(d, p.z);
  }
  return depth;
}

// How a low-resolution pixel sums up the real returns it covers.
enum class BlockDepth
{
  Nearest,  ///< the nearest return: what occludes the robot there, for the search
  Median    ///< the median return: the surface's depth at the block's centre, unmoved by noise and flying pixels
};

// The real cloud as a low-resolution depth image (K_low, a scaled() camera of K), one depth per pixel. A cloud that
// is an image of K is read only where asked: a low pixel sums up the block of the cloud's pixels that it covers (the
// pixel a point of an image lies on is the one it projects to) by `block`. Any other cloud is projected whole at
// once, the nearest return per pixel. at() may be called from several threads at once: a pixel that two of them read
// at the same time is read twice, to the same value.
//
// The nearest return of a block is its surface's nearest point less about two sigmas of the sensor's noise (the
// minimum of some 40 draws): on a slanted link 2 m away, seen by a sensor of 5 mm noise there, 2-3 cm in front of the
// block's centre. The agreement of a result therefore takes the median.
class RealDepth
{
public:
  RealDepth(const pcl::PointCloud<pcl::PointXYZ>& cloud, const CameraIntrinsics& K, const CameraIntrinsics& K_low,
            BlockDepth block = BlockDepth::Nearest)
    : cloud_(cloud)
    , block_(block)
    , width_(static_cast<std::size_t>(K_low.width))
    , size_(width_ * static_cast<std::size_t>(K_low.height))
    , depth_(new std::atomic<float>[size_])
  {
    if (!isImageOf(cloud, K))
    {
      const std::vector<float> projected = realDepthImage(cloud, K_low);
      for (std::size_t k = 0; k < size_; ++k)
        depth_[k].store(projected[k], std::memory_order_relaxed);
      return;
    }
    for (std::size_t k = 0; k < size_; ++k)
      depth_[k].store(kNotRead, std::memory_order_relaxed);
    // The cloud's columns and rows that fall on each low one (by the rounding of pixelOf).
    auto blocks = [](int low, int full, double scale, double c_low, double c_full, std::vector<int>& first) {
      first.assign(static_cast<std::size_t>(low) + 1, full);
      for (int i = low - 1; i >= 0; --i)
      {
        // Full pixel x lands on low pixel round((x - c_full) * scale + c_low); the first with that >= i.
        const double x = (i - 0.5 - c_low) / scale + c_full;
        first[static_cast<std::size_t>(i)] =
            std::min(first[static_cast<std::size_t>(i) + 1], std::max(0, static_cast<int>(std::ceil(x))));
      }
      first[0] = 0;
    };
    blocks(K_low.width, K.width, K_low.fx / K.fx, K_low.cx, K.cx, first_u_);
    blocks(K_low.height, K.height, K_low.fy / K.fy, K_low.cy, K.cy, first_v_);
  }
  float at(std::size_t k) const
  {
    float d = depth_[k].load(std::memory_order_relaxed);
    if (d != kNotRead)
      return d;
    const std::size_t u = k % width_, v = k / width_;
    d = std::numeric_limits<float>::infinity();
    thread_local std::vector<float> returns;
    returns.clear();
    for (int y = first_v_[v]; y < first_v_[v + 1]; ++y)
      for (int x = first_u_[u]; x < first_u_[u + 1]; ++x)
      {
        const float z = cloud_[static_cast<std::size_t>(y) * cloud_.width + x].z;
        if (!(z > 0.0f) || !std::isfinite(z))
          continue;
        if (block_ == BlockDepth::Median)
          returns.push_back(z);
        else if (z < d)
          d = z;
      }
    if (!returns.empty())
    {
      auto mid = returns.begin() + static_cast<std::ptrdiff_t>(returns.size() / 2);
      std::nth_element(returns.begin(), mid, returns.end());
      d = *mid;
    }
    depth_[k].store(d, std::memory_order_relaxed);
    return d;
  }

private:
  static constexpr float kNotRead = -1.0f;
  const pcl::PointCloud<pcl::PointXYZ>& cloud_;
  BlockDepth block_;
  std::size_t width_, size_;
  std::unique_ptr<std::atomic<float>[]> depth_;  ///< kNotRead until read
  std::vector<int> first_u_, first_v_;  ///< per low column / row: its first full one; one more entry, the end
};

struct Agreement
{
  double match = 0.0, see_through = 0.0, no_return = 0.0, robot_pixels = 0.0;
};

// Compares a render of the robot from T with the real depth image: pixels where the real depth agrees, where the
// camera sees through the virtual robot (real farther), and where there is no return at all.
// `interior_only`: the model's silhouette pixels do not count, where a sub-pixel offset, a mesh slightly larger than
// the robot, or a sensor's smeared edge decides between robot and background.
// Pixels whose range is outside `range_m` (min, max) do not count: the sensor gives no return there.
void addAgreement(const TriangleScene& scene, const RealDepth& real, const CameraIntrinsics& K,
                  const Eigen::Isometry3d& T, float tolerance_m, bool interior_only, const Eigen::Vector2f& range_m,
                  DepthImage& render, Agreement& a)
{
  renderDepth(scene, K, T, true, render);
  const std::size_t W = static_cast<std::size_t>(K.width);
  const bool windowed = range_m.x() > 0.0f || std::isfinite(range_m.y());
  const Eigen::Vector2f range_sq = range_m.cwiseProduct(range_m);
  for (std::size_t k = 0; k < render.depth_m.size(); ++k)
  {
    const float zv = render.depth_m[k];
    if (!std::isfinite(zv))
      continue;
    if (windowed)
    {
      const float x = static_cast<float>((static_cast<double>(k % W) - K.cx) / K.fx);
      const float y = static_cast<float>((static_cast<double>(k / W) - K.cy) / K.fy);
      const float r_sq = zv * zv * (1.0f + x * x + y * y);
      if (r_sq < range_sq.x() || r_sq > range_sq.y())
        continue;
    }
    if (interior_only)
    {
      const std::size_t u = k % W;
      if (u == 0 || u + 1 == W || k < W || k + W >= render.depth_m.size() || !std::isfinite(render.depth_m[k - 1]) ||
          !std::isfinite(render.depth_m[k + 1]) || !std::isfinite(render.depth_m[k - W]) ||
          !std::isfinite(render.depth_m[k + W]))
        continue;
    }
    a.robot_pixels += 1.0;
    const float zr = real.at(k);
    if (!std::isfinite(zr))
      a.no_return += 1.0;
    else if (std::abs(zr - zv) < tolerance_m)
      a.match += 1.0;
    else if (zr > zv + tolerance_m)
      a.see_through += 1.0;
  }
}

// The depth images and robot scenes of all frames at a reduced resolution (pixels of `pixel_rad`), and how a pose
// agrees with them. `interior_only` is the check of a result: the model's interior pixels against the real blocks'
// median depths; the search compares every pixel with the nearest returns.
class DepthScorer
{
public:
  DepthScorer(const RobotModel& model, const std::vector<PosedRobot>& posed, const std::vector<CalibrationFrame>& frames,
              const CameraIntrinsics& intrinsics, double pixel_rad = kSearchPixelRad, double tolerance_m = kMatchDepthM,
              bool interior_only = false,
              const Eigen::Vector2f& range_m = Eigen::Vector2f(0.0f, std::numeric_limits<float>::infinity()))
    : K_(intrinsics.withPixelsOf(pixel_rad))
    , tolerance_m_(static_cast<float>(tolerance_m))
    , interior_only_(interior_only)
    , range_m_(range_m)
    , scenes_(frames.size())
  {
    real_.reserve(frames.size());
    for (std::size_t f = 0; f < frames.size(); ++f)
    {
      real_.emplace_back(*frames[f].cloud, intrinsics, K_, interior_only ? BlockDepth::Median : BlockDepth::Nearest);
      scenes_[f].addRobot(model, posed[f], MeshDetail::Coarse);
    }
  }
  Agreement agreement(const Eigen::Isometry3d& T) { return agreement(T, render_); }
  double score(const Eigen::Isometry3d& T) { return score(T, render_); }
  /// The same into a render buffer of the caller's, from several threads at once.
  double score(const Eigen::Isometry3d& T, DepthImage& render)
  {
    const Agreement a = agreement(T, render);
    return a.match - a.see_through - 0.25 * a.no_return;
  }
private:
  Agreement agreement(const Eigen::Isometry3d& T, DepthImage& render)
  {
    Agreement a;
    for (std::size_t f = 0; f < scenes_.size(); ++f)
      addAgreement(scenes_[f], real_[f], K_, T, tolerance_m_, interior_only_, range_m_, render, a);
    return a;
  }

  CameraIntrinsics K_;
  float tolerance_m_;
  bool interior_only_;
  Eigen::Vector2f range_m_;  ///< (min, max) range of the pixels that count
  std::vector<RealDepth> real_;
  std::vector<TriangleScene> scenes_;
  DepthImage render_;
};

Eigen::Isometry3d offsetPose(const Eigen::Isometry3d& T, double pan, double tilt, double roll, double shift)
{
  Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
  delta.linear() = (Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(tilt, Eigen::Vector3d::UnitX()) *
                    Eigen::AngleAxisd(pan, Eigen::Vector3d::UnitY()))
                       .toRotationMatrix();
  delta.translation() = Eigen::Vector3d(0.0, 0.0, shift);
  return T * delta;
}

// Pattern search: from T, try the neighbours at each step (rotations about the camera centre, a shift along its
// axis) and move to the best, step after step. The neighbours of a step are scored on `threads` threads; the best
// is the first of the highest score, as in order.
Eigen::Isometry3d refine(DepthScorer& scorer, Eigen::Isometry3d T, double& best_score, const std::vector<double>& steps_rad,
                         double shift_m, int threads = 1)
{
  std::vector<DepthImage> renders(static_cast<std::size_t>(std::max(1, threads)));
  for (double step : steps_rad)
  {
    std::vector<Eigen::Isometry3d> candidates;
    for (int roll = -1; roll <= 1; ++roll)
      for (int tilt = -1; tilt <= 1; ++tilt)
        for (int pan = -1; pan <= 1; ++pan)
          for (int shift = -1; shift <= 1; ++shift)
          {
            if (!roll && !tilt && !pan && !shift)
              continue;
            if (shift && (roll || tilt || pan))
              continue;  // shifts alone: the depth is nearly independent of small turns
            candidates.push_back(offsetPose(T, pan * step, tilt * step, roll * step, shift * shift_m));
          }
    std::vector<double> scores(candidates.size());
    if (threads > 1)
    {
      // Each thread scores every threads-th candidate into a render of its own.
      parallelFor(renders.size(), threads, [&](std::size_t t) {
        for (std::size_t c = t; c < candidates.size(); c += renders.size())
          scores[c] = scorer.score(candidates[c], renders[t]);
      });
    }
    else
      for (std::size_t c = 0; c < candidates.size(); ++c)
        scores[c] = scorer.score(candidates[c]);
    Eigen::Isometry3d best_T = T;
    for (std::size_t c = 0; c < candidates.size(); ++c)
      if (scores[c] > best_score)
      {
        best_score = scores[c];
        best_T = candidates[c];
      }
    T = best_T;
    shift_m *= 0.5;
  }
  return T;
}

struct Hypothesis
{
  Eigen::Isometry3d T;
  double score;
  Eigen::Vector4d grid;  ///< pan, tilt, roll, shift (in steps), to keep the chosen ones apart
};
}  // namespace

DepthAgreement depthAgreement(const RobotModel& model, const std::vector<PosedRobot>& posed,
                              const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& intrinsics,
                              const Eigen::Isometry3d& T_base_camera, double tolerance_m, double min_range_m,
                              double max_range_m)
{
  const Agreement a = DepthScorer(model, posed, frames, intrinsics, kCheckPixelRad, tolerance_m, true,
                                  Eigen::Vector2f(static_cast<float>(min_range_m), static_cast<float>(max_range_m)))
                          .agreement(T_base_camera);
  DepthAgreement out;
  if (a.robot_pixels > 0.0)
  {
    out.match_ratio = a.match / a.robot_pixels;
    out.see_through_ratio = a.see_through / a.robot_pixels;
  }
  return out;
}

Eigen::Isometry3d refineStartPose(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                  const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& intrinsics,
                                  const Eigen::Isometry3d& T_guess, int threads)
{
  DepthScorer scorer(model, posed, frames, intrinsics);
  double score = scorer.score(T_guess);
  const double deg = M_PI / 180.0;
  return refine(scorer, T_guess, score, {6.0 * deg, 3.0 * deg, 1.5 * deg}, 0.06, threads);
}

std::vector<Eigen::Isometry3d> coarseHypotheses(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                                const std::vector<CalibrationFrame>& frames,
                                                const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_guess,
                                                const RegistrationSettings& s, int count)
{
  DepthScorer scorer(model, posed, frames, intrinsics);
  const double a = s.coarse_rotation_step_rad, d = s.coarse_translation_step_m;
  std::vector<Hypothesis> all;
  for (int shift = -1; shift <= 1; ++shift)
    for (int roll = -2; roll <= 2; ++roll)
      for (int tilt = -2; tilt <= 2; ++tilt)
        for (int pan = -2; pan <= 2; ++pan)
        {
          const Eigen::Isometry3d T = offsetPose(T_guess, pan * a, tilt * a, roll * a, shift * d);
          all.push_back({T, scorer.score(T), Eigen::Vector4d(pan, tilt, roll, shift)});
        }
  std::sort(all.begin(), all.end(), [](const Hypothesis& x, const Hypothesis& y) { return x.score > y.score; });
  std::vector<Eigen::Isometry3d> best;
  std::vector<Eigen::Vector4d> taken;
  for (auto& h : all)
  {
    if (static_cast<int>(best.size()) >= count)
      break;
    const bool near_taken = std::any_of(taken.begin(), taken.end(), [&](const Eigen::Vector4d& g) {
      return (g - h.grid).cwiseAbs().maxCoeff() <= 1.0;
    });
    if (near_taken)
      continue;
    taken.push_back(h.grid);
    best.push_back(refine(scorer, h.T, h.score, {a / 2.0, a / 4.0, a / 8.0, a / 16.0}, d / 2.0));
  }
  return best;
}

std::vector<Eigen::Isometry3d> clusterHypotheses(const RobotModel& model, const PosedRobot& posed,
                                                 const CalibrationFrame& frame, const CameraIntrinsics& intrinsics,
                                                 const Eigen::Isometry3d& T_guess, int count)
{
  // The whole cloud, coarsely: big planes (table, floor, walls) removed, the rest clustered. Only its finite
  // points: where a far coordinate would overflow the grid's indices, PCL's voxel grid passes every input point
  // through, and the clustering must never be asked to search around NaN.
  pcl::PointCloud<pcl::PointXYZ>::Ptr coarse(new pcl::PointCloud<pcl::PointXYZ>);
  {
    pcl::PointCloud<pcl::PointXYZ>::Ptr finite(new pcl::PointCloud<pcl::PointXYZ>);
    for (const auto& p : *frame.cloud)
      if (std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z))
        finite->push_back(p);
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setInputCloud(finite);
    grid.setLeafSize(0.03f, 0.03f, 0.03f);
    grid.filter(*coarse);
  }
  for (int plane = 0; plane < 5 && coarse->size() > 100; ++plane)
  {
    pcl::SACSegmentation<pcl::PointXYZ> seg;
    seg.setModelType(pcl::SACMODEL_PLANE);
    seg.setMethodType(pcl::SAC_RANSAC);
    seg.setDistanceThreshold(0.03);
    seg.setMaxIterations(100);
    seg.setInputCloud(coarse);
    pcl::PointIndices inliers;
    pcl::ModelCoefficients coefficients;
    seg.segment(inliers, coefficients);
    if (inliers.indices.size() < coarse->size() / 8)
      break;
    std::vector<char> drop(coarse->size(), 0);
    for (int i : inliers.indices)
      drop[i] = 1;
    pcl::PointCloud<pcl::PointXYZ>::Ptr kept(new pcl::PointCloud<pcl::PointXYZ>);
    for (std::size_t i = 0; i < coarse->size(); ++i)
      if (!drop[i])
        kept->push_back((*coarse)[i]);
    coarse = kept;
  }
  std::vector<pcl::PointIndices> clusters;
  if (coarse->size() >= 10)
  {
    pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
    tree->setInputCloud(coarse);
    pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
    ec.setClusterTolerance(0.07);
    ec.setMinClusterSize(8);
    ec.setSearchMethod(tree);
    ec.setInputCloud(coarse);
    ec.extract(clusters);
  }
  // The robot seen from the guess: where its box centre is, and how big it is.
  const Eigen::Vector3d centre_camera = T_guess.inverse() * posed.bounds_base.center();
  const double robot_size = posed.bounds_base.diagonal().norm();
  struct Candidate
  {
    Eigen::Vector3d centroid;
    double size;
    std::size_t points;
  };
  std::vector<Candidate> candidates;
  for (const auto& c : clusters)
  {
    Eigen::AlignedBox3d box;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (int i : c.indices)
    {
      const Eigen::Vector3d p = (*coarse)[i].getVector3fMap().cast<double>();
      box.extend(p);
      centroid += p;
    }
    centroid /= static_cast<double>(c.indices.size());
    const double size = box.diagonal().norm();
    if (size < 0.25 * robot_size || size > 2.0 * robot_size)
      continue;
    candidates.push_back({centroid, size, c.indices.size()});
  }
  std::sort(candidates.begin(), candidates.end(),
            [](const Candidate& a, const Candidate& b) { return a.points > b.points; });

  DepthScorer scorer(model, {posed}, {frame}, intrinsics);
  std::vector<std::pair<double, Eigen::Isometry3d>> scored;
  const double deg = M_PI / 180.0;
  for (std::size_t k = 0; k < candidates.size() && k < 4; ++k)
  {
    // Turn the camera about its centre so the robot's centre moves onto the cluster's direction, and move it
    // along that direction to the cluster's distance (the seen surface is nearer than the box centre).
    const Eigen::Vector3d target = candidates[k].centroid + 0.3 * candidates[k].size * candidates[k].centroid.normalized() * 0.25;
    const Eigen::Matrix3d R = Eigen::Quaterniond::FromTwoVectors(target, centre_camera).toRotationMatrix();
    for (int roll = -1; roll <= 1; ++roll)
    {
      const Eigen::Matrix3d R_roll = Eigen::AngleAxisd(roll * 15.0 * deg, centre_camera.normalized()).toRotationMatrix();
      Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
      delta.linear() = R_roll * R;
      delta.translation() = centre_camera - delta.linear() * target;
      Eigen::Isometry3d T = T_guess * delta;
      double score = scorer.score(T);
      T = refine(scorer, T, score, {6.0 * deg, 3.0 * deg, 1.5 * deg}, 0.08);
      scored.emplace_back(score, T);
    }
  }
  std::sort(scored.begin(), scored.end(),
            [](const std::pair<double, Eigen::Isometry3d>& a, const std::pair<double, Eigen::Isometry3d>& b) {
              return a.first > b.first;
            });
  std::vector<Eigen::Isometry3d> out;
  for (std::size_t i = 0; i < scored.size() && static_cast<int>(out.size()) < count; ++i)
    out.push_back(scored[i].second);
  return out;
}

namespace
{
// One template: the robot rendered from a turned and shifted guess, as pixels relative to its centre's pixel.
struct TemplatePixel
{
  int du, dv;
  float z;
};
struct RobotTemplate
{
  int roll, shift;
  std::vector<std::vector<TemplatePixel>> frames;
};
struct TemplateMatch
{
  double score = -1e18;
  double depth_m = 0.0;  ///< how much farther the real robot is than the template's
};

// The depth images at low resolution: the nearest and the farthest real depth around each pixel (3 x 3), so a
// thin link one pixel off still meets its surface.
struct DepthRange
{
  std::vector<float> near_m, far_m;
};
DepthRange depthRange(const std::vector<float>& real, int W, int H)
{
  const float nan = std::numeric_limits<float>::quiet_NaN();
  DepthRange r;
  r.near_m.assign(real.size(), nan);
  r.far_m.assign(real.size(), nan);
  for (int v = 0; v < H; ++v)
    for (int u = 0; u < W; ++u)
    {
      float lo = std::numeric_limits<float>::infinity(), hi = -lo;
      for (int vv = std::max(0, v - 1); vv <= std::min(H - 1, v + 1); ++vv)
        for (int uu = std::max(0, u - 1); uu <= std::min(W - 1, u + 1); ++uu)
        {
          const float z = real[static_cast<std::size_t>(vv) * W + uu];
          if (std::isfinite(z))
            lo = std::min(lo, z), hi = std::max(hi, z);
        }
      if (std::isfinite(lo))
      {
        r.near_m[static_cast<std::size_t>(v) * W + u] = lo;
        r.far_m[static_cast<std::size_t>(v) * W + u] = hi;
      }
    }
  return r;
}

// The template with its centre at pixel (qu, qv): every pixel's real depth range, relative to its own depth, is
// binned; the best bin's pixels (those whose range meets that depth) count against those seen through there
// (the real surface farther than the template's at that depth) and a quarter of those with no return.
TemplateMatch matchTemplate(const RobotTemplate& t, const std::vector<DepthRange>& real, int W, int H, int qu, int qv)
{
  constexpr int kBins = 32;
  constexpr double kBinM = 0.02, kSpanM = 0.5 * kBins * kBinM;
  int cover[kBins + 1] = {0}, nearest[kBins] = {0};
  int far = 0, none = 0;
  for (std::size_t f = 0; f < t.frames.size(); ++f)
    for (const TemplatePixel& p : t.frames[f])
    {
      const int u = qu + p.du, v = qv + p.dv;
      if (u < 0 || v < 0 || u >= W || v >= H)
      {
        ++none;  // the robot would be outside the image
        continue;
      }
      const std::size_t k = static_cast<std::size_t>(v) * W + u;
      if (!std::isfinite(real[f].near_m[k]))
      {
        ++none;
        continue;
      }
      const double lo = real[f].near_m[k] - p.z, hi = real[f].far_m[k] - p.z;
      if (lo >= kSpanM)
      {
        ++far;
        continue;
      }
      if (hi <= -kSpanM)
        continue;  // something in front of the robot
      const int b_lo = std::max(0, static_cast<int>(std::floor((lo + kSpanM) / kBinM)) - 1);
      const int b_hi = std::min(kBins - 1, static_cast<int>(std::floor((hi + kSpanM) / kBinM)) + 1);
      ++cover[b_lo];
      --cover[b_hi + 1];
      if (lo > -kSpanM)
        ++nearest[static_cast<int>((lo + kSpanM) / kBinM)];
    }
  int covered[kBins];
  for (int b = 0, run = 0; b < kBins; ++b)
    covered[b] = (run += cover[b]);
  TemplateMatch best;
  int beyond = far;  // pixels whose nearest real depth is beyond bin b + 1
  for (int b = kBins - 1; b >= 0; --b)
  {
    const double score = covered[b] - beyond - 0.25 * none;
    if (score > best.score)
      best = {score, (b + 0.5) * kBinM - kSpanM};
    if (b + 1 < kBins)
      beyond += nearest[b + 1];
  }
  return best;
}
}  // namespace

std::vector<Eigen::Isometry3d> templateHypotheses(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                                  const std::vector<CalibrationFrame>& frames,
                                                  const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_guess,
                                                  int count)
{
  constexpr double kRollStepRad = 10.0 * M_PI / 180.0, kShiftStepM = 0.2;
  constexpr int kRolls = 3, kShifts = 1, kMaxTemplatePixels = 400;
  const CameraIntrinsics K = intrinsics.withPixelsOf(kSearchPixelRad);
  const int W = K.width, H = K.height;
  // The templates are rendered on a canvas three times the image, so the robot is whole in them even where it is
  // bigger than the camera's view.
  CameraIntrinsics canvas = K;
  canvas.width = 3 * W;
  canvas.height = 3 * H;
  canvas.cx += W;
  canvas.cy += H;
  const std::size_t F = frames.size();
  std::vector<DepthRange> real(F);
  std::vector<TriangleScene> scenes(F);
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // the robot's, in the guessed camera (then in the view's)
  for (std::size_t f = 0; f < F; ++f)
  {
    real[f] = depthRange(realDepthImage(*frames[f].cloud, K), W, H);
    scenes[f].addRobot(model, posed[f], MeshDetail::Coarse);
    centre += T_guess.inverse() * posed[f].bounds_base.center();
  }
  centre /= static_cast<double>(F);
  if (!(centre.z() > 0.1))
    return {};
  // The templates are seen from the guess turned about its centre until the robot's centre is on the optical axis.
  // Far off the axis, where a guess turned by 25 deg may put it, the robot's image is stretched by the perspective
  // and is unlike its image in the real view; on the axis it differs from that by the real view's smaller angle.
  Eigen::Isometry3d T_view = T_guess;
  T_view.linear() = T_guess.linear() * Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), centre).toRotationMatrix();
  centre = Eigen::Vector3d(0.0, 0.0, centre.norm());
  const Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  auto turnAndShift = [&](int roll, int shift) {
    Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
    delta.linear() = Eigen::AngleAxisd(roll * kRollStepRad, axis).toRotationMatrix();
    delta.translation() = shift * kShiftStepM * axis;
    return delta;
  };

  std::vector<RobotTemplate> templates;
  DepthImage render;
  for (int roll = -kRolls; roll <= kRolls; ++roll)
    for (int shift = -kShifts; shift <= kShifts; ++shift)
    {
      const Eigen::Isometry3d delta = turnAndShift(roll, shift);
      const Eigen::Vector3d c = delta.inverse() * centre;
      if (!(c.z() > 0.1))
        continue;  // moved past the robot
      const int Uc = static_cast<int>(std::lround(canvas.fx * c.x() / c.z() + canvas.cx));
      const int Vc = static_cast<int>(std::lround(canvas.fy * c.y() / c.z() + canvas.cy));
      RobotTemplate t{roll, shift, std::vector<std::vector<TemplatePixel>>(F)};
      for (std::size_t f = 0; f < F; ++f)
      {
        renderDepth(scenes[f], canvas, T_view * delta, true, render);
        const auto n = std::count_if(render.depth_m.begin(), render.depth_m.end(), [](float z) { return std::isfinite(z); });
        const int stride =
            std::max(1, static_cast<int>(std::ceil(std::sqrt(static_cast<double>(n) / kMaxTemplatePixels))));
        for (int V = 0; V < canvas.height; V += stride)
          for (int U = 0; U < canvas.width; U += stride)
          {
            const float z = render.depth_m[static_cast<std::size_t>(V) * canvas.width + U];
            if (std::isfinite(z))
              t.frames[f].push_back({U - Uc, V - Vc, z});
          }
      }
      templates.push_back(std::move(t));
    }

  // Every second pixel first, then the best places to the pixel.
  struct Place
  {
    TemplateMatch match;
    std::size_t t;
    int qu, qv;
  };
  std::vector<Place> places;
  for (std::size_t t = 0; t < templates.size(); ++t)
    for (int qv = 0; qv < H; qv += 2)
      for (int qu = 0; qu < W; qu += 2)
      {
        const TemplateMatch m = matchTemplate(templates[t], real, W, H, qu, qv);
        if (m.score > 0.0)
          places.push_back({m, t, qu, qv});
      }
  std::sort(places.begin(), places.end(), [](const Place& a, const Place& b) { return a.match.score > b.match.score; });
  std::vector<Place> taken;
  std::vector<Eigen::Isometry3d> out;
  for (Place p : places)
  {
    if (static_cast<int>(out.size()) >= count)
      break;
    const bool near_taken = std::any_of(taken.begin(), taken.end(), [&](const Place& o) {
      return std::abs(o.qu - p.qu) <= 4 && std::abs(o.qv - p.qv) <= 4 &&
             std::abs(templates[o.t].roll - templates[p.t].roll) <= 1;
    });
    if (near_taken)
      continue;
    taken.push_back(p);
    const Place coarse = p;
    for (int dv = -1; dv <= 1; ++dv)
      for (int du = -1; du <= 1; ++du)
      {
        const TemplateMatch m = matchTemplate(templates[coarse.t], real, W, H, coarse.qu + du, coarse.qv + dv);
        if (m.score > p.match.score)
          p = {m, coarse.t, coarse.qu + du, coarse.qv + dv};
      }
    // Turn the camera so the robot's centre moves to the matched pixel, and move it along that direction to the
    // matched depth.
    const Eigen::Isometry3d delta = turnAndShift(templates[p.t].roll, templates[p.t].shift);
    const Eigen::Vector3d c = (delta.inverse() * centre).normalized();
    const Eigen::Vector3d q = Eigen::Vector3d((p.qu - K.cx) / K.fx, (p.qv - K.cy) / K.fy, 1.0).normalized();
    Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
    turn.linear() = Eigen::Quaterniond::FromTwoVectors(q, c).toRotationMatrix();
    turn.translation() = -p.match.depth_m * c;
    // Not refined by the depth search: ICP's wide first stage takes it from here (a pattern search over the
    // renders costs more than it gains, and with a detailed mesh it cost hundreds of milliseconds).
    out.push_back(T_view * delta * turn);
  }
  return out;
}

}  // namespace virtual_sensor_calibration
