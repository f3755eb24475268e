"""A survey that ``rgs sync`` put in object storage, read straight from its URI by
``rgs-batch`` (``rgs-batch PROFILE s3://BUCKET/PREFIX/SURVEY --out DIR``).

``rgs sync`` lays a survey out as ``PREFIX/<folder>/...`` (every file of the survey folder),
``PREFIX/<folder>/manifest.json`` (written last: every file's path, size and sha256; the
profile, model and plugins by hash) and ``PREFIX/blobs/sha256/<sha256>`` (those assets).
The frames a survey kept are its ``outputs.frames`` copies, ``DIR/CAMERA/CAMERA-SEQ.jpg``
with their capture time in EXIF. Here:

- the input is one synced survey (its prefix holds ``manifest.json``) or a prefix of synced
  surveys (each folder one level below that holds one);
- ``DIR`` is ``--frames-dir``, else the one folder of the manifest that holds
  ``CAMERA/CAMERA-SEQ.jpg`` copies of the profile's cameras (``frames`` under ``rgs run
  --out``);
- every frame listed under ``DIR/CAMERA/`` for a camera of the batch profile is one row; each
  carries the manifest's sha256, which the read stage checks against the bytes it read (a
  frame that differs gets its error record, as a frame that cannot be read does), and the
  read stage times it by its EXIF, as ``rgs run`` times a frame file.

Credentials and the endpoint come from the environment (``AWS_*``, ``AWS_ENDPOINT_URL``), as
for ``rgs sync``; URIs are anything pyarrow's filesystems open.
"""

from __future__ import annotations

import hashlib
import json
import re
from typing import Any, Optional

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1


class SyncedError(Exception):
    """A synced survey rgs-batch cannot take: one message naming the URI."""


def is_remote(inp: str) -> bool:
    """Whether the input is an object-store URI (a ``file://`` URI is a local path)."""
    return "://" in inp and not inp.startswith("file://")


def _read(fs, path: str, uri: str) -> bytes:
    try:
        with fs.open_input_stream(path) as f:
            return f.read()
    except OSError as e:
        raise SyncedError(f"{uri}: cannot be read: {e}")


def _manifest(fs, path: str, uri: str) -> dict[str, Any]:
    try:
        m = json.loads(_read(fs, path, uri))
    except ValueError as e:
        raise SyncedError(f"{uri}: not a sync manifest (JSON): {e}")
    if not isinstance(m, dict) or m.get("format") != MANIFEST_FORMAT or not isinstance(m.get("files"), list):
        got = m.get("format") if isinstance(m, dict) else type(m).__name__
        raise SyncedError(f"{uri}: not a sync manifest of format {MANIFEST_FORMAT} (format {got!r})")
    return m


def manifests(uri: str) -> list[tuple[str, dict[str, Any]]]:
    """``(survey URI, manifest)`` of the synced survey at ``uri``, or of every synced survey
    one folder below it."""
    import pyarrow.fs as pafs

    base = uri.rstrip("/")
    try:
        fs, path = pafs.FileSystem.from_uri(base)
    except (OSError, ValueError) as e:
        raise SyncedError(f"{uri}: cannot be opened: {e}")
    one = f"{path}/{MANIFEST}"
    if fs.get_file_info(one).type == pafs.FileType.File:
        return [(base, _manifest(fs, one, f"{base}/{MANIFEST}"))]
    try:
        below = fs.get_file_info(pafs.FileSelector(path, recursive=False, allow_not_found=True))
    except OSError as e:
        raise SyncedError(f"{uri}: cannot be listed: {e}")
    found = []
    for d in sorted(below, key=lambda i: i.path):
        if d.type != pafs.FileType.Directory:
            continue
        name = d.path.rstrip("/").rsplit("/", 1)[-1]
        m = f"{d.path.rstrip('/')}/{MANIFEST}"
        if fs.get_file_info(m).type == pafs.FileType.File:
            found.append((f"{base}/{name}", _manifest(fs, m, f"{base}/{name}/{MANIFEST}")))
    if not found:
        raise SyncedError(
            f"{uri}: no synced survey: neither {base}/{MANIFEST} nor a {MANIFEST} one folder below "
            "(`rgs sync` writes one per survey, last)"
        )
    return found


def _frames_dir(survey_uri: str, manifest: dict[str, Any], cameras: list[str]) -> str:
    """Where the survey's frame copies are: the one folder of the manifest holding
    ``CAMERA/CAMERA-SEQ.jpg`` files (the names ``outputs.frames`` gives them) for a camera of
    the profile (``frames`` under ``rgs run --out``; elsewhere when the profile placed
    them)."""
    found = set()
    for e in manifest["files"]:
        parts = str(e.get("path", "")).split("/")
        if len(parts) < 2:
            continue
        camera, name = parts[-2], parts[-1]
        if camera in cameras and re.fullmatch(re.escape(camera) + r"-\d{6,}\.jpg", name):
            found.add("/".join(parts[:-2]))
    if not found:
        raise SyncedError(
            f"{survey_uri}: the survey kept no frames to analyse: its manifest lists no frame copies "
            f"(CAMERA/CAMERA-SEQ.jpg, `outputs.frames`) of the profile's cameras ({', '.join(cameras)})"
        )
    if len(found) > 1:
        dirs = ", ".join(sorted(d or "." for d in found))
        raise SyncedError(f"{survey_uri}: frame copies in several folders ({dirs}): give --frames-dir DIR")
    return found.pop()


def _norm(d: str) -> str:
    parts = [p for p in d.replace("\\", "/").split("/") if p not in ("", ".")]
    return "/".join(parts)


def rows(uri: str, cameras: list[str], frames_dir: Optional[str] = None) -> list[dict[str, Any]]:
    """One row per frame copy of each synced survey at ``uri``: ``survey`` (the manifest's),
    ``camera``, ``uri`` and ``source`` (the object's URI), ``sha256`` and ``bytes`` (the
    manifest's); times and positions are left to the read stage (EXIF)."""
    out = []
    for survey_uri, m in manifests(uri):
        d = _norm(frames_dir) if frames_dir else _frames_dir(survey_uri, m, cameras)
        mine, others = [], set()
        for e in m["files"]:
            p = str(e.get("path", ""))
            head = d + "/" if d else ""
            if not p.startswith(head):
                continue
            parts = p[len(head) :].split("/")
            if len(parts) != 2 or not parts[1]:
                continue
            if parts[0] not in cameras:
                others.add(parts[0])
                continue
            mine.append((parts[0], p, e))
        if not mine:
            extra = f" (sub-folders of other cameras: {', '.join(sorted(others))})" if others else ""
            raise SyncedError(
                f"{survey_uri}: no frame copies of the profile's cameras ({', '.join(cameras)}) "
                f"under {d or '.'}/ in its manifest{extra}"
            )
        for camera, p, e in sorted(mine, key=lambda t: t[1]):
            obj = f"{survey_uri}/{p}"
            out.append(
                {
                    "survey": str(m.get("survey") or survey_uri.rsplit("/", 1)[-1]),
                    "camera": camera,
                    "uri": obj,
                    "source": obj,
                    "root": None,
                    "timestamp_ms": None,
                    "lat": None,
                    "lon": None,
                    "refused": False,
                    "error": None,
                    "sha256": str(e.get("sha256", "")),
                }
            )
    return out


def check(source: str, data: bytes, sha256: str) -> Optional[str]:
    """The error record's message for a frame whose bytes are not the manifest's, else None."""
    got = hashlib.sha256(data).hexdigest()
    if got == sha256:
        return None
    return (
        f"frame {source}: its bytes (sha256 {got}) are not the synced survey's (the manifest says "
        f"{sha256}): changed after the sync; `rgs sync --verify` names such objects"
    )
