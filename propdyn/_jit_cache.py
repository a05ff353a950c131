"""Where numba keeps compiled kernels, and whether they are there, without importing numba.

numba's on-disk cache is keyed by each file's own contents, so a kernel that calls a jitted
function from another file keeps the old machine code when only the callee changes. Keying
the cache directory on a hash of all engine sources makes a stale kernel impossible, and keeps
caches out of site-packages (which may be read-only).

Location: NUMBA_CACHE_DIR set by the user wins (used as it is); otherwise
$PROPDYN_CACHE_DIR/numba/<engine digest>, PROPDYN_CACHE_DIR defaulting to
$XDG_CACHE_HOME/propdyn (~/.cache/propdyn). The directory may be shared by concurrent
processes and machines: numba writes every index and data file to a temporary name and
renames it into place, so a reader sees a whole file or none (tests/cli/test_startup.py).

`cache_status()` tells which engine kernels (those the engine calls; helpers only tests call
are left out; and the forms of `dynamics` asked for, one per combination of effector kinds)
have a fresh cache entry, from numba's own index
files (the same locator rules as numba.core.caching.UserProvidedCacheLocator: directory
`<parent dir>_<sha1 of the source dir>`, index `<file stem>.<function>-<first line>.pyXY.nbi`
holding numba's version and the sha256 of the source file). It reads files only: cheap enough
to ask before every run.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import re
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

PACKAGE_DIR = Path(__file__).parent
ENGINE_DIR = PACKAGE_DIR / "engine"
# [s] compiling on an empty cache, the notice's figure until one has been timed on the machine
# itself (the project's 2-core machine, 2026-12-25, bench/bench_startup.py --cold): the first
# run of an open-loop built-in 19-35 s ("run"), with pointed burns 44 s ("run:pointed"), with
# a compiled closed loop 83-111 s ("run:closed_loop"), by the hour of this shared VM;
# `propdyn warmup` (every built-in's kernels) 182 s in one process; `propdyn validate` of a
# [control] built-in (its torque-authority check builds the model) 20 s.
DEFAULT_COMPILE_SECONDS = {"run": 30.0, "run:pointed": 45.0, "run:closed_loop": 90.0,
                           "warmup": 182.0, "validate": 20.0}
RUN_KINDS = ("run", "run:pointed", "run:closed_loop")  # compile_kind's, one figure each
_expected_run = "run"  # the kind of the run this process last loaded (expect_run)
COMPILE_TIMES_FILE = "compile-seconds.json"
# the share of a whole cold compile that a model with a new combination of effector kinds
# compiles when every kernel is cached otherwise: nearly all, every kernel taking the model is
# specialised again (gps-slosh cold 30.0 s alone, 26.9 s after rocket-centrifugal, 2026-12-25)
NEW_FORMS_SHARE = 0.9

# `@njit(...)` or `@numba.njit(...)` with cache=True, then (after other decorators) its def.
_DECORATOR = re.compile(r"^@(?:numba\.)?n?jit\((?P<args>[^)]*)\)\s*(?:#.*)?$")
_DEF = re.compile(r"^def\s+(?P<name>\w+)\s*\(")
# `dynamics` is compiled in forms (engine/dynamics.py: _form), one per combination of the
# effector kinds present and of the slaved passes, each cached under its own name and numba's
# disambiguator the line of `def dynamics`
FORMS_SOURCE = ENGINE_DIR / "dynamics.py"
_FORMS_DEF = re.compile(r"^def dynamics\(", re.MULTILINE)
_CALL = re.compile(r"(\w+)\(")
_DEFINED = re.compile(r"^\s*def (\w+)\(", re.MULTILINE)


def compile_kind(scenario) -> str:
    """What a run of the scenario compiles (RUN_KINDS): a closed loop ([control]), the slaved
    passes of pointed burns, or neither."""
    if scenario.control is not None:
        return "run:closed_loop"
    return "run:pointed" if scenario.has_pointed_burns else "run"


def expect_run(scenario) -> None:
    """Note the kind of run the scenario just loaded is (scenarios.load: before anything of
    it compiles, its torque-authority check included): the compile notice's estimate and
    the time it records are that kind's."""
    global _expected_run
    _expected_run = compile_kind(scenario)


def expected_run() -> str:
    """The kind of the run last loaded in this process ("run" before any)."""
    return _expected_run


def _sources_digest(package_dir: Path) -> str:
    h = hashlib.sha256()
    for path in sorted((package_dir / "engine").rglob("*.py")):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_root() -> Path:
    """propdyn's own cache folder (compile timings, the scenario JSON Schema)."""
    if os.environ.get("PROPDYN_CACHE_DIR"):
        return Path(os.environ["PROPDYN_CACHE_DIR"]).expanduser().absolute()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return (base / "propdyn").absolute()


def configure() -> None:
    """Set NUMBA_CACHE_DIR (before numba is imported) unless the user set it."""
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    os.environ["NUMBA_CACHE_DIR"] = str(cache_root() / "numba" / _sources_digest(PACKAGE_DIR))


def numba_cache_dir() -> Path | None:
    """The folder numba caches in (None: NUMBA_CACHE_DIR set empty, numba's default of a
    __pycache__ beside each source)."""
    configure()
    value = os.environ["NUMBA_CACHE_DIR"]
    return Path(value) if value else None


@dataclass(frozen=True)
class Kernel:
    """One `@njit(cache=True)` function of the engine that numba caches on its own (kernels
    with inline="always" are compiled into their callers and have no entry)."""

    source: Path
    name: str
    first_line: int  # of its first decorator: numba's disambiguator (co_firstlineno)
    called: bool = True  # by the engine's own code (else a helper for tests and users)

    @property
    def label(self) -> str:
        return f"{self.source.relative_to(PACKAGE_DIR).with_suffix('').as_posix()}.{self.name}"

    def index_path(self, cache_dir: Path | None) -> Path:
        folder = self.source.parent.absolute()
        if cache_dir is None:  # numba's InTreeCacheLocator
            where = folder / "__pycache__"
        else:  # numba's UserProvidedCacheLocator
            where = cache_dir / f"{folder.name}_{hashlib.sha1(str(folder).encode()).hexdigest()}"
        abi = getattr(sys, "abiflags", "")
        stem = f"{self.source.stem}.{self.name}-{self.first_line}"
        return where / f"{stem}.py{sys.version_info[0]}{sys.version_info[1]}{abi}.nbi"


def engine_kernels(engine_dir: Path = ENGINE_DIR) -> list[Kernel]:
    """Every cached top-level kernel of the engine, found by reading the sources."""
    texts = {path: path.read_text(encoding="utf-8") for path in sorted(engine_dir.rglob("*.py"))}
    calls = _calls(texts.values())
    kernels = []
    for path, text in texts.items():
        lines = text.splitlines()
        for i, line in enumerate(lines):
            match = _DECORATOR.match(line)
            if match is None or "cache=True" not in match["args"] or "inline" in match["args"]:
                continue
            if i > 0 and lines[i - 1].startswith("@"):
                continue  # not the first decorator: co_firstlineno is the first one's line
            for following in lines[i + 1:i + 6]:
                found = _DEF.match(following)
                if found:
                    kernels.append(Kernel(path, found["name"], i + 1,
                                          calls.get(found["name"], 0) > 0))
                    break
    return kernels


def dynamics_form(tanks: bool, thrusters: bool, pendulums: bool, slaved: bool = False,
                  pressure_fed: bool = False) -> str:
    """The name `dynamics` is compiled and cached under for these kinds (present or not; with
    `pressure_fed`, nozzles whose flow depends on their feed pressure) and for the steppers
    (`dynamics_...`) or slaved_dynamics' passes (`slaved_...`)."""
    nozzles = "pressure_fed_thrusters" if pressure_fed else "thrusters"
    kinds = [kind for kind, present in (("tanks", tanks), (nozzles, thrusters),
                                        ("pendulums", pendulums)) if present]
    return f"{'slaved' if slaved else 'dynamics'}_{'_'.join(kinds) or 'rigid'}"


def form_kernels(forms) -> list[Kernel]:
    """The kernels of these forms of `dynamics`: (tanks, thrusters, pendulums, slaved,
    pressure_fed) each."""
    text = FORMS_SOURCE.read_text(encoding="utf-8")
    found = _FORMS_DEF.search(text)
    if found is None:
        raise RuntimeError(f"no `def dynamics(` in {FORMS_SOURCE}")
    line = text.count("\n", 0, found.start()) + 1
    return [Kernel(FORMS_SOURCE, dynamics_form(*form), line) for form in dict.fromkeys(forms)]


def _calls(texts) -> dict[str, int]:
    """How often each name is called (`name(`, its own `def name(` not counted) in these
    sources."""
    counts: dict[str, int] = {}
    for text in texts:
        for name in _CALL.findall(text):
            counts[name] = counts.get(name, 0) + 1
        for name in _DEFINED.findall(text):
            counts[name] -= 1
    return counts


def _numba_version() -> str | None:
    """numba.__version__ without importing numba: its versioneer file, else the metadata."""
    from importlib import util

    spec = util.find_spec("numba")
    if spec is None:
        return None
    if spec.origin:
        try:
            text = (Path(spec.origin).parent / "_version.py").read_text(encoding="utf-8")
            found = re.search(r'"version":\s*"([^"]+)"', text)
            if found:
                return found.group(1)
        except OSError:
            pass
    from importlib import metadata

    try:
        return metadata.version("numba")
    except metadata.PackageNotFoundError:
        return None


def _is_fresh(kernel: Kernel, cache_dir: Path | None, version: str | None,
              digests: dict[Path, bytes]) -> bool:
    """numba loads an index only if it was written by this numba version for this very source
    (caching.IndexDataCacheFile._load_index): the version is the first pickle in the file,
    the source's sha256 digest is stored in it as raw bytes."""
    try:
        data = kernel.index_path(cache_dir).read_bytes()
    except OSError:
        return False
    if version is None or not data.startswith(pickle.dumps(version, protocol=-1)):
        return False
    if kernel.source not in digests:
        digests[kernel.source] = hashlib.sha256(kernel.source.read_bytes()).digest()
    return digests[kernel.source] in data


@dataclass(frozen=True)
class CacheStatus:
    cache_dir: Path | None
    cached: list[Kernel]
    cold: list[Kernel]

    @property
    def is_cold(self) -> bool:
        return bool(self.cold)

    @property
    def total(self) -> int:
        return len(self.cached) + len(self.cold)


def cache_status(forms=()) -> CacheStatus:
    """Which engine kernels numba would load from the cache, and which it would compile;
    with the forms of `dynamics` given ((tanks, thrusters, pendulums, slaved, pressure_fed)
    each: those some scenarios need, form_kernels)."""
    cache_dir = numba_cache_dir()
    version, digests = _numba_version(), {}
    cached, cold = [], []
    for kernel in [k for k in engine_kernels() if k.called] + form_kernels(forms):
        (cached if _is_fresh(kernel, cache_dir, version, digests) else cold).append(kernel)
    return CacheStatus(cache_dir, cached, cold)


# ------------------------------------------------------------------- compile-time estimates


WARMUP_LOCK_FILE = "warmup.lock"


@contextmanager
def warmup_lock(on_wait: Callable[[], None] | None = None) -> Iterator[bool]:
    """Held while this process warms the kernel cache: another warm-up of the same cache
    (`propdyn warmup`, a Dask worker's preload) waits for it, then finds the kernels there
    instead of compiling them all again beside it. Yields whether it had to wait (`on_wait()`
    called first). An advisory lock (flock) on a file in the cache folder; the operating
    system releases it when the process ends, however it ends."""
    import fcntl

    folder = numba_cache_dir() or cache_root()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(folder / WARMUP_LOCK_FILE, "a+")
    except OSError:  # a read-only cache: nothing to warm into anyway; no lock to take
        yield False
        return
    with handle:
        waited = False
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            waited = True
            if on_wait is not None:
                on_wait()
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield waited
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _times_path() -> Path:
    return cache_root() / COMPILE_TIMES_FILE


def _cold_share(status: CacheStatus) -> float:
    """The share of the kernels that compile: those cold, or (nothing cold but compiling) a
    model with a new combination of effector kinds, whose forms of `dynamics` and the
    steppers' specialisations for them compile (NEW_FORMS_SHARE)."""
    return len(status.cold) / status.total if status.cold and status.total else NEW_FORMS_SHARE


def _recorded() -> dict:
    try:
        recorded = json.loads(_times_path().read_text(encoding="utf-8"))
        return recorded if isinstance(recorded, dict) else {}
    except (OSError, ValueError):
        return {}


def record_compile_seconds(seconds: float, status: CacheStatus, what: str = "run") -> None:
    """Remember how long a `what` (RUN_KINDS, "warmup", "validate") compiled here, from the
    cache state `status` it started with (scaled to an empty cache; for the notice)."""
    path = _times_path()
    recorded = _recorded()
    recorded[what] = {"seconds": seconds / _cold_share(status), "when": time.time()}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(recorded), encoding="utf-8")
        os.replace(tmp, path)  # atomic: concurrent writers leave one whole file
    except OSError:
        pass  # an estimate only


def estimated_compile_seconds(status: CacheStatus, what: str = "run") -> float:
    """About how long a `what` (a run of RUN_KINDS, "warmup", "validate") compiles from the
    cache state `status`: the last one timed on this machine; else, for a kind of run not
    timed here, another kind's time here scaled by their benchmark figures (this machine's
    speed); else the benchmark's figure. Scaled to the share of kernels that compile."""
    recorded = _recorded()
    seconds = _recorded_seconds(recorded, what)
    if not seconds > 0 and what in RUN_KINDS:
        for other in RUN_KINDS:
            timed = _recorded_seconds(recorded, other)
            if timed > 0:
                seconds = timed * DEFAULT_COMPILE_SECONDS[what] / DEFAULT_COMPILE_SECONDS[other]
                break
    if not seconds > 0:  # (nothing recorded, or nonsense)
        seconds = DEFAULT_COMPILE_SECONDS[what]
    return seconds * _cold_share(status)


def _recorded_seconds(recorded: dict, what: str) -> float:
    try:
        seconds = float(recorded[what]["seconds"])
    except (KeyError, TypeError, ValueError):
        return 0.0
    return seconds if 0 < seconds < math.inf else 0.0  # (nonsense, or infinite: nothing)
