"""Type stubs of the extension module rgs._rgs (the Rust runtime).

Every call runs the library code of the ``rgs`` binary: a profile is loaded, checked and
planned as ``rgs validate`` and ``rgs run`` do it, frames are read and decoded by the
runtime's frame reader and decoder, decisions come from the profile's WebAssembly policies.
"""

import os
from typing import Any, Callable, Iterable, Iterator, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str
"""The version of the runtime this module was built from."""

class RgsError(Exception):
    """An error of the RGS runtime; the message holds the Rust error chain (``a: b: c``)."""

class ProfileError(RgsError):
    """A profile that does not load, or that the validator refuses (also a ``with_decision``
    / ``replay`` override a profile could not hold)."""

    diagnostics: list[Diagnostic]
    """Every finding of the validator, as ``rgs validate`` reports them."""
    report: str
    """The validator's human report (what ``rgs validate`` prints)."""

class FrameError(RgsError):
    """A frame that could not be read, decoded or analysed. The message is what ``rgs run``
    writes in the frame's error record: ``frame SOURCE: why``."""

    refused: bool
    """True when the frame reader refused the entry before reading it (a link, not a
    regular file, over the size limit, empty); set by ``Plan.read_frame``, ``check_object``
    and ``analyze_many``."""
    source: str
    """The frame's name (its path, ``<bytes N>`` / ``<array N>``); set by ``analyze_many``."""
    index: int
    """Its position in the batch; set by ``analyze_many``."""

class Diagnostic:
    """One finding of the validator."""

    severity: str
    """``error`` or ``warning``."""
    code: str
    """Stable identifier of the kind of problem (``unknown-key``, ``sha256-mismatch``,
    ``plugin-profile``, ...)."""
    file: str
    """The profile as named (its path, or ``<stdin>``)."""
    line: Optional[int]
    """1-based line, when known."""
    column: Optional[int]
    """1-based column, when known."""
    path: str
    """Key path in the profile (``decision.alpha``); empty for the whole document."""
    message: str
    """What is wrong."""

class Analysis:
    """One frame as the model saw it: class probabilities per grid patch."""

    camera: Optional[str]
    """The camera it came from, when given."""
    source: str
    """The frame's path or name."""
    classes: list[str]
    """Class names in the model's output order."""
    @property
    def level(self) -> str:
        """``image`` or ``patch``."""
    @property
    def rows(self) -> int:
        """Grid rows (1 at image level)."""
    @property
    def cols(self) -> int:
        """Grid columns (1 at image level)."""
    @property
    def width(self) -> int:
        """Full-resolution width of the frame in pixels, after EXIF orientation."""
    @property
    def height(self) -> int:
        """Full-resolution height of the frame in pixels, after EXIF orientation."""
    @property
    def decode_scale(self) -> int:
        """The JPEG DCT scale denominator the frame was decoded at: 1 (full resolution), or
        2, 4, 8 when every grid cell stays at least the model input at that reduction (large
        frames; the cells are then cut from the reduced image). Always 1 for an array."""
    @property
    def orientation(self) -> int:
        """The EXIF orientation applied before tiling (1: none). Always 1 for an array: an
        array is taken as it lies (Pillow's ``Image.open`` does not rotate either; use
        ``ImageOps.exif_transpose`` or ``Plan.decode``)."""
    @property
    def probs(self) -> npt.NDArray[np.float32]:
        """Class probabilities, float32 of shape (rows, cols, classes)."""
    @property
    def argmax(self) -> npt.NDArray[np.int64]:
        """The most probable class of each patch, (rows, cols) int64 class indices."""
    @property
    def timings(self) -> dict[str, float]:
        """Milliseconds spent reading, decoding, preprocessing and in the model
        (``read_ms``, ``decode_ms``, ``preprocess_ms``, ``inference_ms``)."""

class Decision:
    """A policy's decision on a frame set, with the shadow policies' decisions. True when
    it drops (``bool(d)``)."""

    policy: str
    """``primary``, or a shadow's name."""
    deploy: bool
    """Drop now."""
    score: float
    """The policy's score."""
    reason: str
    """Why, in the policy's words."""
    fail_safe: bool
    """The runtime's fail-safe decision (the policy failed, or there was nothing to decide
    on)."""
    cause: Optional[str]
    """Why it was fail-safe."""
    coverage: Optional[float]
    """Coral coverage the policy reported."""
    per_side: list[tuple[str, bool, float]]
    """Per side: ``(side, deploy, score)``."""
    latency_us: int
    """Microseconds the policy took."""
    shadow: list[Decision]
    """The shadow policies' decisions (they never actuate)."""
    def __bool__(self) -> bool: ...

Image = Union[bytes, bytearray, memoryview, str, os.PathLike[str], npt.NDArray[np.uint8]]

class Plan:
    """A checked profile ready to run (``rgs.load``): analyse frames, decide frame sets,
    re-decide archived surveys. The model loads on first use and is kept for the plan's
    life (and shared by the plans ``with_decision`` derives from it)."""

    @property
    def source(self) -> str:
        """The profile as named (its path as given)."""
    @property
    def name(self) -> str:
        """The profile's ``name``."""
    @property
    def classes(self) -> list[str]:
        """Class names in the model's output order."""
    @property
    def level(self) -> str:
        """``image`` or ``patch``."""
    @property
    def cameras(self) -> list[str]:
        """The profile's camera ids, in profile order."""
    @property
    def max_frame_bytes(self) -> int:
        """Frames larger than this many bytes are refused before they are read."""
    @property
    def wants_gpu(self) -> bool:
        """Whether the profile's execution providers ask for a GPU (CUDA or TensorRT)."""
    @property
    def hashes(self) -> dict[str, str]:
        """SHA-256 of the profile text, the model and the actuating plugin that run."""
    @property
    def provider(self) -> str:
        """The execution provider running the model (loads the model)."""
    @property
    def onnxruntime(self) -> str:
        """The ONNX Runtime library this process loaded (loads the model)."""
    @property
    def alpha(self) -> Optional[float]:
        """The actuating policy's α as it runs (override applied); None when unset."""
    @property
    def settings(self) -> dict[str, Any]:
        """The actuating policy's settings as they run (override applied)."""
    @property
    def overrides(self) -> Optional[dict[str, Any]]:
        """What ``with_decision`` changed of the loaded profile (``{"alpha": ...,
        "settings": ...}``, as given), or None for a plan as loaded."""
    def analyze(self, image: Image, camera: Optional[str] = None, name: Optional[str] = None) -> Analysis:
        """Analyses one frame: encoded bytes (JPEG, PNG, TIFF), a path, or an H x W x 3 uint8
        RGB numpy array (any memory order). ``camera`` names the camera it came from;
        ``name`` is how errors name bytes or an array. Raises ``rgs.FrameError`` when the
        frame cannot be analysed.

        A path or bytes are decoded by the runtime (zune-jpeg for JPEG, EXIF orientation
        applied, large JPEGs at a reduced DCT scale); an array is taken as it lies. An array
        decoded by another library (Pillow's libjpeg-turbo) differs from the runtime's
        decode by a few levels on some pixels, and so its probabilities differ from the
        file's slightly (at most 0.0054 on the Moorea photos; the tests pin 0.01). An
        array of ``decode(path)`` gives the file's probabilities bit for bit when the file
        decodes at full resolution (``decode_scale == 1``)."""
    def analyze_many(
        self,
        images: Iterable[Image],
        camera: Optional[str] = None,
        progress: Union[bool, Callable[[int, int, int], Any], None] = None,
        workers: Optional[int] = None,
    ) -> list[Union[Analysis, FrameError]]:
        """Analyses many frames through the runtime's decode pipeline (decode workers
        reading, decoding and tiling frames ahead of the model, as ``rgs run`` analyses a
        folder), each exactly as ``analyze`` would, with the GIL released.

        Returns a list in input order: an ``rgs.Analysis`` per frame analysed, and an
        ``rgs.FrameError`` (returned, not raised; with ``source``, ``index`` and
        ``refused``) per frame that could not be read or analysed, so one bad frame never
        stops the batch: ``[r for r in out if isinstance(r, rgs.FrameError)]`` are the
        failures. An item that is no image at all (an int, a 4-channel array) raises
        ``TypeError`` / ``ValueError`` before anything runs.

        ``progress``: True writes a counter line (done, failed, frames/s, ETA) to
        ``sys.stderr`` (a notebook shows it) at most every 0.2 s; a callable is called as
        ``progress(done, total, failed)``; an exception it raises (or Ctrl-C) stops the
        batch and is raised. ``workers``: decode workers (default: one per core the model
        leaves free). Bytes and arrays are copied up front; paths are read as they go."""
    def decode(self, image: Image, reduced: bool = False) -> npt.NDArray[np.uint8]:
        """The pixels of ``image`` as the runtime decodes them for the model: an H x W x 3
        uint8 RGB array, EXIF orientation applied, at full resolution (with ``reduced``: at
        the DCT scale ``analyze`` decodes it at, ``Analysis.decode_scale``). A path is read
        by the frame reader (links refused, size limit); an array is returned as given.
        Raises ``rgs.FrameError`` as ``analyze`` does."""
    def with_decision(self, alpha: Any = None, settings: Optional[Mapping[str, Any]] = None) -> Plan:
        """This plan with its actuating policy's ``alpha`` and/or ``settings`` replaced (the
        settings key by key, a key set to None removed), without writing a profile: the
        profile with those values goes through the same load, check and plugin admission as
        a profile file, so a value it could not hold raises ``rgs.ProfileError`` with the
        diagnostics a file holding it gets (code, key path, message; the line and column of
        the key in this plan's profile). Overrides stack (``p.with_decision(alpha=.3)
        .with_decision(settings=...)``); the model is shared."""
    def decide(
        self,
        analyses: Union[Analysis, Sequence[Analysis]],
        seq: int = 0,
        timestamp_ms: Optional[int] = None,
        missing: Optional[Sequence[str]] = None,
    ) -> Decision:
        """Decides one frame set: an ``Analysis``, or a list of them (one per camera; one
        without a camera takes the profile's camera at its position). ``missing`` names
        cameras without a frame in the set. The decide path of ``rgs run``: the fail-safe
        rule, then the actuating policy and the shadows, each in a fresh sandbox."""
    def decide_survey(
        self,
        frames: Iterable[Mapping[str, Any]],
        log: Union[str, os.PathLike[str]],
        provider: Optional[str] = None,
    ) -> dict[str, Any]:
        """Re-decides an archived survey from its frames' analyses and writes its decision
        log at ``log`` (``rgs-batch`` calls it once per survey). Each frame: ``camera``,
        ``source``, ``timestamp_ms``, ``lat``, ``lon``, optionally ``refused``, and either
        ``probs`` (flat, row-major), ``rows``, ``cols`` (and optionally the stage times) or
        ``error``. Matched into frame sets, decided, actuated on dispensers whose triggers go
        nowhere and recorded as ``rgs run`` does. Returns ``frame_sets``,
        ``deploy_decisions``, ``drops``, ``fail_safe``, ``alarm``, ``stopped_early``."""
    def scan(
        self, folder: Union[str, os.PathLike[str]], root: Optional[Union[str, os.PathLike[str]]] = None
    ) -> list[dict[str, Any]]:
        """The frames of a survey folder, listed as ``rgs run`` lists a camera's folder (one
        sub-folder per camera id, or the frames themselves for one camera). Each row:
        ``camera``, ``source``, ``path``, ``timestamp_ms``, ``lat``, ``lon``, ``refused``,
        ``error``. With ``root`` (the archive), links among the folders are judged as
        entries of it."""
    def read_frame(
        self,
        path: Union[str, os.PathLike[str]],
        root: Optional[Union[str, os.PathLike[str]]] = None,
        camera: Optional[str] = None,
        source: Optional[str] = None,
    ) -> bytes:
        """A frame file's bytes, read by the runtime's frame reader as ``rgs run`` reads
        them (``lstat`` first, links as the ``camera``'s ``symlinks`` allows inside
        ``root``, the size limit before a byte is read). Raises ``rgs.FrameError`` (with
        ``refused``) in ``rgs run``'s words."""
    def check_object(self, source: str, kind: str, size: Optional[int]) -> None:
        """Checks an object-store entry from its metadata (pyarrow's ``FileType`` name
        ``kind`` and ``size``) by the rules of a file entry; raises ``rgs.FrameError``
        (``refused`` true) as ``read_frame`` does."""

class LogRecords(Iterator[dict[str, Any]]):
    """An iterator over a decision log's records, each a dict exactly as written (a torn
    last line is left out, as ``rgs run --resume`` leaves it out)."""

    def __iter__(self) -> LogRecords: ...
    def __next__(self) -> dict[str, Any]: ...

def load(path: Union[str, os.PathLike[str]], onnxruntime: Optional[Union[str, os.PathLike[str]]] = None) -> Plan:
    """Loads, checks and plans a profile (as ``rgs validate`` and ``rgs run``) and admits its
    policies; raises ``rgs.ProfileError`` with the validator's diagnostics. ``onnxruntime``
    is the ONNX Runtime library to load (``ORT_DYLIB_PATH`` wins)."""

def read_log(path: Union[str, os.PathLike[str]]) -> LogRecords:
    """The records of a decision log; raises ``rgs.RgsError`` naming the path for what is
    not a regular file and for a line longer than 16 MiB."""

def replay(
    log: Union[str, os.PathLike[str]],
    plan: Plan,
    out: Optional[Union[str, os.PathLike[str]]] = None,
    alpha: Any = None,
    settings: Optional[Mapping[str, Any]] = None,
) -> dict[str, Any]:
    """Re-decides every record of ``log`` with the plan's policies (as ``rgs replay``); with
    ``out``, writes the re-decided log there. ``alpha`` / ``settings`` override the
    actuating policy's, checked as ``Plan.with_decision`` checks them. Returns the report
    with ``identical``, the ``override`` given, and the ``alpha`` and ``settings`` that
    ran."""

def eval_decisions(plan: Plan, logs: Sequence[Union[str, os.PathLike[str]]], labels: Union[str, os.PathLike[str]]) -> dict[str, Any]:
    """The deployment decisions of ``rgs eval decisions --log`` over decision logs against a
    labels CSV (``image,label``): ``frames``, ``metrics``, ``deploy``, ``sweep`` (the α
    sweep), in the shape of ``rgs eval decisions --format json``."""

def frame_exif(data: bytes) -> dict[str, Any]:
    """What the runtime's EXIF reader finds in a frame's bytes (the first 256 KiB): the
    capture time and position ``rgs run`` lists a frame file by, as ``{"timestamp_ms",
    "lat", "lon"}``, each None when absent."""
    ...

def survey_folder(id: str) -> str:
    """The folder name of a survey id under ``--out/surveys/``: one path component,
    injective, never ``.``, ``..`` or empty; raises ``ValueError`` for an empty id."""
