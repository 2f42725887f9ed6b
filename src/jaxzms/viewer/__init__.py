"""The browser viewer (viser): clouds, ZM shifts, grasps, and trial replay.

    app         `jaxzms view`: the cloud, its ZM points and shifts, sliders that recompute
    replay      `jaxzms view TRIAL_DIR`: the trial world's meshes moved through the samples
"""

__all__ = [  # the submodules
    "app", "replay"
]


from jaxzms.common.lazy import submodule_getattr  # noqa: E402

__getattr__ = submodule_getattr(__name__, __all__)
