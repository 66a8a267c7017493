// The last refinement: every real pixel of the robot is paired with the rendered model along its own ray
// (projective association), so the sensor's axial noise never changes which model point a pixel is paired with,
// and a real pixel outside the model's image (clutter beside the robot) is never paired at all. The fit is
// iteratively reweighted: a Tukey biweight on the point-to-plane residual, with its scale taken from the
// residuals themselves (the median absolute residual), so clutter touching the robot, parts the model lacks and
// mixed pixels count for little or nothing, whatever the sensor. Real pixels at depth discontinuities and the
// model's own silhouette and depth steps are left out.
#include "pipeline.h"
#include "virtual_sensor_calibration/core/camera_info.h"

#include <Eigen/Cholesky>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>

namespace virtual_sensor_calibration
{
namespace
{
constexpr double kTukeyC = 4.685;  // 95 % efficiency for Gaussian residuals
constexpr double kMadToSigma = 1.4826;
constexpr double kSignificanceSigmas = 2.0;
// The stretch of a pose step in a steady sequence (see refineProjective).
constexpr double kMaxStretch = 3.0, kStretchCosine = 0.9, kStretchRatioMin = 0.2, kStretchRatioMax = 0.8;
// The uncertainty's tiles of sensor pixels, about a stereo matcher's window and its smoothing: the depth errors of
// neighbouring pixels are shared there (see refineProjective).
constexpr int kTilePx = 24;
struct Pair
{
  Eigen::Vector3d source, target, normal;
  double residual;
  long group;  ///< the link, over all frames: its mesh error and its joints' encoder errors are the same in each
  double depth_m, incidence;  ///< along the ray; |cos| of the angle between the ray and the normal
  double scale_m;  ///< the robust scale of pairs like this one
  long frame;  ///< the frame the pixel is of
  long tile;   ///< the tile of kTilePx x kTilePx sensor pixels it is in, over all frames
};

// The scale of the residuals is taken from the residuals themselves, per class of pair: the noise of every depth
// sensor grows with the depth and changes with the incidence, by laws that differ from sensor to sensor. The
// pairs are binned by incidence (four bins of |cos|) and by depth (quintiles); a bin with too few pairs takes the
// overall scale. Returns the overall scale.
double assignScales(std::vector<Pair>& pairs, double floor_m)
{
  constexpr int kIncidenceBins = 4, kDepthBins = 5, kMinPerBin = 100;
  std::vector<double> all(pairs.size()), depths(pairs.size());
  for (std::size_t i = 0; i < pairs.size(); ++i)
    all[i] = pairs[i].residual, depths[i] = pairs[i].depth_m;
  const double overall = robustScale(all, floor_m);
  // The quintiles: each split the element that a sort would put there (the ones before it are partitioned off).
  std::array<double, kDepthBins - 1> z_split;
  auto from = depths.begin();
  for (int b = 1; b < kDepthBins; ++b)
  {
    const auto at = depths.begin() + static_cast<std::ptrdiff_t>(depths.size() * b / kDepthBins);
    std::nth_element(from, at, depths.end());
    z_split[b - 1] = *at;
    from = at;
  }
  auto bin = [&](const Pair& q) {
    const int b_inc = std::min(kIncidenceBins - 1, static_cast<int>((1.0 - q.incidence) * kIncidenceBins));
    int b_z = 0;
    while (b_z < kDepthBins - 1 && q.depth_m >= z_split[b_z])
      ++b_z;
    return kDepthBins * b_inc + b_z;
  };
  std::vector<std::vector<double>> binned(kIncidenceBins * kDepthBins);
  for (const auto& q : pairs)
    binned[bin(q)].push_back(q.residual);
  std::vector<double> scale(binned.size());
  for (std::size_t b = 0; b < binned.size(); ++b)
    scale[b] = binned[b].size() >= kMinPerBin ? robustScale(binned[b], floor_m) : overall;
  for (auto& q : pairs)
    q.scale_m = scale[bin(q)];
  return overall;
}

// Tukey's biweight at the pair's own scale, times its inverse variance (1/m^2): the weighted squares are then in
// units of the noise, and priors on the other unknowns weigh against them in the same units.
double pairWeight(const Pair& q)
{
  return tukeyWeight(q.residual, q.scale_m) / (q.scale_m * q.scale_m);
}
using MatX = Eigen::MatrixXd;
using VecX = Eigen::VectorXd;
using Vec6 = Eigen::Matrix<double, 6, 1>;
/// Per group (a link over all frames): its share of the normal equations, sum w J J^T and sum w r J.
using Groups = std::map<long, std::pair<MatX, VecX>>;

/// Pixels from (u0, v0) to (u1, v1), inclusive; empty until a pixel is added.
struct PixelBox
{
  int u0 = std::numeric_limits<int>::max(), v0 = std::numeric_limits<int>::max(), u1 = -1, v1 = -1;
  bool empty() const { return u1 < u0; }
};

/// The box of the pixels where a render hit the model.
PixelBox modelBox(const DepthImage& render)
{
  PixelBox b;
  for (int v = 0; v < render.height; ++v)
    for (int u = 0; u < render.width; ++u)
      if (render.triangle[static_cast<std::size_t>(v) * render.width + u] >= 0)
      {
        b.u0 = std::min(b.u0, u);
        b.v0 = std::min(b.v0, v);
        b.u1 = std::max(b.u1, u);
        b.v1 = std::max(b.v1, v);
      }
  return b;
}

/// Weighted sums over the rows of a linear system (N values a row, one row after the other in `rows`), of the rows
/// given by `index`: A += sum_i a_i row_i row_i^T (its lower triangle) and g += sum_i b_i row_i, with a_i >= 0. One
/// product of the scaled rows, blocked and vectorized, where a rank-one update a row costs more.
/// Only the first `used` unknowns are summed (the others held at 0 need no data), so A and g keep zeros beyond them.
void addNormalEquations(const std::vector<double>& rows, int N, int used, const std::vector<std::size_t>& index,
                        const std::vector<double>& a, const std::vector<double>& b, MatX& A, VecX& g)
{
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> scaled(static_cast<Eigen::Index>(index.size()),
                                                                                 used);
  auto g_used = g.head(used);
  for (std::size_t k = 0; k < index.size(); ++k)
  {
    const std::size_t i = index[k];
    const Eigen::Map<const VecX> row(&rows[i * static_cast<std::size_t>(N)], used);
    scaled.row(static_cast<Eigen::Index>(k)) = std::sqrt(a[i]) * row.transpose();
    g_used.noalias() += b[i] * row;
  }
  A.topLeftCorner(used, used).selfadjointView<Eigen::Lower>().rankUpdate(scaled.transpose());
}

/// A symmetric matrix whose lower triangle was accumulated (rank updates): its upper triangle made to match.
void fillUpper(MatX& M)
{
  for (Eigen::Index j = 1; j < M.cols(); ++j)
    for (Eigen::Index i = 0; i < j; ++i)
      M(i, j) = M(j, i);
}

// The delete-one-group jackknife covariance of the solution of M x = -g - pull: the spread of the solutions with
// each group left out. Zero when fewer than three of them solve.
MatX jackknifeCovariance(const MatX& M, const VecX& g, const VecX& pull, const Groups& groups)
{
  const int N = static_cast<int>(M.rows());
  MatX jackknife = MatX::Zero(N, N);
  std::vector<VecX> xs;
  VecX mean = VecX::Zero(N);
  for (const auto& grp : groups)
  {
    const Eigen::LDLT<MatX> part(M - grp.second.first);
    if (part.info() != Eigen::Success)
      continue;
    const VecX xi = part.solve(-(g - grp.second.second) - pull);
    if (!xi.allFinite())
      continue;
    xs.push_back(xi);
    mean += xi;
  }
  if (xs.size() < 3)
    return jackknife;
  mean /= static_cast<double>(xs.size());
  for (const auto& xi : xs)
    jackknife.noalias() += (xi - mean) * (xi - mean).transpose();
  const double G = static_cast<double>(groups.size());
  return jackknife * ((G - 1.0) / G);
}
// The problem restricted to the unknowns `keep` (the others held at their current values): its matrix, gradient
// and groups.
void restrict(const MatX& A, const VecX& g, const Groups& groups, const std::vector<int>& keep, MatX& A_sub,
              VecX& g_sub, Groups& groups_sub)
{
  const int n = static_cast<int>(keep.size());
  auto pick = [&](const MatX& M, const VecX& v, MatX& M_sub, VecX& v_sub) {
    M_sub.resize(n, n);
    v_sub.resize(n);
    for (int i = 0; i < n; ++i)
    {
      v_sub(i) = v(keep[i]);
      for (int j = 0; j < n; ++j)
        M_sub(i, j) = M(keep[i], keep[j]);
    }
  };
  pick(A, g, A_sub, g_sub);
  groups_sub.clear();
  for (const auto& grp : groups)
    pick(grp.second.first, grp.second.second, groups_sub[grp.first].first, groups_sub[grp.first].second);
}
}  // namespace

bool atDepthEdge(const pcl::PointCloud<pcl::PointXYZ>& organized, int u, int v, int radius_px, double jump_fraction)
{
  if (radius_px <= 0)
    return false;
  const int W = static_cast<int>(organized.width), H = static_cast<int>(organized.height);
  const float z = organized[static_cast<std::size_t>(v) * W + u].z;
  const float jump = static_cast<float>(jump_fraction) * z;
  for (int dv = -radius_px; dv <= radius_px; ++dv)
    for (int du = -radius_px; du <= radius_px; ++du)
    {
      const int uu = u + du, vv = v + dv;
      if (uu < 0 || vv < 0 || uu >= W || vv >= H)
        return true;
      const float zn = organized[static_cast<std::size_t>(vv) * W + uu].z;
      if (std::abs(zn - z) > jump)  // false for a missing neighbour: a dropout alone is no edge
        return true;
    }
  return false;
}

double robustScale(std::vector<double> residuals, double floor)
{
  if (residuals.empty())
    return floor;
  for (double& r : residuals)
    r = std::abs(r);
  return std::max(floor, kMadToSigma * upperMedian(std::move(residuals)));
}

double tukeyWeight(double residual, double scale)
{
  const double x = residual / (kTukeyC * scale);
  return std::abs(x) < 1.0 ? (1.0 - x * x) * (1.0 - x * x) : 0.0;
}

ProjectiveOutcome refineProjective(const RobotModel& model, const std::vector<PosedRobot>& posed_nominal,
                                   const std::vector<CalibrationFrame>& frames, const CameraIntrinsics& K,
                                   const Eigen::Isometry3d& T_init, const RegistrationSettings& s,
                                   const PreprocessSettings& pre)
{
  ProjectiveOutcome out;
  out.T_base_camera = T_init;
  const std::size_t F = frames.size();
  std::vector<PosedRobot> posed = posed_nominal;
  std::vector<TriangleScene> scenes(F);
  for (std::size_t f = 0; f < F; ++f)
    scenes[f].addRobot(model, posed[f]);
  DepthImage render;
  std::vector<DepthImage> renders(F);  // one a frame, for the frames rendered on several threads
  const int threads = threadCount(s.threads);
  const int render_threads = F == 1 ? threads : 1;  // several frames: one thread each
  const int W = K.width;
  const long tiles_across = (W + kTilePx - 1) / kTilePx;
  const long tiles_per_frame = tiles_across * ((K.height + kTilePx - 1) / kTilePx);
  // The model is rendered on every stride-th pixel of the sensor in both directions: a camera whose pixel
  // (u, v) is the sensor's pixel (stride u, stride v) exactly. A quarter-resolution render of the coarse meshes
  // counts the model's pixels first, and the stride keeps about projective_max_points per frame (half as many in a
  // solve of several frames).
  int model_pixels = 0;
  std::vector<PixelBox> boxes(F);  // each frame's model, in the sensor's pixels
  TriangleScene coarse;
  for (std::size_t f = 0; f < F; ++f)
  {
    coarse.clear();
    coarse.addRobot(model, posed[f], MeshDetail::Coarse);
    renderDepth(coarse, K.strided(4), T_init, true, render);
    const PixelBox b = modelBox(render);
    if (!b.empty())
      boxes[f] = {4 * b.u0, 4 * b.v0, 4 * b.u1 + 3, 4 * b.v1 + 3};
    for (const int tri : render.triangle)
      model_pixels += tri >= 0 ? 16 : 0;
  }
  const double per_frame = static_cast<double>(model_pixels) / static_cast<double>(std::max<std::size_t>(1, F));
  // A solve of several frames keeps half as many a frame: it has the pixels of all of them, and its time would
  // otherwise double with the single frame's cap (the realistic groups of five: 55 -> 111 ms, and 7.44 -> 7.55 mm).
  const double max_points = F > 1 ? 0.5 * s.projective_max_points : s.projective_max_points;
  const int stride = std::max(1, static_cast<int>(std::round(std::sqrt(per_frame / max_points))));
  const CameraIntrinsics Ks = K.strided(stride);
  // The model's silhouette and depth steps, dilated: pairing along the ray is ambiguous there.
  const int border = std::max(1, (pre.edge_radius_px + stride - 1) / stride);
  // Only a window of the strided camera around where the model was last seen is rendered, wide enough for the
  // pose's step. A model that reaches the window's edge is rendered again in the whole image. Returns the window's
  // first pixel, in the strided camera's pixels.
  auto renderModel = [&](std::size_t f, const Eigen::Isometry3d& T, DepthImage& image) {
    PixelBox w{0, 0, Ks.width - 1, Ks.height - 1};
    const PixelBox& b = boxes[f];
    if (!b.empty())
    {
      const int margin = border + std::max(8, (b.u1 - b.u0 + b.v1 - b.v0) / (8 * stride));
      w = {std::max(0, b.u0 / stride - margin), std::max(0, b.v0 / stride - margin),
           std::min(Ks.width - 1, b.u1 / stride + margin), std::min(Ks.height - 1, b.v1 / stride + margin)};
    }
    renderDepth(scenes[f], Ks.window(w.u0, w.v0, w.u1 - w.u0 + 1, w.v1 - w.v0 + 1), T, true, image, render_threads);
    PixelBox seen = modelBox(image);
    const bool clipped = !seen.empty() && ((seen.u0 == 0 && w.u0 > 0) || (seen.v0 == 0 && w.v0 > 0) ||
                                           (seen.u1 == image.width - 1 && w.u1 < Ks.width - 1) ||
                                           (seen.v1 == image.height - 1 && w.v1 < Ks.height - 1));
    if (clipped)
    {
      w = {0, 0, Ks.width - 1, Ks.height - 1};
      renderDepth(scenes[f], Ks, T, true, image, render_threads);
      seen = modelBox(image);
    }
    if (!seen.empty())
      boxes[f] = {(seen.u0 + w.u0) * stride, (seen.v0 + w.v0) * stride, (seen.u1 + w.u0) * stride,
                  (seen.v1 + w.v0) * stride};
    return std::make_pair(w.u0, w.v0);
  };

  // The state beyond the pose: [depth offset, depth scale - 1, time offset, one offset per active joint]. Indices
  // 0..5 of the linear system are the pose (rotation vector about the pairs' centre, translation), the rest
  // follow; extra(k - kExtra) is unknown k.
  constexpr int kExtra = 6, kDepthOffset = 6, kDepthScale = 7, kTimeOffset = 8, kJoint0 = 9;
  const std::vector<std::string>& joint_names = model.activeJointNames();
  const int J = s.estimate_joint_offsets ? static_cast<int>(joint_names.size()) : 0;
  const int N = kJoint0 + J;
  VecX extra = VecX::Zero(N - kExtra);
  // Each frame's joint velocities in the model's order (0 for a joint without one).
  std::vector<std::vector<double>> velocity(F, std::vector<double>(joint_names.size(), 0.0));
  bool moving = false;
  for (std::size_t f = 0; f < F; ++f)
    for (std::size_t j = 0; j < joint_names.size(); ++j)
    {
      const auto it = frames[f].joint_velocities.find(joint_names[j]);
      velocity[f][j] = it == frames[f].joint_velocities.end() ? 0.0 : it->second;
      moving = moving || velocity[f][j] != 0.0;
    }
  const bool time_offset = s.estimate_time_offset && moving;
  VecX prior = VecX::Zero(N);  // inverse prior variances; 0 = no prior (the pose), a huge value = held at 0
  constexpr double kHeld = 1e12;
  prior(kDepthOffset) = s.estimate_depth_offset ? 1.0 / (s.depth_offset_prior_m * s.depth_offset_prior_m) : kHeld;
  prior(kDepthScale) = s.estimate_depth_scale ? 1.0 / (s.depth_scale_prior * s.depth_scale_prior) : kHeld;
  prior(kTimeOffset) = time_offset ? 1.0 / (s.time_offset_prior_s * s.time_offset_prior_s) : kHeld;
  for (int j = 0; j < J; ++j)
    prior(kJoint0 + j) = 1.0 / (s.joint_offset_prior_rad * s.joint_offset_prior_rad);
  // Each unknown beyond the pose is estimated only where the frames tell it better than its prior (gated each
  // iteration); otherwise it is held at 0.
  std::vector<char> observed(N, 1);
  auto gated = [&](int k) { return prior(k) < kHeld; };
  VecX data_sigma = VecX::Zero(N);
  // The prior weight of unknown k >= kExtra as the solve uses it: kHeld for one held at 0 (not asked for, or not
  // observed by the frames).
  auto priorWeight = [&](int k) { return prior(k) >= kHeld || !observed[k] ? kHeld : prior(k); };

  std::vector<Pair> pairs;
  // Each pair's row of the linear system, N values a pair, one after the other (no allocation per pair).
  std::vector<double> rows;
  auto rowOf = [&](std::size_t i) { return Eigen::Map<VecX>(&rows[i * static_cast<std::size_t>(N)], N); };
  double scale_m = 0.0;
  // Per pair: its weight and weighted residual; the pairs of non-zero weight, and those of each group.
  std::vector<double> weight, weighted_residual;
  std::vector<std::size_t> weighted;
  std::map<long, std::vector<std::size_t>> by_group, by_frame;
  // Whether anything beyond the pose is asked for; the unknowns that the data are summed for: the pose alone where
  // nothing else is asked for, all of them otherwise.
  const bool any_gated = N > kExtra && (prior.tail(N - kExtra).array() < kHeld).any();
  const int used = any_gated ? N : kExtra;
  MatX A(N, N), B(N, N);
  VecX g(N);
  // The normal equations of each group of pairs (by link, by frame), for the jackknives.
  auto sumGroups = [&](const std::map<long, std::vector<std::size_t>>& members, Groups& sums_of) {
    for (const auto& grp : members)
    {
      auto& sums = sums_of.emplace(grp.first, std::make_pair(MatX::Zero(N, N), VecX::Zero(N))).first->second;
      addNormalEquations(rows, N, used, grp.second, weight, weighted_residual, sums.first, sums.second);
      fillUpper(sums.first);
    }
  };
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  MatX data_cov = MatX::Zero(N, N);  // the inverse information of the data alone (the unknowns held at 0 pinned)
  VecX inflation = VecX::Ones(N);  // per unknown: its variance with the links counted / its pixels' variance
  VecX posterior_sigma = VecX::Zero(N);  // of the last step, data and priors fused
  bool scenes_offset = false;  // the scenes are posed with time or joint offsets
  // Another pass holds at 0 what the one before estimated but found indistinguishable from 0 (within
  // kSignificanceSigmas of its data-only sigma): an unknown that is not there only adds camera variance. Each
  // pass starts over from T_init; the last keeps what it estimates.
  constexpr int kMaxPasses = 3;
  std::vector<char> insignificant(N, 0);
  for (int pass = 0; pass < kMaxPasses; ++pass)
  {
    Vec6 previous_step = Vec6::Zero();  // the last step as solved, before any stretch
    bool stretched = false;
    for (int it = 0; it < s.projective_iterations; ++it)
    {
      const Eigen::Isometry3d T = out.T_base_camera;
      const Eigen::Matrix3d R = T.linear();
      // Re-pose the model with the joint and time offsets found so far.
      std::vector<std::vector<JointAxis>> axes(F);
      // (Also when they went back to 0: the scenes still show the last offsets.)
      const bool offsets_now = extra.tail(N - kTimeOffset).cwiseAbs().maxCoeff() > 0.0;
      const bool reposed = offsets_now || scenes_offset;
      scenes_offset = offsets_now;
      for (std::size_t f = 0; f < F; ++f)
      {
        if (reposed)
        {
          JointPositions q = frames[f].joints;
          for (std::size_t j = 0; j < joint_names.size(); ++j)
            q[joint_names[j]] += velocity[f][j] * extra(kTimeOffset - kExtra) +
                                 (static_cast<int>(j) < J ? extra(kJoint0 - kExtra + static_cast<int>(j)) : 0.0);
          model.forwardKinematics(q, posed[f]);
          scenes[f].clear();
          scenes[f].addRobot(model, posed[f]);
        }
        if (J > 0 || time_offset)
          axes[f] = model.jointAxes(posed[f]);
      }
      // Each frame rendered, then its pairs and rows made in bands of rows (fewer frames than threads: several bands
      // a frame), on the threads asked for, and put together in the frames' and the rows' order.
      std::vector<std::pair<int, int>> origins(F, {0, 0});
      parallelFor(F, threads, [&](std::size_t f) {
        if (isImageOf(*frames[f].cloud, K))
          origins[f] = renderModel(f, T, renders[f]);
      });
      const std::size_t bands =
          std::max<std::size_t>(1, static_cast<std::size_t>(threads) / std::max<std::size_t>(1, F));
      std::vector<std::vector<Pair>> frame_pairs(F * bands);
      std::vector<std::vector<double>> frame_rows(F * bands);
      parallelFor(F * bands, threads, [&](std::size_t job) {
        const std::size_t f = job / bands, band = job % bands;
        const auto& cloud = *frames[f].cloud;
        if (!isImageOf(cloud, K))
          return;
        const DepthImage& image = renders[f];
        std::vector<Pair>& pairs_f = frame_pairs[job];
        std::vector<double>& rows_f = frame_rows[job];
        const auto origin = origins[f];
        const int Ws = image.width, Hs = image.height;
        const int rows_inside = std::max(0, Hs - 2 * border);
        const int band_begin = border + static_cast<int>(static_cast<std::size_t>(rows_inside) * band / bands);
        const int band_end = border + static_cast<int>(static_cast<std::size_t>(rows_inside) * (band + 1) / bands);
        // Room for a pair at each of the model's pixels, the rows zeroed at once; cut to the pairs made at the end.
        std::size_t model_pixels = 0;
        for (int vs = band_begin; vs < band_end; ++vs)
          for (int us = border; us < Ws - border; ++us)
            model_pixels += image.triangle[static_cast<std::size_t>(vs) * Ws + us] >= 0;
        pairs_f.reserve(model_pixels);
        rows_f.assign(model_pixels * static_cast<std::size_t>(N), 0.0);
        for (int vs = band_begin; vs < band_end; ++vs)
          for (int us = border; us < Ws - border; ++us)
          {
            const std::size_t k = static_cast<std::size_t>(vs) * Ws + us;
            const int tri = image.triangle[k];
            if (tri < 0)
              continue;
            const float zr = image.depth_m[k];
            bool inside = true;
            for (int dv = -border; dv <= border && inside; ++dv)
              for (int du = -border; du <= border && inside; ++du)
              {
                const std::size_t n = k + static_cast<std::ptrdiff_t>(dv) * Ws + du;
                if (image.triangle[n] < 0 || std::abs(image.depth_m[n] - zr) > 0.02f + 0.02f * zr)
                  inside = false;
              }
            if (!inside)
              continue;
            const int u = (us + origin.first) * stride, v = (vs + origin.second) * stride;
            const auto& p = cloud[static_cast<std::size_t>(v) * W + u];
            if (!std::isfinite(p.z) || !(p.z > 0.0f) ||
                atDepthEdge(cloud, u, v, pre.edge_radius_px, pre.edge_jump_fraction))
              continue;
            // The corrected depth: z' = (1 + s) z + b, along the pixel's ray.
            const Eigen::Vector3d p_raw = p.getVector3fMap().cast<double>();
            const double factor = 1.0 + extra(kDepthScale - kExtra) + extra(kDepthOffset - kExtra) / p_raw.z();
            const Eigen::Vector3d p_cam = factor * p_raw;
            const Eigen::Vector3d ray((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
            const Eigen::Vector3d n = scenes[f].normal[tri].cast<double>();
            const Eigen::Vector3d source = T * p_cam, target = T * (ray * zr);
            // Gated by the distance from the model's surface, not by the depth difference: seen at a grazing angle,
            // a pixel's depth noise moves it mostly along the surface, and such pixels at the sides of a thin link
            // tell its position across the image (the real LBR Med7 frames' repeatability 12.9 -> 10.5 mm).
            const double residual = n.dot(source - target);
            if (std::abs(residual) > s.projective_gate_m)
              continue;
            const double incidence = std::abs(n.dot(R * ray.normalized()));
            const int link = scenes[f].tag[tri];
            Eigen::Map<VecX> row(&rows_f[pairs_f.size() * static_cast<std::size_t>(N)], N);
            pairs_f.push_back({source, target, n, residual, link, zr, incidence, 0.0, static_cast<long>(f),
                               static_cast<long>(f) * tiles_per_frame + (v / kTilePx) * tiles_across + u / kTilePx});
            row.segment<3>(3) = n;  // the pose part is completed about the centre below
            // The depth scale's row takes the model's depth along the ray, not the measured one that the exact
            // derivative has: the measured depth carries the pixel's noise, which is in the residual too, and as the
            // regressor it biased the scale by about -(noise / spread of the robot's depths)^2 (-0.1 % at 3.5 mm of
            // noise over 10 cm; the depth offset took the opposite, +1.7 mm at 1.6 m) with nothing wrong.
            row(kDepthOffset) = n.dot(R * (p_raw / p_raw.z()));
            row(kDepthScale) = n.dot(R * ray) * zr;
            for (std::size_t j = 0; j < axes[f].size(); ++j)
            {
              const JointAxis& a = axes[f][j];
              if (link < 0 || !a.moves_link[static_cast<std::size_t>(link)])
                continue;
              // The model point moves by a x (m - o) per radian (a per metre for a prismatic joint); by that times
              // the joint's velocity per second of time offset.
              const Eigen::Vector3d dm =
                  a.revolute ? Eigen::Vector3d(a.axis_base.cross(target - a.origin_base)) : a.axis_base;
              const double d = -n.dot(dm);
              if (static_cast<int>(j) < J)
                row(kJoint0 + static_cast<int>(j)) = d;
              row(kTimeOffset) += velocity[f][j] * d;
            }
          }
        rows_f.resize(pairs_f.size() * static_cast<std::size_t>(N));
      });
      // The first part is taken over, not copied.
      pairs.clear();
      rows.clear();
      if (F > 0)
      {
        pairs.swap(frame_pairs[0]);
        rows.swap(frame_rows[0]);
      }
      for (std::size_t job = 1; job < frame_pairs.size(); ++job)
      {
        pairs.insert(pairs.end(), frame_pairs[job].begin(), frame_pairs[job].end());
        rows.insert(rows.end(), frame_rows[job].begin(), frame_rows[job].end());
      }
      out.points = static_cast<int>(pairs.size());
      if (pairs.size() < 50)
        return out;
      scale_m = assignScales(pairs, s.robust_scale_floor_m);
      centre.setZero();
      for (const auto& q : pairs)
        centre += q.source;
      centre /= static_cast<double>(pairs.size());
      A.setZero();
      B.setZero();
      g.setZero();
      Groups iteration_groups, iteration_frames;
      weight.resize(pairs.size());
      weighted_residual.resize(pairs.size());
      weighted.clear();
      by_group.clear();
      by_frame.clear();
      for (std::size_t i = 0; i < pairs.size(); ++i)
      {
        const Pair& q = pairs[i];
        rowOf(i).head<3>() = (q.source - centre).cross(q.normal);
        weight[i] = pairWeight(q);
        weighted_residual[i] = weight[i] * q.residual;
        if (!(weight[i] > 0.0))
          continue;
        weighted.push_back(i);
        if (any_gated)
        {
          by_group[q.group].push_back(i);
          by_frame[q.frame].push_back(i);
        }
      }
      addNormalEquations(rows, N, used, weighted, weight, weighted_residual, A, g);
      fillUpper(A);
      sumGroups(by_group, iteration_groups);
      if (by_frame.size() >= 3)
        sumGroups(by_frame, iteration_frames);
      // An unknown is estimated only where the frames tell it much better than its prior: its data-only sigma,
      // marginal over everything else, is below half the prior's. The pixels are not independent, and model error
      // (a link's mesh, its joints' encoders) moves a whole link's pixels alike: the sigma is the pixels' (the
      // inverse information) widened by the ratio of the camera pose's variance with the links counted (a
      // delete-one-link jackknife) to its pixels' variance, as if there were only as many independent pixels as
      // that ratio leaves. A depth offset and scale also get their own such jackknife (below). A joint's would be
      // no measure: with the one link left out that tells it (the base for the first joint, the flange for the
      // last), it is not told at all, even where the mesh is right.
      // In the step, the priors weigh against the data at that sigma: each prior is strengthened by the ratio, which
      // is the data's information divided by it.
      if (any_gated)
      {
        MatX data = A;
        for (int k = kExtra; k < N; ++k)
          data(k, k) += gated(k) ? 1e-12 * (1.0 + data(k, k)) : kHeld;
        const Eigen::LDLT<MatX> ldlt(data);
        data_cov = ldlt.solve(MatX::Identity(N, N));
        // With three frames or more, each unknown's spread with one frame left out: a joint or time offset that one
        // view's noise makes up is not what the others tell. (Not for the depth offset and scale, which their own
        // jackknife over links covers: the frames' spread held true ones too.)
        const MatX frames_jack = jackknifeCovariance(data, g, VecX::Zero(N), iteration_frames);
        // The ratio, of the pose alone (the other unknowns held): with one link left out and the joint offsets free,
        // a joint's offset and the camera's turn about its axis can become one.
        MatX pose_only = A;
        for (int k = kExtra; k < N; ++k)
          pose_only(k, k) += kHeld;
        const MatX pose_cov = Eigen::LDLT<MatX>(pose_only).solve(MatX::Identity(N, N));
        const MatX jack = jackknifeCovariance(pose_only, g, VecX::Zero(N), iteration_groups);
        const double pose_pixels = pose_cov.topLeftCorner<6, 6>().trace();
        const double pose_links = jack.topLeftCorner<6, 6>().trace();
        const double pose_ratio =
            pose_pixels > 0.0 && std::isfinite(pose_links) ? std::max(1.0, pose_links / pose_pixels) : 1.0;
        for (int k = 0; k < N; ++k)
        {
          double var = pose_ratio * data_cov(k, k);
          if (gated(k) && (k == kDepthOffset || k == kDepthScale))
          {
            // The depth offset's or scale's own jackknife, with the pose beside it (and the other of the pair, the
            // two being told apart only by the robot's depth range): the links' sizes, which tell them apart from
            // the camera's motion, carry the links' mesh error, which the pose's spread does not show.
            std::vector<int> keep{0, 1, 2, 3, 4, 5, k};
            if (gated(kDepthOffset) && gated(kDepthScale))
              keep.push_back(k == kDepthOffset ? kDepthScale : kDepthOffset);
            MatX A_k;
            VecX g_k;
            Groups groups_k;
            restrict(A, g, iteration_groups, keep, A_k, g_k, groups_k);
            for (int i = 6; i < static_cast<int>(keep.size()); ++i)
              A_k(i, i) += 1e-12 * (1.0 + A_k(i, i));
            const MatX jack_k = jackknifeCovariance(A_k, g_k, VecX::Zero(A_k.rows()), groups_k);
            var = std::max(var, jack_k(6, 6));
          }
          if (gated(k) && k != kDepthOffset && k != kDepthScale)
            var = std::max(var, frames_jack(k, k));
          data_sigma(k) = var > 0.0 && std::isfinite(var) ? std::sqrt(var) : 1e9;
          inflation(k) = k >= kExtra && data_cov(k, k) > 0.0 ? std::max(1.0, var / data_cov(k, k)) : 1.0;
        }
        for (int k = kExtra; k < N; ++k)
          if (gated(k))
            observed[k] =
                !insignificant[k] && data_sigma(k) * data_sigma(k) * prior(k) < kObservedVarianceRatio ? 1 : 0;
      }
      MatX M = A;
      VecX rhs = -g;
      for (int k = kExtra; k < N; ++k)
      {
        const double lambda = priorWeight(k) * inflation(k);
        M(k, k) += lambda;
        rhs(k) -= lambda * extra(k - kExtra);
      }
      const Eigen::LDLT<MatX> solver(M);
      VecX x = solver.solve(rhs);
      if (solver.info() != Eigen::Success || !x.allFinite())
        return out;
      // Where the steps shrink by a steady ratio, each going the same part of the way (the robust weights and the
      // pairs along the rays follow the pose), the rest of the way is taken at once: the step is stretched by
      // 1 / (1 - ratio), at most kMaxStretch times, after a step that was not. Only the pose, while nothing else is
      // estimated.
      bool pose_only = true;
      for (int k = kExtra; k < N; ++k)
        pose_only = pose_only && priorWeight(k) >= kHeld;
      const Vec6 raw_step = x.head<6>();
      if (pose_only && !stretched && it > 0 && previous_step.squaredNorm() > 0.0 && raw_step.squaredNorm() > 0.0)
      {
        const double ratio = raw_step.dot(previous_step) / previous_step.squaredNorm();
        const double cosine = raw_step.dot(previous_step) / (raw_step.norm() * previous_step.norm());
        if (cosine > kStretchCosine && ratio > kStretchRatioMin && ratio < kStretchRatioMax)
        {
          x.head<6>() *= std::min(kMaxStretch, 1.0 / (1.0 - ratio));
          stretched = true;
        }
      }
      else
        stretched = false;
      previous_step = raw_step;
      if (any_gated)
      {
        const MatX posterior = solver.solve(MatX::Identity(N, N));
        for (int k = 0; k < N; ++k)
          posterior_sigma(k) = posterior(k, k) > 0.0 ? std::sqrt(inflation(k) * posterior(k, k)) : 0.0;
      }
      Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
      const Eigen::Vector3d w = x.head<3>();
      if (w.norm() > 0.0)
        delta.linear() = Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix();
      delta.translation() = centre + x.segment<3>(3) - delta.linear() * centre;
      out.T_base_camera = delta * T;
      out.T_base_camera.linear() = Eigen::Quaterniond(out.T_base_camera.linear()).normalized().toRotationMatrix();
      for (int k = kExtra; k < N; ++k)
        extra(k - kExtra) = priorWeight(k) >= kHeld ? 0.0 : extra(k - kExtra) + x(k);
      ++out.iterations;
      out.ok = true;
      // Converged: the other unknowns have settled, and the step is below the tolerances, or it moves the robot's
      // pixels (RMS) by less than half the precision that they give (their robust scale over the square root of
      // their count, as if independent): further steps then only follow which pixels a re-render pairs.
      double moved_sq = 0.0;
      for (const auto& q : pairs)
        moved_sq += (delta * q.source - q.source).squaredNorm();
      const double moved_rms = std::sqrt(moved_sq / static_cast<double>(pairs.size()));
      const bool within_tolerances =
          delta.translation().norm() < 2e-5 && Eigen::AngleAxisd(delta.linear()).angle() < 2e-5;
      const bool small_step =
          within_tolerances || moved_rms < 0.5 * scale_m / std::sqrt(static_cast<double>(pairs.size()));
      if (small_step && x.tail(N - kExtra).cwiseAbs().maxCoeff() < 1e-6)
        break;
    }
    bool held_more = false;
    for (int k = kExtra; k < N && pass + 1 < kMaxPasses; ++k)
      if (priorWeight(k) < kHeld && std::abs(extra(k - kExtra)) < kSignificanceSigmas * data_sigma(k))
      {
        insignificant[k] = 1;
        observed[k] = 0;
        extra(k - kExtra) = 0.0;
        held_more = true;
      }
    if (!held_more)
      break;
    out.T_base_camera = T_init;  // the next pass starts over from the refinement's start
    out.iterations = 0;
    out.ok = false;  // until it has refined
  }

  // The uncertainty of the result, from the last association, for the whole state (the pose as a small motion
  // about the robot's centre): the largest of these estimates (by the trace of the pose block).
  // - The sandwich M^-1 B M^-1 of the reweighted least squares (M = sum w J J^T + priors, B = sum w^2 r^2 J J^T):
  //   the pixels' own scatter, as if independent.
  // - A delete-one-group jackknife, the groups being the links (over all frames): model error (a link's mesh, its
  //   joints' encoders) moves a whole link's pixels together, in every frame alike, which no per-pixel figure sees.
  // - With three frames or more, a delete-one-frame jackknife: an error of the robot's kinematics (an encoder offset
  //   held at 0) puts the robot somewhere else in each pose, and the frames then disagree about the camera. On frames
  //   of a robot with the right shape and encoder offsets of 0.1-0.3 deg, five frames solved together were 7 mm off,
  //   and the links' jackknife predicted about 1 mm.
  // - The same sandwich with the pixels of each tile of kTilePx x kTilePx sensor pixels as one cluster (B summed over
  //   the tiles' sums of w r J): the depth errors of neighbouring pixels are shared where a stereo matcher's window
  //   and smoothing spread them, so the pixels count as fewer than they are. A model with one link in view, seen in
  //   one frame, has no jackknife to show it.
  out.centre_base = Eigen::Vector3d::Zero();
  for (const auto& q : pairs)
    out.centre_base += q.target;
  out.centre_base /= static_cast<double>(std::max<std::size_t>(1, pairs.size()));
  A.setZero();
  B.setZero();
  g.setZero();
  Groups groups;
  out.robot_points_base.clear();
  weight.resize(pairs.size());
  weighted_residual.resize(pairs.size());
  std::vector<double> squared_residual(pairs.size());  // w^2 r^2, the weights of B
  weighted.clear();
  by_group.clear();
  by_frame.clear();
  // Per tile: the sum of w r J over its pairs (the first `used` unknowns), and whether it has any.
  const std::size_t tile_count = F * static_cast<std::size_t>(tiles_per_frame);
  std::vector<double> tile_sum(tile_count * static_cast<std::size_t>(used), 0.0);
  std::vector<char> tile_used(tile_count, 0);
  for (std::size_t i = 0; i < pairs.size(); ++i)
  {
    const Pair& q = pairs[i];
    weight[i] = pairWeight(q);
    weighted_residual[i] = weight[i] * q.residual;
    squared_residual[i] = weighted_residual[i] * weighted_residual[i];
    if (!(weight[i] > 0.0))
      continue;
    // The last use of the rows: the pose part is made about the robot's centre in place.
    rowOf(i).head<3>() = (q.target - out.centre_base).cross(q.normal);
    weighted.push_back(i);
    by_group[q.group].push_back(i);
    by_frame[q.frame].push_back(i);
    out.robot_points_base.push_back(q.target);
    Eigen::Map<VecX>(&tile_sum[static_cast<std::size_t>(q.tile) * used], used) +=
        weighted_residual[i] * rowOf(i).head(used);
    tile_used[static_cast<std::size_t>(q.tile)] = 1;
  }
  addNormalEquations(rows, N, used, weighted, weight, weighted_residual, A, g);
  VecX unused = VecX::Zero(N);  // B has no right-hand side
  addNormalEquations(rows, N, used, weighted, squared_residual, weighted_residual, B, unused);
  fillUpper(A);
  fillUpper(B);
  sumGroups(by_group, groups);
  Groups frame_groups;
  if (by_frame.size() >= 3)
    sumGroups(by_frame, frame_groups);
  VecX lambda = VecX::Zero(N);
  for (int k = kExtra; k < N; ++k)
    lambda(k) = priorWeight(k) * inflation(k);
  const MatX M = A + MatX(lambda.asDiagonal());
  VecX prior_pull = VecX::Zero(N);
  for (int k = kExtra; k < N; ++k)
    prior_pull(k) = lambda(k) * extra(k - kExtra);
  out.inliers = static_cast<int>(out.robot_points_base.size());
  out.residual_scale_m = scale_m;
  MatX covariance = MatX::Zero(N, N);
  const Eigen::LDLT<MatX> ldlt(M);
  if (out.inliers >= 50 && ldlt.info() == Eigen::Success)
  {
    const MatX M_inv = ldlt.solve(MatX::Identity(N, N));
    const MatX sandwich = M_inv * B * M_inv;
    covariance = sandwich;
    MatX B_tiles = MatX::Zero(N, N);
    int tiles = 0;
    for (std::size_t t = 0; t < tile_count; ++t)
      if (tile_used[t])
      {
        const Eigen::Map<const VecX> sum(&tile_sum[t * static_cast<std::size_t>(used)], used);
        B_tiles.topLeftCorner(used, used).noalias() += sum * sum.transpose();
        ++tiles;
      }
    if (tiles >= 3)
    {
      const double G = static_cast<double>(tiles);
      const MatX tiled = (G / (G - 1.0)) * (M_inv * B_tiles * M_inv);
      if (tiled.topLeftCorner<6, 6>().trace() > covariance.topLeftCorner<6, 6>().trace())
        covariance = tiled;
    }
    for (const Groups* grouping : {&groups, &frame_groups})
    {
      const MatX jackknife = jackknifeCovariance(M, g, prior_pull, *grouping);
      if (jackknife.topLeftCorner<6, 6>().trace() > covariance.topLeftCorner<6, 6>().trace())
        covariance = jackknife;
    }
    out.covariance = covariance.topLeftCorner<6, 6>();
    out.covariance_valid = out.covariance.allFinite();
  }
  ModelCorrections& c = out.corrections;
  // An estimated unknown reports the sigma of the last step (data and prior fused), one held at 0 the sigma the
  // frames would have given it.
  auto reported = [&](int k) { return prior(k) >= kHeld ? 0.0 : observed[k] ? posterior_sigma(k) : data_sigma(k); };
  c.depth_offset_estimated = s.estimate_depth_offset;
  c.depth_offset_observed = s.estimate_depth_offset && observed[kDepthOffset];
  c.depth_offset_m = extra(kDepthOffset - kExtra);
  c.depth_offset_sigma_m = reported(kDepthOffset);
  c.depth_scale_estimated = s.estimate_depth_scale;
  c.depth_scale_observed = s.estimate_depth_scale && observed[kDepthScale];
  c.depth_scale = 1.0 + extra(kDepthScale - kExtra);
  c.depth_scale_sigma = reported(kDepthScale);
  c.time_offset_estimated = s.estimate_time_offset;
  c.time_offset_observed = time_offset && observed[kTimeOffset];
  c.time_offset_s = extra(kTimeOffset - kExtra);
  c.time_offset_sigma_s = reported(kTimeOffset);
  c.joints.clear();
  for (int j = 0; j < J; ++j)
  {
    JointOffsetEstimate e;
    e.joint = joint_names[j];
    e.estimated = observed[kJoint0 + j] != 0;
    e.observable = data_sigma(kJoint0 + j) * data_sigma(kJoint0 + j) * prior(kJoint0 + j) < kObservedVarianceRatio;
    e.offset_rad = extra(kJoint0 - kExtra + j);
    e.sigma_rad = reported(kJoint0 + j);
    c.joints.push_back(e);
  }
  out.stride_px = stride;
  return out;
}

}  // namespace virtual_sensor_calibration
