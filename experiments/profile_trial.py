"""Where `jaxzms trial` spends its time: the command run twice in one process (cold: compiles
included; warm: JAX's in-memory caches hot), the warm run under cProfile, and a table of the
functions with the most cumulative and own time. Run it on a GPU machine and with
JAX_PLATFORMS=cpu on the same machine to compare backends in one sitting.

    python experiments/profile_trial.py [--args "trial ..."] [--top 25] [--out DIR]

Writes DIR/profile_trial_<backend>.md (default DIR experiments/results) and prints it.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import shlex
import tempfile
import time
from pathlib import Path


def run_once(argv: list[str]) -> float:
    from jaxzms.cli import main

    t0 = time.perf_counter()
    try:
        main(argv)
    except SystemExit as err:  # tyro and the CLI exit on errors
        if err.code not in (0, None):
            raise
    return time.perf_counter() - t0


def table(stats: pstats.Stats, key: str, top: int) -> str:
    buf = io.StringIO()
    stats.stream = buf
    stats.sort_stats(key).print_stats(top)
    return buf.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--args", default="trial --top-k 5", help="the jaxzms command (--out is set here)")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    a = ap.parse_args()
    import jax

    backend = jax.default_backend()
    device = jax.devices()[0].device_kind
    argv = shlex.split(a.args)
    with tempfile.TemporaryDirectory() as tmp:
        cold = run_once(argv + ["--out", f"{tmp}/cold"])
        prof = cProfile.Profile()
        prof.enable()
        warm = run_once(argv + ["--out", f"{tmp}/warm"])
        prof.disable()
    stats = pstats.Stats(prof)
    text = (f"# `jaxzms {a.args}` profiled on {backend} ({device})\n\n"
            f"| run | wall s |\n|---|---|\n| cold (compiles) | {cold:.1f} |\n| warm | {warm:.1f} |\n\n"
            f"## warm run, by cumulative time\n\n```\n{table(stats, 'cumulative', a.top)}```\n\n"
            f"## warm run, by own time\n\n```\n{table(stats, 'tottime', a.top)}```\n")
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"profile_trial_{backend}.md"
    path.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
