"""`rgs-train label vlm`: the paper's fully unsupervised labels (Unsupervised Patch-wise
Labeling with ChatGPT-4o) from any OpenAI-compatible chat-completions endpoint (OpenAI, or a
local vLLM / llama.cpp / Ollama server).

One request per patch of the 4 x 7 grid (`grid.py`): the paper's prompt (its Fig. "Input
prompt for the ChatGPT pseudo-labeling scheme", `PROMPT` below, word for word) and the patch
as a base64 JPEG `image_url` with `detail: low`, in one user message. The answer is the
paper's dictionary `{class: k, conf: c}` (JSON with quoted keys or not, possibly inside other
text or a code fence); class 0 = other (algae, sand, rubble, water, blur) -> `no_deploy`,
1 = mainly coral -> `coral`, 2 = rocky seafloor or substrate -> `deploy` (shared/DESIGN.md).

Robustness, all standard library (`urllib`):
* 429: waits the `Retry-After` header (seconds or an HTTP date) when given, else the backoff;
* 5xx, timeouts, refused connections: exponential backoff (`--backoff` doubling up to
  `--max-backoff`), at most `--max-retries` retries per request, then the run stops with the
  error (the answers so far are in the cache); other 4xx stop at once (bad key, bad model);
* a malformed answer (no dictionary, class not 0/1/2, conf not in [0, 1]) is counted and asked
  again, up to `--max-malformed` times; after that the cell is left unlabelled and reported;
* a cache of answers on disk (JSON lines, appended and flushed per answer), keyed by the
  photo's sha256, the cell, the grid, the model and the sha256 of the prompt: a killed run
  started again asks only what it had not got (a torn last line is ignored).
"""

from __future__ import annotations

import base64
import email.utils
import hashlib
import io
import json
import os
import re
import socket
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

from . import GRID_COLS, GRID_ROWS
from .grid import cell_boxes

PROMPT = """You are a specialized agent in classifying underwater images. Your goal is to carefully inspect the image, and then classify it in one of the following classes: 0, 1, 2.

- The class 1 corresponds to: mainly coral.
- The class 2 corresponds to: rocky seafloor or substrate. It looks solid and has minimal coral.
- The class 0 corresponds to: images that do not fit into class 1 or class 2, typically algae, sand, rubble, water or blurry images.

Pay attention to the image and only classify it as class 0 if you're absolutely certain the image cannot be described as class 1 or 2.

Always provide the output as a dictionary in the format {class: 0, conf: 0.5} where 'class' is an integer number corresponding to the best class (0, 1, 2) and 'conf' is a decimal number between 0 and 1 representing your confidence. If you think two classes could accurately describe the image, the confidence should be closer to 0."""

VLM_CLASSES = {0: "no_deploy", 1: "coral", 2: "deploy"}
DEFAULT_BASE_URL = "https://api.openai.com/v1"
DEFAULT_MODEL = "gpt-4o"

_CLASS_RE = re.compile(r"""["']?class["']?\s*:\s*["']?(-?\d+(?:\.\d+)?)["']?""", re.IGNORECASE)
_CONF_RE = re.compile(r"""["']?conf(?:idence)?["']?\s*:\s*["']?(-?\d*\.?\d+(?:[eE]-?\d+)?)["']?""", re.IGNORECASE)


class VlmError(RuntimeError):
    """The endpoint cannot be used (bad key, bad model, retries exhausted), said why."""


def parse_answer(text: str) -> tuple[int, float] | None:
    """(class, conf) of a `{class: k, conf: c}` answer, or None when malformed."""
    if not isinstance(text, str):
        return None
    m = re.search(r"\{[^{}]*\}", text)
    if not m:
        return None
    body = m.group(0)
    cm, fm = _CLASS_RE.search(body), _CONF_RE.search(body)
    if not cm or not fm:
        return None
    try:
        k, c = float(cm.group(1)), float(fm.group(1))
    except ValueError:
        return None
    if k != int(k) or int(k) not in VLM_CLASSES or not 0.0 <= c <= 1.0:
        return None
    return int(k), c


def prompt_sha(prompt: str) -> str:
    return hashlib.sha256(prompt.encode("utf-8")).hexdigest()


def file_sha(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def cache_key(image_sha: str, row: int, col: int, model: str, psha: str,
              rows: int = GRID_ROWS, cols: int = GRID_COLS) -> str:
    return hashlib.sha256(f"{image_sha}|{rows}x{cols}|{row},{col}|{model}|{psha}".encode()).hexdigest()


class AnswerCache:
    """Answers on disk, one JSON object per line; loaded whole, appended per answer."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.entries: dict[str, dict] = {}
        self.torn = 0
        if self.path.exists():
            raw = self.path.read_bytes()
            if raw and not raw.endswith(b"\n"):
                # a line cut by a killed run: cut it off, so the next answer starts its own line
                raw = raw[: raw.rfind(b"\n") + 1]
                with open(self.path, "r+b") as f:
                    f.truncate(len(raw))
                self.torn += 1
            for line in raw.decode("utf-8", "replace").splitlines():
                try:
                    e = json.loads(line)
                    self.entries[e["key"]] = e
                except (ValueError, KeyError, TypeError):
                    self.torn += 1  # a damaged line: that cell is asked again
        self.path.parent.mkdir(parents=True, exist_ok=True)

    def get(self, key: str) -> dict | None:
        return self.entries.get(key)

    def put(self, entry: dict) -> None:
        self.entries[entry["key"]] = entry
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(entry, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _retry_after(value: str | None) -> float | None:
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(0.0, when.timestamp() - time.time())


@dataclass
class ClientStats:
    requests: int = 0
    rate_limited: int = 0
    server_errors: int = 0
    timeouts: int = 0
    malformed: int = 0
    waits: list = field(default_factory=list)


class ChatClient:
    """POST {base_url}/chat/completions with retries; returns the first choice's content."""

    def __init__(self, base_url: str, model: str, api_key: str | None = None, timeout: float = 60.0,
                 max_retries: int = 6, backoff: float = 1.0, max_backoff: float = 60.0,
                 temperature: float | None = None, max_tokens: int = 64, sleep=time.sleep):
        self.url = base_url.rstrip("/") + "/chat/completions"
        self.model, self.api_key, self.timeout = model, api_key, timeout
        self.max_retries, self.backoff, self.max_backoff = max_retries, backoff, max_backoff
        self.temperature, self.max_tokens = temperature, max_tokens
        self.sleep = sleep
        self.stats = ClientStats()

    def body(self, prompt: str, jpeg: bytes) -> dict:
        url = "data:image/jpeg;base64," + base64.b64encode(jpeg).decode("ascii")
        b = {"model": self.model, "max_tokens": self.max_tokens, "messages": [{"role": "user", "content": [
            {"type": "text", "text": prompt},
            {"type": "image_url", "image_url": {"url": url, "detail": "low"}}]}]}
        if self.temperature is not None:
            b["temperature"] = self.temperature
        return b

    def _wait(self, seconds: float) -> None:
        self.stats.waits.append(seconds)
        self.sleep(seconds)

    def complete(self, prompt: str, jpeg: bytes) -> str:
        data = json.dumps(self.body(prompt, jpeg)).encode("utf-8")
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        delay = self.backoff
        last = ""
        for attempt in range(self.max_retries + 1):
            self.stats.requests += 1
            wait = None
            try:
                req = urllib.request.Request(self.url, data=data, headers=headers, method="POST")
                with urllib.request.urlopen(req, timeout=self.timeout) as resp:
                    reply = json.loads(resp.read().decode("utf-8"))
                try:
                    content = reply["choices"][0]["message"]["content"]
                except (KeyError, IndexError, TypeError):
                    return ""  # an answer without content is a malformed answer
                if isinstance(content, list):  # content parts
                    content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
                return content if isinstance(content, str) else ""
            except urllib.error.HTTPError as e:
                detail = e.read()[:300].decode("utf-8", "replace")
                last = f"HTTP {e.code} from {self.url}: {detail}"
                if e.code == 429:
                    self.stats.rate_limited += 1
                    wait = _retry_after(e.headers.get("Retry-After"))
                elif 500 <= e.code < 600:
                    self.stats.server_errors += 1
                else:
                    raise VlmError(last) from e
            except (urllib.error.URLError, socket.timeout, TimeoutError, ConnectionError) as e:
                self.stats.timeouts += 1
                last = f"{self.url}: {getattr(e, 'reason', e)}"
            except ValueError as e:  # a reply that is not JSON: the server is in trouble
                self.stats.server_errors += 1
                last = f"{self.url}: reply is not JSON: {e}"
            if attempt == self.max_retries:
                break
            self._wait(wait if wait is not None else delay)
            delay = min(delay * 2, self.max_backoff)
        raise VlmError(f"gave up after {self.max_retries + 1} tries: {last}")


def patch_jpeg(photo, box, quality: int = 90) -> bytes:
    buf = io.BytesIO()
    photo.crop(box).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def label_images(client: ChatClient, images: list[Path], cache: AnswerCache, prompt: str = PROMPT,
                 max_malformed: int = 3, min_conf: float = 0.0, log=print) -> dict:
    """Asks (or finds in the cache) every cell of every photo; returns labels and a report."""
    from PIL import Image

    psha = prompt_sha(prompt)
    labels, unlabelled, low_conf, cached = [], [], [], 0
    for path in images:
        sha = file_sha(path)
        with Image.open(path) as im:
            im.load()
            photo = im.convert("RGB")
        for r, c, box in cell_boxes(photo.height, photo.width):
            key = cache_key(sha, r, c, client.model, psha)
            hit = cache.get(key)
            if hit is not None:
                cached += 1
            else:
                jpeg = patch_jpeg(photo, box)
                answers = []
                parsed = None
                for _ in range(max_malformed + 1):
                    text = client.complete(prompt, jpeg)
                    parsed = parse_answer(text)
                    if parsed is not None:
                        break
                    client.stats.malformed += 1
                    answers.append(text[:200])
                if parsed is None:
                    unlabelled.append({"image": path.name, "row": r, "col": c, "answers": answers})
                    log(f"{path.name} ({r},{c}): {len(answers)} malformed answers, left unlabelled")
                    continue
                hit = {"key": key, "image": path.name, "image_sha256": sha, "row": r, "col": c,
                       "model": client.model, "prompt_sha256": psha, "class": parsed[0], "conf": parsed[1],
                       "answer": text[:500]}
                cache.put(hit)
            if hit["conf"] < min_conf:
                low_conf.append({"image": path.name, "row": r, "col": c, "conf": hit["conf"]})
                continue
            labels.append((path.name, r, c, VLM_CLASSES[hit["class"]]))
        log(f"{path.name}: {sum(1 for x in labels if x[0] == path.name)} cells labelled")
    s = client.stats
    return {"labels": labels, "unlabelled": unlabelled, "below_min_conf": low_conf, "cached": cached,
            "requests": s.requests, "rate_limited": s.rate_limited, "server_errors": s.server_errors,
            "timeouts": s.timeouts, "malformed": s.malformed, "waits_s": s.waits}


def list_images(folder: Path, names_csv: Path | None = None) -> list[Path]:
    if names_csv:
        import csv

        with open(names_csv, newline="") as f:
            rd = csv.DictReader(f)
            if rd.fieldnames is None or "image" not in rd.fieldnames:
                raise VlmError(f"{names_csv}: needs an `image` column")
            names = sorted({rec["image"].strip() for rec in rd})
        paths = [folder / n for n in names]
    else:
        paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise VlmError(f"images not found: {missing[:5]}")
    if not paths:
        raise VlmError(f"no images in {folder}")
    return paths


def run_label_vlm(a, log=print) -> dict:
    from .patch_labels import write_patch_labels

    base = a.base_url or os.environ.get("OPENAI_BASE_URL") or DEFAULT_BASE_URL
    model = a.model or os.environ.get("OPENAI_MODEL") or DEFAULT_MODEL
    key = a.api_key or (os.environ.get(a.api_key_env) if a.api_key_env else None)
    prompt = Path(a.prompt_file).read_text("utf-8") if a.prompt_file else PROMPT
    images_dir = Path(a.images) if a.images else Path(a.data) / "moorea-mcr-lter" / "images"
    out = Path(a.out)
    cache = AnswerCache(Path(a.cache) if a.cache else out.with_name(out.stem + ".cache.jsonl"))
    client = ChatClient(base, model, key, timeout=a.timeout, max_retries=a.max_retries, backoff=a.backoff,
                        max_backoff=a.max_backoff, temperature=a.temperature)
    images = list_images(images_dir, Path(a.image_list) if a.image_list else None)
    log(f"{len(images)} photos x {GRID_ROWS * GRID_COLS} cells -> {client.url} (model {model}); "
        f"cache {cache.path} ({len(cache.entries)} answers)")
    rep = label_images(client, images, cache, prompt, a.max_malformed, a.min_conf, log)
    n = write_patch_labels(out, rep.pop("labels"))
    rep.update({"scheme": "vlm-unsupervised", "endpoint": client.url, "model": model,
                "prompt_sha256": prompt_sha(prompt), "labelled": n, "photos": len(images),
                "cache": str(cache.path)})
    out.with_name(out.stem + ".summary.json").write_text(json.dumps(rep, indent=1) + "\n")
    log(f"wrote {n} patch labels to {out}; {len(rep['unlabelled'])} cells unlabelled after "
        f"{a.max_malformed + 1} malformed answers; {rep['requests']} requests, {rep['cached']} from the cache")
    return rep
