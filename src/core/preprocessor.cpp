#include "pipeline.h"
#include "virtual_sensor_calibration/core/camera_info.h"
#include "plane_model.h"

#include <pcl/features/normal_3d.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/uniform_sampling.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/sample_consensus/ransac.h>
#include <pcl/search/kdtree.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <utility>
#include <vector>

namespace virtual_sensor_calibration
{
namespace
{
constexpr double kSlabToleranceM = 0.001;

// The pixels of the crop box's projection, in square tiles of this many pixels.
constexpr int kTilePx = 16;

struct ImageTiles
{
  int column0 = 0, row0 = 0, columns = 0;  // the first tile's column and row, the tiles in a row
  std::vector<std::uint8_t> stride;        // each tile's step in pixels; 0 where no point is in the box
  std::size_t looked_at = 0;               // the pixels that the steps look at, at most
  // The first and last column of tile t (of a row) within [u0, u1].
  std::pair<int, int> span(int t, int u0, int u1) const
  {
    const int tile_u0 = (column0 + t) * kTilePx;
    return {std::max(u0, tile_u0), std::min(u1, tile_u0 + kTilePx - 1)};
  }
};

// Which pixels of an organized cloud are worth a look. A tile with no point in the box (grown by the slab's
// tolerance, so that none that PCL's crop box keeps is missed) is passed over. In the others, when `strided`,
// every k-th pixel along each axis is looked at, k being the number of pixels that a downsampling leaf spans at
// the tile's farthest point in the box, halved: every leaf still gets two pixels along each axis, and a near
// robot in a camera of many pixels costs about what it does in one of few.
ImageTiles strideTiles(const pcl::PointCloud<pcl::PointXYZ>& cloud, const CameraIntrinsics& K, double leaf_m,
                       bool strided, const Eigen::AlignedBox3d& box, const Eigen::Isometry3d& T_base_camera, int u0,
                       int v0, int u1, int v1, float z_lo, float z_hi)
{
  ImageTiles tiles;
  tiles.column0 = u0 / kTilePx;
  tiles.row0 = v0 / kTilePx;
  tiles.columns = u1 / kTilePx - tiles.column0 + 1;
  const int rows = v1 / kTilePx - tiles.row0 + 1;
  std::vector<float> farthest(static_cast<std::size_t>(tiles.columns) * rows, 0.0f);
  const Eigen::Isometry3f T = T_base_camera.cast<float>();
  const Eigen::Array3f lo = (box.min().array() - kSlabToleranceM).cast<float>();
  const Eigen::Array3f hi = (box.max().array() + kSlabToleranceM).cast<float>();
  const std::size_t W = cloud.width;
  for (int v = v0; v <= v1; ++v)
  {
    float* row = &farthest[static_cast<std::size_t>(v / kTilePx - tiles.row0) * tiles.columns];
    // Tile by tile, its farthest point so far held apart from the image it is compared with.
    for (int t = 0; t < tiles.columns; ++t)
    {
      const auto [first, last] = tiles.span(t, u0, u1);
      float far = row[t];
      const pcl::PointXYZ* p = &cloud[static_cast<std::size_t>(v) * W + static_cast<std::size_t>(first)];
      for (int u = first; u <= last; ++u, ++p)
      {
        if (!(p->z >= z_lo && p->z <= z_hi) || p->z <= far)  // outside the slab, NaN, or no farther than one found
          continue;
        const Eigen::Array3f b = (T * p->getVector3fMap()).array();
        if ((b >= lo).all() && (b <= hi).all())  // false for a non-finite coordinate
          far = p->z;
      }
      row[t] = far;
    }
  }
  const double f_px = std::min(K.fx, K.fy);
  tiles.stride.resize(farthest.size());
  for (std::size_t t = 0; t < farthest.size(); ++t)
  {
    if (!(farthest[t] > 0.0f))
      continue;
    const int k = strided ? std::max(1, std::min(8, static_cast<int>(std::floor(f_px * leaf_m / (2.0 * farthest[t])))))
                          : 1;
    tiles.stride[t] = static_cast<std::uint8_t>(k);
    const std::size_t side = static_cast<std::size_t>((kTilePx + k - 1) / k);
    tiles.looked_at += side * side;
  }
  return tiles;
}

template <typename PointT>
void downsample(const typename pcl::PointCloud<PointT>::ConstPtr& in, const pcl::IndicesPtr& indices,
                const PreprocessSettings& s, pcl::PointCloud<PointT>& out)
{
  if (s.downsample == Downsample::Voxel)
  {
    pcl::VoxelGrid<PointT> grid;
    grid.setInputCloud(in);
    if (indices)
      grid.setIndices(indices);
    grid.setLeafSize(static_cast<float>(s.voxel_leaf_m), static_cast<float>(s.voxel_leaf_m),
                     static_cast<float>(s.voxel_leaf_m));
    grid.filter(out);
  }
  else if (s.downsample == Downsample::Uniform)
  {
    pcl::UniformSampling<PointT> uniform;
    uniform.setInputCloud(in);
    if (indices)
      uniform.setIndices(indices);
    uniform.setRadiusSearch(s.voxel_leaf_m);
    uniform.filter(out);
  }
  else if (indices)
    pcl::copyPointCloud(*in, *indices, out);
  else
    out = *in;
}

Eigen::Vector4f homogeneous(const Eigen::Vector3d& v)
{
  return Eigen::Vector4f(static_cast<float>(v.x()), static_cast<float>(v.y()), static_cast<float>(v.z()), 1.0f);
}

// Removes the dominant plane roughly perpendicular to the base z axis that lies at or below the robot's base
// (the table), together with everything under it.
void removeTablePlane(pcl::PointCloud<pcl::PointXYZ>& cloud, const PreprocessSettings& s,
                      const Eigen::Isometry3d& T_base_camera)
{
  if (cloud.size() < 50)
    return;
  const Eigen::Vector3f up_camera = (T_base_camera.linear().transpose() * Eigen::Vector3d::UnitZ()).cast<float>();
  const pcl::PointCloud<pcl::PointXYZ>::ConstPtr input(&cloud, [](const pcl::PointCloud<pcl::PointXYZ>*) {});
  // What pcl::SACSegmentation does for SACMODEL_PERPENDICULAR_PLANE and SAC_RANSAC with optimized coefficients,
  // on the faster model of the same counts.
  // pcl::shared_ptr: boost's with PCL 1.10 (Ubuntu 20.04), std's from 1.11 on.
  const pcl::shared_ptr<TablePlaneModel> model(new TablePlaneModel(input));
  model->setAxis(up_camera);
  model->setEpsAngle(0.5);  // the estimate may be off by up to about 25 degrees
  pcl::RandomSampleConsensus<pcl::PointXYZ> ransac(model, s.plane_distance_m);
  ransac.setMaxIterations(100);
  if (!ransac.computeModel())
    return;
  pcl::Indices inliers;
  ransac.getInliers(inliers);
  Eigen::VectorXf found, coefficients;
  ransac.getModelCoefficients(found);
  model->optimizeModelCoefficients(inliers, found, coefficients);
  model->selectWithinDistance(coefficients, s.plane_distance_m, inliers);
  if (inliers.size() < std::max<std::size_t>(30, cloud.size() / 10) || coefficients.size() != 4)
    return;
  Eigen::Vector3f n = coefficients.head<3>();
  float d = coefficients[3];
  const float len = n.norm();
  if (!(len > 1e-6f))
    return;
  n /= len;
  d /= len;
  if (n.dot(up_camera) < 0.0f)
    n = -n, d = -d;
  // The table is the lowest large structure: a plane with much of the cloud below it cuts through the robot
  // or the clutter instead.
  std::size_t below = 0;
  for (const auto& p : cloud)
    below += n.dot(p.getVector3fMap()) + d < -3.0f * static_cast<float>(s.plane_distance_m);
  if (below > cloud.size() / 10)
    return;
  pcl::PointCloud<pcl::PointXYZ> kept;
  kept.reserve(cloud.size());
  const float keep_above = static_cast<float>(s.plane_distance_m);
  for (const auto& p : cloud)
    if (n.dot(p.getVector3fMap()) + d > keep_above)
      kept.push_back(p);
  cloud.swap(kept);
}

// Normals of points of an organized cloud from its image neighbours: the point is projected to its pixel and
// the cross product of the horizontal and vertical differences `step` pixels apart gives the normal, turned
// towards the camera. NaN where the neighbourhood has holes or a depth jump.
void imageNormals(const pcl::PointCloud<pcl::PointXYZ>& organized, const CameraIntrinsics& K,
                  const pcl::PointCloud<pcl::PointXYZ>& points, pcl::PointCloud<pcl::Normal>& normals)
{
  const float nan = std::numeric_limits<float>::quiet_NaN();
  normals.resize(points.size());
  const int W = static_cast<int>(organized.width), H = static_cast<int>(organized.height);
  auto at = [&](int u, int v) -> const pcl::PointXYZ* {
    if (u < 0 || v < 0 || u >= W || v >= H)
      return nullptr;
    const pcl::PointXYZ& p = organized[static_cast<std::size_t>(v) * W + u];
    return std::isfinite(p.z) ? &p : nullptr;
  };
  for (std::size_t i = 0; i < points.size(); ++i)
  {
    pcl::Normal& n = normals[i];
    n.normal_x = n.normal_y = n.normal_z = n.curvature = nan;
    const auto& p = points[i];
    int u, v;
    if (!K.pixelOf<double>(p.x, p.y, p.z, u, v))
      continue;
    // A step that spans about 1.5 cm on the surface, at least 2 pixels.
    const int step = std::max(2, static_cast<int>(std::lround(0.0075 * K.fx / p.z)));
    const pcl::PointXYZ *l = at(u - step, v), *r = at(u + step, v), *t = at(u, v - step), *b = at(u, v + step);
    if (!l || !r || !t || !b)
      continue;
    const float jump = 0.03f + 0.02f * p.z;
    if (std::abs(l->z - r->z) > jump || std::abs(t->z - b->z) > jump || std::abs(l->z - p.z) > jump ||
        std::abs(t->z - p.z) > jump)
      continue;
    Eigen::Vector3f normal = (r->getVector3fMap() - l->getVector3fMap()).cross(b->getVector3fMap() - t->getVector3fMap());
    const float len = normal.norm();
    if (!(len > 1e-12f))
      continue;
    normal /= len;
    if (normal.dot(p.getVector3fMap()) > 0.0f)
      normal = -normal;
    n.normal_x = normal.x();
    n.normal_y = normal.y();
    n.normal_z = normal.z();
    n.curvature = 0.0f;
  }
}
}  // namespace

int preprocessReal(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, const PreprocessSettings& s,
                   const CameraIntrinsics& K, const Eigen::AlignedBox3d& robot_box_base, double margin_m,
                   const Eigen::Isometry3d& T_base_camera, float label, RegCloud& out,
                   pcl::PointCloud<pcl::PointXYZ>* cropped)
{
  out.clear();
  if (robot_box_base.isEmpty())
    return 0;
  const Eigen::AlignedBox3d box(robot_box_base.min() - Eigen::Vector3d::Constant(margin_m),
                                robot_box_base.max() + Eigen::Vector3d::Constant(margin_m));
  // An organized cloud of the camera's size is an image: only the pixels inside the projection of the crop
  // box need a look, and neighbouring pixels give each point's normal.
  const bool image = isImageOf(*cloud, K);
  int u0 = 0, v0 = 0, u1 = static_cast<int>(cloud->width) - 1, v1 = static_cast<int>(cloud->height) - 1;
  // The box's depth range seen from the camera (the range of its corners): a pixel outside it is outside the box.
  float z_lo = -std::numeric_limits<float>::infinity(), z_hi = std::numeric_limits<float>::infinity();
  bool all_in_front = false;
  if (image)
  {
    double z_near = std::numeric_limits<double>::infinity(), z_far = 0.0;
    const Eigen::Isometry3d T_camera_base = T_base_camera.inverse();
    double umin = 1e9, umax = -1e9, vmin = 1e9, vmax = -1e9;
    all_in_front = true;
    for (int c = 0; c < 8; ++c)
    {
      const Eigen::Vector3d p = T_camera_base * box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(c));
      if (p.z() < 0.05)
      {
        all_in_front = false;
        break;
      }
      const double u = K.fx * p.x() / p.z() + K.cx, v = K.fy * p.y() / p.z() + K.cy;
      umin = std::min(umin, u), umax = std::max(umax, u), vmin = std::min(vmin, v), vmax = std::max(vmax, v);
      z_near = std::min(z_near, p.z());
      z_far = std::max(z_far, p.z());
    }
    if (all_in_front)
    {
      u0 = std::max(u0, static_cast<int>(std::floor(umin)));
      u1 = std::min(u1, static_cast<int>(std::ceil(umax)));
      v0 = std::max(v0, static_cast<int>(std::floor(vmin)));
      v1 = std::min(v1, static_cast<int>(std::ceil(vmax)));
      z_lo = static_cast<float>(z_near - kSlabToleranceM);  // room for the crop box's float arithmetic
      z_hi = static_cast<float>(z_far + kSlabToleranceM);
    }
  }
  // The finite points in range, copied in the cloud's order: the crop box and the voxel grid then work on these
  // alone (PCL's crop box sizes its output to its whole input cloud, which for a large image is most of the work).
  pcl::PointCloud<pcl::PointXYZ>::Ptr valid(new pcl::PointCloud<pcl::PointXYZ>);
  pcl::Indices valid_index;  // each one's index in the cloud, for the uniform sampling (below)
  std::vector<std::uint8_t> valid_stride;  // each one's tile step (an image only): it stands for step x step pixels
  const bool keep_index = s.downsample == Downsample::Uniform;
  const float min_sq = static_cast<float>(s.min_range_m * s.min_range_m);
  const float max_sq = static_cast<float>(s.max_range_m * s.max_range_m);
  auto consider = [&](std::size_t i) {
    const auto& p = (*cloud)[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      return false;
    const float r2 = p.x * p.x + p.y * p.y + p.z * p.z;
    if (r2 < min_sq || r2 > max_sq)
      return false;
    valid->push_back(p);
    if (keep_index)
      valid_index.push_back(static_cast<int>(i));
    return true;
  };
  if (!image)
    for (std::size_t i = 0; i < cloud->size(); ++i)
      consider(i);
  else if (u1 >= u0 && v1 >= v0)
  {
    const ImageTiles tiles = strideTiles(*cloud, K, s.voxel_leaf_m, all_in_front && s.downsample != Downsample::None,
                                         box, T_base_camera, u0, v0, u1, v1, z_lo, z_hi);
    const std::size_t W = cloud->width;
    valid->reserve(tiles.looked_at);
    valid_stride.reserve(tiles.looked_at);
    if (keep_index)
      valid_index.reserve(tiles.looked_at);
    for (int v = v0; v <= v1; ++v)
      for (int tu = 0; tu < tiles.columns; ++tu)
      {
        const int k = tiles.stride[static_cast<std::size_t>((v / kTilePx - tiles.row0) * tiles.columns + tu)];
        if (k == 0 || v % k != 0)
          continue;  // no point of the box in the tile, or a row between the ones looked at
        const auto [first, last] = tiles.span(tu, u0, u1);
        for (int u = (first + k - 1) / k * k; u <= last; u += k)
        {
          const float z = (*cloud)[static_cast<std::size_t>(v) * W + u].z;
          if (z >= z_lo && z <= z_hi &&  // also false for NaN
              (s.edge_radius_px <= 0 || !atDepthEdge(*cloud, u, v, s.edge_radius_px, s.edge_jump_fraction)) &&
              consider(static_cast<std::size_t>(v) * W + u))
            valid_stride.push_back(static_cast<std::uint8_t>(k));
        }
      }
  }
  valid->width = static_cast<std::uint32_t>(valid->size());
  valid->height = 1;
  valid->is_dense = true;
  valid->header = cloud->header;
  valid->sensor_origin_ = cloud->sensor_origin_;
  valid->sensor_orientation_ = cloud->sensor_orientation_;

  pcl::IndicesPtr inside(new pcl::Indices);
  pcl::CropBox<pcl::PointXYZ> crop;
  crop.setInputCloud(valid);
  crop.setMin(homogeneous(box.min()));
  crop.setMax(homogeneous(box.max()));
  crop.setTransform(Eigen::Affine3f(T_base_camera.cast<float>().matrix()));
  crop.filter(*inside);
  if (cropped)
    pcl::copyPointCloud(*valid, *inside, *cropped);
  if (inside->empty())
    return 0;
  int cropped_count = 0;  // the pixels they stand for
  if (valid_stride.empty())
    cropped_count = static_cast<int>(inside->size());
  else
    for (const int k : *inside)
      cropped_count += valid_stride[static_cast<std::size_t>(k)] * valid_stride[static_cast<std::size_t>(k)];

  pcl::PointCloud<pcl::PointXYZ>::Ptr reduced(new pcl::PointCloud<pcl::PointXYZ>);
  if (keep_index)
  {
    // PCL's uniform sampling orders its leaves by a grid over its whole input cloud: given the cloud itself, with the
    // points' own indices, it keeps them in the order it always did.
    pcl::IndicesPtr inside_cloud(new pcl::Indices);
    inside_cloud->reserve(inside->size());
    for (const int k : *inside)
      inside_cloud->push_back(valid_index[static_cast<std::size_t>(k)]);
    downsample<pcl::PointXYZ>(cloud, inside_cloud, s, *reduced);
  }
  else
    downsample<pcl::PointXYZ>(valid, inside, s, *reduced);
  if (s.remove_table_plane)
    removeTablePlane(*reduced, s, T_base_camera);
  if (s.outlier_removal && reduced->size() > static_cast<std::size_t>(s.outlier_mean_k))
  {
    pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
    sor.setInputCloud(reduced);
    sor.setMeanK(s.outlier_mean_k);
    sor.setStddevMulThresh(s.outlier_stddev);
    pcl::PointCloud<pcl::PointXYZ>::Ptr kept(new pcl::PointCloud<pcl::PointXYZ>);
    sor.filter(*kept);
    reduced = kept;
  }
  // A random subsample (fixed seed, so runs repeat) keeps the ICP cost bounded whatever the distance to the
  // camera; a fixed stride over the voxel order would keep stripes.
  if (s.max_points > 0 && reduced->size() > static_cast<std::size_t>(s.max_points))
  {
    std::mt19937 rng(12345);
    auto& pts = reduced->points;
    for (int i = 0; i < s.max_points; ++i)
      std::swap(pts[i], pts[i + std::uniform_int_distribution<std::size_t>(0, pts.size() - 1 - i)(rng)]);
    pts.resize(static_cast<std::size_t>(s.max_points));
    reduced->width = static_cast<std::uint32_t>(pts.size());
    reduced->height = 1;
  }
  if (reduced->size() < 3)
    return cropped_count;

  pcl::PointCloud<pcl::Normal> normals;
  if (image)
    imageNormals(*cloud, K, *reduced, normals);
  else
  {
    pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
    ne.setInputCloud(reduced);
    ne.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>(false)));
    ne.setKSearch(10);
    ne.setViewPoint(0.0f, 0.0f, 0.0f);  // the camera
    ne.compute(normals);
  }

  out.reserve(reduced->size());
  for (std::size_t i = 0; i < reduced->size(); ++i)
  {
    const auto& n = normals[i];
    if (!std::isfinite(n.normal_x) || !std::isfinite(n.normal_y) || !std::isfinite(n.normal_z))
      continue;
    RegPoint p;
    p.x = (*reduced)[i].x;
    p.y = (*reduced)[i].y;
    p.z = (*reduced)[i].z;
    p.intensity = label;
    p.normal_x = n.normal_x;
    p.normal_y = n.normal_y;
    p.normal_z = n.normal_z;
    p.curvature = 0.0f;
    out.push_back(p);
  }
  return cropped_count;
}

void preprocessVirtual(const VirtualScan& scan, const PreprocessSettings& s, const Eigen::AlignedBox3d& robot_box_base,
                       double margin_m, const Eigen::Vector3d& camera_base, float label, RegCloud& out)
{
  out.clear();
  pcl::PointCloud<pcl::PointNormal>::Ptr points(new pcl::PointCloud<pcl::PointNormal>(scan.points));
  pcl::IndicesPtr box(new pcl::Indices);
  pcl::CropBox<pcl::PointNormal> crop;
  crop.setInputCloud(points);
  crop.setMin(homogeneous(robot_box_base.min() - Eigen::Vector3d::Constant(margin_m)));
  crop.setMax(homogeneous(robot_box_base.max() + Eigen::Vector3d::Constant(margin_m)));
  crop.filter(*box);
  // The sensor's range window, as for the real points (preprocessReal).
  const Eigen::Vector3f camera = camera_base.cast<float>();
  const float min_sq = static_cast<float>(s.min_range_m * s.min_range_m);
  const float max_sq = static_cast<float>(s.max_range_m * s.max_range_m);
  pcl::IndicesPtr inside(new pcl::Indices);
  inside->reserve(box->size());
  for (const auto i : *box)
  {
    const float range_sq = ((*points)[static_cast<std::size_t>(i)].getVector3fMap() - camera).squaredNorm();
    if (range_sq >= min_sq && range_sq <= max_sq)
      inside->push_back(i);
  }
  pcl::PointCloud<pcl::PointNormal> reduced;
  downsample<pcl::PointNormal>(points, inside, s, reduced);
  out.reserve(reduced.size());
  for (const auto& q : reduced)
  {
    Eigen::Vector3f n(q.normal_x, q.normal_y, q.normal_z);
    const float len = n.norm();
    if (!(len > 1e-6f))
      continue;  // opposite normals averaged away in a voxel
    n /= len;
    RegPoint p;
    p.x = q.x;
    p.y = q.y;
    p.z = q.z;
    p.intensity = label;
    p.normal_x = n.x();
    p.normal_y = n.y();
    p.normal_z = n.z();
    p.curvature = 0.0f;
    out.push_back(p);
  }
}

}  // namespace virtual_sensor_calibration
