"""How objects are dropped and settled: the physics, the rest test, the retries (`SettleConfig`)."""

from __future__ import annotations

import dataclasses
import math

from jaxzms.sim.trial_world import TrialConfig


@dataclasses.dataclass(frozen=True)
class SettleConfig:
    """How dropped clutter is settled (SI units).

    Attributes:
      trial: the grasp trials' physics that settling runs in (timestep, integrator, friction
        cone, solver; the objects' density, friction, contact impedance and convex parts).
      damping: velocity damping while settling, 1/s: each free joint's damping is this times
        the body's mass (linear) or its mean principal inertia (angular), so rocking and
        rolling die out within seconds. Damping forces vanish at rest, so a rest pose is an
        equilibrium without them too.
      noslip_iterations: MuJoCo's no-slip solver passes per step: soft friction lets loaded
        contacts creep at 1-3 mm/s forever (leaning objects never came to rest below 1 mm/s);
        4 passes stop it (80 % of 15-object drops at rest within 5 s, against 25 % without).
        C MuJoCo and MJX impl "warp" run it; MJX impl "jax" has no no-slip solver and ignores it.
      drop_gap: an object's lowest point starts this far above the bench or the objects under
        it, m.
      placement_tries: spots tried per object for one clear of the objects dropped before it;
        after that it is dropped onto them.
      max_time: a drop not at rest after this much simulated time is resampled, s.
      check_dt: positions are checked every this many simulated seconds (speeds every step).
      rest_speed: at rest: every object's fastest point slower than this at every step of the
        last `rest_time`, m/s.
      rest_time: the window of `rest_speed`, s. A whole window, not samples: a drill chattering
        on its convex parts (10 um, 0.4 s period, up to 6 mm/s) was slow at two samples 50 ms
        apart.
      min_time: no rest before this much simulated time (objects start still, in mid-air), s.
      region_margin: a centre of mass this far outside the clutter region, or below the bench
        top, fails the drop, m.
      max_attempts: drops tried per world before giving up (ValueError).
    """

    trial: TrialConfig = TrialConfig()
    damping: float = 5.0
    noslip_iterations: int = 4
    drop_gap: float = 0.02
    placement_tries: int = 50
    max_time: float = 5.0
    check_dt: float = 0.05
    rest_speed: float = 1e-3
    rest_time: float = 0.2
    min_time: float = 0.2
    region_margin: float = 0.05
    max_attempts: int = 20

    def __post_init__(self):
        for f in ("damping", "drop_gap", "min_time", "region_margin"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SettleConfig.{f} must be finite and >= 0, got {v!r}")
        for f in ("max_time", "check_dt", "rest_speed", "rest_time"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SettleConfig.{f} must be finite and > 0, got {v!r}")
        if self.check_dt < self.trial.timestep or self.max_time < self.check_dt:
            raise ValueError("SettleConfig needs timestep <= check_dt <= max_time")
        if self.placement_tries < 1 or self.max_attempts < 1 or self.noslip_iterations < 0:
            raise ValueError("SettleConfig needs placement_tries, max_attempts >= 1, noslip_iterations >= 0")

    @property
    def steps_per_check(self) -> int:
        return max(1, round(self.check_dt / self.trial.timestep))

    @property
    def rest_checks(self) -> int:
        """Consecutive calm checks that make `rest_time`."""
        return max(1, math.ceil(self.rest_time / (self.steps_per_check * self.trial.timestep) - 1e-9))

    @property
    def checks(self) -> int:
        return max(1, math.ceil(self.max_time / (self.steps_per_check * self.trial.timestep) - 1e-9))


__all__ = ["SettleConfig"]
