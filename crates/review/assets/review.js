// The review page: one frame set at a time, in the order the server gives; every label is
// sent at once, in order, and saved (journaled and synced) before the server answers.
"use strict";
(() => {
  const R = (window.rgsReview = { state: null, pos: 0, cam: 0, pending: 0, sent: 0, errors: [], raw: false, ready: false });
  const $ = (id) => document.getElementById(id);
  const el = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  };
  const item = () => R.state.items[R.pos];
  const labelsOf = (seq) => {
    if (!R.state.labels[seq]) R.state.labels[seq] = { verdict: null, images: {}, cells: {} };
    return R.state.labels[seq];
  };
  const cellLabel = (seq, cam, row, col) => {
    const hit = (labelsOf(seq).cells[cam] || []).find((c) => c[0] === row && c[1] === col);
    return hit ? hit[2] : null;
  };
  const reviewed = () => R.state.items.filter((i) => labelsOf(i.seq).verdict).length;

  // The first set not reviewed from `from` on (wrapping); `from` itself when all are.
  function nextOpen(from) {
    const n = R.state.items.length;
    for (let k = 0; k < n; k++) {
      const i = (from + k) % n;
      if (!labelsOf(R.state.items[i].seq).verdict) return i;
    }
    return Math.min(from, n - 1);
  }

  // What the server will hold once it has the label, at once on the page.
  function applyLocal(body) {
    const l = labelsOf(body.seq);
    if (body.kind === "verdict") l.verdict = body.verdict;
    if (body.kind === "image") {
      if (body.label === null) delete l.images[body.camera];
      else l.images[body.camera] = body.label;
    }
    if (body.kind === "cells") {
      let cells = (l.cells[body.camera] || []).filter((c) => !body.cells.some((n) => n.row === c[0] && n.col === c[1]));
      for (const n of body.cells) if (n.label !== null) cells.push([n.row, n.col, n.label]);
      cells.sort((a, b) => a[0] - b[0] || a[1] - b[1]);
      l.cells[body.camera] = cells;
    }
  }

  let chain = Promise.resolve();
  function send(body) {
    R.pending++;
    applyLocal(body);
    render();
    chain = chain
      .then(async () => {
        const r = await fetch("/api/label", {
          method: "POST",
          headers: { "Content-Type": "application/json" },
          body: JSON.stringify(body),
        });
        const j = await r.json();
        if (!r.ok) throw new Error(j.error || r.statusText);
        // The last answer in flight is the truth for its set.
        if (R.pending === 1) R.state.labels[body.seq] = j.labels;
        R.state.entries = j.entries;
        R.sent++;
      })
      .catch((e) => {
        R.errors.push(String(e.message || e));
        $("msg").textContent = "NOT SAVED: " + (e.message || e);
      })
      .finally(() => {
        R.pending--;
        render();
      });
  }

  function verdict(v) {
    const it = item();
    send({ kind: "verdict", seq: it.seq, verdict: v });
    R.pos = nextOpen((R.pos + 1) % R.state.items.length);
    R.cam = 0;
    render();
  }

  function imageLabel(label) {
    const it = item();
    const cam = it.cameras[R.cam];
    if (cam) send({ kind: "image", seq: it.seq, camera: cam.id, label });
  }

  function confirmCells() {
    const it = item();
    const cam = it.cameras[R.cam];
    if (!cam) return;
    const cells = [];
    for (let r = 0; r < cam.rows; r++)
      for (let c = 0; c < cam.cols; c++)
        if (cellLabel(it.seq, cam.id, r, c) === null)
          cells.push({ row: r, col: c, label: R.state.classes[cam.model[r * cam.cols + c]] });
    if (cells.length) send({ kind: "cells", seq: it.seq, camera: cam.id, cells });
  }

  function clickCell(ev, cam, row, col, frame) {
    const it = item();
    R.cam = it.cameras.indexOf(cam);
    const classes = R.state.classes;
    const cur = cellLabel(it.seq, cam.id, row, col);
    let label = null;
    if (!ev.shiftKey) {
      const base = cur === null ? cam.model[row * cam.cols + col] : classes.indexOf(cur);
      label = classes[(base + 1) % classes.length];
    }
    const cell = { row, col, label };
    if (cam.size && label !== null) {
      const box = frame.getBoundingClientRect();
      cell.x = ((ev.clientX - box.left) / box.width) * cam.size[0];
      cell.y = ((ev.clientY - box.top) / box.height) * cam.size[1];
    }
    send({ kind: "cells", seq: it.seq, camera: cam.id, cells: [cell] });
  }

  const fmt = (v, d) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));

  function renderCamera(it, cam, k) {
    const box = el("div", "camera" + (k === R.cam ? " selected" : "") + (R.raw ? " raw" : ""));
    box.id = "cam-" + cam.id;
    const l = labelsOf(it.seq);
    const head = el("div", "label", cam.id + " · " + cam.image + " · image label ");
    const il = l.images[cam.id];
    head.appendChild(el("span", "image-label" + (il ? " c-" + il : ""), il || "none"));
    box.appendChild(head);
    const frame = el("div", "frame");
    const img = el("img");
    const kind = R.raw || !cam.has_overlay ? "frame" : "overlay";
    img.src = "/api/image/" + it.seq + "/" + encodeURIComponent(cam.id) + "?kind=" + kind;
    img.alt = cam.id + " " + kind;
    img.dataset.seq = it.seq;
    img.dataset.kind = kind;
    frame.appendChild(img);
    const [W, H] = cam.size || [cam.cols, cam.rows];
    for (let r = 0; r < cam.rows; r++)
      for (let c = 0; c < cam.cols; c++) {
        const g = cam.cells.length ? cam.cells[r * cam.cols + c] : [(c * W) / cam.cols, (r * H) / cam.rows, W / cam.cols, H / cam.rows];
        const set = cellLabel(it.seq, cam.id, r, c);
        const model = R.state.classes[cam.model[r * cam.cols + c]];
        const d = el("div", "cell m-" + model + (set ? " set c-" + set : ""), set ? set.replace("_", " ") : "");
        d.dataset.row = r;
        d.dataset.col = c;
        d.dataset.camera = cam.id;
        d.style.left = (100 * g[0]) / W + "%";
        d.style.top = (100 * g[1]) / H + "%";
        d.style.width = (100 * g[2]) / W + "%";
        d.style.height = (100 * g[3]) / H + "%";
        d.title = "model: " + model + (set ? " · yours: " + set : "");
        d.addEventListener("click", (ev) => clickCell(ev, cam, r, c, frame));
        frame.appendChild(d);
      }
    box.appendChild(frame);
    return box;
  }

  function render() {
    if (!R.state) return;
    const it = item();
    const l = labelsOf(it.seq);
    $("progress").textContent = reviewed() + " of " + R.state.items.length + " reviewed";
    const saving = $("saving");
    saving.textContent = R.errors.length ? "NOT SAVED" : R.pending ? "saving…" : "saved";
    saving.className = "pill " + (R.errors.length ? "failed" : R.pending ? "unsaved" : "live");
    $("set-name").textContent = "set " + it.seq + " · " + (R.pos + 1) + " of " + R.state.items.length;
    const dp = $("decision-panel");
    dp.className = "side " + (it.fail_safe ? "fail-safe" : it.deploy ? "deploy" : "no-deploy");
    $("decision").textContent = it.deploy ? "DEPLOY" : "NO DEPLOY";
    $("score").textContent = fmt(it.score, 3);
    $("alpha").textContent = fmt(it.alpha, 2);
    const key = R.state.order === "uncertainty" ? "|score − α| " + fmt(it.key, 3)
      : R.state.order === "entropy" ? "patch entropy " + fmt(it.key, 3) : "in survey order";
    $("order-key").textContent = key;
    $("reason").textContent = it.reason;
    const vp = $("verdict-panel");
    vp.className = "side " + (l.verdict || "");
    $("verdict").textContent = l.verdict ? l.verdict.toUpperCase() : "–";
    const cams = $("cameras");
    cams.replaceChildren(...it.cameras.map((c, k) => renderCamera(it, c, k)));
  }

  const KEYS = { a: "agree", d: "disagree", s: "skip" };
  document.addEventListener("keydown", (ev) => {
    if (!R.state || ev.ctrlKey || ev.metaKey || ev.altKey) return;
    const k = ev.key.toLowerCase();
    const classes = R.state.classes;
    if (KEYS[k]) verdict(KEYS[k]);
    else if (/^[1-9]$/.test(k) && Number(k) <= classes.length) imageLabel(classes[Number(k) - 1]);
    else if (k === "0") imageLabel(null);
    else if (k === "c") confirmCells();
    else if (k === "o") { R.raw = !R.raw; render(); }
    else if (ev.key === "Tab") { R.cam = (R.cam + 1) % Math.max(1, item().cameras.length); render(); }
    else if (ev.key === "ArrowRight") { R.pos = Math.min(R.pos + 1, R.state.items.length - 1); R.cam = 0; render(); }
    else if (ev.key === "ArrowLeft") { R.pos = Math.max(R.pos - 1, 0); R.cam = 0; render(); }
    else return;
    ev.preventDefault();
  });

  fetch("/api/state")
    .then((r) => r.json())
    .then((s) => {
      R.state = s;
      R.pos = nextOpen(0);
      $("survey").textContent = s.survey.split("/").filter(Boolean).pop() || s.survey;
      $("who").textContent = s.reviewer;
      $("notes").textContent = s.notes.join(" · ");
      $("class-keys").textContent = s.classes.map((c, i) => i + 1 + " " + c).join(" · ");
      $("legend").replaceChildren(...s.classes.map((c) => el("span", "image-label c-" + c, c)));
      render();
      R.ready = true;
    })
    .catch((e) => {
      $("msg").textContent = "cannot load the survey: " + e;
    });
})();
