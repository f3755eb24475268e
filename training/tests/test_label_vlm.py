"""`rgs-train label vlm` (rgs_train/label_vlm.py) against a local chat-completions server on
127.0.0.1 (http.server in a thread): the request format, malformed answers, 429 with
Retry-After, 5xx and timeouts, the resumable cache (requests counted), and on real Moorea
photos a torch-free model that the real `rgs validate` accepts with the vlm-unsupervised profile."""

import base64
import csv
import hashlib
import io
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest
from conftest import skip
from onnx_standins import rgs_binary, tiny_backbone, validate_with_profile
from PIL import Image

from rgs_train.cli import main
from rgs_train.label_vlm import (PROMPT, AnswerCache, ChatClient, VlmError, _retry_after, label_images,
                                 parse_answer)

# synthetic cells: the server's answer follows the colour
COLOURS = {"red": (220, 30, 30), "grey": (128, 128, 128), "blue": (30, 30, 220), "green": (30, 220, 30),
           "yellow": (230, 230, 20)}
ORDER = list(COLOURS)
MAX_MALFORMED = 2


def colour_of(r, c):
    return ORDER[(r * 7 + c) % len(ORDER)]


def classify(rgb):
    """red -> coral (1), grey -> deploy (2), blue -> other (0), green -> malformed, then 0 when
    asked again, yellow -> always malformed."""
    r, g, b = rgb
    if r > 180 and g > 180:
        return "yellow"
    if g > 180:
        return "green"
    if r > 180:
        return "red"
    if b > 180:
        return "blue"
    return "grey"


class Server:
    def __init__(self, mode="colour"):
        self.requests = 0
        self.script = []  # actions for the next requests: "429:<retry-after>", "429", "500", "sleep:<s>"
        self.green = 0  # green answers so far: the odd ones are malformed
        self.bodies = []
        self.mode = mode
        self.lock = threading.Lock()
        outer = self

        class H(BaseHTTPRequestHandler):
            def log_message(self, *a):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                with outer.lock:
                    outer.requests += 1
                    outer.bodies.append({"path": self.path, "auth": self.headers.get("Authorization"), "body": body})
                    action = outer.script.pop(0) if outer.script else None
                if action and action.startswith("sleep:"):
                    time.sleep(float(action[6:]))
                    action = None
                if action and action.startswith("429"):
                    self.send_response(429)
                    if ":" in action:
                        self.send_header("Retry-After", action.split(":", 1)[1])
                    self.send_header("Content-Length", "2")
                    self.end_headers()
                    self.wfile.write(b"{}")
                    return
                if action == "500":
                    self.send_response(500)
                    self.send_header("Content-Length", "5")
                    self.end_headers()
                    self.wfile.write(b"oops!")
                    return
                if action == "401":
                    self.send_response(401)
                    self.send_header("Content-Length", "0")
                    self.end_headers()
                    return
                self.reply(outer.answer(body))

            def reply(self, content):
                data = json.dumps({"id": "x", "object": "chat.completion", "model": "m",
                                   "choices": [{"index": 0, "finish_reason": "stop",
                                                "message": {"role": "assistant", "content": content}}]}).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), H)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def answer(self, body):
        content = body["messages"][0]["content"]
        url = content[1]["image_url"]["url"]
        jpeg = base64.b64decode(url.split(",", 1)[1])
        if self.mode == "hash":  # real photos: a label from the patch's bytes, all three classes
            return json.dumps({"class": hashlib.sha256(jpeg).digest()[0] % 3, "conf": 0.8})
        rgb = np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB"), np.float32).reshape(-1, 3).mean(0)
        colour = classify(rgb)
        if colour == "yellow":
            return "I cannot tell." if self.requests % 2 else '{"class": 7, "conf": 0.5}'
        if colour == "green":
            with self.lock:
                self.green += 1
                if self.green % 2:  # the client asks again at once: one malformed answer per cell
                    return "This looks like a green patch."
        return {"red": '{"class": 1, "conf": 0.9}', "grey": "```json\n{class: 2, conf: 0.6}\n```",
                "blue": "Answer: {'class': 0, 'conf': 0.75}", "green": '{"class": 0, "conf": 0.4}'}[colour]

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *a):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    with Server() as s:
        yield s


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    d = tmp_path_factory.mktemp("vlm-photos")
    for k in range(2):
        im = Image.new("RGB", (280, 160))
        for r in range(4):
            for c in range(7):
                im.paste(COLOURS[colour_of(r, c)], (c * 40, r * 40, c * 40 + 40, r * 40 + 40))
        im.putpixel((k, 0), (0, 0, 0))  # two photos with different bytes
        im.save(d / f"p{k}.png")
    return d


def expected_requests(cells, max_malformed=MAX_MALFORMED):
    per = {"red": 1, "grey": 1, "blue": 1, "green": 2, "yellow": max_malformed + 1}
    return sum(per[colour_of(r, c)] for r, c in cells)


ALL = [(r, c) for r in range(4) for c in range(7)]
N_YELLOW = sum(1 for r, c in ALL if colour_of(r, c) == "yellow")  # cells never answered well


def test_parse_answer():
    assert parse_answer('{"class": 1, "conf": 0.9}') == (1, 0.9)
    assert parse_answer("{class: 0, conf: 0.5}") == (0, 0.5)
    assert parse_answer("```json\n{'class': 2, 'conf': 1}\n```") == (2, 1.0)
    assert parse_answer('Sure! {"class": "2", "conf": "0.3"} hope it helps') == (2, 0.3)
    for bad in ("coral", '{"class": 3, "conf": 0.5}', '{"class": 1}', '{"class": 1, "conf": 1.5}',
                '{"class": 1.5, "conf": 0.2}', "", None):
        assert parse_answer(bad) is None, bad


def test_retry_after_forms():
    assert _retry_after("7") == 7.0
    assert _retry_after(None) is None and _retry_after("soon") is None
    from email.utils import formatdate

    assert 8 <= _retry_after(formatdate(time.time() + 10, usegmt=True)) <= 10


def test_request_format_429_500_timeout(server, photos):
    waits = []
    client = ChatClient(server.url, "test-model", "sk-test", timeout=0.5, backoff=0.01, sleep=waits.append)
    server.script = ["429:7", "500", "429", "sleep:1.0"]
    jpeg = open(photos / "p0.png", "rb").read()
    im = Image.open(photos / "p0.png").convert("RGB").crop((0, 0, 40, 40))
    buf = io.BytesIO()
    im.save(buf, format="JPEG")
    text = client.complete(PROMPT, buf.getvalue())
    assert parse_answer(text) == (1, 0.9)  # a red cell
    assert server.requests == 5
    # Retry-After honoured; then the doubling backoff (500, 429 without the header, timeout)
    assert waits == [7.0, 0.02, 0.04, 0.08]
    s = client.stats
    assert (s.rate_limited, s.server_errors, s.timeouts) == (2, 1, 1)
    req = server.bodies[-1]
    assert req["path"] == "/v1/chat/completions" and req["auth"] == "Bearer sk-test"
    body = req["body"]
    assert body["model"] == "test-model" and len(body["messages"]) == 1
    text_part, image_part = body["messages"][0]["content"]
    assert text_part == {"type": "text", "text": PROMPT}
    assert image_part["type"] == "image_url" and image_part["image_url"]["detail"] == "low"
    assert image_part["image_url"]["url"].startswith("data:image/jpeg;base64,")
    assert jpeg  # the photo exists


def test_client_errors_stop_and_retries_end(server):
    client = ChatClient(server.url, "m", None, backoff=0.001, max_retries=2, sleep=lambda s: None)
    server.script = ["401"]
    with pytest.raises(VlmError, match="HTTP 401"):
        client.complete(PROMPT, b"x")
    assert server.requests == 1
    server.script = ["500", "500", "500"]
    with pytest.raises(VlmError, match="gave up after 3 tries"):
        client.complete(PROMPT, b"x")
    assert server.requests == 4


def test_labels_malformed_and_unlabelled(server, photos, tmp_path):
    client = ChatClient(server.url, "m", None, backoff=0.001, sleep=lambda s: None)
    cache = AnswerCache(tmp_path / "cache.jsonl")
    rep = label_images(client, [photos / "p0.png"], cache, max_malformed=MAX_MALFORMED, log=lambda m: None)
    assert server.requests == expected_requests(ALL)
    yellow = [(r, c) for r, c in ALL if colour_of(r, c) == "yellow"]
    green = [(r, c) for r, c in ALL if colour_of(r, c) == "green"]
    assert sorted((u["row"], u["col"]) for u in rep["unlabelled"]) == yellow
    assert all(len(u["answers"]) == MAX_MALFORMED + 1 for u in rep["unlabelled"])
    assert rep["malformed"] == len(green) + len(yellow) * (MAX_MALFORMED + 1)
    want = {"red": "coral", "grey": "deploy", "blue": "no_deploy", "green": "no_deploy"}
    got = {(r, c): lab for _, r, c, lab in rep["labels"]}
    assert got == {(r, c): want[colour_of(r, c)] for r, c in ALL if colour_of(r, c) != "yellow"}
    assert len(cache.entries) == 28 - len(yellow)


def test_cli_resumes_from_the_cache(server, photos, tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_BASE_URL", server.url)
    monkeypatch.setenv("OPENAI_API_KEY", "sk-env")
    out = tmp_path / "vlm.csv"
    args = ["label", "vlm", "--model", "test-vlm", "--images", str(photos), "--out", str(out),
            "--max-malformed", str(MAX_MALFORMED), "--backoff", "0.001"]
    server.script = ["429:0", "500"]
    assert main(args) == 0
    first = server.requests
    assert first == 2 + 2 * expected_requests(ALL)
    assert server.bodies[0]["auth"] == "Bearer sk-env" and server.bodies[0]["body"]["model"] == "test-vlm"
    rows = list(csv.DictReader(open(out)))
    assert list(rows[0]) == ["image", "row", "col", "label"] and len(rows) == 2 * (28 - N_YELLOW)
    summary = json.loads((tmp_path / "vlm.summary.json").read_text())
    assert summary["rate_limited"] == 1 and summary["server_errors"] == 1 and len(summary["unlabelled"]) == 2 * N_YELLOW

    # a run killed after 30 answers, in the middle of writing the 31st
    cache = tmp_path / "vlm.cache.jsonl"
    lines = cache.read_text().splitlines(keepends=True)
    assert len(lines) == 2 * (28 - N_YELLOW)
    cache.write_text("".join(lines[:30]) + lines[30][:25])
    kept = {(json.loads(x)["image"], json.loads(x)["row"], json.loads(x)["col"]) for x in lines[:30]}
    server.green = 0
    server.requests = 0
    assert main(args) == 0
    missing = {name: [(r, c) for r, c in ALL if (name, r, c) not in kept] for name in ("p0.png", "p1.png")}
    assert server.requests == sum(expected_requests(v) for v in missing.values())
    assert list(csv.DictReader(open(out))) == rows
    assert len(AnswerCache(cache).entries) == 2 * (28 - N_YELLOW)  # the torn line cut off, not glued to

    # everything answered: only the cells left unlabelled are asked again
    server.green = 0
    server.requests = 0
    assert main(args) == 0
    assert server.requests == 2 * N_YELLOW * (MAX_MALFORMED + 1)

    # another model is another key: asked again
    server.green = 0
    server.requests = 0
    assert main(args[:2] + ["--model", "other"] + args[4:]) == 0
    assert server.requests == first - 2


def test_moorea_end_to_end_validates(data_root, tmp_path, monkeypatch):
    """VLM labels of six real Moorea photos -> torch-free training -> the real `rgs validate`
    with a copy of profiles/vlm-unsupervised.yaml."""
    if rgs_binary() is None:
        skip("the rgs binary is not built (target/debug/rgs; `cargo build -p rgs` or set RGS_BIN)")
    images = sorted((data_root / "moorea-mcr-lter" / "images").glob("*.jpg"))[:6]
    lst = tmp_path / "photos.csv"
    lst.write_text("image\n" + "".join(p.name + "\n" for p in images))
    out = tmp_path / "vlm-labels.csv"
    with Server(mode="hash") as s:
        monkeypatch.setenv("OPENAI_BASE_URL", s.url)
        monkeypatch.delenv("OPENAI_API_KEY", raising=False)
        assert main(["label", "vlm", "--data", str(data_root), "--image-list", str(lst), "--out", str(out)]) == 0
        assert s.requests == 6 * 28
    labels = list(csv.DictReader(open(out)))
    assert len(labels) == 6 * 28 and {r["label"] for r in labels} == {"no_deploy", "coral", "deploy"}
    backbone = tiny_backbone(tmp_path / "tiny-conv.onnx", seed=1)
    assert main(["patch", "--backbone-onnx", str(backbone), "--backbone-name", "tiny-test-conv",
                 "--labels", str(out), "--labeling-scheme", "vlm-unsupervised", "--data", str(data_root),
                 "--val-images", "1", "--test-images", "1", "--name", "tiny-vlm", "--out", str(tmp_path / "models"),
                 "--epochs", "2", "--epoch-size", "256", "--batch-size", "32"]) == 0
    model = tmp_path / "models" / "tiny-vlm.onnx"
    import onnx

    md = {p.key: p.value for p in onnx.load(str(model)).metadata_props}
    assert md["rgs.labeling_scheme"] == "vlm-unsupervised"
    res, prof = validate_with_profile("vlm-unsupervised.yaml", model, tmp_path, "tiny-test-conv", images[0])
    assert res.returncode == 0, f"rgs validate {prof}:\n{res.stdout}\n{res.stderr}"
