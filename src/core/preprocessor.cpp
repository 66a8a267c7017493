#include "pipeline.h"

#include <pcl/features/normal_3d.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/uniform_sampling.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <cmath>

namespace virtual_sensor_calibration
{
namespace
{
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

// Removes the dominant plane roughly perpendicular to the base z axis lying at or below the robot's base.
void removeTablePlane(pcl::PointCloud<pcl::PointXYZ>& cloud, const PreprocessSettings& s,
                      const Eigen::Isometry3d& T_base_camera)
{
  if (cloud.size() < 50)
    return;
  const Eigen::Vector3f up_camera = (T_base_camera.linear().transpose() * Eigen::Vector3d::UnitZ()).cast<float>();
  pcl::SACSegmentation<pcl::PointXYZ> seg;
  seg.setOptimizeCoefficients(false);
  seg.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
  seg.setMethodType(pcl::SAC_RANSAC);
  seg.setAxis(up_camera);
  seg.setEpsAngle(0.5);  // the estimate may be off by up to about 25 degrees
  seg.setDistanceThreshold(s.plane_distance_m);
  seg.setMaxIterations(60);
  seg.setInputCloud(cloud.makeShared());
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coefficients;
  seg.segment(inliers, coefficients);
  if (inliers.indices.size() < std::max<std::size_t>(30, cloud.size() / 10))
    return;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int i : inliers.indices)
    centroid += cloud[i].getVector3fMap().cast<double>();
  centroid /= static_cast<double>(inliers.indices.size());
  if ((T_base_camera * centroid).z() > 0.05)
    return;  // a plane above the base is part of the robot or of the clutter, not the table
  pcl::PointIndices::Ptr remove(new pcl::PointIndices(inliers));
  pcl::ExtractIndices<pcl::PointXYZ> extract;
  extract.setInputCloud(cloud.makeShared());
  extract.setIndices(remove);
  extract.setNegative(true);
  pcl::PointCloud<pcl::PointXYZ> kept;
  extract.filter(kept);
  cloud.swap(kept);
}
}  // namespace

int preprocessReal(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, const PreprocessSettings& s,
                   const Eigen::AlignedBox3d& robot_box_base, double margin_m, const Eigen::Isometry3d& T_base_camera,
                   float label, RegCloud& out, pcl::PointCloud<pcl::PointXYZ>* cropped)
{
  out.clear();
  // Finite and in range: a pass over the organized cloud that makes indices, not a copy.
  pcl::IndicesPtr valid(new pcl::Indices);
  valid->reserve(cloud->size() / 2);
  const float min_sq = static_cast<float>(s.min_range_m * s.min_range_m);
  const float max_sq = static_cast<float>(s.max_range_m * s.max_range_m);
  for (std::size_t i = 0; i < cloud->size(); ++i)
  {
    const auto& p = (*cloud)[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      continue;
    const float r2 = p.x * p.x + p.y * p.y + p.z * p.z;
    if (r2 >= min_sq && r2 <= max_sq)
      valid->push_back(static_cast<int>(i));
  }
  if (robot_box_base.isEmpty())
    return 0;

  pcl::IndicesPtr inside(new pcl::Indices);
  pcl::CropBox<pcl::PointXYZ> crop;
  crop.setInputCloud(cloud);
  crop.setIndices(valid);
  crop.setMin(homogeneous(robot_box_base.min() - Eigen::Vector3d::Constant(margin_m)));
  crop.setMax(homogeneous(robot_box_base.max() + Eigen::Vector3d::Constant(margin_m)));
  crop.setTransform(Eigen::Affine3f(T_base_camera.cast<float>().matrix()));
  crop.filter(*inside);
  if (cropped)
    pcl::copyPointCloud(*cloud, *inside, *cropped);
  const int cropped_count = static_cast<int>(inside->size());
  if (inside->empty())
    return 0;

  pcl::PointCloud<pcl::PointXYZ>::Ptr reduced(new pcl::PointCloud<pcl::PointXYZ>);
  downsample<pcl::PointXYZ>(cloud, inside, s, *reduced);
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
  if (reduced->size() < 3)
    return cropped_count;

  pcl::PointCloud<pcl::Normal> normals;
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(reduced);
  ne.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>(false)));
  ne.setKSearch(10);
  ne.setViewPoint(0.0f, 0.0f, 0.0f);  // the camera
  ne.compute(normals);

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
    p.curvature = n.curvature;
    out.push_back(p);
  }
  return cropped_count;
}

void preprocessVirtual(const VirtualScan& scan, const PreprocessSettings& s, const Eigen::AlignedBox3d& robot_box_base,
                       double margin_m, float label, RegCloud& out)
{
  out.clear();
  pcl::PointCloud<pcl::PointNormal>::Ptr points(new pcl::PointCloud<pcl::PointNormal>(scan.points));
  pcl::IndicesPtr inside(new pcl::Indices);
  pcl::CropBox<pcl::PointNormal> crop;
  crop.setInputCloud(points);
  crop.setMin(homogeneous(robot_box_base.min() - Eigen::Vector3d::Constant(margin_m)));
  crop.setMax(homogeneous(robot_box_base.max() + Eigen::Vector3d::Constant(margin_m)));
  crop.filter(*inside);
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
