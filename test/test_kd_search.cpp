// LabelledKdSearch (the package's own KD-trees) against a brute force and against the labelled kd-tree inside
// pcl::IterativeClosestPoint; the ICP's normal-angle rejection against PCL's surface-normal rejector.
#include "../src/core/labelled_kd_search.h"
#include "../src/core/normal_angle_rejector.h"
#include "../src/core/parallel_correspondences.h"

#include <pcl/conversions.h>
#include <pcl/point_representation.h>
#include <pcl/registration/correspondence_rejection_surface_normal.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_svd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

namespace vsc = virtual_sensor_calibration;

namespace
{
using Point = pcl::PointXYZINormal;
using Cloud = pcl::PointCloud<Point>;
constexpr float kFloatMax = std::numeric_limits<float>::max();

pcl::search::KdTree<Point>::Ptr labelledKdTree(const Cloud::ConstPtr& target)
{
  pcl::search::KdTree<Point>::Ptr tree(new pcl::search::KdTree<Point>(false));
  tree->setEpsilon(0.0f);
  tree->setPointRepresentation(pcl::PointRepresentation<Point>::ConstPtr(new vsc::LabelledRepresentation));
  tree->setInputCloud(target);
  return tree;
}

Point makePoint(float x, float y, float z, float label)
{
  Point p;
  p.x = x;
  p.y = y;
  p.z = z;
  p.intensity = label;
  p.normal_x = p.normal_y = 0.0f;
  p.normal_z = 1.0f;
  p.curvature = 0.0f;
  return p;
}

float sqrDistance(const Point& a, const Point& q)
{
  const float dx = q.x - a.x, dy = q.y - a.y, dz = q.z - a.z;
  return dx * dx + dy * dy + dz * dz;
}

bool valid(const Point& p)
{
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z) && std::isfinite(p.intensity);
}

// The smallest squared distance from q to a valid point of its label (among `subset` if given), or +inf.
float bruteNearest(const Cloud& cloud, const Point& q, const std::vector<int>* subset = nullptr)
{
  float best = std::numeric_limits<float>::infinity();
  const std::size_t n = subset ? subset->size() : cloud.size();
  for (std::size_t k = 0; k < n; ++k)
  {
    const Point& p = cloud[subset ? (*subset)[k] : k];
    if (valid(p) && p.intensity == q.intensity)
      best = std::min(best, sqrDistance(p, q));
  }
  return best;
}

// Checks the nearestKSearch contract for one query (r <= 0: no bound).
void expectNearest(const vsc::LabelledKdSearch& search, const Cloud& cloud, const Point& q, double r,
                   const std::vector<int>* subset = nullptr)
{
  vsc::SearchIndices idx;
  std::vector<float> d;
  const int found = search.nearestKSearch(q, 1, idx, d);
  ASSERT_EQ(idx.size(), 1u);
  ASSERT_EQ(d.size(), 1u);
  const float best = bruteNearest(cloud, q, subset);
  if (std::isfinite(best) && (r <= 0.0 || static_cast<double>(best) <= r * r))
  {
    ASSERT_EQ(found, 1) << "r " << r << " q " << q.x << " " << q.y << " " << q.z << " best " << std::sqrt(best);
    ASSERT_EQ(d[0], best);
    ASSERT_GE(idx[0], 0);
    ASSERT_LT(static_cast<std::size_t>(idx[0]), cloud.size());
    EXPECT_EQ(cloud[idx[0]].intensity, q.intensity);
    EXPECT_EQ(sqrDistance(cloud[idx[0]], q), best);
  }
  else
  {
    ASSERT_EQ(found, 0) << "r " << r << " d " << d[0];
    EXPECT_EQ(idx[0], 0);
    EXPECT_EQ(d[0], kFloatMax);
  }
}

// 2-3 labels: a wide uniform part, a dense cluster, and some NaN points.
Cloud::Ptr randomCloud(std::mt19937& rng, int n, int labels)
{
  Cloud::Ptr cloud(new Cloud);
  std::uniform_real_distribution<float> wide(-1.0f, 1.0f), dense(0.0f, 0.2f), unit(0.0f, 1.0f);
  std::uniform_int_distribution<int> label(0, labels - 1);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int i = 0; i < n; ++i)
  {
    const float l = static_cast<float>(label(rng));
    if (unit(rng) < 0.5f)
      cloud->push_back(makePoint(wide(rng), wide(rng), wide(rng), l));
    else
      cloud->push_back(makePoint(dense(rng), dense(rng) + 0.3f, dense(rng), l));
    if (i % 97 == 0)
      cloud->push_back(makePoint(nan, wide(rng), wide(rng), l));
    if (i % 193 == 0)
      cloud->push_back(makePoint(wide(rng), wide(rng), wide(rng), nan));
  }
  return cloud;
}

// Queries near target points, uniform ones (many outside the bounding box), and labels without points.
std::vector<Point> randomQueries(std::mt19937& rng, const Cloud& cloud, int n, int labels)
{
  std::vector<Point> queries;
  std::uniform_real_distribution<float> offset(-0.05f, 0.05f), far(-1.6f, 1.6f), unit(0.0f, 1.0f);
  std::uniform_int_distribution<std::size_t> pick(0, cloud.size() - 1);
  std::uniform_int_distribution<int> label(0, labels);  // `labels` has no point
  for (int i = 0; i < n; ++i)
  {
    Point q;
    if (unit(rng) < 0.6f)
    {
      q = cloud[pick(rng)];
      if (!valid(q))
        q = makePoint(0.1f, 0.4f, 0.1f, 0.0f);
      const float s = unit(rng) < 0.5f ? 0.2f : 1.0f;
      q.x += s * offset(rng);
      q.y += s * offset(rng);
      q.z += s * offset(rng);
    }
    else
      q = makePoint(far(rng), far(rng), far(rng), static_cast<float>(label(rng)));
    queries.push_back(q);
  }
  return queries;
}

// Points on the surface of a box (half sizes h) turned by R about c, and on a sphere next to it.
void sampleShape(std::mt19937& rng, const Eigen::Vector3f& c, const Eigen::Matrix3f& R, const Eigen::Vector3f& h,
                 int n, float label, Cloud& out)
{
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::uniform_int_distribution<int> face(0, 5);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (int i = 0; i < n; ++i)
  {
    Eigen::Vector3f p;
    if (i % 4 == 3)
    {
      p = Eigen::Vector3f(g(rng), g(rng), g(rng)).normalized() * 0.08f + Eigen::Vector3f(h.x() + 0.12f, 0.0f, 0.0f);
    }
    else
    {
      const int f = face(rng);
      p = Eigen::Vector3f(u(rng), u(rng), u(rng)).cwiseProduct(h);
      p(f / 2) = (f % 2 ? 1.0f : -1.0f) * h(f / 2);
    }
    const Eigen::Vector3f w = R * p + c;
    out.push_back(makePoint(w.x(), w.y(), w.z(), label));
  }
}

Eigen::Matrix3f rotation(float ax, float ay, float az)
{
  return (Eigen::AngleAxisf(az, Eigen::Vector3f::UnitZ()) * Eigen::AngleAxisf(ay, Eigen::Vector3f::UnitY()) *
          Eigen::AngleAxisf(ax, Eigen::Vector3f::UnitX()))
      .toRotationMatrix();
}

// A labelled target (3 labels) and a source: other samples of the same shapes, moved by the inverse of T.
void labelledPair(std::mt19937& rng, int per_label, const Eigen::Matrix4f& T, Cloud::Ptr& source, Cloud::Ptr& target)
{
  source.reset(new Cloud);
  target.reset(new Cloud);
  const Eigen::Vector3f centres[3] = {{0.0f, 0.0f, 1.0f}, {0.35f, 0.1f, 1.2f}, {-0.3f, 0.05f, 0.9f}};
  const Eigen::Matrix3f turns[3] = {rotation(0.1f, 0.2f, 0.3f), rotation(-0.4f, 0.1f, 0.8f), rotation(0.3f, -0.5f, -0.2f)};
  const Eigen::Vector3f halves[3] = {{0.12f, 0.08f, 0.05f}, {0.06f, 0.1f, 0.07f}, {0.09f, 0.05f, 0.11f}};
  for (int l = 0; l < 3; ++l)
    sampleShape(rng, centres[l], turns[l], halves[l], per_label, static_cast<float>(l), *target);
  // Three quarters of the target points with 0.5 mm noise.
  std::normal_distribution<float> noise(0.0f, 5e-4f);
  const Eigen::Matrix4f inv = T.inverse();
  for (std::size_t i = 0; i < target->size(); ++i)
  {
    if (i % 4 == 0)
      continue;
    Point q = (*target)[i];
    q.getVector3fMap() = (inv * q.getVector4fMap()).head<3>() + Eigen::Vector3f(noise(rng), noise(rng), noise(rng));
    source->push_back(q);
  }
}

Eigen::Matrix4f smallTransform()
{
  Eigen::Matrix4f T = Eigen::Matrix4f::Identity();
  T.topLeftCorner<3, 3>() = rotation(0.02f, -0.03f, 0.025f);
  T.topRightCorner<3, 1>() = Eigen::Vector3f(0.015f, -0.01f, 0.02f);
  return T;
}
}  // namespace

TEST(LabelledKdSearch, MatchesBruteForceAtSeveralRadii)
{
  std::mt19937 rng(7);
  for (int labels : {2, 3})
  {
    const Cloud::Ptr cloud = randomCloud(rng, 4000, labels);
    vsc::LabelledKdSearch search;
    search.setInputCloud(cloud);
    EXPECT_EQ(search.labelCount(), static_cast<std::size_t>(labels));
    const std::vector<Point> queries = randomQueries(rng, *cloud, 3000, labels);
    for (double r : {0.15, 0.06, 0.025, 0.012, 0.5, 0.0})
    {
      search.setSearchRadius(r);
      EXPECT_EQ(search.getSearchRadius(), r);
      for (const Point& q : queries)
        expectNearest(search, *cloud, q, r);
    }
  }
}

TEST(LabelledKdSearch, EmptyCloudAndNoValidPoint)
{
  const Point q = makePoint(0.0f, 0.0f, 0.0f, 0.0f);
  vsc::SearchIndices idx;
  std::vector<float> d;
  vsc::LabelledKdSearch unset(0.1);
  EXPECT_EQ(unset.nearestKSearch(q, 1, idx, d), 0);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_EQ(d[0], kFloatMax);

  const float nan = std::numeric_limits<float>::quiet_NaN();
  Cloud::Ptr empty(new Cloud), invalid(new Cloud);
  invalid->push_back(makePoint(nan, 0.0f, 0.0f, 0.0f));
  invalid->push_back(makePoint(0.0f, 0.0f, 0.0f, nan));
  for (const Cloud::Ptr& cloud : {empty, invalid})
    for (double r : {0.1, 0.0})  // bounded, and unbounded
    {
      vsc::LabelledKdSearch search(r);
      search.setInputCloud(cloud);
      EXPECT_EQ(search.nearestKSearch(q, 1, idx, d), 0);
      ASSERT_EQ(idx.size(), 1u);
      EXPECT_EQ(idx[0], 0);
      EXPECT_EQ(d[0], kFloatMax);
      EXPECT_EQ(search.nearestKSearch(q, 3, idx, d), 0);
      EXPECT_EQ(search.radiusSearch(q, 0.05, idx, d), 0);
      EXPECT_TRUE(idx.empty());
    }
}

TEST(LabelledKdSearch, OnePoint)
{
  Cloud::Ptr cloud(new Cloud);
  cloud->push_back(makePoint(0.5f, -0.2f, 1.0f, 2.0f));
  vsc::LabelledKdSearch search(0.05);
  search.setInputCloud(cloud);
  for (float dx : {0.0f, 0.01f, -0.03f, 0.049f, 0.051f, 0.2f, -5.0f})
    for (float label : {2.0f, 1.0f})
      expectNearest(search, *cloud, makePoint(0.5f + dx, -0.2f + dx * 0.3f, 1.0f - dx * 0.2f, label), 0.05);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  vsc::SearchIndices idx;
  std::vector<float> d;
  EXPECT_EQ(search.nearestKSearch(makePoint(nan, -0.2f, 1.0f, 2.0f), 1, idx, d), 0);
  EXPECT_EQ(d[0], kFloatMax);
  EXPECT_EQ(search.nearestKSearch(makePoint(0.5f, -0.2f, 1.0f, nan), 1, idx, d), 0);
}

TEST(LabelledKdSearch, QueriesOutsideTheBoundingBox)
{
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 1.0f), out(-0.04f, 0.04f);
  Cloud::Ptr cloud(new Cloud);
  for (int i = 0; i < 1000; ++i)
    cloud->push_back(makePoint(u(rng), u(rng), u(rng), static_cast<float>(i % 2)));
  vsc::LabelledKdSearch search(0.03);
  search.setInputCloud(cloud);
  for (int i = 0; i < 3000; ++i)
  {
    // On a face of the unit box, pushed out (or in) by up to 4 cm.
    Point q = makePoint(u(rng), u(rng), u(rng), static_cast<float>(i % 2));
    const int axis = i % 3;
    float* c = axis == 0 ? &q.x : axis == 1 ? &q.y : &q.z;
    *c = (i % 6 < 3 ? 0.0f : 1.0f) + out(rng);
    expectNearest(search, *cloud, q, 0.03);
  }
  for (float big : {1e3f, -1e6f, 1e30f, std::numeric_limits<float>::infinity()})
    expectNearest(search, *cloud, makePoint(big, 0.5f, 0.5f, 0.0f), 0.03);
}

// Many points at one place (a cell whose points do not spread along any axis) and a few around them.
TEST(LabelledKdSearch, ManyPointsAtOnePlace)
{
  Cloud::Ptr cloud(new Cloud);
  for (int i = 0; i < 300; ++i)
    cloud->push_back(makePoint(0.5f, 0.25f, 1.0f, 0.0f));
  for (int i = 0; i < 40; ++i)
    cloud->push_back(makePoint(0.5f + 0.01f * static_cast<float>(i % 7), 0.25f, 1.0f - 0.005f * static_cast<float>(i),
                               0.0f));
  vsc::LabelledKdSearch search(0.02);
  search.setInputCloud(cloud);
  for (const Point& q : {makePoint(0.5f, 0.25f, 1.0f, 0.0f), makePoint(0.51f, 0.25f, 0.99f, 0.0f),
                         makePoint(0.47f, 0.26f, 1.01f, 0.0f), makePoint(0.6f, 0.25f, 0.9f, 0.0f)})
    expectNearest(search, *cloud, q, 0.02);
  vsc::SearchIndices idx;
  std::vector<float> d;
  EXPECT_EQ(search.radiusSearch(makePoint(0.5f, 0.25f, 1.0f, 0.0f), 1e-4, idx, d), 301);  // the 300 and one more
}

TEST(LabelledKdSearch, ClustersFarApart)
{
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  Cloud::Ptr cloud(new Cloud);
  // A few dense clusters spread over a 2 km box.
  for (int c = 0; c < 8; ++c)
  {
    const Eigen::Vector3f centre(1000.0f * (c & 1 ? 1 : -1), 1000.0f * (c & 2 ? 1 : -1), 1000.0f * (c & 4 ? 1 : -1));
    for (int i = 0; i < 400; ++i)
      cloud->push_back(makePoint(centre.x() + 0.1f * u(rng), centre.y() + 0.1f * u(rng), centre.z() + 0.1f * u(rng),
                                 static_cast<float>(i % 3)));
  }
  vsc::LabelledKdSearch search(0.01);
  search.setInputCloud(cloud);
  std::uniform_int_distribution<std::size_t> pick(0, cloud->size() - 1);
  for (int i = 0; i < 2000; ++i)
  {
    Point q = (*cloud)[pick(rng)];
    q.x += 0.01f * u(rng);
    q.y += 0.01f * u(rng);
    q.z += 0.01f * u(rng);
    expectNearest(search, *cloud, q, 0.01);
  }
}

TEST(LabelledKdSearch, IndicesSubset)
{
  std::mt19937 rng(13);
  const Cloud::Ptr cloud = randomCloud(rng, 2000, 3);
  pcl::IndicesPtr subset(new vsc::SearchIndices);
  for (std::size_t i = 0; i < cloud->size(); i += 3)
    subset->push_back(static_cast<int>(i));
  const std::vector<int> plain(subset->begin(), subset->end());
  vsc::LabelledKdSearch search(0.06);
  search.setInputCloud(cloud, subset);
  for (const Point& q : randomQueries(rng, *cloud, 2000, 3))
    expectNearest(search, *cloud, q, 0.06, &plain);
}

TEST(LabelledKdSearch, OtherSearchMethods)
{
  std::mt19937 rng(17);
  const Cloud::Ptr cloud = randomCloud(rng, 1500, 3);
  vsc::LabelledKdSearch search(0.1);
  search.setInputCloud(cloud);
  search.setSortedResults(true);
  const pcl::search::KdTree<Point>::Ptr tree = labelledKdTree(cloud);
  vsc::SearchIndices idx, ref_idx;
  std::vector<float> d, ref_d;

  // By index: the point itself (or no neighbour for an invalid one).
  for (int i = 0; i < static_cast<int>(cloud->size()); i += 7)
  {
    const int found = search.nearestKSearch(i, 1, idx, d);
    if (valid((*cloud)[i]))
    {
      ASSERT_EQ(found, 1);
      EXPECT_EQ(d[0], 0.0f);
      EXPECT_EQ(sqrDistance((*cloud)[idx[0]], (*cloud)[i]), 0.0f);
    }
    else
      EXPECT_EQ(found, 0);
    EXPECT_EQ(search.nearestKSearch(*cloud, i, 1, idx, d), found);
  }

  const std::vector<Point> queries = randomQueries(rng, *cloud, 500, 3);
  for (const Point& q : queries)
  {
    // k > 1 within the radius: the k nearest of the label within 0.1 m, nearest first.
    const int k = search.nearestKSearch(q, 4, idx, d);
    std::vector<float> within;
    for (const Point& p : *cloud)
      if (valid(p) && p.intensity == q.intensity && sqrDistance(p, q) <= 0.01f)
        within.push_back(sqrDistance(p, q));
    std::sort(within.begin(), within.end());
    ASSERT_EQ(k, static_cast<int>(std::min<std::size_t>(4, within.size())));
    for (int j = 0; j < k; ++j)
    {
      EXPECT_EQ(d[j], within[j]);
      EXPECT_EQ(sqrDistance((*cloud)[idx[j]], q), d[j]);
    }
    if (k == 0)
    {
      ASSERT_EQ(d.size(), 1u);
      EXPECT_EQ(d[0], kFloatMax);
    }

    for (double radius : {0.02, 0.1, 0.3})
    {
      const int n = search.radiusSearch(q, radius, idx, d);
      std::vector<float> brute;
      for (const Point& p : *cloud)
        if (valid(p) && p.intensity == q.intensity && sqrDistance(p, q) <= static_cast<float>(radius * radius))
          brute.push_back(sqrDistance(p, q));
      std::sort(brute.begin(), brute.end());
      ASSERT_EQ(n, static_cast<int>(brute.size())) << radius;
      for (int j = 0; j < n; ++j)
      {
        EXPECT_FLOAT_EQ(d[j], brute[j]);
        EXPECT_EQ((*cloud)[idx[j]].intensity, q.intensity);
      }
      const int capped = search.radiusSearch(q, radius, idx, d, 2);
      EXPECT_EQ(capped, std::min(n, 2));
      for (int j = 0; j < capped; ++j)
        EXPECT_FLOAT_EQ(d[j], brute[j]);
    }
  }
}

TEST(LabelledKdSearch, NoRadiusBehavesLikeTheLabelledKdTree)
{
  std::mt19937 rng(19);
  const Cloud::Ptr cloud = randomCloud(rng, 1500, 2);
  vsc::LabelledKdSearch search;
  search.setInputCloud(cloud);
  const pcl::search::KdTree<Point>::Ptr tree = labelledKdTree(cloud);
  vsc::SearchIndices idx, ref_idx;
  std::vector<float> d, ref_d;
  int absent = 0;
  for (const Point& q : randomQueries(rng, *cloud, 500, 2))
    for (int k : {1, 4})
    {
      if (q.intensity >= 2.0f)
      {
        // A label without points: no neighbour (the 4-D tree would give one of another label, 1000 m away).
        EXPECT_EQ(search.nearestKSearch(q, k, idx, d), 0);
        ASSERT_EQ(d.size(), 1u);
        EXPECT_EQ(d[0], kFloatMax);
        ++absent;
        continue;
      }
      ASSERT_EQ(search.nearestKSearch(q, k, idx, d), tree->nearestKSearch(q, k, ref_idx, ref_d));
      EXPECT_EQ(d, ref_d);
      for (std::size_t j = 0; j < idx.size(); ++j)  // ties may pick another point at the same distance
        EXPECT_EQ(sqrDistance((*cloud)[idx[j]], q), sqrDistance((*cloud)[ref_idx[j]], q));
    }
  EXPECT_GT(absent, 0) << "the queries include a label without points";
}

TEST(LabelledKdSearch, IcpGivesTheKdTreeResult)
{
  std::mt19937 rng(23);
  const Eigen::Matrix4f T_true = smallTransform();
  Cloud::Ptr source, target;
  labelledPair(rng, 700, T_true, source, target);
  const std::vector<double> schedule = {0.15, 0.06, 0.025, 0.012};

  auto run = [&](const pcl::search::KdTree<Point>::Ptr& tree, vsc::LabelledKdSearch* search) {
    pcl::IterativeClosestPoint<Point, Point> icp;
    icp.setInputSource(source);
    icp.setInputTarget(target);
    icp.setSearchMethodTarget(tree, true);
    icp.setTransformationEstimation(pcl::registration::TransformationEstimationSVD<Point, Point>::Ptr(
        new pcl::registration::TransformationEstimationSVD<Point, Point>));
    icp.setMaximumIterations(30);
    icp.setTransformationEpsilon(1e-10);
    icp.setEuclideanFitnessEpsilon(1e-12);
    Eigen::Matrix4f T = Eigen::Matrix4f::Identity();
    Cloud aligned;
    for (double distance : schedule)
    {
      if (search)
        search->setSearchRadius(distance);
      icp.setMaxCorrespondenceDistance(distance);
      icp.align(aligned, T);
      T = icp.getFinalTransformation();
    }
    return T;
  };

  const Eigen::Matrix4f T_tree = run(labelledKdTree(target), nullptr);
  vsc::LabelledKdSearch::Ptr search(new vsc::LabelledKdSearch);
  search->setInputCloud(target);
  const Eigen::Matrix4f T_search = run(search, search.get());
  EXPECT_LT((T_tree - T_search).cwiseAbs().maxCoeff(), 1e-5) << "kd-tree\n" << T_tree << "\nLabelledKdSearch\n" << T_search;
  // Sanity: the registration recovers the transform.
  EXPECT_LT((T_search.topRightCorner<3, 1>() - T_true.topRightCorner<3, 1>()).norm(), 2e-3);
  EXPECT_LT((T_search.topLeftCorner<3, 3>() - T_true.topLeftCorner<3, 3>()).norm(), 1e-2);
}

int main(int argc, char** argv)
{
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}

// The ICP's normal-angle rejection keeps what PCL's surface-normal rejector keeps when fed as ICP feeds it (the
// clouds as blobs), in the same order, at several angles; also when its input and output are one list.
TEST(NormalAngleRejector, KeepsWhatPclsSurfaceNormalRejectorKeeps)
{
  std::mt19937 rng(5);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  auto randomCloud = [&](std::size_t n) {
    Cloud::Ptr cloud(new Cloud);
    for (std::size_t i = 0; i < n; ++i)
    {
      Point p;
      p.x = gauss(rng), p.y = gauss(rng), p.z = gauss(rng);
      const Eigen::Vector3f normal = Eigen::Vector3f(gauss(rng), gauss(rng), gauss(rng)).normalized();
      p.normal_x = normal.x(), p.normal_y = normal.y(), p.normal_z = normal.z();
      cloud->push_back(p);
    }
    return cloud;
  };
  const Cloud::Ptr source = randomCloud(400), target = randomCloud(300);
  pcl::CorrespondencesPtr all(new pcl::Correspondences);
  std::uniform_int_distribution<int> in_source(0, 399), in_target(0, 299);
  for (int i = 0; i < 2000; ++i)
    all->emplace_back(in_source(rng), in_target(rng), 0.0f);
  pcl::PCLPointCloud2::Ptr source_blob(new pcl::PCLPointCloud2), target_blob(new pcl::PCLPointCloud2);
  pcl::toPCLPointCloud2(*source, *source_blob);
  pcl::toPCLPointCloud2(*target, *target_blob);
  vsc::NormalAngleRejector::Estimation::Ptr estimation(new vsc::NormalAngleRejector::Estimation);
  estimation->setInputSource(source);
  estimation->setInputTarget(target);
  for (const double angle_deg : {10.0, 45.0, 90.0, 150.0})
  {
    const double cosine = std::cos(angle_deg * M_PI / 180.0);
    pcl::registration::CorrespondenceRejectorSurfaceNormal theirs;
    theirs.setThreshold(cosine);
    theirs.setSourcePoints(source_blob);
    theirs.setSourceNormals(source_blob);
    theirs.setTargetPoints(target_blob);
    theirs.setTargetNormals(target_blob);
    theirs.setInputCorrespondences(all);
    pcl::Correspondences expected;
    theirs.getCorrespondences(expected);

    vsc::NormalAngleRejector ours(estimation, cosine);
    ours.setInputCorrespondences(all);
    pcl::Correspondences kept;
    ours.getCorrespondences(kept);
    pcl::Correspondences in_place = *all;
    ours.getRemainingCorrespondences(in_place, in_place);

    EXPECT_GT(expected.size(), 0u) << angle_deg;
    EXPECT_LT(expected.size(), all->size()) << angle_deg;
    for (const pcl::Correspondences* list : {&kept, &in_place})
    {
      ASSERT_EQ(list->size(), expected.size()) << angle_deg;
      for (std::size_t i = 0; i < expected.size(); ++i)
      {
        EXPECT_EQ((*list)[i].index_query, expected[i].index_query) << angle_deg << " " << i;
        EXPECT_EQ((*list)[i].index_match, expected[i].index_match) << angle_deg << " " << i;
      }
    }
  }
}

// The ICP's correspondence search on several threads finds PCL's serial correspondences, in the same order, with the
// package's search and with PCL's kd-tree; also with source indices that skip points, and with too few points to share.
TEST(ParallelCorrespondenceEstimation, FindsWhatPclsSerialSearchFinds)
{
  std::mt19937 rng(9);
  std::normal_distribution<float> gauss(0.0f, 0.2f);
  auto randomCloud = [&](std::size_t n, float label_of_odd) {
    Cloud::Ptr cloud(new Cloud);
    for (std::size_t i = 0; i < n; ++i)
    {
      Point p;
      p.x = gauss(rng), p.y = gauss(rng), p.z = gauss(rng);
      p.intensity = i % 2 ? label_of_odd : 0.0f;
      cloud->push_back(p);
    }
    return cloud;
  };
  const Cloud::Ptr source = randomCloud(5000, 1.0f), target = randomCloud(3000, 1.0f);
  pcl::IndicesPtr every_third(new pcl::Indices);
  for (int i = 0; i < 5000; i += 3)
    every_third->push_back(i);
  vsc::LabelledKdSearch::Ptr ours_tree(new vsc::LabelledKdSearch(0.05));
  ours_tree->setInputCloud(target);
  pcl::search::KdTree<Point>::Ptr pcl_tree(new pcl::search::KdTree<Point>(false));
  pcl_tree->setInputCloud(target);
  for (const pcl::search::KdTree<Point>::Ptr& tree : {pcl::search::KdTree<Point>::Ptr(ours_tree), pcl_tree})
    for (const pcl::IndicesPtr& indices : {pcl::IndicesPtr(), every_third})
      for (const std::size_t n : {std::size_t{5000}, std::size_t{300}})
      {
        Cloud::Ptr part(new Cloud);
        part->insert(part->end(), source->begin(), source->begin() + static_cast<std::ptrdiff_t>(n));
        auto search = [&](pcl::registration::CorrespondenceEstimation<Point, Point, float>& estimation) {
          estimation.setInputSource(part);
          estimation.setInputTarget(target);
          estimation.setSearchMethodTarget(tree, true);
          if (indices && n == 5000)
            estimation.setIndicesSource(indices);
          pcl::Correspondences found;
          estimation.determineCorrespondences(found, 0.05);
          return found;
        };
        pcl::registration::CorrespondenceEstimation<Point, Point, float> serial;
        const pcl::Correspondences expected = search(serial);
        ASSERT_GT(expected.size(), 0u);
        ASSERT_LT(expected.size(), indices && n == 5000 ? indices->size() : n);
        for (const int threads : {1, 2, 3})
        {
          vsc::ParallelCorrespondenceEstimation parallel(threads);
          const pcl::Correspondences found = search(parallel);
          ASSERT_EQ(found.size(), expected.size()) << threads << " threads, " << n << " points";
          for (std::size_t i = 0; i < expected.size(); ++i)
          {
            EXPECT_EQ(found[i].index_query, expected[i].index_query) << threads << " " << i;
            EXPECT_EQ(found[i].index_match, expected[i].index_match) << threads << " " << i;
            EXPECT_EQ(found[i].distance, expected[i].distance) << threads << " " << i;
          }
        }
      }
}
