"""Generated inputs of a world, built by SUMO's own tools and cached beside it: a network
from `netgenerate` options, and random car and pedestrian traffic from `randomTrips.py` for
each traffic seed (the run's seed: a seed changes the trips, not only SUMO's RNG)."""

from __future__ import annotations

import glob
import hashlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from rulecore.errors import InputError

# netgenerate options a world may not set (the output is ours; no configuration files)
FORBIDDEN = frozenset({"output-file", "o", "configuration-file", "c", "save-configuration",
                       "plain-output-prefix", "output.street-names"})
TRAFFIC_KINDS = ("cars", "pedestrians")
# randomTrips options a world may not set (the files and the seed are the run's)
TRIPS_FORBIDDEN = frozenset({"n", "net-file", "o", "output-trip-file", "r", "route-file",
                             "seed", "pedestrians", "prefix", "c", "configuration-file"})
TIMEOUT = 300  # s a SUMO tool may take


class GenerateError(InputError):
    """A SUMO tool refused (the text is its first error line)."""


def _tool_error(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if "rror" in ln]
    return lines[0] if lines else (text.strip().splitlines() or ["failed"])[-1]


def cached(out: Path, make: Callable[[str], list[str]]) -> Path:
    """`out`, made once by the command `make(tmp)` writing to the temporary file `tmp`
    (then renamed: parallel runs and an interrupted build never see half a file)."""
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=out.suffix + ".tmp")
    os.close(fd)
    try:
        env = dict(os.environ, SUMO_HOME=sumo_home())
        proc = subprocess.run(make(tmp), capture_output=True, text=True, timeout=TIMEOUT,
                              check=False, env=env)
        if proc.returncode != 0 or os.path.getsize(tmp) == 0:
            raise GenerateError(_tool_error(proc.stderr + proc.stdout))
        os.replace(tmp, out)
    finally:
        # The temporary file, and what a tool wrote beside it (duarouter's alternatives).
        for leftover in out.parent.glob(glob.escape(os.path.basename(tmp)) + "*"):
            leftover.unlink(missing_ok=True)
    return out


def sumo_home() -> str:
    """SUMO_HOME: the `sumo` package of the `eclipse-sumo` wheel (its tools are there)."""
    import sumo

    return str(os.path.dirname(sumo.__file__))


def digest(*parts: str) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(p.encode() + b"\0")
    return h.hexdigest()[:16]


def option_args(options: dict[str, str]) -> list[str]:
    out: list[str] = []
    for k in sorted(options):
        out += [f"--{k}", options[k]]
    return out


def generate_network(world_file: Path, options: dict[str, str], netgenerate: str) -> Path:
    """The network netgenerate builds from `options`, cached under `.build/`."""
    key = digest(netgenerate, *(f"{k}={v}" for k, v in sorted(options.items())))
    out = world_file.parent / ".build" / f"{world_file.stem}-gen-{key}.net.xml"
    return cached(out, lambda tmp: [netgenerate, "--no-warnings", "true",
                                    *option_args(options), "--output-file", tmp])


def random_traffic(world_file: Path, network: Path, spec: dict[str, dict[str, str]],
                   seed: int, end: float) -> list[Path]:
    """Route files of random trips for this traffic seed: cars (routed, validated) and
    pedestrians, each as `randomTrips.py` makes them from the world's options."""
    tool = os.path.join(sumo_home(), "tools", "randomTrips.py")
    out: list[Path] = []
    stat = network.stat()
    net_key = digest(str(network.resolve()), str(stat.st_size), str(stat.st_mtime_ns))
    for kind in TRAFFIC_KINDS:
        if kind not in spec:
            continue
        opts = {"end": f"{end:g}", **spec[kind]}
        key = digest(net_key, kind, str(seed), *(f"{k}={v}" for k, v in sorted(opts.items())))
        path = world_file.parent / ".build" / f"{world_file.stem}-{kind}-s{seed}-{key}.rou.xml"

        def command(tmp: str, _kind: str = kind, _opts: dict[str, str] = opts) -> list[str]:
            cmd = [sys.executable, tool, "-n", str(network), "--seed", str(seed),
                   "--prefix", "ped" if _kind == "pedestrians" else "veh",
                   *option_args(_opts)]
            if _kind == "pedestrians":
                cmd.append("--pedestrians")
            # The trips through duarouter (--validate drops the unroutable ones; without -r
            # randomTrips writes routes.rou.xml into the working folder). The trips go beside
            # this process's temporary file: the baselines of one seed build the same routes
            # at once, and a shared trips file was written by two randomTrips at a time.
            return [*cmd, "--validate", "-o", f"{tmp}.trips.xml", "-r", tmp]

        out.append(cached(path, command))
    return out
