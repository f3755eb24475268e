"""rgs-batch: a survey archive re-analysed and re-decided on Ray Data.

    rgs-batch PROFILE INPUT --out DIR [--address ADDR] [--actors N] [--labels CSV]

INPUT is a manifest (CSV or Parquet; columns ``uri``, ``survey``, ``camera``, ``timestamp``
and optionally ``lat``, ``lon``, ``label``), a folder of survey folders (each listed as
``rgs run`` lists a camera's folder: one sub-folder per camera id, or the frames themselves
for a one-camera profile), or a survey ``rgs sync`` put in object storage, by its URI (its
frame copies, checked against its manifest: ``rgs.synced``). URIs are local paths or anything pyarrow's filesystems open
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

Frames are read by the runtime's frame reader (``Plan.read_frame``), by the rules of
``rgs run``: ``lstat`` first, the size limit before a byte is read, regular files only,
symbolic links refused unless the camera's ``symlinks: within-folder`` allows them and they
stay inside the manifest's folder (or the archive, for a survey folder that is a link).
Object-store entries are checked from their metadata by the same rules before a byte is read.

Each survey id is encoded into one folder name (``rgs.survey_folder``: injective, never
``.``, ``..`` or empty, bounded in length; the original id stays in ``figures.json``, the
``survey`` column of the tables and ``summary.json``). A survey is written into a temporary
folder of this run (``surveys/.partial-<name>-<uuid>``) and renamed into place when
complete; the job never deletes anything it did not create or rename aside in this run.

A frame that cannot be read or analysed gets its error record (a fail-safe decision) and
the job goes on; an actor lost mid-job is restarted by Ray and its batches retried; a
re-run skips the surveys whose logs are complete (``--force`` re-does them, replacing the
old folder only once the new one is complete). A bad manifest is one message naming the
file, row and column, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import stat
import sys
import threading
import time
import uuid
from typing import Any, Optional

import rgs
from rgs import synced

SURVEYS_DIR = "surveys"

# Columns the job carries from reading to deciding.
# `root`: the folder a local entry is judged in (a manifest's folder), or None for a listed file.
# `sha256`: a synced survey's frame, checked against its manifest when read (else None).
META = ["survey", "camera", "source", "uri", "root", "timestamp_ms", "lat", "lon", "refused", "error", "sha256"]


class InputError(Exception):
    """A manifest or archive the job cannot take: one message naming the file, row and
    column (``rgs-batch`` prints it and exits 2)."""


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
        raise InputError(
            f"{path}: row {i + 2}, column `{column}`: {v!r} is not a time "
            f"(ms since the Unix epoch, or ISO 8601): {e}"
        )


# A manifest is a table of paths: far larger than this is not one.
MAX_MANIFEST_BYTES = 1 << 30


def _manifest_text(path: str) -> str:
    """A CSV manifest's text: a regular file (not a FIFO or device), UTF-8, no NUL bytes;
    else an ``InputError`` naming the row and column of the first bad byte."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as e:
        raise InputError(f"{path}: cannot be read: {e.strerror}")
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{path}: not a regular file: a manifest is a CSV or Parquet file")
        if st.st_size > MAX_MANIFEST_BYTES:
            raise InputError(f"{path}: {st.st_size} bytes, more than a manifest's limit of {MAX_MANIFEST_BYTES}")
        data = fh.read(MAX_MANIFEST_BYTES + 1)
    if not data.strip():
        raise InputError(f"{path}: the manifest is empty (it needs a header row `uri,survey,...` and a row per frame)")

    def where(offset: int) -> str:
        line_start = data.rfind(b"\n", 0, offset) + 1
        row = data.count(b"\n", 0, offset) + 1
        col = data.count(b",", line_start, offset) + 1
        return f"row {row}, column {col}"

    nul = data.find(b"\0")
    try:
        text = data.decode("utf-8")
        bad = -1
    except UnicodeDecodeError as e:
        bad = e.start
    if nul >= 0 and (bad < 0 or nul < bad):
        raise InputError(f"{path}: {where(nul)}: a NUL byte (a CSV manifest is text; is it a binary file?)")
    if bad >= 0:
        raise InputError(f"{path}: {where(bad)}: not UTF-8 text (a CSV manifest is UTF-8; is it a binary file?)")
    return text.lstrip("\ufeff")


def _manifest_table(path: str):
    """The manifest as a DataFrame of strings (CSV) or as stored (Parquet)."""
    import io

    import pandas as pd

    if path.endswith(".parquet"):
        try:
            return pd.read_parquet(path)
        except Exception as e:  # pyarrow's many error types: one message for all
            raise InputError(f"{path}: not a readable Parquet manifest: {e}")
    text = _manifest_text(path)
    try:
        # Everything as text, empty cells as "": nothing becomes "nan" or a float.
        return pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)
    except pd.errors.EmptyDataError:
        raise InputError(f"{path}: the manifest is empty (it needs a header row `uri,survey,...` and a row per frame)")
    except pd.errors.ParserError as e:
        import re

        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", str(e))
        if m:
            raise InputError(
                f"{path}: row {m.group(2)}, column {int(m.group(1)) + 1}: {m.group(3)} fields "
                f"where the header has {m.group(1)}"
            )
        raise InputError(f"{path}: not a CSV manifest: {e}")


def _cell_missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and v != v) or (isinstance(v, str) and not v.strip())


def read_manifest(path: str, plan: rgs.Plan):
    """The manifest's rows as a DataFrame with the job's columns (an ``InputError`` naming
    the file, row and column for anything it cannot take)."""
    import pandas as pd

    df = _manifest_table(path)
    cols = {str(c).strip().lower(): c for c in df.columns}

    def col(*names: str) -> Optional[str]:
        for n in names:
            if n in cols:
                return cols[n]
        return None

    have = ", ".join(f"`{c}`" for c in df.columns) or "none"
    uri = col("uri", "frame", "path", "image")
    survey = col("survey", "survey_id")
    for name, c in (("uri", uri), ("survey", survey)):
        if c is None:
            raise InputError(f"{path}: row 1 (the header): no `{name}` column (a manifest needs `uri` and `survey`; its columns: {have})")
    if len(df) == 0:
        raise InputError(f"{path}: the manifest has a header but no rows (no frame to analyse)")
    camera = col("camera", "camera_id")
    if camera is None and len(plan.cameras) != 1:
        raise InputError(
            f"{path}: row 1 (the header): the profile has cameras {', '.join(plan.cameras)}: the manifest needs a `camera` column"
        )
    ts, lat, lon, label = col("timestamp_ms", "timestamp", "time"), col("lat", "latitude"), col("lon", "longitude"), col("label")
    base = os.path.dirname(os.path.abspath(path))

    def cells(c: str, what: str, need: bool = True) -> list:
        out = []
        for i, v in enumerate(df[c]):
            if _cell_missing(v):
                if need:
                    raise InputError(f"{path}: row {i + 2}, column `{c}`: an empty {what}")
                out.append(None)
            else:
                out.append(v if isinstance(v, str) else str(v))
        return out

    def floats(c: str) -> list:
        out = []
        for i, v in enumerate(df[c]):
            if _cell_missing(v):
                out.append(None)
                continue
            try:
                f = float(v)
            except (TypeError, ValueError):
                raise InputError(f"{path}: row {i + 2}, column `{c}`: {v!r} is not a number")
            out.append(f if f == f else None)
        return out

    def resolve(u: str) -> str:
        if "://" in u or os.path.isabs(u):
            return u
        return os.path.join(base, u)

    cams = cells(camera, "camera id") if camera else [plan.cameras[0]] * len(df)
    for i, c in enumerate(cams):
        if c not in plan.cameras:
            raise InputError(
                f"{path}: row {i + 2}, column `{camera}`: camera `{c}` is not one of the profile's ({', '.join(plan.cameras)})"
            )
    out = pd.DataFrame(
        {
            "survey": cells(survey, "survey id"),
            "camera": cams,
            "uri": [resolve(u) for u in cells(uri, "uri")],
            "timestamp_ms": [_row_time(path, ts, i, v) for i, v in enumerate(df[ts])] if ts else None,
            "lat": floats(lat) if lat else None,
            "lon": floats(lon) if lon else None,
            "refused": False,
            "error": None,
        }
    )
    out["source"] = out["uri"]
    # Local entries are judged as entries of the manifest's folder (as a list file's are).
    out["root"] = base
    if label:
        out["label"] = df[label].astype(str)
    return out


def _survey_id(name: str) -> str:
    """A folder's name as a survey id (a name that is not UTF-8 keeps its bytes escaped)."""
    return name.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")


def scan_folders(root: str, plan: rgs.Plan):
    """Every survey folder under ``root``, listed as ``rgs run`` lists it; a survey folder
    (or camera sub-folder) that is a link is refused as ``rgs run`` refuses a link."""
    import pandas as pd

    rows = []
    for name in sorted(os.listdir(root)):
        d = os.path.join(root, name)
        if not (os.path.isdir(d) or os.path.islink(d)):
            continue
        for f in plan.scan(d, root=root):
            rows.append(
                {
                    "survey": _survey_id(name),
                    "camera": f["camera"],
                    "source": f["source"],
                    "uri": f["path"] or f["source"],
                    "timestamp_ms": f["timestamp_ms"],
                    "lat": f["lat"],
                    "lon": f["lon"],
                    "refused": f["refused"],
                    "error": f["error"],
                    # listed (and so judged) already: read as `rgs run` reads a listed file
                    "root": None,
                }
            )
    if not rows:
        raise InputError(f"{root}: no survey folder with frames in it")
    return pd.DataFrame(rows)


def surveys_root(out: str) -> str:
    return os.path.join(out, SURVEYS_DIR)


def survey_dir(out: str, survey: str) -> str:
    """The survey's folder: one path component under ``--out/surveys/`` per id."""
    return os.path.join(surveys_root(out), rgs.survey_folder(survey))


def _is_real_dir(p: str) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(p).st_mode)
    except FileNotFoundError:
        return False


def complete(out: str, survey: str) -> bool:
    """Whether the survey's folder holds a complete result of this survey (written last:
    its ``figures.json``, naming the survey)."""
    d = survey_dir(out, survey)
    if not _is_real_dir(d) or not os.path.isfile(os.path.join(d, "decisions.jsonl")):
        return False
    try:
        with open(os.path.join(d, "figures.json")) as fh:
            return json.load(fh).get("survey") == survey
    except (OSError, ValueError, AttributeError):
        return False


def publish(tmp: str, final: str) -> None:
    """Moves a complete survey folder of this run into place. An earlier folder there
    (incomplete, or complete and re-done with ``--force``) is first renamed aside (so it is
    this run's to remove), then removed once the new one is in place; what is there and is
    not a folder (a link, a file) is left alone and the survey fails."""
    if os.path.lexists(final):
        if not _is_real_dir(final):
            raise OSError(f"{final} exists and is not a folder rgs-batch wrote: left alone")
        aside = os.path.join(os.path.dirname(final), f".old-{os.path.basename(final)}-{uuid.uuid4().hex}")
        os.rename(final, aside)
        os.rename(tmp, final)
        shutil.rmtree(aside)
    else:
        os.rename(tmp, final)


# --- the Ray stages ---------------------------------------------------------------------


def read_bytes(batch, profile: str):
    """Reads each frame's bytes by the runtime's frame reader (``Plan.read_frame``: the rules
    of ``rgs run``), an object-store entry checked from its metadata first by the same rules."""
    plan = _plan(profile)
    data, errors, refused = [], [], []
    times, lats, lons = list(batch["timestamp_ms"]), list(batch["lat"]), list(batch["lon"])
    for i, (uri, source, camera, root, err, ref, sha) in enumerate(
        zip(batch["uri"], batch["source"], batch["camera"], batch["root"], batch["error"], batch["refused"], batch["sha256"])
    ):
        if isinstance(err, str):
            data.append(b"")
            errors.append(err)
            refused.append(bool(ref))
            continue
        try:
            b = read_one(plan, uri, source, camera, root if isinstance(root, str) else None)
            if isinstance(sha, str):
                # a synced survey's frame: the manifest's bytes, timed by its EXIF
                bad = synced.check(source, b, sha)
                if bad:
                    # refused as a frame source refuses an entry: not analysed, matched
                    # into its set as `rgs run` matches a refused entry
                    data.append(b"")
                    errors.append(bad)
                    refused.append(True)
                    continue
                ex = rgs.frame_exif(b)
                times[i], lats[i], lons[i] = ex["timestamp_ms"], ex["lat"], ex["lon"]
            data.append(b)
            errors.append(None)
            refused.append(False)
        except rgs.FrameError as e:  # the frame gets its error record; the job goes on
            data.append(b"")
            errors.append(str(e))
            refused.append(bool(getattr(e, "refused", False)))
        except Exception as e:
            data.append(b"")
            errors.append(f"frame {source}: cannot be read: {e}")
            refused.append(False)
    batch = batch.copy()
    batch["bytes"] = data
    batch["error"] = errors
    batch["refused"] = refused
    if any(isinstance(sha, str) for sha in batch["sha256"]):
        batch["timestamp_ms"] = pd_object(times)
        batch["lat"] = pd_object(lats)
        batch["lon"] = pd_object(lons)
    return batch


def pd_object(values: list) -> list:
    """A column whose missing values stay None (not NaN) through pandas."""
    return [None if v is None or (isinstance(v, float) and v != v) else v for v in values]


def read_one(plan: rgs.Plan, uri: str, source: str, camera: str, root: Optional[str]) -> bytes:
    """One frame's bytes: a local path (or ``file://`` URI) through ``Plan.read_frame``;
    another URI through pyarrow, refused from its metadata before a byte is read."""
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    if "://" not in uri:
        return plan.read_frame(uri, root=root, camera=camera, source=source)
    import pyarrow.fs as pafs

    fs, path = pafs.FileSystem.from_uri(uri)
    info = fs.get_file_info(path)
    plan.check_object(source, info.type.name, info.size)
    with fs.open_input_stream(path) as f:
        data = f.read(plan.max_frame_bytes + 1)
    # What was read, not what the metadata said: an object that grew is refused too.
    plan.check_object(source, "File", len(data))
    return data


_PLANS: dict[str, rgs.Plan] = {}


def _plan(profile: str) -> rgs.Plan:
    """One loaded plan per worker process for the read and decide stages (neither loads the
    model)."""
    if profile not in _PLANS:
        _PLANS[profile] = rgs.load(profile)
    return _PLANS[profile]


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
    # The worker's one plan (policies are loaded afresh for each survey by decide_survey).
    plan = _plan(profile)
    final = survey_dir(out, survey)
    # This run's own folder (os.mkdir fails rather than take one that exists); renamed
    # into place when complete, so a folder at `final` is always a whole survey.
    tmp = os.path.join(surveys_root(out), f".partial-{os.path.basename(final)}-{uuid.uuid4().hex}")
    os.mkdir(tmp)
    frames = []
    for r in group.to_dict("records"):
        f = {k: r.get(k) for k in META + ["rows", "cols", "read_ms", "decode_ms", "preprocess_ms", "inference_ms"]}
        f.pop("root", None)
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
    logp = os.path.join(tmp, "decisions.jsonl")
    figures = plan.decide_survey(frames, logp, provider)
    records = list(rgs.read_log(logp))
    pq.write_table(rgs.records_table(records, {"survey": survey}), os.path.join(tmp, "records.parquet"))
    figures.update(
        survey=survey,
        folder=os.path.basename(final),
        frames=len(frames),
        frame_errors=sum(1 for f in frames if f["error"]),
        log=os.path.join(final, "decisions.jsonl"),
    )
    # Written last: a survey is complete when its figures are.
    with open(os.path.join(tmp, "figures.json"), "w") as fh:
        json.dump(figures, fh, indent=2)
    publish(tmp, final)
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
    profile = os.path.abspath(args.profile)
    try:
        plan = rgs.load(profile)
    except rgs.ProfileError as e:
        print(e.report or str(e), file=sys.stderr)
        raise SystemExit(2)
    out = os.path.abspath(args.out)
    inp = args.input
    # The input is read whole before anything is written or Ray is started: a bad manifest
    # is one message, and leaves --out as it was.
    if synced.is_remote(inp):
        import pandas as pd

        try:
            df = pd.DataFrame(synced.rows(inp, list(plan.cameras), args.frames_dir))
        except synced.SyncedError as e:
            raise InputError(str(e))
    elif os.path.isdir(inp):
        df = scan_folders(inp, plan)
    elif os.path.lexists(inp):
        df = read_manifest(inp, plan)
    else:
        raise InputError(f"{inp}: no such manifest or folder")
    if "sha256" not in df:
        df["sha256"] = None
    os.makedirs(surveys_root(out), exist_ok=True)
    surveys = sorted(df["survey"].unique())
    todo = [s for s in surveys if args.force or not complete(out, s)]
    skipped = [s for s in surveys if s not in todo]
    if skipped:
        log(f"{len(skipped)} survey(s) already complete, skipped: {', '.join(map(repr, skipped))}")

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
            fn_kwargs={"profile": profile},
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
    p.add_argument(
        "input",
        help="a manifest (CSV or Parquet), a folder of survey folders, or a survey synced by `rgs sync` "
        "(its URI, or a prefix of synced surveys)",
    )
    p.add_argument(
        "--frames-dir",
        help="a synced survey's frame copies folder, relative to the survey (default: the one folder "
        "of its manifest holding CAMERA/CAMERA-SEQ.jpg copies)",
    )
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
    try:
        summary = run(args)
    except InputError as e:
        print(f"rgs-batch: error: {e}", file=sys.stderr)
        return 2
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
