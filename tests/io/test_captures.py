"""Real captures through `jaxzms cloud`: ROS 1 / ROS 2 bags, depth PNGs, cloud lists, bad input.

The bags are written here with `rosbags` directly (not with project code) from a simulated scan:
depth images, camera_info, /tf (base_link -> tool0 per view) and /tf_static (tool0 ->
camera_link -> camera_depth_optical_frame, the D435 mount); reading them back must give the
cloud `jaxzms scan`'s pipeline gives on the same views.
"""

import json
import math

import numpy as np
import pytest
from PIL import Image

from jaxzms import Intrinsics, cli, io
from jaxzms.cloud import pipeline
from jaxzms.io import captures
from jaxzms.sim import scan as sim_scan
from jaxzms.sim import scene as scn
from tolerances import CAPTURE_POINT_ATOL, CLOUD_FILES_P99_M, FLOAT64_ATOL

RES = (424, 240)
VOXEL, RHO = 0.001, 0.008


@pytest.fixture(scope="module")
def views():
    cfg = pipeline.CloudConfig(intrinsics=Intrinsics.d435(*RES))
    v = sim_scan.render_views([scn.single("soda_can")], cfg)
    return v, cfg


def _reference(depth, poses, cfg):
    out, _ = pipeline.run_scan_clouds(depth[None], poses[None], VOXEL, RHO, cfg)
    return out.points[0][: int(out.count[0])]


def _rpy(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _tf(xyz, rot):
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, xyz
    return m


MOUNT = _tf(scn.CAMERA_MOUNT_XYZ, _rpy(*scn.CAMERA_MOUNT_RPY))  # tool0 <- camera_link
OPTICAL = _tf((0, 0, 0), _rpy(*scn.OPTICAL_RPY))  # camera_link <- optical


def _quat(r):
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat()  # x y z w


def _write_bag(path, depth, poses, k: Intrinsics, ros: int, *, encoding="32FC1", drop_tf_view=None,
               image_topic="/camera/depth/image_rect_raw", clouds=None):
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)
    if ros == 1:  # noetic's store lacks tf2_msgs: its one-line definition
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                       "tf2_msgs/msg/TFMessage"))
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]

    def header(stamp_ns, frame):
        kw = dict(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame)
        return T["std_msgs/msg/Header"](seq=0, **kw) if ros == 1 else T["std_msgs/msg/Header"](**kw)

    def transform(stamp_ns, parent, child, m):
        q = _quat(m[:3, :3])
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(stamp_ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=m[0, 3], y=m[1, 3], z=m[2, 3]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))

    if ros == 1:
        from rosbags.rosbag1 import Writer

        writer, ser = Writer(path), ts.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, ser = Writer(path, version=9), ts.serialize_cdr
    stamps = [10**9 * (v + 1) + 250_000 for v in range(len(depth))]
    with writer as w:
        c_img = w.add_connection(image_topic, "sensor_msgs/msg/Image", typestore=ts)
        c_pc = (w.add_connection("/camera/depth/points", "sensor_msgs/msg/PointCloud2", typestore=ts)
                if clouds else None)
        c_info = w.add_connection("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts)
        c_tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        c_static = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        static = T["tf2_msgs/msg/TFMessage"](transforms=[
            transform(0, "tool0", "camera_link", MOUNT),
            transform(0, "camera_link", "camera_depth_optical_frame", OPTICAL)])
        w.write(c_static, stamps[0] - 1000, ser(static, "tf2_msgs/msg/TFMessage"))
        chain = MOUNT @ OPTICAL
        for v, (d, pose, st) in enumerate(zip(depth, poses, stamps)):
            if v != drop_tf_view:
                tool0 = pose.astype(np.float64) @ np.linalg.inv(chain)  # base_link <- tool0
                msg = T["tf2_msgs/msg/TFMessage"](transforms=[transform(st, "base_link", "tool0", tool0)])
                w.write(c_tf, st, ser(msg, "tf2_msgs/msg/TFMessage"))
            if encoding == "32FC1":
                data = np.nan_to_num(d, nan=0.0, posinf=0.0).astype("<f4")
            else:
                data = np.rint(np.nan_to_num(d, nan=0.0, posinf=0.0) / 0.001).astype("<u2")
            img = T["sensor_msgs/msg/Image"](
                header=header(st, "camera_depth_optical_frame"), height=k.height, width=k.width,
                encoding=encoding, is_bigendian=0, step=k.width * data.itemsize,
                data=np.frombuffer(data.tobytes(), np.uint8))
            w.write(c_img, st, ser(img, "sensor_msgs/msg/Image"))
            if clouds is not None:
                pf = T["sensor_msgs/msg/PointField"]
                xyz = np.asarray(clouds[v], "<f4")
                pc = T["sensor_msgs/msg/PointCloud2"](
                    header=header(st, "camera_depth_optical_frame"), height=1, width=len(xyz),
                    fields=[pf(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")],
                    is_bigendian=False, point_step=12, row_step=12 * len(xyz),
                    data=np.frombuffer(xyz.tobytes(), np.uint8), is_dense=True)
                w.write(c_pc, st, ser(pc, "sensor_msgs/msg/PointCloud2"))
            kmat = np.array([k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1], float)
            roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                        do_rectify=False)
            fields = dict(header=header(st, "camera_depth_optical_frame"), height=k.height, width=k.width,
                          distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi)
            mats = dict(d=np.zeros(5), k=kmat, r=np.eye(3).ravel(),
                        p=np.concatenate([kmat[:3], [0], kmat[3:6], [0], kmat[6:], [0]]))
            if ros == 1:
                mats = {key.upper(): val for key, val in mats.items()}
            info = T["sensor_msgs/msg/CameraInfo"](**fields, **mats)
            w.write(c_info, st, ser(info, "sensor_msgs/msg/CameraInfo"))
    return path


def _run_cloud(tmp_path, *args):
    out = tmp_path / "out"
    cli.main(["cloud", *map(str, args), "--voxel-size", str(VOXEL), "--radius", str(RHO), "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    return io.read_cloud(out / "cloud.pcd"), summary


@pytest.mark.slow
@pytest.mark.parametrize("ros", [1, 2])
def test_bag_gives_the_scan_cloud(views, tmp_path, ros):
    v, cfg = views
    ref = _reference(v.depth[0], v.poses[0], cfg)
    bag = _write_bag(tmp_path / ("scan.bag" if ros == 1 else "scan_ros2"), v.depth[0], v.poses[0],
                     cfg.intrinsics, ros)
    got, summary = _run_cloud(tmp_path, "--bag", bag, "--depth-topic", "/camera/depth/image_rect_raw",
                              "--info-topic", "/camera/depth/camera_info")
    assert len(ref) > 3000
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() <= CAPTURE_POINT_ATOL
    assert len(summary["per_view"]) == 6


def test_bag_16bit_depth_and_topic_autodetect(views, tmp_path):
    v, cfg = views
    ref = _reference(captures.quantize_depth(v.depth[0], 0.001), v.poses[0], cfg)
    bag = _write_bag(tmp_path / "z16", v.depth[0], v.poses[0], cfg.intrinsics, 2, encoding="16UC1")
    got, _ = _run_cloud(tmp_path, "--bag", bag)  # one Image and one CameraInfo topic: found
    assert got.shape == ref.shape and np.abs(got - ref).max() <= CAPTURE_POINT_ATOL


def test_depth_pngs_intrinsics_and_poses_or_joints(views, tmp_path):
    v, cfg = views
    unit = 0.0001
    depth = captures.quantize_depth(v.depth[0], unit)
    ref = _reference(depth, v.poses[0], cfg)
    files = [captures.write_depth_png(tmp_path / f"d{i}.png", d, unit) for i, d in enumerate(v.depth[0])]
    captures.write_intrinsics(tmp_path / "k.json", cfg.intrinsics, unit)
    captures.write_poses(tmp_path / "poses.json", v.poses[0])
    got, _ = _run_cloud(tmp_path, "--depth", *files, "--intrinsics", tmp_path / "k.json",
                        "--poses", tmp_path / "poses.json")
    assert got.shape == ref.shape and np.abs(got - ref).max() <= CAPTURE_POINT_ATOL
    # UR5 joint angles instead of poses: the workcell's kinematics pose the views.
    np.savetxt(tmp_path / "joints.csv", v.qpos.reshape(-1, 6), delimiter=",", header="q1,q2,q3,q4,q5,q6")
    got, _ = _run_cloud(tmp_path, "--depth", *files, "--intrinsics", tmp_path / "k.json",
                        "--joints", tmp_path / "joints.csv")
    assert got.shape == ref.shape and np.abs(got - ref).max() <= CAPTURE_POINT_ATOL


def test_scan_export_views_round_trip(tmp_path):
    cli.main(["scan", "--resolution", "424x240", "--depth-unit", "0.0001", "--export-views",
              str(tmp_path / "views"), "--out", str(tmp_path / "scan")])
    views = tmp_path / "views"
    got, _ = _run_cloud(tmp_path, "--depth", *sorted(views.glob("view_*.png")), "--intrinsics",
                        views / "intrinsics.json", "--poses", views / "poses.json")
    ref = io.read_cloud(tmp_path / "scan" / "cloud.pcd")
    assert got.shape == ref.shape and np.abs(got - ref).max() <= CAPTURE_POINT_ATOL


@pytest.mark.slow
def test_cloud_files_in_a_common_frame(views, tmp_path):
    v, cfg = views
    # Each view's points in base_link, as a PCD file each.
    from jaxzms.kernels.camera import deproject_depth, transform_points

    pts, ok = deproject_depth(v.depth[0], cfg.intrinsics, depth_min=cfg.depth_min, depth_max=cfg.depth_max)
    pts = np.asarray(transform_points(pts, v.poses[0]))
    ok = np.asarray(ok)
    files = [io.write_pcd(tmp_path / f"v{i}.pcd", pts[i][ok[i]]) for i in range(len(pts))]
    got, summary = _run_cloud(tmp_path, "--clouds", *files)
    ref = _reference(v.depth[0], v.poses[0], cfg)
    # Same stages on the same points; XLA may fuse the transform differently from the depth
    # path, so a point on a voxel face can land in the neighbour: compare by count and distance.
    assert abs(len(got) - len(ref)) <= 0.01 * len(ref)
    from scipy.spatial import cKDTree

    assert np.percentile(cKDTree(ref).query(got)[0], 99) < CLOUD_FILES_P99_M
    assert [x["depth_points"] for x in summary["per_view"]] == [int(k.sum()) for k in ok]


def test_bad_inputs_name_what_is_wrong(views, tmp_path):
    v, cfg = views
    bag = _write_bag(tmp_path / "b2", v.depth[0], v.poses[0], cfg.intrinsics, 2)
    with pytest.raises(SystemExit, match="no topic '/nope'.*image_rect_raw"):
        _run_cloud(tmp_path, "--bag", bag, "--depth-topic", "/nope")
    gap = _write_bag(tmp_path / "gap", v.depth[0], v.poses[0], cfg.intrinsics, 2, drop_tf_view=5)
    with pytest.raises(SystemExit, match="no transform base_link <- tool0 at stamp 6000250000"):
        _run_cloud(tmp_path, "--bag", gap)
    files = [captures.write_depth_png(tmp_path / f"d{i}.png", d, 0.001) for i, d in enumerate(v.depth[0])]
    captures.write_poses(tmp_path / "poses.json", v.poses[0])
    captures.write_intrinsics(tmp_path / "k.json", Intrinsics.d435(640, 480), 0.001)
    with pytest.raises(SystemExit, match=r"d0.png: image is 424 x 240 but .*k.json says 640 x 480"):
        _run_cloud(tmp_path, "--depth", *files, "--intrinsics", tmp_path / "k.json",
                   "--poses", tmp_path / "poses.json")
    captures.write_intrinsics(tmp_path / "k2.json", cfg.intrinsics)  # no depth_scale
    with pytest.raises(SystemExit, match="d0.png: integer depth .* unknown units"):
        _run_cloud(tmp_path, "--depth", *files, "--intrinsics", tmp_path / "k2.json",
                   "--poses", tmp_path / "poses.json")
    Image.fromarray(np.zeros((240, 424), np.uint8)).save(tmp_path / "eight.png")
    with pytest.raises(SystemExit, match="eight.png: L image"):
        _run_cloud(tmp_path, "--depth", tmp_path / "eight.png", "--intrinsics", tmp_path / "k.json",
                   "--poses", tmp_path / "poses.json")
    with pytest.raises(SystemExit, match="bag not found"):
        _run_cloud(tmp_path, "--bag", tmp_path / "missing.bag")


def test_realsense_intrinsics_layout_and_pose_csv(tmp_path):
    depth = {"width": 848, "height": 480, "ppx": 421.3, "ppy": 239.1, "fx": 424.2, "fy": 424.2,
             "model": "brown_conrady", "coeffs": [0, 0, 0, 0, 0]}
    (tmp_path / "rs.json").write_text(json.dumps({"depth": depth, "depth_scale": 0.001}))
    k, scale = captures.read_intrinsics(tmp_path / "rs.json")
    assert (k.width, k.height, k.cx, k.cy, scale) == (848, 480, 421.3, 239.1, 0.001)
    (tmp_path / "p.csv").write_text("x,y,z,qx,qy,qz,qw\n"
                                    "0.1,0.2,0.3,0,0,0.7071067811865476,0.7071067811865476\n")
    p = captures.read_poses(tmp_path / "p.csv")
    np.testing.assert_allclose(p[0][:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=FLOAT64_ATOL)
    (tmp_path / "bad.csv").write_text("1,2,3\n")
    with pytest.raises(ValueError, match="bad.csv row 1: a pose is 16 numbers"):
        captures.read_poses(tmp_path / "bad.csv")


def test_pointcloud2_topic_moved_by_tf(views, tmp_path):
    v, cfg = views
    from jaxzms.kernels.camera import deproject_depth

    pts, ok = deproject_depth(v.depth[0], cfg.intrinsics, depth_min=cfg.depth_min, depth_max=cfg.depth_max)
    optical = [np.asarray(p)[np.asarray(k)] for p, k in zip(pts, ok)]  # in the optical frame
    bag = _write_bag(tmp_path / "pc", v.depth[0], v.poses[0], cfg.intrinsics, 2, clouds=optical)
    got, summary = _run_cloud(tmp_path, "--bag", bag, "--cloud-topic", "/camera/depth/points")
    ref = _reference(v.depth[0], v.poses[0], cfg)
    assert abs(len(got) - len(ref)) <= 0.01 * len(ref)
    from scipy.spatial import cKDTree

    # The tf move runs in float64 on the host, the depth path in float32: points on a voxel face
    # may change voxel, moving a few centroids by less than a leaf.
    dist = cKDTree(ref).query(got)[0]
    assert np.median(dist) < CAPTURE_POINT_ATOL and np.percentile(dist, 99) < VOXEL
    assert summary["source"] == "points" and len(summary["per_view"]) == 6
