// Camera intrinsics for any depth camera: read from a ROS 1 camera_info YAML (camera_calibration_parsers
// format), fitted from an organized cloud, checked against a cloud's size, and chosen for a cloud.
//
// Pixel convention: pixel (u, v) is column u, row v; a point (x, y, z) of the optical frame projects to
// u = fx x / z + cx, v = fy y / z + cy, with pixel centres at integer u, v (as in sensor_msgs/CameraInfo).
#pragma once

#include "virtual_sensor_calibration/core/virtual_sensor.h"

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <optional>
#include <string>
#include <vector>

namespace virtual_sensor_calibration
{
/// Where a calibration's intrinsics came from, for logs and results.
enum class IntrinsicsSource
{
  CameraInfo,       ///< a camera_info file or topic
  Parameters,       ///< nominal values given by hand (node parameters)
  FittedFromCloud,  ///< fitted from the organized cloud itself
  FittedFromRays,   ///< the pixel grid that an unorganized cloud's rays lie on (intrinsicsFromRayGrid)
  Default,          ///< the Kinect V2 depth camera's defaults (an unorganized cloud and nothing given)
  CoveringPoints    ///< a camera of an unorganized cloud's own spacing, holding its points (intrinsicsCoveringPoints)
};
/// "camera_info", "parameters", "fitted" (from an organized cloud or from the rays' grid), "default" or "covering"
/// (the JSON value of the calibrate tool).
std::string intrinsicsSourceName(IntrinsicsSource source);

/// The intrinsics of a sensor_msgs/CameraInfo-like record: the projection matrix P (12, row-major) when
/// its focal lengths are non-zero, since a depth cloud is made from the rectified image that P describes;
/// else the camera matrix K (9, row-major). Either pointer may be null. Throws InputError naming `what` and
/// the matrix (`k_name`, `p_name`) when neither has focal lengths, or the one used is not of the pinhole form
/// [fx 0 cx; 0 fy cy; 0 0 1].
CameraIntrinsics intrinsicsFromMatrices(int width, int height, const double* K, const double* P,
                                        const std::string& what, const std::string& k_name = "K",
                                        const std::string& p_name = "P");

/// Reads `image_width`, `image_height`, `camera_matrix` and `projection_matrix` (each `data: [...]`) of a
/// ROS 1 camera_info YAML, or `width`, `height`, `K` and `P` of a sensor_msgs/CameraInfo message as `rostopic echo -n 1`
/// writes it; P is preferred as in intrinsicsFromMatrices. Throws InputError naming the file and the key.
CameraIntrinsics loadCameraInfoYaml(const std::string& path);

/// The same check for values from any source (a topic): positive size and focal lengths, finite centre.
/// Throws InputError naming `what`.
void checkIntrinsics(const CameraIntrinsics& intrinsics, const std::string& what);

struct IntrinsicsFit
{
  bool ok = false;
  CameraIntrinsics intrinsics;
  int points = 0;  ///< valid pixels used
  double rms_px = 0.0;  ///< reprojection residual of those pixels
  std::string reason;  ///< why not ok
};

/// Fits the pinhole model from an organized cloud: every valid pixel (u, v) with its point (x, y, z)
/// gives x/z = (u - cx) / fx and y/z = (v - cy) / fy, solved by least squares (the pixel indices are exact,
/// the points carry the noise). Exact for an undistorted organized cloud; not ok for an unorganized cloud,
/// too few valid pixels, or a residual above `max_rms_px` (a cloud that does not follow a pinhole camera).
IntrinsicsFit fitIntrinsicsFromCloud(const pcl::PointCloud<pcl::PointXYZ>& cloud, double max_rms_px = 1.0);

/// Whether the cloud is an image of the camera: organized, of the intrinsics' width and height (a point per pixel).
bool isImageOf(const pcl::PointCloud<pcl::PointXYZ>& cloud, const CameraIntrinsics& intrinsics);

/// Throws InputError printing both sizes when an organized cloud's size differs from the intrinsics'.
/// Unorganized clouds always pass. `what` names the inputs, e.g. "camera_info 'c.yaml' and cloud 'a.pcd'".
void checkIntrinsicsMatchCloud(const CameraIntrinsics& intrinsics, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                               const std::string& what);

/// The median distance (px) between the pixels of an organized cloud and where `intrinsics` project their points,
/// over a sample of the valid pixels (sampleUsablePoints); a negative value when the cloud is not an image of
/// `intrinsics` or has fewer than 100 valid pixels.
double medianReprojectionPx(const CameraIntrinsics& intrinsics, const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// From this median reprojection distance (px) on, intrinsics are not those of the organized cloud they were given
/// for (a unit's own calibration differs from its nominal values by about a pixel).
constexpr double kMaxReprojectionPx = 3.0;

/// What an organized cloud that its camera_info does not project usually means.
constexpr const char* kOtherStreamAdvice =
    "Is it the camera_info of another stream (the colour camera's, another resolution's), or is the cloud not in the "
    "camera's optical frame?";

/// More than this fraction of an unorganized cloud's points outside the view of its intrinsics: not its camera's.
constexpr double kMaxOutsideViewFraction = 0.01;
/// An organized cloud whose points project more than kMaxReprojectionPx from their own pixels (median) with the given
/// intrinsics, and whose pixels follow no pinhole camera, carries lens distortion: its points are placed on the pixels
/// of the intrinsics. Those of a wide lens that fall outside that view are left out, up to kMaxOutsideDistortedFraction
/// of them. A cloud between kDistortedReprojectionPx and kMaxReprojectionPx is placed too.
constexpr double kDistortedReprojectionPx = 0.5;
constexpr double kMaxOutsideDistortedFraction = 0.3;

/// Throws InputError naming `what`, printing the intrinsics and those fitted from the cloud, and ending with
/// `advice`, when an organized cloud of the intrinsics' size does not project to its own pixels with them
/// (medianReprojectionPx above kMaxReprojectionPx): the camera_info of another stream, or a cloud in another frame
/// than the camera's optical frame. An unorganized cloud fails when more than kMaxOutsideViewFraction of its points
/// lie outside the intrinsics' view (fractionOutsideView); an organized cloud of too few valid pixels passes.
void checkIntrinsicsProjectCloud(const CameraIntrinsics& intrinsics, const pcl::PointCloud<pcl::PointXYZ>& cloud,
                                 const std::string& what, const std::string& advice = kOtherStreamAdvice);

/// Throws InputError printing both sizes when two views of one camera differ in size: both organized of
/// the same width and height, or both unorganized (any number of points).
void checkSameCameraSize(const pcl::PointCloud<pcl::PointXYZ>& first, const std::string& first_name,
                         const pcl::PointCloud<pcl::PointXYZ>& other, const std::string& other_name);

/// Fraction of the cloud's finite points that lie outside the image of `intrinsics` (or behind the camera).
double fractionOutsideView(const CameraIntrinsics& intrinsics, const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// An unorganized cloud's points placed on the pixels of a camera (imageOfPoints).
struct PointsAsImage
{
  pcl::PointCloud<pcl::PointXYZ>::Ptr image;  ///< organized, of the intrinsics' size; NaN where no point fell
  std::size_t placed = 0;    ///< points now on a pixel of their own
  std::size_t collided = 0;  ///< points whose pixel a nearer point took
  std::size_t outside = 0;   ///< points behind the camera or outside its image
  std::size_t alone = 0;     ///< placed points without a placed 4-neighbour (a sparse or thinned cloud)
  std::size_t holes = 0;     ///< empty pixels between two placed ones, left and right or above and below
};

/// Places each usable point of `cloud` on the pixel it projects to with `intrinsics` (rounded); of two on one pixel
/// the nearer is kept. For an unorganized cloud that was a depth image (its invalid pixels dropped, as PCD writers
/// and many drivers do), this gives the image back.
PointsAsImage imageOfPoints(const CameraIntrinsics& intrinsics, const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// From these fractions of its points on, an unorganized cloud is not used as an image: more collided points than
/// the camera has pixels for (two views merged lose about half, a cloud twice as fine three quarters; rays jittered by a
/// third of a pixel lose about 15 %, and 25 % on a camera of their own spacing), more placed points without a neighbour,
/// or more holes between them than that fraction of the placed points (a thinned or voxel-filtered cloud, whose image
/// normals and depth checks would find too few neighbours; jittered rays leave about 19 %).
constexpr double kMaxCollidedFraction = 0.4;
constexpr double kMaxAloneFraction = 0.2;
constexpr double kMaxHoleFraction = 0.25;

/// Whether `placement` may stand for its cloud: at most kMaxCollidedFraction collided, kMaxAloneFraction alone and
/// kMaxHoleFraction holes, at least 100 placed. Otherwise false with `why` saying which.
bool usableAsImage(const PointsAsImage& placement, std::string& why);

/// The pixel grid that the rays of an unorganized cloud made from a depth image lie on: such a cloud's x/z takes
/// only the values (u - cx) / fx of its columns u, and y/z those of its rows, whatever the depth noise. fx and fy
/// come out exact, cx and cy up to whole pixels; the image is the smallest that holds the points. Not ok for an
/// organized cloud, for points whose rays were disturbed (lateral noise, a voxel grid's centroids, another frame
/// than the camera's optical frame), or for fewer than 100 points or 20 columns or rows.
IntrinsicsFit intrinsicsFromRayGrid(const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// For an unorganized cloud of a camera whose pixels are not known (its rays lie on no grid): a pinhole camera whose
/// pixels are the spacing of the points' neighbouring rays (from their density, the median over a sample), or up to a
/// third larger where the points would not fill an image of that spacing (usableAsImage), and whose image holds every
/// point. Not ok for fewer than 100 points in front of the camera, or points too sparse to tell a spacing.
IntrinsicsFit intrinsicsCoveringPoints(const pcl::PointCloud<pcl::PointXYZ>& cloud);

/// The smallest image of one camera's pixel grid that holds both `a` and `b`, two images of the same grid that may
/// differ in where they start and end (their fx, fy and cx, cy up to whole pixels agree); nullopt when they do not.
std::optional<CameraIntrinsics> unionOfRayGrids(const CameraIntrinsics& a, const CameraIntrinsics& b);

/// "960x540, fx 534.63 fy 534.63 cx 478.08 cy 260.99 px"
std::string describeIntrinsics(const CameraIntrinsics& intrinsics);

/// Same size and the same fx, fy, cx, cy exactly.
bool sameIntrinsics(const CameraIntrinsics& a, const CameraIntrinsics& b);

/// Intrinsics chosen for a calibration, where they came from, and the input that gave them.
struct ResolvedIntrinsics
{
  CameraIntrinsics intrinsics;
  IntrinsicsSource source = IntrinsicsSource::Default;
  std::string origin;  ///< "camera_info 'c.yaml'", "cloud 'a.pcd'", "~fx ... parameters"
  IntrinsicsFit fit;   ///< when fitted: its points and residual
  /// The cloud placed on the pixels of `intrinsics` (imageOfPoints), to be used in its place so that every stage that
  /// works on the image applies: an unorganized cloud, or an organized one whose pixels are no pinhole camera's (lens
  /// distortion). Null when the cloud is used as it is.
  pcl::PointCloud<pcl::PointXYZ>::Ptr image;
  /// `image` is an organized cloud's, whose points did not project to their own pixels (lens distortion, or the unit's
  /// own intrinsics a little off the given ones)
  bool image_undistorts = false;
  std::size_t outside_view = 0;   ///< with image_undistorts: the cloud's points outside the view, left out

  /// "960x540, fx 534.63 ... px, fitted from cloud 'a.pcd' (0.41 px RMS over 123456 pixels)"
  std::string summary() const;
};

/// Chooses the intrinsics for each cloud of one camera, in this order:
///   1. the camera's camera_info, once given;
///   2. nominal intrinsics given by hand (parameters), once given;
///   3. fitted from the organized cloud (kept, and not fitted again, while clouds of that size come);
///   4. for an unorganized cloud, the pixel grid its rays lie on (intrinsicsFromRayGrid; kept, and grown to hold the
///      points of a later cloud of the same grid);
///   5. the Kinect V2 depth camera's defaults, for an unorganized cloud that lies within their field of view;
///   6. else a pinhole camera of the points' own spacing that holds them (intrinsicsCoveringPoints; kept, and grown
///      to hold a later cloud). An unorganized cloud with more than 1 % of its points behind the camera is an error.
/// An unorganized cloud comes back as an image (ResolvedIntrinsics::image) with the intrinsics of 1, 2, 4, 5 or 6, where
/// its points fill one (usableAsImage). Given intrinsics that disagree with an organized cloud's size are an error.
/// So are given intrinsics that do not project its points to their own pixels, unless its own pixels give no pinhole
/// camera either (lens distortion left in the cloud, not another stream's intrinsics): its points are then placed on
/// the pixels of the given intrinsics as an unorganized cloud's are. Given intrinsics are never replaced by a fit.
class IntrinsicsResolver
{
public:
  explicit IntrinsicsResolver(double max_fit_rms_px = 1.0) : max_fit_rms_px_(max_fit_rms_px) {}

  /// Checked (checkIntrinsics); `origin` names the file or topic.
  void setCameraInfo(const CameraIntrinsics& intrinsics, const std::string& origin);
  void setNominal(const CameraIntrinsics& intrinsics, const std::string& origin);
  bool hasCameraInfo() const { return camera_info_.has_value(); }

  /// The intrinsics for `cloud` (named `cloud_name` in messages, e.g. "cloud 'a.pcd'"). Throws InputError
  /// naming both inputs and printing both sizes on a size mismatch, or both intrinsics when the given ones do not
  /// project the organized cloud to its pixels (checkIntrinsicsProjectCloud) and it carries no lens distortion; naming
  /// the cloud when a fit fails, or when more than 1 % of an unorganized cloud's points lie behind the camera.
  ResolvedIntrinsics resolve(const pcl::PointCloud<pcl::PointXYZ>& cloud, const std::string& cloud_name);

  /// The views of one camera: each of `clouds` resolved in turn (and replaced by its image where it comes back as one),
  /// all the same size (checkSameCameraSize). Where a later view grew the pixel grid or the camera of the points'
  /// spacing, a second pass places every view on the grown one. Returns the first view's intrinsics; throws InputError
  /// naming the views (`names`) when they still do not come out as images of one camera.
  ResolvedIntrinsics resolveViews(std::vector<pcl::PointCloud<pcl::PointXYZ>::ConstPtr>& clouds,
                                  const std::vector<std::string>& names);

private:
  std::optional<ResolvedIntrinsics> fromRayGrid(const pcl::PointCloud<pcl::PointXYZ>& cloud,
                                                const std::string& cloud_name);

  double max_fit_rms_px_;
  std::optional<ResolvedIntrinsics> camera_info_, nominal_, fitted_, ray_grid_, covering_;
  bool lens_distortion_ = false;  ///< an organized cloud of the given intrinsics was found to carry lens distortion
};

}  // namespace virtual_sensor_calibration
