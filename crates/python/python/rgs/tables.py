"""A decision log as the tables a data scientist works with: ``Log.to_pandas(probs=True)``
(one row per frame set, every probability, decision, shadow decision and actuation outcome
its own typed column) and ``Log.to_xarray()`` (the probabilities as a labelled array over
frame set x camera x row x col x class, with the per-set decisions beside them).

Both read the records exactly as written (``rgs.read_log``); nothing is recomputed.
"""

from __future__ import annotations

from typing import Any, Iterable, Optional

import numpy as np


def _ordered(seen: dict, key) -> None:
    if key not in seen:
        seen[key] = len(seen)


class _Shape:
    """What the records hold, in order of first appearance: cameras, classes, grid, sides,
    shadows, dispensers."""

    def __init__(self, records: list[dict[str, Any]]):
        cams: dict[str, int] = {}
        sides: dict[str, int] = {}
        shadows: dict[str, int] = {}
        dispensers: dict[str, int] = {}
        self.classes: Optional[list[str]] = None
        self.level: Optional[str] = None
        self.rows = self.cols = 0
        for rec in records:
            for f in rec.get("frames") or []:
                _ordered(cams, f["camera"])
            for c in rec.get("missing_cameras") or []:
                _ordered(cams, c)
            a = rec.get("analysis")
            if a:
                if self.classes is None:
                    self.classes, self.level = list(a["classes"]), a.get("level")
                elif list(a["classes"]) != self.classes:
                    raise ValueError(
                        f"record seq {rec.get('seq')}: classes {a['classes']} differ from "
                        f"{self.classes} of the records before (logs of two models joined?)"
                    )
                for c in a["cameras"]:
                    _ordered(cams, c["id"])
                    self.rows, self.cols = max(self.rows, c["rows"]), max(self.cols, c["cols"])
            for s in (rec.get("decision") or {}).get("per_side") or []:
                _ordered(sides, s["side"])
            for s in rec.get("shadow") or []:
                _ordered(shadows, s["policy"])
            for act in rec.get("actuation") or []:
                _ordered(dispensers, act["dispenser"])
        self.cameras, self.sides = list(cams), list(sides)
        self.shadows, self.dispensers = list(shadows), list(dispensers)
        self.classes = self.classes or []

    def probs(self, records: list[dict[str, Any]]) -> np.ndarray:
        """(set, camera, row, col, class) float32; NaN where a set has no such patch."""
        out = np.full(
            (len(records), len(self.cameras), self.rows, self.cols, len(self.classes)), np.nan, np.float32
        )
        cam = {c: i for i, c in enumerate(self.cameras)}
        for i, rec in enumerate(records):
            for c in (rec.get("analysis") or {}).get("cameras") or []:
                p = np.asarray(c["probs"], np.float32).reshape(c["rows"], c["cols"], len(self.classes))
                out[i, cam[c["id"]], : c["rows"], : c["cols"]] = p
        return out


def _by(items: Iterable[dict[str, Any]], key: str) -> dict[str, dict[str, Any]]:
    return {x[key]: x for x in items or []}


def _column_name(*parts: Any) -> str:
    return "_".join(str(p) for p in parts)


def extra_columns(records: list[dict[str, Any]]):
    """The columns ``to_pandas(probs=True)`` adds to the flat ones, as a ``pandas.DataFrame``
    (see ``Log.to_pandas``)."""
    import pandas as pd

    shape = _Shape(records)
    cols: dict[str, Any] = {}
    n = len(records)
    decisions = [rec.get("decision") or {} for rec in records]
    cols["cause"] = pd.array([d.get("cause") for d in decisions], dtype="string")
    cols["policy_coverage"] = pd.array([d.get("coverage") for d in decisions], dtype="Float32")
    cols["decide_latency_us"] = pd.array([d.get("latency_us") for d in decisions], dtype="Int64")
    for side in shape.sides:
        got = [_by(d.get("per_side"), "side").get(side) for d in decisions]
        cols[_column_name("side", side, "deploy")] = pd.array([g and g["deploy"] for g in got], dtype="boolean")
        cols[_column_name("side", side, "score")] = pd.array([g and g["score"] for g in got], dtype="Float32")
    for name in shape.shadows:
        got = [_by(rec.get("shadow"), "policy").get(name) for rec in records]
        for field, dtype in (
            ("deploy", "boolean"), ("score", "Float32"), ("reason", "string"),
            ("fail_safe", "boolean"), ("cause", "string"), ("coverage", "Float32"),
        ):
            cols[_column_name("shadow", name, field)] = pd.array(
                [None if g is None else g.get(field) for g in got], dtype=dtype
            )
        for side in shape.sides:
            per = [None if g is None else _by(g.get("per_side"), "side").get(side) for g in got]
            cols[_column_name("shadow", name, "side", side, "deploy")] = pd.array(
                [p and p["deploy"] for p in per], dtype="boolean"
            )
    for disp in shape.dispensers:
        got = [_by(rec.get("actuation"), "dispenser").get(disp) for rec in records]
        for field, dtype in (("triggered", "boolean"), ("outcome", "string"), ("inventory_left", "Int64")):
            cols[_column_name("actuation", disp, field)] = pd.array(
                [None if g is None else g.get(field) for g in got], dtype=dtype
            )
    frame = pd.DataFrame(cols, index=pd.RangeIndex(n))
    probs = shape.probs(records)
    p = probs.reshape(n, int(np.prod(probs.shape[1:])))
    names = [
        _column_name("p", cam, f"r{r}", f"c{c}", k)
        for cam in shape.cameras
        for r in range(shape.rows)
        for c in range(shape.cols)
        for k in shape.classes
    ]
    return pd.concat([frame, pd.DataFrame(p, columns=names, index=frame.index)], axis=1)


def to_xarray(records: list[dict[str, Any]], source: str = ""):
    """The records as an ``xarray.Dataset`` (see ``Log.to_xarray``)."""
    import xarray as xr

    shape = _Shape(records)
    n = len(records)
    seq = np.array([rec["seq"] for rec in records], np.int64)
    ts = [rec.get("timestamp_ms") for rec in records]
    time = np.array([np.datetime64(t, "ms") if t is not None else np.datetime64("NaT", "ms") for t in ts])
    d = [rec.get("decision") or {} for rec in records]
    gps = [rec.get("gps") or {} for rec in records]

    def floats(values, dtype=np.float64):
        return np.array([np.nan if v is None else v for v in values], dtype)

    def objects(values):
        a = np.empty(len(values), object)
        a[:] = values
        return a

    data: dict[str, Any] = {
        "probs": (("set", "camera", "row", "col", "class"), shape.probs(records)),
        "deploy": ("set", np.array([bool(x.get("deploy")) for x in d])),
        "score": ("set", floats([x.get("score") for x in d], np.float32)),
        "reason": ("set", objects([x.get("reason") for x in d])),
        "fail_safe": (
            "set",
            np.array([bool(x.get("fail_safe")) or r.get("fail_safe_cause") is not None for x, r in zip(d, records)]),
        ),
        "fail_safe_cause": ("set", objects([r.get("fail_safe_cause") for r in records])),
        "coverage": ("set", floats([r.get("coverage") for r in records])),
        "drops": ("set", np.array([sum(1 for a in r.get("actuation") or [] if a.get("triggered")) for r in records], np.int64)),
        "lat": ("set", floats([g.get("lat") for g in gps])),
        "lon": ("set", floats([g.get("lon") for g in gps])),
        "late_by_ms": ("set", floats([r.get("late_by_ms") for r in records])),
    }
    def grid(rows, f, dtype):
        return np.array([[f(g) for g in row] for row in rows], dtype).reshape(n, len(rows[0]) if rows else 0)

    def flag(field):
        return lambda g: np.nan if g is None else float(bool(g.get(field)))

    side = [[_by(x.get("per_side"), "side").get(s) for s in shape.sides] for x in d]
    data["side_deploy"] = (("set", "side"), grid(side, flag("deploy"), np.float64))
    data["side_score"] = (("set", "side"), grid(side, lambda g: np.nan if g is None else g["score"], np.float32))
    sh = [[_by(r.get("shadow"), "policy").get(s) for s in shape.shadows] for r in records]
    data["shadow_deploy"] = (("set", "shadow"), grid(sh, flag("deploy"), np.float64))
    data["shadow_score"] = (("set", "shadow"), grid(sh, lambda g: np.nan if g is None else g["score"], np.float32))
    data["shadow_reason"] = (("set", "shadow"), grid(sh, lambda g: None if g is None else g["reason"], object))
    data["shadow_fail_safe"] = (("set", "shadow"), grid(sh, flag("fail_safe"), np.float64))
    act = [[_by(r.get("actuation"), "dispenser").get(x) for x in shape.dispensers] for r in records]
    data["triggered"] = (("set", "dispenser"), grid(act, flag("triggered"), np.float64))
    data["outcome"] = (("set", "dispenser"), grid(act, lambda g: None if g is None else g["outcome"], object))
    data["inventory_left"] = (
        ("set", "dispenser"),
        grid(act, lambda g: np.nan if g is None else g["inventory_left"], np.float64),
    )
    ds = xr.Dataset(
        data,
        coords={
            "seq": ("set", seq),
            "time": ("set", time),
            "camera": list(shape.cameras),
            "row": np.arange(shape.rows),
            "col": np.arange(shape.cols),
            "class": list(shape.classes),
            "side": list(shape.sides),
            "shadow": list(shape.shadows),
            "dispenser": list(shape.dispensers),
        },
        attrs={"source": source, "level": shape.level or ""},
    )
    ds["probs"].attrs["description"] = "class probabilities per patch, NaN where a set has no such patch"
    for name in ("side_deploy", "shadow_deploy", "shadow_fail_safe", "triggered"):
        ds[name].attrs["description"] = "1.0 true, 0.0 false, NaN where the set has no such entry"
    return ds.set_xindex("seq")
