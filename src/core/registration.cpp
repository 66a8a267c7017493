#include "pipeline.h"

#include "labelled_representation.h"
#include "normal_angle_rejector.h"
#include "parallel_correspondences.h"
#include "labelled_kd_search.h"

#include <pcl/registration/correspondence_rejection_trimmed.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_point_to_plane_lls.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <cstdio>
#include <utility>

namespace virtual_sensor_calibration
{
namespace
{

// Delegates to an inner estimator and refuses a non-finite step (a degenerate system), so ICP stops there
// instead of carrying NaN into its search.
class GuardedEstimation : public pcl::registration::TransformationEstimation<RegPoint, RegPoint>
{
public:
  using Base = pcl::registration::TransformationEstimation<RegPoint, RegPoint>;
  explicit GuardedEstimation(Base::Ptr inner) : inner_(std::move(inner)) {}

  void estimateRigidTransformation(const RegCloud& src, const RegCloud& tgt, Matrix4& T) const override
  {
    inner_->estimateRigidTransformation(src, tgt, T);
    guard(T);
  }
  void estimateRigidTransformation(const RegCloud& src, const pcl::Indices& is, const RegCloud& tgt,
                                   Matrix4& T) const override
  {
    inner_->estimateRigidTransformation(src, is, tgt, T);
    guard(T);
  }
  void estimateRigidTransformation(const RegCloud& src, const pcl::Indices& is, const RegCloud& tgt,
                                   const pcl::Indices& it, Matrix4& T) const override
  {
    inner_->estimateRigidTransformation(src, is, tgt, it, T);
    guard(T);
  }
  void estimateRigidTransformation(const RegCloud& src, const RegCloud& tgt, const pcl::Correspondences& c,
                                   Matrix4& T) const override
  {
    if (c.size() < 12)
    {
      T.setIdentity();
      return;
    }
    inner_->estimateRigidTransformation(src, tgt, c, T);
    guard(T);
  }

private:
  static void guard(Matrix4& T)
  {
    if (!T.allFinite())
      T.setIdentity();
  }
  Base::Ptr inner_;
};

// The labelled KD-trees' search is bounded by the radius set per query distance; PCL's kd-tree needs nothing.
void setSearchRadius(RegTree& tree, double radius_m)
{
  if (auto* search = dynamic_cast<LabelledKdSearch*>(&tree))
    search->setSearchRadius(radius_m);
}
}  // namespace

namespace
{
LabelledSearchFactory& searchFactory()
{
  static LabelledSearchFactory factory;
  return factory;
}
}  // namespace

void setLabelledSearchFactory(LabelledSearchFactory factory)
{
  searchFactory() = std::move(factory);
}

RegTree::Ptr makeLabelledTree(const RegCloud::ConstPtr& target, double epsilon, bool grid)
{
  if (grid && searchFactory())
    return searchFactory()(target);
  if (grid)
  {
    RegTree::Ptr search(new LabelledKdSearch());
    search->setInputCloud(target);
    return search;
  }
  RegTree::Ptr tree(new RegTree(false));
  tree->setEpsilon(static_cast<float>(epsilon));
  tree->setPointRepresentation(pcl::PointRepresentation<RegPoint>::ConstPtr(new LabelledRepresentation));
  tree->setInputCloud(target);
  return tree;
}

AlignOutcome alignIcp(const RegCloud::ConstPtr& source_camera, const RegCloud::ConstPtr& target_base,
                      const RegTree::Ptr& target_tree, const Eigen::Isometry3d& T_init,
                      const RegistrationSettings& s, const std::vector<double>& schedule_m)
{
  AlignOutcome outcome;
  outcome.T_base_camera = T_init;
  if (source_camera->size() < 10 || target_base->size() < 10)
    return outcome;

  pcl::IterativeClosestPoint<RegPoint, RegPoint> icp;
  // The package's own search answers on both threads; the paper's pipeline (PCL's kd-tree, as the method was
  // published) searches on one.
  const ParallelCorrespondenceEstimation::Ptr estimation(
      new ParallelCorrespondenceEstimation(s.grid_search ? threadCount(s.threads) : 1));
  icp.setCorrespondenceEstimation(estimation);
  icp.setInputSource(source_camera);
  icp.setInputTarget(target_base);
  icp.setSearchMethodTarget(target_tree, true);
  const GuardedEstimation::Base::Ptr point_to_plane(new GuardedEstimation(
      GuardedEstimation::Base::Ptr(new pcl::registration::TransformationEstimationPointToPlaneLLS<RegPoint, RegPoint>)));
  const GuardedEstimation::Base::Ptr point_to_point(new GuardedEstimation(
      GuardedEstimation::Base::Ptr(new pcl::registration::TransformationEstimationSVD<RegPoint, RegPoint>)));
  if (s.max_normal_angle_rad > 0.0)
    icp.addCorrespondenceRejector(pcl::registration::CorrespondenceRejector::Ptr(
        new NormalAngleRejector(estimation, std::cos(s.max_normal_angle_rad))));
  if (s.trim_ratio < 1.0)
  {
    pcl::registration::CorrespondenceRejectorTrimmed::Ptr trimmed(new pcl::registration::CorrespondenceRejectorTrimmed);
    trimmed->setOverlapRatio(static_cast<float>(s.trim_ratio));
    trimmed->setMinCorrespondences(10);
    icp.addCorrespondenceRejector(trimmed);
  }
  icp.setMaximumIterations(s.max_iterations_per_stage);
  icp.setTransformationEpsilon(s.transformation_epsilon);
  icp.setTransformationRotationEpsilon(1.0 - 1e-9);
  icp.setEuclideanFitnessEpsilon(1e-12);

  Eigen::Matrix4f T = T_init.matrix().cast<float>();
  RegCloud aligned;
  for (double distance : schedule_m)
  {
    // Point-to-plane's small-angle linearisation is trusted only once the correspondences are close; wide
    // stages use point-to-point.
    const bool plane = s.method == IcpMethod::PointToPlane && distance <= s.point_to_plane_below_m;
    if (plane)
      icp.setTransformationEstimation(point_to_plane);
    else
      icp.setTransformationEstimation(point_to_point);
    icp.setMaxCorrespondenceDistance(distance);
    setSearchRadius(*target_tree, distance);
    icp.align(aligned, T);
    outcome.iterations += icp.nr_iterations_;
    if (!icp.getFinalTransformation().allFinite())
      return outcome;
    T = icp.getFinalTransformation();
  }
  Eigen::Isometry3d result(T.cast<double>());
  // Re-orthonormalise the float product.
  result.linear() = Eigen::Quaterniond(result.linear()).normalized().toRotationMatrix();
  outcome.T_base_camera = result;
  if (!schedule_m.empty())
  {
    // The fitness score counts neighbours whose squared distance is below its argument.
    setSearchRadius(*target_tree, std::sqrt(schedule_m.back()));
    outcome.fitness = icp.getFitnessScore(schedule_m.back());
  }
  outcome.ok = true;
  return outcome;
}

FitStatistics evaluateFit(const RegCloud& source_camera, const RegCloud::ConstPtr& target_base,
                          const RegTree::Ptr& target_tree, const Eigen::Isometry3d& T_base_camera,
                          const QualitySettings& q, double gate_m, bool coverage_and_information)
{
  FitStatistics st;
  st.points = static_cast<int>(source_camera.size());
  if (source_camera.empty() || !target_base || target_base->empty())
    return st;
  const Eigen::Isometry3f T = T_base_camera.cast<float>();
  const double tau = q.inlier_distance_m;
  setSearchRadius(*target_tree, gate_m);
  std::vector<int> index(1);
  std::vector<float> dist_sq(1);
  SearchIndices near;
  std::vector<float> near_sq;
  std::vector<char> target_hit(coverage_and_information ? target_base->size() : 0, 0);
  double sum_sq = 0.0, cost = 0.0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> inlier_points, inlier_normals;
  for (const auto& sp : source_camera)
  {
    RegPoint p = sp;
    p.getVector3fMap() = T * sp.getVector3fMap();
    if (target_tree->nearestKSearch(p, 1, index, dist_sq) < 1 || dist_sq[0] > gate_m * gate_m)
    {
      cost += tau * tau;
      continue;
    }
    const RegPoint& t = (*target_base)[index[0]];
    const Eigen::Vector3d n = t.getNormalVector3fMap().cast<double>();
    const double r = std::abs(n.dot((p.getVector3fMap() - t.getVector3fMap()).cast<double>()));
    cost += std::min(r, tau) * std::min(r, tau);
    if (r <= tau)
    {
      ++st.inliers;
      sum_sq += r * r;
      if (!coverage_and_information)
        continue;
      // Every virtual point within the inlier distance is matched, not only the nearest: the coverage is then
      // a fraction of the visible surface whatever the two clouds' densities (a camera of 4x the pixels renders
      // a denser virtual scan than the real points that are kept).
      target_hit[index[0]] = 1;
      if (target_tree->radiusSearch(p, tau, near, near_sq) > 0)
        for (const auto i : near)
          target_hit[static_cast<std::size_t>(i)] = 1;
      inlier_points.push_back(p.getVector3fMap().cast<double>());
      inlier_normals.push_back(n);
      centroid += inlier_points.back();
    }
  }
  st.truncated_cost = cost / static_cast<double>(st.points);
  if (st.inliers > 0)
    st.rmse_m = std::sqrt(sum_sq / st.inliers);
  if (!coverage_and_information)
    return st;
  if (st.inliers > 0)
  {
    centroid /= st.inliers;
    double radius_sq = 0.0;
    for (const auto& p : inlier_points)
      radius_sq += (p - centroid).squaredNorm();
    const double radius = std::max(1e-3, std::sqrt(radius_sq / st.inliers));
    for (std::size_t i = 0; i < inlier_points.size(); ++i)
    {
      Eigen::Matrix<double, 6, 1> J;
      J.head<3>() = (inlier_points[i] - centroid).cross(inlier_normals[i]) / radius;
      J.tail<3>() = inlier_normals[i];
      st.information += J * J.transpose();
    }
    st.information /= st.inliers;
  }
  // Coverage: virtual points within the inlier distance of an inlier; a voxel of the virtual cloud counts once.
  int hit = 0;
  for (char h : target_hit)
    hit += h;
  st.coverage = static_cast<double>(hit) / static_cast<double>(target_base->size());
  return st;
}

Observability analyseObservability(const Eigen::Matrix<double, 6, 6>& information, double weak_ratio)
{
  Observability o;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> solver(information);
  if (solver.info() != Eigen::Success)
    return o;
  for (int i = 0; i < 6; ++i)
    o.eigenvalues[i] = solver.eigenvalues()(i);
  const double largest = o.eigenvalues[5];
  o.ratio = largest > 0.0 ? std::max(0.0, o.eigenvalues[0]) / largest : 0.0;
  o.weak = o.ratio < weak_ratio;
  const Eigen::Matrix<double, 6, 1> v = solver.eigenvectors().col(0);
  const bool rotation = v.head<3>().norm() >= v.tail<3>().norm();
  Eigen::Vector3d axis = rotation ? v.head<3>() : v.tail<3>();
  axis.normalize();
  // A direction and its opposite are the same weakness: show the one with the largest positive component.
  int largest_component = 0;
  axis.cwiseAbs().maxCoeff(&largest_component);
  if (axis(largest_component) < 0)
    axis = -axis;
  char buf[128];
  std::snprintf(buf, sizeof(buf), "%s base axis (%.2f, %.2f, %.2f)", rotation ? "rotation about" : "translation along",
                axis.x(), axis.y(), axis.z());
  o.weak_direction = buf;
  return o;
}

}  // namespace virtual_sensor_calibration
