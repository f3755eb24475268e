"""rgs-batch: a survey archive re-analysed and re-decided on Ray Data.

    rgs-batch PROFILE INPUT --out DIR [--address ADDR] [--actors N] [--labels CSV]

INPUT is a manifest (CSV or Parquet; columns ``uri``, ``survey``, ``camera``, ``timestamp``
and optionally ``lat``, ``lon``, ``label``) or a folder of survey folders (each listed as
``rgs run`` lists a camera's folder: one sub-folder per camera id, or the frames themselves
for a one-camera profile). URIs are local paths or anything pyarrow's filesystems open
(``s3://``, ``gs://`` with the credentials of the environment).

The job: read each frame's bytes (Ray tasks) -> analyse them in an actor pool, each actor
holding one loaded plan (the model loaded once per actor; a GPU per actor when the
profile's execution providers ask for CUDA or TensorRT) -> group by survey -> each survey's
frames sorted and matched into frame sets, decided, actuated on dispensers whose triggers go
nowhere, and recorded by ``rgs run``'s own code (``Plan.decide_survey``) -> per survey
``surveys/<id>/decisions.jsonl`` (read by ``rgs replay`` and ``rgs eval``) and
``surveys/<id>/records.parquet``; then ``records.parquet`` (every record, with its survey)
and ``summary.json`` (per survey and overall figures; the ``rgs eval decisions`` metrics
when labels are given).

A frame that cannot be read or analysed gets its error record (a fail-safe decision) and
the job goes on; an actor lost mid-job is restarted by Ray and its batches retried; a
re-run skips the surveys whose logs are complete (``--force`` re-does them).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import threading
import time
from typing import Any, Optional

import rgs

SURVEYS_DIR = "surveys"

# Columns the job carries from reading to deciding.
META = ["survey", "camera", "source", "uri", "timestamp_ms", "lat", "lon", "refused", "error"]


def log(msg: str) -> None:
    print(f"[rgs-batch] {msg}", file=sys.stderr, flush=True)


# --- input ------------------------------------------------------------------------------


def _timestamp_ms(v: Any) -> Optional[int]:
    """A manifest timestamp: ms since the Unix epoch (an integer), or an ISO 8601 time."""
    import pandas as pd

    if v is None or (isinstance(v, float) and v != v) or v is pd.NaT:
        return None
    if isinstance(v, (int,)) or (hasattr(v, "dtype") and getattr(v.dtype, "kind", "") in "iu"):
        return int(v)
    if isinstance(v, float):
        return int(v)
    s = str(v).strip()
    if not s:
        return None
    if s.lstrip("-").isdigit():
        return int(s)
    t = pd.Timestamp(s)
    if t.tzinfo is None:
        t = t.tz_localize("UTC")
    return int(t.value // 1_000_000)


def _row_time(path: str, column: str, i: int, v: Any) -> Optional[int]:
    try:
        return _timestamp_ms(v)
    except (ValueError, TypeError, OverflowError) as e:
        # Row numbers as a spreadsheet shows them: the header is row 1.
        raise SystemExit(
            f"{path}: row {i + 2}, column `{column}`: {v!r} is not a time "
            f"(ms since the Unix epoch, or ISO 8601): {e}"
        )


def read_manifest(path: str, plan: rgs.Plan):
    """The manifest's rows as a DataFrame with the job's columns."""
    import pandas as pd

    if path.endswith(".parquet"):
        df = pd.read_parquet(path)
    else:
        df = pd.read_csv(path, dtype={"survey": str, "camera": str})
    cols = {c.lower(): c for c in df.columns}

    def col(*names: str) -> Optional[str]:
        for n in names:
            if n in cols:
                return cols[n]
        return None

    uri = col("uri", "frame", "path", "image")
    survey = col("survey", "survey_id")
    if uri is None or survey is None:
        raise SystemExit(
            f"{path}: a manifest needs a `uri` and a `survey` column (it has {', '.join(df.columns)})"
        )
    camera = col("camera", "camera_id")
    if camera is None and len(plan.cameras) != 1:
        raise SystemExit(
            f"{path}: the profile has cameras {', '.join(plan.cameras)}: the manifest needs a `camera` column"
        )
    ts, lat, lon, label = col("timestamp_ms", "timestamp", "time"), col("lat", "latitude"), col("lon", "longitude"), col("label")
    base = os.path.dirname(os.path.abspath(path))

    def resolve(u: str) -> str:
        u = str(u)
        if "://" in u or os.path.isabs(u):
            return u
        return os.path.join(base, u)

    out = pd.DataFrame(
        {
            "survey": df[survey].astype(str),
            "camera": df[camera].astype(str) if camera else plan.cameras[0],
            "uri": [resolve(u) for u in df[uri]],
            "timestamp_ms": [_row_time(path, ts, i, v) for i, v in enumerate(df[ts])] if ts else None,
            "lat": df[lat].astype(float) if lat else None,
            "lon": df[lon].astype(float) if lon else None,
            "refused": False,
            "error": None,
        }
    )
    out["source"] = out["uri"]
    if label:
        out["label"] = df[label].astype(str)
    bad = sorted(set(out["camera"]) - set(plan.cameras))
    if bad:
        raise SystemExit(
            f"{path}: camera(s) {', '.join(bad)} are not the profile's ({', '.join(plan.cameras)})"
        )
    return out


def scan_folders(root: str, plan: rgs.Plan):
    """Every survey folder under ``root``, listed as ``rgs run`` lists it."""
    import pandas as pd

    rows = []
    for name in sorted(os.listdir(root)):
        d = os.path.join(root, name)
        if not os.path.isdir(d):
            continue
        for f in plan.scan(d):
            rows.append(
                {
                    "survey": name,
                    "camera": f["camera"],
                    "source": f["source"],
                    "uri": f["path"] or f["source"],
                    "timestamp_ms": f["timestamp_ms"],
                    "lat": f["lat"],
                    "lon": f["lon"],
                    "refused": f["refused"],
                    "error": f["error"],
                }
            )
    if not rows:
        raise SystemExit(f"{root}: no survey folder with frames in it")
    return pd.DataFrame(rows)


def survey_dir(out: str, survey: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in survey)
    return os.path.join(out, SURVEYS_DIR, safe or "_")


def complete(out: str, survey: str) -> bool:
    d = survey_dir(out, survey)
    return os.path.exists(os.path.join(d, "decisions.jsonl")) and os.path.exists(
        os.path.join(d, "figures.json")
    )


# --- the Ray stages ---------------------------------------------------------------------


def read_bytes(batch, max_bytes: int):
    """Reads each frame's bytes (refusing, before reading, any larger than ``max_bytes``)."""
    import pyarrow.fs as pafs

    data, errors = [], []
    for uri, source, err in zip(batch["uri"], batch["source"], batch["error"]):
        if isinstance(err, str):
            data.append(b"")
            errors.append(err)
            continue
        try:
            fs, path = pafs.FileSystem.from_uri(uri) if "://" in uri else (pafs.LocalFileSystem(), uri)
            info = fs.get_file_info(path)
            if info.type != pafs.FileType.File:
                raise OSError("not a readable file" if info.type != pafs.FileType.NotFound else "no such file")
            if info.size > max_bytes:
                raise OSError(f"{info.size} bytes is over the profile's frame_limits.max_bytes ({max_bytes})")
            with fs.open_input_stream(path) as f:
                data.append(f.read(max_bytes + 1))
            errors.append(None)
        except Exception as e:  # the frame gets its error record; the job goes on
            data.append(b"")
            errors.append(f"frame {source}: {e}")
    batch = batch.copy()
    batch["bytes"] = data
    batch["error"] = errors
    return batch


class Analyzer:
    """A Ray actor holding one loaded plan: the model is loaded once per actor."""

    def __init__(self, profile: str, throttle_ms: float = 0.0, progress=None):
        self.plan = rgs.load(profile)
        self.provider = self.plan.provider  # loads the model now, not on the first batch
        self.throttle = throttle_ms / 1e3
        self.progress = progress

    def __call__(self, batch):
        if self.throttle:
            time.sleep(self.throttle)
        batch = self._analyse(batch)
        if self.progress is not None:
            self.progress.add.remote(len(batch))  # not waited on
        return batch

    def _analyse(self, batch):
        probs, rows, cols, errors = [], [], [], []
        t = {k: [] for k in ("read_ms", "decode_ms", "preprocess_ms", "inference_ms")}
        for data, source, err in zip(batch["bytes"], batch["source"], batch["error"]):
            a = None
            if not isinstance(err, str):
                try:
                    a = self.plan.analyze(bytes(data), name=source)
                except Exception as e:  # the frame gets its error record; the job goes on
                    err = str(e) if isinstance(e, rgs.FrameError) else f"frame {source}: {e}"
            if a is None:
                # Probabilities travel as little-endian float32 bytes (empty here): one
                # binary Arrow type whether or not a batch holds failed frames.
                probs.append(b"")
                rows.append(0)
                cols.append(0)
                errors.append(err)
                for k in t:
                    t[k].append(0.0)
                continue
            probs.append(a.probs.astype("<f4").ravel().tobytes())
            rows.append(a.rows)
            cols.append(a.cols)
            errors.append(None)
            for k, v in a.timings.items():
                t[k].append(v)
        batch = batch.drop(columns=["bytes"])
        batch["probs"] = probs
        batch["rows"] = rows
        batch["cols"] = cols
        batch["error"] = errors
        for k, v in t.items():
            batch[k] = v
        batch["provider"] = self.provider
        return batch


def decide_group(group, profile: str, out: str):
    """One survey's frames -> its decision log, records table and figures (one row back)."""
    import numpy as np
    import pandas as pd
    import pyarrow.parquet as pq

    survey = str(group["survey"].iloc[0])
    plan = rgs.load(profile)
    d = survey_dir(out, survey)
    os.makedirs(d, exist_ok=True)
    frames = []
    for r in group.to_dict("records"):
        f = {k: r.get(k) for k in META + ["rows", "cols", "read_ms", "decode_ms", "preprocess_ms", "inference_ms"]}
        if isinstance(r.get("error"), str):
            f["error"] = r["error"]
        else:
            f["error"] = None
            f["probs"] = np.frombuffer(r["probs"], dtype="<f4").astype(np.float32)
        if f.get("timestamp_ms") is not None and f["timestamp_ms"] == f["timestamp_ms"]:
            f["timestamp_ms"] = int(f["timestamp_ms"])
        else:
            f["timestamp_ms"] = None
        frames.append(f)
    provider = str(group["provider"].iloc[0]) if "provider" in group else None
    logp = os.path.join(d, "decisions.jsonl")
    figures = plan.decide_survey(frames, logp, provider)
    records = list(rgs.read_log(logp))
    pq.write_table(rgs.records_table(records, {"survey": survey}), os.path.join(d, "records.parquet"))
    figures.update(
        survey=survey,
        frames=len(frames),
        frame_errors=sum(1 for f in frames if f["error"]),
        log=logp,
    )
    # Written last: a survey is complete when its figures are.
    tmp = os.path.join(d, "figures.json.partial")
    with open(tmp, "w") as fh:
        json.dump(figures, fh, indent=2)
    os.replace(tmp, os.path.join(d, "figures.json"))
    return pd.DataFrame([{"survey": survey, "figures": json.dumps(figures)}])


class Progress:
    """A counter the analysis actors add to, read by the driver's progress line (as a Ray
    actor, made in ``run``)."""

    def __init__(self):
        self.frames = 0

    def add(self, n: int) -> None:
        self.frames += n

    def get(self) -> int:
        return self.frames


def report_progress(counter, total: int, started: float, every: float, stop) -> None:
    """Logs frames analysed and frames/s every ``every`` seconds until ``stop`` is set."""
    import ray

    while not stop.wait(every):
        try:
            n = ray.get(counter.get.remote(), timeout=every)
        except Exception:
            continue
        el = time.monotonic() - started
        log(f"analysed {n}/{total} frames, {n / el if el > 0 else 0:.1f} frames/s")


# --- the job ----------------------------------------------------------------------------


def run(args) -> dict[str, Any]:
    # Inside a Ray job (`ray job submit`, a KubeRay RayJob) RAY_ADDRESS names the cluster.
    args.address = args.address or os.environ.get("RAY_ADDRESS")
    if args.address:
        # A cluster started with `ray start` uses token authentication (Ray >= 2.52): join
        # it with this machine's token when there is one (read when ray is imported).
        if (
            os.environ.get("RAY_AUTH_TOKEN")
            or os.environ.get("RAY_AUTH_TOKEN_PATH")
            or os.path.exists(os.path.expanduser("~/.ray/auth_token"))
        ):
            os.environ.setdefault("RAY_AUTH_MODE", "token")
    import ray

    profile = os.path.abspath(args.profile)
    try:
        plan = rgs.load(profile)
    except rgs.ProfileError as e:
        print(e.report or str(e), file=sys.stderr)
        raise SystemExit(2)
    out = os.path.abspath(args.out)
    os.makedirs(os.path.join(out, SURVEYS_DIR), exist_ok=True)
    inp = args.input
    df = scan_folders(inp, plan) if os.path.isdir(inp) else read_manifest(inp, plan)
    surveys = sorted(df["survey"].unique())
    todo = [s for s in surveys if args.force or not complete(out, s)]
    skipped = [s for s in surveys if s not in todo]
    if skipped:
        log(f"{len(skipped)} survey(s) already complete, skipped: {', '.join(skipped)}")
    for s in todo:
        shutil.rmtree(survey_dir(out, s), ignore_errors=True)
    work = df[df["survey"].isin(todo)].reset_index(drop=True)
    started = time.monotonic()
    ray_start = 0.0
    if len(work):
        if args.address:
            ray.init(address=args.address, log_to_driver=False)
        else:
            ray.init(
                num_cpus=args.num_cpus,
                include_dashboard=False,
                log_to_driver=False,
                _node_ip_address="127.0.0.1",
            )
        ray_start = time.monotonic() - started
        log(f"Ray cluster ({ray_start:.1f} s to start or join): {ray.cluster_resources()}")
        ctx = ray.data.DataContext.get_current()
        ctx.enable_progress_bars = sys.stderr.isatty()
        cluster_gpus = int(ray.cluster_resources().get("GPU", 0))
        gpus = 1 if plan.wants_gpu and cluster_gpus > 0 else 0
        if plan.wants_gpu and not gpus:
            log("the profile asks for CUDA / TensorRT but the cluster has no GPU: actors run on their fallback providers")
        actors = args.actors or max(1, int(ray.cluster_resources().get("GPU" if gpus else "CPU", 1)) // 2)
        log(
            f"{len(work)} frames in {len(todo)} survey(s); {actors} analysis actor(s)"
            + (", 1 GPU each" if gpus else "")
        )
        counter = ray.remote(num_cpus=0)(Progress).remote()
        stop = threading.Event()
        reporter = threading.Thread(
            target=report_progress,
            args=(counter, len(work), time.monotonic(), args.progress_every, stop),
            daemon=True,
        )
        reporter.start()
        ds = ray.data.from_pandas(work[META])
        ds = ds.map_batches(
            read_bytes,
            batch_format="pandas",
            batch_size=args.batch_size,
            fn_kwargs={"max_bytes": plan.max_frame_bytes},
        )
        ds = ds.map_batches(
            Analyzer,
            batch_format="pandas",
            batch_size=args.batch_size,
            fn_constructor_kwargs={"profile": profile, "throttle_ms": args.throttle_ms, "progress": counter},
            # Ray Data restarts a lost actor and retries its batches (max_restarts and
            # max_task_retries are -1 for actor pools by default).
            compute=ray.data.ActorPoolStrategy(size=actors),
            num_gpus=gpus or None,
            num_cpus=args.cpus_per_actor,
        )
        done = ds.groupby("survey", num_partitions=min(len(todo), 64)).map_groups(
            decide_group,
            batch_format="pandas",
            fn_kwargs={"profile": profile, "out": out},
        )
        n_frames = 0
        for i, row in enumerate(done.iter_rows()):
            fig = json.loads(row["figures"])
            n_frames += fig["frames"]
            el = time.monotonic() - started
            log(
                f"survey {fig['survey']}: {fig['frame_sets']} frame sets, {fig['deploy_decisions']} deploy, "
                f"{fig['drops']} drops, {fig['fail_safe']} fail-safe ({i + 1}/{len(todo)} surveys, "
                f"{n_frames / el if el > 0 else 0:.1f} frames/s)"
            )
        stop.set()
        reporter.join()
        ray.shutdown()
    elapsed = time.monotonic() - started
    return summarise(out, surveys, plan, args, df, elapsed, ray_start, len(work))


def summarise(out, surveys, plan, args, df, elapsed, ray_start, analysed) -> dict[str, Any]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    per, tables = [], []
    for s in surveys:
        d = survey_dir(out, s)
        with open(os.path.join(d, "figures.json")) as fh:
            per.append(json.load(fh))
        tables.append(pq.read_table(os.path.join(d, "records.parquet")))
    pq.write_table(pa.concat_tables(tables), os.path.join(out, "records.parquet"))
    total = {
        k: sum(p[k] for p in per)
        for k in ("frames", "frame_sets", "deploy_decisions", "drops", "fail_safe", "frame_errors")
    }
    summary: dict[str, Any] = {
        "profile": os.path.abspath(args.profile),
        "hashes": plan.hashes,
        "surveys": per,
        "overall": total,
        "frames_analysed_this_run": analysed,
        "seconds": elapsed,
        "ray_start_seconds": ray_start,
        "frames_per_second": analysed / elapsed if elapsed > 0 and analysed else None,
    }
    labels = args.labels
    if labels is None and "label" in df.columns:
        labels = os.path.join(out, "labels.csv")
        df[["source", "label"]].rename(columns={"source": "image"}).to_csv(labels, index=False)
    if labels:
        summary["eval"] = rgs.eval_decisions(plan, [p["log"] for p in per], labels)
    with open(os.path.join(out, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    return summary


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rgs-batch",
        description="Re-analyse and re-decide survey archives on Ray Data, with the same code as `rgs run`.",
    )
    p.add_argument("profile", help="the operational profile (YAML)")
    p.add_argument("input", help="a manifest (CSV or Parquet) or a folder of survey folders")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--address",
        help="join this Ray cluster (default: RAY_ADDRESS when set, else start a local one on 127.0.0.1)",
    )
    p.add_argument("--actors", type=int, help="analysis actors (default: half the cluster's CPUs, or one per GPU)")
    p.add_argument("--cpus-per-actor", type=float, default=1.0, help="CPUs Ray reserves per analysis actor")
    p.add_argument("--num-cpus", type=int, help="CPUs of the local cluster (default: all)")
    p.add_argument("--batch-size", type=int, default=8, help="frames per batch")
    p.add_argument("--labels", help="CSV `image,label` (deploy / no_deploy) for the rgs eval decisions metrics")
    p.add_argument("--force", action="store_true", help="re-do surveys whose logs are complete")
    p.add_argument("--progress-every", type=float, default=10.0, help="seconds between progress lines (frames analysed, frames/s)")
    p.add_argument(
        "--throttle-ms",
        type=float,
        default=0.0,
        help="sleep this long before each analysis batch (as `rgs run --throttle-ms`: lets a test kill an actor mid-job)",
    )
    return p


def main(argv: Optional[list[str]] = None) -> int:
    args = parser().parse_args(argv)
    summary = run(args)
    o = summary["overall"]
    fps = summary["frames_per_second"]
    log(
        f"done: {len(summary['surveys'])} survey(s), {o['frames']} frames, {o['frame_sets']} frame sets, "
        f"{o['deploy_decisions']} deploy, {o['drops']} drops, {o['fail_safe']} fail-safe; "
        + (f"{fps:.2f} frames/s" if fps else "nothing to analyse")
        + f"; {os.path.join(os.path.abspath(args.out), 'summary.json')}"
    )
    if "eval" in summary:
        e = summary["eval"]
        log(f"eval: {e['frames']} labelled frames, deploy F1 {e['deploy']['f1'] * 100:.2f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
