"""The Reef Guidance System runtime for Python.

Everything here runs the same library code as the ``rgs`` binary::

    import rgs
    plan = rgs.load("profiles/patch-threshold.yaml")   # load, check, plan (as rgs validate)
    a = plan.analyze("frame.jpg")                       # bytes, a path, or an HxWx3 uint8 array
    a.probs.shape                                       # (rows, cols, classes)
    d = plan.decide(a)                                  # the profile's policy, sandboxed
    for rec in rgs.read_log("out/decisions.jsonl"): ...
    rgs.read_log("out/decisions.jsonl").to_pandas()
    rgs.read_log("out/decisions.jsonl").to_pandas(probs=True)  # + probabilities, shadows, outcomes
    rgs.read_log("out/decisions.jsonl").to_xarray()            # set x camera x row x col x class
    plan.analyze_many(paths, progress=True)             # the runtime's decode pipeline
    rgs.replay("out/decisions.jsonl", plan, alpha=0.3)  # a sweep point, no YAML written

ONNX Runtime: ``ORT_DYLIB_PATH`` when set, else the library of the ``onnxruntime`` package
installed in this environment (``pip install rgs[cpu]``, or onnxruntime-gpu / a Jetson wheel),
else the project's ``.tools/onnxruntime``. ``rgs.onnxruntime_library()`` says which.
"""

from __future__ import annotations

import glob
import json
import logging
import os
from importlib import util as _importlib_util
from typing import Any, Iterator, Optional

from . import _rgs
from ._rgs import (  # noqa: F401  (re-exported)
    Analysis,
    Decision,
    Diagnostic,
    FrameError,
    Plan,
    ProfileError,
    RgsError,
    __version__,
    eval_decisions,
    frame_exif,
    survey_folder,
)

__all__ = [
    "Analysis",
    "Decision",
    "Diagnostic",
    "FrameError",
    "eval_decisions",
    "Log",
    "Plan",
    "ProfileError",
    "RgsError",
    "load",
    "onnxruntime_library",
    "read_log",
    "replay",
    "frame_exif",
    "survey_folder",
]

_log = logging.getLogger("rgs")


def onnxruntime_library() -> tuple[Optional[str], str]:
    """The ONNX Runtime library a plan loads, and where it was found: ``("...", "ORT_DYLIB_PATH")``,
    ``("...", "onnxruntime package")``, or ``(None, "project .tools/onnxruntime")`` (the
    runtime's own search)."""
    env = os.environ.get("ORT_DYLIB_PATH")
    if env:
        return env, "ORT_DYLIB_PATH"
    spec = _importlib_util.find_spec("onnxruntime")
    if spec is not None and spec.submodule_search_locations:
        for loc in spec.submodule_search_locations:
            libs = sorted(glob.glob(os.path.join(loc, "capi", "libonnxruntime.so*")))
            libs += sorted(glob.glob(os.path.join(loc, "capi", "libonnxruntime*.dylib")))
            libs += sorted(glob.glob(os.path.join(loc, "capi", "onnxruntime.dll")))
            if libs:
                return libs[0], "onnxruntime package"
    return None, "project .tools/onnxruntime"


def load(path: "str | os.PathLike[str]", onnxruntime: "str | os.PathLike[str] | None" = None) -> Plan:
    """Loads, checks and plans a profile, as ``rgs validate`` and ``rgs run`` do.

    Raises ``rgs.ProfileError`` (with ``.diagnostics``: file, line, column, key path and
    message of each finding, and ``.report``: the validator's report) when the profile does
    not load or the validator refuses it. The model and the policies load on first use.
    """
    if onnxruntime is None:
        lib, where = onnxruntime_library()
    else:
        lib, where = os.fspath(onnxruntime), "argument"
    _log.info("ONNX Runtime: %s (%s)", lib or "searched by the runtime", where)
    return _rgs.load(os.fspath(path), lib)


# One flat row per record for tables; the whole record stays in `record` (JSON text).
_COLUMNS: list[tuple[str, str]] = [
    ("seq", "int64"),
    ("written_at_ms", "int64"),
    ("timestamp_ms", "int64"),
    ("lat", "float64"),
    ("lon", "float64"),
    ("cameras", "string"),
    ("sources", "string"),
    ("missing_cameras", "string"),
    ("policy", "string"),
    ("deploy", "bool"),
    ("score", "float32"),
    ("reason", "string"),
    ("fail_safe", "bool"),
    ("fail_safe_cause", "string"),
    ("coverage", "float64"),
    ("drops", "int64"),
    ("late_by_ms", "float64"),
    ("provider", "string"),
    ("total_ms", "float64"),
    ("inference_ms", "float64"),
    ("decide_ms", "float64"),
    ("profile_sha256", "string"),
    ("model_sha256", "string"),
    ("plugin_sha256", "string"),
    ("record", "string"),
]


def flat_record(rec: dict[str, Any]) -> dict[str, Any]:
    """The flat row of one record (the columns of ``Log.to_arrow``)."""
    gps = rec.get("gps") or {}
    d = rec.get("decision") or {}
    lat = rec.get("latency_ms") or {}
    h = rec.get("hashes") or {}
    frames = rec.get("frames") or []
    return {
        "seq": rec.get("seq"),
        "written_at_ms": rec.get("written_at_ms"),
        "timestamp_ms": rec.get("timestamp_ms"),
        "lat": gps.get("lat"),
        "lon": gps.get("lon"),
        "cameras": ",".join(f["camera"] for f in frames),
        "sources": "\n".join(f["source"] for f in frames),
        "missing_cameras": ",".join(rec.get("missing_cameras") or []),
        "policy": d.get("policy"),
        "deploy": d.get("deploy"),
        "score": d.get("score"),
        "reason": d.get("reason"),
        "fail_safe": bool(d.get("fail_safe")) or rec.get("fail_safe_cause") is not None,
        "fail_safe_cause": rec.get("fail_safe_cause"),
        "coverage": rec.get("coverage"),
        "drops": sum(1 for a in rec.get("actuation") or [] if a.get("triggered")),
        "late_by_ms": rec.get("late_by_ms"),
        "provider": rec.get("provider"),
        "total_ms": lat.get("total"),
        "inference_ms": lat.get("inference"),
        "decide_ms": lat.get("decide"),
        "profile_sha256": h.get("profile"),
        "model_sha256": h.get("model"),
        "plugin_sha256": h.get("plugin"),
        "record": json.dumps(rec, separators=(",", ":")),
    }


def table_schema():
    """The Arrow schema of ``Log.to_arrow`` (needs pyarrow)."""
    import pyarrow as pa

    return pa.schema([(name, pa.type_for_alias(t)) for name, t in _COLUMNS])


def records_table(records: "list[dict[str, Any]]", extra: "dict[str, Any] | None" = None):
    """An Arrow table of records (one flat row each, see ``flat_record``); ``extra`` adds
    constant columns (``rgs-batch`` adds the survey id)."""
    import pyarrow as pa

    rows = [flat_record(r) for r in records]
    schema = table_schema()
    cols = {name: pa.array([r[name] for r in rows], type=schema.field(name).type) for name, _ in _COLUMNS}
    table = pa.table(cols, schema=schema)
    for k, v in (extra or {}).items():
        table = table.append_column(k, pa.array([v] * len(rows), type=pa.string()))
    return table


class Log:
    """A decision log: iterate its records (dicts, as written), or take them as a table."""

    def __init__(self, path: "str | os.PathLike[str]"):
        self.path = os.fspath(path)
        # Opened once now so that a missing or unreadable log fails here.
        _rgs.read_log(self.path)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(_rgs.read_log(self.path))

    def to_arrow(self, probs: bool = False):
        """The records as a ``pyarrow.Table``, one flat row each (needs pyarrow); with
        ``probs``, the columns of ``to_pandas(probs=True)``."""
        if probs:
            import pyarrow as pa

            return pa.Table.from_pandas(self.to_pandas(probs=True), preserve_index=False)
        return records_table(list(self))

    def to_pandas(self, probs: bool = False):
        """The records as a ``pandas.DataFrame``, one row per frame set (needs pyarrow and
        pandas).

        Without ``probs``: the 25 flat columns of ``to_arrow`` (``seq``, ``deploy``,
        ``score``, ``reason``, ..., the whole record as JSON text in ``record``).

        With ``probs=True``, the same row per frame set gains typed columns (nullable
        pandas dtypes: ``<NA>`` where a set has no such entry):

        - ``cause``, ``policy_coverage``, ``decide_latency_us``: the actuating decision's
          fail-safe cause, the coverage its policy reported, its time;
        - ``side_<side>_deploy``, ``side_<side>_score``: its per-side decisions;
        - ``shadow_<name>_deploy`` / ``_score`` / ``_reason`` / ``_fail_safe`` / ``_cause``
          / ``_coverage`` (and ``shadow_<name>_side_<side>_deploy``): each shadow policy's;
        - ``actuation_<dispenser>_triggered`` / ``_outcome`` / ``_inventory_left``: what
          each dispenser did;
        - ``p_<camera>_r<row>_c<col>_<class>``: every patch's class probability (float32,
          NaN where the set has no analysis of that camera), row-major as logged.

        The wide form is one feature row per frame set (for a model or a scatter plot); for
        the tidy long form (one row per set, camera, patch and class) take
        ``to_xarray()["probs"].to_dataframe()``.
        """
        if not probs:
            return self.to_arrow().to_pandas()
        import pandas as pd

        from . import tables

        records = list(self)
        flat = records_table(records).to_pandas()
        return pd.concat([flat, tables.extra_columns(records)], axis=1)

    def to_xarray(self):
        """The records as an ``xarray.Dataset`` (needs xarray).

        - ``probs``: float32 over ``(set, camera, row, col, class)``, NaN where a set has
          no analysis of a camera (its frame was missing or failed);
        - coordinates: ``seq`` and ``time`` along ``set`` (``ds.sel(seq=12)`` works),
          ``camera`` (ids), ``row``, ``col``, ``class`` (names in model output order),
          ``side``, ``shadow`` (shadow policy names), ``dispenser``;
        - per set: ``deploy``, ``score``, ``reason``, ``fail_safe``, ``fail_safe_cause``,
          ``coverage``, ``drops``, ``lat``, ``lon``, ``late_by_ms``;
        - ``side_deploy`` / ``side_score`` over ``(set, side)``, ``shadow_deploy`` /
          ``shadow_score`` / ``shadow_reason`` / ``shadow_fail_safe`` over ``(set,
          shadow)``, ``triggered`` / ``outcome`` / ``inventory_left`` over ``(set,
          dispenser)``. Flags that a set may lack are floats: 1.0 true, 0.0 false, NaN
          absent (so ``ds.shadow_deploy.mean("set")`` is the shadow's deploy rate).

        ``ds.probs.sel(**{"class": "deploy"}).mean(["row", "col"])`` is each set's mean
        p(deploy) per camera; ``ds.probs.to_dataframe()`` the tidy long table.
        """
        from . import tables

        return tables.to_xarray(list(self), self.path)


def read_log(path: "str | os.PathLike[str]") -> Log:
    """The records of a decision log written by ``rgs run``, ``rgs replay`` or ``rgs-batch``.

    Raises ``rgs.RgsError`` naming the path for anything that is not a regular file (a FIFO,
    ``/dev/zero``, a directory), and for a line longer than ``rgs replay`` reads (16 MiB)."""
    return Log(path)


def replay(
    log: "str | os.PathLike[str]",
    plan: Plan,
    out: "str | os.PathLike[str] | None" = None,
    *,
    alpha: Any = None,
    settings: "dict[str, Any] | None" = None,
) -> dict[str, Any]:
    """Re-decides a log with a plan's policies (as ``rgs replay``); ``out`` writes the new log.

    ``alpha`` and ``settings`` override the actuating policy's (``decision.alpha``, and
    ``decision.settings`` key by key, a key set to None removed) for this replay, without
    writing a profile: the profile with those values goes through the same load, check and
    plugin admission as a profile file, so a value the profile could not hold raises
    ``rgs.ProfileError`` with the diagnostics ``rgs validate`` gives a file holding it (same
    code, key path and message; line and column of the key in the plan's profile).
    A sweep::

        for a in (0.2, 0.3, 0.4, 0.5):
            r = rgs.replay(log, plan, alpha=a)
            print(a, r["deploys_replayed"], r["deploy_changed"])

    Returns the report: ``records``, ``redecided``, ``without_analysis``,
    ``deploy_changed``, ``not_identical``, ``identical``, ``deploys_recorded``,
    ``deploys_replayed``, ``differences`` (the first 50), ``changed`` (every record whose
    deploy flag changed), ``other_model`` (records logged with another model than the plan's;
    ``reanalysed`` and ``patches_changed`` are 0 here: ``rgs replay --reanalyse`` runs the
    plan's model again), and what ran: ``override``
    (``{"alpha": ..., "settings": ...}`` as given, None without), ``alpha`` and
    ``settings`` (the actuating policy's, override applied) and ``profile``."""
    return _rgs.replay(
        os.fspath(log), plan, None if out is None else os.fspath(out), alpha=alpha, settings=settings
    )
