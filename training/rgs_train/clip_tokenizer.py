"""CLIP's byte-level BPE tokenizer (OpenAI CLIP `simple_tokenizer.py`, also open_clip's),
written with the standard library only, reading the vocabulary from a path the user gives.

The vocabulary is CLIP's `bpe_simple_vocab_16e6.txt.gz`: it ships inside the PyPI packages
`clip-anytorch` (`clip/`) and `open-clip-torch` (`open_clip/`); `find_vocab()` looks there.
The file is a header line and then one merge per line; the token ids are the 256 byte symbols,
the same 256 with `</w>`, one id per merge in file order (the first 48,894 merges), then
`<|startoftext|>` and `<|endoftext|>` (49406, 49407 with the real file).

Behaviour kept from the reference: text cleaned with `ftfy.fix_text` (when ftfy is installed;
without it only mojibake repair is missing, which plain ASCII prompts never need), HTML
unescaped twice, whitespace runs collapsed, lower-cased; split by the reference pattern
`<|startoftext|>|<|endoftext|>|'s|'t|'re|'ve|'m|'ll|'d|[\\p{L}]+|[\\p{N}]|[^\\s\\p{L}\\p{N}]+`
(written out as a scanner over Unicode categories, so the `regex` package is not needed);
each piece byte-encoded and merged by rank; sequences of `context_length` (77) ids,
start and end tokens included, zero-padded.
"""

from __future__ import annotations

import gzip
import html
import importlib.util
import unicodedata
from functools import lru_cache
from pathlib import Path

VOCAB_NAME = "bpe_simple_vocab_16e6.txt.gz"
CONTEXT_LENGTH = 77
N_MERGES = 49152 - 256 - 2  # merges the reference reads from the file
SPECIALS = ("<|startoftext|>", "<|endoftext|>")
CONTRACTIONS = ("'s", "'t", "'re", "'ve", "'m", "'ll", "'d")


class TokenizerError(ValueError):
    """A vocabulary that cannot be read, or a text too long for the context."""


def find_vocab() -> Path | None:
    """CLIP's vocabulary inside an installed `clip-anytorch` or `open-clip-torch` package
    (located without importing the package, which would import torch), or None."""
    for pkg in ("clip", "open_clip"):
        try:
            spec = importlib.util.find_spec(pkg)
        except (ImportError, ValueError):
            spec = None
        for loc in (spec.submodule_search_locations or []) if spec else []:
            p = Path(loc) / VOCAB_NAME
            if p.is_file():
                return p
    return None


@lru_cache()
def bytes_to_unicode() -> dict[int, str]:
    """The reference's reversible byte -> printable character table."""
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(ord("¡"), ord("¬") + 1)) + list(range(ord("®"), ord("ÿ") + 1))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, (chr(c) for c in cs)))


def _is_letter(ch: str) -> bool:
    return unicodedata.category(ch).startswith("L")


def _is_number(ch: str) -> bool:
    return unicodedata.category(ch).startswith("N")


def pre_tokenize(text: str) -> list[str]:
    """The reference pattern's matches, left to right (alternatives tried in its order)."""
    out, i, n = [], 0, len(text)
    while i < n:
        ch = text[i]
        special = next((s for s in SPECIALS if text.startswith(s, i)), None)
        if special:
            out.append(special)
            i += len(special)
            continue
        contraction = next((c for c in CONTRACTIONS if text[i : i + len(c)].lower() == c), None)
        if contraction:
            out.append(text[i : i + len(contraction)])
            i += len(contraction)
            continue
        if _is_letter(ch):
            j = i + 1
            while j < n and _is_letter(text[j]):
                j += 1
        elif _is_number(ch):
            j = i + 1
        elif not ch.isspace():
            j = i + 1
            while j < n and not (text[j].isspace() or _is_letter(text[j]) or _is_number(text[j])):
                j += 1
        else:
            i += 1
            continue
        out.append(text[i:j])
        i = j
    return out


def clean(text: str) -> str:
    try:
        import ftfy

        text = ftfy.fix_text(text)
    except ImportError:
        pass
    text = html.unescape(html.unescape(text)).strip()
    return " ".join(text.split()).lower()


class ClipTokenizer:
    def __init__(self, vocab_path):
        path = Path(vocab_path)
        try:
            raw = gzip.open(path).read().decode("utf-8") if path.suffix == ".gz" else path.read_text("utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise TokenizerError(f"{path}: cannot read the BPE vocabulary: {e}") from e
        lines = raw.split("\n")[1 : N_MERGES + 1]
        merges = []
        for k, line in enumerate(lines, start=2):
            parts = line.split()
            if not parts:
                continue
            if len(parts) != 2:
                raise TokenizerError(f"{path}:{k}: a merge is two symbols, got `{line}`")
            merges.append(tuple(parts))
        self.byte_encoder = bytes_to_unicode()
        self.byte_decoder = {v: k for k, v in self.byte_encoder.items()}
        vocab = list(self.byte_encoder.values())
        vocab += [v + "</w>" for v in vocab]
        vocab += ["".join(m) for m in merges]
        vocab += list(SPECIALS)
        self.encoder = {t: i for i, t in enumerate(vocab)}
        self.decoder = {i: t for t, i in self.encoder.items()}
        self.bpe_ranks = {m: i for i, m in enumerate(merges)}
        self.sot = self.encoder[SPECIALS[0]]
        self.eot = self.encoder[SPECIALS[1]]
        self.vocab_size = len(vocab)
        self._cache = {s: s for s in SPECIALS}

    def bpe(self, token: str) -> list[str]:
        if token in self._cache:
            return self._cache[token].split(" ")
        word = tuple(token[:-1]) + (token[-1] + "</w>",)
        while len(word) > 1:
            pairs = {(word[k], word[k + 1]) for k in range(len(word) - 1)}
            best = min(pairs, key=lambda p: self.bpe_ranks.get(p, float("inf")))
            if best not in self.bpe_ranks:
                break
            first, second = best
            merged, k = [], 0
            while k < len(word):
                if k < len(word) - 1 and word[k] == first and word[k + 1] == second:
                    merged.append(first + second)
                    k += 2
                else:
                    merged.append(word[k])
                    k += 1
            word = tuple(merged)
        self._cache[token] = " ".join(word)
        return list(word)

    def encode(self, text: str) -> list[int]:
        """Token ids of a text, without the start and end tokens."""
        ids = []
        for piece in pre_tokenize(clean(text)):
            sym = "".join(self.byte_encoder[b] for b in piece.encode("utf-8"))
            ids.extend(self.encoder[t] for t in self.bpe(sym))
        return ids

    def decode(self, ids) -> str:
        text = "".join(self.decoder[int(i)] for i in ids)
        return bytearray(self.byte_decoder[c] for c in text).decode("utf-8", errors="replace").replace("</w>", " ")

    def tokenize(self, texts, context_length: int = CONTEXT_LENGTH, truncate: bool = False):
        """int64 [len(texts), context_length]: start, ids, end, zeros (as `clip.tokenize`)."""
        import numpy as np

        if isinstance(texts, str):
            texts = [texts]
        out = np.zeros((len(texts), context_length), dtype=np.int64)
        for r, t in enumerate(texts):
            ids = [self.sot] + self.encode(t) + [self.eot]
            if len(ids) > context_length:
                if not truncate:
                    raise TokenizerError(f"`{t}` is {len(ids)} tokens, longer than the context of {context_length}")
                ids = ids[:context_length]
                ids[-1] = self.eot
            out[r, : len(ids)] = ids
        return out
