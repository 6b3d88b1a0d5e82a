"""Campaigns: many randomized or gridded lockstep scenarios on Dask (``fpr-sitl campaign FILE``).

A campaign file (``config/campaigns/*.yaml``, :class:`CampaignSpec`) names a
base scenario (``config/scenarios/*.yaml``), the robot and simulator configs,
fixed ``overrides`` and the ``parameters`` to randomize or grid. Every run is
``sitl.scenarios.runner.run_scenario(scenario, model, sitl_config)`` — the
shipped agent core in lockstep against the MuJoCo plant — on a
``dask.distributed`` worker: an embedded ``LocalCluster`` by default, any
scheduler with ``scheduler: tcp://HOST:PORT``.

Parameters address a field of one of the three configs by a dotted path, a
number for a list index, e.g. ``scenario.seed`` (pose noise), ``sitl.noise.seed``
(the autopilots' estimators), ``scenario.wind.mean_m_s.0``,
``sitl.world.payloads.0.mass_kg`` (a payload the agents do not know: a mass
error), ``sitl.battery.a_f.1`` with ``op: scale`` (a thrust-calibration
error: the true battery law differs from the agents'), ``sitl.cameras.latency_s``,
``scenario.comm_cut.start_s``. Missing sub-structs are created with their
defaults. Distributions: ``uniform`` (low, high), ``normal`` (mean, std),
``loguniform`` (low, high), ``choice`` (values), ``seed`` (an integer), and
``grid`` (values: every run count is repeated at every grid point).

Run ``k`` draws its values from ``numpy.random.default_rng([seed, k])``: a run
is reproducible from the campaign seed and its index alone
(``fpr-sitl campaign FILE --rerun k``). Results stream into one CSV row per
run (written by the client as results arrive, deduplicated by run index, so a
run retried after a failed or killed worker is counted once; ``--resume``
skips the runs already in the file) and an HTML summary
(:mod:`sitl.campaign_report`).
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import msgspec
import numpy as np

from onboard.configfile import ConfigError, FieldError, check_finite, convert, load
from onboard.configpaths import resolve

__all__ = [
    "CampaignSpec", "ParamSpec", "RunSpec", "CampaignResult", "load_campaign", "plan", "build_run",
    "run_one", "run_campaign", "make_client", "COLUMNS",
]

Dist = Literal["uniform", "normal", "loguniform", "choice", "seed", "grid"]
TARGETS = ("scenario", "sitl", "robot")
DEFAULT_METRICS = ("roll_deg", "pitch_deg", "mean_theta_deg", "tilt_max_deg")


class ParamSpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """One randomized or gridded field: ``path`` = ``scenario.|sitl.|robot.`` + dotted field path."""

    path: str
    dist: Dist = "uniform"
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: list[Any] | None = None
    #: ``set`` the value, ``scale`` (multiply) or ``add`` to the base value
    op: Literal["set", "scale", "add"] = "set"
    name: str | None = None  #: column name (default: the path)

    def __post_init__(self) -> None:
        head = self.path.split(".", 1)[0]
        if head not in TARGETS or "." not in self.path:
            raise FieldError("path", self.path, "must start with scenario., sitl. or robot. and name a field")
        if self.dist in ("uniform", "loguniform"):
            if self.low is None or self.high is None:
                raise FieldError("low", self.low, f"{self.dist} needs low and high")
            check_finite("low", self.low)
            check_finite("high", self.high)
            if not self.high >= self.low:
                raise FieldError("high", self.high, "must be >= low")
            if self.dist == "loguniform" and not self.low > 0:
                raise FieldError("low", self.low, "loguniform needs low > 0")
        elif self.dist == "normal":
            if self.mean is None or self.std is None:
                raise FieldError("std", self.std, "normal needs mean and std")
            check_finite("mean", self.mean)
            check_finite("std", self.std)
            if self.std < 0:
                raise FieldError("std", self.std, "must be >= 0")
        elif self.dist in ("choice", "grid"):
            if not self.values:
                raise FieldError("values", self.values, f"{self.dist} needs a non-empty list of values")

    @property
    def column(self) -> str:
        return self.name or self.path


class CampaignSpec(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """Top level of a campaign file (``config/campaigns/*.yaml``)."""

    name: str
    scenario: str  #: base scenario, e.g. config/scenarios/hover-45-C.yaml
    robot: str = "config/robot.yaml"
    sitl: str = "config/sitl.yaml"
    runs: int = 10  #: random draws (per grid point when a parameter is a grid)
    seed: int = 0  #: campaign seed: run k draws from default_rng([seed, k])
    #: fixed changes to the base configs: {scenario: {...}, sitl: {...}, robot: {...}}
    overrides: dict[str, dict[str, Any]] = msgspec.field(default_factory=dict)
    parameters: list[ParamSpec] = msgspec.field(default_factory=list)
    #: ScenarioResult.rmse keys kept as columns (empty: every key the runs report)
    metrics: list[str] = msgspec.field(default_factory=list)
    #: the metric that ranks the worst runs in the summary (default: the first metric)
    worst_by: str | None = None
    retries: int = 2  #: a run that raised is resubmitted this many times

    def __post_init__(self) -> None:
        if not self.runs >= 1:
            raise FieldError("runs", self.runs, "must be >= 1")
        if not self.retries >= 0:
            raise FieldError("retries", self.retries, "must be >= 0")
        bad = set(self.overrides) - set(TARGETS)
        if bad:
            raise FieldError("overrides", sorted(bad), "keys must be scenario, sitl or robot")
        cols = [p.column for p in self.parameters]
        if len(set(cols)) != len(cols):
            raise FieldError("parameters", cols, "column names must be unique (give a name)")


def load_campaign(path: str | Path) -> CampaignSpec:
    return load(path, CampaignSpec)


@dataclass(frozen=True)
class RunSpec:
    """One run: its index, the values drawn for it and the grid point it belongs to."""

    index: int
    values: dict[str, Any]
    grid_point: int = 0


def _draw(p: ParamSpec, rng: np.random.Generator) -> Any:
    if p.dist == "uniform":
        return float(rng.uniform(p.low, p.high))
    if p.dist == "loguniform":
        return float(math.exp(rng.uniform(math.log(p.low), math.log(p.high))))  # type: ignore[arg-type]
    if p.dist == "normal":
        return float(rng.normal(p.mean, p.std))
    if p.dist == "choice":
        return p.values[int(rng.integers(len(p.values)))]  # type: ignore[index]
    if p.dist == "seed":
        return int(rng.integers(0, 2**31 - 1))
    raise ValueError(p.dist)


def plan(spec: CampaignSpec) -> list[RunSpec]:
    """Every run of the campaign, in index order (grid points × ``runs``).

    Random values of run ``k`` come from ``default_rng([spec.seed, k])`` in the
    order of ``spec.parameters``: the same file gives the same runs.
    """
    grids = [p for p in spec.parameters if p.dist == "grid"]
    points = list(itertools.product(*[p.values for p in grids])) if grids else [()]  # type: ignore[misc]
    out = []
    k = 0
    for g, point in enumerate(points):
        for _ in range(spec.runs):
            rng = np.random.default_rng([spec.seed, k])
            vals: dict[str, Any] = {}
            gi = iter(point)
            for p in spec.parameters:
                vals[p.column] = next(gi) if p.dist == "grid" else _draw(p, rng)
            out.append(RunSpec(k, vals, g))
            k += 1
    return out


# --- applying values to the configs (as builtins, validated back into structs) ---

def _parse_path(path: str) -> list[str | int]:
    keys: list[str | int] = []
    for part in path.split("."):
        while "[" in part:
            head, rest = part.split("[", 1)
            if head:
                keys.append(head)
            idx, part = rest.split("]", 1)
            keys.append(int(idx))
        if part:
            keys.append(int(part) if part.isdigit() else part)
    return keys


def _set(doc: dict[str, Any], keys: list[str | int], value: Any, op: str, where: str) -> None:
    cur: Any = doc
    for k, nxt in zip(keys[:-1], keys[1:]):
        if isinstance(k, int):
            if not isinstance(cur, list) or k >= len(cur):
                raise ConfigError(f"{where}: index [{k}] is out of range")
            if cur[k] is None:
                cur[k] = [] if isinstance(nxt, int) else {}
            cur = cur[k]
        else:
            if cur.get(k) is None:
                cur[k] = [] if isinstance(nxt, int) else {}
            cur = cur[k]
    last = keys[-1]
    if isinstance(last, int):
        if not isinstance(cur, list) or last >= len(cur):
            raise ConfigError(f"{where}: index [{last}] is out of range")
        base = cur[last]
    else:
        base = cur.get(last)
    if op != "set":
        if not isinstance(base, (int, float)) or isinstance(base, bool):
            raise ConfigError(f"{where}: op {op!r} needs a numeric base value, found {base!r}")
        value = base * value if op == "scale" else base + value
    if isinstance(last, int):
        cur[last] = value
    else:
        cur[last] = value


def _plain(obj: Any) -> Any:
    """A struct as dicts and lists (tuples too become lists, so that an index can be set)."""

    def lists(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: lists(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [lists(v) for v in x]
        return x

    return lists(msgspec.to_builtins(obj))


def _merge(base: dict[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), dict) else v
    return out


def base_documents(spec: CampaignSpec) -> dict[str, dict[str, Any]]:
    """The three configs as plain data (validated once here), overrides applied."""
    from onboard.model.params import RobotConfig
    from sitl.config import SitlConfig
    from sitl.scenarios.runner import Scenario

    docs = {
        "scenario": _plain(load(spec.scenario, Scenario)),
        "sitl": _plain(load(spec.sitl, SitlConfig)),
        "robot": _plain(load(spec.robot, RobotConfig)),
    }
    for t, extra in spec.overrides.items():
        docs[t] = _merge(docs[t], extra)
    return docs


def build_run(docs: Mapping[str, dict[str, Any]], params: list[ParamSpec], values: Mapping[str, Any]):
    """``(Scenario, FPRModel, SitlConfig)`` of one run (raises ConfigError on a bad value)."""
    import copy

    from onboard.model import FPRModel
    from onboard.model.params import RobotConfig, RobotParams
    from sitl.config import SitlConfig
    from sitl.scenarios.runner import Scenario

    types = {"scenario": Scenario, "sitl": SitlConfig, "robot": RobotConfig}
    d = copy.deepcopy(dict(docs))
    for p in params:  # a sub-struct that is null (e.g. the scenario's wind) comes back with its defaults
        head, rest = p.path.split(".", 1)
        _materialize(d[head], _parse_path(rest))
    for k, v in list(d.items()):  # fill the created structs' defaults (lists to index into)
        try:
            d[k] = _plain(convert(v, types[k], f"campaign {k}"))
        except ConfigError:
            pass  # a created struct with required fields (e.g. comm_cut): the values fill them
    for p in params:
        head, rest = p.path.split(".", 1)
        _set(d[head], _parse_path(rest), values[p.column], p.op, p.path)
    sc = convert(d["scenario"], Scenario, "campaign scenario")
    cfg = convert(d["sitl"], SitlConfig, "campaign sitl")
    robot = convert(d["robot"], RobotConfig, "campaign robot")
    return sc, FPRModel(RobotParams.from_config(robot)), cfg


def _materialize(doc: dict[str, Any], keys: list[str | int]) -> None:
    """Replace null mappings on the way to a field by {} (filled with defaults on conversion)."""
    cur: Any = doc
    for k, nxt in zip(keys[:-1], keys[1:]):
        if isinstance(k, int):
            if not isinstance(cur, list) or k >= len(cur):
                return
            if cur[k] is None and not isinstance(nxt, int):
                cur[k] = {}
            cur = cur[k]
        elif isinstance(cur, dict):
            if cur.get(k) is None and not isinstance(nxt, int):
                cur[k] = {}
            cur = cur.get(k)
        else:
            return


#: columns before the parameters and metrics
COLUMNS = ["run", "grid_point", "passed", "armed", "error", "failed_criteria", "sim_s", "wall_s", "worker"]


def run_one(docs: Mapping[str, dict[str, Any]], params: list[ParamSpec], run: RunSpec) -> dict[str, Any]:
    """Fly one run (on a Dask worker) and return its row.

    A configuration the values make invalid is a row with ``error`` (not retried);
    any other exception propagates, so Dask retries the run.
    """
    import contextlib
    import io

    from sitl.scenarios.runner import run_scenario

    t0 = time.perf_counter()
    row: dict[str, Any] = {"run": run.index, "grid_point": run.grid_point, **run.values}
    try:
        row["worker"] = __import__("distributed").get_worker().address
    except (ImportError, ValueError):
        row["worker"] = "local"
    try:
        sc, model, cfg = build_run(docs, params, run.values)
    except (ConfigError, ValueError) as exc:
        row.update(passed=False, armed=False, error=str(exc), failed_criteria="", sim_s=0.0,
                   wall_s=time.perf_counter() - t0, metrics={})
        return row
    with contextlib.redirect_stderr(io.StringIO()):  # the agents' log lines stay on the worker
        res = run_scenario(sc, model, cfg)
    row.update(
        passed=bool(res.passed), armed=bool(res.armed), error="",
        failed_criteria="; ".join(c.name for c in res.criteria if not c.passed),
        sim_s=float(sc.duration_s), wall_s=time.perf_counter() - t0, metrics=dict(res.rmse),
    )
    return row


# --- execution ---

def make_client(scheduler: str | None, workers: int) -> tuple[Any, Any]:
    """A Dask client on ``scheduler`` (tcp://HOST:PORT) or on a new LocalCluster of
    ``workers`` single-threaded processes. Returns (client, cluster-or-None)."""
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout=30), None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    return Client(cluster), cluster


class Progress:
    """A one-line progress bar on a stream (runs done / total, failures, rate, ETA)."""

    def __init__(self, total: int, done: int = 0, stream: Any = None, enabled: bool = True) -> None:
        self.total, self.done, self.failed = total, done, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.start_done = done

    def update(self, passed: bool) -> None:
        self.done += 1
        self.failed += int(not passed)
        if self.enabled:
            el = time.perf_counter() - self.t0
            rate = (self.done - self.start_done) / el if el > 0 else 0.0
            eta = (self.total - self.done) / rate if rate > 0 else math.inf
            w = 30
            fill = int(w * self.done / max(self.total, 1))
            self.stream.write(f"\r[{'#' * fill}{'.' * (w - fill)}] {self.done}/{self.total} runs, "
                              f"{self.failed} failed, {60 * rate:.1f} runs/min, ETA {eta:.0f} s ")
            self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class CampaignResult:
    spec: CampaignSpec
    rows: list[dict[str, Any]]
    wall_s: float
    n_workers: int
    csv_path: Path
    html_path: Path | None = None
    skipped: int = 0  #: runs already in the file (--resume)
    timeline: list[tuple[float, int]] = field(default_factory=list)  #: (wall s, run) as results arrived

    @property
    def sim_s(self) -> float:
        return float(sum(float(r.get("sim_s") or 0.0) for r in self.rows))


def _flatten(row: dict[str, Any], metrics: list[str]) -> dict[str, Any]:
    out = {k: v for k, v in row.items() if k != "metrics"}
    m = row.get("metrics", {})
    for k in metrics:
        out[k] = m.get(k, "")
    return out


def read_rows(path: Path) -> list[dict[str, str]]:
    if not path.exists() or path.stat().st_size == 0:
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def run_campaign(
    spec: CampaignSpec,
    client: Any,
    csv_path: str | Path,
    html_path: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    campaign_file: str | None = None,
) -> CampaignResult:
    """Submit every run to ``client`` and stream the rows into ``csv_path``.

    Each run is one Dask task (key ``<name>-run-<k>``, ``retries=spec.retries``);
    a task whose worker died is rescheduled by the scheduler. Rows are written
    as they arrive, once per run index.
    """
    from distributed import as_completed

    csv_path = Path(csv_path)
    runs = plan(spec)
    docs = base_documents(spec)
    metrics = list(spec.metrics)
    if not metrics:  # what every C / NC hover or trajectory run reports (ScenarioResult.rmse)
        metrics = list(DEFAULT_METRICS)
    param_cols = [p.column for p in spec.parameters]
    fieldnames = COLUMNS + param_cols + metrics
    done: set[int] = set()
    rows: list[dict[str, Any]] = []
    if resume:
        for r in read_rows(csv_path):
            done.add(int(r["run"]))
            rows.append(r)
    todo = [r for r in runs if r.index not in done]
    mode = "a" if (resume and done) else "w"
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    bar = Progress(len(runs), len(done), enabled=progress)
    t0 = time.perf_counter()
    timeline: list[tuple[float, int]] = []
    # once per worker, not once per run; one object under a fresh key: a dict scattered as is
    # takes its own keys ('robot', 'scenario', 'sitl') as data keys, and a campaign right after
    # another one on the same client then raced the release of the first one's data
    # (CI: "Could not find data: ['robot', 'scenario']", every run failed)
    (docs_f,) = client.scatter([docs], broadcast=True, hash=False)
    futures = [
        client.submit(run_one, docs_f, list(spec.parameters), r, key=f"{spec.name}-run-{r.index}",
                      retries=spec.retries, pure=False)
        for r in todo
    ]
    n_workers = len(client.scheduler_info().get("workers", {}))
    with csv_path.open(mode, newline="") as f:
        w = csv.DictWriter(f, fieldnames=fieldnames, extrasaction="ignore")
        if mode == "w":
            w.writeheader()
        try:
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # the run raised on every attempt
                    k = int(str(fut.key).rsplit("-", 1)[1])
                    rs = runs[k]
                    row = {"run": k, "grid_point": rs.grid_point, **rs.values, "passed": False, "armed": False,
                           "error": f"{type(exc).__name__}: {exc}", "failed_criteria": "", "sim_s": 0.0,
                           "wall_s": 0.0, "worker": "", "metrics": {}}
                if int(row["run"]) in done:  # never count a run twice
                    continue
                done.add(int(row["run"]))
                flat = _flatten(row, metrics)
                w.writerow(flat)
                f.flush()
                rows.append(flat)
                timeline.append((time.perf_counter() - t0, int(row["run"])))
                bar.update(bool(row["passed"]))
                if on_result is not None:
                    on_result(row)
        finally:
            bar.close()
            for fut in futures:
                fut.release()
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: int(r["run"]))
    res = CampaignResult(spec, rows, wall, n_workers, csv_path, None, len(runs) - len(todo), timeline)
    if html_path is not None:
        from sitl.campaign_report import write_report

        res.html_path = Path(html_path)
        write_report(res, metrics, res.html_path, campaign_file)
    return res


def rerun(spec: CampaignSpec, index: int) -> dict[str, Any]:
    """Run ``index`` again in this process (same values, same seeds)."""
    runs = plan(spec)
    if not 0 <= index < len(runs):
        raise ConfigError(f"--rerun {index}: the campaign has runs 0..{len(runs) - 1}")
    return run_one(base_documents(spec), list(spec.parameters), runs[index])


def iter_numeric(rows: Iterable[Mapping[str, Any]], key: str) -> Iterator[float]:
    for r in rows:
        try:
            v = float(r.get(key, ""))
        except (TypeError, ValueError):
            continue
        if math.isfinite(v):
            yield v


def default_paths(spec: CampaignSpec, output: str | None, html: str | None) -> tuple[Path, Path]:
    csv_path = Path(output) if output else Path(f"campaign-{spec.name}.csv")
    html_path = Path(html) if html else csv_path.with_suffix(".html")
    return csv_path, html_path


def campaign_file_path(path: str) -> str:
    """The file a campaign argument names (config names are looked up)."""
    try:
        return os.fspath(resolve(path))
    except Exception:  # noqa: BLE001 - the loader reports the error
        return path
