#!/usr/bin/env python3
"""Frames of robots this package did not describe, rendered by a renderer this package did not write.

The robots are the URDFs that ship with pybullet (Franka Panda, KUKA LBR iiwa, UFactory xArm6) and with the
example-robot-data package of PyPI (Universal Robots UR5 and UR10 and a Kinova Jaco 2 with COLLADA meshes, an xArm7
with STL ones), placed by pybullet's own kinematics and rasterized by its TinyRenderer, with a floor and clutter from
pybullet_data.
Each frame is a directory in the layout `calibrate` and `bench --real` read:

    frame_K/cloud.pcd         organized cloud in the camera's optical frame, metres, NaN where nothing was hit
    frame_K/joints.yaml       name / position of the robot's moving joints
    frame_K/robot_mask.png    255 where the robot is (for scoring only)
    frame_K/truth.yaml        the true pose of the optical frame in the robot's root link
    camera_info.yaml          the camera's intrinsics
    robot.urdf                the robot description, next to its meshes (a link into the package that has it)

Run it through scripts/independent_frames.sh, which installs pybullet in a virtual environment first.
"""
import argparse
import math
import os
import re
import struct
import zlib

import numpy as np
import pybullet as p
import pybullet_data

# example-robot-data's URDFs name their meshes package://example-robot-data/robots/..., found from its share directory.
ERD_SHARE = os.path.join(os.path.dirname(os.path.dirname(np.__file__)), "cmeel.prefix", "share")
ERD = "example-robot-data/robots/"

ROBOTS = {
    # name: (URDF inside pybullet_data or ERD_SHARE, height of the point the camera looks at, m, the world's URDF if it
    # differs)
    "panda": ("franka_panda/panda.urdf", 0.45, None),
    "iiwa": ("kuka_iiwa/model.urdf", 0.55, None),
    "xarm6": ("xarm/xarm6_robot.urdf", 0.35, None),
    # The world's arm carries a gripper that the model given to the calibration lacks.
    "xarm6_gripper": ("xarm/xarm6_robot.urdf", 0.35, "xarm/xarm6_with_gripper.urdf"),
    "ur5": (ERD + "ur_description/urdf/ur5_robot.urdf", 0.3, None),
    "ur10": (ERD + "ur_description/urdf/ur10_robot.urdf", 0.4, None),
    "xarm7": (ERD + "xarm_description/urdf/xarm7.urdf", 0.35, None),
    "jaco2": (ERD + "kinova_description/robots/kinova.urdf", 0.3, None),
}

CAMERAS = {
    # name: (width, height, fx, fy, cx, cy) in the ROS convention (the centre of pixel u is at u)
    "realsense_640": (640, 480, 615.2, 615.6, 322.4, 236.9),
    "azure_nfov": (640, 576, 504.1, 504.3, 321.7, 330.2),
    "realsense_1280": (1280, 720, 912.8, 913.1, 644.3, 361.7),
    "kinect2_sd": (512, 424, 365.5, 365.5, 254.9, 205.4),
    "zed_540": (960, 540, 534.6, 534.6, 478.1, 261.0),
    "azure_nfov_2x2": (320, 288, 252.1, 252.2, 160.6, 164.9),  # the Azure Kinect's binned NFOV mode
    "pmd_224": (224, 172, 210.4, 210.6, 111.8, 85.3),  # a small ToF module (56 x 44 deg)
}

NEAR_M, FAR_M = 0.2, 6.0
TABLE_TOP_M = 0.625  # pybullet_data's table.urdf: its top's upper face


def projection(W, H, fx, fy, cx, cy):
    """OpenGL projection of a pinhole camera whose pixel u has its centre at u (column-major, as pybullet wants).

    TinyRenderer samples a pixel at its corner in window coordinates, not at its centre: measured with edges
    placed at tenths of a pixel, pixel (u, v) of its image sees the ray of (u - 0.5, v + 0.5) under the usual
    OpenGL projection. The principal point is moved by those halves, so that pixel (u, v) sees the ray of (u, v)."""
    n, f = NEAR_M, FAR_M
    cx, cy = cx - 0.5, cy + 0.5
    P = np.zeros((4, 4))
    P[0, 0] = 2 * fx / W
    P[0, 2] = 1 - (2 * cx + 1) / W
    P[1, 1] = 2 * fy / H
    P[1, 2] = (2 * cy + 1) / H - 1
    P[2, 2] = -(f + n) / (f - n)
    P[2, 3] = -2 * f * n / (f - n)
    P[3, 2] = -1
    return P.T.reshape(-1).tolist()


def look_at(eye, target):
    """T_world_optical of a camera at eye looking at target, its image's rows horizontal."""
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def view_matrix(T_world_optical):
    """pybullet's view matrix (world to OpenGL eye: x right, y up, z back), column-major."""
    T_optical_gl = np.diag([1.0, -1.0, -1.0, 1.0])
    V = np.linalg.inv(T_world_optical @ T_optical_gl)
    return V.T.reshape(-1).tolist()


def render(W, H, K, T_world_optical):
    fx, fy, cx, cy = K
    _, _, _, depth, seg = p.getCameraImage(W, H, view_matrix(T_world_optical), projection(W, H, fx, fy, cx, cy),
                                           renderer=p.ER_TINY_RENDERER)
    d = np.asarray(depth, dtype=np.float64).reshape(H, W)
    seg = np.asarray(seg).reshape(H, W)
    z = FAR_M * NEAR_M / (FAR_M - (FAR_M - NEAR_M) * d)
    z[d >= 1.0 - 1e-7] = np.nan
    return z, seg


def pixel_rays(W, H, K, k1=0.0, k2=0.0):
    """The normalized ray (x / z, y / z) that each pixel sees: the pinhole's, or through a radial lens whose distorted
    coordinates d = r (1 + k1 r^2 + k2 r^4) of the undistorted ones r are the pixel's (inverted by fixed-point
    iteration)."""
    fx, fy, cx, cy = K
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    xd, yd = (u - cx) / fx, (v - cy) / fy
    xu, yu = xd.copy(), yd.copy()
    if k1 or k2:
        for _ in range(50):
            r2 = xu * xu + yu * yu
            g = 1.0 + k1 * r2 + k2 * r2 * r2
            xu, yu = xd / g, yd / g
    return xu, yu


def cloud_of(z, rays):
    xu, yu = rays
    return np.dstack((xu * z, yu * z, z)).astype(np.float32)


def add_sensor_effects(z, rng, flying=True):
    """A time-of-flight-like sensor: depth noise growing with range, 1 mm steps, and flying pixels at depth edges
    (a pixel next to a step of more than 3 cm takes a depth between the two sides, half of the time)."""
    z = z.copy()
    valid = np.isfinite(z)
    noise = rng.normal(0.0, 1.0, z.shape) * (0.0008 + 0.0012 * np.nan_to_num(z) ** 2)
    z[valid] += noise[valid]
    near = np.where(valid, z, np.inf)
    far = np.where(valid, z, -np.inf)
    lo = near.copy()
    hi = far.copy()
    for dv, du in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        lo = np.minimum(lo, np.roll(np.roll(near, dv, 0), du, 1))
        hi = np.maximum(hi, np.roll(np.roll(far, dv, 0), du, 1))
    edge = valid & np.isfinite(lo) & np.isfinite(hi) & (hi - lo > 0.03) & (rng.random(z.shape) < (0.5 if flying else 0.0))
    t = rng.random(z.shape)
    z[edge] = lo[edge] + t[edge] * (hi[edge] - lo[edge])
    return np.round(z * 1000.0) / 1000.0


def box_blur(a, r):
    """Mean over a (2r+1) x (2r+1) window, edges clamped."""
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (r + 1, r)
        c = np.cumsum(np.pad(a, pad, mode="edge"), axis=axis)
        n = a.shape[axis]
        a = (np.take(c, np.arange(2 * r + 1, 2 * r + 1 + n), axis=axis) -
             np.take(c, np.arange(0, n), axis=axis)) / (2 * r + 1)
    return a


def add_stereo_effects(z, K, rng, baseline_m):
    """An active-stereo-like sensor (the left camera's depth): disparity noise that is spatially correlated
    (0.07 px over a matching window, 0.02 px per pixel), so the depth noise grows with the square of the range;
    foreground fattening at depth edges (the matching window carries the nearer side out by a few pixels);
    no depth where the right camera cannot see (the band left of every nearer object); holes in blobs."""
    fx = K[0]
    H, W = z.shape
    valid = np.isfinite(z)
    zf = np.where(valid, z, np.inf)
    r_fat = max(1, int(round(W / 400)))
    near = zf.copy()
    for dv in range(-r_fat, r_fat + 1):
        for du in range(-r_fat, r_fat + 1):
            near = np.minimum(near, np.roll(np.roll(zf, dv, 0), du, 1))
    fat = np.isfinite(near) & (zf - near > 0.03) & (rng.random(z.shape) < 0.7)
    z = np.where(fat, near, z)
    valid = np.isfinite(z)
    disparity = np.where(valid, fx * baseline_m / np.where(valid, z, 1.0), 0.0)
    # A background pixel is hidden from the right camera when a pixel right of it lands at or left of it there.
    u = np.arange(W)[None, :].astype(np.float64)
    u_right = u - disparity
    seen_min = np.minimum.accumulate(u_right[:, ::-1], axis=1)[:, ::-1]
    seen_min = np.concatenate([seen_min[:, 1:], np.full((H, 1), np.inf)], axis=1)
    occluded = valid & (seen_min < u_right - 0.5)
    field = box_blur(rng.normal(0.0, 1.0, z.shape), max(2, W // 160))
    field /= field.std()
    noise_px = 0.07 * field + 0.02 * rng.normal(0.0, 1.0, z.shape)
    holes = box_blur(rng.normal(0.0, 1.0, z.shape), max(3, W // 80))
    holes = holes > np.quantile(holes, 0.97)
    out = np.where(valid, fx * baseline_m / np.maximum(disparity + noise_px, 1e-6), np.nan)
    out[occluded | holes | (out > 4.0)] = np.nan
    return out


def write_pcd(path, xyz):
    H, W, _ = xyz.shape
    data = xyz.reshape(-1, 3).astype("<f4").tobytes()
    header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              f"WIDTH {W}\nHEIGHT {H}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {W * H}\nDATA binary\n")
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(data)


def write_png_gray(path, img):
    H, W = img.shape
    raw = b"".join(b"\x00" + img[r].astype(np.uint8).tobytes() for r in range(H))

    def chunk(tag, body):
        return struct.pack(">I", len(body)) + tag + body + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", W, H, 8, 0, 0, 0, 0)) +
                chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def quaternion_xyzw(R):
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return [x, y, z, w]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", choices=sorted(ROBOTS), required=True)
    ap.add_argument("--camera", choices=sorted(CAMERAS), default="realsense_640")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--fixed-camera", action="store_true", help="one camera for all frames (else one per frame)")
    ap.add_argument("--clean", action="store_true", help="no sensor effects, the render as it is")
    ap.add_argument("--no-flying-pixels", action="store_true", help="the sensor's noise and steps, no flying pixels")
    ap.add_argument("--sensor", choices=("tof", "stereo"), default="tof",
                    help="tof: noise, 1 mm steps and flying pixels; stereo: correlated disparity noise, edge "
                         "fattening, occlusion bands and holes")
    ap.add_argument("--baseline-m", type=float, default=0.05, help="the stereo sensor's baseline")
    ap.add_argument("--second-robot", action="store_true",
                    help="another arm of the same kind 1.0-1.5 m to the side, in its own random pose (clutter)")
    ap.add_argument("--occluder", type=float, nargs=2, metavar=("WIDTH", "HEIGHT"),
                    help="an upright plate of this size (m) the model lacks, between the camera and a random link "
                         "of the robot, 60-85 %% of the way, facing the camera: a post, a person, a fence panel")
    ap.add_argument("--no-floor", action="store_true", help="no floor under the robot (the clutter floats)")
    ap.add_argument("--on-table", action="store_true",
                    help="the robot stands on a table (pybullet's, 1.5 x 1 m, its top 0.625 m above the floor) near "
                         "one end, the clutter on the table top")
    ap.add_argument("--noise-seed", type=int, help="draw the sensor's noise from this seed (the scene from --seed)")
    ap.add_argument("--distance", type=float, nargs=2, default=(1.0, 2.2), metavar=("MIN", "MAX"),
                    help="camera distance from the point it looks at, m")
    ap.add_argument("--azimuth", type=float, default=70.0, help="largest angle from the robot's front, deg")
    ap.add_argument("--elevation", type=float, nargs=2, default=(10.0, 40.0), metavar=("MIN", "MAX"),
                    help="the camera's angle above the horizontal, seen from the point it looks at, deg (at most 85)")
    ap.add_argument("--roll", type=float, default=0.0,
                    help="largest turn of the camera about its optical axis, deg (else its rows stay horizontal)")
    ap.add_argument("--joint-offsets-deg", type=float, nargs=2, metavar=("MIN", "MAX"),
                    help="encoder offsets: each moving joint's reported position is off from the rendered one by "
                         "MIN-MAX deg, random sign, the same in every frame")
    ap.add_argument("--depth-offset-mm", type=float, default=0.0, help="the sensor's depths are this much too far")
    ap.add_argument("--depth-scale-error", type=float, default=0.0, help="... and this fraction too long")
    ap.add_argument("--lens-k1", type=float, default=0.0,
                    help="radial lens distortion of the cloud's pixels (plumb_bob k1; negative: barrel), as the Azure "
                         "Kinect's and Orbbec Femto's drivers give their clouds; the camera_info carries it")
    ap.add_argument("--lens-k2", type=float, default=0.0, help="... and k2")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    if not -85.0 <= args.elevation[0] <= args.elevation[1] <= 85.0:
        ap.error("--elevation: MIN <= MAX, both within +-85 deg")

    rng = np.random.default_rng(args.seed)
    noise_rng = rng if args.noise_seed is None else np.random.default_rng(args.noise_seed)
    urdf_rel, look_height_m, world_urdf_rel = ROBOTS[args.robot]
    data = ERD_SHARE if urdf_rel.startswith(ERD) else pybullet_data.getDataPath()
    if not os.path.isfile(os.path.join(data, urdf_rel)):
        raise SystemExit(f"--robot {args.robot}: no {os.path.join(data, urdf_rel)} (scripts/independent_frames.sh "
                         "installs the package that has it)")
    W, H, fx, fy, cx, cy = CAMERAS[args.camera]
    K = (fx, fy, cx, cy)
    os.makedirs(args.out, exist_ok=True)
    link = os.path.join(args.out, "robot.urdf")
    if not os.path.lexists(link):
        os.symlink(os.path.join(data, urdf_rel), link)
    with open(os.path.join(args.out, "camera_info.yaml"), "w") as f:
        f.write(f"image_width: {W}\nimage_height: {H}\ncamera_name: {args.camera}\ncamera_matrix:\n  rows: 3\n"
                f"  cols: 3\n  data: [{fx}, 0, {cx}, 0, {fy}, {cy}, 0, 0, 1]\ndistortion_model: plumb_bob\n"
                f"distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{args.lens_k1}, {args.lens_k2}, 0, 0, 0]\n")
    # With a lens, the render is a pinhole camera of the same focal lengths wide enough for the rays the lens bends
    # into the image; each pixel takes the point of its ray's nearest pixel of that render (a surface point, on a ray
    # within half a pixel of the pixel's own: a depth along the pixel's own ray would lie off a slanted surface).
    rays = pixel_rays(W, H, K, args.lens_k1, args.lens_k2)
    render_W, render_H, render_K, lens_index = W, H, K, None
    if args.lens_k1 or args.lens_k2:
        pu, pv = np.rint(fx * rays[0] + cx).astype(int), np.rint(fy * rays[1] + cy).astype(int)
        left, top = max(0, -pu.min()), max(0, -pv.min())
        render_W, render_H = max(W, pu.max() + 1) + left, max(H, pv.max() + 1) + top
        render_K = (fx, fy, cx + left, cy + top)
        lens_index = (pv + top, pu + left)
        rays = ((pu - cx) / fx, (pv - cy) / fy)

    p.connect(p.DIRECT)
    p.setAdditionalSearchPath(data)
    robot = p.loadURDF(os.path.join(data, world_urdf_rel or urdf_rel), useFixedBase=True)
    if not args.no_floor:
        p.loadURDF(os.path.join(pybullet_data.getDataPath(), "plane.urdf"),
                   [0.0, 0.0, -TABLE_TOP_M if args.on_table else 0.0])
    if args.on_table:
        # The table's top is at the robot's base (the world's z = 0), its near end 0.45 m behind the base.
        p.loadURDF(os.path.join(pybullet_data.getDataPath(), "table/table.urdf"), [0.3, 0.0, -TABLE_TOP_M],
                   useFixedBase=True)
    with open(os.path.join(data, urdf_rel)) as f:
        model_joints = set(re.findall(r'<joint\s+name\s*=\s*"([^"]+)"', f.read()))

    def moving_joints(body):
        out = []
        for j in range(p.getNumJoints(body)):
            info = p.getJointInfo(body, j)
            if info[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                lo, hi = info[8], info[9]
                if not hi > lo:
                    lo, hi = -math.pi, math.pi
                out.append((j, info[1].decode(), lo, hi))
        return out

    # The world's joints that the model lacks (a gripper's) move too, but are not reported.
    joints = [jt for jt in moving_joints(robot) if jt[1] in model_joints]
    extra_joints = [jt for jt in moving_joints(robot) if jt[1] not in model_joints]
    other = p.loadURDF(os.path.join(data, world_urdf_rel or urdf_rel), useFixedBase=True) if args.second_robot else None
    occluder = None
    if args.occluder:
        half = [0.01, args.occluder[0] / 2, args.occluder[1] / 2]
        occluder = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=half),
                                     p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.6, 0.6, 0.6, 1]))
    clutter = []
    for name, scale in (("cube_small.urdf", 2.0), ("duck_vhacd.urdf", 1.5), ("teddy_vhacd.urdf", 1.5),
                        ("sphere_small.urdf", 2.0), ("cube.urdf", 0.15)):
        clutter.append(p.loadURDF(os.path.join(pybullet_data.getDataPath(), name), useFixedBase=True,
                                  globalScaling=scale))

    # What the model gets wrong, the same in every frame. mismatch.yaml holds what calibrate's corrections should
    # come out at: the reported joints plus joint_offsets_rad are the rendered ones, and depth_scale z + depth_offset_m
    # is the true depth of a reported depth z.
    offsets = [0.0] * len(joints)
    if args.joint_offsets_deg:
        lo_deg, hi_deg = args.joint_offsets_deg
        offsets = [math.radians(lo_deg + (hi_deg - lo_deg) * rng.random()) * rng.choice([-1.0, 1.0])
                   if p.getJointInfo(robot, j)[2] == p.JOINT_REVOLUTE else 0.0 for (j, _, _, _) in joints]
    sensor_scale, sensor_offset_m = 1.0 + args.depth_scale_error, args.depth_offset_mm / 1000.0
    if args.joint_offsets_deg or sensor_offset_m or args.depth_scale_error:
        with open(os.path.join(args.out, "mismatch.yaml"), "w") as f:
            f.write(f"depth_offset_m: {-sensor_offset_m / sensor_scale:.9f}\ndepth_scale: {1.0 / sensor_scale:.9f}\n")
            f.write("joint_offsets_rad:\n" + "".join(f"  {n}: {o:.9f}\n" for (_, n, _, _), o in zip(joints, offsets)))

    T_world_optical = None
    for k in range(args.frames):
        # A pose whose render comes within 2 cm of the near plane is drawn again: the plane cuts the geometry open,
        # which no sensor shows (it gives no return there).
        for attempt in range(1000):
            # Joints away from their limits; clutter about the base, some of it touching.
            q = [lo + (hi - lo) * (0.15 + 0.7 * rng.random()) for (_, _, lo, hi) in joints]
            for (j, _, _, _), qj in zip(joints, q):
                p.resetJointState(robot, j, qj)
            for (j, _, lo, hi) in extra_joints:
                p.resetJointState(robot, j, lo + (hi - lo) * rng.random())
            if other is not None:
                side, a = 1.0 + 0.5 * rng.random(), math.radians(90 + 60 * (2 * rng.random() - 1)) * rng.choice([-1, 1])
                p.resetBasePositionAndOrientation(other, [side * math.cos(a), side * math.sin(a), 0.0],
                                                  p.getQuaternionFromEuler([0, 0, 2 * math.pi * rng.random()]))
                for (j, _, lo, hi) in moving_joints(other):
                    p.resetJointState(other, j, lo + (hi - lo) * (0.15 + 0.7 * rng.random()))
            for body in clutter:
                while True:
                    r, a = 0.25 + 0.6 * rng.random(), 2 * math.pi * rng.random()
                    x, y = r * math.cos(a), r * math.sin(a)
                    if not args.on_table or (-0.35 < x < 0.95 and abs(y) < 0.4):
                        break
                p.resetBasePositionAndOrientation(body, [x, y, 0.06],
                                                  p.getQuaternionFromEuler([0, 0, 2 * math.pi * rng.random()]))
            if T_world_optical is None or not (args.fixed_camera and (k or attempt)):
                dist = args.distance[0] + (args.distance[1] - args.distance[0]) * rng.random()
                az = math.radians(args.azimuth * (2 * rng.random() - 1))
                el = math.radians(args.elevation[0] + (args.elevation[1] - args.elevation[0]) * rng.random())
                target = np.array([0.0, 0.0, look_height_m]) + rng.normal(0, 0.05, 3)
                eye = target + dist * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
                T_world_optical = look_at(eye, target)
                if args.roll:
                    a = math.radians(args.roll * (2 * rng.random() - 1))
                    c, s = math.cos(a), math.sin(a)
                    T_world_optical[:3, :3] = T_world_optical[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
            if occluder is not None:
                eye = T_world_optical[:3, 3]
                lo_hi = p.getAABB(robot, int(rng.integers(-1, p.getNumJoints(robot))))
                link = 0.5 * (np.array(lo_hi[0]) + np.array(lo_hi[1]))
                at = eye + (0.6 + 0.25 * rng.random()) * (link - eye)
                p.resetBasePositionAndOrientation(occluder, at.tolist(), p.getQuaternionFromEuler(
                    [0, 0, math.atan2(eye[1] - at[1], eye[0] - at[0])]))
            # A pose with a link below the floor (or the table's top) is drawn again: no robot can take it, and the
            # floor would hide what the model shows.
            if min(p.getAABB(robot, j)[0][2] for j in range(p.getNumJoints(robot))) < -0.01:
                continue
            z, seg = render(render_W, render_H, render_K, T_world_optical)
            if lens_index is not None:
                z, seg = z[lens_index], seg[lens_index]
            robot_px = (seg & ((1 << 24) - 1)) == robot
            if not np.nanmin(z) < NEAR_M + 0.02:
                break
        else:
            raise SystemExit(f"frame {k}: every pose drawn puts a link below the floor or geometry within 2 cm of the "
                             f"near plane ({NEAR_M} m)")
        z = z * sensor_scale + sensor_offset_m
        if args.sensor == "stereo" and not args.clean:
            z = add_stereo_effects(z, K, noise_rng, args.baseline_m)
        elif not args.clean:
            z = add_sensor_effects(z, noise_rng, flying=not args.no_flying_pixels)
        d = os.path.join(args.out, f"frame_{k}")
        os.makedirs(d, exist_ok=True)
        write_pcd(os.path.join(d, "cloud.pcd"), cloud_of(z, rays))
        write_png_gray(os.path.join(d, "robot_mask.png"), np.where(robot_px, 255, 0))
        with open(os.path.join(d, "joints.yaml"), "w") as f:
            f.write("name: [" + ", ".join(n for (_, n, _, _) in joints) + "]\n")
            f.write("position: [" + ", ".join(f"{qj - o:.9f}" for qj, o in zip(q, offsets)) + "]\n")
        # The robot's base is at the world's origin, unturned: the world is the root link's frame.
        t = T_world_optical[:3, 3]
        with open(os.path.join(d, "truth.yaml"), "w") as f:
            f.write(f"translation: [{t[0]:.9f}, {t[1]:.9f}, {t[2]:.9f}]\n")
            f.write("rotation_xyzw: [" + ", ".join(f"{c:.12f}" for c in quaternion_xyzw(T_world_optical[:3, :3])) +
                    "]\n")
        print(f"{d}: {int(robot_px.sum())} robot pixels, {int(np.isfinite(z).sum())} with depth")


if __name__ == "__main__":
    main()
