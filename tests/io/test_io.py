"""PCD / PLY / thesis outputs: round trips, PCL's binary_compressed, Open3D, bad headers."""

import shutil
import struct
import subprocess

import numpy as np
import pytest

from jaxzms import io
from jaxzms.io.pcd import lzf_decompress
from oracles import lzf_compress
from tolerances import COLOUR_ATOL, FEATURE_MEAN_RTOL, FLOAT32_ULP_ATOL


def _cloud(rng, n=500):
    pts = rng.normal(0, 0.3, (n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    return pts, rgb


@pytest.mark.parametrize("binary", [True, False])
def test_pcd_round_trip(rng, tmp_path, binary):
    pts, rgb = _cloud(rng)
    pts[3] = np.nan  # NaN rows survive, as in PCL
    path = io.write_pcd(tmp_path / "c.pcd", pts, rgb=rgb, extra={"zms_norm": pts[:, 0] ** 2}, binary=binary)
    f = io.read_pcd_fields(path)
    np.testing.assert_array_equal(np.stack([f["x"], f["y"], f["z"]], 1), pts)
    np.testing.assert_array_equal(io.unpack_rgb(f["rgb"]), rgb)
    np.testing.assert_array_equal(f["zms_norm"], pts[:, 0] ** 2)
    np.testing.assert_array_equal(io.read_pcd(path), pts)


def test_pcd_binary_compressed_and_padding(rng, tmp_path):
    pts, _ = _cloud(rng, 300)
    pts[:50] = pts[0]  # repeats, so the compressor emits back references too
    intensity = np.arange(300, dtype=np.uint16)
    soa = (pts[:, 0].tobytes() + pts[:, 1].tobytes() + pts[:, 2].tobytes()
           + np.zeros(300 * 4, np.uint8).tobytes() + intensity.tobytes())
    comp = lzf_compress(soa)
    assert lzf_decompress(comp, len(soa)) == soa
    header = ("VERSION 0.7\nFIELDS x y z _ intensity\nSIZE 4 4 4 1 2\nTYPE F F F U U\nCOUNT 1 1 1 4 1\n"
              "WIDTH 300\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 300\nDATA binary_compressed\n")
    (tmp_path / "c.pcd").write_bytes(header.encode() + struct.pack("<II", len(comp), len(soa)) + comp)
    f = io.read_pcd_fields(tmp_path / "c.pcd")
    np.testing.assert_array_equal(io.read_pcd(tmp_path / "c.pcd"), pts)
    np.testing.assert_array_equal(f["intensity"], intensity)
    assert "_" not in f and not any(k.startswith("_") for k in f)


@pytest.mark.parametrize(
    "header, match",
    [
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n",
         "line 3: SIZE has 2 entries"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nPOINTS 1\nDATA ascii\n",
         "line 4: unsupported TYPE"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH two\nPOINTS 1\nDATA ascii\n",
         "line 5: WIDTH must be"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA zip\n",
         "line 7: DATA must be"),
        ("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 3\nDATA ascii\n",
         "line 6: POINTS 3"),
        ("VERSION 0.7\nFIELDS x y z\nCOLOUR 1\n", "line 3: unknown header key 'COLOUR'"),
        ("VERSION 0.7\nFIELDS x y z\n", "header ends before a DATA line"),
        ("VERSION 0.7\nFIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n",
         "no x, y, z"),
    ],
)
def test_malformed_pcd_names_file_and_line(tmp_path, header, match):
    path = tmp_path / "bad.pcd"
    path.write_text(header)
    with pytest.raises(io.PcdError, match=match) as err:
        io.read_pcd(path)
    assert str(path) in str(err.value)


def test_truncated_binary_and_missing_file(rng, tmp_path):
    pts, _ = _cloud(rng, 100)
    path = io.write_pcd(tmp_path / "c.pcd", pts)
    path.write_bytes(path.read_bytes()[:-20])
    with pytest.raises(io.PcdError, match="binary data has"):
        io.read_pcd(path)
    with pytest.raises(FileNotFoundError, match="no such PCD file"):
        io.read_pcd(tmp_path / "nope.pcd")
    with pytest.raises(ValueError, match="unknown point-cloud format"):
        io.read_cloud(tmp_path / "x.stl")


@pytest.mark.parametrize("binary", [True, False])
def test_ply_round_trip(rng, tmp_path, binary):
    pts, rgb = _cloud(rng)
    path = io.write_ply(tmp_path / "c.ply", pts, rgb=rgb, binary=binary)
    v = io.read_ply_vertices(path)
    np.testing.assert_array_equal(io.read_ply(path), pts)
    np.testing.assert_array_equal(np.stack([v["red"], v["green"], v["blue"]], 1), rgb)


def test_ply_big_endian_and_faces(rng, tmp_path):
    pts, _ = _cloud(rng, 10)
    head = ("ply\nformat binary_big_endian 1.0\nelement vertex 10\nproperty float x\nproperty float y\n"
            "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n")
    (tmp_path / "b.ply").write_bytes(head.encode() + pts.astype(">f4").tobytes())
    np.testing.assert_array_equal(io.read_ply(tmp_path / "b.ply"), pts)
    (tmp_path / "bad.ply").write_text("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\n"
                                      "end_header\n")
    with pytest.raises(io.PlyError, match="line 4: unsupported property"):
        io.read_ply(tmp_path / "bad.ply")


def test_thesis_outputs(rng, tmp_path):
    pts, _ = _cloud(rng, 200)
    shift = rng.normal(0, 1e-3, (200, 3)).astype(np.float32)
    io.write_zms_array(tmp_path / "zms_array.txt", shift)
    lines = (tmp_path / "zms_array.txt").read_text().splitlines()
    assert len(lines) == 200 and len(lines[0].split()) == 3
    np.testing.assert_array_equal(io.read_zms_array(tmp_path / "zms_array.txt").astype(np.float32), shift)
    f = io.read_pcd_fields(io.write_zm_cloud(tmp_path / "zm.pcd", pts, pts + shift))
    rgb = io.unpack_rgb(f["rgb"])
    assert (rgb[:200] == 255).all() and (rgb[200:] == 0).all() and len(rgb) == 400
    f = io.read_pcd_fields(io.write_zms_demo(tmp_path / "demo.pcd", pts, 7, 0.5, pts + shift))
    rgb = io.unpack_rgb(f["rgb"])
    assert tuple(rgb[-2]) == (255, 0, 0) and tuple(rgb[-1]) == (0, 0, 0)
    np.testing.assert_array_equal(np.array([f["x"][-2], f["y"][-2], f["z"][-2]]), pts[7])


def test_atomic_write_leaves_old_file_on_failure(rng, tmp_path):
    pts, _ = _cloud(rng, 10)
    path = io.write_pcd(tmp_path / "c.pcd", pts)
    before = path.read_bytes()
    with pytest.raises(ValueError):
        io.write_pcd(path, pts, rgb=np.zeros((3, 3), np.uint8))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["c.pcd"]


def test_files_open_in_open3d(rng, tmp_path):
    o3d = pytest.importorskip("open3d", exc_type=ImportError)
    pts, rgb = _cloud(rng)
    for binary in (True, False):
        io.write_pcd(tmp_path / f"c{binary}.pcd", pts, rgb=rgb, binary=binary)
        pc = o3d.io.read_point_cloud(str(tmp_path / f"c{binary}.pcd"))
        np.testing.assert_allclose(np.asarray(pc.points), pts, atol=FLOAT32_ULP_ATOL)
        np.testing.assert_allclose(np.asarray(pc.colors), rgb / 255.0, atol=COLOUR_ATOL)
    io.write_ply(tmp_path / "c.ply", pts, rgb=rgb)
    pc = o3d.io.read_point_cloud(str(tmp_path / "c.ply"))
    np.testing.assert_allclose(np.asarray(pc.points), pts, atol=FLOAT32_ULP_ATOL)


@pytest.mark.skipif(shutil.which("pcl_convert_pcd_ascii_binary") is None,
                    reason="PCL's pcl-tools not installed")
@pytest.mark.parametrize("binary", [True, False])
def test_files_open_in_pcl(rng, tmp_path, binary):
    pts, rgb = _cloud(rng)
    src = io.write_pcd(tmp_path / "ours.pcd", pts, rgb=rgb, binary=binary)
    # PCL reads ours and writes it back as binary_compressed (format 2): we read PCL's file.
    subprocess.run(["pcl_convert_pcd_ascii_binary", str(src), str(tmp_path / "pcl.pcd"), "2"],
                   check=True, capture_output=True)
    f = io.read_pcd_fields(tmp_path / "pcl.pcd")
    np.testing.assert_array_equal(np.stack([f["x"], f["y"], f["z"]], 1), pts)
    np.testing.assert_array_equal(io.unpack_rgb(f["rgb"]), rgb)


@pytest.mark.parametrize("suffix", [".pcd", ".ply"])
def test_fields_beyond_xyz_survive_the_voxel_grid_and_a_round_trip(tmp_path, rng, suffix):
    """`jaxzms voxel` carries colours, intensity and labels (PCL's VoxelGrid averages colour
    per channel and every field, and votes labels): against NumPy per-voxel means."""
    from jaxzms import cli

    n = 2000
    pts = rng.uniform(0, 0.05, (n, 3)).astype(np.float32)
    colour = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    intensity = rng.uniform(0, 100, n).astype(np.float32)
    label = rng.integers(0, 3, n)
    if suffix == ".pcd":
        io.write_pcd(tmp_path / "in.pcd", pts, rgb=colour, extra={"intensity": intensity, "label": label})
    else:
        io.write_ply(tmp_path / "in.ply", pts, rgb=colour, extra={"intensity": intensity})
    cli.main(["voxel", str(tmp_path / f"in{suffix}"), "--out", str(tmp_path / f"out{suffix}"),
              "--voxel-size", "0.01"])
    down, fields = io.read_cloud_fields(tmp_path / f"out{suffix}")
    keys = np.floor(pts * (np.float32(1) / np.float32(0.01))).astype(np.int64)
    out_keys = np.floor(down * (np.float32(1) / np.float32(0.01))).astype(np.int64)
    row = {tuple(k): i for i, k in enumerate(out_keys)}
    which = np.array([row[tuple(k)] for k in keys])
    m = len(down)
    want_i = np.bincount(which, intensity, m) / np.bincount(which, minlength=m)
    np.testing.assert_allclose(fields["intensity"], want_i, rtol=FEATURE_MEAN_RTOL)
    want_c = np.stack([np.bincount(which, colour[:, c].astype(float), m) for c in range(3)], 1)
    want_c = np.rint(want_c / np.bincount(which, minlength=m)[:, None])
    got_c = io.unpack_rgb(fields["rgb"]) if suffix == ".pcd" else \
        np.stack([fields["red"], fields["green"], fields["blue"]], 1)
    assert np.abs(got_c.astype(int) - want_c).max() <= 1  # rounding of a mean at .5
    if suffix == ".pcd":  # labels by majority, ties to the smallest
        votes = np.zeros((m, 3), int)
        np.add.at(votes, (which, label), 1)
        np.testing.assert_array_equal(fields["label"], np.argmax(votes, 1))


@pytest.mark.parametrize("binary", [True, False])
def test_integer_labels_and_packed_colours_keep_their_types(rng, tmp_path, binary):
    """A uint32 label past float32's 2^24 stays exact and uint32 (PCD TYPE U SIZE 4, PLY uint),
    other integer widths and float64 keep theirs, and a PCD's packed rgb written to a PLY becomes
    red / green / blue uchar (the `jaxzms voxel in.pcd --out out.ply` path)."""
    n = 300
    pts = rng.uniform(0, 0.1, (n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    fields = {"label": rng.integers(2**24, 2**32, n, dtype=np.uint64).astype(np.uint32),
              "ring": rng.integers(0, 2**16, n).astype(np.uint16), "t": rng.uniform(1e9, 2e9, n),
              "id": rng.integers(-(2**31), 2**31, n).astype(np.int64), "rgb": io.pack_rgb(rgb)}
    pcd = io.write_pcd(tmp_path / "c.pcd", pts, extra=fields, binary=binary)
    head = pcd.read_bytes().split(b"DATA")[0].decode()
    packed = "F" if binary else "U"  # PCL's own writers: float bits in binary, uint32 in ascii
    assert "FIELDS x y z label ring t id rgb" in head and f"TYPE F F F U U F I {packed}" in head
    assert "SIZE 4 4 4 4 2 8 4 4" in head
    got = io.read_pcd_fields(pcd)
    for name in ("label", "ring", "t"):
        assert got[name].dtype == fields[name].dtype, name
        np.testing.assert_array_equal(got[name], fields[name], err_msg=name)
    assert got["id"].dtype == np.int32 and np.array_equal(got["id"], fields["id"])
    np.testing.assert_array_equal(io.unpack_rgb(got["rgb"]), rgb)
    _, back = io.read_cloud_fields(pcd)
    ply = io.write_ply(tmp_path / "c.ply", pts, extra=back, binary=binary)
    head = ply.read_bytes().split(b"end_header")[0].decode()
    assert "property uint label" in head and "property uint16 ring" in head and "property double t" in head
    assert "property uchar red" in head and " rgb" not in head
    got = io.read_ply_vertices(ply)
    assert got["label"].dtype == np.uint32 and np.array_equal(got["label"], fields["label"])
    np.testing.assert_array_equal(np.stack([got["red"], got["green"], got["blue"]], 1), rgb)
    with pytest.raises(ValueError, match="past uint32"):
        io.write_pcd(tmp_path / "big.pcd", pts, extra={"label": np.full(n, 2**40, np.uint64)})


def test_labels_and_colours_round_trip_through_open3d(rng, tmp_path):
    """Open3D reads our PCD's uint32 label as UInt32 and our PLY's colours; we read Open3D's
    PCD label back as uint32. (Open3D 0.20's PLY reader skips `uint` properties: the label's
    PLY round trip is plyfile's, above.)"""
    o3d = pytest.importorskip("open3d", exc_type=ImportError)
    n = 200
    pts = rng.uniform(0, 0.1, (n, 3)).astype(np.float32)
    rgb = rng.integers(0, 256, (n, 3)).astype(np.uint8)
    label = rng.integers(2**24, 2**32, n, dtype=np.uint64).astype(np.uint32)
    io.write_pcd(tmp_path / "c.pcd", pts, rgb=rgb, extra={"label": label})
    t = o3d.t.io.read_point_cloud(str(tmp_path / "c.pcd"))
    assert t.point["label"].dtype == o3d.core.uint32
    np.testing.assert_array_equal(t.point["label"].numpy().ravel(), label)
    np.testing.assert_array_equal(t.point["colors"].numpy(), rgb)
    o3d.t.io.write_point_cloud(str(tmp_path / "o3d.pcd"), t)
    back = io.read_pcd_fields(tmp_path / "o3d.pcd")
    assert back["label"].dtype == np.uint32 and np.array_equal(back["label"], label)
    _, fields = io.read_cloud_fields(tmp_path / "c.pcd")
    io.write_ply(tmp_path / "c.ply", pts, extra=fields)
    pc = o3d.io.read_point_cloud(str(tmp_path / "c.ply"))
    assert pc.has_colors()
    np.testing.assert_allclose(np.asarray(pc.colors), rgb / 255.0, atol=COLOUR_ATOL)
