"""Parallel-jaw gripper models for LoCoMo: geometry, presets and the finger pads' own ZMS.

The gripper frame (the grasp pose) has its origin midway between the two pad centres, x along
the closing axis (finger 1 at x = -w/2, finger 2 at x = +w/2, each pad facing the other), z the
approach direction (the gripper moves along +z onto the object; the palm lies at negative z) and
y = z cross x. A pad is a pad_width (y) x pad_height (z) rectangle centred on its contact point;
a finger is a box of finger_thickness behind its pad, reaching finger_length back to the palm.

Preset sizes are approximate outlines from the Robotiq datasheets (fingertip pads, body box):
measure your own gripper and pass a `Gripper` for real work.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import tyro


@dataclasses.dataclass(frozen=True)
class Gripper:
    """A two-finger parallel-jaw gripper; all lengths in metres.

    Attributes:
      name: label written to the outputs.
      stroke: largest opening between the pads.
      min_width: smallest object width it is asked to grasp.
      pad_width: pad size across the finger (gripper y).
      pad_height: pad size along the approach (gripper z).
      finger_thickness: finger depth behind the pad (gripper x).
      finger_length: from the pad centre back to the palm face (along -z).
      palm_size: (x, y, z) extents of the palm box behind the fingers.
      pad_spacing: spacing of the sampled pad surface points.
    """

    name: str
    stroke: float
    min_width: float
    pad_width: float
    pad_height: float
    finger_thickness: float
    finger_length: float
    palm_size: tuple[float, float, float]
    pad_spacing: float = 0.001

    def __post_init__(self):
        for f in ("stroke", "pad_width", "pad_height", "finger_thickness", "finger_length", "pad_spacing"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Gripper.{f} must be finite and > 0, got {v!r}")
        if not 0 <= self.min_width < self.stroke:
            raise ValueError(f"Gripper.min_width must be in [0, stroke), got {self.min_width!r}")
        if len(self.palm_size) != 3 or not all(math.isfinite(v) and v > 0 for v in self.palm_size):
            raise ValueError(f"Gripper.palm_size must be three lengths > 0, got {self.palm_size!r}")
        if self.palm_size[0] < self.stroke + 2 * self.finger_thickness:
            raise ValueError("Gripper.palm_size[0] must span the open fingers (stroke + 2 thickness)")

    def pad_grid(self) -> tuple[int, int]:
        """(ny, nz) pad samples across and along the pad."""
        return (max(1, round(self.pad_width / self.pad_spacing)),
                max(1, round(self.pad_height / self.pad_spacing)))

    def pad_points(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Sampled flat pad surface in the pad's frame (x = 0 plane, (y, z) on a grid).

        Args:
          margin: extra surface sampled around the pad (the same plane continued), so the pad's
            ZMS describes the pad surface, not the edge of a finite sample.

        Returns:
          points: (M, 3) float32; inner: (M,) bool, the samples on the pad itself, in (y, z)
          row-major order of `pad_grid()`.
        """
        ny, nz = self.pad_grid()
        extra = math.ceil(margin / self.pad_spacing) if margin > 0 else 0
        iy = np.arange(-extra, ny + extra)
        iz = np.arange(-extra, nz + extra)
        y = -self.pad_width / 2 + (iy + 0.5) * self.pad_width / ny
        z = -self.pad_height / 2 + (iz + 0.5) * self.pad_height / nz
        yy, zz = np.meshgrid(y, z, indexing="ij")
        pts = np.stack([np.zeros(yy.size), yy.ravel(), zz.ravel()], axis=1).astype(np.float32)
        inner = ((iy >= 0) & (iy < ny))[:, None] & ((iz >= 0) & (iz < nz))[None, :]
        return pts, inner.ravel()


ROBOTIQ_2F85 = Gripper(
    name="robotiq-2f85", stroke=0.085, min_width=0.004, pad_width=0.022, pad_height=0.038,
    finger_thickness=0.012, finger_length=0.055, palm_size=(0.130, 0.060, 0.090),
)
ROBOTIQ_2F140 = Gripper(
    name="robotiq-2f140", stroke=0.140, min_width=0.006, pad_width=0.027, pad_height=0.050,
    finger_thickness=0.014, finger_length=0.075, palm_size=(0.180, 0.065, 0.110),
)
PRESETS = {"2f85": ROBOTIQ_2F85, "2f140": ROBOTIQ_2F140}
"""Gripper presets by CLI name."""


def preset_name(gripper: Gripper) -> str:
    """The `PRESETS` key of a preset gripper (its `name` for any other)."""
    return next((k for k, v in PRESETS.items() if v == gripper), gripper.name)


GRIPPER_BY_NAME = tyro.constructors.PrimitiveConstructorSpec(
    nargs=1, metavar="{" + ",".join(PRESETS) + "}",
    instance_from_str=lambda args: PRESETS[args[0]],
    is_instance=lambda x: isinstance(x, Gripper),
    str_from_instance=lambda g: [preset_name(g)],
    choices=tuple(PRESETS))
"""How tyro reads a `Gripper` field from the command line: by preset name."""


@functools.lru_cache(maxsize=32)
def pad_zms(gripper: Gripper, radius: float) -> np.ndarray:
    """(2, ny, nz, 3) ZMS of each finger's pad surface, in the gripper frame, at rho = `radius`.

    Computed with the same ZMS as the object, over the pad surface continued by `radius` on
    every side. A flat pad gives zeros (to float32 rounding). Finger 2's pad faces -x, so its
    x component is mirrored.
    """
    from jaxzms.cloud.drivers import zms  # the host helper picks capacities (host imports no gripper)

    pts, inner = gripper.pad_points(margin=radius)
    shift = zms(pts, radius).shift[inner].reshape(*gripper.pad_grid(), 3)
    mirrored = shift * np.array([-1.0, 1.0, 1.0], np.float32)
    out = np.stack([shift, mirrored]).astype(np.float32)
    out.flags.writeable = False  # cached: shared by every caller
    return out


__all__ = ["GRIPPER_BY_NAME", "Gripper", "PRESETS", "ROBOTIQ_2F140", "ROBOTIQ_2F85", "pad_zms", "preset_name"]
