// Internal building blocks of the calibrator (not installed): preprocessing, the ICP engine, and the
// coarse search over start hypotheses. Registration clouds are pcl::PointXYZINormal whose `intensity`
// holds the frame index, so several frames share one ICP problem without mixing correspondences.
#pragma once

#include "virtual_sensor_calibration/core/calibrator.h"

#include <pcl/search/kdtree.h>

#include <vector>

namespace virtual_sensor_calibration
{
using RegPoint = pcl::PointXYZINormal;
using RegCloud = pcl::PointCloud<RegPoint>;
using RegTree = pcl::search::KdTree<RegPoint>;

/// The real cloud of one frame, cropped around the robot seen through T_base_camera (box in the base frame
/// grown by margin_m), downsampled, table removed, with normals; camera frame, `intensity` = label.
/// Returns the number of points that passed the crop (before downsampling; in an image looked at every k-th
/// pixel, where a downsampling leaf spans many pixels, each counts for the k x k it stands for).
int preprocessReal(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, const PreprocessSettings& settings,
                   const CameraIntrinsics& intrinsics, const Eigen::AlignedBox3d& robot_box_base, double margin_m, const Eigen::Isometry3d& T_base_camera,
                   float label, RegCloud& out, pcl::PointCloud<pcl::PointXYZ>* cropped = nullptr);

/// The virtual scan given the same crop and downsampling, base frame, `intensity` = label. Like the real points, the
/// virtual ones nearer to the camera (at camera_base) than min_range_m or farther than max_range_m are left out: the
/// sensor cannot see them, so the real cloud never covers them.
void preprocessVirtual(const VirtualScan& scan, const PreprocessSettings& settings, const Eigen::AlignedBox3d& robot_box_base,
                       double margin_m, const Eigen::Vector3d& camera_base, float label, RegCloud& out);

/// A search tree over a labelled target: points of different labels are never neighbours.
/// `grid` (the setting `grid_search`): the package's KD-trees, one per label, bounded by the radius each query needs
/// (see labelled_kd_search.h), else PCL's 4-D labelled kd-tree; `epsilon` > 0 makes the latter's search
/// approximate (within a factor 1 + epsilon of the nearest).
RegTree::Ptr makeLabelledTree(const RegCloud::ConstPtr& target, double epsilon, bool grid);

/// For measuring the search on the registration's own clouds and queries (bench --search-timing): when set,
/// makeLabelledTree(target, epsilon, true) returns factory(target) instead of its own search. Empty (unset) by
/// default; set it only while no calibration runs.
using LabelledSearchFactory = std::function<RegTree::Ptr(const RegCloud::ConstPtr& target)>;
void setLabelledSearchFactory(LabelledSearchFactory factory);

/// An unknown beyond the pose is estimated only where the frames tell it to half its prior's sigma or better (a
/// quarter of the prior's variance): the frames then carry at least four times the prior's information.
constexpr double kObservedVarianceRatio = 0.25;

struct AlignOutcome
{
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  int iterations = 0;
  double fitness = 0.0;
  bool ok = false;
};

/// pcl::IterativeClosestPoint over the coarse-to-fine schedule, from T_init; the target tree is built once
/// by the caller and reused by every stage.
AlignOutcome alignIcp(const RegCloud::ConstPtr& source_camera, const RegCloud::ConstPtr& target_base,
                      const RegTree::Ptr& target_tree, const Eigen::Isometry3d& T_init,
                      const RegistrationSettings& settings, const std::vector<double>& schedule_m);

struct FitStatistics
{
  int points = 0;   ///< source points evaluated
  int inliers = 0;  ///< within inlier_distance_m of the virtual surface
  double rmse_m = 0.0;  ///< point-to-plane residual of the inliers
  double truncated_cost = 0.0;  ///< mean of min(residual, inlier_distance)^2 over all points
  double coverage = 0.0;  ///< fraction of virtual points with a real point near them
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
};

/// The fit of the real points, seen through T_base_camera, to the virtual ones. Without `coverage_and_information`
/// the statistics leave out the coverage and the information matrix (0), which need the most searches.
FitStatistics evaluateFit(const RegCloud& source_camera, const RegCloud::ConstPtr& target_base,
                          const RegTree::Ptr& target_tree, const Eigen::Isometry3d& T_base_camera,
                          const QualitySettings& quality, double gate_m, bool coverage_and_information = true);

Observability analyseObservability(const Eigen::Matrix<double, 6, 6>& information, double weak_ratio);

/// How well a render of the robot from T_base_camera agrees with the real depth images, independently of ICP:
/// the fraction of the robot's pixels where the real depth matches (within tolerance_m), and where the camera sees
/// through the virtual robot (a confident wrong pose shows up here).
struct DepthAgreement
{
  double match_ratio = 0.0;
  double see_through_ratio = 0.0;
};
/// The robot's pixels nearer to the camera than min_range_m or farther than max_range_m do not count: the sensor
/// gives no return there, whatever the pose.
DepthAgreement depthAgreement(const RobotModel& model, const std::vector<PosedRobot>& posed,
                              const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& intrinsics,
                              const Eigen::Isometry3d& T_base_camera, double tolerance_m, double min_range_m,
                              double max_range_m);

/// A better start pose near the guess: a pattern search over small turns about the camera centre and shifts
/// along its axis, scored by depth agreement at low resolution; each step's neighbours on `threads` threads (the
/// same result on any number).
Eigen::Isometry3d refineStartPose(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                  const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& intrinsics,
                                  const Eigen::Isometry3d& T_guess, int threads = 1);

/// Start hypotheses for a large error from the real cloud itself: big planes removed, the remaining clusters of
/// about the robot's size taken as where the robot may be; the camera is turned and moved so the model lands
/// there, then refined by the depth search. Best first.
std::vector<Eigen::Isometry3d> clusterHypotheses(const RobotModel& model, const PosedRobot& posed,
                                                 const CalibrationFrame& frame, const CameraIntrinsics& intrinsics,
                                                 const Eigen::Isometry3d& T_guess, int count);

/// Start hypotheses for a large initial error from the depth images: low-resolution renders of the robot, turned
/// about its direction and moved along it, slid over each real depth image as templates; where they match best
/// (with a depth of their own), the camera is turned and moved to put the robot there. Best first.
std::vector<Eigen::Isometry3d> templateHypotheses(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                                  const std::vector<CalibrationFrame>& frames,
                                                  const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_guess,
                                                  int count);

/// Start hypotheses for a large initial error, best first: rotations about the camera centre and shifts
/// along its axis, scored by how well a low-resolution render of the robot matches the real depth images.
std::vector<Eigen::Isometry3d> coarseHypotheses(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                                const std::vector<CalibrationFrame>& frames,
                                                const CameraIntrinsics& intrinsics, const Eigen::Isometry3d& T_guess,
                                                const RegistrationSettings& settings, int count);

/// True where an organized cloud's pixel (u, v) lies at a depth discontinuity: a neighbour within radius_px is
/// outside the image or differs in depth by more than jump_fraction times the pixel's depth (a missing neighbour
/// alone is not one). Mixed
/// ("flying") pixels and the smeared edges of stereo depth are such pixels. radius_px 0: never.
bool atDepthEdge(const pcl::PointCloud<pcl::PointXYZ>& organized, int u, int v, int radius_px, double jump_fraction);

/// Robust scale of residuals: 1.4826 times the median absolute residual, at least `floor`.
double robustScale(std::vector<double> residuals, double floor);
/// Tukey's biweight for a residual at a robust scale (c = 4.685 scales): 1 at 0, 0 from c scales on.
double tukeyWeight(double residual, double scale);

struct ProjectiveOutcome
{
  Eigen::Isometry3d T_base_camera = Eigen::Isometry3d::Identity();
  int iterations = 0;
  int points = 0;  ///< pairs in the last iteration
  int inliers = 0;  ///< pairs with a non-zero robust weight
  double residual_scale_m = 0.0;  ///< robust scale of the last residuals
  int stride_px = 1;
  bool ok = false;
  /// Covariance of a small motion (rotation vector, rad; translation, m) about centre_base, base frame.
  bool covariance_valid = false;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Vector3d centre_base = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> robot_points_base;  ///< the model points of the inlier pairs
  ModelCorrections corrections;  ///< the depth and joint corrections found beside the pose
};
/// The final refinement from T_init: real pixels of organized clouds paired with the model rendered along the
/// same ray, reweighted by a Tukey biweight at the residuals' robust scale, with a re-render each iteration.
/// Beside the pose it estimates, as the settings ask, the depth offset and scale and the observable joint offsets
/// (each with a zero-mean prior), re-posing the model with the offsets found so far.
ProjectiveOutcome refineProjective(const RobotModel& model, const std::vector<PosedRobot>& posed,
                                   const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& intrinsics,
                                   const Eigen::Isometry3d& T_init, const RegistrationSettings& settings,
                                   const PreprocessSettings& preprocess);
}  // namespace virtual_sensor_calibration
