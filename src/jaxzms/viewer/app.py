"""The Viser browser viewer: clouds, ZM points and ZMS vectors, live (replaces Rviz / pcl_viewer).

`ViewerApp` owns one viser server. It draws the workbench, the robot at each scan pose and the
camera frustums (when the source is a scan), the cloud, its ZM points and the ZMS vectors as
segments coloured by |n_rho| with a colour scale, and LoCoMo grasps when given. GUI: radius and
voxel sliders that recompute through the jitted kernels (the cloud is padded to a power of two,
so a compile is reused across slider moves), layer toggles, point size, a point-index box and
click picking (that point's ball, the point in red, its ZM), and an export button.

Several browser tabs see the same scene; a tab that reconnects gets it again (viser replays
state); a busy port moves to the next free one and the URL printed says which.

`ReplayApp` replays a `jaxzms trial` folder (`load_replay`): the trial world's geoms as meshes
(`geom_meshes`: an MjModel + qpos -> meshes and world poses) moved through trajectories.npz's
samples, coloured by outcome, with a trial selector, a sample slider and play/pause.
"""

from __future__ import annotations

import dataclasses
import functools
import threading
import time
from pathlib import Path

import jax
import numpy as np

from jaxzms.cloud.capacity import CapacityError, cell_capacity_for
from jaxzms.common.compile import next_pow2
from jaxzms.common.rotations import matrix_to_quat
from jaxzms.kernels.overflow import Overflow, reduce_flags
from jaxzms.kernels.voxel import voxel_down_sample
from jaxzms.kernels.zms import zero_moment_shift
from jaxzms.sim import scene as scn
from jaxzms.viewer.replay import FAILURE_RGB, SUCCESS_RGB, GeomMesh, Replay, geom_meshes, geom_poses

# viridis at 9 stops (matplotlib's), so the viewer needs no matplotlib
_VIRIDIS = np.array([[68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
                     [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], np.float64)


def colormap(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(N, 3) uint8 viridis colours of values scaled from [lo, hi]."""
    t = np.clip((np.asarray(values, np.float64) - lo) / max(hi - lo, 1e-12), 0, 1) * (len(_VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[:, None]
    return ((1 - f) * _VIRIDIS[i] + f * _VIRIDIS[i + 1]).astype(np.uint8)


def legend_html(lo: float, hi: float, title: str) -> str:
    """A horizontal colour bar with its end labels (viser GUI HTML)."""
    stops = ", ".join(f"rgb({r:.0f},{g:.0f},{b:.0f})" for r, g, b in _VIRIDIS)
    return (f'<div style="font-size:0.8em">{title}<div style="height:12px;border-radius:3px;'
            f'background:linear-gradient(to right, {stops})"></div>'
            f'<div style="display:flex;justify-content:space-between"><span>{lo * 1e3:.3f} mm</span>'
            f'<span>{hi * 1e3:.3f} mm</span></div></div>')


@functools.cache
def _jitted():
    vox = jax.jit(voxel_down_sample, static_argnames=("max_voxels",))
    zms = jax.jit(zero_moment_shift, static_argnames=("cell_capacity",))
    return vox, zms


@dataclasses.dataclass
class Source:
    """What the viewer shows: a cloud, and optionally its scan context and grasps.

    Attributes:
      points: (N, 3) the raw cloud (voxelised by the slider, 0 = as given).
      name: label.
      camera_poses: optional (V, 4, 4) optical -> base_link of the scan views.
      qpos: optional (V, 6) UR5 joint angles of the views.
      intrinsics: optional (width, height) of the depth images, for the frustums' aspect.
      grasps: optional `jaxzms.grasping.GraspSet` and its gripper, drawn as boxes.
    """

    points: np.ndarray
    name: str = "cloud"
    camera_poses: np.ndarray | None = None
    qpos: np.ndarray | None = None
    intrinsics: tuple | None = None
    grasps: object | None = None
    gripper: object | None = None


def load_source(path: Path) -> Source:
    """A cloud file (.pcd, .ply, .npy, .xyz) or a `jaxzms scan`/`cloud` output folder (its
    cloud.pcd and, where there, results.npz's camera poses and joint angles).

    A folder must be complete (`io.folders.check_complete`): one a killed run left half written
    is refused, never shown as whole."""
    from jaxzms import io

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file or folder: {path}")
    if path.is_dir():
        pcd = io.folders.folder_cloud(path)
        src = Source(io.read_pcd(pcd), name=path.name)
        npz = path / "results.npz"
        if npz.exists():
            with np.load(npz) as z:
                if "camera_poses" in z:
                    src.camera_poses = z["camera_poses"]
                if "qpos" in z:
                    src.qpos = z["qpos"]
                if "depth" in z:
                    h, w = z["depth"].shape[-2:]
                    src.intrinsics = (w, h)
        return src
    return Source(io.read_cloud(path), name=path.stem)


class ViewerApp:
    """One viser server showing a `Source`, with recomputing GUI controls."""

    def __init__(self, source: Source, *, radius: float = 0.008, voxel_size: float = 0.0,
                 host_name: str = "127.0.0.1", port: int = 8080, export_dir: Path | None = Path("out/view")):
        import viser

        pts = np.asarray(source.points, np.float32)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) == 0:
            raise ValueError(f"{source.name}: the cloud has no finite points")
        self.source = dataclasses.replace(source, points=pts)
        self.export_dir = Path(export_dir) if export_dir is not None else Path("out/view")
        self.lock = threading.Lock()
        self.server = viser.ViserServer(host=host_name, port=port, verbose=False)
        self.port = self.server.get_port()
        self.radius = float(radius)
        self.voxel_size = float(voxel_size)
        self.cloud = pts
        self.shift = np.zeros_like(pts)
        self.count = np.zeros(len(pts), np.int32)
        self.version = 0  # bumps on every recompute (tests and the status line read it)
        self._handles: dict = {}  # layer name -> scene handle, for the toggles
        self._build_gui()
        self._draw_context()
        self.recompute()
        self.server.on_client_connect(self._frame_camera)

    def _frame_camera(self, client) -> None:
        """Point a newly connected tab's camera at the cloud, from the front and above."""
        lo, hi = self.cloud.min(axis=0), self.cloud.max(axis=0)
        centre = (lo + hi) / 2
        reach = max(float(np.max(hi - lo)), 0.1)
        eye = centre + reach * np.array([-1.2, -0.9, 1.0])
        client.camera.up_direction = (0.0, 0.0, 1.0)
        client.camera.position = tuple(float(v) for v in eye)
        client.camera.look_at = tuple(float(v) for v in centre)

    # ------------------------------------------------------------------ compute
    def compute(self, radius: float, voxel_size: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(cloud, shift, count, seconds) through the jitted kernels, padded to a power of two."""
        vox_fn, zms_fn = _jitted()
        t0 = time.perf_counter()
        raw = self.source.points
        n = next_pow2(max(16, len(raw)))
        pad = np.zeros((n, 3), np.float32)
        pad[: len(raw)] = raw
        valid = np.arange(n) < len(raw)
        if voxel_size > 0:
            v = jax.device_get(vox_fn(pad, np.float32(voxel_size), valid=valid, max_voxels=n))
            if int(v.flags):  # max_voxels = n always suffices: only a leaf the grid cannot index
                raise CapacityError(f"voxel grid at {voxel_size:g} m: {Overflow(int(v.flags))!r}")
            cloud = v.points[: int(v.count)]
        else:
            cloud = raw
        m = next_pow2(max(16, len(cloud)))
        cpad = np.zeros((m, 3), np.float32)
        cpad[: len(cloud)] = cloud
        cvalid = np.arange(m) < len(cloud)
        cap = cell_capacity_for(cpad, radius, valid=cvalid)  # >= fullest cell: exact
        z = jax.device_get(zms_fn(cpad, np.float32(radius), valid=cvalid, cell_capacity=cap))
        while int(reduce_flags(z.flags)) & Overflow.CELL_CUT:  # as drivers.zms: never a cut ball
            cap *= 2
            z = jax.device_get(zms_fn(cpad, np.float32(radius), valid=cvalid, cell_capacity=cap))
        return cloud, z.shift[: len(cloud)], z.count[: len(cloud)], time.perf_counter() - t0

    def recompute(self, *_):
        with self.lock:
            r = float(self.gui_radius.value) / 1000
            leaf = float(self.gui_voxel.value) / 1000
            self.cloud, self.shift, self.count, secs = self.compute(r, leaf)
            self.radius, self.voxel_size = r, leaf
            self.version += 1
            self.gui_status.content = (f"{len(self.cloud):,} points, rho {r * 1e3:g} mm, voxel "
                                       f"{leaf * 1e3:g} mm: {secs:.2f} s")
            self.gui_index.max = max(0, len(self.cloud) - 1)
            self._draw_layers()
            self._draw_pick()

    # ------------------------------------------------------------------ GUI
    def _build_gui(self):
        gui = self.server.gui
        gui.add_markdown(f"**jaxzms** - {self.source.name}")
        self.gui_radius = gui.add_slider("radius rho (mm)", min=1.0, max=32.0, step=0.5,
                                         initial_value=self.radius * 1000)
        self.gui_voxel = gui.add_slider("voxel (mm, 0 = off)", min=0.0, max=8.0, step=0.5,
                                        initial_value=self.voxel_size * 1000)
        self.gui_status = gui.add_markdown("computing ...")
        self.gui_legend = gui.add_html("")
        with gui.add_folder("layers"):
            self.gui_show = {k: gui.add_checkbox(k, initial_value=v) for k, v in
                             (("cloud", True), ("ZM points", True), ("ZMS vectors", True),
                              ("workcell", True), ("grasps", True))}
            self.gui_point = gui.add_slider("point size (mm)", min=0.5, max=8.0, step=0.5, initial_value=2.0)
        with gui.add_folder("point"):
            self.gui_index = gui.add_number("point index", initial_value=-1, min=-1, step=1)
            self.gui_pick_info = gui.add_markdown("click a point, or type its index")
        self.gui_export = gui.add_button("export shown (PCD, zms_array.txt)")
        self.gui_export_info = gui.add_markdown("")
        self.gui_radius.on_update(self.recompute)
        self.gui_voxel.on_update(self.recompute)
        for box in self.gui_show.values():
            box.on_update(lambda _: self._apply_visibility())
        self.gui_point.on_update(lambda _: self._draw_layers())
        self.gui_index.on_update(lambda _: self._draw_pick())
        self.gui_export.on_click(lambda _: self.export())
        self.server.scene.on_click()(self._on_click)

    def _apply_visibility(self):
        for key, names in (("cloud", ["/cloud"]), ("ZM points", ["/zm"]), ("ZMS vectors", ["/zms"]),
                           ("workcell", ["/workcell"]), ("grasps", ["/grasps"])):
            for name in names:
                handle = self._handles.get(name)
                if handle is not None:
                    handle.visible = bool(self.gui_show[key].value)

    # ------------------------------------------------------------------ drawing
    def _draw_layers(self):
        scene = self.server.scene
        size = float(self.gui_point.value) / 1000
        norm = np.linalg.norm(self.shift, axis=1)
        hi = float(np.percentile(norm, 99)) if len(norm) else 0.0
        self._handles["/cloud"] = scene.add_point_cloud("/cloud", self.cloud, colors=(200, 200, 200),
                                                        point_size=size, precision="float32")
        self._handles["/zm"] = scene.add_point_cloud("/zm", self.cloud + self.shift, colors=(20, 20, 20),
                                                     point_size=size * 0.6, precision="float32")
        seg = np.stack([self.cloud, self.cloud + self.shift], axis=1)
        col = colormap(norm, 0.0, hi)
        self._handles["/zms"] = scene.add_line_segments("/zms", seg, np.repeat(col[:, None], 2, axis=1),
                                                        thickness=2.0, thickness_units="screen")
        self.gui_legend.content = legend_html(0.0, hi, "|n_rho| (ZMS length), 0 - 99th percentile")
        self._apply_visibility()

    def _draw_context(self):
        scene = self.server.scene
        src = self.source
        handles = {"/workcell": scene.add_frame("/workcell", show_axes=False)}
        scene.add_frame("/base_link", axes_length=0.1, axes_radius=0.003)
        scene.add_box("/workcell/bench", color=(150, 120, 90), dimensions=tuple(2 * scn.BENCH_HALF),
                      position=tuple(scn.BENCH_CENTRE - scn.BASE_IN_WORLD), opacity=0.35)
        if src.camera_poses is not None:
            w, h = src.intrinsics or (640, 480)
            from jaxzms.kernels.camera import Intrinsics

            k = Intrinsics.d435(w, h) if (w, h) in ((1280, 720), (848, 480), (640, 480), (424, 240)) else None
            fov = 2 * np.arctan(h / 2 / k.fy) if k is not None else np.radians(58)
            for i, pose in enumerate(src.camera_poses):
                scene.add_camera_frustum(
                    f"/workcell/view_{i + 1}",
                    fov=float(fov),
                    aspect=w / h,
                    scale=0.06,
                    thickness=0.003,
                    wxyz=matrix_to_quat(pose[:3, :3]),
                    position=pose[:3, 3],
                    color=(40, 90, 200),
                )
        if src.qpos is not None:
            for i, q in enumerate(np.asarray(src.qpos).reshape(-1, 6)):
                joints = _arm_points(q)
                seg = np.stack([joints[:-1], joints[1:]], axis=1)
                scene.add_line_segments(
                    f"/workcell/robot_{i + 1}", seg, (230, 120, 30), thickness=4.0, thickness_units="screen"
                )
        if src.grasps is not None:
            from jaxzms.grasping import gripper_boxes

            g = src.grasps
            handles["/grasps"] = scene.add_frame("/grasps", show_axes=False)
            for i in range(len(g.score)):
                colour = (230, 40, 40) if i == 0 else (120, 120, 220)
                for j, (centre, size) in enumerate(gripper_boxes(src.gripper, float(g.width[i]))):
                    scene.add_box(
                        f"/grasps/{g.type[i]}/g{i}_{j}",
                        color=colour,
                        dimensions=tuple(size),
                        position=g.rotation[i] @ centre + g.position[i],
                        wxyz=matrix_to_quat(g.rotation[i]),
                        opacity=0.5 if i else 0.8,
                    )
        self._handles.update(handles)

    # ------------------------------------------------------------------ picking
    def _on_click(self, event):
        if event.ray_origin is None or event.ray_direction is None:
            return
        o, d = np.asarray(event.ray_origin), np.asarray(event.ray_direction)
        d = d / np.linalg.norm(d)
        rel = self.cloud - o
        t = np.maximum(rel @ d, 0.0)
        dist = np.linalg.norm(rel - t[:, None] * d, axis=1)
        self.gui_index.value = int(np.argmin(dist + 1e-3 * t))  # nearest to the ray, front first
        self._draw_pick()

    def _draw_pick(self):
        i = int(self.gui_index.value)
        scene = self.server.scene
        if not 0 <= i < len(self.cloud):
            for name in ("/pick/ball", "/pick/point", "/pick/zm"):
                scene.remove_by_name(name)
            self.gui_pick_info.content = "click a point, or type its index"
            return
        x = self.cloud[i]
        inside = np.sum((self.cloud - x) ** 2, axis=1) <= np.float32(self.radius) ** 2
        size = float(self.gui_point.value) / 1000
        scene.add_point_cloud(
            "/pick/ball", self.cloud[inside], colors=(60, 200, 60), point_size=size * 1.2, precision="float32"
        )
        scene.add_point_cloud(
            "/pick/point", x[None], colors=(255, 0, 0), point_size=size * 3, precision="float32"
        )
        scene.add_point_cloud(
            "/pick/zm", (x + self.shift[i])[None], colors=(0, 0, 0), point_size=size * 3, precision="float32"
        )
        n = np.linalg.norm(self.shift[i])
        self.gui_pick_info.content = (
            f"point {i}: {int(inside.sum())} in its ball, |n_rho| = "
            f"{n * 1e3:.4f} mm (red: point, black: its ZM)"
        )

    # ------------------------------------------------------------------ export
    def export(self) -> dict:
        """Write the shown cloud (with a zms_norm field) and its zms_array.txt."""
        from jaxzms import io

        with self.lock:
            out = self.export_dir
            out.mkdir(parents=True, exist_ok=True)
            tag = f"rho{self.radius * 1e3:g}mm_voxel{self.voxel_size * 1e3:g}mm"
            norm = np.linalg.norm(self.shift, axis=1).astype(np.float32)
            files = {
                "cloud": io.write_pcd(out / f"cloud_{tag}.pcd", self.cloud, extra={"zms_norm": norm}),
                "zms_array": io.write_zms_array(out / f"zms_array_{tag}.txt", self.shift),
            }
            self.gui_export_info.content = f"wrote {files['cloud'].name}, {files['zms_array'].name} in {out}"
            return files

    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{'localhost' if host in ('0.0.0.0', '127.0.0.1') else host}:{self.port}"

    def stop(self):
        self.server.stop()


def _arm_points(q) -> np.ndarray:
    """(8, 3) base_link positions along the UR5 at joint angles q: base, each link, tool0, camera."""
    import mujoco


    model = _arm_model()
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(q, float)
    mujoco.mj_kinematics(model, data)
    names = ["base_link", *scn.UR5_LINKS, "tool0", "camera_depth_optical_frame"]
    pts = []
    for nm in names:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, nm)
        if bid >= 0:
            pts.append(data.xpos[bid] - scn.BASE_IN_WORLD)
    return np.asarray(pts)


@functools.cache
def _arm_model():

    return scn.Scene("ur5", ()).model()


OUTCOME_GEOMS = ("palm", "finger_1_shank", "finger_2_shank")
"""Gripper geoms drawn in the trial's outcome colour (the pads keep theirs)."""


class ReplayApp:
    """One viser server replaying a `Replay`: a trial selector, a sample slider, play/pause."""

    def __init__(self, replay: Replay, *, host_name: str = "127.0.0.1", port: int = 8080, fps: float = 20.0):
        import viser

        self.replay = replay
        self.lock = threading.Lock()
        self.server = viser.ViserServer(host=host_name, port=port, verbose=False)
        self.port = self.server.get_port()
        self.fps = float(fps)
        self.meshes = geom_meshes(replay.model, replay.qpos(0, 0))
        self.handles: dict = {}  # geom name -> mesh handle
        self.trial, self.sample = 0, 0
        self.version = 0  # bumps on every redraw (tests read it)
        self._stop = threading.Event()
        self._build_gui()
        self.draw()
        self._player = threading.Thread(target=self._play_loop, daemon=True)
        self._player.start()

    def _build_gui(self):
        gui, r = self.server.gui, self.replay
        gui.add_markdown(f"**jaxzms trial replay** - {r.name}")
        self.labels = [r.label(t) for t in range(len(r.rows))]
        self.gui_trial = gui.add_dropdown("trial", options=self.labels, initial_value=self.labels[0])
        self.gui_sample = gui.add_slider("sample", min=0, max=max(len(r.time) - 1, 1), step=1,
                                         initial_value=0)
        self.gui_play = gui.add_checkbox("play", initial_value=False)
        self.gui_status = gui.add_markdown("")
        self.gui_trial.on_update(lambda _: self.draw())
        self.gui_sample.on_update(lambda _: self.draw())

    def outcome_colour(self, t: int) -> tuple:
        return SUCCESS_RGB if int(self.replay.rows[t]["success"]) else FAILURE_RGB

    def _add_mesh(self, m: GeomMesh, colour: tuple):
        self.handles[m.name] = self.server.scene.add_mesh_simple(
            f"/replay/{m.name}", m.vertices.astype(np.float32), m.faces.astype(np.uint32), color=colour,
            opacity=None if m.opacity >= 1 else m.opacity, position=m.position, wxyz=m.wxyz)

    def draw(self):
        """Put every geom where trial `gui_trial`, sample `gui_sample` has it (the outcome
        geoms redrawn in the trial's colour when the trial changes)."""
        with self.lock:
            r = self.replay
            t = self.labels.index(self.gui_trial.value)
            s = int(min(max(int(self.gui_sample.value), 0), len(r.time) - 1))
            pos, quat = geom_poses(r.model, r.qpos(t, s))
            for m in self.meshes:
                m.position, m.wxyz = pos[m.geom], quat[m.geom]
                outcome = m.name in OUTCOME_GEOMS
                if m.name not in self.handles or (outcome and t != self.trial):
                    self._add_mesh(m, self.outcome_colour(t) if outcome else m.colour)
                else:
                    h = self.handles[m.name]
                    h.position, h.wxyz = m.position, m.wxyz
            self.trial, self.sample = t, s
            self.version += 1
            row = r.rows[t]
            outcome = "**success**" if int(row["success"]) else f"**failure: {row['failure']}**"
            self.gui_status.content = (f"rank {row['rank']}, trial {row['trial']}: {outcome}; "
                                       f"t = {float(r.time[s]):.2f} s (sample {s + 1} of {len(r.time)})")

    def _play_loop(self):
        while not self._stop.wait(1.0 / self.fps):
            if self.gui_play.value:
                n = len(self.replay.time)
                self.gui_sample.value = (int(self.gui_sample.value) + 1) % max(n, 1)

    def url(self) -> str:
        host = self.server.get_host()
        return f"http://{'localhost' if host in ('0.0.0.0', '127.0.0.1') else host}:{self.port}"

    def stop(self):
        self._stop.set()
        self._player.join(timeout=2.0)
        self.server.stop()


__all__ = [
    "OUTCOME_GEOMS", "ReplayApp", "Source", "ViewerApp", "colormap", "legend_html", "load_source"
]
