"""Type stubs of the extension module rgs._rgs (the Rust runtime)."""

import os
from typing import Any, Iterable, Iterator, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

__version__: str

class RgsError(Exception): ...

class ProfileError(RgsError):
    diagnostics: list[Diagnostic]
    report: str

class FrameError(RgsError):
    # True when the frame reader refused the entry before reading it (a link, not a
    # regular file, over the size limit, empty); set by Plan.read_frame / check_object.
    refused: bool

class Diagnostic:
    severity: str
    code: str
    file: str
    line: Optional[int]
    column: Optional[int]
    path: str
    message: str

class Analysis:
    camera: Optional[str]
    source: str
    classes: list[str]
    @property
    def level(self) -> str: ...
    @property
    def rows(self) -> int: ...
    @property
    def cols(self) -> int: ...
    @property
    def probs(self) -> npt.NDArray[np.float32]: ...
    @property
    def argmax(self) -> npt.NDArray[np.int64]: ...
    @property
    def timings(self) -> dict[str, float]: ...

class Decision:
    policy: str
    deploy: bool
    score: float
    reason: str
    fail_safe: bool
    cause: Optional[str]
    coverage: Optional[float]
    per_side: list[tuple[str, bool, float]]
    latency_us: int
    shadow: list[Decision]
    def __bool__(self) -> bool: ...

Image = Union[bytes, bytearray, memoryview, str, os.PathLike[str], npt.NDArray[np.uint8]]

class Plan:
    @property
    def source(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def classes(self) -> list[str]: ...
    @property
    def level(self) -> str: ...
    @property
    def cameras(self) -> list[str]: ...
    @property
    def max_frame_bytes(self) -> int: ...
    @property
    def wants_gpu(self) -> bool: ...
    @property
    def hashes(self) -> dict[str, str]: ...
    @property
    def provider(self) -> str: ...
    @property
    def onnxruntime(self) -> str: ...
    def analyze(self, image: Image, camera: Optional[str] = None, name: Optional[str] = None) -> Analysis: ...
    def decide(
        self,
        analyses: Union[Analysis, Sequence[Analysis]],
        seq: int = 0,
        timestamp_ms: Optional[int] = None,
        missing: Optional[Sequence[str]] = None,
    ) -> Decision: ...
    def decide_survey(
        self,
        frames: Iterable[Mapping[str, Any]],
        log: Union[str, os.PathLike[str]],
        provider: Optional[str] = None,
    ) -> dict[str, Any]: ...
    def scan(
        self, folder: Union[str, os.PathLike[str]], root: Optional[Union[str, os.PathLike[str]]] = None
    ) -> list[dict[str, Any]]: ...
    def read_frame(
        self,
        path: Union[str, os.PathLike[str]],
        root: Optional[Union[str, os.PathLike[str]]] = None,
        camera: Optional[str] = None,
        source: Optional[str] = None,
    ) -> bytes: ...
    def check_object(self, source: str, kind: str, size: Optional[int]) -> None: ...

class LogRecords(Iterator[dict[str, Any]]):
    def __iter__(self) -> LogRecords: ...
    def __next__(self) -> dict[str, Any]: ...

def load(path: Union[str, os.PathLike[str]], onnxruntime: Optional[Union[str, os.PathLike[str]]] = None) -> Plan: ...
def read_log(path: Union[str, os.PathLike[str]]) -> LogRecords: ...
def replay(log: Union[str, os.PathLike[str]], plan: Plan, out: Optional[Union[str, os.PathLike[str]]] = None) -> dict[str, Any]: ...
def eval_decisions(plan: Plan, logs: Sequence[Union[str, os.PathLike[str]]], labels: Union[str, os.PathLike[str]]) -> dict[str, Any]: ...
def survey_folder(id: str) -> str: ...
