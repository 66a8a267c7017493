#include "virtual_sensor_calibration/core/robot_model.h"

#include <urdf_parser/urdf_parser.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <dirent.h>
#include <sys/stat.h>

namespace virtual_sensor_calibration
{
namespace
{
bool isFile(const std::string& path)
{
  struct stat st;
  return stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

bool isDir(const std::string& path)
{
  struct stat st;
  return stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::string dirName(const std::string& path)
{
  const auto slash = path.find_last_of('/');
  if (slash == std::string::npos)
    return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}

// The name a package.xml declares (its first <name> element), or "" if `dir` holds none.
std::string declaredPackageName(const std::string& dir)
{
  if (!isFile(dir + "/package.xml"))
    return "";
  std::ifstream in(dir + "/package.xml");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string xml = ss.str();
  const auto open = xml.find("<name>");
  const auto close = open == std::string::npos ? open : xml.find("</name>", open);
  if (close == std::string::npos)
    return "";
  const std::string name = xml.substr(open + 6, close - open - 6);
  const auto first = name.find_first_not_of(" \t\r\n");
  return first == std::string::npos ? "" : name.substr(first, name.find_last_not_of(" \t\r\n") - first + 1);
}

// A package directory found on ROS_PACKAGE_PATH, as rospack finds it: a directory whose package.xml declares
// that name (its directory may be named otherwise), searched to a small depth. A package does not nest
// packages, and hidden or CATKIN_IGNORE'd directories are not searched.
std::string findOnRosPackagePath(const std::string& package)
{
  const char* env = std::getenv("ROS_PACKAGE_PATH");
  if (!env)
    return "";
  std::function<std::string(const std::string&, int)> search = [&](const std::string& dir, int depth) -> std::string {
    if (isFile(dir + "/package.xml"))
      return declaredPackageName(dir) == package ? dir : "";
    if (depth <= 0 || isFile(dir + "/CATKIN_IGNORE"))
      return "";
    std::vector<std::string> children;
    if (DIR* d = opendir(dir.c_str()))
    {
      while (const dirent* entry = readdir(d))
      {
        const std::string child = entry->d_name;
        if (!child.empty() && child[0] != '.' && isDir(dir + "/" + child))
          children.push_back(child);
      }
      closedir(d);
    }
    std::sort(children.begin(), children.end());
    for (const auto& child : children)
    {
      std::string found = search(dir + "/" + child, depth - 1);
      if (!found.empty())
        return found;
    }
    return "";
  };
  std::vector<std::string> roots;
  std::stringstream paths(env);
  std::string root;
  while (std::getline(paths, root, ':'))
    if (!root.empty())
      roots.push_back(root);
  // The common layout first: the package in a directory of its own name.
  for (const auto& r : roots)
  {
    if (declaredPackageName(r) == package)
      return r;
    if (declaredPackageName(r + "/" + package) == package)
      return r + "/" + package;
  }
  for (const auto& r : roots)
  {
    std::string found = search(r, 2);
    if (!found.empty())
      return found;
  }
  for (const auto& r : roots)
    if (isDir(r + "/src/" + package))
      return r + "/src/" + package;
  return "";
}

// A package beside a URDF file, for a description used outside a ROS workspace (copied, or not built): the
// URDF's directory or one of its ancestors that declares the package in its package.xml or carries its name, or a
// directory of that name within one of them (a sibling of the URDF's package), up to kLevels levels up. A match
// counts only where the mesh is there too (the caller checks).
std::string findBesideUrdf(const std::string& package, const std::string& urdf_dir)
{
  constexpr int kLevels = 4;
  char* real = realpath(urdf_dir.c_str(), nullptr);
  if (!real)
    return "";
  std::string dir = real;
  std::free(real);
  for (int level = 0; level <= kLevels; ++level)
  {
    const std::string base = dir.substr(dir.find_last_of('/') + 1);
    if (declaredPackageName(dir) == package || base == package)
      return dir;
    if (isDir(dir + "/" + package))
      return dir + "/" + package;
    if (dir == "/" || dir.empty())
      break;
    dir = dirName(dir);
  }
  return "";
}

Eigen::Isometry3d toIsometry(const urdf::Pose& p)
{
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(p.position.x, p.position.y, p.position.z);
  T.linear() = Eigen::Quaterniond(p.rotation.w, p.rotation.x, p.rotation.y, p.rotation.z).normalized().toRotationMatrix();
  return T;
}

}  // namespace

std::string RobotModel::resolveUri(const std::string& uri, const std::string& urdf_dir, const RobotModelOptions& options)
{
  const std::string pkg_prefix = "package://";
  const std::string file_prefix = "file://";
  if (uri.compare(0, pkg_prefix.size(), pkg_prefix) == 0)
  {
    const std::string rest = uri.substr(pkg_prefix.size());
    const auto slash = rest.find('/');
    const std::string package = rest.substr(0, slash);
    const std::string relative = slash == std::string::npos ? "" : rest.substr(slash);
    std::string dir;
    const auto mapped = options.package_dirs.find(package);
    if (mapped != options.package_dirs.end())
      dir = mapped->second;
    if (dir.empty() && options.package_resolver)
      dir = options.package_resolver(package);
    if (dir.empty())
      dir = findOnRosPackagePath(package);
    if (!dir.empty() && isFile(dir + relative))
      return dir + relative;
    if (!urdf_dir.empty())
    {
      const std::string beside = findBesideUrdf(package, urdf_dir);
      if (!beside.empty() && isFile(beside + relative))
        return beside + relative;
    }
    return "";
  }
  if (uri.compare(0, file_prefix.size(), file_prefix) == 0)
  {
    const std::string path = uri.substr(file_prefix.size());
    return isFile(path) ? path : "";
  }
  if (!uri.empty() && uri[0] == '/')
    return isFile(uri) ? uri : "";
  if (uri.find("://") != std::string::npos)
    return "";  // an unsupported scheme
  const std::string path = (urdf_dir.empty() ? std::string(".") : urdf_dir) + "/" + uri;
  return isFile(path) ? path : "";
}

std::shared_ptr<RobotModel> RobotModel::fromUrdfFile(const std::string& path, const RobotModelOptions& options)
{
  std::ifstream in(path);
  if (!in)
    throw InputError("URDF file '" + path + "': cannot be opened");
  std::stringstream ss;
  ss << in.rdbuf();
  if (ss.str().empty())
    throw InputError("URDF file '" + path + "': is empty");
  std::vector<std::string> dirs{dirName(path)};
  struct stat st;
  if (lstat(path.c_str(), &st) == 0 && S_ISLNK(st.st_mode))
    if (char* real = realpath(path.c_str(), nullptr))
    {
      const std::string target_dir = dirName(real);
      std::free(real);
      if (target_dir != dirs.front())
        dirs.push_back(target_dir);
    }
  try
  {
    return fromUrdf(ss.str(), options, dirs);
  }
  catch (const InputError& e)
  {
    throw InputError("URDF file '" + path + "': " + e.what());
  }
}

namespace
{
// A xacro file given where a URDF belongs would parse: urdfdom skips the xacro elements, and the robot comes out with
// some links or none. Outside comments, a `<xacro:` element or a `${...}` or `$(...)` substitution is xacro's.
void checkNotXacro(const std::string& xml)
{
  std::string text;
  for (std::size_t i = 0; i < xml.size();)
  {
    const std::size_t open = xml.find("<!--", i);
    text.append(xml, i, open == std::string::npos ? std::string::npos : open - i);
    if (open == std::string::npos)
      break;
    const std::size_t close = xml.find("-->", open + 4);
    i = close == std::string::npos ? xml.size() : close + 3;
  }
  for (const char* mark : {"<xacro:", "${", "$("})
  {
    const std::size_t at = text.find(mark);
    if (at == std::string::npos)
      continue;
    const std::string excerpt = text.substr(at, std::min<std::size_t>(40, text.find_first_of("\n>", at) - at + 1));
    throw InputError("is a xacro file, not a URDF (it holds '" + excerpt +
                     "'); expand it first: rosrun xacro xacro ROBOT.urdf.xacro > ROBOT.urdf");
  }
}
}  // namespace

std::shared_ptr<RobotModel> RobotModel::fromUrdfString(const std::string& urdf_xml, const RobotModelOptions& options,
                                                       const std::string& urdf_dir)
{
  return fromUrdf(urdf_xml, options, {urdf_dir});
}

std::shared_ptr<RobotModel> RobotModel::fromUrdf(const std::string& urdf_xml, const RobotModelOptions& options,
                                                 const std::vector<std::string>& urdf_dirs)
{
  checkNotXacro(urdf_xml);
  const urdf::ModelInterfaceSharedPtr urdf = urdf::parseURDF(urdf_xml);
  if (!urdf)
    throw InputError("invalid URDF (urdfdom could not parse it)");
  const urdf::LinkConstSharedPtr root = urdf->getRoot();
  if (!root)
    throw InputError("invalid URDF: no root link");

  std::shared_ptr<RobotModel> model(new RobotModel());
  model->name_ = urdf->getName();
  model->root_link_ = root->name;

  // Breadth-first over the tree, so every joint comes after its parent link's joint.
  std::map<std::string, int> link_index;
  std::vector<urdf::LinkConstSharedPtr> order{root};
  for (std::size_t i = 0; i < order.size(); ++i)
  {
    link_index[order[i]->name] = static_cast<int>(i);
    model->link_names_.push_back(order[i]->name);
    for (const auto& child : order[i]->child_links)
      order.push_back(child);
  }
  for (std::size_t i = 1; i < order.size(); ++i)
  {
    const urdf::JointConstSharedPtr& uj = order[i]->parent_joint;
    Joint j;
    j.name = uj->name;
    j.parent_link = link_index.at(uj->parent_link_name);
    j.child_link = static_cast<int>(i);
    j.T_parent_joint = toIsometry(uj->parent_to_joint_origin_transform);
    j.axis = Eigen::Vector3d(uj->axis.x, uj->axis.y, uj->axis.z);
    switch (uj->type)
    {
      case urdf::Joint::REVOLUTE:
      case urdf::Joint::CONTINUOUS:
        j.type = JointType::Revolute;
        break;
      case urdf::Joint::PRISMATIC:
        j.type = JointType::Prismatic;
        break;
      case urdf::Joint::FLOATING:
      case urdf::Joint::PLANAR:
        logMessage(LogLevel::Warn, "joint '" + j.name + "' is floating or planar; it is held fixed at its origin");
        j.type = JointType::Fixed;
        break;
      default:
        j.type = JointType::Fixed;
    }
    if (j.type != JointType::Fixed)
    {
      if (j.axis.norm() < 1e-9)
        throw InputError("joint '" + j.name + "' has a zero axis");
      j.axis.normalize();
    }
    if (uj->limits && uj->type != urdf::Joint::CONTINUOUS && uj->limits->upper > uj->limits->lower)
    {
      j.has_limits = true;
      j.lower = uj->limits->lower;
      j.upper = uj->limits->upper;
    }
    if (uj->mimic && j.type != JointType::Fixed)
    {
      j.mimic_of = uj->mimic->joint_name;
      j.multiplier = uj->mimic->multiplier;
      j.offset = uj->mimic->offset;
    }
    model->joints_.push_back(j);
  }
  std::set<std::string> joint_names;
  for (const auto& j : model->joints_)
    joint_names.insert(j.name);
  for (const auto& j : model->joints_)
  {
    if (!j.mimic_of.empty() && !joint_names.count(j.mimic_of))
      throw InputError("joint '" + j.name + "' mimics unknown joint '" + j.mimic_of + "'");
    if (j.type != JointType::Fixed && j.mimic_of.empty())
      model->active_joints_.push_back(j.name);
  }
  // Mimic chains must end at an active joint.
  for (const auto& j : model->joints_)
  {
    std::string at = j.mimic_of;
    for (int hops = 0; !at.empty(); ++hops)
    {
      if (hops > static_cast<int>(model->joints_.size()))
        throw InputError("joint '" + j.name + "': mimic chain forms a cycle");
      const auto it = std::find_if(model->joints_.begin(), model->joints_.end(),
                                   [&](const Joint& other) { return other.name == at; });
      if (it->type == JointType::Fixed)
        throw InputError("joint '" + j.name + "' mimics fixed joint '" + at + "'");
      at = it->mimic_of;
    }
  }

  model->base_frame_ = options.base_frame.empty() ? model->root_link_ : options.base_frame;
  if (!link_index.count(model->base_frame_))
    throw InputError("base frame '" + model->base_frame_ + "' is not a link of the URDF");
  model->base_link_index_ = link_index.at(model->base_frame_);

  for (std::size_t li = 0; li < order.size(); ++li)
  {
    const auto& link = order[li];
    LinkGeometry lg;
    lg.link = link->name;
    lg.link_index = static_cast<int>(li);
    struct Item
    {
      urdf::GeometrySharedPtr geometry;
      urdf::Pose origin;
    };
    std::vector<Item> items;
    if (options.use_collision)
    {
      for (const auto& c : link->collision_array)
        if (c && c->geometry)
          items.push_back({c->geometry, c->origin});
      if (items.empty() && link->collision && link->collision->geometry)
        items.push_back({link->collision->geometry, link->collision->origin});
    }
    else
    {
      for (const auto& v : link->visual_array)
        if (v && v->geometry)
          items.push_back({v->geometry, v->origin});
      if (items.empty() && link->visual && link->visual->geometry)
        items.push_back({link->visual->geometry, link->visual->origin});
    }
    TriangleMesh coarse, scan;
    // The low-resolution renders' geometry and the scans' are never finer than the calibration's.
    const double coarse_error_m = std::max(options.coarse_mesh_error_m, options.mesh_simplification_m);
    const double scan_error_m = std::max(options.scan_mesh_error_m, options.mesh_simplification_m);
    for (const auto& item : items)
    {
      TriangleMesh part, coarse_part, scan_part;
      const urdf::Geometry& g = *item.geometry;
      switch (g.type)
      {
        case urdf::Geometry::BOX:
        {
          const auto& b = static_cast<const urdf::Box&>(g);
          part = makeBox({b.dim.x, b.dim.y, b.dim.z});
          break;
        }
        case urdf::Geometry::CYLINDER:
        {
          const auto& c = static_cast<const urdf::Cylinder&>(g);
          part = makeCylinder(c.radius, c.length, options.cylinder_segments);
          // The coarse cylinder: as few sides as keep each chord within the coarse error of the surface.
          if (coarse_error_m > 0.0 && coarse_error_m < c.radius)
          {
            const int sides = static_cast<int>(std::ceil(M_PI / std::acos(1.0 - coarse_error_m / c.radius)));
            if (sides < options.cylinder_segments)
              coarse_part = makeCylinder(c.radius, c.length, std::max(sides, 6));
          }
          break;
        }
        case urdf::Geometry::SPHERE:
          part = makeSphere(static_cast<const urdf::Sphere&>(g).radius);
          break;
        case urdf::Geometry::MESH:
        {
          const auto& m = static_cast<const urdf::Mesh&>(g);
          std::string path;
          for (std::size_t d = 0; d < urdf_dirs.size() && path.empty(); ++d)
            path = resolveUri(m.filename, urdf_dirs[d], options);
          try
          {
            if (path.empty())
              throw InputError("cannot resolve mesh URI '" + m.filename + "'" +
                               (m.filename.compare(0, 10, "package://") == 0
                                    ? " (not found through rospack, ROS_PACKAGE_PATH, or beside the URDF file)"
                                    : ""));
            part = loadMeshFile(path);
          }
          catch (const InputError& e)
          {
            const std::string message = "link '" + link->name + "', mesh '" + m.filename + "': " + e.what();
            if (!options.skip_missing_meshes)
              throw InputError(message);
            logMessage(LogLevel::Warn, message + " (link skipped)");
            continue;
          }
          part.scale(Eigen::Vector3f(static_cast<float>(m.scale.x), static_cast<float>(m.scale.y),
                                     static_cast<float>(m.scale.z)));
          coarse_part = simplifyMesh(part, coarse_error_m);
          scan_part = simplifyMesh(part, scan_error_m);
          part = simplifyMesh(part, options.mesh_simplification_m);
          break;
        }
        default:
          continue;
      }
      lg.mesh.append(part, toIsometry(item.origin).cast<float>());
      coarse.append(coarse_part.triangles.empty() ? part : coarse_part, toIsometry(item.origin).cast<float>());
      scan.append(scan_part.triangles.empty() ? part : scan_part, toIsometry(item.origin).cast<float>());
    }
    if (coarse.triangles.size() < lg.mesh.triangles.size())
      lg.coarse_mesh = std::move(coarse);
    if (scan.triangles.size() < lg.mesh.triangles.size())
      lg.scan_mesh = std::move(scan);
    if (!lg.mesh.empty())
      model->geometry_.push_back(std::move(lg));
  }
  return model;
}

int RobotModel::linkIndex(const std::string& link) const
{
  const auto it = std::find(link_names_.begin(), link_names_.end(), link);
  return it == link_names_.end() ? -1 : static_cast<int>(it - link_names_.begin());
}

bool RobotModel::hasJoint(const std::string& joint) const
{
  return std::any_of(joints_.begin(), joints_.end(), [&](const Joint& j) { return j.name == joint; });
}

bool RobotModel::jointLimits(const std::string& joint, double& lower, double& upper) const
{
  for (const auto& j : joints_)
    if (j.name == joint)
    {
      lower = j.lower;
      upper = j.upper;
      return j.has_limits;
    }
  throw InputError("robot model '" + name_ + "': no joint '" + joint + "'");
}

JointOrigin RobotModel::jointOrigin(const std::string& joint) const
{
  for (const auto& j : joints_)
    if (j.name == joint)
    {
      if (j.type == JointType::Fixed)
        throw InputError("joint '" + joint + "' is fixed: it has no position to correct");
      return {j.name, j.type == JointType::Revolute, j.T_parent_joint, j.axis};
    }
  throw InputError("joint '" + joint + "' is not in the robot model");
}

std::vector<std::string> RobotModel::jointNames() const
{
  std::vector<std::string> names;
  for (const auto& j : joints_)
    names.push_back(j.name);
  return names;
}

std::size_t RobotModel::triangleCount() const
{
  std::size_t n = 0;
  for (const auto& g : geometry_)
    n += g.mesh.triangles.size();
  return n;
}

PosedRobot RobotModel::forwardKinematics(const JointPositions& positions) const
{
  PosedRobot out;
  forwardKinematics(positions, out);
  return out;
}

std::vector<JointAxis> RobotModel::jointAxes(const PosedRobot& posed) const
{
  std::vector<JointAxis> out;
  for (const auto& name : active_joints_)
  {
    const auto it = std::find_if(joints_.begin(), joints_.end(), [&](const Joint& j) { return j.name == name; });
    if (it == joints_.end() || it->type == JointType::Fixed)
      continue;
    JointAxis a;
    a.name = name;
    a.revolute = it->type == JointType::Revolute;
    const Eigen::Isometry3d T_base_joint = posed.T_base_link[it->parent_link] * it->T_parent_joint;
    a.origin_base = T_base_joint.translation();
    a.axis_base = (T_base_joint.linear() * it->axis).normalized();
    // The joint's child and everything downstream of it (joints_ is in topological order).
    a.moves_link.assign(link_names_.size(), 0);
    a.moves_link[it->child_link] = 1;
    for (const auto& j : joints_)
      if (a.moves_link[j.parent_link])
        a.moves_link[j.child_link] = 1;
    if (a.moves_link[base_link_index_])  // the base itself moves with it: seen from the base, nothing does
      a.moves_link.assign(link_names_.size(), 0);
    out.push_back(std::move(a));
  }
  return out;
}

void RobotModel::forwardKinematics(const JointPositions& positions, PosedRobot& out) const
{
  std::string missing;
  for (const auto& name : active_joints_)
  {
    const auto it = positions.find(name);
    if (it == positions.end())
      missing += (missing.empty() ? "" : ", ") + name;
    else if (!std::isfinite(it->second))
      throw InputError("joint '" + name + "' has a non-finite position");
  }
  if (!missing.empty())
    throw InputError("joint positions lack: " + missing);

  std::function<double(const Joint&)> position = [&](const Joint& j) -> double {
    if (j.mimic_of.empty())
      return positions.at(j.name);
    const auto it = std::find_if(joints_.begin(), joints_.end(), [&](const Joint& o) { return o.name == j.mimic_of; });
    return j.multiplier * position(*it) + j.offset;
  };

  std::vector<Eigen::Isometry3d> T_root_link(link_names_.size(), Eigen::Isometry3d::Identity());
  for (const auto& j : joints_)
  {
    Eigen::Isometry3d T_joint = Eigen::Isometry3d::Identity();
    if (j.type != JointType::Fixed)
    {
      const double q = position(j);
      if (j.has_limits && (q < j.lower - 1e-9 || q > j.upper + 1e-9))
      {
        std::lock_guard<std::mutex> lock(warn_mutex_);
        if (!warned_limits_[j.name])
        {
          warned_limits_[j.name] = true;
          std::ostringstream msg;
          msg << "joint '" << j.name << "' position " << q << " is outside its limits [" << j.lower << ", " << j.upper
              << "] (warned once)";
          logMessage(LogLevel::Warn, msg.str());
        }
      }
      if (j.type == JointType::Revolute)
        T_joint.linear() = Eigen::AngleAxisd(q, j.axis).toRotationMatrix();
      else
        T_joint.translation() = q * j.axis;
    }
    T_root_link[j.child_link] = T_root_link[j.parent_link] * j.T_parent_joint * T_joint;
  }
  const Eigen::Isometry3d T_base_root = T_root_link[base_link_index_].inverse();
  out.T_base_link.resize(link_names_.size());
  for (std::size_t i = 0; i < link_names_.size(); ++i)
    out.T_base_link[i] = T_base_root * T_root_link[i];

  out.T_base_geometry.resize(geometry_.size());
  out.bounds_base.setEmpty();
  for (std::size_t g = 0; g < geometry_.size(); ++g)
  {
    out.T_base_geometry[g] = out.T_base_link[geometry_[g].link_index].cast<float>();
    Eigen::AlignedBox3f box;
    for (const auto& v : geometry_[g].mesh.vertices)
      box.extend(out.T_base_geometry[g] * v);
    out.bounds_base.extend(box.cast<double>());
  }
}

TriangleMesh PosedRobot::mergedMesh(const std::vector<LinkGeometry>& geometry) const
{
  TriangleMesh merged;
  for (std::size_t g = 0; g < geometry.size() && g < T_base_geometry.size(); ++g)
    merged.append(geometry[g].mesh, T_base_geometry[g]);
  return merged;
}

}  // namespace virtual_sensor_calibration
